"""The player: the project's ``ros2 bag play``, with lossless ``--max`` and a progress line.

Design (see the README: The player):

* The bag's serialized CDR bytes are published as they are (``Publisher.publish(bytes)``);
  only a message's header stamp is peeked at, to report stamps running backwards.
* A **read-ahead thread** fills a bounded queue with batches of messages
  (:class:`ReadAhead`); it counts how often and how long playback waited for it.
* A **playback thread** owns timing, pacing and flow control. It waits on a private
  executor (a hidden ``<name>_flow`` node holding the ack subscription and a guard
  condition) with ``spin_once(timeout)``: it sleeps in ``rcl_wait`` until the next
  message is due, an ack arrives or a control wakes it, so it never busy-spins and never
  needs the graph's executor to be idle. The node itself (services, state, parameters)
  can live on any executor beside other nodes; service handlers only post requests.
* ``--max``: as fast as possible, with at most ``max_in_flight`` messages per topic not yet
  acknowledged by each downstream acker (``gnc_msgs/Ack`` on ``/player/ack``, cumulative
  per-topic counts; :class:`Acknowledger` is the cheap client side).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import queue
import re
import struct
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from enum import Enum
from pathlib import Path
from typing import Any

import yaml
from builtin_interfaces.msg import Time
from gnc_msgs.msg import Ack, PlaybackState
from gnc_msgs.srv import Burst, GetRate, IsPaused, PlayNext, Seek, SetRate
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from gnc_replay.errors import BagError, ConfigError
from gnc_replay.io.bag import Bag, BagMessage, TopicInfo, is_damage, merge
from gnc_replay.nodes.cdr import ack_to_cdr
from gnc_replay.nodes.common import events_executor, without_type_description
from gnc_replay.params import declare, node_defaults

NS_PER_S = 1_000_000_000
#: QoS of the ack topic (acks are few and cumulative: a lost one is covered by the next).
ACK_QOS = QoSProfile(
    depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
)
#: QoS of the latched state topic.
STATE_QOS = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
CLOCK_QOS = QoSProfile(
    depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
)


class PlayState(Enum):
    """Playback states (values as in ``gnc_msgs/PlaybackState``)."""

    PLAYING = PlaybackState.STATE_PLAYING
    PAUSED = PlaybackState.STATE_PAUSED
    STOPPED = PlaybackState.STATE_STOPPED
    FINISHED = PlaybackState.STATE_FINISHED


@dataclass(frozen=True)
class PlayerOptions:
    """Everything the player was asked to do (from its parameters).

    Attributes mirror the parameters in ``config/player.yaml``; times in seconds unless
    named ``_ns``.
    """

    bags: tuple[str, ...]
    rate: float = 1.0
    clock_hz: float = 0.0
    loop: bool = False
    start_offset: float = 0.0
    playback_duration: float = 0.0
    playback_until_ns: int = 0
    start_paused: bool = False
    delay: float = 0.0
    topics: tuple[str, ...] = ()
    exclude_topics: tuple[str, ...] = ()
    regex: str = ""
    exclude_regex: str = ""
    remap: tuple[str, ...] = ()
    qos_overrides_path: str = ""
    qos_depth: int = 100
    merge: bool = False
    max: bool = False
    max_in_flight: int = 64
    ackers: int = 1
    wait_for_ackers: bool = False
    ack_topic: str = "~/ack"
    ack_wait_timeout: float = 10.0
    ack_stall_timeout: float = 30.0
    wait_for_subscribers: int = 0
    subscriber_wait_timeout: float = 10.0
    read_ahead_batches: int = 64
    read_ahead_batch: int = 256
    progress: bool = True
    progress_period: float = 1.0
    state_period: float = 1.0
    control_timeout: float = 5.0
    drain_timeout: float = 5.0
    check_header_stamps: bool = True


@dataclass(frozen=True)
class OutputTopic:
    """A topic the player publishes.

    Attributes:
        name: name in the bag.
        output: name published on (after ``remap``; ROS remapping applies on top).
        info: the bag's topic description.
        msg_class: the rclpy message class.
        qos: the publisher's QoS.
        has_header: True when the message starts with a ``std_msgs/Header``.
    """

    name: str
    output: str
    info: TopicInfo
    msg_class: Any
    qos: QoSProfile
    has_header: bool


@dataclass(frozen=True)
class Segment:
    """A stretch of the timeline played with one time anchor: one bag, or all merged.

    Attributes:
        bags: indexes of the bags read.
        start_ns: first bag time played (inclusive).
        stop_ns: last bag time played (inclusive).
    """

    bags: tuple[int, ...]
    start_ns: int
    stop_ns: int

    @property
    def duration_ns(self) -> int:
        """Length in bag time."""
        return max(0, self.stop_ns - self.start_ns)


@dataclass(frozen=True)
class ReadAheadStats:
    """How the read-ahead kept up.

    Attributes:
        batches: batches handed to playback.
        messages: messages handed to playback.
        starved: times playback found the queue empty while the reader was still reading.
        starved_s: total time playback waited for the reader, s.
        read_s: time the reader thread spent reading (including waits on a full queue), s.
    """

    batches: int = 0
    messages: int = 0
    starved: int = 0
    starved_s: float = 0.0
    read_s: float = 0.0


_END = object()


class ReadAhead:
    """Read messages in a thread into a bounded queue of batches.

    Args:
        source: the message iterator (consumed in the reader thread).
        batches: queue capacity in batches.
        batch: messages per batch.
    """

    def __init__(self, source: Iterator[BagMessage], batches: int = 64, batch: int = 256) -> None:
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=max(1, batches))
        self._batch = max(1, batch)
        self._stop = threading.Event()
        self._current: list[BagMessage] = []
        self._index = 0
        self._done = False
        self._stats = {"batches": 0, "messages": 0, "starved": 0, "starved_s": 0.0, "read_s": 0.0}
        self.error: BaseException | None = None
        self.closed = False
        self._thread = threading.Thread(
            target=self._read, args=(source,), name="player-read-ahead", daemon=True
        )
        self._thread.start()

    def _put(self, item: Any) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _read(self, source: Iterator[BagMessage]) -> None:
        t0 = time.perf_counter()
        batch: list[BagMessage] = []
        size = self._batch
        try:
            for msg in source:
                batch.append(msg)
                if len(batch) >= size:
                    if not self._put(batch):
                        return
                    batch = []
            if batch:
                self._put(batch)
        except BaseException as exc:  # reported by the consumer
            self.error = exc
        finally:
            self._stats["read_s"] = time.perf_counter() - t0
            self._put(_END)

    def peek(self) -> BagMessage | None:
        """The next message without consuming it (None at the end); blocks for the reader."""
        if self._index < len(self._current):
            return self._current[self._index]
        if self._done:
            return None
        try:
            item = self._queue.get_nowait()
        except queue.Empty:
            t0 = time.perf_counter()
            item = self._queue.get()
            self._stats["starved"] += 1
            self._stats["starved_s"] += time.perf_counter() - t0
        if item is _END:
            self._done = True
            return None
        self._current, self._index = item, 0
        self._stats["batches"] += 1
        self._stats["messages"] += len(item)
        return self._current[0]

    def advance(self) -> None:
        """Consume the message :meth:`peek` returned."""
        self._index += 1

    def close(self) -> None:
        """Stop the reader thread and wait for it (idempotent)."""
        if self.closed:
            return
        self.closed = True
        self._stop.set()
        while self._thread.is_alive():
            with contextlib.suppress(queue.Empty):
                self._queue.get(timeout=0.05)
        self._thread.join()

    @property
    def stats(self) -> ReadAheadStats:
        """Counters so far."""
        s = self._stats
        return ReadAheadStats(
            int(s["batches"]), int(s["messages"]), int(s["starved"]), s["starved_s"], s["read_s"]
        )


# --- flow control: the downstream side ------------------------------------------------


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
    """

    def __init__(
        self,
        node: Node,
        topics: Sequence[str],
        every: int = 16,
        ack_topic: str = "/player/ack",
        auto_hello: bool = True,
    ) -> None:
        self._node = node
        self._pub = node.create_publisher(Ack, ack_topic, ACK_QOS)
        self._every = max(1, every)
        self._counts = dict.fromkeys(topics, 0)
        self._name = node.get_fully_qualified_name()
        # A steady clock: under use_sim_time a ROS-time timer would wait for a /clock that
        # only starts once the player plays, i.e. once it has heard this hello.
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self._timer: Any = (
            node.create_timer(0.05, self._greet, clock=steady) if auto_hello else None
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
        # A topic the bag lacks never gets a publisher: give up waiting for it after 1 s.
        if self._pub.get_subscription_count() == 0:
            return
        self._heard_ticks += 1
        # Matched, not only discovered: a restarted node's hello reopens the player's
        # window at once, and what is sent before the match would never reach it.
        subs = [sub for sub in self._node.subscriptions if sub.topic_name in self._counts]
        ready = self._heard_ticks > 20 or (
            all(self._node.count_publishers(topic) > 0 for topic in self._counts)
            and all(sub.get_publisher_count() > 0 for sub in subs)
        )
        if ready and self._timer is not None:
            self._timer.cancel()
            self._node.destroy_timer(self._timer)
            self._timer = None
            self.hello()

    @property
    def publisher(self) -> Any:
        """The ack publisher (to wait for the player to match it)."""
        return self._pub

    def _send(self, topic: str, count: int) -> None:
        self._acked[topic] = count
        self._pub.publish(ack_to_cdr(self._life, self._name, topic, count))

    def hello(self) -> None:
        """Announce every topic with count 0 (or the current count)."""
        for topic, count in self._counts.items():
            self._send(topic, count)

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


# --- the node -----------------------------------------------------------------------


def _string_array(node: Node, name: str, default: Sequence[str], description: str) -> list[str]:
    descriptor = ParameterDescriptor(description=description)
    if default:
        value = node.declare_parameter(name, list(default), descriptor).value
    else:
        value = node.declare_parameter(name, Parameter.Type.STRING_ARRAY, descriptor).value
    return [str(v) for v in (value or [])]


def _import_type(msgtype: str) -> Any:
    pkg, _, name = msgtype.replace("/msg/", "/").partition("/")
    module = importlib.import_module(f"{pkg}.msg")
    return getattr(module, name)


def _qos_from_override(entry: dict[str, Any], base: QoSProfile) -> QoSProfile:
    """A rosbag2-style QoS override entry applied on ``base``."""

    def duration(value: Any) -> Duration:
        if isinstance(value, dict):
            return Duration(seconds=int(value.get("sec", 0)), nanoseconds=int(value.get("nsec", 0)))
        return Duration(seconds=float(value))

    kwargs: dict[str, Any] = {
        "history": base.history,
        "depth": base.depth,
        "reliability": base.reliability,
        "durability": base.durability,
    }
    enums = {
        "history": HistoryPolicy,
        "reliability": ReliabilityPolicy,
        "durability": DurabilityPolicy,
        "liveliness": LivelinessPolicy,
    }
    for key, value in entry.items():
        if key in enums:
            try:
                kwargs[key] = enums[key][str(value).upper()]
            except KeyError as exc:
                raise ConfigError(f"QoS override {key}: unknown value {value!r}") from exc
        elif key == "depth":
            kwargs["depth"] = int(value)
        elif key in ("deadline", "lifespan", "liveliness_lease_duration"):
            kwargs[key] = duration(value)
        elif key == "avoid_ros_namespace_conventions":
            kwargs[key] = bool(value)
        else:
            raise ConfigError(f"QoS override: unknown key {key!r}")
    return QoSProfile(**kwargs)


def _stamp(ns: int) -> Time:
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def _fmt_time(ns: int) -> str:
    return datetime.fromtimestamp(ns / NS_PER_S, tz=UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3]


def _fmt_duration(s: float) -> str:
    if not math.isfinite(s) or s < 0:
        return "--:--"
    m, sec = divmod(round(s), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{sec:02d}"


@dataclass
class _Controls:
    """Requests from service handlers to the playback thread (guarded by a lock)."""

    paused: bool = False
    rate: float = 1.0
    stop: bool = False
    seek_ns: int | None = None
    steps: int = 0
    step_done: int = 0
    generation: int = 0
    done_event: threading.Event = field(default_factory=threading.Event)


class PlayerNode(Node):
    """Replay bags like ``ros2 bag play`` (see the module docstring and the README: The player).

    Args:
        bags: bag paths (override the ``bags`` parameter when given).
        node_name: node name (``player``).
        **kwargs: passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``...).

    Raises:
        ConfigError: bad parameters (regex, QoS overrides file, ranges).
        BagError: no bag could be opened at all.
    """

    def __init__(
        self, bags: Sequence[str | Path] | None = None, node_name: str = "player", **kwargs: Any
    ) -> None:
        super().__init__(node_name, **kwargs)
        self.options = self._declare(node_defaults("player"), bags)
        opts = self.options
        self.problems: list[BagError] = []
        self._problem_lock = threading.Lock()
        self._reported = 0
        self.bags: list[Bag] = []
        for path in opts.bags:
            try:
                self.bags.append(Bag.open(path, index=len(self.bags)))
            except BagError as exc:
                self.problems.append(exc)
        if not self.bags:
            why = "; ".join(str(p) for p in self.problems)
            raise BagError(f"no bag could be opened: {why}" if opts.bags else "no bag given")
        self.outputs = self._select_topics()
        #: Per topic: subscriptions whose QoS cannot match the publisher's (they get nothing).
        self.qos_incompatible: dict[str, int] = {}
        self._topic_pubs: dict[str, Any] = {
            name: self.create_publisher(
                out.msg_class,
                out.output,
                out.qos,
                event_callbacks=PublisherEventCallbacks(
                    incompatible_qos=self._incompatible_handler(name)
                ),
            )
            for name, out in self.outputs.items()
        }
        #: Best-effort topics: delivery can lose them, so --max does not wait for their acks
        #: (a lost message is never acknowledged); what each acker lost is in :meth:`delivery`.
        self.lossy = {
            n for n, o in self.outputs.items() if o.qos.reliability == ReliabilityPolicy.BEST_EFFORT
        }
        self.segments = self._timeline()
        self.messages_total = self._estimate_total()
        self._clock_pub = (
            self.create_publisher(Clock, "/clock", CLOCK_QOS) if opts.clock_hz > 0 else None
        )
        self._state_pub = self.create_publisher(PlaybackState, "~/state", STATE_QOS)

        # Flow control and waking: a hidden node spun by the playback thread only.
        flow_name = f"_{self.get_name()}_flow"
        self._flow = Node(
            flow_name,
            namespace=self.get_namespace(),
            context=self.context,
            parameter_overrides=without_type_description(),
        )
        # rclpy's EventsExecutor: ~10 % of a whole-graph replay is this thread's
        # spinning, and the SingleThreadedExecutor rebuilds its wait set in Python each time.
        self._flow_exec = events_executor(self.context)
        self._flow_exec.add_node(self._flow)
        self.ack_topic = self.resolve_topic_name(opts.ack_topic)
        self._ack_sub = self._flow.create_subscription(Ack, self.ack_topic, self._on_ack, ACK_QOS)
        self._acked: dict[str, dict[str, int]] = {}
        self._ack_base: dict[tuple[str, str], int] = {}
        self._life: dict[tuple[str, str], int] = {}  # acker incarnation (its start, ns)
        self._skip: dict[tuple[str, str], int] = {}  # sent but never processed (restarts)
        #: Ackers that came back (restarted): node, topic, sent and processed at the time.
        self.rejoins: list[dict[str, Any]] = []
        self._sent: dict[str, int] = dict.fromkeys(self.outputs, 0)
        self._out_of: dict[str, str] = {o.output: n for n, o in self.outputs.items()}

        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self._woken = False
        self._dirty = True  # controls changed since the playback thread last read them
        self._floor: dict[str, int] = {}  # per topic: the slowest acker's count
        self._floor_lock = threading.Lock()  # _floor is set by the ack and playback threads
        #: ackers left out of flow control after holding a window closed for
        #: ``ack_stall_timeout`` s: (topic, node) -> the count they were stuck at
        self.stalled: dict[tuple[str, str], int] = {}
        self._stall_watch: dict[str, tuple[int | None, float]] = {}  # topic: floor, since
        self._controls = _Controls(paused=opts.start_paused, rate=opts.rate)
        self.state = PlayState.PAUSED if opts.start_paused else PlayState.PLAYING
        self.messages_sent = 0
        self.position_ns = self.segments[0].start_ns if self.segments else 0
        self.done = threading.Event()
        #: completed with ``done``: an executor can spin until the end of the replay
        #: (``spin_until_future_complete``) instead of polling ``done``
        self.finished = Future()
        #: time.monotonic() when the first message went out (after the waits for
        #: subscribers and ackers: DDS discovery, other processes starting), None before
        self.play_started: float | None = None
        self._closing = threading.Event()
        self.read_ahead_stats = ReadAheadStats()
        self._last_stamp: dict[str, int] = {}

        for srv, name, cb in (
            (Trigger, "~/pause", self._srv_pause),
            (Trigger, "~/resume", self._srv_resume),
            (Trigger, "~/toggle_paused", self._srv_toggle),
            (Trigger, "~/stop", self._srv_stop),
            (IsPaused, "~/is_paused", self._srv_is_paused),
            (SetRate, "~/set_rate", self._srv_set_rate),
            (GetRate, "~/get_rate", self._srv_get_rate),
            (PlayNext, "~/play_next", self._srv_play_next),
            (Burst, "~/burst", self._srv_burst),
            (Seek, "~/seek", self._srv_seek),
        ):
            self.create_service(srv, name, cb)

        self._publish_state()
        self._thread = threading.Thread(target=self._play_guarded, name="player", daemon=True)
        self._ack_thread = threading.Thread(target=self._spin_acks, name="player-acks", daemon=True)
        self._ack_thread.start()
        self._thread.start()

    # --- set-up -----------------------------------------------------------------------

    def _declare(self, d: dict[str, Any], bags: Sequence[str | Path] | None) -> PlayerOptions:
        f = PlayerOptions.__dataclass_fields__

        def num(name: str, desc: str, low: float | None = None, high: float | None = None) -> Any:
            return declare(self, name, d.get(name, f[name].default), desc, low=low, high=high)

        bag_list = _string_array(self, "bags", d.get("bags", []), "bag paths to play")
        if bags is not None:
            bag_list = [str(b) for b in bags]
        opts = PlayerOptions(
            bags=tuple(bag_list),
            rate=num("rate", "playback rate (1 = real time; 0 = as fast as possible)", 0.0, 1e6),
            clock_hz=num("clock_hz", "publish /clock at this wall rate, Hz (0 = off)", 0.0, 1e4),
            loop=num("loop", "play again from the start when the end is reached"),
            start_offset=num("start_offset", "start this many s after the bag start", 0.0, 1e12),
            playback_duration=num(
                "playback_duration", "play this many s of bag time (0 = all)", 0.0, 1e12
            ),
            playback_until_ns=num(
                "playback_until_ns", "stop after this bag time, POSIX ns (0 = no limit)", 0, 2**62
            ),
            start_paused=num("start_paused", "start paused (resume with ~/resume)"),
            delay=num("delay", "wait this many s before playing", 0.0, 1e6),
            topics=tuple(_string_array(self, "topics", d.get("topics", []), "topics to play")),
            exclude_topics=tuple(
                _string_array(self, "exclude_topics", d.get("exclude_topics", []), "topics to skip")
            ),
            regex=num("regex", "play only topics matching this regular expression"),
            exclude_regex=num("exclude_regex", "skip topics matching this regular expression"),
            remap=tuple(
                _string_array(self, "remap", d.get("remap", []), "topic remaps 'from:=to'")
            ),
            qos_overrides_path=num("qos_overrides_path", "YAML file of per-topic QoS overrides"),
            qos_depth=num("qos_depth", "publisher history depth (keep last)", 1, 1_000_000),
            merge=num("merge", "merge several bags in time order (default: one after another)"),
            max=num("max", "as fast as downstream acks allow, losslessly (flow control)"),
            max_in_flight=num(
                "max_in_flight", "--max: unacknowledged messages per topic and acker", 1, 100_000
            ),
            ackers=num("ackers", "--max: ackers to wait for before playing", 0, 1000),
            wait_for_ackers=num(
                "wait_for_ackers", "wait for the ackers before playing without --max too"
            ),
            ack_topic=num("ack_topic", "topic of gnc_msgs/Ack flow-control acks"),
            ack_wait_timeout=num("ack_wait_timeout", "--max: how long to wait for ackers, s", 0.0),
            ack_stall_timeout=num(
                "ack_stall_timeout",
                "--max: an acker that holds the window closed this long (s of wall time) is "
                "left out of flow control and its losses reported; 0: wait for it forever",
                0.0,
            ),
            wait_for_subscribers=num(
                "wait_for_subscribers", "wait until each topic has this many subscribers", 0, 1000
            ),
            subscriber_wait_timeout=num(
                "subscriber_wait_timeout", "how long to wait for subscribers, s", 0.0
            ),
            read_ahead_batches=num("read_ahead_batches", "read-ahead queue, batches", 1, 100_000),
            read_ahead_batch=num("read_ahead_batch", "messages per read-ahead batch", 1, 100_000),
            progress=num("progress", "print a progress line on stderr"),
            progress_period=num("progress_period", "progress line period, s", 0.05, 3600.0),
            state_period=num("state_period", "republish ~/state every this many s", 0.05, 3600.0),
            control_timeout=num(
                "control_timeout", "how long a control service waits for playback, s", 0.0
            ),
            drain_timeout=num("drain_timeout", "at the end, wait this long for delivery, s", 0.0),
            check_header_stamps=num(
                "check_header_stamps", "report header stamps running backwards per topic"
            ),
        )
        for pattern in (opts.regex, opts.exclude_regex):
            try:
                re.compile(pattern)
            except re.error as exc:
                raise ConfigError(f"bad regular expression {pattern!r}: {exc}") from exc
        if opts.rate <= 0 and not opts.max:
            raise ConfigError("rate must be > 0 (use max for as fast as possible)")
        return opts

    def _problem(self, message: str, where: str = "") -> None:
        with self._problem_lock:
            self.problems.append(BagError(message, where))

    def _select_topics(self) -> dict[str, OutputTopic]:
        opts = self.options
        remaps: dict[str, str] = {}
        for rule in opts.remap:
            src, sep, dst = rule.partition(":=")
            if not sep or not src or not dst:
                raise ConfigError(f"bad remap {rule!r}: use from:=to")
            remaps[src] = dst
        overrides: dict[str, Any] = {}
        if opts.qos_overrides_path:
            try:
                loaded = yaml.safe_load(Path(opts.qos_overrides_path).read_text()) or {}
            except (OSError, yaml.YAMLError) as exc:
                raise ConfigError(f"cannot read QoS overrides: {exc}") from exc
            if not isinstance(loaded, dict):
                raise ConfigError(f"{opts.qos_overrides_path}: not a mapping of topic -> QoS")
            overrides = loaded
        include = set(opts.topics)
        exclude = set(opts.exclude_topics)
        rx = re.compile(opts.regex) if opts.regex else None
        xrx = re.compile(opts.exclude_regex) if opts.exclude_regex else None
        outputs: dict[str, OutputTopic] = {}
        for bag in self.bags:
            for info in bag.info.topics:
                name = info.name
                if include and name not in include:
                    continue
                if rx is not None and not rx.search(name):
                    continue
                if name in exclude or (xrx is not None and xrx.search(name)):
                    continue
                if name in outputs:
                    if outputs[name].info.msgtype != info.msgtype:
                        self._problem(
                            f"type {info.msgtype} differs from {outputs[name].info.msgtype} "
                            "of an earlier bag; topic skipped in this bag",
                            f"{bag.info.path}: {name}",
                        )
                    continue
                try:
                    cls = _import_type(info.msgtype)
                except (ImportError, AttributeError, ValueError):
                    how = "definition embedded" if info.definition else "no definition embedded"
                    self._problem(
                        f"type {info.msgtype} not installed for rclpy ({how}); topic skipped",
                        f"{bag.info.path}: {name}",
                    )
                    continue
                qos = self._adapt_qos(info)
                entry = overrides.get(name, overrides.get(remaps.get(name, name)))
                if entry is not None:
                    if not isinstance(entry, dict):
                        raise ConfigError(f"QoS override for {name}: not a mapping")
                    qos = _qos_from_override(entry, qos)
                fields = list(cls.get_fields_and_field_types().items())
                has_header = bool(fields) and fields[0][1] == "std_msgs/Header"
                outputs[name] = OutputTopic(
                    name, remaps.get(name, name), info, cls, qos, has_header
                )
        for name in include - set(outputs):
            if not any(b.info.topic(name) for b in self.bags):
                self._problem("requested topic is in no bag", name)
        return outputs

    def _adapt_qos(self, info: TopicInfo) -> QoSProfile:
        """Reliable unless every recorded publisher was best effort; latched if all were."""
        offered = info.offered_qos
        reliable = not offered or any(q.reliability != "best_effort" for q in offered)
        latched = bool(offered) and all(q.durability == "transient_local" for q in offered)
        depth = self.options.qos_depth
        if self.options.max:
            depth = max(depth, self.options.max_in_flight + 1)
        return QoSProfile(
            depth=depth,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )

    def _timeline(self) -> list[Segment]:
        opts = self.options
        live = [b for b in self.bags if b.info.message_count]
        groups = [tuple(b.index for b in live)] if opts.merge else [(b.index,) for b in live]
        segments = []
        for group in groups:
            if not group:
                continue
            start = min(self.bags[i].info.start_ns for i in group)
            end = max(self.bags[i].info.end_ns for i in group)
            lo = start + round(opts.start_offset * NS_PER_S)
            hi = end
            if opts.playback_duration > 0:
                hi = min(hi, lo + round(opts.playback_duration * NS_PER_S))
            if opts.playback_until_ns > 0:
                hi = min(hi, opts.playback_until_ns)
            if lo <= hi:
                segments.append(Segment(group, lo, hi))
        return segments

    def _estimate_total(self) -> int:
        """Selected messages (exact for whole bags; scaled by time for a window)."""
        total = 0.0
        for seg in self.segments:
            for i in seg.bags:
                info = self.bags[i].info
                n = sum(t.count for t in info.topics if t.name in self.outputs)
                span = info.end_ns - info.start_ns
                overlap = min(seg.stop_ns, info.end_ns) - max(seg.start_ns, info.start_ns)
                total += n if span <= 0 or overlap >= span else n * max(0, overlap) / span
        return round(total)

    def _stream(self, seg: Segment, start_ns: int) -> Iterator[BagMessage]:
        topics = list(self.outputs)
        streams = [
            self.bags[i].messages(topics, start=start_ns, stop=seg.stop_ns + 1) for i in seg.bags
        ]
        return merge(streams)

    # --- flow control -------------------------------------------------------------------

    def _on_ack(self, msg: Ack) -> None:
        topic = self._out_of.get(msg.topic, msg.topic if msg.topic in self._sent else "")
        if not topic:
            return
        node = msg.node or "?"
        per = self._acked.setdefault(topic, {})
        key = (topic, node)
        life = int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec)
        known = self._life.get(key, life)
        if life < known:
            return  # a late ack of an incarnation that has since been restarted
        if node not in per and not any(node in p for p in self._acked.values()):
            # A late joiner cannot have received what was sent before it: start it there.
            # (A node already acking other topics is no late joiner: its hellos come in a
            # burst, and what it missed of this topic before its hello is a loss.)
            self._ack_base[key] = max(0, self._sent[topic] - int(msg.count))
        elif life > known:
            # Restarted (from its checkpoint's counts, or from 0): what was sent since that
            # state was never processed. Flow control skips it (the window reopens); the
            # counts keep the gap, so delivery() reports it.
            lineage = int(msg.count) + self._ack_base.get(key, 0)
            self._skip[key] = max(0, self._sent[topic] - lineage)
            self.rejoins.append(
                {
                    "node": node,
                    "topic": msg.topic,
                    "sent": self._sent[topic],
                    "processed": lineage,
                }
            )
            self.get_logger().warning(
                f"{node} came back on {msg.topic}: {self._skip[key]} of {self._sent[topic]} "
                "message(s) sent were not processed by it"
            )
        self._life[key] = life
        per[node] = int(msg.count) + self._ack_base.get(key, 0)
        self._set_floor(topic)
        self._wake()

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

    def _check_stall(self, topic: str, now: float) -> None:
        """Called while ``topic``'s window is closed: leave out the ackers holding it
        after ``ack_stall_timeout`` s without progress (alive but stuck: no restart comes)."""
        timeout = self.options.ack_stall_timeout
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
                    f"{node} acknowledged nothing of {self.outputs[topic].output} for "
                    f"{now - since:.0f} s (at {count} of {self._sent[topic]}): left out of flow "
                    "control; what it misses is reported",
                    "flow control",
                )
        self._stall_watch.pop(topic, None)
        self._set_floor(topic)

    def _incompatible_handler(self, name: str) -> Callable[[Any], None]:
        def on_event(event: Any) -> None:
            self.qos_incompatible[name] = int(event.total_count)
            self.get_logger().warning(
                f"{self.outputs[name].output}: {event.total_count} subscription(s) with a QoS "
                f"incompatible with the player's ({event.last_policy_kind.name}): "
                "they receive nothing"
            )
            self._wake()

        return on_event

    def delivery(self) -> dict[str, tuple[int, dict[str, int]]]:
        """Per output topic: messages sent, and what each acker acknowledged processing."""
        out: dict[str, tuple[int, dict[str, int]]] = {}
        for name, out_topic in ((n, o.output) for n, o in self.outputs.items()):
            out[out_topic] = (self._sent[name], dict(self._acked.get(name, {})))
        return out

    def _ackers_matched(self) -> bool:
        """Every topic's publisher is matched to at least as many subscriptions as nodes
        announced acking it (graph discovery runs ahead of matching: without this the
        first messages could go to a subscription not yet connected)."""
        for name, pub in self._topic_pubs.items():
            matched = pub.get_subscription_count() + self.qos_incompatible.get(name, 0)
            if matched < len(self._acked.get(name, {})):
                return False
        return True

    def ackers_known(self) -> set[str]:
        """Names of the downstream nodes that have acknowledged something."""
        return {node for per in self._acked.values() for node in per}

    def _window_open(self, topic: str) -> bool:
        if topic in self.lossy:
            return True
        floor = self._floor.get(topic)
        return floor is None or self._sent[topic] - floor < self.options.max_in_flight

    def _spin_acks(self) -> None:
        """Ack thread: the hidden flow node's executor, independent of the graph's.

        It runs until the node is destroyed, so the final acknowledgements that arrive
        after the last message was sent still count (see :meth:`delivery`).
        """
        try:
            while self.context.ok() and not self._closing.is_set():
                self._flow_exec.spin_once(timeout_sec=0.1)
        except Exception:  # context shut down under us
            pass

    # --- services (executor thread): post requests, wake the playback thread ---------

    def _wake(self) -> None:
        with self._cv:
            self._woken = True
            self._dirty = True
            self._cv.notify_all()

    def _set_paused(self, paused: bool) -> None:
        with self._lock:
            self._controls.paused = paused
        self._wake()

    def _srv_pause(self, _req: Any, res: Any) -> Any:
        self._set_paused(True)
        res.success, res.message = True, "paused"
        return res

    def _srv_resume(self, _req: Any, res: Any) -> Any:
        self._set_paused(False)
        res.success, res.message = True, "playing"
        return res

    def _srv_toggle(self, _req: Any, res: Any) -> Any:
        with self._lock:
            paused = not self._controls.paused
        self._set_paused(paused)
        res.success, res.message = True, "paused" if paused else "playing"
        return res

    def _srv_stop(self, _req: Any, res: Any) -> Any:
        with self._lock:
            self._controls.stop = True
        self._wake()
        res.success, res.message = True, "stopped"
        return res

    def _srv_is_paused(self, _req: Any, res: Any) -> Any:
        with self._lock:
            res.paused = self._controls.paused
        return res

    def _srv_set_rate(self, req: Any, res: Any) -> Any:
        rate = float(req.rate)
        if not (rate > 0 and math.isfinite(rate)):
            res.success = False
            return res
        with self._lock:
            self._controls.rate = rate
        self._wake()
        res.success = True
        return res

    def _srv_get_rate(self, _req: Any, res: Any) -> Any:
        with self._lock:
            res.rate = self._controls.rate
        return res

    def _request(self, **changes: Any) -> int:
        """Post a step/seek request, wait (bounded) for the playback thread to finish it."""
        with self._lock:
            c = self._controls
            for key, value in changes.items():
                setattr(c, key, value)
            c.step_done = 0
            c.done_event.clear()
            event = c.done_event
            self._dirty = True
        self._wake()
        event.wait(self.options.control_timeout)
        with self._lock:
            return self._controls.step_done

    def _srv_play_next(self, _req: Any, res: Any) -> Any:
        with self._lock:
            paused = self._controls.paused and not self.done.is_set()
        res.success = paused and self._request(steps=1) == 1
        return res

    def _srv_burst(self, req: Any, res: Any) -> Any:
        with self._lock:
            paused = self._controls.paused and not self.done.is_set()
        n = int(req.num_messages)
        res.actually_burst = self._request(steps=n) if paused and n > 0 else 0
        return res

    def _srv_seek(self, req: Any, res: Any) -> Any:
        if self.done.is_set() or not self.segments:
            res.success = False
            return res
        target = int(req.time.sec) * NS_PER_S + int(req.time.nanosec)
        self._request(seek_ns=target)
        res.success = True
        return res

    # --- state, clock, progress --------------------------------------------------------

    def _publish_state(self) -> None:
        msg = PlaybackState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.state = self.state.value
        with self._lock:
            msg.rate = 0.0 if self.options.max else self._controls.rate
        msg.position = _stamp(self.position_ns)
        if self.segments:
            msg.start = _stamp(min(s.start_ns for s in self.segments))
            msg.end = _stamp(max(s.stop_ns for s in self.segments))
        msg.messages_sent = self.messages_sent
        msg.messages_total = self.messages_total
        msg.bag = ",".join(str(b.info.path) for b in self.bags)
        self._state_pub.publish(msg)

    def _publish_clock(self, ns: int) -> None:
        if self._clock_pub is not None:
            msg = Clock()
            msg.clock = _stamp(ns)
            self._clock_pub.publish(msg)

    def _report_problems(self) -> None:
        """Log problems found since the last call (bags report while streaming)."""
        found: list[BagError] = []
        for bag in self.bags:
            found.extend(bag.problems)
        with self._problem_lock:
            for p in found:
                if all(p is not q for q in self.problems):
                    self.problems.append(p)
            new = self.problems[self._reported :]
            self._reported = len(self.problems)
        for p in new:
            if is_damage(p):
                self.get_logger().warning(str(p))
            else:
                self.get_logger().info(str(p))

    @property
    def damaged(self) -> bool:
        """True when any problem means damaged or partial input."""
        self._report_problems()
        return any(is_damage(p) for p in self.problems)

    # --- playback thread ----------------------------------------------------------------

    def _play_guarded(self) -> None:
        try:
            self._play()
        except BaseException as exc:  # never die silently
            self._problem(f"playback failed: {exc!r}")
            self.state = PlayState.STOPPED
        finally:
            self._report_problems()
            with contextlib.suppress(Exception):  # context already shut down
                self._publish_state()
            with self._lock:
                self._controls.done_event.set()
            self.done.set()
            with contextlib.suppress(Exception):  # ends a spin waiting for it (any thread)
                self.finished.set_result(True)

    def _wait(self, timeout: float) -> None:
        """Sleep until an ack, a control or ``timeout`` (s); never a busy loop."""
        with self._cv:
            if not self._woken and timeout > 0:
                self._cv.wait(timeout)
            self._woken = False

    def _wait_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not cond():
            with self._lock:
                if self._controls.stop:
                    return False
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self._wait(min(left, 0.1))
        return True

    def _play(self) -> None:
        opts = self.options
        if opts.delay > 0:
            self._wait_until(lambda: False, opts.delay)
        if opts.wait_for_subscribers > 0:
            pubs = list(self._topic_pubs.values())
            if not self._wait_until(
                lambda: all(p.get_subscription_count() >= opts.wait_for_subscribers for p in pubs),
                opts.subscriber_wait_timeout,
            ):
                self.get_logger().warning("not every topic has its subscribers; playing anyway")
        # Under --max the ackers are the flow control; at a rate, waiting for them keeps a
        # node that is not up yet (its own process) from missing the start of the bag.
        wait = (opts.max or opts.wait_for_ackers) and opts.ackers > 0
        if wait and not self._wait_until(
            lambda: len(self.ackers_known()) >= opts.ackers, opts.ack_wait_timeout
        ):
            self.get_logger().warning(
                f"{len(self.ackers_known())} of {opts.ackers} acker(s) on "
                f"{self.ack_topic} after {opts.ack_wait_timeout:.1f} s; playing anyway"
            )
        if wait and not self._wait_until(self._ackers_matched, opts.ack_wait_timeout):
            self.get_logger().warning(
                "not every acker's subscription is matched to its topic; playing anyway"
            )
        if not self.segments:
            self.state = PlayState.FINISHED
            return
        self.play_started = time.monotonic()
        self._loop()
        # Let reliable delivery finish before anyone tears the process down.
        deadline = time.monotonic() + opts.drain_timeout
        for pub in self._topic_pubs.values():
            left = deadline - time.monotonic()
            if left <= 0:
                break
            pub.wait_for_all_acked(Duration(seconds=left))

    def _loop(self) -> None:
        opts = self.options
        pubs = self._topic_pubs
        sent = self._sent
        window = opts.max
        check = opts.check_header_stamps
        headers = {n for n, o in self.outputs.items() if o.has_header}
        seg_index = 0
        seg = self.segments[0]
        reader = ReadAhead(
            self._stream(seg, seg.start_ns), opts.read_ahead_batches, opts.read_ahead_batch
        )
        now = time.monotonic()
        anchor_wall, anchor_bag = now, seg.start_ns
        with self._lock:
            paused, rate = self._controls.paused, self._controls.rate
        new_paused, new_rate = paused, rate
        stop, seek, steps = False, None, 0
        self._dirty = True
        self.state = PlayState.PAUSED if paused else PlayState.PLAYING
        self._publish_clock(seg.start_ns)
        clock_period = 1.0 / opts.clock_hz if opts.clock_hz > 0 else math.inf
        next_clock = now + clock_period
        next_state = now + opts.state_period
        progress = _Progress(self, opts.progress, opts.progress_period)
        done_before = 0  # bag time (ns) of segments finished, for % done
        total_ns = sum(s.duration_ns for s in self.segments)
        stats_acc = ReadAheadStats()
        last_bag = -1

        def bag_now() -> int:
            if paused or window:
                return self.position_ns
            t = anchor_bag + int((time.monotonic() - anchor_wall) * rate * NS_PER_S)
            return min(t, nxt.timestamp if nxt is not None else seg.stop_ns)

        try:
            while True:
                nxt = reader.peek()
                if reader.error is not None:
                    self._problem(
                        f"reading stopped: {reader.error}", str(self.bags[seg.bags[0]].info.path)
                    )
                    reader.error = None
                # --- controls (read only when a handler changed something) ---
                if self._dirty:
                    with self._lock:
                        c = self._controls
                        stop, seek, steps = c.stop, c.seek_ns, c.steps
                        new_paused, new_rate = c.paused, c.rate
                        c.seek_ns = None
                        self._dirty = steps > 0
                if stop:
                    self.state = PlayState.STOPPED
                    with self._lock:
                        self._controls.done_event.set()
                    return
                if new_rate != rate:
                    anchor_bag, anchor_wall = bag_now(), time.monotonic()
                    rate = new_rate
                    self._publish_state()
                if new_paused != paused:
                    if new_paused:
                        self.position_ns = bag_now() if not window else self.position_ns
                    else:
                        anchor_bag, anchor_wall = self.position_ns, time.monotonic()
                    paused = new_paused
                    self.state = PlayState.PAUSED if paused else PlayState.PLAYING
                    self._publish_state()
                if seek is not None:
                    seek_to, seek = seek, None
                    stats_acc = _add(stats_acc, reader.stats)
                    reader.close()
                    seg_index = next(
                        (k for k, s in enumerate(self.segments) if s.stop_ns >= seek_to),
                        len(self.segments) - 1,
                    )
                    seg = self.segments[seg_index]
                    done_before = sum(s.duration_ns for s in self.segments[:seg_index])
                    target = min(max(seek_to, seg.start_ns), seg.stop_ns)
                    reader = ReadAhead(
                        self._stream(seg, target), opts.read_ahead_batches, opts.read_ahead_batch
                    )
                    self.position_ns = anchor_bag = target
                    anchor_wall = time.monotonic()
                    self._last_stamp.clear()
                    self._publish_clock(target)
                    self._publish_state()
                    with self._lock:
                        self._controls.done_event.set()
                    continue
                now = time.monotonic()
                if now >= next_clock:
                    self._publish_clock(bag_now())
                    next_clock = now + clock_period
                if now >= next_state:
                    self._report_problems()
                    self._publish_state()
                    next_state = now + opts.state_period
                progress.tick(
                    now,
                    self.position_ns,
                    done_before + self.position_ns - seg.start_ns,
                    total_ns,
                    paused,
                )
                # --- end of a segment ---
                if nxt is None:
                    if steps:
                        with self._lock:
                            self._controls.steps = 0
                            self._controls.done_event.set()
                    self._publish_clock(seg.stop_ns)
                    self.position_ns = max(self.position_ns, seg.start_ns)
                    stats_acc = _add(stats_acc, reader.stats)
                    reader.close()
                    seg_index += 1
                    done_before += seg.duration_ns
                    if seg_index >= len(self.segments):
                        if not opts.loop:
                            self.state = PlayState.FINISHED
                            progress.tick(math.inf, self.position_ns, total_ns, total_ns, False)
                            progress.close()
                            return
                        seg_index, done_before = 0, 0
                    seg = self.segments[seg_index]
                    reader = ReadAhead(
                        self._stream(seg, seg.start_ns),
                        opts.read_ahead_batches,
                        opts.read_ahead_batch,
                    )
                    anchor_bag, anchor_wall = seg.start_ns, time.monotonic()
                    self._last_stamp.clear()
                    continue
                # --- when may the next message go? ---
                topic = nxt.topic
                stepping = steps > 0
                if paused and not stepping:
                    self._wait(min(next_clock, next_state, progress.next_at) - now)
                    continue
                if not (window or stepping):
                    due = anchor_wall + (nxt.timestamp - anchor_bag) / (rate * NS_PER_S)
                    if due > now:
                        self._wait(min(due, next_clock, next_state, progress.next_at) - now)
                        continue
                if window and not self._window_open(topic):
                    self._check_stall(topic, now)
                    wake = min(next_clock, next_state, progress.next_at)
                    if self.options.ack_stall_timeout > 0:
                        wake = min(wake, now + self.options.ack_stall_timeout)
                    self._wait(wake - now)
                    continue
                # --- publish ---
                data = nxt.data
                reader.advance()
                if len(data) < 4:
                    self._problem(
                        f"message of {len(data)} byte(s) cannot be CDR; skipped",
                        f"{self.bags[nxt.bag].info.path}: {topic} message #{nxt.position} "
                        f"(t={nxt.timestamp} ns)",
                    )
                    continue
                if check and topic in headers:
                    self._check_stamp(nxt)
                if nxt.bag != last_bag and last_bag >= 0 and nxt.timestamp < self.position_ns:
                    self.get_logger().info(
                        f"time jumps back {(self.position_ns - nxt.timestamp) / NS_PER_S:.3f} s "
                        f"into {self.bags[nxt.bag].info.path}"
                    )
                last_bag = nxt.bag
                pubs[topic].publish(data)
                sent[topic] += 1
                self.messages_sent += 1
                self.position_ns = nxt.timestamp
                if window and self._clock_pub is not None and now >= next_clock:
                    self._publish_clock(nxt.timestamp)
                    next_clock = now + clock_period
                if stepping:
                    with self._lock:
                        c = self._controls
                        c.steps -= 1
                        c.step_done += 1
                        if c.steps <= 0:
                            c.steps = 0
                            c.done_event.set()
                        steps = c.steps
                        self._dirty = True
                    if paused:
                        anchor_bag, anchor_wall = nxt.timestamp, time.monotonic()
        finally:
            if not reader.closed:
                stats_acc = _add(stats_acc, reader.stats)
                reader.close()
            self.read_ahead_stats = stats_acc

    def _check_stamp(self, msg: BagMessage) -> None:
        data = msg.data
        fmt = "<iI" if data[1] == 1 else ">iI"
        try:
            sec, nsec = struct.unpack_from(fmt, data, 4)
        except struct.error:
            return
        stamp = sec * NS_PER_S + nsec
        last = self._last_stamp.get(msg.topic)
        self._last_stamp[msg.topic] = stamp
        if last is not None and stamp < last:
            self._problem(
                f"header stamp runs backwards by {(last - stamp) / NS_PER_S:.6f} s",
                f"{self.bags[msg.bag].info.path}: {msg.topic} message #{msg.position} "
                f"(t={msg.timestamp} ns)",
            )

    def destroy_node(self) -> None:
        """Stop playback, join the threads, then destroy the hidden flow node and this."""
        with self._lock:
            self._controls.stop = True
        self._wake()
        self._thread.join(timeout=10.0)
        self._closing.set()
        self._ack_thread.join(timeout=10.0)
        self._flow_exec.remove_node(self._flow)
        self._flow.destroy_node()
        self._flow_exec.shutdown()
        super().destroy_node()


