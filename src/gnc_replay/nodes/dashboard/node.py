"""Live-style ops dashboard: a page on 127.0.0.1 fed by the graph's topics.

The node subscribes to the topic contract (README "Topics"), keeps a bounded history and
serves a self-contained page (every asset in ``nodes/dashboard/static/``, nothing fetched
from the network) that updates live over server-sent events:

* sim time, the player's state and replay controls (pause / resume / rate / seek, calling
  the player's ``~/pause``, ``~/resume``, ``~/set_rate``, ``~/seek`` services);
* a suspend timeline: SRU star-ID state, EKF mode, AACS phase;
* attitude error and 1σ (mrad): the EKF estimate and the back-corrected history, against
  ``/truth/attitude`` when a bag carries truth (``core.frames.attitude_error``);
* the reacquisition table with the fitted parameters and the magnetometer-equivalent
  field error (|θ| · B: 0.5 mrad at 20,000 nT ≈ 10 nT, Burk §II);
* ΔV per event with RA/Dec and σ; ``/diagnostics`` as a status list;
* limit lines and alarm colours for configurable thresholds.

Cost on the graph: a ROS callback only copies a few fields into a list under a lock; the
matching against truth, decimation, JSON encoding and HTTP all run on two background
threads, and updates go to the page in batches at most every ``update_period_s``
(wall clock). A client that joins late receives the history so far as one snapshot.

The package's modules: :mod:`.conversions` (messages → JSON-ready views), :mod:`.truth`
(the truth history), :mod:`.model` (history and batches), :mod:`.server` (HTTP: the
endpoints), :mod:`.node` (this node: subscriptions and replay controls).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from gnc_msgs.msg import (
    AacsMode,
    AccelCounts,
    AttitudeEstimate,
    CorrectedAttitude,
    DeltaVEvent,
    IruPacket,
    OnboardAttitude,
    PlaybackState,
    ReacquisitionEvent,
    ReacquisitionFit,
    SruFix,
    ThrusterPulses,
)
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.qos import (
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import deserialize_message
from rosbag2_interfaces.srv import Pause, Resume, Seek, SetRate
from rosgraph_msgs.msg import Clock

from gnc_replay.core.spec import setting
from gnc_replay.core.telemetry import Array
from gnc_replay.errors import PortInUseError, SampleRejected
from gnc_replay.nodes import cdr, common, msgs
from gnc_replay.nodes.dashboard import conversions as conv
from gnc_replay.nodes.dashboard.bagfeed import BagFeed, read_feed_in_child
from gnc_replay.nodes.dashboard.model import NS, DashboardModel
from gnc_replay.nodes.dashboard.server import start_server
from gnc_replay.nodes.dashboard.telemetry import RawTelemetry, onboard_quaternion
from gnc_replay.nodes.player.controls import rate_refusal, seek_ns_from_s
from gnc_replay.nodes.webguard import url_host
from gnc_replay.params import declare_settings, node_defaults

#: Latched state topic of the player (transient local, like the player publishes it).
LATCHED_QOS = common.event_qos(1)
#: /clock: only the latest value matters.
CLOCK_QOS = QoSProfile(
    depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT
)


@dataclass(frozen=True, kw_only=True)
class ServingSettings:
    """The parameters the dashboard and the Foxglove bridge share: where they serve, which
    player they control, how deep their subscription queues are."""

    host: str = setting(description="interface to serve on; 127.0.0.1 keeps it on this machine")
    player_node: str = setting(description="fully qualified name of the player node (its services)")
    playback_state_topic: str = setting(
        description="the player's latched gnc_msgs/PlaybackState topic"
    )
    queue_depth: int = setting(
        description="subscription queue depth (KEEP_LAST, reliable)", low=1, high=100_000
    )


#: Alarm severities (the thresholds of an ``alarm_*`` limit, in this order; see .alarms).
SEVERITIES = ("watch", "warning", "distress", "critical")


@dataclass(frozen=True, kw_only=True)
class DashboardSettings(ServingSettings):
    """The dashboard's parameters (values in ``config/dashboard.yaml``, section ``dashboard``)."""

    port: int = setting(
        description="TCP port of the page; 0 = pick a free one (logged)", low=0, high=65535
    )
    update_period_s: float = setting(
        description="wall-clock time between batched page updates", unit="s", low=0.02, high=10.0
    )
    plot_period_s: float = setting(
        description="sim time between plotted estimate points",
        unit="s",
        low=0.0,
        high=3600.0,
    )
    max_points_per_s: float = setting(
        description="estimates taken per s of wall clock at most; 0 = all",
        unit="1/s",
        low=0.0,
        high=1e6,
    )
    history_points: int = setting(
        description="points kept per plotted series and timeline", low=10, high=10_000_000
    )
    truth_history_limit: int = setting(
        description="truth samples kept to compare corrected history", low=10, high=100_000_000
    )
    corrected_points_per_chunk: int = setting(
        description="plotted points per corrected chunk", low=2, high=1_000_000
    )
    truth_source: str = setting(
        description="auto | bag | topic | none: where truth comes from",
        choices=("auto", "bag", "topic", "none"),
    )
    truth_period_s: float = setting(
        description="sim time between truth samples kept; 0 = all",
        unit="s",
        low=0.0,
        high=3600.0,
    )
    truth_tolerance_s: float = setting(
        description="largest gap to interpolate truth over", unit="s", low=0.0, high=3600.0
    )
    truth_wait_s: float = setting(
        description="wall time an estimate waits for truth at its stamp",
        unit="s",
        low=0.0,
        high=60.0,
    )
    knowledge_limit_rad: float = setting(
        description="attitude knowledge limit (the plots' limit line)",
        unit="rad",
        low=0.0,
        high=1.0,
    )
    warn_fraction: float = setting(
        description="fraction of the knowledge limit above which a table cell turns amber",
        low=0.0,
        high=1.0,
    )
    field_magnitude_nT: float = setting(  # noqa: N815 (the parameter name)
        description="field magnitude for the magnetometer equivalent", unit="nT", low=0.0, high=1e9
    )
    alarm_sigma_rad: Array = setting(
        description="EKF 1-sigma, max axis: thresholds of watch, warning, distress, critical",
        unit="rad",
        low=0.0,
        length=4,
    )
    alarm_error_rad: Array = setting(
        description="attitude error vs truth: thresholds of watch, warning, distress, critical",
        unit="rad",
        low=0.0,
        length=4,
    )
    alarm_time_since_fix_s: Array = setting(
        description="time without an SRU fix: thresholds of watch, warning, distress, critical",
        unit="s",
        low=0.0,
        length=4,
    )
    alarm_reacquisition_rad: Array = setting(
        description="reacquisition |theta|: thresholds of watch, warning, distress, critical",
        unit="rad",
        low=0.0,
        length=4,
    )
    alarm_corrected_rad: Array = setting(
        description="corrected vs truth, max: thresholds of watch, warning, distress, critical",
        unit="rad",
        low=0.0,
        length=4,
    )
    alarm_fit_residual_rad: Array = setting(
        description="reacquisition fit residual: thresholds of watch, warning, distress, critical",
        unit="rad",
        low=0.0,
        length=4,
    )
    alarm_dv_sigma_m_s: Array = setting(
        description="1-sigma of |dV| along dV: thresholds of watch, warning, distress, critical",
        unit="m/s",
        low=0.0,
        length=4,
    )
    alarm_dv_flagged_severity: str = setting(
        description="severity of a dV event with damaged or rejected input", choices=SEVERITIES
    )
    alarm_gyro_only_severity: str = setting(
        description="severity of the EKF gyro-only outside a planned SID suspend",
        choices=SEVERITIES,
    )
    alarm_expected_in_suspend: tuple[str, ...] = setting(
        description="limits (sigma, error, time_since_fix...) expected to be exceeded inside a "
        "planned SID suspend"
    )
    alarm_suspend_diagnostics: tuple[str, ...] = setting(
        description="/diagnostics WARN messages expected inside a planned SID suspend"
    )
    alarm_startup_diagnostics: tuple[str, ...] = setting(
        description="/diagnostics WARN messages expected before the first estimate"
    )
    alarm_suspend_grace_s: float = setting(
        description="bag time after a planned suspend still covered", unit="s", low=0.0, high=1e5
    )
    alarm_history_limit: int = setting(
        description="alarm transitions kept for the page", low=10, high=1_000_000
    )
    service_timeout_s: float = setting(
        description="time to wait for a player service", unit="s", low=0.1, high=120.0
    )
    raw_source: str = setting(
        description="auto | bag | topic | none: where the raw pages (and the onboard "
        "attitude) come from; auto: the played bag when readable here, else the topics",
        choices=("auto", "bag", "topic", "none"),
    )


