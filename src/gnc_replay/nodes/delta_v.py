"""The ``delta_v`` node: ΔV events from thruster pulses and accelerometer counts.

Subscribes ``/thrusters/pulses`` (gnc_msgs/ThrusterPulses), ``/accel/counts``
(gnc_msgs/AccelCounts), ``/aacs/mode`` (gnc_msgs/AacsMode) and an attitude topic
(``attitude_topic``: ``/attitude/estimate``, ``/aacs/attitude`` or ``/truth/attitude``).
An event window ends when ``/aacs/mode`` moves to another event id; unnamed activity is one
"other RCS" window per arc between named events, cut every ``other_rcs_max_span_s``.

``/dv/increment`` (geometry_msgs/Vector3Stamped, ICRF, one per control interval, stamp =
interval end) is live: per attitude message the open window's intervals up to the latest
attitude − ``settle_s`` are computed by :class:`gnc_replay.core.dv.IncrementStream` and
published once. When the attitude has reached ``settle_s`` past a window's end (or at
:meth:`DeltaVNode.flush`), the window is computed by
:func:`gnc_replay.core.dv.compute_events` (Roth eq. 1–3, uncertainty): ``/dv/event``
(gnc_msgs/DeltaVEvent, transient local) and ``/diagnostics``; its intervals not streamed
yet are published then, and an interval streamed with another value (input that arrived
out of time order) gets one more message at its stamp with the difference (counted as
``increments_revised``), so the increments always sum to the events' telemetry ΔV. With
``output_dir`` set, ``dv_events.json`` (the records of
:func:`gnc_replay.core.dv.event_to_dict`) and ``small_forces.csv`` (the ``dv-export``
format) are rewritten after every event.
"""

from __future__ import annotations

import json
import sys
from collections import OrderedDict, deque
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from gnc_msgs.msg import (
    AacsMode,
    AccelCounts,
    AttitudeEstimate,
    DeltaVEvent,
    OnboardAttitude,
    ThrusterPulses,
)
from rclpy.node import Node

from gnc_replay import params
from gnc_replay.core import dv
from gnc_replay.core import telemetry as tm
from gnc_replay.errors import ConfigError, GncReplayError, SampleRejected
from gnc_replay.nodes import cdr, common, flow
from gnc_replay.nodes import msgs as cv

SENSOR_QOS = common.sensor_qos(2000)
EVENT_QOS = common.event_qos(100)
ATTITUDE_TOPICS = ("/attitude/estimate", "/aacs/attitude", "/truth/attitude")
#: Flag of an event whose window the end of the data closed (the bag's end, or a player
#: that stopped): its ΔV is what was replayed of it, not necessarily the whole event.
PARTIAL_EVENT = "partial: the data ended inside this event"

# name, description, low, high
_FLOATS = (
    ("attitude_max_gap_s", "attitude samples farther apart do not bracket a pulse, s", 0.01, 1e5),
    (
        "settle_s",
        "attitude must reach this far past an event's end before it is computed, s",
        0.0,
        1e5,
    ),
    ("history_s", "buffer retention before the oldest pending event, s", 1.0, 1e8),
    (
        "other_rcs_max_span_s",
        "longest 'other RCS' event: unnamed RCS activity between named events is one event, "
        "cut at this span, s (Roth III-C: small forces over arcs)",
        1.0,
        1e8,
    ),
    ("diagnostics_period_s", "/diagnostics period, s (wall time)", 0.01, 3600.0),
)
_STRINGS = (
    ("attitude_topic", f"attitude source: one of {', '.join(ATTITUDE_TOPICS)}"),
    ("gates_main_engine", "a-priori Gates model of ME maneuvers ('' = config default)"),
    ("gates_rcs", "a-priori Gates model of RCS maneuvers ('' = config default)"),
    (
        "telemetry_accuracy_model",
        "telemetry-accuracy model ('' = roth08, Roth's Cassini tables; simulator: calibrated)",
    ),
    ("propulsion_config", "propulsion config file ('' = config/cassini_propulsion.yaml)"),
    ("output_dir", "directory for dv_events.json and small_forces.csv ('' = none)"),
)


