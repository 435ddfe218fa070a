"""The ``delta_v`` node: ΔV events from thruster pulses and accelerometer counts.

Subscribes ``/thrusters/pulses`` (gnc_msgs/ThrusterPulses), ``/accel/counts``
(gnc_msgs/AccelCounts), ``/aacs/mode`` (gnc_msgs/AacsMode) and an attitude topic
(``attitude_topic``: ``/attitude/estimate``, the EKF's, taken in chunks from
``/attitude/history``; ``/aacs/attitude`` or ``/truth/attitude``).
An event window ends when ``/aacs/mode`` moves to another event id; unnamed activity is one
"other RCS" window per arc between named events, cut every ``other_rcs_max_span_s``.

``/dv/increment`` (geometry_msgs/Vector3Stamped, ICRF, one per control interval, stamp =
interval end) is live: per attitude message the open window's intervals up to the latest
attitude − ``settle_s`` are computed by :class:`gnc_replay.core.dv.IncrementStream` and
published once (the windows: :class:`gnc_replay.core.dv.DvPipeline`; this node turns
messages into its records and its output into messages). When the attitude has reached
``settle_s`` past a window's end (or at :meth:`DeltaVNode.flush`), the window is computed by
:func:`gnc_replay.core.dv.compute_events` (Roth eq. 1–3, uncertainty): ``/dv/event``
(gnc_msgs/DeltaVEvent, transient local) and ``/diagnostics``; its intervals not streamed
yet are published then, and an interval streamed with another value (input that arrived
out of time order) gets one more message at its stamp with the difference (counted as
``increments_revised``), so the increments always sum to the events' telemetry ΔV. With
``output_dir`` set, ``dv_events.json`` (the records of
:func:`gnc_replay.io.dv_products.event_to_dict`) and ``small_forces.csv`` (the ``dv-export``
format) are rewritten after every event.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from gnc_msgs.msg import (
    AacsMode,
    AccelCounts,
    AttitudeHistory,
    DeltaVEvent,
    OnboardAttitude,
    ThrusterPulses,
)
from rclpy.node import Node

from gnc_replay import params
from gnc_replay.core import dv, ordering
from gnc_replay.core import telemetry as tm
from gnc_replay.core.dedup import DuplicateFilter
from gnc_replay.core.spec import setting
from gnc_replay.errors import GncReplayError, SampleRejected
from gnc_replay.io.dv_products import write_event_products
from gnc_replay.io.propulsion_config import load_propulsion_config
from gnc_replay.nodes import cdr, checks, common, flow, ordered
from gnc_replay.nodes import msgs as cv

SENSOR_QOS = common.sensor_qos(2000)
EVENT_QOS = common.event_qos(100)
ATTITUDE_TOPICS = ("/attitude/estimate", "/aacs/attitude", "/truth/attitude")


@dataclass(frozen=True, kw_only=True)
class DeltaVSettings:
    """The ``delta_v`` node's parameters (values, with their sources, in config/delta_v.yaml).

    The propulsion values themselves are file-based config
    (:func:`gnc_replay.io.propulsion_config.load_propulsion_config`).
    """

    attitude_topic: str = setting(
        description=f"attitude source: one of {', '.join(ATTITUDE_TOPICS)}",
        choices=ATTITUDE_TOPICS,
    )
    attitude_max_gap_s: float = setting(
        description="attitude samples farther apart do not bracket a pulse",
        unit="s",
        low=0.01,
        high=1e5,
    )
    settle_s: float = setting(
        description="attitude must reach this far past an event's end before it is computed",
        unit="s",
        low=0.0,
        high=1e5,
    )
    history_s: float = setting(
        description="buffer retention before the oldest pending event",
        unit="s",
        low=1.0,
        high=1e8,
    )
    other_rcs_max_span_s: float = setting(
        description="longest 'other RCS' event: unnamed RCS activity between named events is "
        "one event, cut at this span (Roth III-C: small forces over arcs)",
        unit="s",
        low=1.0,
        high=1e8,
    )
    gates_main_engine: str = setting(
        description="a-priori Gates model of ME maneuvers ('' = config default)"
    )
    gates_rcs: str = setting(
        description="a-priori Gates model of RCS maneuvers ('' = config default)"
    )
    telemetry_accuracy_model: str = setting(
        description="telemetry-accuracy model ('' = roth08, Roth's Cassini tables; "
        "simulator: calibrated)"
    )
    propulsion_config: str = setting(
        description="propulsion config file ('' = config/cassini_propulsion.yaml)"
    )
    output_dir: str = setting(
        description="directory for dv_events.json and small_forces.csv ('' = none)"
    )
    diagnostics_period_s: float = setting(
        description="/diagnostics period (wall time)", unit="s", low=0.01, high=3600.0
    )
    ack_every: int = setting(
        description="acknowledge every N player messages for --max flow control (0: off)",
        low=0,
        high=4096,
    )
    quaternion_norm_tolerance: float = checks.norm_tolerance_setting()
    reorder_window_s: float = ordering.window_setting()


class DeltaVNode(Node):
    """ROS adapter of :class:`gnc_replay.core.dv.DvPipeline`."""

    def __init__(self, node_name: str = "delta_v", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        defaults = params.node_defaults("delta_v")
        common.use_sim_time_from_config(self, defaults, kwargs)
        v = params.declare_settings(self, DeltaVSettings, defaults, source="config/delta_v.yaml")
        self.settings = v
        self.config = load_propulsion_config(
            v.propulsion_config or None,
            gates_main_engine=v.gates_main_engine or None,
            gates_rcs=v.gates_rcs or None,
            telemetry_model=v.telemetry_accuracy_model or None,
        )
        self.output_dir = Path(v.output_dir) if v.output_dir else None
        self.pipeline = dv.DvPipeline(
            self.config,
            dv.WindowSettings(
                attitude_max_gap_s=v.attitude_max_gap_s,
                settle_s=v.settle_s,
                history_s=v.history_s,
                other_rcs_max_span_s=v.other_rcs_max_span_s,
            ),
        )
        self._event_seq = 0
        #: every input stream in header-stamp order
        self.input = ordered.OrderedInput(
            self, v.reorder_window_s, "delta_v", lambda _, stamp: self.pipeline.flag_late(stamp)
        )
        #: the attitude stream's unit-norm rule: counts the quantised ones it renormalised
        self.norm = tm.UnitNorm(v.quaternion_norm_tolerance)
        #: messages of the player's topics already processed: a repeat is dropped
        self.duplicates = DuplicateFilter()

        self.pub_event = self.create_publisher(DeltaVEvent, "/dv/event", EVENT_QOS)
        self.pub_increment = self.create_publisher(Vector3Stamped, "/dv/increment", 1000)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        topic = v.attitude_topic
        player_topics = ["/thrusters/pulses", "/accel/counts", "/aacs/mode"]
        if topic != "/attitude/estimate":  # the others come from the player too
            player_topics.append(topic)
        ekf = topic == "/attitude/estimate"  # in chunks: /attitude/history
        upstream = [cdr.HISTORY_TOPIC] if ekf else []
        self._ack = flow.acknowledger(self, player_topics, v.ack_every, upstream)
        for msg_type, name, on_msg in (
            (ThrusterPulses, "/thrusters/pulses", self._on_pulses),
            (AccelCounts, "/accel/counts", self._on_accel),
            (AacsMode, "/aacs/mode", self._on_mode),
            (
                {"/aacs/attitude": OnboardAttitude}.get(topic, QuaternionStamped),
                topic,
                {"/aacs/attitude": self._on_onboard}.get(topic, self._on_truth),
            )
            if not ekf
            else (AttitudeHistory, cdr.HISTORY_TOPIC, self._on_history),
        ):
            callback = flow.acking(self._ack, name, on_msg) if name in player_topics else on_msg
            raw = name == cdr.HISTORY_TOPIC  # only stamps and attitudes are read of it
            self.create_subscription(msg_type, name, callback, SENSOR_QOS, raw=raw)
        self.create_timer(v.diagnostics_period_s, self.publish_diagnostics)
        for kind, xs in dv.configured_crossovers(self.config).items():
            text = "; ".join(c.describe() for c in xs)
            self.get_logger().info(
                f"delta_v: {kind.name.lower()} ({self.config.gates_names[kind]}): {text}"
            )

    # ------------------------------------------------------------------ graph protocol
    @property
    def acks_player(self) -> bool:
        """Whether this node acknowledges the player on /player/ack."""
        return self._ack is not None

    def rejections(self) -> dict[str, int]:
        """Nonzero counts of input rejected (or products lost), by kind."""
        out = {k: n for k, n in self.pipeline.rejections.items() if n}
        return {**out, **self.input.rejections()}

    def last_rejection(self) -> str:
        """The last rejection or failure described, or ""."""
        return self.pipeline.last_problem or self.input.last_late

    def open_suspend_start_ns(self) -> int | None:
        """Always None: this node has no suspends."""
        return None

    @property
    def bad_counts(self) -> dict[str, int]:
        """:meth:`rejections` under the attribute name the graph reads today."""
        return self.rejections()

    @property
    def last_problem(self) -> str:
        """:meth:`last_rejection` under the attribute name the graph reads today."""
        return self.pipeline.last_problem

    @property
    def events(self) -> list[dv.DvEvent]:
        """Every event computed so far."""
        return self.pipeline.events

    @property
    def counts(self) -> dict[str, int]:
        """Counters of the windows computed and streamed."""
        return self.pipeline.counts

    # ------------------------------------------------------------------ callbacks
    def _malformed(self, exc: SampleRejected) -> None:
        self.pipeline.reject("malformed", str(exc))
        self.get_logger().warning(f"delta_v: rejected: {exc}")

    def _duplicate(self, topic: str, seq: int, stamp_ns: int) -> bool:
        """Whether the message repeats one of ``topic`` already processed: then it is
        counted (kind ``duplicate TOPIC``) and dropped; only a topic's first is logged."""
        dup = self.duplicates.check(topic, seq, stamp_ns)
        if dup is None:
            return False
        self.pipeline.reject(f"duplicate {topic}", dup.describe())
        if dup.first:
            self.get_logger().warning(f"delta_v: {dup.describe()} (further ones counted)")
        return True

    def _on_pulses(self, msg: ThrusterPulses) -> None:
        try:
            pulses = cv.pulses_from_msg(msg)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        if not self._duplicate("/thrusters/pulses", pulses.seq, pulses.stamp_ns):
            self.input.feed(pulses.stamp_ns, "/thrusters/pulses", self.pipeline.add_pulses, pulses)

    def _on_accel(self, msg: AccelCounts) -> None:
        try:
            accel = cv.accel_from_msg(msg)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        if not self._duplicate("/accel/counts", accel.seq, accel.stamp_ns):
            self.input.feed(accel.stamp_ns, "/accel/counts", self.pipeline.add_accel, accel)

    def _on_mode(self, msg: AacsMode) -> None:
        try:
            m = cv.mode_from_msg(msg)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        if not self._duplicate("/aacs/mode", m.seq, m.stamp_ns):
            self.input.feed(m.stamp_ns, "/aacs/mode", self._take_mode, m)

    def _take_mode(self, m: tm.AacsModeState) -> None:
        self._publish(self.pipeline.add_mode(m))

    def _on_history(self, data: bytes) -> None:
        try:
            chunk = cdr.history_from_cdr(data)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        for i in range(len(chunk)):
            try:
                stamp_ns, q = chunk.attitude_at(i, self.norm)
            except SampleRejected as exc:
                self._malformed(exc)
                continue
            self._attitude(stamp_ns, q)

    def _on_onboard(self, msg: OnboardAttitude) -> None:
        try:
            att = cv.onboard_from_msg(msg, norm=self.norm)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        if self._duplicate("/aacs/attitude", att.seq, att.stamp_ns):
            return
        self._attitude(att.stamp_ns, att.quaternion)

    def _on_truth(self, msg: QuaternionStamped) -> None:
        try:
            stamp, q = cv.truth_attitude_from_msg(msg, norm=self.norm)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        self._attitude(stamp, q)

    def _attitude(self, stamp_ns: int, q: Any) -> None:
        topic = self.settings.attitude_topic
        self.input.feed(stamp_ns, topic, self._take_attitude, (stamp_ns, q))

    def _take_attitude(self, sample: tuple[int, Any]) -> None:
        out = self.pipeline.add_attitude(*sample)
        if out.increments or out.events or out.notes or out.reflagged:
            self._publish(out)

    # ------------------------------------------------------------------ output
    def _publish(self, out: dv.PipelineOutput) -> None:
        """Increments, events and log lines of the pipeline; the products when it gave
        events."""
        for k, dv_i in out.increments:
            self.pub_increment.publish(cv.dv_increment_to_msg(k, dv_i))
        for e in out.events:
            self._event_seq += 1
            self.pub_event.publish(cv.dv_event_to_msg(e, self._event_seq))
        log = self.get_logger()
        for note in out.notes:  # one call site per severity (rclpy's logger requires it)
            if note.level is dv.Level.ERROR:
                log.error(note.text)
            elif note.level is dv.Level.WARNING:
                log.warning(note.text)
            else:
                log.info(note.text)
        if out.events or out.reflagged:
            self._write_products()
            self.publish_diagnostics()

    def _write_products(self) -> None:
        if self.output_dir is None:
            return
        try:
            write_event_products(self.events, self.output_dir)
        except (OSError, GncReplayError) as exc:
            self.pipeline.reject("output_failed", f"cannot write products: {exc}")
            self.get_logger().error(f"delta_v: {self.last_problem}")

    def flush(self) -> None:
        """Close the open window at the end of the data and compute everything pending."""
        self.input.drain()
        self._publish(self.pipeline.flush())
        for line in self.duplicates.summary():
            self.get_logger().warning(f"delta_v: {line}")

    # ------------------------------------------------------------------ diagnostics
    def diagnostics(self) -> DiagnosticStatus:
        """Current status (what /diagnostics carries)."""
        c = dict(self.counts)
        rejected = c.get("rejected", 0) + c.get("malformed", 0)
        values = {
            "events": str(len(self.events)),
            "events_flagged": str(sum(1 for e in self.events if e.flagged)),
            "pending_events": str(self.pipeline.pending),
            "pulses": str(c.get("pulses", 0)),
            "pulses_accepted": str(c.get("pulses_accepted", 0)),
            "accel_samples": str(c.get("accel_samples", 0)),
            "increments_streamed": str(c.get("increments_streamed", 0)),
            "increments_at_event": str(c.get("increments_at_event", 0)),
            "increments_revised": str(c.get("increments_revised", 0)),
            "rejected_total": str(rejected),
            **checks.norm_diagnostics(self.norm),
        }
        for k in sorted(c):
            if k in (*(r.value for r in dv.RejectionKind), "malformed", "compute_failed"):
                values[f"rejected.{k}"] = str(c[k])
        if self.last_problem:
            values["last_problem"] = self.last_problem
        level = (
            DiagnosticStatus.WARN if rejected or c.get("compute_failed") else DiagnosticStatus.OK
        )
        message = f"{len(self.events)} event(s)"
        if rejected:
            message += f"; {rejected} input sample(s) rejected"
        return DiagnosticStatus(
            level=level,
            name=f"{self.get_name()}: delta-V",
            message=message,
            hardware_id="gnc_replay",
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )

    def publish_diagnostics(self) -> None:
        """Publish /diagnostics now."""
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostics()]
        self.pub_diag.publish(msg)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node alone: ``python -m gnc_replay.nodes.delta_v`` = ``gnc-replay node delta_v``."""
    return common.main_for("delta_v", args)


if __name__ == "__main__":
    sys.exit(main())
