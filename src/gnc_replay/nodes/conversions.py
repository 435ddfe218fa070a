"""Every message ↔ array/dataclass conversion of the project, in one place.

Nodes call these and nothing else to cross between ROS messages and the core. Each
``*_from_msg`` validates what the core relies on and raises
:class:`gnc_replay.errors.SampleRejected` (naming the topic and sequence number) on
damaged input; each ``*_to_msg`` builds a fresh message.

Sections below are owned by the node that needs them; add new conversions to the section
of their node, or a new section at the end.
"""

from __future__ import annotations

import math
import struct
from array import array
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion, Vector3
from gnc_msgs.msg import AacsMode, AccelCounts, IruPacket, OnboardAttitude, SruFix, ThrusterPulses

from gnc_replay.core import telemetry as tm
from gnc_replay.errors import SampleRejected

Array = tm.Array

# --- common -------------------------------------------------------------------------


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


def _float_array(values: Any) -> Array:
    if isinstance(values, array):
        return np.frombuffer(values, dtype=np.float64).copy()
    return np.asarray(values, dtype=np.float64)


def _int_array(values: Any) -> tm.IntArray:
    if isinstance(values, array):
        return np.frombuffer(values, dtype=np.int64).copy()
    return np.asarray(values, dtype=np.int64)


def _where(topic: str, seq: int) -> str:
    return f"{topic} seq {seq}"


def _check_interval(value: float, what: str, where: str) -> None:
    """An interval (s) must be in (0, MAX_SAMPLE_INTERVAL_S]: NaN, inf, huge, 0 are damage."""
    if not 0.0 < value <= tm.MAX_SAMPLE_INTERVAL_S:
        raise SampleRejected(
            f"{what} interval {value} s is not in (0, {tm.MAX_SAMPLE_INTERVAL_S:g}] s", where
        )


# --- raw CDR (the high-rate streams, taken as bytes) ----------------------------------
# Subscriptions with raw=True hand over the serialized message; these read the fields
# with struct/numpy and pass them to the same checks and conversion the *_from_msg
# functions below use (_iru_samples, _sru_fix, _onboard): one result or one rejection.


_HEADER = struct.Struct("<iII")  # stamp sec, nanosec, frame_id length (with its NUL)
_U32 = struct.Struct("<I")


def _check_cdr(data: bytes, topic: str) -> None:
    if len(data) < 4 or data[0] != 0 or data[1] != 0x01:
        raise SampleRejected("not a little-endian CDR message", topic)


def _body(data: bytes, topic: str) -> tuple[int, int]:
    """(header stamp in UTC POSIX ns, offset of the first field after the Header).

    Every sensor message here continues its Header with a uint64, so the offset is
    aligned to 8 (CDR alignment counts from the end of the 4-byte encapsulation).
    """
    _check_cdr(data, topic)
    if len(data) < 16:
        raise SampleRejected(f"truncated header ({len(data)} bytes)", topic)
    sec, nanosec, length = _HEADER.unpack_from(data, 4)
    pos = 16 + length
    if pos > len(data):
        raise SampleRejected(f"truncated frame_id (at byte 16, {length} bytes)", topic)
    return sec * tm.NS_PER_S + nanosec, pos + (-(pos - 4) % 8)


def _fields(data: bytes, pos: int, layout: struct.Struct, topic: str) -> tuple[Any, ...]:
    if pos + layout.size > len(data):
        raise SampleRejected(f"truncated message (at byte {pos})", topic)
    return layout.unpack_from(data, pos)


def _sequence(data: bytes, pos: int, dtype: str, topic: str) -> tuple[Any, int]:
    """An 8-byte-element sequence at ``pos``: (array, offset past it). The array is a
    read-only view of ``data`` (bytes are immutable)."""
    pos += -(pos - 4) % 4
    if pos + 4 > len(data):
        raise SampleRejected(f"truncated sequence length (at byte {pos})", topic)
    (n,) = _U32.unpack_from(data, pos)
    pos += 4
    if n == 0:
        return np.zeros(0, dtype=dtype), pos
    pos += -(pos - 4) % 8
    end = pos + 8 * n
    if end > len(data):
        raise SampleRejected(f"truncated array of {n} (at byte {pos})", topic)
    return np.frombuffer(data, dtype=dtype, count=n, offset=pos), end