def _add(a: ReadAheadStats, b: ReadAheadStats) -> ReadAheadStats:
    return ReadAheadStats(
        a.batches + b.batches,
        a.messages + b.messages,
        a.starved + b.starved,
        a.starved_s + b.starved_s,
        a.read_s + b.read_s,
    )


class _Progress:
    """The progress line: sim time, % done, msg/s, ETA, × real time (stderr)."""

    def __init__(self, player: PlayerNode, enabled: bool, period: float) -> None:
        self._player = player
        self._enabled = enabled
        self._period = period
        self._tty = sys.stderr.isatty()
        now = time.monotonic()
        self.next_at = now + period if enabled else math.inf
        self._last = (now, player.messages_sent, 0)
        self._printed = False

    def tick(self, now: float, position_ns: int, done_ns: int, total_ns: int, paused: bool) -> None:
        if not self._enabled or now < self.next_at:
            return
        wall = time.monotonic()
        t0, n0, d0 = self._last
        dt = max(wall - t0, 1e-9)
        sent = self._player.messages_sent
        rate = (sent - n0) / dt
        speed = (done_ns - d0) / NS_PER_S / dt
        pct = 100.0 * done_ns / total_ns if total_ns > 0 else 100.0
        eta = (total_ns - done_ns) / NS_PER_S / speed if speed > 0 else math.inf
        line = (
            f"[player] {_fmt_time(position_ns)}  {min(pct, 100.0):5.1f}%  "
            f"{rate:8.0f} msg/s  ETA {_fmt_duration(eta)}  x{speed:.2f} real time"
            f"{'  [paused]' if paused else ''}"
        )
        if self._tty:
            sys.stderr.write("\r" + line.ljust(100))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()
        self._printed = True
        self._last = (wall, sent, done_ns)
        self.next_at = wall + self._period

    def close(self) -> None:
        if self._printed and self._tty:
            sys.stderr.write("\n")
            sys.stderr.flush()


