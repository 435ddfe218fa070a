"""The ``delta_v`` node: ΔV events from thruster pulses and accelerometer counts.

Subscribes ``/thrusters/pulses`` (gnc_msgs/ThrusterPulses), ``/accel/counts``
(gnc_msgs/AccelCounts), ``/aacs/mode`` (gnc_msgs/AacsMode) and an attitude topic
(``attitude_topic``: ``/attitude/estimate``, ``/aacs/attitude`` or ``/truth/attitude``).
An event ends when ``/aacs/mode`` moves to another event; once the attitude has reached
``settle_s`` past its end (or at :meth:`DeltaVNode.flush`), the event is computed by
:func:`gnc_replay.core.dv.compute_events` (Roth eq. 1–3, uncertainty) and published:
``/dv/event`` (gnc_msgs/DeltaVEvent, transient local), ``/dv/increment``
(geometry_msgs/Vector3Stamped, ICRF, one per control interval, stamp = interval end) and
``/diagnostics``. With ``output_dir`` set, ``dv_events.json`` (the records of
:func:`gnc_replay.core.dv.event_to_dict`) and ``small_forces.csv`` (the ``dv-export``
format) are rewritten after every event.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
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
from gnc_replay.nodes import common, flow
from gnc_replay.nodes import conversions as cv

SENSOR_QOS = common.sensor_qos(2000)
EVENT_QOS = common.event_qos(100)
ATTITUDE_TOPICS = ("/attitude/estimate", "/aacs/attitude", "/truth/attitude")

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

        self._modes: list[tm.AacsModeState] = []
        self._pulses: list[tm.ThrusterPulses] = []
        self._accel: list[tm.AccelCounts] = []
        self._att_t: list[int] = []
        self._att_q: list[np.ndarray] = []
        self._latest_att: int | None = None
        self._pruned_cut: int | None = None
        self._open_start: int | None = None
        self._open_key: tuple[str, int | None] | None = None
        self._pending: list[tuple[int, int]] = []
        self.events: list[dv.DvEvent] = []
        self.counts: dict[str, int] = {}
        #: input rejected or products lost, by kind (a subset of ``counts``' meaning)
        self.rejections: dict[str, int] = {}
        self.last_problem = ""
        self._event_seq = 0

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
            self.create_subscription(msg_type, name, callback, SENSOR_QOS)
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
            self._pulses.append(cv.pulses_from_msg(msg))
        except SampleRejected as exc:
            self._malformed(exc)

    def _on_accel(self, msg: AccelCounts) -> None:
        try:
            self._accel.append(cv.accel_from_msg(msg))
        except SampleRejected as exc:
            self._malformed(exc)

    def _on_mode(self, msg: AacsMode) -> None:
        try:
            m = cv.mode_from_msg(msg)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        key = (m.event_id, None if m.event_id else int(m.control))
        if self._open_key is None:
            first = self._first_data_ns()
            if first is not None and first < m.stamp_ns:
                self._pending.append((first, m.stamp_ns))
            self._open_start, self._open_key = m.stamp_ns, key
        elif key != self._open_key and self._open_start is not None:
            self._pending.append((self._open_start, m.stamp_ns))
            self._open_start, self._open_key = m.stamp_ns, key
        self._modes.append(m)
        self._process(final=False)

    def _add_attitude(self, stamp_ns: int, q: np.ndarray) -> None:
        self._att_t.append(stamp_ns)
        self._att_q.append(q)
        if self._latest_att is None or stamp_ns > self._latest_att:
            self._latest_att = stamp_ns
        self._process(final=False)

    def _on_estimate(self, msg: AttitudeEstimate) -> None:
        try:
            est = cv.estimate_from_msg(msg)
        except SampleRejected as exc:
            self._malformed(exc)
            return
        self._add_attitude(est.stamp_ns, est.quaternion)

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

    # ------------------------------------------------------------------ processing
    def _first_data_ns(self) -> int | None:
        firsts = [p.stamp_ns for p in self._pulses[:1]] + [
            a.stamp_ns - round(a.interval * tm.NS_PER_S) for a in self._accel[:1]
        ]
        return min(firsts) if firsts else None

    def _process(self, final: bool) -> None:
        latest_att = self._latest_att
        while self._pending:
            start, end = self._pending[0]
            if not final and (latest_att is None or latest_att < end + self.settle_ns):
                return
            self._pending.pop(0)
            self._compute(start, end)
        self._prune()

    def _compute(self, start_ns: int, end_ns: int) -> None:
        s_s, e_s = start_ns / tm.NS_PER_S, end_ns / tm.NS_PER_S
        modes = [m for m in self._modes if start_ns <= m.stamp_ns < end_ns]
        pulses = dv.PulseTable.from_messages(
            [p for p in self._pulses if start_ns <= p.stamp_ns < end_ns]
        )
        accel = dv.AccelTable.from_messages(
            [a for a in self._accel if s_s <= a.stamp_ns / tm.NS_PER_S - a.interval / 2 < e_s]
        )
        if not len(pulses) and not len(accel) and not any(m.event_id for m in modes):
            return
        order = np.argsort(self._att_t, kind="stable")
        t = np.asarray(self._att_t, dtype=np.int64)[order] / tm.NS_PER_S
        q = np.asarray(self._att_q, dtype=np.float64).reshape(-1, 4)[order]
        try:
            att = dv.AttitudeHistory.from_arrays(t, q, self.max_gap_s)
            res = dv.compute_events(
                modes, pulses, accel, att, self.config, start_ns=start_ns, end_ns=end_ns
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
        inc = res.increments
        if len(inc):
            ends = np.round(inc.t_end * tm.NS_PER_S).astype(np.int64)
            keys, inv = np.unique(ends, return_inverse=True)
            sums = np.zeros((keys.size, 3))
            np.add.at(sums, inv, inc.dv_icrf)
            for k, dv_i in zip(keys, sums, strict=True):
                self.pub_increment.publish(cv.dv_increment_to_msg(int(k), dv_i))
        for e in res.events:
            self._event_seq += 1
            self.pub_event.publish(cv.dv_event_to_msg(e, self._event_seq))
            self.events.append(e)
            self.get_logger().info(
                f"delta_v: {e.event_id} {e.kind.name.lower()} {e.magnitude * 1e3:.3f} mm/s "
                f"RA {e.ra_dec_deg[0]:.3f} Dec {e.ra_dec_deg[1]:.3f} ({e.source})"
                + (f" FLAGGED: {e.flag_reason}" if e.flagged else "")
            )
        if res.events:
            self._write_products()
            self.publish_diagnostics()

    def _prune(self) -> None:
        oldest = self._pending[0][0] if self._pending else self._open_start
        if oldest is None:
            return
        cut = oldest - self.history_ns
        # the cut moves only when an event opens or is computed: prune then, not on every
        # message (a per-message O(buffer) pass made replays quadratic)
        if cut == self._pruned_cut:
            return
        self._pruned_cut = cut
        self._modes = [m for m in self._modes if m.stamp_ns >= cut] or self._modes[-1:]
        self._pulses = [p for p in self._pulses if p.stamp_ns >= cut]
        self._accel = [a for a in self._accel if a.stamp_ns >= cut]
        keep = [i for i, s in enumerate(self._att_t) if s >= cut]
        self._att_t = [self._att_t[i] for i in keep]
        self._att_q = [self._att_q[i] for i in keep]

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
        """Close the open event at the end of the data and compute everything pending."""
        if self._open_start is not None:
            ends = [p.stamp_ns + round(max(p.interval, 0.0) * tm.NS_PER_S) for p in self._pulses]
            ends += [a.stamp_ns for a in self._accel] + [m.stamp_ns for m in self._modes]
            end = max(ends) + 1
            if end > self._open_start:
                self._pending.append((self._open_start, end))
            self._open_start = end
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