def stamp_raw(data: bytes) -> int | None:
    """Header stamp (UTC POSIX ns) of a serialized (CDR) message that starts with a Header.

    Reads only the first 12 bytes, so a subscriber can drop a message before paying for
    its deserialization. None for a big-endian or truncated buffer.
    """
    if len(data) < 12 or data[1] != 0x01:  # encapsulation: CDR little endian
        return None
    sec = int.from_bytes(data[4:8], "little", signed=True)
    nanosec = int.from_bytes(data[8:12], "little")
    return sec * tm.NS_PER_S + nanosec


_IRU_HEAD = struct.Struct("<QB7xd")  # seq, unit_id, sample_interval
_SRU_BODY = struct.Struct("<QBBB5x4d3dH")  # seq, unit, state, valid, q, sigma, stars
_ONBOARD_BODY = struct.Struct("<Q4d3dB")  # seq, q, rate, mode


def iru_from_cdr(data: bytes, topic: str = "/iru/rates") -> tm.IruSamples:
    """Serialized gnc_msgs/IruPacket → :class:`IruSamples`, as :func:`iru_from_msg`.

    The arrays are read-only views of ``data``.

    Raises:
        SampleRejected: on a buffer that is not little-endian CDR of the type, or what
            :func:`iru_from_msg` rejects.
    """
    _, pos = _body(data, topic)
    seq, unit, interval = _fields(data, pos, _IRU_HEAD, topic)
    stamps, pos = _sequence(data, pos + _IRU_HEAD.size, "<i8", topic)
    rate, pos = _sequence(data, pos, "<f8", topic)
    delta, _ = _sequence(data, pos, "<f8", topic)
    return _iru_samples(stamps, rate, delta, interval, unit, seq, topic)


def sru_from_cdr(data: bytes, topic: str = "/sru/attitude") -> tm.SruFix:
    """Serialized gnc_msgs/SruFix → :class:`SruFix`, as :func:`sru_from_msg`.

    Raises:
        SampleRejected: as :func:`sru_from_msg`, or on a damaged buffer.
    """
    stamp, pos = _body(data, topic)
    seq, unit, state, valid, *q, s1, s2, s3, stars = _fields(data, pos, _SRU_BODY, topic)
    return _sru_fix(stamp, seq, unit, state, valid != 0, q, (s1, s2, s3), stars, topic)


def onboard_from_cdr(data: bytes, topic: str = "/aacs/attitude") -> tm.OnboardAttitude:
    """Serialized gnc_msgs/OnboardAttitude → :class:`OnboardAttitude`, as
    :func:`onboard_from_msg`.

    Raises:
        SampleRejected: as :func:`onboard_from_msg`, or on a damaged buffer.
    """
    stamp, pos = _body(data, topic)
    seq, qx, qy, qz, qw, wx, wy, wz, mode = _fields(data, pos, _ONBOARD_BODY, topic)
    return _onboard(stamp, seq, (qx, qy, qz, qw), (wx, wy, wz), mode, topic)


def _cdr_string(text: str, out: bytearray) -> None:
    raw = text.encode() + b"\x00"
    out += bytes(-(len(out) - 4) % 4) + struct.pack("<I", len(raw)) + raw


def ack_to_cdr(life_ns: int, node: str, topic: str, count: int) -> bytes:
    """Serialized gnc_msgs/Ack (header stamp = the acker's start, node, topic, count):
    what rclpy reads back as that message (tested); built without a message object, as
    every node sends one per ``ack_every`` messages of every topic it takes."""
    out = bytearray(struct.pack("<4siII", b"\x00\x01\x00\x00", *_sec_nsec(life_ns), 1) + b"\x00")
    _cdr_string(node, out)
    _cdr_string(topic, out)
    out += bytes(-(len(out) - 4) % 8) + struct.pack("<Q", count)
    return bytes(out)