# --- CLI ----------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gnc-replay play`` (rosbag2 names where they exist)."""
    a = parser.add_argument
    a("bags", nargs="*", help="bag directories or bare .mcap/.db3 files")
    a("-i", "--input", action="append", default=[], help="another bag (repeatable)")
    a("-r", "--rate", type=float, help="playback rate (default 1)")
    a("--clock", nargs="?", type=float, const=40.0, help="publish /clock at HZ (default 40)")
    a("-l", "--loop", action="store_true", default=None, help="loop playback")
    a("--start-offset", type=float, help="start this many s into the bag")
    a("--playback-duration", type=float, help="play this many s of bag time")
    a("--playback-until-sec", type=float, help="stop after this bag time (POSIX s)")
    a("--playback-until-nsec", type=int, help="stop after this bag time (POSIX ns)")
    a("--start-paused", action="store_true", default=None, help="start paused")
    a("-d", "--delay", type=float, help="wait this many s before playing")
    a("--topics", nargs="+", help="play only these topics")
    a("--exclude-topics", nargs="+", help="skip these topics")
    a("-e", "--regex", help="play only topics matching this regular expression")
    a("-x", "--exclude-regex", help="skip topics matching this regular expression")
    a("-m", "--remap", nargs="+", help="remap topics: from:=to ...")
    a("--qos-profile-overrides-path", help="YAML file of per-topic QoS overrides")
    a("--merge", action="store_true", default=None, help="merge several bags in time order")
    a("--max", action="store_true", default=None, help="as fast as acks allow, losslessly")
    a("--max-in-flight", type=int, help="--max: unacknowledged messages per topic (64)")
    a("--ackers", type=int, help="--max: ackers to wait for (1)")
    a(
        "--ack-stall-timeout",
        type=float,
        help="--max: leave out an acker stuck this many s (30; 0: wait forever)",
    )
    a(
        "--wait-for-ackers",
        action="store_true",
        default=None,
        help="wait for the ackers without --max too",
    )
    a("--wait-for-subscribers", type=int, help="wait until each topic has N subscribers")
    a("--read-ahead-queue-size", type=int, help="read-ahead queue, batches")
    a("--no-progress", action="store_true", help="no progress line")
    a("--executor", choices=("events", "single"), default="events", help="rclpy executor")
    a("--network", action="store_true", help="use the real network (see README)")
    a("--ros-args", nargs=argparse.REMAINDER, dest="ros_args_tail", help="ROS arguments")


