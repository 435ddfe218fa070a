"""Raw CDR readers and writers of the high-rate streams, taken and sent as bytes.

Subscriptions with ``raw=True`` hand over the serialized message; the readers here take
the fields with struct/numpy and pass them to the checks the message path uses
(:mod:`gnc_replay.nodes.checks`): one result or one rejection. The writers build what
rclpy's serialization of the message would give, without the message object. Layouts are
little-endian CDR with offsets counted from the end of the 4-byte encapsulation header.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np

from gnc_replay.core import telemetry as tm
from gnc_replay.errors import SampleRejected
from gnc_replay.nodes import checks

Array = tm.Array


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


_ESTIMATE = "/attitude/estimate"
_IRU_HEAD = struct.Struct("<QB7xd")  # seq, unit_id, sample_interval
_SRU_BODY = struct.Struct("<QBBB5x4d3dH")  # seq, unit, state, valid, q, sigma, stars
_ONBOARD_BODY = struct.Struct("<Q4d3dB")  # seq, q, rate, mode


def iru_from_cdr(
    data: bytes, topic: str = "/iru/rates", bounds: tm.IruBounds | None = None
) -> tm.IruSamples:
    """Serialized gnc_msgs/IruPacket → :class:`IruSamples`, as
    :func:`~gnc_replay.nodes.msgs.iru_from_msg` (``bounds``: see
    :func:`~gnc_replay.nodes.checks.iru_samples`).

    The arrays are read-only views of ``data``.

    Raises:
        SampleRejected: on a buffer that is not little-endian CDR of the type, or what
            :func:`~gnc_replay.nodes.msgs.iru_from_msg` rejects.
    """
    _, pos = _body(data, topic)
    seq, unit, interval = _fields(data, pos, _IRU_HEAD, topic)
    stamps, pos = _sequence(data, pos + _IRU_HEAD.size, "<i8", topic)
    rate, pos = _sequence(data, pos, "<f8", topic)
    delta, _ = _sequence(data, pos, "<f8", topic)
    return checks.iru_samples(stamps, rate, delta, interval, unit, seq, topic, bounds)


def sru_from_cdr(
    data: bytes, topic: str = "/sru/attitude", norm: tm.UnitNorm | None = None
) -> tm.SruFix:
    """Serialized gnc_msgs/SruFix → :class:`SruFix`, as :func:`~gnc_replay.nodes.msgs.sru_from_msg`.

    Raises:
        SampleRejected: as :func:`~gnc_replay.nodes.msgs.sru_from_msg`, or on a damaged buffer.
    """
    stamp, pos = _body(data, topic)
    seq, unit, state, valid, *q, s1, s2, s3, stars = _fields(data, pos, _SRU_BODY, topic)
    sigma = (s1, s2, s3)
    return checks.sru_fix(stamp, seq, unit, state, valid != 0, q, sigma, stars, topic, norm)


def onboard_from_cdr(
    data: bytes, topic: str = "/aacs/attitude", norm: tm.UnitNorm | None = None
) -> tm.OnboardAttitude:
    """Serialized gnc_msgs/OnboardAttitude → :class:`OnboardAttitude`, as
    :func:`~gnc_replay.nodes.msgs.onboard_from_msg`.

    Raises:
        SampleRejected: as :func:`~gnc_replay.nodes.msgs.onboard_from_msg`, or on a damaged buffer.
    """
    stamp, pos = _body(data, topic)
    seq, qx, qy, qz, qw, wx, wy, wz, mode = _fields(data, pos, _ONBOARD_BODY, topic)
    q, rate = (qx, qy, qz, qw), (wx, wy, wz)
    return checks.onboard_attitude(stamp, seq, q, rate, mode, topic, norm)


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


_ACK_HEAD = struct.Struct("<iII")  # header stamp sec, nanosec, frame_id length
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")


def ack_from_cdr(data: bytes) -> tuple[int, str, str, int]:
    """A serialized little-endian gnc_msgs/Ack → (header stamp ns, node, topic, count),
    without the message object (the player takes one per ``ack_every`` messages of every
    acker and topic).

    Raises:
        ValueError: not little-endian CDR, or a truncated or malformed buffer.
    """
    if len(data) < 16 or data[1] != 1:
        raise ValueError("not a little-endian CDR gnc_msgs/Ack")
    try:
        sec, nsec, n = _ACK_HEAD.unpack_from(data, 4)
        pos = 16 + n
        texts = []
        for _ in range(2):
            pos += -(pos - 4) % 4
            (n,) = _U32.unpack_from(data, pos)
            if n < 1 or pos + 4 + n > len(data):
                raise ValueError("bad string length in gnc_msgs/Ack")
            texts.append(data[pos + 4 : pos + 3 + n].decode())
            pos += 4 + n
        pos += -(pos - 4) % 8
        (count,) = _U64.unpack_from(data, pos)
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f"malformed gnc_msgs/Ack: {exc}") from exc
    return sec * 1_000_000_000 + nsec, texts[0], texts[1], count


def estimate_to_cdr(est: Any, seq: int = 0, frame_id: str = "body") -> bytes:
    """:class:`gnc_replay.core.mekf.Estimate` → serialized gnc_msgs/AttitudeEstimate.

    What rclpy's serialization of :func:`~gnc_replay.nodes.msgs.estimate_to_msg` gives
    (little-endian CDR, zero padding; rclpy reads it back as that message, tested), built
    without the message object: the EKF publishes one per estimate and the object costs
    more than the step.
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


