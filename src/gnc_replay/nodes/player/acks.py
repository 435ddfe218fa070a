"""The player's side of ``--max`` flow control: a ledger of what every acker processed.

Downstream nodes send cumulative per-topic counts (``gnc_msgs/Ack``, from an
:class:`~gnc_replay.nodes.flow.Acknowledger`); a topic's window is open while the player
has sent fewer than ``max_in_flight`` messages beyond its slowest acker. The ledger needs
no ROS: the node hands it each ack's fields and asks it whether a topic may go on.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Collection, Iterable, Mapping
from typing import Any

#: ``problem(message, where)``: records a problem that does not stop playback.
Problem = Callable[[str, str], None]


class AckLedger:
    """Counts sent and acknowledged per topic and acker; the flow-control windows.

    Args:
        outputs: bag topic name -> the name it is published on.
        lossy: bag topics published best effort (never waited for: a lost message is
            never acknowledged).
        max_in_flight: messages per topic an acker may be behind.
        stall_timeout: an acker that holds a window closed this long (s of wall time) is
            left out of flow control; 0: wait for it forever.
        problem: records a stalled acker.
        warn: logs a warning (an acker that came back).

    Attributes:
        sent: per bag topic, messages published (the node counts them).
        stalled: ackers left out: (topic, node) -> the count they were stuck at.
        rejoins: ackers that came back (restarted): node, topic, sent and processed then.
    """

    def __init__(
        self,
        outputs: Mapping[str, str],
        lossy: Collection[str],
        max_in_flight: int,
        stall_timeout: float,
        problem: Problem,
        warn: Callable[[str], None],
    ) -> None:
        self._outputs = dict(outputs)
        self._lossy = lossy
        self._max_in_flight = max_in_flight
        self._stall_timeout = stall_timeout
        self._problem = problem
        self._warn = warn
        self.sent: dict[str, int] = dict.fromkeys(self._outputs, 0)
        self._out_of: dict[str, str] = {o: n for n, o in self._outputs.items()}
        self._acked: dict[str, dict[str, int]] = {}
        self._ack_base: dict[tuple[str, str], int] = {}
        self._life: dict[tuple[str, str], int] = {}  # acker incarnation (its start, ns)
        self._skip: dict[tuple[str, str], int] = {}  # sent but never processed (restarts)
        self.rejoins: list[dict[str, Any]] = []
        self._floor: dict[str, int] = {}  # per topic: the slowest acker's count
        self._floor_lock = threading.Lock()  # _floor is set by the ack and playback threads
        self.stalled: dict[tuple[str, str], int] = {}
        self._stall_watch: dict[str, tuple[int | None, float]] = {}  # topic: floor, since
        #: every node heard on the ack topic, also one that acks no topic played
        self._heard: set[str] = set()

    def on_ack(self, ack_topic: str, node: str, life_ns: int, count: int) -> bool:
        """Take one ack (ack thread).

        Args:
            ack_topic: the topic acknowledged, as published (or as in the bag).
            node: the acker's fully qualified name ("" read as "?").
            life_ns: the acker's incarnation (its start, wall ns): a later one is a restart.
            count: messages of the topic it processed (in this incarnation's lineage).

        Returns:
            True when the ack counted (playback may go on); False for a topic not played
            or a late ack of an incarnation since restarted.
        """
        node = node or "?"
        self._heard.add(node)  # up, even when none of its topics is played
        topic = self._out_of.get(ack_topic, ack_topic if ack_topic in self.sent else "")
        if not topic:
            return False
        per = self._acked.setdefault(topic, {})
        key = (topic, node)
        known = self._life.get(key, life_ns)
        if life_ns < known:
            return False  # a late ack of an incarnation that has since been restarted
        if node not in per and not any(node in p for p in self._acked.values()):
            # A late joiner cannot have received what was sent before it: start it there.
            # (A node already acking other topics is no late joiner: its hellos come in a
            # burst, and what it missed of this topic before its hello is a loss.)
            self._ack_base[key] = max(0, self.sent[topic] - count)
        elif life_ns > known:
            # Restarted (from its checkpoint's counts, or from 0): what was sent since that
            # state was never processed. Flow control skips it (the window reopens); the
            # counts keep the gap, so delivery() reports it.
            lineage = count + self._ack_base.get(key, 0)
            self._skip[key] = max(0, self.sent[topic] - lineage)
            self.rejoins.append(
                {"node": node, "topic": ack_topic, "sent": self.sent[topic], "processed": lineage}
            )
            self._warn(
                f"{node} came back on {ack_topic}: {self._skip[key]} of {self.sent[topic]} "
                "message(s) sent were not processed by it"
            )
        self._life[key] = life_ns
        per[node] = count + self._ack_base.get(key, 0)
        self._set_floor(topic)
        return True

    def _set_floor(self, topic: str) -> None:
        """The topic's flow-control floor: the slowest acker's count, stalled ones apart."""
        with self._floor_lock:
            per = self._acked.get(topic, {})
            counts = [  # list(): one atomic copy, the ack thread may be adding a node
                v + self._skip.get((topic, n), 0)
                for n, v in list(per.items())
                if (topic, n) not in self.stalled
            ]
            if counts:
                self._floor[topic] = min(counts)
            else:
                self._floor.pop(topic, None)  # every acker stalled: no flow control left

    def is_open(self, topic: str) -> bool:
        """True when one more message of bag topic ``topic`` may be sent now."""
        if topic in self._lossy:
            return True
        floor = self._floor.get(topic)
        return floor is None or self.sent[topic] - floor < self._max_in_flight

    def room(self, topic: str) -> int:
        """How many more messages of bag topic ``topic`` may be sent now (``sys.maxsize``
        when nothing holds it); positive exactly when :meth:`is_open`."""
        floor = self._floor.get(topic)
        if topic in self._lossy or floor is None:
            return sys.maxsize
        return self._max_in_flight - (self.sent[topic] - floor)

    def check_stall(self, topic: str, now: float) -> None:
        """Called while ``topic``'s window is closed (``now``: wall s): leave out the ackers
        holding it after ``stall_timeout`` s without progress (alive but stuck: no restart
        comes)."""
        timeout = self._stall_timeout
        if timeout <= 0:
            return
        floor = self._floor.get(topic)
        seen, since = self._stall_watch.get(topic, (None, now))
        if seen != floor or topic not in self._stall_watch:
            self._stall_watch[topic] = (floor, now)
            return
        if now - since < timeout:
            return
        per = self._acked.get(topic, {})
        for node, count in list(per.items()):
            key = (topic, node)
            if key not in self.stalled and count + self._skip.get(key, 0) == floor:
                self.stalled[key] = count
                self._problem(
                    f"{node} acknowledged nothing of {self._outputs[topic]} for "
                    f"{now - since:.0f} s (at {count} of {self.sent[topic]}): left out of flow "
                    "control; what it misses is reported",
                    "flow control",
                )
        self._stall_watch.pop(topic, None)
        self._set_floor(topic)

    def ackers_names(self, topic: str) -> set[str]:
        """The nodes that acknowledged bag topic ``topic`` so far."""
        return set(self._acked.get(topic, {}))

    def ackers_of(self, topic: str) -> int:
        """How many nodes acknowledged bag topic ``topic`` so far."""
        return len(self._acked.get(topic, {}))

    def ackers_known(self) -> set[str]:
        """Names of the downstream nodes that have acknowledged something."""
        return {node for per in self._acked.values() for node in per}

    def ackers_heard(self) -> set[str]:
        """Names of the downstream nodes heard on the ack topic (their hello), also those
        that subscribe to no topic played: those are up, and nothing of the bag waits for
        them."""
        return set(self._heard)

    def delivery(self) -> dict[str, tuple[int, dict[str, int]]]:
        """Per output topic: messages sent, and what each acker acknowledged processing."""
        out: dict[str, tuple[int, dict[str, int]]] = {}
        for name, out_topic in self._outputs.items():
            out[out_topic] = (self.sent[name], dict(self._acked.get(name, {})))
        return out


def plain_subscribers(endpoints: Iterable[Any], ackers: Collection[str]) -> list[Any]:
    """The subscriptions of a topic whose node does not acknowledge it (``rclpy``
    ``TopicEndpointInfo``: ``node_name``, ``node_namespace``, ``qos_profile``)."""
    return [ep for ep in endpoints if _node_name(ep) not in ackers]


def short_queues(endpoints: Iterable[Any], total: int) -> list[str]:
    """Plain subscriptions that can lose messages inside their own process under ``--max``.

    DDS acknowledges a sample once it is in the subscriber's cache, so a keep-last
    subscription shallower than the topic's ``total`` messages drops the oldest unseen
    ones when it falls behind, however the player paces. Discovery may not carry the
    history (Fast DDS reports it UNKNOWN, depth 0): such a subscription is named too.

    Returns:
        One description per such subscription (node, history).
    """
    found = []
    for ep in endpoints:
        qos = ep.qos_profile
        history = getattr(qos.history, "name", "UNKNOWN")
        if history == "KEEP_ALL" or (history == "KEEP_LAST" and qos.depth >= total):
            continue
        shown = f"keep-last depth {qos.depth}" if history == "KEEP_LAST" else "history unknown"
        found.append(f"{_node_name(ep)} ({shown})")
    return found


def _node_name(ep: Any) -> str:
    return f"{ep.node_namespace.rstrip('/')}/{ep.node_name}"