def _overrides(args: argparse.Namespace) -> list[Parameter]:
    values: dict[str, Any] = {}
    bags = [*args.bags, *args.input]
    if bags:
        values["bags"] = bags
    simple = {
        "rate": "rate",
        "clock": "clock_hz",
        "loop": "loop",
        "start_offset": "start_offset",
        "playback_duration": "playback_duration",
        "start_paused": "start_paused",
        "delay": "delay",
        "regex": "regex",
        "exclude_regex": "exclude_regex",
        "qos_profile_overrides_path": "qos_overrides_path",
        "merge": "merge",
        "max": "max",
        "max_in_flight": "max_in_flight",
        "ackers": "ackers",
        "wait_for_ackers": "wait_for_ackers",
        "ack_stall_timeout": "ack_stall_timeout",
        "wait_for_subscribers": "wait_for_subscribers",
        "read_ahead_queue_size": "read_ahead_batches",
    }
    for arg, param in simple.items():
        value = getattr(args, arg)
        if value is not None:
            values[param] = value
    for arg in ("topics", "exclude_topics", "remap"):
        if getattr(args, arg):
            values[arg] = list(getattr(args, arg))
    if args.playback_until_nsec is not None:
        values["playback_until_ns"] = int(args.playback_until_nsec)
    elif args.playback_until_sec is not None:
        values["playback_until_ns"] = round(args.playback_until_sec * NS_PER_S)
    if args.no_progress:
        values["progress"] = False
    return [Parameter(k, value=v) for k, v in values.items()]


