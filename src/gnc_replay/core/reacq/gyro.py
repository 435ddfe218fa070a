"""What the IRU delta angles tell about a history: the bias it removed and the gyro
rotation between two times (body rad, rad/s; stamps UTC POSIX ns).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gnc_replay.core import frames
from gnc_replay.core.reacq.config import NS_PER_S
from gnc_replay.core.reacq.model import body_increments

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]


def interp_quat(t: IntArray, q: Array, at: IntArray) -> Array:
    """Slerp the attitude history (t, q) at times ``at`` (clamped to the ends)."""
    at = np.clip(at, t[0], t[-1])
    hi = np.clip(np.searchsorted(t, at, side="left"), 1, t.size - 1)
    lo = hi - 1
    frac = (at - t[lo]).astype(np.float64) / (t[hi] - t[lo]).astype(np.float64)
    return frames.slerp(q[lo], q[hi], frac)


def interp_rows(t: IntArray, v: Array, at: IntArray) -> Array:
    """Linear interpolation of rows of v (K, 3) at times ``at``."""
    tf = (t - t[0]).astype(np.float64)
    af = (np.clip(at, t[0], t[-1]) - t[0]).astype(np.float64)
    return np.stack([np.interp(af, tf, v[:, i]) for i in range(v.shape[1])], axis=1)


def propagation_bias(
    stamp_ns: ArrayLike,
    attitude: ArrayLike,
    iru_stamp_ns: ArrayLike,
    iru_delta_angle: ArrayLike,
) -> Array:
    """Rate bias (body, rad/s) the gyro-only history removed from the IRU delta angles.

    The onboard estimator propagates ``Δφ_IRU − b̂ Δt`` with its bias estimate b̂ frozen
    through the suspend; the IRU packets carry the raw Δφ_IRU. Comparing the history's
    body increments between consecutive samples with the IRU's over the same intervals
    gives b̂ = Σ(φ_IRU − φ_hist) / ΣΔt, over the intervals the IRU covers without a hole.
    The quantization remainder is carried by the IRU,
    so over a suspend of hours b̂ is known to ~1e-11 rad/s. The first interval is left
    out: it may start at the star-aided sample anchoring the suspend. (For an EKF
    history that also removes estimated scale factors this is the mean of both.)

    Args:
        stamp_ns: (N,) history stamps, UTC POSIX ns, increasing.
        attitude: (N, 4) history, J2000 → body.
        iru_stamp_ns: (K,) end of each IRU interval, ns, increasing.
        iru_delta_angle: (K, 3) body delta angles, rad.

    Returns:
        (3,) rad/s; zeros when fewer than two intervals lie inside the IRU span.
    """
    t = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    q = frames.as_quat(attitude).reshape(-1, 4)
    it = np.asarray(iru_stamp_ns, dtype=np.int64).reshape(-1)
    dphi = np.asarray(iru_delta_angle, dtype=np.float64).reshape(-1, 3)
    if it.size < 2:
        return np.zeros(3)
    inside = (t >= it[0]) & (t <= it[-1])
    t, q = t[inside], q[inside]
    if t.size < 3:
        return np.zeros(3)
    t, q = t[1:], q[1:]
    cum = frames.integrate(frames.identity(), dphi[1:])
    q_iru = interp_quat(it, cum, t)
    phi_iru = body_increments(q_iru)
    phi_hist = body_increments(q)
    # History intervals over a hole in the IRU stream (samples lost, e.g. while the node
    # was down) compare the history's rotation with a part of it: they are left out.
    d_it = np.diff(it)
    good = np.ones(t.size - 1, dtype=bool)
    for g in np.flatnonzero(d_it > 1.5 * np.median(d_it)):
        good &= ~((t[1:] > it[g]) & (t[:-1] < it[g + 1]))
    span = float(np.sum(np.diff(t)[good])) / NS_PER_S
    if span <= 0.0:
        return np.zeros(3)
    out: Array = np.sum((phi_iru - phi_hist)[good], axis=0) / span
    return out


def gyro_rotation(
    iru_stamp_ns: ArrayLike, iru_delta_angle: ArrayLike, from_ns: int, to_ns: ArrayLike
) -> Array:
    """Gyro rotation D from ``from_ns`` to each of ``to_ns``: ``R(t) = R(D) R(from)``.

    The IRU delta angle of sample k covers (t_{k−1}, t_k]; partial intervals at either end
    are taken in proportion (slerp of the cumulative attitude), so the result is exact for
    constant rate within a sample. Times outside the IRU span are clamped to it.

    Returns:
        (M, 4) quaternions.
    """
    t = np.asarray(iru_stamp_ns, dtype=np.int64).reshape(-1)
    dphi = np.asarray(iru_delta_angle, dtype=np.float64).reshape(-1, 3)
    at = np.asarray(to_ns, dtype=np.int64).reshape(-1)
    if t.size < 2:
        return frames.identity((at.size,))
    cum = frames.integrate(frames.identity(), dphi[1:])
    q_to = interp_quat(t, cum, at)
    q_from = interp_quat(t, cum, np.array([from_ns], dtype=np.int64))[0]
    return frames.multiply(q_to, frames.conjugate(np.broadcast_to(q_from, q_to.shape)))
