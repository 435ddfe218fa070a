"""A node's subscriptions fed through its header-stamp order buffer
(:class:`gnc_replay.core.ordering.StampOrder`), with its losses reported once.

The player keeps rosbag2's receive-time order; a node that needs its streams in stamp
order (the EKF, the reacquisition node, the ΔV node) passes each converted message through
:meth:`OrderedInput.feed` with the handler that uses it. Each topic is ordered on its own
(the pipelines merge their streams themselves, whatever their relative lag: another node's
``/attitude/estimate`` lags the player's topics by that node's latency) unless topics share
a group: the EKF's IRU, SRU and mode streams share one, as its merge of fixes into the IRU
samples expects them within ``merge_latency_s`` of each other. The first late message of a
topic is logged as it happens, the totals once at :meth:`OrderedInput.drain` (the end of
the data); :meth:`OrderedInput.rejections` is the node's ``late_input`` count.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.node import Node

from gnc_replay.core.ordering import StampOrder

Handler = Callable[[Any], None]


class OrderedInput:
    """The order buffer of one node.

    Args:
        node: the node (its logger).
        window_s: the node's ``reorder_window_s``.
        name: the prefix of its log lines ("ekf", "delta_v", ...).
        on_late: called with (topic, header stamp ns) of each message dropped as late.
    """

    def __init__(
        self,
        node: Node,
        window_s: float,
        name: str,
        on_late: Callable[[str, int], None] | None = None,
    ) -> None:
        self.window_s = float(window_s)
        self._on_late = on_late
        self.order: StampOrder[tuple[Handler, Any]] = StampOrder(window_s)
        self._log = node.get_logger()
        self._name = name
        #: the latest late message described ("" when none)
        self.last_late = ""

    @property
    def held(self) -> int:
        """Messages waiting in the buffer."""
        return self.order.held

    def feed(
        self, stamp_ns: int, topic: str, handle: Handler, payload: Any, group: str = ""
    ) -> None:
        """Hold one message; call the handlers of every message now due, in stamp order.

        Args:
            stamp_ns: its header stamp, UTC POSIX ns.
            topic: its topic (for the counts).
            handle: what takes the payload when it is due.
            payload: the converted message.
            group: the buffer it shares with other topics ("": its own).
        """
        order = self.order
        dropped = order.late_count
        for h, p in order.push(stamp_ns, topic, (handle, payload), group):
            h(p)
        if order.late_count != dropped:
            late = order.late
            n = late[topic].count - 1
            self.last_late = late[topic].describe(self.window_s)
            if self._on_late is not None:
                self._on_late(topic, stamp_ns)
            if n == 0:
                self._log.warning(
                    f"{self._name}: {topic}: message at t={stamp_ns} ns arrived "
                    f"{late[topic].largest_ns / 1e9:.3f} s behind messages already processed "
                    f"(reorder window {self.window_s:g} s): dropped; the rest are counted"
                )

    def drain(self) -> None:
        """Handle every held message (end of data), in stamp order; log the totals once."""
        for h, p in self.order.drain():
            h(p)
        late = self.order.late
        for v in late.values():
            self._log.warning(f"{self._name}: {v.describe(self.window_s)}")
        moved = self.order.reordered
        if moved and self.window_s > 0 and not late:
            self._log.info(
                f"{self._name}: {sum(moved.values())} message(s) arrived before earlier-stamped "
                f"ones ({', '.join(f'{t}: {n}' for t, n in moved.items())}); put in stamp "
                f"order within the {self.window_s:g} s reorder window"
            )

    def rejections(self) -> dict[str, int]:
        """``{"late_input": N}`` when messages were dropped as late, else empty."""
        n = self.order.late_count
        return {"late_input": n} if n else {}
