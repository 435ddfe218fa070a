"""Numerical kernels of the EKF's propagation (frames and error states as in
:mod:`gnc_replay.core.mekf`).

Specialized forms of :mod:`gnc_replay.core.frames` for the filter's hot loop (the same maths
and convention, without the generality that costs tens of µs per call on tiny arrays), and
the noise and covariance of a run of output segments propagated in one pass (6 states).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from gnc_replay.core import frames
from gnc_replay.core.mekf.config import MekfConfig

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

I3 = np.eye(3)
I3.setflags(write=False)


def sum_outer(a: Array) -> Array:
    """``Σ_k a_k a_kᵀ`` of a stack (K, 3, n) of 3 × n matrices, as one (3, K n) product."""
    b = a.transpose(1, 0, 2).reshape(3, -1)
    out: Array = b @ b.T
    return out


def to_matrix_short(q: Array) -> Array:
    """:func:`frames.to_matrix` of a short (K, 4) stack: the same expressions on floats."""
    if q.shape[0] > 64:
        return frames.to_matrix(q)
    rows = []
    for x, y, z, w in q.tolist():
        xx, yy, zz = x * x, y * y, z * z
        xy, xz, yz = x * y, x * z, y * z
        wx, wy, wz = w * x, w * y, w * z
        rows.append(
            (
                1 - 2 * (yy + zz),
                2 * (xy - wz),
                2 * (xz + wy),
                2 * (xy + wz),
                1 - 2 * (xx + zz),
                2 * (yz - wx),
                2 * (xz - wy),
                2 * (yz + wx),
                1 - 2 * (xx + yy),
            )
        )
    out: Array = np.array(rows).reshape(-1, 3, 3)
    return out


def chain(q0: Array, phi: Array) -> Array:
    """Attitudes ``q_k = q(−φ_k) ⊗ … ⊗ q(−φ_1) ⊗ q0`` for k = 0..K, as frames.integrate.

    Short runs use a sequential product on floats (cheaper below ~64 samples), long runs
    the doubling prefix product on arrays: up to 256 samples (the 80 of a 10-s batch) all
    four components in one pass (:func:`_scan_step`), beyond on one array per component.
    """
    k = phi.shape[0]
    if k <= 64:
        return chain_short(q0, phi)
    angle = np.sqrt(np.einsum("ij,ij->i", phi, phi))
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    scale = np.where(small, 0.5 - angle * angle / 48.0, np.sin(0.5 * angle) / safe)
    a = np.empty((4, k))  # rows x, y, z, w of each q(−φ_k)
    np.multiply(-phi.T, scale, out=a[:3])
    np.cos(0.5 * angle, out=a[3])
    shift = 1
    if k <= 256:
        while shift < k:
            a = _scan_step(a, shift)
            shift *= 2
    else:
        x, y, z, w = a
        while shift < k:
            ax, ay, az, aw = x[shift:], y[shift:], z[shift:], w[shift:]
            bx, by, bz, bw = x[:-shift], y[:-shift], z[:-shift], w[:-shift]
            nx = aw * bx + ax * bw + ay * bz - az * by
            ny = aw * by - ax * bz + ay * bw + az * bx
            nz = aw * bz + ax * by - ay * bx + az * bw
            nw = aw * bw - ax * bx - ay * by - az * bz
            x = np.concatenate((x[:shift], nx))
            y = np.concatenate((y[:shift], ny))
            z = np.concatenate((z[:shift], nz))
            w = np.concatenate((w[:shift], nw))
            shift *= 2
        a = np.array((x, y, z, w))
    out = np.empty((k + 1, 4))
    out[0] = q0
    out[1:] = _rows_product(a, np.asarray(q0, dtype=np.float64).reshape(4, 1)).T
    norm = np.sqrt(np.einsum("ij,ij->i", out[1:], out[1:]))
    out[1:] /= np.where(out[1:, 3] < 0.0, -norm, norm)[:, None]
    return out


#: The terms of ``a ⊗ b`` (rows x, y, z, w) in the order of the scalar form
#: ``x = a_w b_x + a_x b_w + a_y b_z − a_z b_y``, ...: term j of component c is
#: ``a[_A_ROWS[j]] · _SIGNS[j, c] · b[_B_ROWS[j, c]]``.
_A_ROWS = [3, 0, 1, 2]
_B_ROWS = np.array([[0, 1, 2, 3], [3, 2, 1, 0], [2, 3, 0, 1], [1, 0, 3, 2]]).ravel()
_SIGNS = np.array(
    [[1.0, 1.0, 1.0, 1.0], [1.0, -1.0, 1.0, -1.0], [1.0, 1.0, -1.0, -1.0], [-1.0, 1.0, 1.0, -1.0]]
).reshape(16, 1)


def _rows_product(a: Array, b: Array, out: Array | None = None) -> Array:
    """``a ⊗ b`` of quaternions stored as rows x, y, z, w: (4, N) by (4, N) or (4, 1).

    The sixteen products in one pass and the four terms summed in the scalar form's order,
    so the floats are its own (``u − v`` is ``u + (−v)`` and ``u (−v)`` is ``−(u v)``
    exactly), in a few array operations instead of some thirty.
    """
    signed = (b[_B_ROWS] * _SIGNS).reshape(4, 4, -1)
    result: Array = np.add.reduce(a[_A_ROWS][:, None, :] * signed, axis=0, out=out)
    return result


def _scan_step(a: Array, shift: int) -> Array:
    """One doubling step of :func:`chain` on (4, K) rows x, y, z, w:
    ``a[:, j] ← a[:, j] ⊗ a[:, j − shift]`` for j ≥ ``shift``."""
    new = a.copy()
    _rows_product(a[:, shift:], a[:, :-shift], out=new[:, shift:])
    return new


def chain_short(q0: Array, phi: Array) -> Array:
    """Sequential form of :func:`chain` for short runs."""
    bx, by, bz, bw = float(q0[0]), float(q0[1]), float(q0[2]), float(q0[3])
    rows = [(bx, by, bz, bw)]
    sqrt, sin, cos = math.sqrt, math.sin, math.cos
    for px, py, pz in phi.tolist():
        a = sqrt(px * px + py * py + pz * pz)
        s = (0.5 - a * a / 48.0) if a < 1e-8 else sin(0.5 * a) / a
        ax, ay, az, aw = -px * s, -py * s, -pz * s, cos(0.5 * a)
        bx, by, bz, bw = (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        )
        rows.append((bx, by, bz, bw))
    out = np.array(rows)
    out[0] = q0
    norm = np.sqrt(np.einsum("ij,ij->i", out[1:], out[1:]))
    out[1:] /= np.where(out[1:, 3] < 0.0, -norm, norm)[:, None]
    return out


def segment_noise(
    config: MekfConfig,
    accum: Array,
    since: float,
    phi: Array,
    dt: Array,
    totals: Array,
    rot: Array,
    starts: IntArray,
    bvar: Array | None,
) -> tuple[Array, Array | None, Array | None]:
    """Process noise of each segment of a run, in J2000 attitude coordinates (6 states).

    Args:
        config: the filter's noise densities.
        accum: (3,) ``|φ|`` per body axis since the last fix, rad, before the run.
        since: s of propagation since the last fix, before the run.
        phi: (K, 3) corrected body delta angles of the run, rad.
        dt: (K,) sample intervals, s.
        totals: (S,) each segment's duration, s.
        rot: (K + 1, 3, 3) attitude matrices before and after each sample.
        starts: (S,) first sample of each segment within the run.
        bvar: (K,) variance of the gap bridges ending at each sample, rad² (None: none).

    Returns:
        (S, 3, 3) attitude noise per segment (``y = R_endᵀ δθ`` coordinates), and the
        running ``|φ|`` sums (K, 3) and times since the last fix (K,), None when their
        noise term is off.
    """
    after_t = rot[1:].transpose(0, 2, 1)  # R_{k+1}^T
    sf2, mis2 = config.scale_factor_sigma**2, config.misalignment_sigma**2
    var_sums: Array | None = None
    acc: Array | None = None
    if sf2 > 0.0 or mis2 > 0.0:
        acc = accum + np.cumsum(np.abs(phi), axis=0)
        acc_prev = np.concatenate((accum[None, :], acc[:-1]), axis=0)
        d = acc**2 - acc_prev**2
        var = sf2 * d + mis2 * (d.sum(axis=1, keepdims=True) - d)
        # Σ_k M_k diag(var_k) M_kᵀ = R_end (Σ_k R_{k+1}ᵀ diag(var_k) R_{k+1}) R_endᵀ
        var_sums = np.add.reduceat(
            np.einsum("kij,kj,kjl->kil", after_t, var, rot[1:]), starts, axis=0
        )
    d2 = config.drift_sigma**2
    tk = since + np.cumsum(dt)
    drift_sums = np.add.reduceat(d2 * (tk**2 - np.concatenate(([since], tk[:-1])) ** 2), starts)
    bridge_sums = np.add.reduceat(bvar, starts) if bvar is not None else None
    v2, u2 = config.arw**2, config.rrw**2
    iso = v2 * totals + u2 * totals**3 / 3.0 + (drift_sums if d2 > 0.0 else 0.0)
    if bridge_sums is not None:
        iso = iso + bridge_sums
    q_yy: Array = iso[:, None, None] * I3
    if var_sums is not None:
        q_yy = q_yy + var_sums
    return q_yy, acc, (tk if d2 > 0.0 else None)


def segment_covariances(
    p0: Array,
    rot: Array,
    stops: IntArray,
    bias_sums: Array,
    totals: Array,
    q_yy: Array,
    rrw: float,
) -> Array:
    """(S, 6, 6) covariance after each segment of a run (6 states: attitude, bias).

    In J2000 attitude coordinates (``y = R_endᵀ δθ``, bias unchanged) the transition is
    ``Φ = [[I, G], [0, I]]`` with G the segment's bias sums, so the recursion
    ``P ← Φ P Φᵀ + Q`` is three cumulative sums; each result is rotated back.

    Args:
        p0: (6, 6) covariance before the run.
        rot: (K + 1, 3, 3) attitude matrices before and after each sample.
        stops: (S,) end of each segment within the run (exclusive).
        bias_sums: (S, 3, 3) ``Σ R_{k+1}ᵀ Δt_k`` of each segment, s.
        totals: (S,) each segment's duration, s.
        q_yy: (S, 3, 3) attitude noise per segment (:func:`segment_noise`), rad².
        rrw: rate random walk, rad/s^1.5.
    """
    u2 = rrw**2
    r_ends = rot[stops]
    r_ends_t = r_ends.transpose(0, 2, 1)
    q_yb = (u2 * totals**2 / 2.0)[:, None, None] * r_ends_t
    q_bb = (u2 * totals)[:, None, None] * I3
    r0 = rot[0]
    p_bb0 = p0[3:6, 3:6]
    c0 = r0.T @ p0[0:3, 3:6]
    y0 = r0.T @ p0[0:3, 0:3] @ r0
    p_bb = p_bb0 + np.cumsum(q_bb, axis=0)
    bb_prev = p_bb - q_bb
    gb = bias_sums @ bb_prev
    dc = gb + q_yb
    c = c0 + np.cumsum(dc, axis=0)
    c_prev = c - dc
    gc = bias_sums @ c_prev.transpose(0, 2, 1)
    y = y0 + np.cumsum(
        gc + gc.transpose(0, 2, 1) + gb @ bias_sums.transpose(0, 2, 1) + q_yy, axis=0
    )
    p_all = np.empty((len(stops), 6, 6))
    p_aa = r_ends @ y @ r_ends_t
    p_all[:, 0:3, 0:3] = 0.5 * (p_aa + p_aa.transpose(0, 2, 1))
    p_all[:, 0:3, 3:6] = r_ends @ c
    p_all[:, 3:6, 0:3] = p_all[:, 0:3, 3:6].transpose(0, 2, 1)
    p_all[:, 3:6, 3:6] = 0.5 * (p_bb + p_bb.transpose(0, 2, 1))
    return p_all
