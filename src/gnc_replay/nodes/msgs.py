"""Message ↔ array/dataclass conversions: the message builders and readers of the nodes.

Nodes call these (or their raw counterparts in :mod:`gnc_replay.nodes.cdr`) to cross
between ROS messages and the core. Each ``*_from_msg`` validates what the core relies on
and raises :class:`gnc_replay.errors.SampleRejected` (naming the topic and sequence
number) on damaged input; each ``*_to_msg`` builds a fresh message.
"""

from __future__ import annotations

from array import array
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion, Vector3
from gnc_msgs.msg import AacsMode, AccelCounts, IruPacket, OnboardAttitude, SruFix, ThrusterPulses

from gnc_replay.core import telemetry as tm
from gnc_replay.errors import SampleRejected
from gnc_replay.nodes import checks

Array = tm.Array


# --- common ------------------------------------------------------------------------------


def time_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time → UTC POSIX nanoseconds."""
    return int(stamp.sec) * tm.NS_PER_S + int(stamp.nanosec)


def ns_to_time(stamp_ns: int) -> Time:
    """UTC POSIX nanoseconds → builtin_interfaces/Time (floor division, as rclpy)."""
    sec, nanosec = divmod(int(stamp_ns), tm.NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def vector3_to_array(v: Vector3) -> Array:
    """geometry_msgs/Vector3 → (3,) array."""
    return np.array((v.x, v.y, v.z))


def array_to_vector3(a: Any) -> Vector3:
    """(3,) array → geometry_msgs/Vector3."""
    return Vector3(x=float(a[0]), y=float(a[1]), z=float(a[2]))


def quaternion_to_array(q: Quaternion) -> Array:
    """geometry_msgs/Quaternion → (4,) array (x, y, z, w). No normalization."""
    return np.array((q.x, q.y, q.z, q.w))


def array_to_quaternion(a: Any) -> Quaternion:
    """(4,) array (x, y, z, w) → geometry_msgs/Quaternion."""
    return Quaternion(x=float(a[0]), y=float(a[1]), z=float(a[2]), w=float(a[3]))


# --- sensors (IRU, SRU, onboard attitude) ------------------------------------------------


def iru_from_msg(
    msg: IruPacket, topic: str = "/iru/rates", bounds: tm.IruBounds | None = None
) -> tm.IruSamples:
    """gnc_msgs/IruPacket → :class:`IruSamples` (``bounds``: see
    :func:`~gnc_replay.nodes.checks.iru_samples`).

    Raises:
        SampleRejected: when the arrays' lengths do not agree (N stamps, 3N values), or
            the packet exceeds ``bounds``.
    """
    return checks.iru_samples(
        checks.int_array(msg.stamp_ns),
        checks.float_array(msg.rate),
        checks.float_array(msg.delta_angle),
        msg.sample_interval,
        msg.unit_id,
        msg.seq,
        topic,
        bounds,
    )


def iru_to_msg(samples: tm.IruSamples, frame_id: str = "body") -> IruPacket:
    """:class:`IruSamples` → gnc_msgs/IruPacket (header stamp = last sample)."""
    msg = IruPacket()
    msg.header.frame_id = frame_id
    if len(samples):
        msg.header.stamp = ns_to_time(int(samples.stamp_ns[-1]))
    msg.seq = int(samples.seq)
    msg.unit_id = int(samples.unit_id)
    msg.sample_interval = float(samples.sample_interval)
    msg.stamp_ns = array("q", np.ascontiguousarray(samples.stamp_ns, dtype=np.int64).tobytes())
    msg.rate = array("d", np.ascontiguousarray(samples.rate, dtype=np.float64).tobytes())
    msg.delta_angle = array(
        "d", np.ascontiguousarray(samples.delta_angle, dtype=np.float64).tobytes()
    )
    return msg


def sru_from_msg(
    msg: SruFix, topic: str = "/sru/attitude", norm: tm.UnitNorm | None = None
) -> tm.SruFix:
    """gnc_msgs/SruFix → :class:`SruFix`.

    A valid fix must carry a unit quaternion (within the tolerance of ``norm``, the
    consumer's rule, or the strict one when None; renormalized) and positive finite sigmas;
    a status message (valid = false) is passed on as is.

    Raises:
        SampleRejected: on an unknown star-ID state or a damaged valid fix.
    """
    a = msg.attitude
    return checks.sru_fix(
        time_to_ns(msg.header.stamp),
        msg.seq,
        msg.unit_id,
        msg.sid_state,
        bool(msg.valid),
        (a.x, a.y, a.z, a.w),
        tuple(np.asarray(msg.sigma, dtype=np.float64).tolist()),
        msg.stars_identified,
        topic,
        norm,
    )


def sru_to_msg(fix: tm.SruFix, frame_id: str = "body") -> SruFix:
    """:class:`SruFix` → gnc_msgs/SruFix."""
    msg = SruFix()
    msg.header.stamp = ns_to_time(fix.stamp_ns)
    msg.header.frame_id = frame_id
    msg.seq = int(fix.seq)
    msg.unit_id = int(fix.unit_id)
    msg.sid_state = int(fix.state)
    msg.valid = bool(fix.valid)
    msg.attitude = array_to_quaternion(fix.quaternion)
    msg.sigma = np.asarray(fix.sigma, dtype=np.float64)
    msg.stars_identified = int(fix.stars)
    return msg


def onboard_from_msg(
    msg: OnboardAttitude, topic: str = "/aacs/attitude", norm: tm.UnitNorm | None = None
) -> tm.OnboardAttitude:
    """gnc_msgs/OnboardAttitude → :class:`OnboardAttitude` (``norm``: as :func:`sru_from_msg`).

    Raises:
        SampleRejected: on a non-unit quaternion, non-finite rate or unknown mode.
    """
    a, w = msg.attitude, msg.rate
    return checks.onboard_attitude(
        time_to_ns(msg.header.stamp),
        msg.seq,
        (a.x, a.y, a.z, a.w),
        (w.x, w.y, w.z),
        msg.mode,
        topic,
        norm,
    )


def onboard_to_msg(att: tm.OnboardAttitude, frame_id: str = "body") -> OnboardAttitude:
    """:class:`OnboardAttitude` → gnc_msgs/OnboardAttitude."""
    msg = OnboardAttitude()
    msg.header.stamp = ns_to_time(att.stamp_ns)
    msg.header.frame_id = frame_id
    msg.seq = int(att.seq)
    msg.attitude = array_to_quaternion(att.quaternion)
    msg.rate = array_to_vector3(att.rate)
    msg.mode = int(att.mode)
    return msg


# --- actuators and mode (RCS, accelerometer, AACS) ---------------------------------------


def pulses_from_msg(msg: ThrusterPulses, topic: str = "/thrusters/pulses") -> tm.ThrusterPulses:
    """gnc_msgs/ThrusterPulses → :class:`ThrusterPulses`.

    Only the structure is checked here; thruster ids and on-times are validated against
    the configured geometry by the ΔV core.

    Raises:
        SampleRejected: when ids and on-times differ in length, or the interval is not
            in (0, 10] s.
    """
    ids = np.asarray(list(msg.thruster_ids), dtype=np.int64)
    on = checks.float_array(msg.on_time)
    if ids.shape != on.shape:
        raise SampleRejected(
            f"{ids.shape[0]} thruster ids but {on.shape[0]} on-times", checks.locate(topic, msg.seq)
        )
    checks.check_interval(float(msg.interval), "control", checks.locate(topic, msg.seq))
    return tm.ThrusterPulses(
        stamp_ns=time_to_ns(msg.header.stamp),
        interval=float(msg.interval),
        thruster_ids=ids,
        on_time=on,
        seq=int(msg.seq),
    )


def pulses_to_msg(p: tm.ThrusterPulses, frame_id: str = "body") -> ThrusterPulses:
    """:class:`ThrusterPulses` → gnc_msgs/ThrusterPulses."""
    msg = ThrusterPulses()
    msg.header.stamp = ns_to_time(p.stamp_ns)
    msg.header.frame_id = frame_id
    msg.seq = int(p.seq)
    msg.interval = float(p.interval)
    msg.thruster_ids = [int(i) for i in p.thruster_ids]
    msg.on_time = array("d", np.ascontiguousarray(p.on_time, dtype=np.float64).tobytes())
    return msg


def accel_from_msg(msg: AccelCounts, topic: str = "/accel/counts") -> tm.AccelCounts:
    """gnc_msgs/AccelCounts → :class:`AccelCounts`.

    Raises:
        SampleRejected: on a non-finite interval, projection or thrust direction, or an
            interval not in (0, 10] s.
    """
    direction = vector3_to_array(msg.thrust_direction)
    gimbal = np.asarray(msg.gimbal_angle, dtype=np.float64)
    values = np.concatenate((direction, gimbal, [msg.interval, msg.z_pre_aim, msg.delta_z]))
    if not np.all(np.isfinite(values)):
        raise SampleRejected("non-finite accelerometer field", checks.locate(topic, msg.seq))
    checks.check_interval(float(msg.interval), "accelerometer", checks.locate(topic, msg.seq))
    return tm.AccelCounts(
        stamp_ns=time_to_ns(msg.header.stamp),
        interval=float(msg.interval),
        delta_v_dn=int(msg.delta_v_dn),
        gimbal_angle=gimbal,
        thrust_direction=direction,
        z_pre_aim=float(msg.z_pre_aim),
        delta_z=float(msg.delta_z),
        engine_on=bool(msg.engine_on),
        seq=int(msg.seq),
    )


def accel_to_msg(a: tm.AccelCounts, frame_id: str = "body") -> AccelCounts:
    """:class:`AccelCounts` → gnc_msgs/AccelCounts."""
    msg = AccelCounts()
    msg.header.stamp = ns_to_time(a.stamp_ns)
    msg.header.frame_id = frame_id
    msg.seq = int(a.seq)
    msg.interval = float(a.interval)
    msg.delta_v_dn = int(a.delta_v_dn)
    msg.gimbal_angle = np.asarray(a.gimbal_angle, dtype=np.float64)
    msg.thrust_direction = array_to_vector3(a.thrust_direction)
    msg.z_pre_aim = float(a.z_pre_aim)
    msg.delta_z = float(a.delta_z)
    msg.engine_on = bool(a.engine_on)
    return msg


def mode_from_msg(msg: AacsMode, topic: str = "/aacs/mode") -> tm.AacsModeState:
    """gnc_msgs/AacsMode → :class:`AacsModeState`.

    Raises:
        SampleRejected: on an unknown control mode or phase, or a non-finite commanded ΔV.
    """
    where = checks.locate(topic, msg.seq)
    try:
        control = tm.ControlMode(msg.control_mode)
        phase = tm.Phase(msg.phase)
    except ValueError as exc:
        raise SampleRejected(str(exc), where) from exc
    dv = None
    if msg.commanded_dv_valid:
        dv = vector3_to_array(msg.commanded_dv)
        if not np.all(np.isfinite(dv)):
            raise SampleRejected(f"commanded dV {dv.tolist()} is not finite", where)
    return tm.AacsModeState(
        stamp_ns=time_to_ns(msg.header.stamp),
        control=control,
        phase=phase,
        event_id=str(msg.event_id),
        commanded_dv_icrf=dv,
        gyro_calibration=bool(msg.gyro_calibration),
        seq=int(msg.seq),
    )


def mode_to_msg(m: tm.AacsModeState) -> AacsMode:
    """:class:`AacsModeState` → gnc_msgs/AacsMode."""
    msg = AacsMode()
    msg.header.stamp = ns_to_time(m.stamp_ns)
    msg.seq = int(m.seq)
    msg.control_mode = int(m.control)
    msg.phase = int(m.phase)
    msg.event_id = m.event_id
    if m.commanded_dv_icrf is not None:
        msg.commanded_dv = array_to_vector3(m.commanded_dv_icrf)
        msg.commanded_dv_valid = True
    msg.gyro_calibration = bool(m.gyro_calibration)
    return msg


# --- ekf ---------------------------------------------------------------------------------


def estimate_to_msg(est: Any, seq: int = 0, frame_id: str = "body") -> Any:
    """:class:`gnc_replay.core.mekf.Estimate` → gnc_msgs/AttitudeEstimate."""
    from gnc_msgs.msg import AttitudeEstimate

    msg = AttitudeEstimate()
    msg.header.stamp = ns_to_time(est.stamp_ns)
    msg.header.frame_id = frame_id
    msg.seq = int(seq)
    msg.attitude = array_to_quaternion(est.quaternion)
    msg.rate = array_to_vector3(est.rate)
    msg.gyro_bias = array_to_vector3(est.bias)
    msg.scale_factor = np.asarray(est.scale_factor, dtype=np.float64)
    msg.misalignment = np.asarray(est.misalignment, dtype=np.float64)
    msg.n_states = int(est.n_states)
    msg.covariance = array("d", np.ascontiguousarray(est.covariance, dtype=np.float64).tobytes())
    msg.mode = int(est.mode)
    since = float(est.time_since_fix)
    msg.time_since_fix = since if np.isfinite(since) else -1.0
    return msg


def estimate_from_msg(
    msg: Any, topic: str = "/attitude/estimate", norm: tm.UnitNorm | None = None
) -> Any:
    """gnc_msgs/AttitudeEstimate → :class:`gnc_replay.core.mekf.Estimate` (``norm``: as
    :func:`sru_from_msg`).

    ``time_since_fix`` < 0 (no fix yet) becomes inf.

    Raises:
        SampleRejected: on a non-unit quaternion, a covariance not n × n or an unknown mode.
    """
    from gnc_replay.core import mekf

    where = checks.locate(topic, msg.seq)
    q = checks.unit_quaternion(quaternion_to_array(msg.attitude), where, norm)
    n = int(msg.n_states)
    cov = checks.float_array(msg.covariance)
    if cov.shape[0] != n * n:
        raise SampleRejected(f"covariance has {cov.shape[0]} values for {n} states", where)
    try:
        mode = mekf.FilterMode(msg.mode)
    except ValueError as exc:
        raise SampleRejected(f"unknown estimator mode {msg.mode}", where) from exc
    since = float(msg.time_since_fix)
    return mekf.Estimate(
        stamp_ns=time_to_ns(msg.header.stamp),
        quaternion=q,
        rate=vector3_to_array(msg.rate),
        bias=vector3_to_array(msg.gyro_bias),
        scale_factor=np.asarray(msg.scale_factor, dtype=np.float64),
        misalignment=np.asarray(msg.misalignment, dtype=np.float64),
        n_states=n,
        covariance=cov.reshape(n, n),
        mode=mode,
        time_since_fix=since if since >= 0.0 else float("inf"),
    )


def reacquisition_to_msg(r: Any, seq: int = 0) -> Any:
    """:class:`gnc_replay.core.mekf.Reacquisition` → gnc_msgs/ReacquisitionEvent."""
    from gnc_msgs.msg import ReacquisitionEvent

    msg = ReacquisitionEvent()
    msg.header.stamp = ns_to_time(r.suspend_end_ns)
    msg.header.frame_id = "body"
    msg.seq = int(seq)
    msg.suspend_id = str(r.suspend_id)
    msg.suspend_start = ns_to_time(r.suspend_start_ns)
    msg.suspend_end = ns_to_time(r.suspend_end_ns)
    msg.duration = float(r.duration_s)
    msg.error_body = array_to_vector3(r.error_body)
    msg.covariance = np.asarray(r.covariance, dtype=np.float64).reshape(9)
    msg.gyro_only_attitude = array_to_quaternion(r.gyro_only_quaternion)
    msg.fix_attitude = array_to_quaternion(r.fix_quaternion)
    return msg


def reacquisition_from_msg(
    msg: Any, topic: str = "/attitude/reacquisition", norm: tm.UnitNorm | None = None
) -> Any:
    """gnc_msgs/ReacquisitionEvent → :class:`gnc_replay.core.mekf.Reacquisition` (``norm``:
    as :func:`sru_from_msg`).

    The message carries only the combined covariance; ``gyro_covariance`` and ``bias``
    come back as zeros.

    Raises:
        SampleRejected: on a non-finite θ or covariance, or a non-unit quaternion.
    """
    from gnc_replay.core import mekf

    where = checks.locate(topic, msg.seq)
    theta = vector3_to_array(msg.error_body)
    cov = np.asarray(msg.covariance, dtype=np.float64).reshape(3, 3)
    if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(cov))):
        raise SampleRejected("non-finite reacquisition error or covariance", where)
    return mekf.Reacquisition(
        suspend_id=str(msg.suspend_id),
        suspend_start_ns=time_to_ns(msg.suspend_start),
        suspend_end_ns=time_to_ns(msg.suspend_end),
        duration_s=float(msg.duration),
        error_body=theta,
        covariance=cov,
        gyro_covariance=np.zeros((3, 3)),
        gyro_only_quaternion=checks.unit_quaternion(
            quaternion_to_array(msg.gyro_only_attitude), where, norm
        ),
        fix_quaternion=checks.unit_quaternion(quaternion_to_array(msg.fix_attitude), where, norm),
        bias=np.zeros(3),
    )


# --- reacquisition -----------------------------------------------------------------------


def reacq_fit_to_msg(fit: Any, seq: int, stamp_ns: int, source: str) -> Any:
    """:class:`gnc_replay.core.reacq.SuspendFit` → gnc_msgs/ReacquisitionFit.

    A suspend that never ended is sent with ``suspend_ended = false``, method
    METHOD_SCALE_FACTOR_DRIFT (the prior) and NaN for the reacquisition quantities.
    """
    from gnc_msgs.msg import ReacquisitionFit

    msg = ReacquisitionFit()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = "body"
    msg.seq = int(seq)
    msg.suspend_id = str(fit.suspend_id)
    msg.suspend_start = ns_to_time(fit.start_ns)
    msg.suspend_end = ns_to_time(fit.end_ns)
    msg.suspend_ended = bool(fit.suspend_ended)
    msg.method = int(fit.method)
    msg.source = str(source)
    msg.scale_factors = np.asarray(fit.scale_factors, dtype=np.float64)
    msg.drift_rate_j2000 = np.asarray(fit.drift_rate_j2000, dtype=np.float64)
    msg.covariance = np.asarray(fit.covariance, dtype=np.float64).reshape(36)
    nan3 = np.full(3, np.nan)
    msg.reacq_error_body = array_to_vector3(fit.reacq.theta if fit.reacq is not None else nan3)
    msg.accum_error_end_body = array_to_vector3(fit.accum_error_end_body)
    msg.fit_residual = float(fit.fit_residual)
    msg.random_walk_contribution = float(fit.random_walk_contribution)
    msg.total_rotation = float(fit.total_rotation)
    return msg


def reacq_corrected_to_msgs(corrected: Any, first_seq: int, chunk_size: int = 1000) -> list[Any]:
    """:class:`gnc_replay.core.reacq.CorrectedHistory` → gnc_msgs/CorrectedAttitude chunks."""
    from gnc_msgs.msg import CorrectedAttitude

    n = int(corrected.stamp_ns.shape[0])
    size = max(1, int(chunk_size))
    starts = list(range(0, n, size)) or [0]
    out = []
    for index, start in enumerate(starts):
        stop = min(n, start + size)
        msg = CorrectedAttitude()
        msg.header.stamp = ns_to_time(int(corrected.stamp_ns[stop - 1]))
        msg.header.frame_id = "body"
        msg.seq = int(first_seq + index)
        msg.suspend_id = str(corrected.suspend_id)
        msg.chunk_index = index
        msg.final_chunk = index == len(starts) - 1
        msg.stamp_ns = array("q", np.ascontiguousarray(corrected.stamp_ns[start:stop]).tobytes())
        msg.attitude = array(
            "d", np.ascontiguousarray(corrected.attitude[start:stop], dtype=np.float64).tobytes()
        )
        msg.sigma = array(
            "d", np.ascontiguousarray(corrected.sigma[start:stop], dtype=np.float64).tobytes()
        )
        out.append(msg)
    return out


def reacq_corrected_from_msgs(msgs: list[Any]) -> tuple[tm.IntArray, Array, Array]:
    """gnc_msgs/CorrectedAttitude chunks of one suspend → (stamp_ns, attitude, sigma).

    Raises:
        SampleRejected: when a chunk's arrays disagree in length or chunks are missing.
    """
    ordered = sorted(msgs, key=lambda m: int(m.chunk_index))
    if [int(m.chunk_index) for m in ordered] != list(range(len(ordered))):
        raise SampleRejected("corrected-attitude chunks are missing", "/attitude/corrected")
    t, q, s = [], [], []
    for m in ordered:
        ti = checks.int_array(m.stamp_ns)
        qi = checks.float_array(m.attitude).reshape(-1, 4)
        si = checks.float_array(m.sigma).reshape(-1, 3)
        if not (ti.shape[0] == qi.shape[0] == si.shape[0]):
            raise SampleRejected(
                "chunk arrays differ in length", checks.locate("/attitude/corrected", m.seq)
            )
        t.append(ti)
        q.append(qi)
        s.append(si)
    return np.concatenate(t), np.concatenate(q), np.concatenate(s)


# --- delta_v -----------------------------------------------------------------------------


def dv_event_to_msg(e: Any, seq: int, frame_id: str = "icrf") -> Any:
    """:class:`gnc_replay.core.dv.DvEvent` → gnc_msgs/DeltaVEvent (stamp: event end)."""
    from gnc_msgs.msg import DeltaVComponent, DeltaVEvent

    msg = DeltaVEvent()
    msg.header.stamp = ns_to_time(e.end_ns)
    msg.header.frame_id = frame_id
    msg.seq = int(seq)
    msg.event_id = str(e.event_id)
    msg.kind = int(e.kind)
    msg.start = ns_to_time(e.start_ns)
    msg.end = ns_to_time(e.end_ns)
    msg.dv_icrf = array_to_vector3(e.dv_icrf)
    msg.magnitude = float(e.magnitude)
    ra, dec = e.ra_dec_deg
    msg.ra_deg = float(ra)
    msg.dec_deg = float(dec)
    msg.covariance_icrf = np.ascontiguousarray(e.covariance_icrf, dtype=np.float64).reshape(9)
    comps = []
    for c in e.components:
        m = DeltaVComponent()
        m.name = str(c.name)
        m.source = int(c.source)
        m.start = ns_to_time(c.start_ns)
        m.end = ns_to_time(c.end_ns)
        m.dv_icrf = array_to_vector3(c.dv_icrf)
        m.magnitude = float(c.magnitude)
        comps.append(m)
    msg.components = comps
    msg.source = str(e.source)
    msg.flagged = bool(e.flagged)
    msg.flag_reason = str(e.flag_reason)
    return msg


def dv_event_from_msg(msg: Any) -> dict[str, Any]:
    """gnc_msgs/DeltaVEvent → plain dict (SI, ICRF; ``covariance`` as (3, 3))."""
    return {
        "event_id": str(msg.event_id),
        "kind": int(msg.kind),
        "seq": int(msg.seq),
        "start_ns": time_to_ns(msg.start),
        "end_ns": time_to_ns(msg.end),
        "dv_icrf": vector3_to_array(msg.dv_icrf),
        "magnitude": float(msg.magnitude),
        "ra_deg": float(msg.ra_deg),
        "dec_deg": float(msg.dec_deg),
        "covariance": checks.float_array(msg.covariance_icrf).reshape(3, 3),
        "components": [
            (str(c.name), int(c.source), vector3_to_array(c.dv_icrf)) for c in msg.components
        ],
        "source": str(msg.source),
        "flagged": bool(msg.flagged),
        "flag_reason": str(msg.flag_reason),
    }


def dv_increment_to_msg(stamp_ns: int, dv_icrf: Any, frame_id: str = "icrf") -> Any:
    """A control interval's ΔV (m/s, ICRF) → geometry_msgs/Vector3Stamped (stamp: end)."""
    from geometry_msgs.msg import Vector3Stamped

    msg = Vector3Stamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.vector = array_to_vector3(dv_icrf)
    return msg


def truth_attitude_from_msg(msg: Any, norm: tm.UnitNorm | None = None) -> tuple[int, Array]:
    """geometry_msgs/QuaternionStamped (/truth/attitude) → (stamp ns, (4,) unit quaternion)
    (``norm``: as :func:`sru_from_msg`).

    Raises:
        SampleRejected: on a non-unit quaternion.
    """
    q = checks.unit_quaternion(quaternion_to_array(msg.quaternion), "/truth/attitude", norm)
    return time_to_ns(msg.header.stamp), q


# --- IRU knowledge (gnc_replay.core.iru) -------------------------------------------------


def _floats(values: Any, n: int, what: str, topic: str) -> Array:
    a = np.asarray(values, dtype=np.float64).reshape(-1)
    if a.shape != (n,) or not np.isfinite(a).all():
        raise SampleRejected(f"{topic}: {what}: {a.size} values, not {n} finite ones")
    return a


def gyro_information_to_msg(e: Any) -> Any:
    """:class:`gnc_replay.core.iru.Evidence` (or any item with its fields) →
    gnc_msgs/GyroInformation (stamp: the epoch)."""
    from gnc_msgs.msg import GyroInformation

    msg = GyroInformation()
    msg.header.stamp = ns_to_time(e.epoch_ns)
    msg.header.frame_id = "body"
    msg.source_id = str(e.source_id)
    msg.kind = str(getattr(e, "kind", GyroInformation.KIND_SUSPEND))
    msg.information = np.asarray(e.matrix, dtype=np.float64).reshape(81)
    msg.information_vector = np.asarray(e.vector, dtype=np.float64).reshape(9)
    return msg


def gyro_information_from_msg(msg: Any, topic: str = "/reacquisition/gyro_information") -> Any:
    """gnc_msgs/GyroInformation → :class:`gnc_replay.core.iru.Evidence`.

    Raises:
        SampleRejected: no source id, non-finite or not positive semi-definite information.
    """
    from gnc_replay.core.iru import Evidence
    from gnc_replay.errors import InputError

    lam = _floats(msg.information, 81, "information", topic).reshape(9, 9)
    eta = _floats(msg.information_vector, 9, "information_vector", topic)
    try:
        return Evidence(str(msg.source_id), time_to_ns(msg.header.stamp), lam, eta, msg.kind)
    except InputError as exc:
        raise SampleRejected(f"{topic}: {exc}") from exc


def ekf_calibration_to_msg(seg: Any) -> Any:
    """:class:`gnc_replay.core.iru.CalibrationSegment` → gnc_msgs/EkfCalibration."""
    from gnc_msgs.msg import EkfCalibration

    msg = EkfCalibration()
    msg.header.stamp = ns_to_time(seg.end_ns)
    msg.header.frame_id = "body"
    msg.segment_start = ns_to_time(seg.start_ns)
    msg.source_id = seg.source_id
    msg.estimate = np.asarray(seg.mean, dtype=np.float64)
    msg.covariance = np.asarray(seg.covariance, dtype=np.float64).reshape(81)
    msg.prior_mean = np.asarray(seg.prior_mean, dtype=np.float64)
    msg.prior_covariance = np.asarray(seg.prior_covariance, dtype=np.float64).reshape(81)
    return msg


def ekf_calibration_from_msg(msg: Any, topic: str = "/attitude/calibration") -> Any:
    """gnc_msgs/EkfCalibration → :class:`gnc_replay.core.iru.CalibrationSegment`.

    Raises:
        SampleRejected: wrong sizes or non-finite numbers.
    """
    from gnc_replay.core.iru import CalibrationSegment

    return CalibrationSegment(
        time_to_ns(msg.segment_start),
        time_to_ns(msg.header.stamp),
        _floats(msg.estimate, 9, "estimate", topic),
        _floats(msg.covariance, 81, "covariance", topic).reshape(9, 9),
        _floats(msg.prior_mean, 9, "prior_mean", topic),
        _floats(msg.prior_covariance, 81, "prior_covariance", topic).reshape(9, 9),
    )


def iru_calibration_to_msg(knowledge: Any) -> Any:
    """:class:`gnc_replay.core.iru.IruKnowledge` → gnc_msgs/IruCalibration: the estimate
    at the newest evidence's epoch, the prior, the walk and every item."""
    from gnc_msgs.msg import IruCalibration

    cfg = knowledge.config
    g = knowledge.estimate(knowledge.newest_epoch_ns)
    msg = IruCalibration()
    msg.header.stamp = ns_to_time(g.epoch_ns)
    msg.header.frame_id = "body"
    msg.revision = int(knowledge.revision) & 0xFFFFFFFF
    msg.valid = len(knowledge) > 0
    msg.estimate = g.mean
    msg.covariance = g.covariance.reshape(81)
    msg.prior_epoch = ns_to_time(cfg.prior_epoch_ns)
    msg.prior_mean = cfg.prior_mean
    msg.prior_covariance = cfg.prior_covariance.reshape(81)
    msg.walk_rate = np.sqrt(cfg.walk_variance)
    msg.evidence = [gyro_information_to_msg(e) for e in knowledge.evidence]
    return msg


def iru_knowledge_from_msg(msg: Any, topic: str = "/iru/calibration") -> Any:
    """gnc_msgs/IruCalibration → :class:`gnc_replay.core.iru.IruKnowledge` (what the
    publisher held; ``prior_for`` then serves leave-one-out priors).

    Raises:
        SampleRejected: a damaged prior, walk or item; a prior or walk that is not
            diagonal as the node's configuration makes it.
    """
    from gnc_replay.core.iru import IruConfig, IruKnowledge
    from gnc_replay.errors import ConfigError

    p0 = _floats(msg.prior_covariance, 81, "prior_covariance", topic).reshape(9, 9)
    walk = _floats(msg.walk_rate, 9, "walk_rate", topic)
    mean = _floats(msg.prior_mean, 9, "prior_mean", topic)
    sigma = np.sqrt(np.diag(p0))
    off = np.count_nonzero(p0 - np.diag(np.diag(p0))) + np.count_nonzero(mean[3:])
    if off or np.ptp(sigma[3:]) or np.ptp(walk[:2]) or np.ptp(walk[3:]):
        raise SampleRejected(f"{topic}: prior or walk not of the iru_calibration form")
    try:
        cfg = IruConfig(
            prior_epoch_ns=time_to_ns(msg.prior_epoch),
            prior_scale_factor_mean=mean[:3],
            prior_scale_factor_sigma=sigma[:3],
            prior_misalignment_sigma=float(sigma[3]),
            scale_factor_walk=float(walk[2]),
            scale_factor_walk_xy=float(walk[0]),
            misalignment_walk=float(walk[3]),
        )
    except ConfigError as exc:
        raise SampleRejected(f"{topic}: {exc}") from exc
    evidence = [gyro_information_from_msg(m, topic) for m in msg.evidence]
    return IruKnowledge(cfg, evidence)