# --- sensors (IRU, SRU, onboard attitude) ------------------------------------------


def iru_from_msg(msg: IruPacket, topic: str = "/iru/rates") -> tm.IruSamples:
    """gnc_msgs/IruPacket → :class:`IruSamples`.

    Raises:
        SampleRejected: when the arrays' lengths do not agree (N stamps, 3N values).
    """
    return _iru_samples(
        _int_array(msg.stamp_ns),
        _float_array(msg.rate),
        _float_array(msg.delta_angle),
        msg.sample_interval,
        msg.unit_id,
        msg.seq,
        topic,
    )


def _iru_samples(
    stamps: tm.IntArray,
    rate: Array,
    delta: Array,
    interval: float,
    unit: int,
    seq: int,
    topic: str,
) -> tm.IruSamples:
    """The checks and the conversion of an IRU packet, from its fields (either path)."""
    n = stamps.shape[0]
    where = _where(topic, seq)
    if rate.shape[0] != 3 * n or delta.shape[0] != 3 * n:
        raise SampleRejected(
            f"packet has {n} stamps but {rate.shape[0]} rate and {delta.shape[0]} "
            "delta-angle values (expected 3 per stamp)",
            where,
        )
    samples = tm.IruSamples(
        stamp_ns=stamps,
        rate=rate.reshape(n, 3),
        delta_angle=delta.reshape(n, 3),
        sample_interval=float(interval),
        unit_id=int(unit),
        seq=int(seq),
    )
    samples.validate(where)
    return samples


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


def sru_from_msg(msg: SruFix, topic: str = "/sru/attitude") -> tm.SruFix:
    """gnc_msgs/SruFix → :class:`SruFix`.

    A valid fix must carry a unit quaternion (within tolerance; renormalized) and positive
    finite sigmas; a status message (valid = false) is passed on as is.

    Raises:
        SampleRejected: on an unknown star-ID state or a damaged valid fix.
    """
    a = msg.attitude
    return _sru_fix(
        time_to_ns(msg.header.stamp),
        msg.seq,
        msg.unit_id,
        msg.sid_state,
        bool(msg.valid),
        (a.x, a.y, a.z, a.w),
        tuple(np.asarray(msg.sigma, dtype=np.float64).tolist()),
        msg.stars_identified,
        topic,
    )


_SID_STATES = {int(s): s for s in tm.SidState}


