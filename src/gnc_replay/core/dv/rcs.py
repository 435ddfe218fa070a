"""Roth eq. 1: ΔV of RCS pulses.

Each uncoupled pulse of width w adds ``[w + (1 − e^(−w/τR))(τF − τR)]·T/m`` along its
thrust direction, rotated to ICRF with the attitude at the pulse. Coupled roll pairs impart
no net ΔV and are not summed. A thruster held open across consecutive control intervals is
one pulse (one rise, one tail-off); its ΔV is shared among the intervals exactly (the sum
telescopes to eq. 1). Frames: body = Cassini spacecraft coordinates; ICRF == J2000.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from gnc_replay.core import frames
from gnc_replay.core.dv.config import Array, BoolArray, IntArray, PropulsionConfig, RcsConfig
from gnc_replay.core.dv.inputs import AttitudeHistory, PulseTable, Rejection, RejectionKind


def effective_pulse_width(on_time: ArrayLike, tau_rise_s: float, tau_fall_s: float) -> Array:
    """Roth eq. 1 bracket: ``w + (1 − e^(−w/τR))(τF − τR)`` (s) of isolated pulses."""
    w = np.asarray(on_time, dtype=np.float64)
    return np.asarray(w + (-np.expm1(-w / tau_rise_s)) * (tau_fall_s - tau_rise_s))


@dataclass(frozen=True)
class RcsPulseResult:
    """Per-row ΔV of a :class:`PulseTable` (rows align with the input).

    Attributes:
        dv_icrf: (N, 3) ΔV of each row, m/s ICRF (zero for coupled or rejected rows).
        dv_body: (N, 3) the same in body coordinates at the pulse.
        effective_width: (N,) eq. 1 effective width attributed to the row, s.
        accepted: (N,) row contributes (uncoupled, valid, attitude known).
        coupled: (N,) row is a coupled (roll-pair) thruster.
        rejections: rejected rows.
        valid: (N,) known thruster and a possible on-time (:func:`validate_pulses`).
    """

    dv_icrf: Array
    dv_body: Array
    effective_width: Array
    accepted: BoolArray
    coupled: BoolArray
    rejections: tuple[Rejection, ...]
    valid: BoolArray


def uncoupled_spans(pulses: PulseTable, res: RcsPulseResult) -> tuple[Array, Array]:
    """Start and end (POSIX s) of the valid uncoupled firings: they disturb the accelerometer,
    so a quiescent sample of eq. 2's k_bias must not overlap one."""
    mask = res.valid & ~res.coupled & (pulses.on_time > 0.0)
    p0 = pulses.t[mask]
    return p0, p0 + pulses.on_time[mask]


def thruster_lookup(rcs: RcsConfig) -> tuple[IntArray, Array, BoolArray]:
    """Thruster id → table index (−1: unknown), and per table index the unit thrust
    direction (body) and whether the thruster is coupled."""
    size = max(t.id for t in rcs.thrusters) + 1
    index = np.full(size, -1, dtype=np.int64)
    dirs = np.zeros((len(rcs.thrusters), 3))
    coupled = np.zeros(len(rcs.thrusters), dtype=np.bool_)
    for k, t in enumerate(rcs.thrusters):
        index[t.id] = k
        dirs[k] = t.direction
        coupled[k] = t.coupled
    return index, dirs, coupled


def validate_pulses(
    pulses: PulseTable,
    rcs: RcsConfig,
    topic: str = "/thrusters/pulses",
    lookup: IntArray | None = None,
) -> tuple[IntArray, BoolArray, list[Rejection]]:
    """Check thruster ids and on-times (``lookup``: id → table index, when precomputed).

    Returns:
        ``(k, valid, rejections)``: thruster table index per row (−1 if unknown), the
        rows that passed, and one :class:`Rejection` per failed row.
    """
    index = thruster_lookup(rcs)[0] if lookup is None else lookup
    ids = pulses.thruster_id
    known = (ids >= 0) & (ids < index.shape[0])
    k = np.where(known, index[np.clip(ids, 0, index.shape[0] - 1)], -1)
    known &= k >= 0
    w = pulses.on_time
    limit = np.where(
        np.isfinite(pulses.interval) & (pulses.interval > 0.0),
        np.minimum(pulses.interval + rcs.on_time_tolerance_s, rcs.max_on_time_s),
        rcs.max_on_time_s,
    )
    good_w = np.isfinite(w) & (w >= 0.0) & (w <= limit)
    rej: list[Rejection] = []
    for r in np.flatnonzero(~known):
        rej.append(
            Rejection(
                RejectionKind.UNKNOWN_THRUSTER,
                f"{topic} seq {int(pulses.seq[r])}",
                float(pulses.t[r]),
                f"unknown thruster id {int(ids[r])} (configured: "
                f"{sorted(t.id for t in rcs.thrusters)})",
            )
        )
    for r in np.flatnonzero(known & ~good_w):
        rej.append(
            Rejection(
                RejectionKind.BAD_ON_TIME,
                f"{topic} seq {int(pulses.seq[r])} thruster {int(ids[r])}",
                float(pulses.t[r]),
                f"on-time {float(w[r])!r} s outside [0, {float(limit[r]):.6g}] s "
                "(negative, non-finite, or longer than its control interval)",
            )
        )
    return k, known & good_w, rej


