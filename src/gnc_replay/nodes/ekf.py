"""The ``ekf`` node: the ground multiplicative EKF on the replayed IRU and SRU streams.

Subscribes ``/iru/rates`` (gnc_msgs/IruPacket, a whole packet per callback),
``/sru/attitude`` (gnc_msgs/SruFix) and ``/aacs/mode`` (gnc_msgs/AacsMode, for the
calibration command). Publishes ``/attitude/estimate`` (gnc_msgs/AttitudeEstimate,
decimated to ``publish_rate_hz`` of bag time), the same estimates in chunks of
``history_chunk`` on ``/attitude/history`` (gnc_msgs/AttitudeHistory: what the
reacquisition and ΔV nodes take), ``/attitude/reacquisition``
(gnc_msgs/ReacquisitionEvent, transient local), ``/attitude/calibration``
(gnc_msgs/EkfCalibration, transient local: each gyro-calibration segment as it ends,
:class:`gnc_replay.core.iru.CalibrationSegments`) and ``/diagnostics``
(diagnostic_msgs/DiagnosticArray). Runs on ``/clock`` (``use_sim_time``); a backwards jump
of the clock or of the data stamps resets the filter and says so. All maths is in
:mod:`gnc_replay.core.mekf`.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from gnc_msgs.msg import (
    AacsMode,
    AttitudeEstimate,
    AttitudeHistory,
    EkfCalibration,
    IruPacket,
    ReacquisitionEvent,
    SruFix,
)
from rclpy.clock import Clock as RosClock
from rclpy.clock import JumpThreshold, TimeJump
from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from rclpy.node import Node

from gnc_replay import params
from gnc_replay.core import iru, mekf, ordering
from gnc_replay.core import telemetry as tm
from gnc_replay.core.dedup import DuplicateFilter
from gnc_replay.core.spec import setting
from gnc_replay.errors import SampleRejected
from gnc_replay.io import checkpoint as ckpt
from gnc_replay.nodes import cdr, checkpointing, checks, common, flow, ordered, protocol
from gnc_replay.nodes import msgs as cv
from gnc_replay.nodes.cdr import HistoryBuffer

#: Sensor streams: reliable and deep enough for a burst of packets between spins.
SENSOR_QOS = common.sensor_qos(200)
#: Reacquisition events are rare and matter: late joiners get the last few.
EVENT_QOS = common.event_qos(50)
#: A /attitude/history chunk that stopped growing for this long (wall s) is sent.
IDLE_FLUSH_S = 0.1
#: Bad-input kinds of valid SRU fixes the filter did not use (star misidentification).
FIX_REJECTIONS = ("fix_gated", "fix_unconfirmed")
#: So many rejected fixes are logged one by one; the rest are counted (throttled log).
LOGGED_FIX_REJECTIONS = 20
#: The IRU, SRU and mode streams share one order buffer (the filter merges them by stamp).
_GROUP = "player"


@dataclass(frozen=True, kw_only=True)
class EkfNodeSettings(params.ResumableSettings):
    """The ``ekf`` parameters that are not :class:`~gnc_replay.core.mekf.MekfConfig` fields.

    ``calibration`` is matched case-insensitively (stored in lower case).
    """

    publish_rate_hz: float = setting(
        description="/attitude/estimate rate in bag time (<= 0: every sample)",
        unit="Hz",
        low=-1.0,
        high=1e3,
    )
    calibration: str = setting(
        description="15-state gyro calibration: off, on, or auto (/aacs/mode)",
        choices=("off", "on", "auto"),
    )
    diagnostics_period_s: float = setting(
        description="/diagnostics period (node clock)", unit="s", low=0.01, high=3600.0
    )
    quaternion_norm_tolerance: float = checks.norm_tolerance_setting()
    iru_max_samples_per_packet: int = checks.iru_max_samples_setting()
    iru_min_sample_spacing_s: float = checks.iru_min_spacing_setting()
    reorder_window_s: float = ordering.window_setting()
    history_chunk: int = setting(
        description="estimates per /attitude/history message (sent sooner before a "
        "reacquisition, a checkpoint, the end, or when the input pauses)",
        low=1,
        high=4096,
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "calibration", str(self.calibration).lower())

    def derived(self) -> dict[str, Any]:
        """The :class:`~gnc_replay.core.mekf.MekfConfig` fields these settings decide."""
        rate = self.publish_rate_hz
        return {
            "calibration": self.calibration == "on",
            "output_interval_s": 1.0 / rate if rate > 0.0 else 0.0,
        }


class EkfNode(Node):
    """ROS adapter of :class:`gnc_replay.core.mekf.Mekf`."""

    def __init__(self, node_name: str = "ekf", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        defaults = params.node_defaults("ekf")
        common.use_sim_time_from_config(self, defaults, kwargs)
        source = "config/ekf.yaml"
        self.settings = params.declare_settings(self, EkfNodeSettings, defaults, source=source)
        self.config = params.declare_settings(
            self, mekf.MekfConfig, defaults, source=source, derived=self.settings.derived()
        )
        self.filter = mekf.Mekf(self.config)
        #: the SRU fixes' unit-norm rule: counts the quantised fixes it renormalised
        self.norm = tm.UnitNorm(self.settings.quaternion_norm_tolerance)
        self.iru_bounds = checks.iru_bounds(self.settings)
        #: messages of the player's topics already processed: a repeat is dropped
        self.duplicates = DuplicateFilter()

        self._est_seq = 0
        self._reacq_seq = 0
        self.bad_counts: dict[str, int] = {}
        self._last_bad: mekf.BadInput | None = None
        self._last_reset: mekf.Reset | None = None
        self._iru_samples = 0
        self._fixes = 0
        self._window_updates = 0
        self._window_start_ns: int | None = None
        self._update_rate_hz = 0.0
        self._last_clock_ns: int | None = None
        self.reacquisitions: list[mekf.Reacquisition] = []
        self._suspend_names: list[tuple[int, str]] = []
        #: the IRU, SRU and mode streams in header-stamp order
        self.input = ordered.OrderedInput(self, self.settings.reorder_window_s, "ekf")
        #: resets by kind (the reason with its numbers taken out): count, first reason
        self._resets: dict[str, tuple[int, mekf.Reset]] = {}

        self.pub_estimate = self.create_publisher(AttitudeEstimate, "/attitude/estimate", 100)
        self.pub_history = self.create_publisher(AttitudeHistory, cdr.HISTORY_TOPIC, 100)
        self._chunk = HistoryBuffer(self.settings.history_chunk)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(IDLE_FLUSH_S, self._history_idle, clock=steady)
        self.pub_reacq = self.create_publisher(
            ReacquisitionEvent, "/attitude/reacquisition", EVENT_QOS
        )
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.calibrations = iru.CalibrationSegments(self.config)
        self.pub_calibration = self.create_publisher(
            EkfCalibration, "/attitude/calibration", EVENT_QOS
        )
        topics = (
            (IruPacket, "/iru/rates", self._on_iru),
            (SruFix, "/sru/attitude", self._on_sru),
            (AacsMode, "/aacs/mode", self._on_mode),
        )
        self._ack = flow.acknowledger(
            self,
            [t for _, t, _ in topics],
            self.settings.ack_every,
            outputs=(self.pub_estimate, self.pub_history, self.pub_reacq),
        )
        for msg_type, topic, callback in topics:
            self.create_subscription(  # the two 1 Hz streams come as bytes (conversions)
                msg_type,
                topic,
                flow.acking(self._ack, topic, callback),
                SENSOR_QOS,
                raw=topic != "/aacs/mode",
            )
        self._diag_timer = self.create_timer(
            self.settings.diagnostics_period_s, self.publish_diagnostics
        )
        threshold = JumpThreshold(
            min_forward=None,
            min_backward=Duration(nanoseconds=-max(1, int(self.config.time_jump_s * 1e9))),
            on_clock_change=False,
        )
        self._jump_handle = self.get_clock().create_jump_callback(
            threshold, post_callback=self._on_clock_jump
        )
        self.get_logger().info(
            f"ekf: {self.filter.n_states} states, calibration {self.settings.calibration}, "
            f"gate p={self.config.gate_probability}, estimates at "
            f"{self.settings.publish_rate_hz:g} Hz"
        )
        self._ckpt = checkpointing.NodeCheckpoint(
            self,
            "ekf",
            self.settings.checkpoint_path,
            self.settings.checkpoint_period_s,
            self._ack,
            lambda kind, stamp_ns, detail: self._bad(mekf.BadInput(stamp_ns, kind, detail)),
        )
        self._ckpt.resume(self._restore, self._afresh)

    # ------------------------------------------------------------------ checkpoint
    def _restore(self, cp: ckpt.Checkpoint) -> str:
        meta = cp.meta
        self.filter.import_state(meta["filter"], cp.arrays)
        self._est_seq = int(meta["est_seq"])
        self._reacq_seq = int(meta["reacq_seq"])
        self.bad_counts = {str(k): int(v) for k, v in meta["bad_counts"].items()}
        self._iru_samples = int(meta["iru_samples"])
        self._fixes = int(meta["fixes"])
        self._suspend_names = [(int(t), str(n)) for t, n in meta["suspend_names"]]
        self.calibrations.import_state(meta.get("calibration_segments"))
        return "data after it until now is not in the state"

    def _afresh(self) -> None:
        self.filter = mekf.Mekf(self.config)

    def checkpoint(self, topic: str = "", force: bool = False) -> None:
        """Save the state when ``checkpoint_period_s`` of bag time passed (or ``force``).

        Args:
            topic: the player topic being processed (counted as done: its ack follows).
            force: save now.
        """
        f = self.filter
        now = f.newest_iru_ns
        if now is None or not self._ckpt.due(now, force):
            return
        self._send_history()  # what the state has produced is out before it is saved
        state, arrays = f.export_state()
        meta = {
            "filter": state,
            "est_seq": self._est_seq,
            "reacq_seq": self._reacq_seq,
            "bad_counts": self.bad_counts,
            "iru_samples": self._iru_samples,
            "fixes": self._fixes,
            "suspend_names": self._suspend_names[-64:],
            "calibration_segments": self.calibrations.export_state(),
        }
        self._ckpt.save(now, meta, arrays, topic)

    # ------------------------------------------------------------------ callbacks
    def _on_iru(self, data: bytes) -> None:
        try:
            samples = cdr.iru_from_cdr(data, bounds=self.iru_bounds)
        except SampleRejected as exc:
            self._bad(mekf.BadInput(cdr.stamp_raw(data) or 0, "iru_malformed", str(exc)))
            return
        if self._duplicate("/iru/rates", samples.seq, cdr.stamp_raw(data) or 0):
            return
        self._iru_samples += len(samples)
        self._ckpt.resumed(int(samples.stamp_ns[0]) if len(samples.stamp_ns) else 0)
        stamp = int(samples.stamp_ns[-1]) if len(samples.stamp_ns) else cdr.stamp_raw(data)
        self.input.feed(stamp or 0, "/iru/rates", self._take_iru, samples, _GROUP)
        self.checkpoint("/iru/rates")

    def _take_iru(self, samples: tm.IruSamples) -> None:
        self._emit(self.filter.add_iru(samples))

    def _on_sru(self, data: bytes) -> None:
        stamp = cdr.stamp_raw(data) or 0
        try:
            fix = cdr.sru_from_cdr(data, norm=self.norm)
        except SampleRejected as exc:
            self._bad(mekf.BadInput(stamp, "fix_rejected", str(exc)))
            return
        if self._duplicate("/sru/attitude", fix.seq, fix.stamp_ns):
            return
        self._fixes += 1
        self._ckpt.resumed(stamp)
        self.input.feed(int(fix.stamp_ns), "/sru/attitude", self._take_fix, fix, _GROUP)
        self.checkpoint("/sru/attitude")

    def _take_fix(self, fix: tm.SruFix) -> None:
        self._emit(self.filter.add_fix(fix))

    def _on_mode(self, msg: AacsMode) -> None:
        try:
            mode = cv.mode_from_msg(msg)
        except SampleRejected as exc:
            self._bad(mekf.BadInput(cv.time_to_ns(msg.header.stamp), "mode_rejected", str(exc)))
            return
        if self._duplicate("/aacs/mode", mode.seq, mode.stamp_ns):
            return
        self.input.feed(mode.stamp_ns, "/aacs/mode", self._take_mode, mode, _GROUP)

    def _take_mode(self, mode: tm.AacsModeState) -> None:
        if mode.phase == tm.Phase.SID_SUSPEND and mode.event_id:
            self._suspend_names.append((mode.stamp_ns, mode.event_id))
        if self.settings.calibration != "auto" or mode.gyro_calibration == self.filter.calibration:
            return
        self.get_logger().info(
            f"ekf: gyro calibration {'on' if mode.gyro_calibration else 'off'} by /aacs/mode "
            f"at {mode.stamp_ns / tm.NS_PER_S:.3f} s"
        )
        self._emit(self.filter.set_calibration(mode.gyro_calibration, mode.stamp_ns))

    def _on_clock_jump(self, jump: TimeJump) -> None:
        delta = jump.delta.nanoseconds / 1e9
        self._last_clock_ns = self._clock_ns()
        self.reset(f"clock jumped backwards by {-delta:.3f} s")

    def _clock_ns(self) -> int | None:
        now = self.get_clock().now().nanoseconds
        return int(now) if now > 0 else None

    def _duplicate(self, topic: str, seq: int, stamp_ns: int) -> bool:
        """Whether a message of ``topic`` (sound: it passed its checks) repeats one already
        processed; then it is counted (kind ``duplicate TOPIC``) and dropped, and only a
        topic's first duplicate is logged."""
        dup = self.duplicates.check(topic, seq, stamp_ns)
        if dup is None:
            return False
        kind = f"duplicate {dup.topic}"
        self.bad_counts[kind] = self.bad_counts.get(kind, 0) + 1
        self._last_bad = mekf.BadInput(dup.stamp_ns, kind, dup.describe())
        if dup.first:
            self.get_logger().warning(f"ekf: {dup.describe()} (further ones counted)")
        return True

    # ------------------------------------------------------------------ outputs
    def reset(self, reason: str) -> None:
        """Reset the filter (attitude, bias, buffers) and say so."""
        now = self._clock_ns() or 0
        self._emit(self.filter.reset(now, reason))

    def _bad(self, bad: mekf.BadInput) -> None:
        self.bad_counts[bad.kind] = self.bad_counts.get(bad.kind, 0) + bad.count
        self._last_bad = bad
        line = f"ekf: {bad.kind} at {bad.stamp_ns / tm.NS_PER_S:.3f} s: {bad.detail}"
        fixes = sum(self.bad_counts.get(k, 0) for k in FIX_REJECTIONS)
        if bad.kind in FIX_REJECTIONS and fixes <= LOGGED_FIX_REJECTIONS:
            # each rejected fix is named (they are rare; a flood is throttled below)
            more = "; further rejected fixes are counted" * (fixes == LOGGED_FIX_REJECTIONS)
            self.get_logger().warning(line + more)
            return
        self.get_logger().warning(line, throttle_duration_sec=5.0)

    def _emit(self, result: mekf.StepResult) -> None:
        if result is mekf.NOTHING:
            return
        for segment in self.calibrations.feed(result):
            self.pub_calibration.publish(cv.ekf_calibration_to_msg(segment))
        chunk = self._chunk
        for est in result.estimates:
            self._est_seq += 1
            self.pub_estimate.publish(cdr.estimate_to_cdr(est, self._est_seq))
            if chunk.add(self._est_seq, est):
                self._send_history()
        if result.reacquisitions:
            self._send_history()  # the history up to a reacquisition goes out before it
        for r in map(self._named, result.reacquisitions):
            self._reacq_seq += 1
            self._ckpt.save_next()  # the state after a reacquisition is saved at once
            self.reacquisitions.append(r)
            self.pub_reacq.publish(cv.reacquisition_to_msg(r, self._reacq_seq))
            theta = np.asarray(r.error_body) * 1e3
            self.get_logger().info(
                f"ekf: reacquisition {r.suspend_id} after {r.duration_s:.1f} s: theta = "
                f"[{theta[0]:.4f}, {theta[1]:.4f}, {theta[2]:.4f}] mrad (body)"
            )
        for u in result.updates:
            if u.accepted and u.kind == "update":
                self._window_updates += 1
        for bad in result.bad_inputs:
            self._bad(bad)
        for reset in result.resets:
            self._last_reset = reset
            kind = re.sub(r"\d+(\.\d+)?", "N", reset.reason)
            n, first = self._resets.get(kind, (0, reset))
            self._resets[kind] = (n + 1, first)
            if n == 0:  # once per kind; the counts at the end (flush)
                self.get_logger().warning(
                    f"ekf: reset at {reset.stamp_ns / tm.NS_PER_S:.3f} s: {reset.reason}"
                    " (further resets of this kind are counted)"
                )
        if result.bad_inputs or result.resets:
            self.publish_diagnostics()

    def _send_history(self) -> None:
        """Publish the estimates held for ``/attitude/history`` (none: nothing)."""
        data = self._chunk.take()
        if data is not None:
            self.pub_history.publish(data)

    def _history_idle(self) -> None:
        """Send a chunk that stopped growing (the input paused, or the replay ended)."""
        if self._chunk.stalled():
            self._send_history()

    def _named(self, r: mekf.Reacquisition) -> mekf.Reacquisition:
        """Name a suspend after the AACS event (SID_SUSPEND phase) that announced it."""
        margin = round(self.config.suspend_gap_s * tm.NS_PER_S)
        names = [
            name
            for stamp, name in self._suspend_names
            if r.suspend_start_ns - margin <= stamp <= r.suspend_end_ns
        ]
        return dataclasses.replace(r, suspend_id=names[-1]) if names else r

    def diagnostics(self) -> DiagnosticStatus:
        """Current diagnostic status (what /diagnostics carries)."""
        f = self.filter
        t = f.time_ns
        if t is not None:
            if self._window_start_ns is None or t < self._window_start_ns:
                self._window_start_ns = t
                self._window_updates = 0
            elif t - self._window_start_ns >= tm.NS_PER_S:
                span = (t - self._window_start_ns) / tm.NS_PER_S
                self._update_rate_hz = self._window_updates / span
                self._window_start_ns = t
                self._window_updates = 0
        since = math.inf
        if t is not None and f.last_fix_ns is not None:
            since = (t - f.last_fix_ns) / tm.NS_PER_S
        mode = "uninitialized" if not f.initialized else f.mode.name.lower()
        trace = float(np.trace(f.P)) if f.initialized else 0.0
        att_trace = float(np.trace(f.P[:3, :3])) if f.initialized else 0.0
        counts = dict(self.bad_counts)
        values = {
            "mode": mode,
            "n_states": str(f.n_states),
            "time_since_fix_s": f"{since:.3f}",
            "gate_rejections": str(f.counters.get("gate_rejections", 0)),
            "covariance_trace": f"{trace:.6e}",
            "attitude_covariance_trace_rad2": f"{att_trace:.6e}",
            "update_rate_hz": f"{self._update_rate_hz:.3f}",
            "updates": str(f.counters.get("updates", 0)),
            "iru_samples": str(self._iru_samples),
            "sru_messages": str(self._fixes),
            "reacquisitions": str(self._reacq_seq),
            "resets": str(f.reset_count),
            "pending": str(f.pending),
            "bad_input_total": str(sum(counts.values())),
            **checks.norm_diagnostics(self.norm),
        }
        for kind in sorted(counts):
            values[f"bad.{kind}"] = str(counts[kind])
        if self._last_bad is not None:
            b = self._last_bad
            values["last_bad_input"] = f"{b.kind} at {b.stamp_ns / tm.NS_PER_S:.3f} s: {b.detail}"
        if self._last_reset is not None:
            r = self._last_reset
            values["last_reset"] = f"at {r.stamp_ns / tm.NS_PER_S:.3f} s: {r.reason}"
        level = DiagnosticStatus.OK
        message = mode
        if mode != "star_aided":
            level = DiagnosticStatus.WARN
        if self._last_reset is not None:
            message += f"; last reset: {self._last_reset.reason}"
        if counts:
            message += f"; {sum(counts.values())} bad input(s)"
        return DiagnosticStatus(
            level=level,
            name=f"{self.get_name()}: attitude EKF",
            message=message,
            hardware_id="gnc_replay",
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )

    def publish_diagnostics(self) -> None:
        """Publish /diagnostics now."""
        now = self._clock_ns()
        last = self._last_clock_ns
        if now is not None and last is not None and now < last - self.config.time_jump_s * 1e9:
            self._last_clock_ns = now
            self.reset(f"clock jumped backwards by {(last - now) / tm.NS_PER_S:.3f} s")
        self._last_clock_ns = now
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostics()]
        self.pub_diag.publish(msg)

    def flush(self) -> None:
        """Process everything buffered (end of a replay); say once what was reset."""
        self.input.drain()
        self._emit(self.filter.flush())
        self._send_history()
        for segment in self.calibrations.close():
            self.pub_calibration.publish(cv.ekf_calibration_to_msg(segment))
        for line in self.duplicates.summary():
            self.get_logger().warning(f"ekf: {line}")
        for n, first in self._resets.values():
            if n > 1:
                self.get_logger().warning(
                    f"ekf: {n} resets like the one at {first.stamp_ns / tm.NS_PER_S:.3f} s: "
                    f"{first.reason}"
                )
        self._resets = {k: v for k, v in self._resets.items() if v[0] <= 1}

    # ------------------------------------------------------------------ graph protocol
    @property
    def acks_player(self) -> bool:
        """The node acknowledges the player messages it processed (``ack_every`` > 0)."""
        return self._ack is not None

    def rejections(self) -> dict[str, int]:
        """Nonzero counts of bad input by kind (:class:`~gnc_replay.core.mekf.BadInput`),
        and of input dropped as late (``late_input``)."""
        return protocol.nonzero({**self.bad_counts, **self.input.rejections()})

    def last_rejection(self) -> str:
        """The detail of the last bad input (or late input); "" when none."""
        if self._last_bad is not None:
            return self._last_bad.detail
        return self.input.last_late

    def open_suspend_start_ns(self) -> int | None:
        """Bag time where the filter's open SID suspend started, UTC POSIX ns, else None."""
        return self.filter.open_suspend_start_ns


def main(args: Sequence[str] | None = None) -> int:
    """Run the node alone: ``python -m gnc_replay.nodes.ekf`` = ``gnc-replay node ekf``."""
    return common.main_for("ekf", args)


if __name__ == "__main__":
    sys.exit(main())
