"""Flow control for ``--max`` replay, from the downstream side.

A node that takes part creates an :class:`Acknowledger` over the player topics it
subscribes to and wraps those callbacks with :func:`acking`, so every message counts as
processed once its callback has returned (or raised). The player's side, the windows these
acks open, is :class:`gnc_replay.nodes.player.acks.AckLedger`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from gnc_msgs.msg import Ack
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from gnc_replay.nodes.cdr import ack_to_cdr

#: QoS of the ack topic (acks are few and cumulative: a lost one is covered by the next).
ACK_QOS = QoSProfile(
    depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
)
#: s between the hello's checks of the graph
GREET_PERIOD_S = 0.05
#: checks before a hello gives up waiting for a publisher of a topic the player plays
GIVE_UP_PLAYED_TICKS = 20
#: checks before it gives up waiting for another node's topics to match (upstream, outputs)
GIVE_UP_GRAPH_TICKS = 200


class Acknowledger:
    """What a downstream node adds to take part in ``--max`` flow control.

    Cheap by design: one ``gnc_msgs/Ack`` per ``every`` messages per topic, carrying the
    cumulative count (a lost ack is covered by the next one). Call :meth:`hello` once the
    subscriptions exist (the player waits for its ``ackers`` before it starts), then
    :meth:`processed` at the end of each subscription callback.

    Example::

        self._ack = Acknowledger(self, ["/iru/rates"], every=16)
        ...
        def _on_iru(self, msg):
            ...  # process
            self._ack.processed("/iru/rates")

    Args:
        node: the downstream node (publishes the acks).
        topics: fully resolved topic names it acknowledges (as the player publishes them).
        every: acknowledge every N messages (keep it ≤ the player's ``max_in_flight``/2).
        ack_topic: the player's ack topic.
        auto_hello: say hello by itself as soon as a player subscribes to the acks (a
            0.05 s timer on ``node`` that cancels itself).
        upstream: topics the node takes from other nodes of the graph (not acknowledged):
            the hello also waits for their publishers to match, so that the player does
            not start before, e.g., the EKF's estimates can reach the node (in separate
            processes discovery takes a while, and those topics are volatile).
        outputs: publishers of this node whose subscribers elsewhere in the graph must be
            matched before the hello (each publisher's matched subscriptions at least the
            subscribers the graph shows on its topic): the other half of ``upstream``, seen
            from the writer's side, so what is published first is not lost either.
    """

    def __init__(
        self,
        node: Node,
        topics: Sequence[str],
        every: int = 16,
        ack_topic: str = "/player/ack",
        auto_hello: bool = True,
        upstream: Sequence[str] = (),
        outputs: Sequence[Any] = (),
    ) -> None:
        self._node = node
        self._upstream = tuple(upstream)
        self._outputs = tuple(outputs)
        self._pub = node.create_publisher(Ack, ack_topic, ACK_QOS)
        self._every = max(1, every)
        self._counts = dict.fromkeys(topics, 0)
        self._name = node.get_fully_qualified_name()
        # A steady clock: under use_sim_time a ROS-time timer would wait for a /clock that
        # only starts once the player plays, i.e. once it has heard this hello.
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self._timer: Any = (
            node.create_timer(GREET_PERIOD_S, self._greet, clock=steady) if auto_hello else None
        )
        # Counts not yet acknowledged go out within 0.25 s, so the final tally of a replay
        # reaches the player even when it is not a multiple of ``every``.
        self._acked = dict(self._counts)
        self._heard_ticks = 0
        # This process's start (wall ns) names the incarnation in every ack's header: a
        # restarted node's acks carry a later one, so the player can tell it came back.
        self._life = time.time_ns()
        self._tail = node.create_timer(0.25, self._ack_tail, clock=steady)

    def _ack_tail(self) -> None:
        for topic, count in self._counts.items():
            if count != self._acked[topic]:
                self._send(topic, count)

    def _greet(self) -> None:
        # Hello only once the player hears us AND our subscriptions see its publishers:
        # otherwise it could start before the first messages can reach us.
        # A topic the bag lacks never gets a publisher: give up waiting for it after 1 s;
        # another node's topics (upstream, outputs) may take seconds to match when the nodes
        # run in separate processes on a loaded machine: wait up to 10 s for those.
        if self._pub.get_subscription_count() == 0:
            return
        self._heard_ticks += 1
        # Matched, not only discovered: a restarted node's hello reopens the player's
        # window at once, and what is sent before the match would never reach it.
        node = self._node
        played = [sub for sub in node.subscriptions if sub.topic_name in self._counts]
        ready = self._heard_ticks > GIVE_UP_PLAYED_TICKS or (
            all(node.count_publishers(topic) > 0 for topic in self._counts)
            and all(sub.get_publisher_count() > 0 for sub in played)
        )
        waiting = self._graph_waiting()
        if waiting and self._heard_ticks > GIVE_UP_GRAPH_TICKS:
            node.get_logger().warning(
                f"{node.get_name()}: starting without {', '.join(waiting)} matched after "
                f"{GIVE_UP_GRAPH_TICKS * GREET_PERIOD_S:g} s: what is published before the "
                "match is lost"
            )
            waiting = []
        if ready and not waiting and self._timer is not None:
            self._timer.cancel()
            node.destroy_timer(self._timer)
            self._timer = None
            self.hello()

    def _graph_waiting(self) -> list[str]:
        """The upstream topics and outputs not matched yet (empty: all are)."""
        node = self._node
        subs = [sub for sub in node.subscriptions if sub.topic_name in self._upstream]
        out = [t for t in self._upstream if node.count_publishers(t) == 0]
        out += [s.topic_name for s in subs if s.get_publisher_count() == 0]
        out += [
            f"{pub.topic_name} (its subscribers)"
            for pub in self._outputs
            if pub.get_subscription_count() < node.count_subscribers(pub.topic_name)
        ]
        return sorted(set(out))

    @property
    def publisher(self) -> Any:
        """The ack publisher (to wait for the player to match it)."""
        return self._pub

    def _send(self, topic: str, count: int) -> None:
        self._acked[topic] = count
        handle = self._pub.handle  # rclpy's publish() of bytes, without its type checks
        with handle:
            handle.publish_raw(ack_to_cdr(self._life, self._name, topic, count))

    def hello(self) -> None:
        """Announce every topic with count 0 (or the current count).

        Topics with a publisher go first: the player counts a node as up from its first
        ack, also of a topic it does not play, so the topics it plays must be known by then.
        """
        has_publisher = {t: self._node.count_publishers(t) > 0 for t in self._counts}
        for topic in sorted(self._counts, key=lambda t: not has_publisher[t]):
            self._send(topic, self._counts[topic])

    def processed(self, topic: str, n: int = 1) -> None:
        """Count ``n`` processed messages of ``topic``; ack when a multiple of ``every``."""
        before = self._counts[topic]
        after = before + n
        self._counts[topic] = after
        if after // self._every != before // self._every:
            self._send(topic, after)

    def flush(self) -> None:
        """Ack every topic's count now (e.g. when idle or at the end)."""
        self.hello()

    def restore(self, counts: dict[str, int]) -> None:
        """Continue from the counts of a checkpoint (before the hello of a restarted node)."""
        for topic, count in counts.items():
            if topic in self._counts:
                self._counts[topic] = self._acked[topic] = int(count)

    @property
    def counts(self) -> dict[str, int]:
        """Messages processed so far per topic (what a checkpoint saves)."""
        return dict(self._counts)


def acknowledger(
    node: Node,
    topics: Sequence[str],
    every: int,
    upstream: Sequence[str] = (),
    outputs: Sequence[Any] = (),
) -> Acknowledger | None:
    """An acknowledger over ``topics`` acking every ``every`` messages (None when 0); its
    hello waits for the ``upstream`` topics' publishers and the ``outputs``' subscribers to
    match too (:class:`Acknowledger`)."""
    if every <= 0:
        return None
    return Acknowledger(node, list(topics), every=every, upstream=upstream, outputs=outputs)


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
