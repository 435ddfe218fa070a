"""Inputs of the ΔV computation: pulse and accelerometer tables, the attitude history, and
the rejection of input that cannot be computed with.

Times: float POSIX seconds (UTC). Attitude quaternions J2000 → body, as in
:mod:`gnc_replay.core.frames`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike

from gnc_replay.core import frames
from gnc_replay.core.dv.config import Array, BoolArray, IntArray, PropulsionConfig
from gnc_replay.core.telemetry import (
    MAX_SAMPLE_INTERVAL_S,
    NS_PER_S,
    AacsModeState,
    AccelCounts,
    ThrusterPulses,
)
from gnc_replay.errors import InputError


@dataclass(frozen=True)
class PulseTable:
    """RCS pulses, one row per thruster firing in a control interval.

    Attributes:
        t: (N,) pulse start (= start of its control interval), POSIX s.
        thruster_id: (N,) thruster ids.
        on_time: (N,) pulse widths w, s.
        interval: (N,) length of the control interval, s (NaN when unknown).
        seq: (N,) sequence number of the message the row came from.
    """

    t: Array
    thruster_id: IntArray
    on_time: Array
    interval: Array
    seq: IntArray

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def take(self, keep: BoolArray | IntArray) -> PulseTable:
        """The rows selected by a mask or an index array."""
        return PulseTable(
            self.t[keep],
            self.thruster_id[keep],
            self.on_time[keep],
            self.interval[keep],
            self.seq[keep],
        )

    @classmethod
    def from_arrays(
        cls,
        t: ArrayLike,
        thruster_id: ArrayLike,
        on_time: ArrayLike,
        interval: ArrayLike | float = math.nan,
        seq: ArrayLike | None = None,
    ) -> PulseTable:
        """Build from arrays (``interval`` may be a scalar)."""
        ta = np.asarray(t, dtype=np.float64).ravel()
        n = ta.shape[0]
        ids = np.asarray(thruster_id, dtype=np.int64).ravel()
        on = np.asarray(on_time, dtype=np.float64).ravel()
        iv = np.broadcast_to(np.asarray(interval, dtype=np.float64), (n,)).copy()
        sq = np.arange(n, dtype=np.int64) if seq is None else np.asarray(seq, dtype=np.int64)
        if not (ids.shape == on.shape == sq.shape == (n,)):
            raise InputError(
                f"pulse table columns differ in length: t {n}, ids {ids.shape}, "
                f"on_time {on.shape}, seq {sq.shape}"
            )
        return cls(ta, ids, on, iv, sq)

    @classmethod
    def from_messages(cls, messages: Sequence[ThrusterPulses]) -> PulseTable:
        """Flatten :class:`~gnc_replay.core.telemetry.ThrusterPulses` records."""
        counts = [len(m.thruster_ids) for m in messages]
        if not messages or sum(counts) == 0:
            return cls.from_arrays([], [], [])
        t = np.repeat([m.stamp_ns / NS_PER_S for m in messages], counts)
        iv = np.repeat([m.interval for m in messages], counts)
        sq = np.repeat([m.seq for m in messages], counts)
        ids = np.concatenate([np.asarray(m.thruster_ids, dtype=np.int64) for m in messages])
        on = np.concatenate([np.asarray(m.on_time, dtype=np.float64) for m in messages])
        return cls.from_arrays(t, ids, on, iv, sq)


@dataclass(frozen=True)
class AccelTable:
    """Accelerometer readings, one row per control interval (Roth eq. 2 inputs).

    Attributes:
        t_end: (N,) end of the interval, POSIX s.
        interval: (N,) Δt since the previous reading, s.
        dn: (N,) data numbers ΔV_DN.
        thrust_direction: (N, 3) flight software's unit thrust direction u_i, body.
        z_pre_aim: (N,) pre-aim projection (NaN or ≤ 0 → configured value).
        delta_z: (N,) gimbal projection term Δz.
        engine_on: (N,) engine firing.
        seq: (N,) message sequence numbers.
    """

    t_end: Array
    interval: Array
    dn: IntArray
    thrust_direction: Array
    z_pre_aim: Array
    delta_z: Array
    engine_on: BoolArray
    seq: IntArray

    def __len__(self) -> int:
        return int(self.t_end.shape[0])

    def take(self, keep: BoolArray | IntArray) -> AccelTable:
        """The rows selected by a mask or an index array."""
        return AccelTable(
            self.t_end[keep],
            self.interval[keep],
            self.dn[keep],
            self.thrust_direction[keep],
            self.z_pre_aim[keep],
            self.delta_z[keep],
            self.engine_on[keep],
            self.seq[keep],
        )

    @classmethod
    def from_arrays(
        cls,
        t_end: ArrayLike,
        interval: ArrayLike,
        dn: ArrayLike,
        thrust_direction: ArrayLike,
        z_pre_aim: ArrayLike,
        delta_z: ArrayLike,
        engine_on: ArrayLike,
        seq: ArrayLike | None = None,
    ) -> AccelTable:
        """Build from arrays (scalars broadcast)."""
        t = np.asarray(t_end, dtype=np.float64).ravel()
        n = t.shape[0]

        def col(a: ArrayLike) -> Array:
            return np.broadcast_to(np.asarray(a, dtype=np.float64), (n,)).copy()

        u = np.broadcast_to(np.asarray(thrust_direction, dtype=np.float64), (n, 3)).copy()
        sq = np.arange(n, dtype=np.int64) if seq is None else np.asarray(seq, dtype=np.int64)
        return cls(
            t,
            col(interval),
            np.broadcast_to(np.asarray(dn, dtype=np.int64), (n,)).copy(),
            u,
            col(z_pre_aim),
            col(delta_z),
            np.broadcast_to(np.asarray(engine_on, dtype=np.bool_), (n,)).copy(),
            sq,
        )

    @classmethod
    def from_messages(cls, messages: Sequence[AccelCounts]) -> AccelTable:
        """Stack :class:`~gnc_replay.core.telemetry.AccelCounts` records."""
        if not messages:
            return cls.from_arrays([], [], [], np.zeros((0, 3)), [], [], [])
        return cls.from_arrays(
            [m.stamp_ns / NS_PER_S for m in messages],
            [m.interval for m in messages],
            [m.delta_v_dn for m in messages],
            np.array([m.thrust_direction for m in messages], dtype=np.float64),
            [m.z_pre_aim for m in messages],
            [m.delta_z for m in messages],
            [m.engine_on for m in messages],
            [m.seq for m in messages],
        )


@dataclass(frozen=True)
class AttitudeHistory:
    """Attitude samples interpolated by slerp.

    Attributes:
        t: (N,) increasing sample times, POSIX s.
        q: (N, 4) attitudes J2000 → body.
        max_gap_s: two samples farther apart than this do not bracket a query; a query
            farther than half of it from the first/last sample has no attitude.
    """

    t: Array
    q: Array
    max_gap_s: float = 5.0

    @classmethod
    def from_arrays(cls, t: ArrayLike, q: ArrayLike, max_gap_s: float = 5.0) -> AttitudeHistory:
        """Validate, sort and normalize.

        Raises:
            InputError: on mismatched shapes or non-finite values.
        """
        ta = np.asarray(t, dtype=np.float64).ravel()
        qa = np.asarray(q, dtype=np.float64).reshape(-1, 4)
        if ta.shape[0] != qa.shape[0]:
            raise InputError(f"{ta.shape[0]} attitude times but {qa.shape[0]} quaternions")
        if not (np.all(np.isfinite(ta)) and np.all(np.isfinite(qa))):
            raise InputError("attitude history has non-finite values")
        order = np.argsort(ta, kind="stable")
        ta, qa = ta[order], qa[order]
        if qa.shape[0]:
            qa = frames.normalize(qa)
        return cls(ta, qa, float(max_gap_s))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def at(self, tq: ArrayLike) -> tuple[Array, BoolArray]:
        """Attitude at query times.

        Returns:
            ``(q, ok)``: (M, 4) quaternions (identity where not ok) and (M,) availability.
        """
        tq_a = np.asarray(tq, dtype=np.float64).ravel()
        m = tq_a.shape[0]
        out = frames.identity((m,))
        n = len(self)
        if n == 0 or m == 0:
            return out, np.zeros(m, dtype=np.bool_)
        half = 0.5 * self.max_gap_s
        ok = (tq_a >= self.t[0] - half) & (tq_a <= self.t[-1] + half)
        if n == 1:
            out[ok] = self.q[0]
            return out, ok
        i = np.clip(np.searchsorted(self.t, tq_a, side="right") - 1, 0, n - 2)
        t0, t1 = self.t[i], self.t[i + 1]
        inside = (tq_a >= t0) & (tq_a <= t1)
        ok &= ~inside | (t1 - t0 <= self.max_gap_s)
        span = np.where(t1 > t0, t1 - t0, 1.0)
        frac = np.clip((tq_a - t0) / span, 0.0, 1.0)
        out[:] = frames.slerp(self.q[i], self.q[i + 1], frac)
        out[~ok] = frames.identity()
        return out, ok


class RejectionKind(Enum):
    """Why an input sample was rejected (value: a short code for counters)."""

    UNKNOWN_THRUSTER = "unknown_thruster"
    BAD_ON_TIME = "bad_on_time"
    ACCEL_WITHOUT_BURN = "accel_without_burn"
    BAD_ACCEL = "bad_accel"
    NO_ATTITUDE = "no_attitude"
    BAD_INTERVAL = "bad_interval"
    BAD_TIME = "bad_time"


@dataclass(frozen=True)
class Rejection:
    """One rejected input sample.

    Attributes:
        kind: reason class.
        where: topic and sequence number (and thruster) of the sample.
        time_s: sample time, POSIX s.
        message: human-readable diagnostic.
        event_id: event the sample fell in ("" if none).
    """

    kind: RejectionKind
    where: str
    time_s: float
    message: str
    event_id: str = ""


#: Largest |time| a sample may carry, s: int64 nanoseconds end in 2262 (and overflow beyond).
MAX_ABS_TIME_S = 9.2e9


def guard_inputs(
    pulses: PulseTable,
    accel: AccelTable,
    pulse_topic: str = "/thrusters/pulses",
    accel_topic: str = "/accel/counts",
) -> tuple[PulseTable, AccelTable, list[Rejection]]:
    """Drop the rows whose times cannot be computed with, before anything sums them.

    A sample time must be finite with \\|t\\| < :data:`MAX_ABS_TIME_S`; a pulse's control
    interval NaN (unknown) or in (0, :data:`~gnc_replay.core.telemetry.MAX_SAMPLE_INTERVAL_S`]
    s; an accelerometer Δt in that range. Anything else (inf, 1e308, zero, negative) is
    damage: the row is rejected (``bad_time``, ``bad_interval``, ``bad_accel``), the rest
    kept. On-times are checked per row by :func:`validate_pulses`.

    Returns:
        ``(pulses, accel, rejections)``: the tables without the rejected rows.
    """
    rej: list[Rejection] = []
    lim = MAX_SAMPLE_INTERVAL_S
    with np.errstate(invalid="ignore"):
        p_time = np.isfinite(pulses.t) & (np.abs(pulses.t) < MAX_ABS_TIME_S)
        iv = pulses.interval
        p_iv = np.isnan(iv) | ((iv > 0.0) & (iv <= lim))
        a_time = np.isfinite(accel.t_end) & (np.abs(accel.t_end) < MAX_ABS_TIME_S)
        a_iv = np.isfinite(accel.interval) & (accel.interval > 0.0) & (accel.interval <= lim)
    for r in np.flatnonzero(~p_time):
        rej.append(
            Rejection(
                RejectionKind.BAD_TIME,
                f"{pulse_topic} seq {int(pulses.seq[r])}",
                math.nan,
                f"pulse time {float(pulses.t[r])!r} s is not a time",
            )
        )
    for r in np.flatnonzero(p_time & ~p_iv):
        rej.append(
            Rejection(
                RejectionKind.BAD_INTERVAL,
                f"{pulse_topic} seq {int(pulses.seq[r])} thruster {int(pulses.thruster_id[r])}",
                float(pulses.t[r]),
                f"control interval {float(iv[r])!r} s is not in (0, {lim:g}] s",
            )
        )
    for r in np.flatnonzero(~a_time):
        rej.append(
            Rejection(
                RejectionKind.BAD_TIME,
                f"{accel_topic} seq {int(accel.seq[r])}",
                math.nan,
                f"accelerometer time {float(accel.t_end[r])!r} s is not a time",
            )
        )
    for r in np.flatnonzero(a_time & ~a_iv):
        rej.append(
            Rejection(
                RejectionKind.BAD_ACCEL,
                f"{accel_topic} seq {int(accel.seq[r])}",
                float(accel.t_end[r]),
                f"damaged accelerometer sample: interval {float(accel.interval[r])!r} s "
                f"is not in (0, {lim:g}] s",
            )
        )
    keep_p, keep_a = p_time & p_iv, a_time & a_iv
    if not np.all(keep_p):
        pulses = pulses.take(keep_p)
    if not np.all(keep_a):
        accel = accel.take(keep_a)
    return pulses, accel, rej


def check_times(modes: Sequence[AacsModeState], start_ns: int | None, end_ns: int | None) -> None:
    """Raise when a mode record or ``start_ns``/``end_ns`` is not a time.

    Raises:
        InputError: when \\|t\\| ≥ :data:`MAX_ABS_TIME_S`.
    """
    limit_ns = round(MAX_ABS_TIME_S * NS_PER_S)
    for m in modes:
        if not -limit_ns < m.stamp_ns < limit_ns:
            raise InputError(f"/aacs/mode seq {m.seq}: stamp {m.stamp_ns} ns is not a time")
    for name, v in (("start_ns", start_ns), ("end_ns", end_ns)):
        if v is not None and not -limit_ns < v < limit_ns:
            raise InputError(f"compute_events: {name}={v} is not a time")


def data_span(
    modes: Sequence[AacsModeState],
    pulses: PulseTable,
    accel: AccelTable,
    config: PropulsionConfig,
    start_ns: int | None,
    end_ns: int | None,
) -> tuple[int | None, int]:
    """``start_ns``, ``end_ns`` where given, else from the samples and the mode records."""
    t_all = np.concatenate((pulses.t, accel.t_end - accel.interval))
    if start_ns is None and t_all.size:
        start_ns = math.floor(float(np.min(t_all)) * NS_PER_S)
    if end_ns is None:
        with np.errstate(invalid="ignore"):
            on_ok = (pulses.on_time >= 0.0) & (pulses.on_time <= config.rcs.max_on_time_s)
        ends = np.concatenate((pulses.t + np.where(on_ok, pulses.on_time, 0.0), accel.t_end))
        cands = [math.ceil(float(np.max(ends)) * NS_PER_S) + 1] if ends.size else []
        cands += [m.stamp_ns + 1 for m in modes]
        end_ns = max(cands) if cands else 0
    return start_ns, end_ns