def _sru_fix(
    stamp: int,
    seq: int,
    unit: int,
    state: int,
    valid: bool,
    q: Any,
    sigma: tuple[float, ...],
    stars: int,
    topic: str,
) -> tm.SruFix:
    """The checks and the conversion of an SRU output, from its fields (either path)."""
    sid = _SID_STATES.get(state)
    if sid is None:
        raise SampleRejected(f"unknown star-ID state {state}", _where(topic, seq))
    quaternion = np.array(q, dtype=np.float64)
    if valid:
        quaternion = tm.check_unit_quaternion(quaternion, _where(topic, seq))
        if not (len(sigma) == 3 and all(0.0 < s <= 1.0 for s in sigma)):
            raise SampleRejected(
                f"fix sigma {list(sigma)} rad is not in (0, 1] rad", _where(topic, seq)
            )
    return tm.SruFix(
        stamp_ns=stamp,
        state=sid,
        valid=valid,
        quaternion=quaternion,
        sigma=np.array(sigma, dtype=np.float64),
        stars=int(stars),
        unit_id=int(unit),
        seq=int(seq),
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


def onboard_from_msg(msg: OnboardAttitude, topic: str = "/aacs/attitude") -> tm.OnboardAttitude:
    """gnc_msgs/OnboardAttitude → :class:`OnboardAttitude`.

    Raises:
        SampleRejected: on a non-unit quaternion, non-finite rate or unknown mode.
    """
    a, w = msg.attitude, msg.rate
    return _onboard(
        time_to_ns(msg.header.stamp),
        msg.seq,
        (a.x, a.y, a.z, a.w),
        (w.x, w.y, w.z),
        msg.mode,
        topic,
    )


_ONBOARD_MODES = {int(m): m for m in tm.OnboardMode}


def _onboard(
    stamp: int,
    seq: int,
    q: tuple[float, float, float, float],
    rate: tuple[float, float, float],
    mode: int,
    topic: str,
) -> tm.OnboardAttitude:
    """The checks and the conversion of an onboard attitude, from its fields (either path)."""
    quaternion = tm.check_unit_quaternion(np.array(q), _where(topic, seq))
    if not all(map(math.isfinite, rate)):
        raise SampleRejected(f"rate {list(rate)} rad/s is not finite", _where(topic, seq))
    onboard_mode = _ONBOARD_MODES.get(mode)
    if onboard_mode is None:
        raise SampleRejected(f"unknown onboard mode {mode}", _where(topic, seq))
    return tm.OnboardAttitude(
        stamp_ns=stamp, quaternion=quaternion, rate=np.array(rate), mode=onboard_mode, seq=seq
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


# --- actuators and mode (RCS, accelerometer, AACS) ---------------------------------


def pulses_from_msg(msg: ThrusterPulses, topic: str = "/thrusters/pulses") -> tm.ThrusterPulses:
    """gnc_msgs/ThrusterPulses → :class:`ThrusterPulses`.

    Only the structure is checked here; thruster ids and on-times are validated against
    the configured geometry by the ΔV core.

    Raises:
        SampleRejected: when ids and on-times differ in length, or the interval is not
            in (0, 10] s.
    """
    ids = np.asarray(list(msg.thruster_ids), dtype=np.int64)
    on = _float_array(msg.on_time)
    if ids.shape != on.shape:
        raise SampleRejected(
            f"{ids.shape[0]} thruster ids but {on.shape[0]} on-times", _where(topic, msg.seq)
        )
    _check_interval(float(msg.interval), "control", _where(topic, msg.seq))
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
        raise SampleRejected("non-finite accelerometer field", _where(topic, msg.seq))
    _check_interval(float(msg.interval), "accelerometer", _where(topic, msg.seq))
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
    where = _where(topic, msg.seq)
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


# --- dashboard ----------------------------------------------------------------------
# Cheap, JSON-ready views of the topics for the ops dashboard (nodes/dashboard.py). They
# copy fields and take square roots of variances (presentation); no estimation here.


_INF = float("inf")


def _sqrt0(value: float) -> float:
    """√value for a variance, 0 for a negative or non-finite one (damaged input)."""
    v = float(value)
    return float(v**0.5) if 0.0 < v < _INF else 0.0


def _json_float(value: float) -> float | None:
    """A float for JSON: NaN and ±inf become None."""
    v = float(value)
    return v if -_INF < v < _INF else None


def dashboard_estimate(
    msg: Any,
) -> tuple[int, tuple[float, ...], tuple[float, float, float], int, float]:
    """gnc_msgs/AttitudeEstimate → (stamp_ns, q, 1σ, mode, time since fix).

    q is (x, y, z, w) J2000→body; 1σ is the attitude sigma per body axis (rad) from the
    covariance diagonal; time since fix in s.
    """
    n = int(msg.n_states)
    cov = msg.covariance
    if n >= 3 and len(cov) >= n * n:
        sigma = (_sqrt0(cov[0]), _sqrt0(cov[n + 1]), _sqrt0(cov[2 * n + 2]))
    else:
        sigma = (0.0, 0.0, 0.0)
    q = msg.attitude
    return (
        time_to_ns(msg.header.stamp),
        (q.x, q.y, q.z, q.w),
        sigma,
        int(msg.mode),
        float(msg.time_since_fix),
    )


def dashboard_truth(msg: Any) -> tuple[int, tuple[float, float, float, float]]:
    """geometry_msgs/QuaternionStamped (truth, J2000→body) → (stamp_ns, q (x,y,z,w))."""
    q = msg.quaternion
    return time_to_ns(msg.header.stamp), (q.x, q.y, q.z, q.w)


def dashboard_sru(msg: SruFix) -> tuple[int, int, bool]:
    """gnc_msgs/SruFix → (stamp_ns, star-ID state, valid)."""
    return time_to_ns(msg.header.stamp), int(msg.sid_state), bool(msg.valid)


def dashboard_mode(msg: AacsMode) -> dict[str, Any]:
    """gnc_msgs/AacsMode → {t_ns, control, phase, event_id}."""
    return {
        "t_ns": time_to_ns(msg.header.stamp),
        "control": int(msg.control_mode),
        "phase": int(msg.phase),
        "event_id": str(msg.event_id),
    }


def dashboard_reacquisition(msg: Any) -> dict[str, Any]:
    """gnc_msgs/ReacquisitionEvent → JSON-ready dict (rad, body; s; UTC POSIX s)."""
    cov = [float(c) for c in msg.covariance]
    return {
        "suspend_id": str(msg.suspend_id),
        "start_s": time_to_ns(msg.suspend_start) / tm.NS_PER_S,
        "end_s": time_to_ns(msg.suspend_end) / tm.NS_PER_S,
        "duration_s": float(msg.duration),
        "error_body_rad": [
            float(msg.error_body.x),
            float(msg.error_body.y),
            float(msg.error_body.z),
        ],
        "sigma_body_rad": [_sqrt0(cov[0]), _sqrt0(cov[4]), _sqrt0(cov[8])]
        if len(cov) == 9
        else None,
    }


def dashboard_fit(msg: Any) -> dict[str, Any]:
    """gnc_msgs/ReacquisitionFit → JSON-ready dict (fractions; rad/s J2000; rad)."""
    cov = [float(c) for c in msg.covariance]
    sig = [_sqrt0(cov[7 * i]) for i in range(6)] if len(cov) == 36 else [0.0] * 6
    return {
        "suspend_id": str(msg.suspend_id),
        "suspend_ended": bool(msg.suspend_ended),
        "method": int(msg.method),
        "source": str(msg.source),
        "scale_factors": [float(v) for v in msg.scale_factors],
        "scale_factor_sigma": sig[:3],
        "drift_rate_j2000_rad_s": [float(v) for v in msg.drift_rate_j2000],
        "drift_rate_sigma_rad_s": sig[3:],
        "fit_residual_rad": _json_float(msg.fit_residual),
        "random_walk_rad": _json_float(msg.random_walk_contribution),
        "total_rotation_rad": _json_float(msg.total_rotation),
    }


def dashboard_corrected(msg: Any) -> tuple[str, tm.IntArray, Array, Array]:
    """gnc_msgs/CorrectedAttitude → (suspend_id, stamp_ns (N,), q (N, 4), 1σ (N, 3)).

    q is J2000→body (x, y, z, w); 1σ in rad per body axis.

    Raises:
        SampleRejected: when the arrays' lengths do not agree.
    """
    stamps = _int_array(msg.stamp_ns)
    q = _float_array(msg.attitude)
    sigma = _float_array(msg.sigma)
    n = stamps.shape[0]
    if q.shape[0] != 4 * n or sigma.shape[0] != 3 * n:
        raise SampleRejected(
            f"chunk has {n} stamps, {q.shape[0]} attitude and {sigma.shape[0]} sigma values",
            _where("/attitude/corrected", msg.seq),
        )
    return str(msg.suspend_id), stamps, q.reshape(n, 4), sigma.reshape(n, 3)


def dashboard_delta_v(msg: Any) -> dict[str, Any]:
    """gnc_msgs/DeltaVEvent → JSON-ready dict (m/s ICRF, deg, 1σ in m/s).

    ``sigma_magnitude_m_s`` is the 1σ of |ΔV| along the ΔV direction, √(uᵀ P u).
    """
    v = (float(msg.dv_icrf.x), float(msg.dv_icrf.y), float(msg.dv_icrf.z))
    cov = [float(c) for c in msg.covariance_icrf]
    norm = float(sum(c * c for c in v) ** 0.5)
    sigma_mag = None
    if norm > 0.0 and len(cov) == 9:
        u = [c / norm for c in v]
        var = sum(u[i] * cov[3 * i + j] * u[j] for i in range(3) for j in range(3))
        sigma_mag = _sqrt0(var)
    return {
        "event_id": str(msg.event_id),
        "kind": int(msg.kind),
        "start_s": time_to_ns(msg.start) / tm.NS_PER_S,
        "end_s": time_to_ns(msg.end) / tm.NS_PER_S,
        "dv_icrf_m_s": list(v),
        "magnitude_m_s": _json_float(msg.magnitude),
        "ra_deg": _json_float(msg.ra_deg),
        "dec_deg": _json_float(msg.dec_deg),
        "sigma_icrf_m_s": [_sqrt0(cov[0]), _sqrt0(cov[4]), _sqrt0(cov[8])]
        if len(cov) == 9
        else None,
        "sigma_magnitude_m_s": sigma_mag,
        "components": [
            {
                "name": str(c.name),
                "source": int(c.source),
                "magnitude_m_s": _json_float(c.magnitude),
            }
            for c in msg.components
        ],
        "source": str(msg.source),
        "flagged": bool(msg.flagged),
        "flag_reason": str(msg.flag_reason),
    }


def dashboard_diagnostics(msg: Any) -> list[dict[str, Any]]:
    """diagnostic_msgs/DiagnosticArray → [{name, level, message, hardware_id, values}]."""
    out = []
    for status in msg.status:
        level = status.level
        out.append(
            {
                "name": str(status.name),
                "level": int.from_bytes(level, "little")
                if isinstance(level, bytes)
                else int(level),
                "message": str(status.message),
                "hardware_id": str(status.hardware_id),
                "values": {str(kv.key): str(kv.value) for kv in status.values},
            }
        )
    return out


def dashboard_playback(msg: Any) -> dict[str, Any]:
    """gnc_msgs/PlaybackState → JSON-ready dict (bag times as UTC POSIX s)."""
    return {
        "state": int(msg.state),
        "rate": float(msg.rate),
        "position_s": time_to_ns(msg.position) / tm.NS_PER_S,
        "start_s": time_to_ns(msg.start) / tm.NS_PER_S,
        "end_s": time_to_ns(msg.end) / tm.NS_PER_S,
        "messages_sent": int(msg.messages_sent),
        "messages_total": int(msg.messages_total),
        "bag": str(msg.bag),
    }


# --- ekf ----------------------------------------------------------------------------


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


def estimate_to_cdr(est: Any, seq: int = 0, frame_id: str = "body") -> bytes:
    """:class:`gnc_replay.core.mekf.Estimate` → serialized gnc_msgs/AttitudeEstimate.

    What rclpy's serialization of :func:`estimate_to_msg` gives (little-endian CDR, zero
    padding; rclpy reads it back as that message, tested), built without the message
    object: the EKF publishes one per estimate and the object costs more than the step.
    """
    name = frame_id.encode() + b"\x00"
    head = struct.pack("<4siII", b"\x00\x01\x00\x00", *_sec_nsec(int(est.stamp_ns)), len(name))
    out = bytearray(head + name)
    out += bytes(-(len(out) - 4) % 8)
    since = float(est.time_since_fix)
    n = int(est.n_states)
    fixed = np.concatenate(
        (est.quaternion, est.rate, est.bias, est.scale_factor, est.misalignment)
    ).astype("<f8")
    out += struct.pack("<Q", int(seq)) + fixed.tobytes() + struct.pack("<B", n)
    cov = np.ascontiguousarray(est.covariance, dtype="<f8").ravel()
    out += bytes(-(len(out) - 4) % 4) + struct.pack("<I", cov.shape[0])
    if cov.shape[0]:
        out += bytes(-(len(out) - 4) % 8) + cov.tobytes()
    out += struct.pack("<B", int(est.mode))
    out += bytes(-(len(out) - 4) % 8)
    out += struct.pack("<d", since if math.isfinite(since) else -1.0)
    return bytes(out)


def _sec_nsec(t_ns: int) -> tuple[int, int]:
    sec, nsec = divmod(t_ns, tm.NS_PER_S)
    return sec, nsec


def estimate_from_msg(msg: Any, topic: str = "/attitude/estimate") -> Any:
    """gnc_msgs/AttitudeEstimate → :class:`gnc_replay.core.mekf.Estimate`.

    ``time_since_fix`` < 0 (no fix yet) becomes inf.

    Raises:
        SampleRejected: on a non-unit quaternion, a covariance not n × n or an unknown mode.
    """
    from gnc_replay.core import mekf

    where = _where(topic, msg.seq)
    q = tm.check_unit_quaternion(quaternion_to_array(msg.attitude), where)
    n = int(msg.n_states)
    cov = _float_array(msg.covariance)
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


def reacquisition_from_msg(msg: Any, topic: str = "/attitude/reacquisition") -> Any:
    """gnc_msgs/ReacquisitionEvent → :class:`gnc_replay.core.mekf.Reacquisition`.

    The message carries only the combined covariance; ``gyro_covariance`` and ``bias``
    come back as zeros.

    Raises:
        SampleRejected: on a non-finite θ or covariance, or a non-unit quaternion.
    """
    from gnc_replay.core import mekf

    where = _where(topic, msg.seq)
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
        gyro_only_quaternion=tm.check_unit_quaternion(
            quaternion_to_array(msg.gyro_only_attitude), where
        ),
        fix_quaternion=tm.check_unit_quaternion(quaternion_to_array(msg.fix_attitude), where),
        bias=np.zeros(3),
    )


def dashboard_clock(msg: Any) -> int:
    """rosgraph_msgs/Clock → sim time, UTC POSIX nanoseconds."""
    return time_to_ns(msg.clock)


# --- reacquisition ------------------------------------------------------------------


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
        ti = _int_array(m.stamp_ns)
        qi = _float_array(m.attitude).reshape(-1, 4)
        si = _float_array(m.sigma).reshape(-1, 3)
        if not (ti.shape[0] == qi.shape[0] == si.shape[0]):
            raise SampleRejected(
                "chunk arrays differ in length", _where("/attitude/corrected", m.seq)
            )
        t.append(ti)
        q.append(qi)
        s.append(si)
    return np.concatenate(t), np.concatenate(q), np.concatenate(s)


def dashboard_truth_raw(data: bytes) -> tuple[int, tuple[float, float, float, float]]:
    """Serialized geometry_msgs/QuaternionStamped (CDR) → (stamp_ns, q (x, y, z, w)).

    Raises:
        SampleRejected: when the buffer is not little-endian CDR or is too short.
    """
    stamp = stamp_raw(data)
    if stamp is None or len(data) < 16:
        raise SampleRejected("not a little-endian CDR QuaternionStamped", "/truth/attitude")
    length = int.from_bytes(data[12:16], "little")
    offset = 16 + length
    offset = 4 + -(-(offset - 4) // 8) * 8  # doubles are 8-aligned after the 4-byte header
    if len(data) < offset + 32:
        raise SampleRejected("truncated QuaternionStamped", "/truth/attitude")
    x, y, z, w = np.frombuffer(data, dtype="<f8", count=4, offset=offset).tolist()
    return stamp, (x, y, z, w)


def _header_end(data: bytes, topic: str) -> int:
    """Offset just past a little-endian CDR std_msgs/Header (stamp, frame_id)."""
    if len(data) < 16 or data[1] != 0x01:
        raise SampleRejected("not little-endian CDR", topic)
    return 16 + int.from_bytes(data[12:16], "little")


def _align(offset: int, size: int) -> int:
    """CDR alignment: offsets count from the end of the 4-byte encapsulation header."""
    return 4 + -(-(offset - 4) // size) * size


def dashboard_sru_state_raw(data: bytes) -> tuple[int, int, bool]:
    """Serialized gnc_msgs/SruFix (CDR) → (stamp_ns, star-ID state, valid), as
    :func:`dashboard_sru`, reading only the header and three bytes after ``seq``.

    Raises:
        SampleRejected: when the buffer is not little-endian CDR or is too short.
    """
    stamp = stamp_raw(data)
    at = _align(_header_end(data, "/sru/attitude"), 8) + 8  # past uint64 seq
    if stamp is None or len(data) < at + 3:
        raise SampleRejected("truncated SruFix", "/sru/attitude")
    return stamp, data[at + 1], data[at + 2] != 0


def dashboard_estimate_mode_raw(data: bytes) -> tuple[int, int]:
    """Serialized gnc_msgs/AttitudeEstimate (CDR) → (stamp_ns, mode), without decoding
    the rest; ``mode`` follows the covariance sequence.

    Raises:
        SampleRejected: when the buffer is not little-endian CDR or is too short.
    """
    stamp, _, _, _, _, mode = _estimate_layout(data)
    return stamp, mode


def _estimate_layout(data: bytes) -> tuple[int, int, int, int, int, int]:
    """(stamp_ns, attitude offset, n_states, covariance count, its offset, mode)."""
    topic = "/attitude/estimate"
    stamp = stamp_raw(data)
    q_at = _align(_header_end(data, topic), 8) + 8  # past uint64 seq
    n_at = q_at + 8 * (4 + 3 + 3 + 3 + 6)  # attitude, rate, bias, scale factor, misalignment
    len_at = _align(n_at + 1, 4)
    if stamp is None or len(data) < len_at + 4:
        raise SampleRejected("truncated AttitudeEstimate", topic)
    count = int.from_bytes(data[len_at : len_at + 4], "little")
    cov_at = _align(len_at + 4, 8) if count else len_at + 4
    mode_at = cov_at + 8 * count
    if len(data) < _align(mode_at + 1, 8) + 8:
        raise SampleRejected("truncated AttitudeEstimate", topic)
    return stamp, q_at, data[n_at], count, cov_at, data[mode_at]


def dashboard_estimate_raw(
    data: bytes,
) -> tuple[int, tuple[float, ...], tuple[float, float, float], int, float]:
    """Serialized gnc_msgs/AttitudeEstimate (CDR) → what :func:`dashboard_estimate` gives.

    Raises:
        SampleRejected: when the buffer is not little-endian CDR or is too short.
    """
    stamp, q_at, n, count, cov_at, mode = _estimate_layout(data)
    q = tuple(np.frombuffer(data, dtype="<f8", count=4, offset=q_at).tolist())
    if n >= 3 and count >= n * n:
        cov = np.frombuffer(data, dtype="<f8", count=n * n, offset=cov_at)
        sigma = (_sqrt0(cov[0]), _sqrt0(cov[n + 1]), _sqrt0(cov[2 * n + 2]))
    else:
        sigma = (0.0, 0.0, 0.0)
    tsf_at = _align(cov_at + 8 * count + 1, 8)
    (tsf,) = np.frombuffer(data, dtype="<f8", count=1, offset=tsf_at).tolist()
    return stamp, q, sigma, int(mode), float(tsf)


# --- delta_v ---


def estimate_attitude_raw(data: bytes, topic: str = "/attitude/estimate") -> tuple[int, Array]:
    """Serialized gnc_msgs/AttitudeEstimate (CDR) → (stamp_ns, q J2000→body), without
    decoding the covariance: all the ΔV node needs of the EKF's stream.

    Raises:
        SampleRejected: on a buffer that is not little-endian CDR of the type, or a
            non-unit quaternion.
    """
    stamp, q_at, _, _, _, _ = _estimate_layout(data)
    seq = int.from_bytes(data[q_at - 8 : q_at], "little")
    q = np.frombuffer(data, dtype="<f8", count=4, offset=q_at).astype(np.float64)
    return stamp, tm.check_unit_quaternion(q, _where(topic, seq))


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
        "covariance": _float_array(msg.covariance_icrf).reshape(3, 3),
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


def truth_attitude_from_msg(msg: Any) -> tuple[int, Array]:
    """geometry_msgs/QuaternionStamped (/truth/attitude) → (stamp ns, (4,) unit quaternion).

    Raises:
        SampleRejected: on a non-unit quaternion.
    """
    q = tm.check_unit_quaternion(quaternion_to_array(msg.quaternion), "/truth/attitude")
    return time_to_ns(msg.header.stamp), q
