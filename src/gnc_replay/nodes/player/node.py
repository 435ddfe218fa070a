"""The player node: the project's ``ros2 bag play``, with lossless ``--max`` and a progress line.

Design (see docs/player.md):

* The bag's serialized CDR bytes are published as they are (``Publisher.publish(bytes)``);
  only a message's header stamp is peeked at, to report stamps running backwards.
* At a rate a **read-ahead thread** fills a bounded queue with batches of messages
  (:class:`~gnc_replay.nodes.player.read_ahead.ReadAhead`); it counts how often and how
  long playback waited for it. Under ``--max`` the thread that publishes reads each batch
  itself (:class:`~gnc_replay.nodes.player.read_ahead.InlineRead`: a second busy Python
  thread costs the publisher more than the reading, through the GIL).
* A **playback thread** owns timing, pacing and flow control; a
  :class:`~gnc_replay.nodes.player.clock.PlaybackClock` says when each message is due.
  The thread sleeps on a condition until the next message is due, an ack arrives or a
  control wakes it, so it never busy-spins and never needs the graph's executor to be
  idle. At a rate, acks arrive on a hidden ``<name>_flow`` node spun by an executor of its
  own: the player plays with nobody spinning it. The node itself (services, state,
  parameters) can live on any executor beside other nodes; service handlers only post
  requests.
* ``--max``: as fast as possible, with at most ``max_in_flight`` messages per topic not yet
  acknowledged by each downstream acker (``gnc_msgs/Ack`` on ``/player/ack``, cumulative
  per-topic counts; :class:`~gnc_replay.nodes.flow.Acknowledger` is the cheap client side,
  :class:`~gnc_replay.nodes.player.acks.AckLedger` the player's). The ack subscription is
  then the node's own, and its callback publishes on up to the window (:meth:`PlayerNode.
  _pump`) on the thread of the executor that spins the node (which must be spun: the CLI,
  ``run`` and the tests' harness do), while the playback thread sleeps; the playback
  thread still does every turn that is not a plain "publish the next one" (controls,
  ``~/state``, stalls, plain subscribers' DDS window, segment ends).

The playback thread's steps (each under a screen, from :meth:`PlayerNode._loop` down) stay
here beside the ROS side they drive (publishers, ``/clock``, ``~/state``, services): the
module is longer than the ~600-line guide, but one turn of the loop reads in one place.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum
from pathlib import Path
from typing import Any

from builtin_interfaces.msg import Time
from gnc_msgs.msg import Ack, PlaybackState
from rclpy._rclpy_pybind11 import RCLError
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from rosbag2_interfaces.srv import (
    Burst,
    GetRate,
    IsPaused,
    Pause,
    Play,
    PlayNext,
    Resume,
    Seek,
    SetRate,
    Stop,
    TogglePaused,
)
from rosgraph_msgs.msg import Clock

from gnc_replay.errors import BagError
from gnc_replay.io.bag import Bag, BagMessage, is_damage
from gnc_replay.nodes import common
from gnc_replay.nodes.cdr import ack_from_cdr
from gnc_replay.nodes.common import events_executor, without_type_description
from gnc_replay.nodes.flow import ACK_QOS
from gnc_replay.nodes.player.acks import AckLedger, plain_subscribers, short_queues
from gnc_replay.nodes.player.clock import NS_PER_S, PlaybackClock
from gnc_replay.nodes.player.controls import Controls, rate_refusal
from gnc_replay.nodes.player.options import CLOCK_TOPIC, declare_options
from gnc_replay.nodes.player.progress import Progress
from gnc_replay.nodes.player.read_ahead import (
    InlineRead,
    ReadAhead,
    ReadAheadStats,
    Reader,
    Segment,
    estimate_total,
    segment_batches,
    timeline,
)
from gnc_replay.nodes.player.stamps import StampWatch
from gnc_replay.nodes.player.topics import create_publishers, player_problem, select_topics
from gnc_replay.params import node_defaults

#: QoS of the latched state topic (reliable, transient local, the last one).
STATE_QOS = common.event_qos(1)
#: ``--max``, a topic with subscriptions that do not ack: messages DDS may have not yet
#: acknowledged (well below the 5000 samples a Fast DDS keep-all history holds by default).
DDS_WINDOW = 1000
#: ``--max``: messages published in one go between two turns of the loop (see _burst).
BURST = 32
#: ``--max``: how long an ack's callback waits for the playback thread's turn to end, s
#: (a turn publishes at most a burst; one that waits for DDS or the storage takes longer).
PUMP_WAIT_S = 0.01
#: What discovery calls a node it has not named yet.
UNNAMED = "_NODE_NAME_UNKNOWN_"
CLOCK_QOS = QoSProfile(
    depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
)


class PlayState(Enum):
    """Playback states (values as in ``gnc_msgs/PlaybackState``)."""

    PLAYING = PlaybackState.STATE_PLAYING
    PAUSED = PlaybackState.STATE_PAUSED
    STOPPED = PlaybackState.STATE_STOPPED
    FINISHED = PlaybackState.STATE_FINISHED


@dataclass(slots=True)
class _Run:
    """The playback loop's state (playback thread only).

    Attributes:
        seg: the segment playing, ``segments[seg_index]``.
        reader: its read-ahead.
        clock: bag time for pacing (unused under ``--max``, whose rate may be 0).
        rate: the rate last applied (0 under ``--max`` unless set).
        new_paused, new_rate, stop, seek, steps: the controls last read.
        nxt: the next message (None at the end of the segment).
        window: ``--max`` flow control instead of pacing.
        headers: topics whose messages start with a header (stamps checked).
        next_clock, next_state: wall time of the next ``/clock`` and ``~/state``, s.
        done_before: bag time of the segments finished, ns (for % done).
        stats: read-ahead counters of the readers closed.
        last_bag: bag of the last message published (-1 before).
        late_s: at a rate, how late the last message went out (wall s after it was due).
        warned_queues: ``--max`` topics already warned about for a short subscriber queue.
        plain: ``--max`` topics with subscriptions that do not ack (held by DDS acks).
        dds_mark: per plain topic, messages sent when DDS last had every one acknowledged.
        dds_since: per plain topic held by DDS, since when (wall s).
        unsent: a message the ack callback could not publish (a full cache): the next
            turn sends it first.
    """

    seg_index: int
    seg: Segment
    reader: Reader
    clock: PlaybackClock
    rate: float
    new_paused: bool
    new_rate: float
    window: bool
    headers: set[str]
    clock_period: float
    next_clock: float
    next_state: float
    progress: Progress
    total_ns: int
    nxt: BagMessage | None = None
    stop: bool = False
    seek: int | None = None
    steps: int = 0
    done_before: int = 0
    stats: ReadAheadStats = field(default_factory=ReadAheadStats)
    last_bag: int = -1
    late_s: float = 0.0
    warned_queues: set[str] = field(default_factory=set)
    plain: set[str] = field(default_factory=set)
    dds_mark: dict[str, int] = field(default_factory=dict)
    dds_since: dict[str, float] = field(default_factory=dict)
    unsent: BagMessage | None = None


def _ns(t: Any) -> int:
    """A ``builtin_interfaces`` Time or Duration as ns."""
    return int(t.sec) * NS_PER_S + int(t.nanosec)


#: What builtin_interfaces/Time holds (int32 s): bag time beyond saturates (reported once).
TIME_RANGE_NS = (-(2**31) * NS_PER_S, 2**31 * NS_PER_S - 1)


def _stamp(ns: int) -> Time:
    sec, nanosec = divmod(min(max(int(ns), TIME_RANGE_NS[0]), TIME_RANGE_NS[1]), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


class PlayerNode(Node):
    """Replay bags like ``ros2 bag play`` (see the module docstring and docs/player.md).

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
        self.options = declare_options(self, node_defaults("player"), bags)
        opts = self.options
        self.problems: list[BagError] = []
        self._problem_lock = threading.Lock()
        self._reported = 0
        self.bags = self._open_bags()
        self.outputs = select_topics(self.bags, opts, self._problem)
        #: Per topic: subscriptions whose QoS cannot match the publisher's (they get nothing).
        self.qos_incompatible: dict[str, int] = {}
        self._topic_pubs: dict[str, Any] = create_publishers(
            self,
            self.outputs,
            self._problem,
            lambda name: PublisherEventCallbacks(incompatible_qos=self._incompatible_handler(name)),
        )
        #: per topic, the publisher's handle (``_burst`` publishes the bag's bytes on it)
        self._handles = {name: pub.handle for name, pub in self._topic_pubs.items()}
        #: Best-effort topics: delivery can lose them, so --max does not wait for their acks
        #: (a lost message is never acknowledged); what each acker lost is in :meth:`delivery`.
        self.lossy = {
            n for n, o in self.outputs.items() if o.qos.reliability == ReliabilityPolicy.BEST_EFFORT
        }
        self.segments = timeline(self.bags, opts)
        if self.segments and not (
            TIME_RANGE_NS[0] <= min(g.start_ns for g in self.segments)
            and max(g.stop_ns for g in self.segments) <= TIME_RANGE_NS[1]
        ):
            self._problem(
                "bag time outside builtin_interfaces/Time (int32 s: 1901-12-13 to 2038-01-19); "
                "/clock and ~/state saturate, messages play unchanged"
            )
        self.messages_total = estimate_total(self.bags, self.segments, self.outputs)
        self._clock_pub = (
            self.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS) if opts.publishes_clock else None
        )
        #: Bag topics whose messages each send /clock first (``--clock-topics[-all]``).
        self._clock_topics = (
            set(self.outputs)
            if opts.clock_topics_all
            else set(opts.clock_topics) & set(self.outputs)
        )
        self._state_pub = self.create_publisher(PlaybackState, "~/state", STATE_QOS)
        self._acks = AckLedger(
            {n: o.output for n, o in self.outputs.items()},
            self.lossy,
            opts.max_in_flight,
            opts.ack_stall_timeout,
            self._problem,
            self.get_logger().warning,
        )
        #: Ackers that came back (restarted): node, topic, sent and processed at the time.
        self.rejoins = self._acks.rejoins
        #: ackers left out of flow control after holding a window closed for
        #: ``ack_stall_timeout`` s: (topic, node) -> the count they were stuck at
        self.stalled = self._acks.stalled
        #: Held by the playback thread except while it waits; the ack callback publishes
        #: under ``--max`` only when it gets it at once (see :meth:`_pump`).
        self._turn_lock = threading.Lock()
        self._pump_run: _Run | None = None  # the --max run the ack callback may publish on
        self._flow: Node | None = None
        self._create_ack_subscription()

        self._controls = Controls(paused=opts.start_paused, rate=opts.rate)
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
        self._stamps = StampWatch()
        self._play_lock = threading.Lock()
        self._create_services()

        self._publish_state()
        self._thread = threading.Thread(target=self._play_guarded, name="player", daemon=True)
        self._ack_thread: threading.Thread | None = None
        if self._flow is not None:
            self._ack_thread = threading.Thread(
                target=self._spin_acks, name="player-acks", daemon=True
            )
            self._ack_thread.start()
        self._thread.start()

    # --- set-up -----------------------------------------------------------------------

    def _open_bags(self) -> list[Bag]:
        """Every bag that opens (the others are problems).

        Raises:
            BagError: none opened.
        """
        bags: list[Bag] = []
        for path in self.options.bags:
            try:
                bags.append(Bag.open(path, index=len(bags), storage=self.options.storage))
            except BagError as exc:
                self.problems.append(exc)
        if not bags:
            why = "; ".join(str(p) for p in self.problems)
            raise BagError(
                f"no bag could be opened: {why}" if self.options.bags else "no bag given"
            )
        return bags

    def _create_ack_subscription(self) -> None:
        """The ack subscription: under ``--max`` this node's own (its callback publishes,
        see :meth:`_pump`); at a rate on a hidden node spun by the ack thread only, so the
        player plays with nobody spinning it."""
        self.ack_topic = self.resolve_topic_name(self.options.ack_topic)
        owner: Node = self
        if not self.options.max:
            self._flow = owner = Node(
                f"_{self.get_name()}_flow",
                namespace=self.get_namespace(),
                context=self.context,
                parameter_overrides=without_type_description(),
            )
            # rclpy's EventsExecutor: ~10 % of a whole-graph replay is this thread's
            # spinning; the SingleThreadedExecutor rebuilds its wait set in Python each time.
            self._flow_exec = events_executor(self.context)
            self._flow_exec.add_node(self._flow)
        # Raw: the ack's four fields are read from its CDR, without a message object.
        self._ack_sub = owner.create_subscription(
            Ack, self.ack_topic, self._on_ack, ACK_QOS, raw=True
        )

    def _create_services(self) -> None:
        for srv, name, cb in (
            (Pause, "~/pause", self._srv_pause),
            (Resume, "~/resume", self._srv_resume),
            (TogglePaused, "~/toggle_paused", self._srv_toggle),
            (Stop, "~/stop", self._srv_stop),
            (Play, "~/play", self._srv_play),
            (IsPaused, "~/is_paused", self._srv_is_paused),
            (SetRate, "~/set_rate", self._srv_set_rate),
            (GetRate, "~/get_rate", self._srv_get_rate),
            (PlayNext, "~/play_next", self._srv_play_next),
            (Burst, "~/burst", self._srv_burst),
            (Seek, "~/seek", self._srv_seek),
        ):
            self.create_service(srv, name, cb)

    def _problem(self, message: str, where: str = "") -> None:
        with self._problem_lock:
            self.problems.append(BagError(message, where))

    def _read_ahead(self, seg: Segment, start_ns: int) -> Reader:
        """A reader of ``seg`` from bag time ``start_ns`` on (in a thread, or inline)."""
        opts = self.options
        batches = segment_batches(
            self.bags, seg, start_ns, list(self.outputs), opts.read_ahead_batch
        )
        thread = opts.read_ahead_thread
        if thread == "off" or (thread == "auto" and opts.max):
            return InlineRead(batches)
        return ReadAhead(batches, opts.read_ahead_batches)

    # --- flow control -------------------------------------------------------------------

    def _on_ack(self, data: bytes) -> None:
        try:
            life, node, topic, count = ack_from_cdr(data)
        except ValueError:  # not little-endian, or malformed: what rclpy makes of it
            try:
                msg = deserialize_message(data, Ack)
            except Exception:  # a broken ack is one lost ack (the next one covers it)
                return
            life, node, topic, count = _ns(msg.header.stamp), msg.node, msg.topic, msg.count
        if self._acks.on_ack(topic, node, life, int(count)):
            self._pump()

    def _pump(self) -> None:
        """An ack counted: under ``--max``, publish on from here (the executor's thread)
        while the window is open, as :meth:`_burst` does, instead of waking the playback
        thread (a hand-off per ack costs more CPU than the publishing). Only when nothing
        but "the next message" is to be done; otherwise, or when a turn is needed after (the
        end of the batch in hand, a control, a topic held by DDS acks), the playback thread
        is woken.

        When the playback thread is in a turn, this waits for the turn's end (up to
        :data:`PUMP_WAIT_S`, then it is woken instead): waking it for every ack that finds
        it busy kept it publishing, beside the executor, as long as acks kept coming (on
        two idle cores the two threads then pass the GIL back and forth per message).
        """
        run = self._pump_run
        if run is None or not self._turn_lock.acquire(timeout=PUMP_WAIT_S):
            self._controls.notify()
            return
        try:
            if run is not self._pump_run or run.steps or run.clock.is_paused:
                handoff = True
            else:
                limit = max(BURST, self.options.max_in_flight)
                handoff = self._burst(run, time.monotonic(), limit)
        finally:
            self._turn_lock.release()
        if handoff:
            self._controls.notify()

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
        return self._acks.delivery()

    def _ackers_matched(self) -> bool:
        """Every topic's publisher is matched to at least as many subscriptions as nodes
        announced acking it (graph discovery runs ahead of matching: without this the
        first messages could go to a subscription not yet connected)."""
        for name, pub in self._topic_pubs.items():
            matched = pub.get_subscription_count() + self.qos_incompatible.get(name, 0)
            if matched < self._acks.ackers_of(name):
                return False
        return True

    def ackers_known(self) -> set[str]:
        """Names of the downstream nodes that have acknowledged something."""
        return self._acks.ackers_known()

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

    # --- controls: services (executor thread) and keyboard post requests -------------

    def _wake(self) -> None:
        self._controls.wake()

    @property
    def paused(self) -> bool:
        """Pause asked for (by a service, the keyboard or ``start_paused``)."""
        return self._controls.paused

    @property
    def rate(self) -> float:
        """Playback rate asked for."""
        return self._controls.rate

    def toggle_paused(self) -> bool:
        """Pause if playing, play if paused; returns True when that is pause."""
        return self._controls.toggle_paused()

    def set_rate(self, rate: float) -> bool:
        """Ask for playback rate ``rate``; False (logged, nothing changed) unless it is in
        :data:`~gnc_replay.nodes.player.controls.RATE_RANGE`."""
        ok = self._controls.set_rate(rate)
        if ok:
            self.get_logger().info(f"rate {rate:g}")
        else:
            self.get_logger().warning(str(rate_refusal(float(rate))))
        return ok

    def play_next(self) -> bool:
        """Publish the next message while paused; False when not paused or at the end."""
        timeout = self.options.control_timeout
        return self._steppable() and self._controls.request(timeout, steps=1) == 1

    def _request(self, **changes: Any) -> int:
        """A service handler's step or seek request, waited for (``control_timeout``);
        under ``--max`` the acks meanwhile are taken here (:meth:`_take_acks`)."""
        poll = self._take_acks if self._flow is None else None
        return self._controls.request(self.options.control_timeout, poll, **changes)

    def _take_acks(self) -> None:
        """``--max``, in a handler waiting for the playback thread: take the acks the
        handler's executor cannot deliver meanwhile (the ack subscription and the services
        share the node's mutually exclusive callback group: nothing else takes them)."""
        handle = self._ack_sub.handle
        while True:
            with handle:
                taken = handle.take_message(Ack, True)
            if taken is None:
                return
            self._on_ack(taken[0])

    def _srv_pause(self, _req: Any, res: Any) -> Any:
        self._controls.set_paused(True)
        return res

    def _srv_resume(self, _req: Any, res: Any) -> Any:
        self._controls.set_paused(False)
        return res

    def _srv_toggle(self, _req: Any, res: Any) -> Any:
        self.toggle_paused()
        return res

    def _srv_stop(self, _req: Any, res: Any) -> Any:
        self._controls.stop()
        return res

    def _srv_is_paused(self, _req: Any, res: Any) -> Any:
        res.paused = self._controls.paused
        return res

    def _srv_set_rate(self, req: Any, res: Any) -> Any:
        res.success = self.set_rate(req.rate)
        return res

    def _srv_get_rate(self, _req: Any, res: Any) -> Any:
        res.rate = self._controls.rate
        return res

    def _steppable(self) -> bool:
        return self._controls.paused and not self.done.is_set()

    def _srv_play_next(self, _req: Any, res: Any) -> Any:
        res.success = self._steppable() and self._request(steps=1) == 1
        return res

    def _srv_burst(self, req: Any, res: Any) -> Any:
        n = int(req.num_messages)
        steppable = self._steppable()
        res.actually_burst = self._request(steps=n) if steppable and n > 0 else 0
        return res

    def _srv_seek(self, req: Any, res: Any) -> Any:
        if self.done.is_set() or not self.segments:
            res.success = False
            return res
        self._request(seek_ns=_ns(req.time))
        res.success = True
        return res

    def _srv_play(self, req: Any, res: Any) -> Any:
        """rosbag2's ``~/play``: a new playback of the same bags with the request's window
        (start offset from the bag start; a duration or end of 0 means none); False while
        a playback runs."""
        with self._play_lock:
            if not self.done.is_set() or self._closing.is_set():
                res.success = False
                return res
            offset = _ns(req.start_offset)
            if offset < 0:
                res.success = False
                return res
            opts = replace(
                self.options,
                start_offset=offset / NS_PER_S,
                playback_duration=max(0, _ns(req.playback_duration)) / NS_PER_S,
                playback_until_ns=max(0, _ns(req.playback_until_timestamp)),
            )
            self.options = opts
            self.segments = timeline(self.bags, opts)
            self.messages_total = estimate_total(self.bags, self.segments, self.outputs)
            self.position_ns = self.segments[0].start_ns if self.segments else 0
            self._controls.restart()
            self.state = PlayState.PAUSED if self._controls.paused else PlayState.PLAYING
            self.done.clear()
            self.finished = Future()
            self._thread = threading.Thread(target=self._play_guarded, name="player", daemon=True)
            self._thread.start()
        res.success = True
        return res

    # --- state, clock, progress --------------------------------------------------------

    def _publish_state(self) -> None:
        msg = PlaybackState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.state = self.state.value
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
            found.extend(p for p in bag.problems if player_problem(p, bag, self.outputs))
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
            self._controls.release()
            self.done.set()
            with contextlib.suppress(Exception):  # ends a spin waiting for it (any thread)
                self.finished.set_result(True)

    def _wait_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not cond():
            if self._controls.stopped:
                return False
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self._controls.wait(min(left, 0.1))
        return True

    def _play(self) -> None:
        if not self.segments:
            self._wait_to_start()
            self.state = PlayState.FINISHED
            return
        # Reading starts before the waits (as rosbag2 fills its queue before playing): the
        # first batches are in hand when the first message goes.
        first = self.segments[0]
        reader = self._read_ahead(first, first.start_ns)
        try:
            reader.peek_ready()  # an inline reader's first batch, read before the waits too
            self._wait_to_start()
        except BaseException:
            reader.close()
            raise
        self.play_started = time.monotonic()
        self._loop(reader)
        self._drain()

    def _drain(self) -> None:
        """Let reliable delivery finish before anyone tears the process down (rosbag2's
        ``--wait-for-all-acked``); a subscription still missing messages after
        ``drain_timeout`` is a problem (they may be lost)."""
        deadline = time.monotonic() + self.options.drain_timeout
        now = Duration(seconds=0)
        for name, pub in self._topic_pubs.items():
            if name in self.lossy:
                continue
            # Polled: a blocking wait holds the GIL, so a subscriber in this process
            # could not take what fills its cache meanwhile.
            while not pub.wait_for_all_acked(now) and time.monotonic() < deadline:
                time.sleep(0.002)
            if not pub.wait_for_all_acked(now):
                self._problem(
                    f"{self.outputs[name].output}: a reliable subscription had not received "
                    f"every message {self.options.drain_timeout:.1f} s after the last one "
                    "(drain_timeout): it may have lost some",
                    "delivery",
                )

    def _wait_to_start(self) -> None:
        """The ``delay``, then the waits for subscribers and ackers (each bounded)."""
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
        # A node counts once heard: one that acks no topic played (none of its topics is
        # in the bag, or selected) is up, and the bag has nothing to wait for it on.
        wait = (opts.max or opts.wait_for_ackers) and opts.ackers > 0
        if wait and not self._wait_until(
            lambda: len(self._acks.ackers_heard()) >= opts.ackers, opts.ack_wait_timeout
        ):
            self.get_logger().warning(
                f"{len(self._acks.ackers_heard())} of {opts.ackers} acker(s) on "
                f"{self.ack_topic} after {opts.ack_wait_timeout:.1f} s; playing anyway"
            )
        idle = sorted(self._acks.ackers_heard() - self.ackers_known())
        if wait and idle:
            self.get_logger().info(
                f"{', '.join(idle)}: none of the topics it acknowledges is played; not waited for"
            )
        if wait and not self._wait_until(self._ackers_matched, opts.ack_wait_timeout):
            self.get_logger().warning(
                "not every acker's subscription is matched to its topic; playing anyway"
            )

    # --- the playback loop: one turn per message sent or wait -------------------------

    def _loop(self, reader: Reader) -> None:
        """Play the segments until the end (or a stop) from ``reader`` (the first
        segment's); one :meth:`_turn` at a time."""
        try:
            run = self._start_run(reader)
        except BaseException:
            reader.close()
            raise
        self._turn_lock.acquire()
        if run.window:
            self._pump_run = run
        try:
            while not self._turn(run):
                pass
            if run.window:
                self._watch_subscribers(run, final=True)
            self._report_pace(run)
        finally:
            for text, where in self._stamps.take_summary():
                self._problem(text, where)
            self._pump_run = None
            self._turn_lock.release()
            if not run.reader.closed:
                run.stats = run.stats + run.reader.stats
                run.reader.close()
            self.read_ahead_stats = run.stats

    def _start_run(self, reader: Reader) -> _Run:
        """The loop's state at the start of the first segment, read by ``reader`` (clock,
        schedule)."""
        opts = self.options
        seg = self.segments[0]
        paused, rate = self._controls.paused, self._controls.rate
        # Under --max the rate may be 0: the clock then runs at 1 and paces nothing.
        clock = PlaybackClock(seg.start_ns, rate if rate > 0 else 1.0, paused)
        now = time.monotonic()
        self._controls.dirty = True
        self.state = PlayState.PAUSED if paused else PlayState.PLAYING
        self._publish_clock(seg.start_ns)
        clock_period = 1.0 / opts.clock_hz if opts.clock_hz > 0 else math.inf
        run = _Run(
            seg_index=0,
            seg=seg,
            reader=reader,
            clock=clock,
            rate=rate,
            new_paused=paused,
            new_rate=rate,
            window=opts.max,
            headers={n for n, o in self.outputs.items() if o.has_header}
            if opts.check_header_stamps
            else set(),
            clock_period=clock_period,
            next_clock=now + clock_period,
            next_state=now + opts.state_period,
            progress=Progress(lambda: self.messages_sent, opts.progress, opts.progress_period),
            total_ns=sum(s.duration_ns for s in self.segments),
        )
        if run.window:
            self._watch_subscribers(run, start=True)
        return run

    def _turn(self, run: _Run) -> bool:
        """Read the controls, then publish the next message or wait for it (its time, an
        ack, a control). Returns True when playback is over (finished or stopped)."""
        if run.unsent is not None:
            nxt, run.unsent = run.unsent, None
            if self._send(nxt.topic, nxt.data):
                self._sent(run, nxt, time.monotonic())
        run.nxt = self._peek(run)
        if self._controls.dirty:
            run.stop, run.seek, run.steps, run.new_paused, run.new_rate = self._controls.take()
        if run.stop:
            self.state = PlayState.STOPPED
            self._controls.release()
            return True
        if run.new_rate != run.rate:
            self._apply_rate(run)
        if run.new_paused != run.clock.is_paused:
            self._apply_pause(run)
        if run.seek is not None:
            self._seek(run, run.seek)
            return False
        now = time.monotonic()
        self._tick(run, now)
        if run.nxt is None:
            return self._next_segment(run)
        if self._may_publish(run, run.nxt, now):
            self._publish(run, run.nxt, now)
            if run.window and not run.steps:
                self._burst(run, now)
        return False

    def _burst(self, run: _Run, now: float, limit: int = BURST) -> bool:
        """``--max``: publish on from the batch in hand while the window is open, up to
        ``limit`` messages, without a whole turn per message.

        Stops at anything a turn must see: a control, a topic held by DDS acks, the end of
        what the read-ahead has ready (the next turn waits for it and reports reading
        errors), a message DDS refused, a closed window. ``/clock``, ``~/state`` and the
        progress line wait at most one burst.

        This loop is the player's cost per message under ``--max`` (run on the executor's
        thread beside the subscribers, see :meth:`_pump`), so the usual message (bytes, of
        the bag played last, no ``/clock`` to send) is published here in a few lines, each
        topic's window is read once per burst, and the rest goes through :meth:`_publish`:
        one function, longer than the guide, to keep those calls out of it.

        Returns:
            True when a turn is needed next (anything but a closed window stopped it).
        """
        controls, reader, sent, room = self._controls, run.reader, self._acks.sent, self._acks.room
        headers, check, handles = run.headers, self._stamps.check, self._handles
        special, clock = self._clock_topics, self._clock_pub is not None
        executor = threading.current_thread() is not self._thread
        if run.plain:  # a topic held by DDS acks: a turn decides (run.plain is the turn's)
            return True
        free: dict[str, int] = {}
        while limit > 0:
            batch, k = reader.ready()
            if not batch:
                return True
            end = min(len(batch), k + limit)
            limit -= end - k
            try:
                while k < end:
                    nxt = batch[k]
                    if controls.dirty:
                        return True
                    topic, data = nxt.topic, nxt.data
                    left = free.get(topic)
                    if left is None:
                        left = room(topic)
                    if left <= 0:
                        return False
                    free[topic] = left - 1
                    k += 1
                    if (
                        nxt.bag != run.last_bag
                        or type(data) is not bytes
                        or len(data) < 4
                        or topic in special
                        or (clock and now >= run.next_clock)
                    ):
                        reader.consumed_to(k - 1)
                        self._publish(run, nxt, now)
                        if run.unsent is not None:
                            return True
                        continue
                    if topic in headers and (step := check(topic, data)) is not None:
                        self._report_backwards(nxt, step)
                    handle = handles[topic]
                    try:
                        with handle:
                            handle.publish_raw(data)
                    except RCLError:
                        if executor:
                            run.unsent = nxt  # the playback thread keeps trying (_turn)
                            return True
                        if not self._send(topic, data):
                            continue
                    sent[topic] += 1
                    self.messages_sent += 1
                    self.position_ns = nxt.timestamp
            finally:
                reader.consumed_to(k)
        return True

    def _peek(self, run: _Run) -> BagMessage | None:
        """The next message; a reading error becomes a problem (playback goes on)."""
        nxt = run.reader.peek()
        if run.reader.error is not None:
            self._problem(
                f"reading stopped: {run.reader.error}", str(self.bags[run.seg.bags[0]].info.path)
            )
            run.reader.error = None
        # The clock never runs past a message not yet published (a late playback).
        run.clock.hold_at(nxt.timestamp if nxt is not None else run.seg.stop_ns)
        return nxt

    def _bag_now(self, run: _Run) -> int:
        """Bag time now, ns: where playback stands when paused or under ``--max``."""
        if run.clock.is_paused or run.window:
            return self.position_ns
        return run.clock.now()

    def _apply_rate(self, run: _Run) -> None:
        """A new rate asked for: bag time goes on from where it is, at that rate."""
        run.rate = run.new_rate
        if not run.window:  # --max is not paced
            run.clock.set_rate(run.rate)
        self._publish_state()

    def _apply_pause(self, run: _Run) -> None:
        """Pause (bag time stops where it is) or resume from the last message played."""
        clock = run.clock
        if run.new_paused:
            clock.pause()
            if not run.window:
                self.position_ns = clock.now()
        else:
            clock.jump(self.position_ns)  # resume where the last message played
            clock.resume()
        self.state = PlayState.PAUSED if clock.is_paused else PlayState.PLAYING
        self._publish_state()

    def _seek(self, run: _Run, seek_to: int) -> None:
        """Restart reading at bag time ``seek_to`` (clamped into the segment holding it)."""
        run.seek = None
        run.stats = run.stats + run.reader.stats
        run.reader.close()
        run.seg_index = next(
            (k for k, s in enumerate(self.segments) if s.stop_ns >= seek_to),
            len(self.segments) - 1,
        )
        seg = run.seg = self.segments[run.seg_index]
        run.done_before = sum(s.duration_ns for s in self.segments[: run.seg_index])
        target = min(max(seek_to, seg.start_ns), seg.stop_ns)
        run.reader = self._read_ahead(seg, target)
        self.position_ns = target
        run.clock.jump(target)
        self._stamps.clear()
        self._publish_clock(target)
        self._publish_state()
        self._controls.release()

    def _tick(self, run: _Run, now: float) -> None:
        """``/clock``, ``~/state`` and the progress line when each is due at ``now``."""
        if now >= run.next_clock:
            self._publish_clock(self._bag_now(run))
            run.next_clock = now + run.clock_period
        if now >= run.next_state:
            self._report_problems()
            self._publish_state()
            if run.window:
                self._watch_subscribers(run)
            run.next_state = now + self.options.state_period
        run.progress.tick(
            now,
            self.position_ns,
            run.done_before + self.position_ns - run.seg.start_ns,
            run.total_ns,
            run.clock.is_paused,
        )

    def _next_segment(self, run: _Run) -> bool:
        """At the end of a segment: open the next one (or the first again under ``loop``).
        Returns True when there is none (playback finished)."""
        if run.steps:
            self._controls.end_steps()
        self._publish_clock(run.seg.stop_ns)
        self.position_ns = max(self.position_ns, run.seg.start_ns)
        run.stats = run.stats + run.reader.stats
        run.reader.close()
        run.seg_index += 1
        run.done_before += run.seg.duration_ns
        if run.seg_index >= len(self.segments):
            if not self.options.loop:
                self.state = PlayState.FINISHED
                run.progress.tick(math.inf, self.position_ns, run.total_ns, run.total_ns, False)
                run.progress.close()
                return True
            run.seg_index, run.done_before = 0, 0
        run.seg = self.segments[run.seg_index]
        run.reader = self._read_ahead(run.seg, run.seg.start_ns)
        run.clock.jump(run.seg.start_ns)
        self._stamps.clear()
        return False

    def _may_publish(self, run: _Run, nxt: BagMessage, now: float) -> bool:
        """True when ``nxt`` may go now; otherwise wait for the earliest reason to look
        again (its time, an ack, a control, the next ``/clock``, state or progress line)."""
        stepping = run.steps > 0
        if run.clock.is_paused and not stepping:
            self._idle(min(run.next_clock, run.next_state, run.progress.next_at) - now)
            return False
        if not (run.window or stepping):
            due = run.clock.due(nxt.timestamp)
            if due > now:
                self._idle(min(due, run.next_clock, run.next_state, run.progress.next_at) - now)
                return False
        # Acks hold the window in every mode: at a rate the graph may be slower than the
        # schedule; the replay then falls behind instead of overrunning its queues.
        if not self._acks.is_open(nxt.topic):
            self._acks.check_stall(nxt.topic, now)
            wake = min(run.next_clock, run.next_state, run.progress.next_at)
            if self.options.ack_stall_timeout > 0:
                wake = min(wake, now + self.options.ack_stall_timeout)
            self._idle(wake - now)
            return False
        if run.plain and nxt.topic in run.plain and not self._dds_open(run, nxt.topic):
            self._idle(0.0005)
            return False
        return True

    def _idle(self, timeout: float) -> None:
        """The playback thread waits (up to ``timeout`` s): the turn lock is free meanwhile,
        so an ack's callback may publish (:meth:`_pump`)."""
        self._turn_lock.release()
        try:
            self._controls.wait(timeout)
        finally:
            self._turn_lock.acquire()

    def _publish(self, run: _Run, nxt: BagMessage, now: float) -> None:
        """Publish ``nxt`` (a message too short for CDR is skipped and reported)."""
        topic = nxt.topic
        data = nxt.data
        run.reader.advance()
        if len(data) < 4:
            self._problem(
                f"message of {len(data)} byte(s) cannot be CDR; skipped",
                f"{self.bags[nxt.bag].info.path}: {topic} message #{nxt.position} "
                f"(t={nxt.timestamp} ns)",
            )
            return
        if topic in run.headers:
            self._check_stamp(nxt)
        if nxt.bag != run.last_bag and run.last_bag >= 0 and nxt.timestamp < self.position_ns:
            self.get_logger().info(
                f"time jumps back {(self.position_ns - nxt.timestamp) / NS_PER_S:.3f} s "
                f"into {self.bags[nxt.bag].info.path}"
            )
        run.last_bag = nxt.bag
        if topic in self._clock_topics:  # rosbag2: /clock just before the message
            self._publish_clock(nxt.timestamp)
        if threading.current_thread() is self._thread:
            if not self._send(topic, data):
                return
        elif not self._send_once(topic, data):
            run.unsent = nxt  # a full cache: the playback thread keeps trying, not the executor
            return
        self._sent(run, nxt, now)

    def _sent(self, run: _Run, nxt: BagMessage, now: float) -> None:
        """The bookkeeping of a message published."""
        topic = nxt.topic
        if not run.window:
            run.late_s = now - run.clock.due(nxt.timestamp)
        self._acks.sent[topic] += 1
        self.messages_sent += 1
        self.position_ns = nxt.timestamp
        if run.window and self._clock_pub is not None and now >= run.next_clock:
            self._publish_clock(nxt.timestamp)
            run.next_clock = now + run.clock_period
        if run.steps > 0:
            self._count_step(run, nxt)

    def _send(self, topic: str, data: bytes) -> bool:
        """Publish ``data``; while a reliable subscriber's cache is full, keep trying.

        Under ``--max`` the topics keep all history, so DDS blocks a publish (for its
        ``max_blocking_time``, then fails) until every reliable subscription has room:
        subscribers that do not ack slow the player instead of losing messages. Returns
        False when playback stopped meanwhile, or when nothing was taken for
        ``ack_stall_timeout`` s (the message is dropped and reported).
        """
        if self._send_once(topic, data):
            return True
        pub = self._topic_pubs[topic]
        since = time.monotonic()
        timeout = self.options.ack_stall_timeout
        while not self._controls.stopped:
            try:
                pub.publish(data)
                return True
            except RCLError:
                if timeout > 0 and time.monotonic() - since > timeout:
                    self._problem(
                        f"{self.outputs[topic].output}: a reliable subscription took nothing "
                        f"for {timeout:.0f} s (its cache stayed full): message dropped",
                        "back-pressure",
                    )
                    return False
                self._controls.wait(0.001)  # DDS blocked up to max_blocking_time already
        return False

    def _send_once(self, topic: str, data: bytes) -> bool:
        """Publish ``data``; False when DDS refused it (a reliable subscriber's full cache)."""
        pub = self._topic_pubs[topic]
        try:
            if type(data) is bytes:  # rclpy's publish() without its Python type checks
                handle = pub.handle
                with handle:
                    handle.publish_raw(data)
            else:
                pub.publish(data)
            return True
        except RCLError:
            return False

    def _watch_subscribers(self, run: _Run, final: bool = False, start: bool = False) -> None:
        """Under ``--max``: which topics have subscriptions that do not ack (DDS
        acknowledgements hold those), and a warning once per topic about the ones that can
        lose messages in their own keep-last queue (put off while discovery has not named
        their node yet, unless ``final``; and at the ``start`` for a node heard on the ack
        topic: the rest of its hello may still be on the executor's queue)."""
        heard = self._acks.ackers_heard() if start else set()
        for name, out in self.outputs.items():
            plain = plain_subscribers(
                self.get_subscriptions_info_by_topic(out.output), self._acks.ackers_names(name)
            )
            if not plain or name in self.lossy or run.dds_since.get(name) == math.inf:
                run.plain.discard(name)
                continue
            if name not in run.plain:
                run.plain.add(name)
                run.dds_mark[name] = self._acks.sent[name]
            if name in run.warned_queues:
                continue
            total = sum(t.count for b in self.bags for t in b.info.topics if t.name == name)
            short = short_queues(plain, total)
            if start and len(plain_subscribers(plain, heard)) < len(plain):
                continue
            if short and (final or not any(UNNAMED in s for s in short)):
                run.warned_queues.add(name)
                self.get_logger().warning(
                    f"{out.output}: {', '.join(short)}: a subscription that neither acks nor "
                    f"keeps all (or {total}) messages loses them in its own queue when it "
                    "falls behind under --max (DDS acknowledges on arrival)"
                )

    def _dds_open(self, run: _Run, topic: str) -> bool:
        """A topic with plain subscribers may go on while fewer than :data:`DDS_WINDOW` of
        its messages are not yet acknowledged by DDS (polled: a blocking wait would hold
        the GIL, and a subscriber in this process could not take its messages)."""
        sent = self._acks.sent[topic]
        if sent - run.dds_mark.get(topic, 0) < DDS_WINDOW:
            return True
        if self._topic_pubs[topic].wait_for_all_acked(Duration(seconds=0)):
            run.dds_mark[topic] = sent
            run.dds_since.pop(topic, None)
            return True
        now = time.monotonic()
        since = run.dds_since.setdefault(topic, now)
        timeout = self.options.ack_stall_timeout
        if timeout > 0 and now - since > timeout:
            run.dds_since[topic] = math.inf  # left out for the rest of the replay
            run.plain.discard(topic)
            self._problem(
                f"{self.outputs[topic].output}: a subscription that does not ack took nothing "
                f"for {timeout:.0f} s: no longer waited for; what it misses is not counted",
                "back-pressure",
            )
            return True
        return False

    def _report_pace(self, run: _Run) -> None:
        """At a rate: say once, at the end, when the replay fell behind the schedule
        (the graph could not keep up), with the rate achieved."""
        finished = self.state == PlayState.FINISHED
        if run.window or not finished or run.late_s < 0.25 or self.play_started is None:
            return
        wall = time.monotonic() - self.play_started
        achieved = run.total_ns / NS_PER_S / wall if wall > 0 else math.inf
        if achieved < 0.9 * run.rate:
            self.get_logger().warning(
                f"falling behind: the graph could not keep up with rate x{run.rate:g}; "
                f"achieved x{achieved:.3g} ({run.total_ns / NS_PER_S:.1f} s of bag time in "
                f"{wall:.1f} s); nothing was skipped for it"
            )

    def _count_step(self, run: _Run, nxt: BagMessage) -> None:
        """One message of a ``play_next`` or ``burst`` went out."""
        run.steps = self._controls.step_done()
        if run.clock.is_paused:
            run.clock.jump(nxt.timestamp)

    def _check_stamp(self, msg: BagMessage) -> None:
        """Report the first header stamp per topic earlier than the topic's previous one
        (the others are counted and summed up at the end of playback)."""
        step = self._stamps.check(msg.topic, msg.data)
        if step is not None:
            self._report_backwards(msg, step)

    def _report_backwards(self, msg: BagMessage, step: int) -> None:
        """The first header stamp of a topic that ran backwards, by ``step`` ns."""
        where = (
            f"{self.bags[msg.bag].info.path}: {msg.topic} message #{msg.position} "
            f"(t={msg.timestamp} ns)"
        )
        self._stamps.first_at(msg.topic, where)
        self._problem(
            f"header stamp runs backwards by {step / NS_PER_S:.6f} s (further ones on "
            "this topic are counted)",
            where,
        )

    def stop(self) -> None:
        """Ask playback to stop (as ``~/stop``); ``done`` is set once it has."""
        self._controls.stop()

    def destroy_node(self) -> None:
        """Stop playback, join the threads, then destroy the hidden flow node and this."""
        self._controls.stop()
        self._thread.join(timeout=10.0)
        self._closing.set()
        if self._ack_thread is not None:
            self._ack_thread.join(timeout=10.0)
        if self._flow is not None:
            self._flow_exec.remove_node(self._flow)
            self._flow.destroy_node()
            self._flow_exec.shutdown()
        super().destroy_node()
