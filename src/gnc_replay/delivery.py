"""Delivery accounting of a replay: what each acking node did not process.

The player counts what it sent per topic; every acking node reports, cumulatively, how
many messages of each topic it processed (``gnc_msgs/Ack``, see the ``--max`` protocol in
docs/player.md). Under the default reliable QoS with ``--max`` flow control the two agree; a
best-effort topic (a QoS override) can lose messages, and a subscription whose QoS cannot
match the player's publisher receives none. Either way the difference is a loss of the
run, named per topic and node, never silent.
"""

from __future__ import annotations

from collections.abc import Mapping, Set
from dataclasses import dataclass


@dataclass(frozen=True)
class Loss:
    """Messages of one topic that one node did not process.

    Attributes:
        topic: topic as the player published it.
        node: fully qualified name of the acking node.
        sent: messages of ``topic`` the player sent.
        processed: messages the node acknowledged processing.
        best_effort: True when the player published ``topic`` best effort.
        incompatible: subscriptions whose QoS could not match the player's publisher.
    """

    topic: str
    node: str
    sent: int
    processed: int
    best_effort: bool = False
    incompatible: int = 0

    @property
    def lost(self) -> int:
        """Messages sent but not processed (negative: processed more than sent)."""
        return self.sent - self.processed

    def __str__(self) -> str:
        why = []
        if self.incompatible:
            why.append(f"{self.incompatible} subscription(s) with an incompatible QoS")
        if self.best_effort:
            why.append("published best effort")
        reason = f"; {', '.join(why)}" if why else ""
        return (
            f"{self.topic}: {self.node} processed {self.processed} of {self.sent} messages "
            f"({self.lost} lost{reason})"
        )


def losses(
    delivery: Mapping[str, tuple[int, Mapping[str, int]]],
    best_effort: Set[str] = frozenset(),
    incompatible: Mapping[str, int] | None = None,
) -> list[Loss]:
    """Every (topic, node) whose processed count differs from the sent count.

    Args:
        delivery: per topic, messages sent and each acker's processed count (the player's
            ``delivery()``).
        best_effort: topics published best effort.
        incompatible: per topic, subscriptions with an incompatible QoS.

    Returns:
        The mismatches, sorted by topic then node.
    """
    bad = incompatible or {}
    return [
        Loss(topic, node, sent, got, topic in best_effort, int(bad.get(topic, 0)))
        for topic, (sent, acked) in sorted(delivery.items())
        for node, got in sorted(acked.items())
        if got != sent
    ]