class DeltaVNode(Node):
    """ROS adapter of :func:`gnc_replay.core.dv.compute_events`."""

    def __init__(self, node_name: str = "delta_v", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        defaults = params.node_defaults("delta_v")
        common.use_sim_time_from_config(self, defaults, kwargs)
        v: dict[str, Any] = {}
        for name, description, low, high in _FLOATS:
            if name not in defaults:
                raise ConfigError(f"config/delta_v.yaml has no value for {name}")
            v[name] = params.declare(
                self, name, float(defaults[name]), description, low=low, high=high
            )
        v["ack_every"] = int(
            params.declare(
                self,
                "ack_every",
                int(defaults.get("ack_every", 0)),
                "acknowledge every N player messages for --max flow control (0: off)",
                low=0,
                high=4096,
            )
        )
        for name, description in _STRINGS:
            if name not in defaults:
                raise ConfigError(f"config/delta_v.yaml has no value for {name}")
            v[name] = str(params.declare(self, name, str(defaults[name]), description))
        if v["attitude_topic"] not in ATTITUDE_TOPICS:
            raise ConfigError(f"delta_v: attitude_topic must be one of {ATTITUDE_TOPICS}")
        self.config = dv.load_propulsion_config(
            v["propulsion_config"] or None,
            gates_main_engine=v["gates_main_engine"] or None,
            gates_rcs=v["gates_rcs"] or None,
            telemetry_model=v["telemetry_accuracy_model"] or None,
        )
        self.max_gap_s = float(v["attitude_max_gap_s"])
        self.settle_ns = round(float(v["settle_s"]) * tm.NS_PER_S)
        self.history_ns = round(float(v["history_s"]) * tm.NS_PER_S)
        self.output_dir = Path(v["output_dir"]) if v["output_dir"] else None

        self.span_s = float(v["other_rcs_max_span_s"])
        self._margin_ns = round((self.config.rcs.max_on_time_s + 1.0) * tm.NS_PER_S)

        self._modes: dv.TimeBuffer[tm.AacsModeState] = dv.TimeBuffer()
        self._pulses: dv.TimeBuffer[tm.ThrusterPulses] = dv.TimeBuffer()
        self._accel: dv.TimeBuffer[tm.AccelCounts] = dv.TimeBuffer()  # key: mid-interval
        self._att = dv.AttitudeBuffer(self.max_gap_s)
        self._latest_att: int | None = None
        self._pruned_cut: int | None = None
        self._open_start: int | None = None
        self._open_id = ""
        self._last_end = -(2**63)  # end of the last window closed
        self._stream: dv.IncrementStream | None = None
        self._pending: deque[tuple[int, int, str]] = deque()
        #: streamed increments not yet compared with their window's compute_events
        self._streamed: OrderedDict[int, np.ndarray] = OrderedDict()
        self.events: list[dv.DvEvent] = []
        self.counts: dict[str, int] = {}
        #: input rejected or products lost, by kind (a subset of ``counts``' meaning)
        self.rejections: dict[str, int] = {}
        self.last_problem = ""
        self._event_seq = 0
        self._cut_by_end: int | None = None

        self.pub_event = self.create_publisher(DeltaVEvent, "/dv/event", EVENT_QOS)
        self.pub_increment = self.create_publisher(Vector3Stamped, "/dv/increment", 1000)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        topic = v["attitude_topic"]
        player_topics = ["/thrusters/pulses", "/accel/counts", "/aacs/mode"]
        if topic != "/attitude/estimate":  # the others come from the player too
            player_topics.append(topic)
        self._ack = flow.acknowledger(self, player_topics, v["ack_every"])
        for msg_type, name, on_msg in (
            (ThrusterPulses, "/thrusters/pulses", self._on_pulses),
            (AccelCounts, "/accel/counts", self._on_accel),
            (AacsMode, "/aacs/mode", self._on_mode),
            (
                {"/attitude/estimate": AttitudeEstimate, "/aacs/attitude": OnboardAttitude}.get(
                    topic, QuaternionStamped
                ),
                topic,
                {"/attitude/estimate": self._on_estimate, "/aacs/attitude": self._on_onboard}.get(
                    topic, self._on_truth
                ),
            ),
        ):
            callback = flow.acking(self._ack, name, on_msg) if name in player_topics else on_msg
            raw = name == "/attitude/estimate"  # only stamp and attitude are read of it
            self.create_subscription(msg_type, name, callback, SENSOR_QOS, raw=raw)
        self.create_timer(float(v["diagnostics_period_s"]), self.publish_diagnostics)
        for kind, xs in dv.configured_crossovers(self.config).items():
            text = "; ".join(c.describe() for c in xs)
            self.get_logger().info(
                f"delta_v: {kind.name.lower()} ({self.config.gates_names[kind]}): {text}"
            )

    # ------------------------------------------------------------------ callbacks
    def _count(self, key: str, n: int = 1, rejected: bool = False) -> None:
        self.counts[key] = self.counts.get(key, 0) + n
        if rejected:
            self.rejections[key] = self.rejections.get(key, 0) + n

    def _malformed(self, exc: SampleRejected) -> None:
        self._count("malformed", rejected=True)
        self.last_problem = str(exc)
        self.get_logger().warning(f"delta_v: rejected: {exc}")

    def _on_pulses(self, msg: ThrusterPulses) -> None:
        try:
            p = cv.pulses_from_msg(msg)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        self._tick(p.stamp_ns, p.stamp_ns)
        self._pulses.add(p.stamp_ns, p)
        if self._stream is not None and p.stamp_ns >= self._stream.start_ns:
            self._stream.add_pulses(p)

    def _on_accel(self, msg: AccelCounts) -> None:
        try:
            a = cv.accel_from_msg(msg)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        # the row's window: its mid-interval, as compute_events assigns it
        key = round((a.stamp_ns / tm.NS_PER_S - 0.5 * a.interval) * tm.NS_PER_S)
        self._tick(a.stamp_ns, key - round(0.5 * a.interval * tm.NS_PER_S))
        self._accel.add(key, a)
        if self._stream is not None and key >= self._stream.start_ns:
            self._stream.add_accel(a)

    def _on_mode(self, msg: AacsMode) -> None:
        try:
            m = cv.mode_from_msg(msg)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        self._tick(m.stamp_ns, m.stamp_ns)
        self._modes.add(m.stamp_ns, m)
        if self._open_start is None or m.event_id != self._open_id:
            self._close(m.stamp_ns)
            self._open(m.stamp_ns, m.event_id, m)
        elif self._stream is not None:
            if m.stamp_ns < self._open_start and m.stamp_ns >= self._last_end:
                # the first record of this window, overtaken by data of another topic
                self._open_start = self._stream.start_ns = m.stamp_ns
            self._stream.add_mode(m)
        self._process(final=False)

    def _add_attitude(self, stamp_ns: int, q: np.ndarray) -> None:
        self._att.add(stamp_ns, q)
        if self._latest_att is None or stamp_ns > self._latest_att:
            self._latest_att = stamp_ns
        self._tick(stamp_ns)
        self._advance()
        self._process(final=False)

    def _on_estimate(self, data: bytes) -> None:
        try:
            stamp_ns, q = cdr.estimate_attitude_raw(data)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        self._add_attitude(stamp_ns, q)

    def _on_onboard(self, msg: OnboardAttitude) -> None:
        try:
            att = cv.onboard_from_msg(msg)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        self._add_attitude(att.stamp_ns, att.quaternion)

    def _on_truth(self, msg: QuaternionStamped) -> None:
        try:
            stamp, q = cv.truth_attitude_from_msg(msg)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        self._add_attitude(stamp, q)

    # ------------------------------------------------------------------ windows
    def _open(self, start_ns: int, event_id: str, record: tm.AacsModeState | None = None) -> None:
        self._open_start, self._open_id = start_ns, event_id
        self._stream = dv.IncrementStream(self.config, start_ns, event_id)
        if record is not None:
            self._stream.add_mode(record)

    def _close(self, end_ns: int) -> None:
        """End the open window (a window of no length, e.g. before a late mode, is dropped:
        its data are in the buffers for the window that covers them)."""
        if self._open_start is not None and end_ns > self._open_start:
            self._pending.append((self._open_start, end_ns, self._open_id))
            self._last_end = end_ns

    def _tick(self, stamp_ns: int, data_start_ns: int | None = None) -> None:
        """Time reached ``stamp_ns``: the first data open an unnamed window; an unnamed
        window is cut at its maximum span (as :func:`gnc_replay.core.dv.segment` cuts)."""
        if self._open_start is None:
            if data_start_ns is None:
                return
            self._open(data_start_ns if data_start_ns < stamp_ns else stamp_ns, "")
        span = round(self.span_s * tm.NS_PER_S)
        while not self._open_id and self._open_start is not None:
            cut = self._open_start + span
            if stamp_ns < cut:
                break
            self._close(cut)
            self._open(cut, "")

    def _advance(self) -> None:
        """Stream the open window's intervals up to the latest attitude − settle_s."""
        if self._stream is None or self._latest_att is None:
            return
        horizon = self._latest_att - self.settle_ns
        if horizon <= self._stream.horizon_ns:
            return
        try:
            inc = self._stream.advance(horizon, self._att)
        except GncReplayError as exc:
            self._count("stream_failed", rejected=True)
            self.last_problem = f"live increments: {exc}"
            return
        for k, dv_i in zip(inc.stamp_ns.tolist(), inc.dv_icrf, strict=True):
            self.pub_increment.publish(cv.dv_increment_to_msg(k, dv_i))
            self._streamed[k] = dv_i
        if len(inc):
            self._count("increments_streamed", len(inc))

    def _process(self, final: bool) -> None:
        latest_att = self._latest_att
        while self._pending:
            start, end, event_id = self._pending[0]
            if not final and (latest_att is None or latest_att < end + self.settle_ns):
                break
            self._pending.popleft()
            self._compute(start, end, event_id)
        self._prune()

    def _compute(self, start_ns: int, end_ns: int, event_id: str) -> None:
        modes = self._modes.window(start_ns, end_ns)
        if not event_id and (not modes or modes[0].stamp_ns > start_ns):
            prev = self._modes.last_before(start_ns)  # an arc cut at its span: its state
            if prev is not None and not prev.event_id:
                modes = [replace(prev, stamp_ns=start_ns), *modes]
        pulses = dv.PulseTable.from_messages(self._pulses.window(start_ns, end_ns))
        accel = dv.AccelTable.from_messages(self._accel.window(start_ns, end_ns))
        if not len(pulses) and not len(accel) and not any(m.event_id for m in modes):
            self._reconcile(dv.Increments.empty(), end_ns)
            return
        try:
            att = self._att.history(start_ns - self._margin_ns, end_ns + self._margin_ns)
            res = dv.compute_events(
                modes,
                pulses,
                accel,
                att,
                self.config,
                start_ns=start_ns,
                end_ns=end_ns,
                other_rcs_max_span_s=self.span_s,
            )
        except GncReplayError as exc:
            self._count("compute_failed", rejected=True)
            self.last_problem = f"event {start_ns}-{end_ns}: {exc}"
            self.get_logger().error(f"delta_v: {self.last_problem}")
            return
        for key, n in res.counts.items():
            self._count(key, n)
        for r in res.rejections:
            self.rejections[r.kind.value] = self.rejections.get(r.kind.value, 0) + 1
        for r in res.rejections[:5]:
            self.get_logger().warning(f"delta_v: rejected {r.where}: {r.message}")
        if res.rejections:
            r = res.rejections[-1]
            self.last_problem = f"{r.kind.value} {r.where}: {r.message}"
        self._reconcile(dv.per_interval(res.increments), end_ns)
        events = list(res.events)
        if end_ns == self._cut_by_end:  # the replay ended (or the player died) inside it
            reason = PARTIAL_EVENT
            events = [replace(e, flag_reasons=(*e.flag_reasons, reason)) for e in events]
        for e in events:
            self._event_seq += 1
            self.pub_event.publish(cv.dv_event_to_msg(e, self._event_seq))
            self.events.append(e)
            self.get_logger().info(
                f"delta_v: {e.event_id} {e.kind.name.lower()} {e.magnitude * 1e3:.3f} mm/s "
                f"RA {e.ra_dec_deg[0]:.3f} Dec {e.ra_dec_deg[1]:.3f} ({e.source})"
                + (f" FLAGGED: {e.flag_reason}" if e.flagged else "")
            )
        if events:
            self._write_products()
            self.publish_diagnostics()

    def _reconcile(self, batch: dv.Increments, end_ns: int) -> None:
        """Publish the window's intervals that were not streamed, and the difference where a
        streamed one differs from the window's compute_events (or has no counterpart)."""
        revised = 0
        late = 0
        for k, b in zip(batch.stamp_ns.tolist(), batch.dv_icrf, strict=True):
            s = self._streamed.pop(k, None)
            if s is None:
                self.pub_increment.publish(cv.dv_increment_to_msg(k, b))
                late += 1
            elif float(np.linalg.norm(b - s)) > 1e-9 * float(np.linalg.norm(b)) + 1e-15:
                self.pub_increment.publish(cv.dv_increment_to_msg(k, b - s))
                revised += 1
        while self._streamed:
            k = next(iter(self._streamed))
            if k > end_ns:
                break
            self.pub_increment.publish(cv.dv_increment_to_msg(k, -self._streamed.pop(k)))
            revised += 1
        if late:
            self._count("increments_at_event", late)
        if revised:
            self._count("increments_revised", revised)
            self.last_problem = (
                f"{revised} streamed increment(s) revised at the event ending {end_ns} "
                "(input out of time order)"
            )
            self.get_logger().warning(f"delta_v: {self.last_problem}")

    def _prune(self) -> None:
        oldest = self._pending[0][0] if self._pending else self._open_start
        if oldest is None:
            return
        cut = oldest - self.history_ns
        # the cut moves only when a window opens or is computed: prune then
        if cut == self._pruned_cut:
            return
        self._pruned_cut = cut
        self._modes.prune(cut, keep=1)
        self._pulses.prune(cut)
        self._accel.prune(cut)
        self._att.prune(cut, keep=1)

    def _write_products(self) -> None:
        if self.output_dir is None:
            return
        from gnc_replay import dv_cli

        records = [dv.event_to_dict(e) for e in self.events]
        try:
            self.output_dir.mkdir(parents=True, exist_ok=True)
            (self.output_dir / "dv_events.json").write_text(json.dumps(records, indent=1) + "\n")
            dv_cli.write_small_forces(
                dv_cli.small_forces_records(records), self.output_dir / "small_forces.csv", "csv"
            )
        except (OSError, GncReplayError) as exc:
            self._count("output_failed", rejected=True)
            self.last_problem = f"cannot write products: {exc}"
            self.get_logger().error(f"delta_v: {self.last_problem}")

    def flush(self) -> None:
        """Close the open window at the end of the data and compute everything pending."""
        if self._open_start is not None:
            ends = [m.stamp_ns + 1 for m in (self._modes.last,) if m is not None]
            ends += [a.stamp_ns + 1 for a in (self._accel.last,) if a is not None]
            ends += [
                p.stamp_ns + round(p.interval * tm.NS_PER_S) + 1
                for p in (self._pulses.last,)
                if p is not None
            ]
            end = max(ends, default=self._open_start)
            if end > self._open_start:
                self._close(end)
                self._cut_by_end = end  # its events are flagged: the data stopped inside
                self._open(end, self._open_id)
        self._process(final=True)

    # ------------------------------------------------------------------ diagnostics
    def diagnostics(self) -> DiagnosticStatus:
        """Current status (what /diagnostics carries)."""
        c = dict(self.counts)
        rejected = c.get("rejected", 0) + c.get("malformed", 0)
        values = {
            "events": str(len(self.events)),
            "events_flagged": str(sum(1 for e in self.events if e.flagged)),
            "pending_events": str(len(self._pending)),
            "pulses": str(c.get("pulses", 0)),
            "pulses_accepted": str(c.get("pulses_accepted", 0)),
            "accel_samples": str(c.get("accel_samples", 0)),
            "increments_streamed": str(c.get("increments_streamed", 0)),
            "increments_at_event": str(c.get("increments_at_event", 0)),
            "increments_revised": str(c.get("increments_revised", 0)),
            "rejected_total": str(rejected),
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
