"""What every node of the composed graph shows the graph (:mod:`gnc_replay.graph`).

The graph decides a run's summary and exit code from these members only: whether the node
acknowledges player messages (``--max`` flow control, and the player's wait for its
ackers), a flush at the end of a replay, what input it rejected, and a SID suspend still
open when the bag ended. A node that does not implement them (a display: the dashboard)
is seen through :func:`as_graph_node` with safe defaults.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class GraphNode(Protocol):
    """The public protocol of a graph node."""

    @property
    def acks_player(self) -> bool:
        """The node acknowledges the player messages it processed."""
        ...

    def flush(self) -> None:
        """Process everything buffered (end of a replay)."""
        ...

    def rejections(self) -> dict[str, int]:
        """Nonzero counts of rejected input (or lost products), by kind."""
        ...

    def last_rejection(self) -> str:
        """The last rejection described (topic, seq and reason); "" when none."""
        ...

    def open_suspend_start_ns(self) -> int | None:
        """Bag time of a SID suspend still open, UTC POSIX ns; None when none is."""
        ...


class _Display:
    """A node outside the protocol: no acks, no rejections, no suspend; its flush if any."""

    def __init__(self, node: Any) -> None:
        self._node = node

    @property
    def acks_player(self) -> bool:
        return False

    def flush(self) -> None:
        flush = getattr(self._node, "flush", None)
        if callable(flush):
            flush()

    def rejections(self) -> dict[str, int]:
        return {}

    def last_rejection(self) -> str:
        return ""

    def open_suspend_start_ns(self) -> int | None:
        return None


def as_graph_node(node: Any) -> GraphNode:
    """``node`` itself when it implements :class:`GraphNode`, else a view with defaults."""
    return node if isinstance(node, GraphNode) else _Display(node)


def nonzero(counts: dict[str, int]) -> dict[str, int]:
    """The nonzero entries of ``counts`` (what :meth:`GraphNode.rejections` returns)."""
    return {str(k): int(v) for k, v in counts.items() if int(v)}