class DashboardNode(Node):
    """The ops dashboard node: subscriptions, bounded history, HTTP server on loopback.

    Parameters: the fields of :class:`DashboardSettings` (defaults in
    ``config/dashboard.yaml``); ``port`` 0 picks a free port (logged).
    """

    def __init__(self, node_name: str = "dashboard", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        cfg = declare_settings(
            self, DashboardSettings, node_defaults("dashboard"), source="config/dashboard.yaml"
        )
        self.config = cfg
        self.model = DashboardModel(dataclasses.asdict(cfg))
        qos = QoSProfile(
            depth=cfg.queue_depth,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
        )
        # High-rate streams: best effort, so a slow dashboard never holds a publisher back.
        stream = QoSProfile(
            depth=cfg.queue_depth,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.BEST_EFFORT,
        )
        self._subscribe_estimate(stream)
        self._stream_qos = stream
        self._truth_subscribed = False
        self._truth_bags: str | None = None
        self._want_truth_topic = cfg.truth_source == "topic"
        self._started = time.monotonic()
        self._raw_subscribed = False
        self._want_raw_topics = cfg.raw_source == "topic"
        self._subscribe_topics(qos, stream)
        self._subscribe_raw()
        self._states_subscribed = False
        self._want_states = False
        if cfg.raw_source in ("topic", "none"):
            self._subscribe_states()
        if cfg.raw_source == "topic":
            self._subscribe_raw_topics()
        self._truth_timer = self.create_timer(
            0.5, self._check_truth_source, clock=RosClock(clock_type=ClockType.STEADY_TIME)
        )
        player = cfg.player_node.rstrip("/")
        self._player_clients = {
            "pause": self.create_client(Pause, f"{player}/pause"),
            "resume": self.create_client(Resume, f"{player}/resume"),
            "rate": self.create_client(SetRate, f"{player}/set_rate"),
            "seek": self.create_client(Seek, f"{player}/seek"),
        }
        try:
            self._server = start_server(self, cfg.host, cfg.port)
        except PortInUseError:
            self.model.close()
            super().destroy_node()  # its subscriptions and clients go with it
            raise
        self.port = int(self._server.server_address[1])
        self.url = f"http://{url_host(cfg.host)}:{self.port}/"
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._server.serve_forever, name="dashboard-http", daemon=True),
            threading.Thread(target=self._flush_loop, name="dashboard-flush", daemon=True),
        ]
        for thread in self._threads:
            thread.start()
        self.get_logger().info(f"dashboard on {self.url}")

    def _subscribe_topics(self, qos: QoSProfile, stream: QoSProfile) -> None:
        """Every topic but the estimate and truth: converted, then handed to the model."""
        m = self.model
        cfg = self.config
        self._subscribe(
            CorrectedAttitude, "/attitude/corrected", qos, conv.dashboard_corrected, m.add_corrected
        )
        self._reliable_qos = qos
        self._subscribe(
            ReacquisitionEvent, "/attitude/reacquisition", qos,
            conv.dashboard_reacquisition, lambda v: m.add("reacq", v),
        )  # fmt: skip
        self._subscribe(
            ReacquisitionFit, "/attitude/reacquisition/fit", qos,
            conv.dashboard_fit, lambda v: m.add("fit", v),
        )  # fmt: skip
        self._subscribe(
            DeltaVEvent, "/dv/event", qos, conv.dashboard_delta_v, lambda v: m.add("dv", v)
        )
        self._subscribe(
            Vector3Stamped, "/dv/increment", qos, conv.dashboard_increment,
            lambda v: m.add("inc", v),
        )  # fmt: skip
        self._subscribe(
            DiagnosticArray, "/diagnostics", qos, conv.dashboard_diagnostics,
            lambda v: m.add("diag", v),
        )  # fmt: skip
        self._subscribe(
            PlaybackState, cfg.playback_state_topic, LATCHED_QOS,
            conv.dashboard_playback, self._on_playback,
        )  # fmt: skip
        self._subscribe(
            Clock, "/clock", CLOCK_QOS, conv.dashboard_clock,
            lambda v: m.add("clock", v),
        )  # fmt: skip

    def _subscribe(
        self,
        msg_type: Any,
        topic: str,
        qos: QoSProfile,
        convert: Callable[[Any], Any],
        sink: Callable[[Any], None],
    ) -> None:
        logger = self.get_logger()

        def callback(msg: Any) -> None:
            try:
                sink(convert(msg))
            except SampleRejected as exc:
                logger.warning(f"dashboard: {exc}", throttle_duration_sec=5.0)

        self.create_subscription(msg_type, topic, callback, qos)

    def _subscribe_estimate(self, qos: QoSProfile) -> None:
        """Raw /attitude/estimate, thinned in the callback before it is decoded.

        An estimate is taken when its mode differs from the last one taken, or when
        ``plot_period_s`` of sim time and ``1 / max_points_per_s`` of wall time have
        passed since then (a replay at ``--max`` runs ~900× real time: the page cannot
        show more). The newest estimate not taken waits in ``_newest`` and is taken by
        the flush thread, so the current values on the page are never stale.
        """
        period_ns = int(self.config.plot_period_s * NS)
        rate = self.config.max_points_per_s
        min_wall = 1.0 / rate if rate > 0.0 else 0.0
        taken: dict[str, Any] = {"t": None, "wall": -math.inf, "mode": None}
        self._newest: bytes | None = None
        logger = self.get_logger()
        received = self.model.received

        def callback(data: bytes) -> None:
            received["/attitude/estimate"] += 1
            try:
                t, mode = conv.dashboard_estimate_mode_raw(data)
                last = taken["t"]
                now = time.monotonic()
                due = last is None or t < last or mode != taken["mode"]
                if not due and (t - last < period_ns or now - taken["wall"] < min_wall):
                    self._newest = data
                    return
                item = conv.dashboard_estimate_raw(data)
            except SampleRejected as exc:
                logger.warning(f"dashboard: {exc}", throttle_duration_sec=5.0)
                return
            taken.update(t=t, wall=now, mode=mode)
            self._newest = None
            self.model.add_estimate(item)

        self.create_subscription(AttitudeEstimate, "/attitude/estimate", callback, qos, raw=True)

    def _take_newest(self) -> None:
        """Flush thread: hand the newest estimate not taken by the callback to the model."""
        data, self._newest = self._newest, None
        if data is not None:
            with contextlib.suppress(SampleRejected):
                self.model.add_estimate(conv.dashboard_estimate_raw(data))

    def _subscribe_sru_states(self, qos: QoSProfile) -> None:
        """Raw /sru/attitude: only the star-ID state is read, and only changes are kept."""
        last: list[tuple[int, bool]] = []
        logger = self.get_logger()
        received = self.model.received
        add = self.model.add

        def callback(data: bytes) -> None:
            received["/sru/attitude"] += 1
            if self._raw_subscribed:
                self._raw_latest["/sru/attitude"] = data
            try:
                t, state, valid = conv.dashboard_sru_state_raw(data)
            except SampleRejected as exc:
                logger.warning(f"dashboard: {exc}", throttle_duration_sec=5.0)
                return
            if last and last[0] == (state, valid):
                return
            last[:] = [(state, valid)]
            add("sru", (t, state, valid))

        self.create_subscription(SruFix, "/sru/attitude", callback, qos, raw=True)

    def _subscribe_states(self) -> None:
        """The player's /sru/attitude (star-ID changes) and /aacs/mode, when they do not
        come from the bag (the executor's thread; once). A subscription of a bag topic
        that does not ack makes the player poll DDS under ``--max`` instead of publishing
        from the acks' callbacks (``nodes/player/node.py``): in bag mode there is none."""
        if self._states_subscribed:
            return
        self._states_subscribed = True
        m = self.model
        self._subscribe_sru_states(self._stream_qos)
        self._subscribe(
            AacsMode, "/aacs/mode", self._reliable_qos, conv.dashboard_mode,
            lambda v: m.add("mode", v),
        )  # fmt: skip

    def _subscribe_raw(self) -> None:
        """Raw telemetry for the raw pages from the topics (``raw_source`` topic, or auto
        without a readable bag), decoded on the flush thread (:meth:`_take_raw`).

        Subscribes on the executor's thread once :meth:`_check_truth_source` asks for it.
        The callbacks only keep bytes: the latest IRU packet (and SRU fix, in
        :meth:`_subscribe_sru_states`), every thruster and accelerometer message (their
        totals count each one), one onboard attitude per second of sim time.
        """
        self._raw_latest: dict[str, bytes] = {}
        self._raw_all: dict[str, collections.deque[bytes]] = {
            "/thrusters/pulses": collections.deque(),
            "/accel/counts": collections.deque(),
            "/aacs/attitude": collections.deque(),
        }
        self._raw_types: dict[str, Any] = {
            "/iru/rates": IruPacket,
            "/sru/attitude": SruFix,
            "/thrusters/pulses": ThrusterPulses,
            "/accel/counts": AccelCounts,
            "/aacs/attitude": OnboardAttitude,
        }
        self._raw = RawTelemetry()
        received = self.model.received
        latest = self._raw_latest
        onboard_last: list[int] = []

        def iru(data: bytes) -> None:
            received["/iru/rates"] += 1
            latest["/iru/rates"] = data

        def every(topic: str) -> Callable[[bytes], None]:
            keep = self._raw_all[topic].append

            def callback(data: bytes) -> None:
                received[topic] += 1
                keep(data)

            return callback

        def onboard(data: bytes) -> None:
            received["/aacs/attitude"] += 1
            t = cdr.stamp_raw(data)
            if t is not None and onboard_last and 0 <= t - onboard_last[0] < NS:
                latest["/aacs/attitude"] = data
                return
            onboard_last[:] = [t or 0]
            self._raw_all["/aacs/attitude"].append(data)

        self._raw_callbacks = {
            "/iru/rates": iru,
            "/thrusters/pulses": every("/thrusters/pulses"),
            "/accel/counts": every("/accel/counts"),
            "/aacs/attitude": onboard,
        }

    def _subscribe_raw_topics(self) -> None:
        """Subscribe the raw pages' topics (the executor's thread; once)."""
        if self._raw_subscribed:
            return
        self._raw_subscribed = True
        for topic, callback in self._raw_callbacks.items():
            msg_type = self._raw_types[topic]
            self.create_subscription(msg_type, topic, callback, self._stream_qos, raw=True)

    def _take_raw(self) -> None:
        """Flush thread: decode the raw bytes kept since the last flush, hand them over."""
        out: list[tuple[str, bytes]] = []
        for topic, queue in self._raw_all.items():
            while queue:
                out.append((topic, queue.popleft()))
        for topic in list(self._raw_latest):
            data = self._raw_latest.pop(topic, None)
            if data is not None:
                out.append((topic, data))
        out.sort(key=lambda e: (e[0], cdr.stamp_raw(e[1]) or 0))  # each stream in time order
        onboard = []
        for topic, data in out:
            try:
                msg = deserialize_message(data, self._raw_types[topic])
            except Exception:  # a damaged buffer: the page misses one value
                continue
            if topic == "/aacs/attitude":
                onboard.append(onboard_quaternion(msg))
            sample = self._raw.sample(topic, msg)
            if sample is not None:
                self.model.add("raw", sample)
        if onboard:
            self.model.add("onboard", onboard)

    def _check_truth_source(self) -> None:
        """Subscribe to /truth/attitude (and the raw pages' topics) when asked to, or in
        ``auto`` when no player named a bag within ``truth_wait_s`` + 2 s (runs on the
        executor)."""
        source, raw = self.config.truth_source, self.config.raw_source
        waited = self._truth_bags is None and (
            time.monotonic() - self._started > self.config.truth_wait_s + 2.0
        )
        if self._want_truth_topic or (source == "auto" and waited):
            self._subscribe_truth()
        if self._want_states or self._want_raw_topics or (raw == "auto" and waited):
            self._subscribe_states()
        if self._want_raw_topics or (raw == "auto" and waited):
            self._subscribe_raw_topics()
        truth_done = self._truth_subscribed or source in ("bag", "none")
        raw_done = self._raw_subscribed or raw == "none"
        if truth_done and raw_done:
            self._truth_timer.cancel()

    def _on_playback(self, item: dict[str, Any]) -> None:
        self.model.add("playback", item)
        truth = self.config.truth_source in ("auto", "bag")
        raw = self.config.raw_source in ("auto", "bag")
        if (truth or raw) and item["bag"] and item["bag"] != self._truth_bags:
            self._truth_bags = item["bag"]
            self.model.truth_expected = truth
            threading.Thread(
                target=self._load_bag, args=(item["bag"], truth, raw), name="dashboard-bag",
                daemon=True,
            ).start()  # fmt: skip

    def _load_bag(self, bags: str, truth: bool, raw: bool) -> None:
        """Read the truth and raw pages of the bag(s) being played, in a child process
        (:mod:`.bagfeed`; this thread only waits for it); fall back to the topics."""
        taken: list[bool] = []

        def take_truth(feed: BagFeed | None) -> None:
            taken.append(True)
            for note in feed.notes if feed else []:
                self._say(f"dashboard: {note}")
            if raw and feed is not None and not feed.notes:
                self.model.add("state_feed", feed.states)  # before the estimates it covers
            if truth:
                self._take_truth(feed)
            self.model.truth_loading = False

        self.model.truth_loading = True
        try:
            feed: BagFeed | None = read_feed_in_child(bags.split(","), raw, take_truth)
        except RuntimeError as exc:
            feed = None
            self._say(f"dashboard: nothing from the bag ({exc})")
            if not taken:
                take_truth(None)
        if raw and feed is not None and not feed.notes:
            self.model.add("raw_feed", feed.raw)
            if feed.onboard:
                self.model.add("onboard", feed.onboard)
        elif raw:  # the executor thread subscribes (timer)
            self._want_states = True
            self._want_raw_topics = self.config.raw_source == "auto"

    def _take_truth(self, feed: BagFeed | None) -> None:
        """The bag's truth to the model, or the topic (``auto``) when it has none."""
        empty: tuple[Any, Any, dict[str, Any]] = (np.zeros(0, dtype=np.int64), np.zeros((0, 4)), {})
        got = (feed.truth_t, feed.truth_q, feed.truth_dv) if feed else empty
        self.model.add("truth_bag", got)
        if got[0].shape[0] >= 2:
            self._say(f"dashboard: {got[0].shape[0]} truth attitudes from the bag")
        elif self.config.truth_source == "auto":
            self._want_truth_topic = True  # the executor thread subscribes (timer)
        else:
            self.model.truth_expected = False

    def _say(self, text: str) -> None:
        with contextlib.suppress(Exception):  # the node may be shutting down
            self.get_logger().info(text)

    def _subscribe_truth(self) -> None:
        """Raw /truth/attitude, thinned to one sample per ``truth_period_s`` of sim time.

        Truth comes at every IRU sample (8 Hz); the stamp is read from the first bytes
        of the CDR buffer and the rest is decoded only for the samples kept.
        """
        if self._truth_subscribed:
            return
        self._truth_subscribed = True
        self.model.truth_expected = True
        qos = self._stream_qos
        period_ns = int(self.config.truth_period_s * NS)
        last: list[int] = []
        logger = self.get_logger()
        add = self.model.add_truth

        def callback(data: bytes) -> None:
            t = cdr.stamp_raw(data)
            if t is not None and last and 0 <= t - last[0] < period_ns:
                return
            try:
                item = conv.dashboard_truth_raw(data)
            except SampleRejected as exc:
                logger.warning(f"dashboard: {exc}", throttle_duration_sec=5.0)
                return
            last[:] = [item[0]]
            add(item)

        self.create_subscription(QuaternionStamped, "/truth/attitude", callback, qos, raw=True)

    def _flush_loop(self) -> None:
        period = self.config.update_period_s
        while not self._stop.wait(period):
            try:
                self._take_newest()
                self._take_raw()
                self.model.flush()
            except Exception as exc:  # keep the page alive whatever one batch did
                self.get_logger().error(f"dashboard flush failed: {exc!r}")

    # -- replay controls ---------------------------------------------------------------

    def control(self, action: str, body: dict[str, Any]) -> tuple[bool, str]:
        """Call the player's service for ``action`` and wait for its answer.

        Must not run on the executor thread that spins this node (it blocks until the
        response arrives, which that executor delivers).

        Args:
            action: ``pause``, ``resume``, ``rate`` (body ``rate`` in the player's
                ``RATE_RANGE``) or ``seek`` (body ``time_s``: bag time, UTC POSIX s, finite
                and within a ROS Time's range).

        Returns:
            (success, message).

        Raises:
            KeyError, ValueError: on an unknown action or a bad argument.
        """
        client = self._player_clients[action]
        if action in ("pause", "resume"):
            request: Any = Pause.Request() if action == "pause" else Resume.Request()
        elif action == "rate":
            rate = float(body["rate"])
            if (refusal := rate_refusal(rate)) is not None:
                raise ValueError(refusal)
            request = SetRate.Request(rate=rate)
        else:
            t_ns = seek_ns_from_s(float(body["time_s"]))
            request = Seek.Request(time=msgs.ns_to_time(t_ns))
        if not client.service_is_ready():
            result = (False, f"service {client.srv_name} is not available")
            self.model.add("control", {"action": action, "ok": False, "message": result[1]})
            return result
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(self.config.service_timeout_s):
            future.cancel()
            ok, message = False, f"service {client.srv_name} did not answer"
        else:
            response = future.result()
            ok = bool(getattr(response, "success", True))  # Pause/Resume: answered = done
            message = str(getattr(response, "message", ""))
        self.model.add("control", {"action": action, "ok": ok, "message": message})
        return ok, message

    def destroy_node(self) -> None:
        """Stop the HTTP server and the flusher, then destroy the node."""
        self._stop.set()
        self.model.close()
        self._server.shutdown()
        self._server.server_close()
        for thread in self._threads:
            thread.join(timeout=5.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the node alone (the same as ``gnc-replay node dashboard``) until Ctrl-C."""
    from gnc_replay.nodes import common

    return common.main_for("dashboard", args)