def rcs_pulse_dv(
    pulses: PulseTable,
    config: PropulsionConfig,
    attitude: AttitudeHistory,
    topic: str = "/thrusters/pulses",
) -> RcsPulseResult:
    """Roth eq. 1 for every row of a pulse table, vectorized.

    Rows of one thruster that follow each other without a gap (start = previous start +
    on-time, within ``contiguity_tolerance_s``) form one pulse when
    ``merge_contiguous_pulses`` is set: the rise loss is spread over the pieces as the
    exponential dictates and the tail-off term goes to the last piece, so the sum is
    exactly eq. 1 of the whole pulse. The attitude is taken at the middle of each piece.
    """
    rcs = config.rcs
    n = len(pulses)
    k, valid, rej = validate_pulses(pulses, rcs, topic)
    _, dirs, coupled_tab = thruster_lookup(rcs)
    coupled = np.zeros(n, dtype=np.bool_)
    coupled[valid] = coupled_tab[k[valid]]
    use = valid & ~coupled
    rows = np.flatnonzero(use)
    w_eff = np.zeros(n)
    if rows.size:
        order = np.lexsort((pulses.t[rows], pulses.thruster_id[rows]))
        srt = rows[order]
        w_s = pulses.on_time[srt]
        new, last = chains(pulses.thruster_id[srt], pulses.t[srt], w_s, rcs)
        e = chain_offsets(w_s, new, np.zeros(int(np.sum(new))))
        w_eff[srt] = chain_widths(w_s, e, last, rcs)
    dv_body = np.zeros((n, 3))
    scale = rcs.thrust_n / config.mass_kg
    dv_body[rows] = (w_eff[rows] * scale)[:, None] * dirs[k[rows]]
    q, ok = attitude.at(pulses.t + 0.5 * np.where(np.isfinite(pulses.on_time), pulses.on_time, 0.0))
    missing = use & ~ok
    for r in np.flatnonzero(missing):
        rej.append(
            Rejection(
                RejectionKind.NO_ATTITUDE,
                f"{topic} seq {int(pulses.seq[r])} thruster {int(pulses.thruster_id[r])}",
                float(pulses.t[r]),
                "no attitude at the pulse (outside the attitude history or in a gap)",
            )
        )
    accepted = use & ok
    dv_body[~accepted] = 0.0
    dv_icrf = np.zeros((n, 3))
    if np.any(accepted):
        dv_icrf[accepted] = frames.rotate_to_j2000(q[accepted], dv_body[accepted])
    w_eff[~accepted] = 0.0
    return RcsPulseResult(dv_icrf, dv_body, w_eff, accepted, coupled, tuple(rej), valid)


def chains(tid_s: IntArray, t_s: Array, w_s: Array, rcs: RcsConfig) -> tuple[BoolArray, BoolArray]:
    """First and last rows of the pulses (contiguous pieces of one thruster) in rows sorted by
    thruster and time."""
    new = np.ones(t_s.size, dtype=np.bool_)
    if rcs.merge_contiguous_pulses:
        new[1:] = (tid_s[1:] != tid_s[:-1]) | (
            np.abs(t_s[1:] - (t_s[:-1] + w_s[:-1])) > rcs.contiguity_tolerance_s
        )
    last = np.ones(t_s.size, dtype=np.bool_)
    last[:-1] = new[1:]
    return new, last


def chain_offsets(w_s: Array, new: BoolArray, base: Array) -> Array:
    """End offset e of each piece from the start of its pulse (s), from the widths (stamps
    would cost ~0.2 µs of resolution); ``base`` (one per pulse) is the offset of its first
    row here (0, or where an earlier chunk of a stream left it)."""
    chain = np.cumsum(new) - 1
    cs = np.cumsum(w_s)
    first = np.flatnonzero(new)
    return np.asarray(cs - (cs[first] - w_s[first])[chain] + base[chain])


def chain_widths(w_s: Array, e: Array, last: BoolArray, rcs: RcsConfig) -> Array:
    """Roth eq. 1 effective width of each piece [s, e] of a pulse (s): ``w − τR(e^(−s/τR) −
    e^(−e/τR))``, the last piece also the tail-off ``τF(1 − e^(−e/τR))``; the pieces sum to
    eq. 1 of the whole pulse."""
    s = e - w_s
    tr, tf = rcs.tau_rise_s, rcs.tau_fall_s
    piece = w_s - tr * (np.exp(-s / tr) - np.exp(-e / tr))
    return np.asarray(piece + np.where(last, tf * (-np.expm1(-e / tr)), 0.0))


def virtual_accelerometer_cutoff(
    increments_icrf: ArrayLike, commanded_magnitude: float
) -> int | None:
    """Index of the increment at which an RCS burn's running |ΣΔV| first reaches the
    commanded magnitude (Roth §III-B "virtual accelerometer"), or None if never."""
    inc = np.asarray(increments_icrf, dtype=np.float64).reshape(-1, 3)
    if inc.shape[0] == 0:
        return None
    mags = np.linalg.norm(np.cumsum(inc, axis=0), axis=1)
    hit = np.flatnonzero(mags >= commanded_magnitude)
    return int(hit[0]) if hit.size else None