def header_end(data: bytes, topic: str) -> int:
    """Offset just past a little-endian CDR std_msgs/Header (stamp, frame_id)."""
    if len(data) < 16 or data[1] != 0x01:
        raise SampleRejected("not little-endian CDR", topic)
    return 16 + int.from_bytes(data[12:16], "little")


def align(offset: int, size: int) -> int:
    """CDR alignment: offsets count from the end of the 4-byte encapsulation header."""
    return 4 + -(-(offset - 4) // size) * size


def estimate_layout(data: bytes) -> tuple[int, int, int, int, int, int]:
    """Where the fields of a serialized gnc_msgs/AttitudeEstimate lie.

    Returns:
        (stamp_ns, attitude offset, n_states, covariance count, its offset, mode).

    Raises:
        SampleRejected: when the buffer is not little-endian CDR or is too short.
    """
    size = len(data)
    if size < 16 or data[1] != 0x01:
        raise SampleRejected("not little-endian CDR", _ESTIMATE)
    sec, nanosec, name = _HEADER.unpack_from(data, 4)
    q_at = 16 + name
    q_at += -(q_at - 4) % 8 + 8  # aligned to 8, past uint64 seq
    n_at = q_at + 8 * (4 + 3 + 3 + 3 + 6)  # attitude, rate, bias, scale factor, misalignment
    len_at = n_at + 1 + (-(n_at - 3) % 4)  # aligned to 4
    if size < len_at + 4:
        raise SampleRejected("truncated AttitudeEstimate", _ESTIMATE)
    (count,) = _U32.unpack_from(data, len_at)
    cov_at = len_at + 4
    if count:
        cov_at += -(cov_at - 4) % 8
    mode_at = cov_at + 8 * count
    if size < mode_at + 1 + (-(mode_at - 3) % 8) + 8:
        raise SampleRejected("truncated AttitudeEstimate", _ESTIMATE)
    return sec * tm.NS_PER_S + nanosec, q_at, data[n_at], count, cov_at, data[mode_at]


#: gnc_msgs/AttitudeEstimate MODE_* values (core.mekf.FilterMode)
_FILTER_MODES = (0, 1)


# --- gnc_msgs/AttitudeHistory: chunks of the EKF's estimates -------------------------------

HISTORY_TOPIC = "/attitude/history"
#: the [dtheta, b] block of each estimate's covariance a chunk carries (rad, rad/s)
HISTORY_BLOCK = 6


def history_to_cdr(
    seq: int,
    stamps_ns: list[int],
    attitudes: list[Array],
    modes: list[int],
    blocks: list[Array],
    frame_id: str = "body",
) -> bytes:
    """A chunk of estimates → serialized gnc_msgs/AttitudeHistory (what rclpy's
    serialization of the message would give, tested).

    Args:
        seq: the seq of the chunk's first estimate.
        stamps_ns: the estimates' times, UTC POSIX ns, in order.
        attitudes: q J2000→body (x, y, z, w) of each.
        modes: AttitudeEstimate.MODE_* of each.
        blocks: the 6 × 6 [δθ, b] covariance block of each.
        frame_id: the header's frame.
    """
    n = len(stamps_ns)
    last = int(stamps_ns[-1]) if n else 0
    name = frame_id.encode() + b"\x00"
    out = bytearray(struct.pack("<4siII", b"\x00\x01\x00\x00", *_sec_nsec(last), len(name)))
    out += name
    out += bytes(-(len(out) - 4) % 8)
    out += struct.pack("<QI", int(seq), n)  # the uint64 is aligned, so is the count after it
    if n:
        out += bytes(-(len(out) - 4) % 8) + np.asarray(stamps_ns, dtype="<i8").tobytes()
    out += struct.pack("<I", 4 * n)
    if n:
        out += bytes(-(len(out) - 4) % 8) + np.asarray(attitudes, dtype="<f8").tobytes()
    out += struct.pack("<I", n) + bytes(np.asarray(modes, dtype=np.uint8))
    out += bytes(-(len(out) - 4) % 4)
    square = HISTORY_BLOCK * HISTORY_BLOCK
    out += struct.pack("<I", square * n)
    if n:
        out += bytes(-(len(out) - 4) % 8) + np.asarray(blocks, dtype="<f8").tobytes()
    return bytes(out)


def _array_at(
    data: bytes, pos: int, dtype: str, expected: int | None, what: str
) -> tuple[Any, int]:
    """The CDR sequence (count, values) of ``dtype`` at ``pos`` → (values, next offset)."""
    pos = align(pos, 4)
    if pos + 4 > len(data):
        raise SampleRejected(f"truncated AttitudeHistory ({what})", HISTORY_TOPIC)
    (count,) = _U32.unpack_from(data, pos)
    if expected is not None and count != expected:
        raise SampleRejected(
            f"AttitudeHistory {what} has {count} values, {expected} expected", HISTORY_TOPIC
        )
    size = np.dtype(dtype).itemsize
    pos += 4
    if count and size > 1:
        pos = align(pos, size)
    if pos + count * size > len(data):
        raise SampleRejected(f"truncated AttitudeHistory ({what})", HISTORY_TOPIC)
    return np.frombuffer(data, dtype=dtype, count=count, offset=pos), pos + count * size


class HistoryChunk:
    """A decoded gnc_msgs/AttitudeHistory (read-only views of the message's bytes).

    Attributes:
        seq: the seq of the first estimate.
        stamp_ns: (N,) estimate times, UTC POSIX ns.
        attitude: (N, 4) q J2000→body, x, y, z, w (not yet checked for unit norm).
        mode: (N,) AttitudeEstimate.MODE_*.
        covariance: (N, 6, 6) [δθ (rad), b (rad/s)] covariance blocks.
    """

    __slots__ = ("attitude", "covariance", "mode", "seq", "stamp_ns")

    def __init__(self, seq: int, stamp_ns: Any, attitude: Any, mode: Any, covariance: Any) -> None:
        self.seq = seq
        self.stamp_ns = stamp_ns
        self.attitude = attitude
        self.mode = mode
        self.covariance = covariance

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

    def where(self, i: int) -> str:
        """Where estimate ``i`` is, for a rejection: the estimate stream's topic and seq."""
        return checks.locate(_ESTIMATE, self.seq + i)

    def attitude_at(self, i: int, norm: tm.UnitNorm | None = None) -> tuple[int, Array]:
        """Estimate ``i`` as (stamp_ns, q J2000→body checked by ``norm``): all the ΔV node
        takes of it.

        Raises:
            SampleRejected: a non-unit quaternion.
        """
        q = checks.unit_quaternion(self.attitude[i].astype(np.float64), self.where(i), norm)
        return int(self.stamp_ns[i]), q

    def sample(self, i: int, norm: tm.UnitNorm | None = None) -> tuple[int, Array, bool, Array]:
        """Estimate ``i`` as (stamp_ns, q J2000→body checked by ``norm``, gyro-only, 6 × 6
        block), with the checks of :func:`estimate_history_from_cdr`.

        Raises:
            SampleRejected: a non-unit quaternion or an unknown mode.
        """
        where = self.where(i)
        q = checks.unit_quaternion(self.attitude[i].astype(np.float64), where, norm)
        mode = int(self.mode[i])
        if mode not in _FILTER_MODES:
            raise SampleRejected(f"unknown estimator mode {mode}", where)
        return int(self.stamp_ns[i]), q, mode == _FILTER_MODES[1], self.covariance[i]


def history_from_cdr(data: bytes) -> HistoryChunk:
    """Serialized gnc_msgs/AttitudeHistory → :class:`HistoryChunk`.

    Raises:
        SampleRejected: on a buffer that is not little-endian CDR of the type, or whose
            arrays do not agree in length (N stamps, 4N attitudes, N modes, 36N
            covariances).
    """
    pos = header_end(data, HISTORY_TOPIC)
    pos = align(pos, 8)
    if pos + 8 > len(data):
        raise SampleRejected("truncated AttitudeHistory", HISTORY_TOPIC)
    (seq,) = struct.unpack_from("<Q", data, pos)
    stamps, pos = _array_at(data, pos + 8, "<i8", None, "stamp_ns")
    n = int(stamps.shape[0])
    attitude, pos = _array_at(data, pos, "<f8", 4 * n, "attitude")
    mode, pos = _array_at(data, pos, "u1", n, "mode")
    square = HISTORY_BLOCK * HISTORY_BLOCK
    cov, pos = _array_at(data, pos, "<f8", square * n, "covariance")
    block = (n, HISTORY_BLOCK, HISTORY_BLOCK)
    return HistoryChunk(int(seq), stamps, attitude.reshape(n, 4), mode, cov.reshape(block))


class HistoryBuffer:
    """The EKF's estimates held for the next ``/attitude/history`` chunk.

    Args:
        size: estimates per chunk (a full buffer asks to be sent).
    """

    def __init__(self, size: int) -> None:
        self.size = max(1, int(size))
        self._seq = 0
        self._stamps: list[int] = []
        self._attitudes: list[Array] = []
        self._modes: list[int] = []
        self._blocks: list[Array] = []
        self._grew = False

    def __len__(self) -> int:
        return len(self._stamps)

    def add(self, seq: int, est: Any) -> bool:
        """Hold one :class:`~gnc_replay.core.mekf.Estimate` (its /attitude/estimate ``seq``);
        True when the chunk is full."""
        if not self._stamps:
            self._seq = int(seq)
        self._stamps.append(int(est.stamp_ns))
        self._attitudes.append(est.quaternion)
        self._modes.append(int(est.mode))
        self._blocks.append(est.covariance[:HISTORY_BLOCK, :HISTORY_BLOCK])
        self._grew = True
        return len(self._stamps) >= self.size

    def stalled(self) -> bool:
        """Estimates are held and none came since the previous call."""
        grew, self._grew = self._grew, False
        return bool(self._stamps) and not grew

    def take(self) -> bytes | None:
        """The held estimates as a serialized gnc_msgs/AttitudeHistory, emptied (None when
        there are none)."""
        if not self._stamps:
            return None
        data = history_to_cdr(self._seq, self._stamps, self._attitudes, self._modes, self._blocks)
        self._stamps, self._attitudes, self._modes, self._blocks = [], [], [], []
        return data
