"""Flow control for ``--max`` replay, from the downstream side.

A node that takes part creates an :class:`~gnc_replay.nodes.player.Acknowledger` over the
player topics it subscribes to and wraps those callbacks with :func:`acking`, so every
message counts as processed once its callback has returned (or raised).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from rclpy.node import Node

from gnc_replay.nodes.player import Acknowledger


def acknowledger(node: Node, topics: Sequence[str], every: int) -> Acknowledger | None:
    """An acknowledger over ``topics`` acking every ``every`` messages (None when 0)."""
    return Acknowledger(node, list(topics), every=every) if every > 0 else None


def acking(
    ack: Acknowledger | None, topic: str, callback: Callable[[Any], None]
) -> Callable[[Any], None]:
    """``callback``, acknowledging each message of ``topic`` after it ran."""
    if ack is None:
        return callback

    def wrapped(msg: Any) -> None:
        try:
            callback(msg)
        finally:
            ack.processed(topic)

    return wrapped