def exit_code(player: PlayerNode) -> int:
    """0 clean, 3 damaged or partial input, 1 nothing played."""
    if player.messages_sent == 0:
        return 1
    return 3 if player.damaged else 0


def run(args: argparse.Namespace) -> int:
    """``gnc-replay play``: play until finished or stopped; return the exit code."""
    import rclpy
    from rclpy.utilities import ok

    from gnc_replay import rosenv

    rosenv.configure(network=True if args.network else None)
    ros_args = list(getattr(args, "ros_args", None) or [])
    tail = getattr(args, "ros_args_tail", None)
    if tail is not None:
        ros_args = ["--ros-args", *tail, *ros_args]
    elif ros_args and "--ros-args" not in ros_args:
        print(f"gnc-replay play: unrecognized arguments: {' '.join(ros_args)}", file=sys.stderr)
        return 2
    rclpy.init(args=["gnc-replay", *ros_args])
    player: PlayerNode | None = None
    executor: Any = None
    try:
        try:
            player = PlayerNode(parameter_overrides=_overrides(args))
        except ConfigError as exc:
            print(f"gnc-replay play: {exc}", file=sys.stderr)
            return 2
        except BagError as exc:
            print(f"gnc-replay play: {exc}", file=sys.stderr)
            return 1
        events = args.executor == "events"
        executor = events_executor(None) if events else SingleThreadedExecutor()
        executor.add_node(player)
        while not player.done.is_set():
            executor.spin_once(timeout_sec=0.1)
        code = exit_code(player)
        damage = [p for p in player.problems if is_damage(p)]
        if code == 1:
            reason = str(damage[0]) if damage else "no message selected or readable"
            print(f"gnc-replay play: nothing played: {reason}", file=sys.stderr)
        elif code == 3:
            print(
                f"gnc-replay play: input damaged or partial ({len(damage)} problem(s)); "
                f"first: {damage[0]}",
                file=sys.stderr,
            )
        return code
    finally:
        if executor is not None and player is not None:
            executor.remove_node(player)
        if player is not None:
            player.destroy_node()
        if executor is not None:
            executor.shutdown()
        if ok():
            rclpy.shutdown()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gnc_replay.nodes.player BAG ...`` (same as ``gnc-replay play``)."""
    from gnc_replay.cli import main as cli_main

    return cli_main(["play", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
