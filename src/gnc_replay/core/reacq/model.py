"""Sensitivities of the accumulated gyro error to its sources, per sample (Burk eq. 4–8)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gnc_replay.core import frames
from gnc_replay.core.reacq.config import MISALIGNMENT_AXES, NS_PER_S
from gnc_replay.core.reacq.history import SuspendHistory

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]


#: Entry 3 i + j of the flattened error matrix (i, j) for each of the 9 gyro parameters
#: (ε_x, ε_y, ε_z, then :data:`MISALIGNMENT_AXES`).
_GYRO_COLUMNS = np.array([0, 4, 8] + [3 * i + j for i, j in MISALIGNMENT_AXES])


@dataclass(frozen=True)
class SuspendModel:
    """Per-sample sensitivities of the accumulated error to the parameters.

    Attributes:
        history: the history this was built from.
        tau: (N,) s since the first sample.
        matrix: (N, 3, 3) attitude matrices R_k (J2000 → body).
        grid: (G,) sample indices of the band grid: every ``grid_s`` seconds and the last
            sample. The band's J2000 covariance and the rate-random-walk moments are
            evaluated there and interpolated linearly in time between (they vary on the
            scale of minutes; the body-frame rotation is applied at every sample).
        axes_mid: (N − 1, 3, 3) Rᵀ at each interval's midpoint (columns: the body axes
            in J2000).
        rotation: (N − 1, 3) body rotation vector of each interval, rad (divided by
            1 + ε_ref).
        sensitivity: (G, 3, n_gyro) A(t_k) on the grid: J2000 accumulated error per unit
            gyro parameter.
        total_rotation: ∫|ω|dt, rad.
        n_gyro: 3 or 9.
        bias_sensitivity: (G, 3, 3) M(t_k) = ∫ Rᵀ dt on the grid: J2000 error per unit
            body rate, s.
        walk_cov: (G, 3, 3) V(t_k) on the grid: covariance of the rate-random-walk angle
            X(t_k) per unit σ_rrw², J2000, s³.
        walk_cross: (G, 3, 3) C(t_k) = Cov(X(t_k), X(T)) per unit σ_rrw², s³.
    """

    history: SuspendHistory
    tau: Array
    matrix: Array
    grid: IntArray
    axes_mid: Array
    rotation: Array
    sensitivity: Array
    total_rotation: float
    n_gyro: int
    bias_sensitivity: Array
    walk_cov: Array
    walk_cross: Array

    @property
    def duration(self) -> float:
        """s."""
        return float(self.tau[-1])

    def end_design(self) -> Array:
        """(3, n_gyro + 15) body-frame map from z = [p, w, b, d, c, ρ] to θ_body(T)."""
        r_end = self.matrix[-1]
        eye = np.eye(3)
        cols = np.concatenate(
            (
                self.sensitivity[-1],
                self.duration * eye,
                eye,
                self.bias_sensitivity[-1],
                eye,
                eye,
            ),
            axis=1,
        )
        return np.asarray(r_end @ cols, dtype=np.float64)

    def walk_gain(self) -> Array:
        """(G, 3, 3) G(t_k) = C(t_k) V(T)⁻¹ on the grid: mean of X(t_k) per unit ρ = X(T)."""
        cross = self.walk_cross
        out: Array = (cross.reshape(-1, 3) @ self.walk_inverse()).reshape(cross.shape)
        return out

    def accumulated(self, gyro: Array, bias: Array) -> Array:
        """(N, 3) J2000 accumulated error A(t_k) p + M(t_k) d at every sample, rad."""
        body = self.rotation @ error_matrix(gyro).T + np.diff(self.tau)[:, None] * bias
        return _accumulate(np.einsum("nij,nj->ni", self.axes_mid, body))

    def to_samples(self, on_grid: Array) -> Array:
        """Interpolate rows given on the grid, (G, ...), linearly in time to every sample."""
        n = self.tau.shape[0]
        if self.grid.size == n:
            return on_grid
        tg = self.tau[self.grid]
        flat = on_grid.reshape(self.grid.size, -1)
        out = np.empty((n, flat.shape[1]))
        for col in range(flat.shape[1]):
            out[:, col] = np.interp(self.tau, tg, flat[:, col])
        return out.reshape((n, *on_grid.shape[1:]))

    def walk_inverse(self) -> Array:
        """(3, 3) V(T)⁺ (pseudo-inverse; zero when the suspend has no duration)."""
        v_end = self.walk_cov[-1]
        if not np.any(v_end):
            return np.zeros((3, 3))
        out: Array = np.linalg.pinv(v_end, hermitian=True)
        return out


def error_matrix(gyro: ArrayLike) -> Array:
    """(3, 3) E + Θ of Burk eq. 2 (measured − true = (E + Θ) · true) from 3 or 9 gyro
    parameters (ε, then :data:`MISALIGNMENT_AXES`)."""
    p = np.asarray(gyro, dtype=np.float64).reshape(-1)
    out = np.diag(p[:3])
    if p.size == 9:
        for value, (i, j) in zip(p[3:], MISALIGNMENT_AXES, strict=True):
            out[i, j] = value
    return out


def _accumulate(inc: Array) -> Array:
    """Cumulative sums over the first axis with a leading zero: out[k] = Σ_{j<k} inc[j].

    Blocks of rows keep the running sums in cache (numpy's cumsum over the first axis of
    a wide array is several times slower).
    """
    n = inc.shape[0]
    flat = inc.reshape(n, -1)
    out = np.empty((n + 1, flat.shape[1]))
    out[0] = 0.0
    block = 2048
    for start in range(0, n, block):
        stop = min(n, start + block)
        np.cumsum(flat[start:stop], axis=0, out=out[start + 1 : stop + 1])
        out[start + 1 : stop + 1] += out[start]
    return out.reshape((n + 1, *inc.shape[1:]))


def body_increments(attitude: ArrayLike) -> Array:
    """Body rotation vectors Δφ_k between consecutive attitudes, rad, (N−1, 3).

    Inverse of :func:`gnc_replay.core.frames.integrate`: ``q_{k+1} = q(−Δφ_k) ⊗ q_k``.
    """
    q = frames.as_quat(attitude)
    return -frames.to_rotvec(frames.multiply(q[1:], frames.conjugate(q[:-1])))


#: Spacing (s) of the band grid of :class:`SuspendModel`.
GRID_S = 1.0


def build_model(
    history: SuspendHistory,
    n_gyro: int = 3,
    eps_ref: ArrayLike | None = None,
    *,
    grid_s: float = GRID_S,
) -> SuspendModel:
    """Sensitivities of Burk eq. 4–8 for one history (vectorized, O(N)).

    Burk eq. 4 multiplies ε by the *true* rotation; the history holds the measured one,
    (1 + ε) times larger. Dividing by (1 + ε_ref) with ε_ref the prior mean leaves an
    error of (ε − ε_ref) ε θ_slew (~1 µrad for a 5-hour roll) instead of ε² θ_slew.

    Args:
        history: the gyro-only history.
        n_gyro: 3 (scale factors) or 9 (scale factors and misalignments).
        eps_ref: (3,) scale factors assumed to turn measured into true rotation
            (:func:`reconstruct` passes the prior mean); zeros when None.
        grid_s: spacing of the band grid, s (0: every sample). On it, the rate random
            walk's moments take the attitude as constant within each grid step (at the
            step's mean Rᵀ, exact for M).

    Returns:
        The :class:`SuspendModel`.
    """
    if n_gyro not in (3, 9):
        raise ValueError("n_gyro must be 3 or 9")
    q = history.attitude
    n = q.shape[0]
    tau = (history.stamp_ns - history.stamp_ns[0]).astype(np.float64) / NS_PER_S
    r = frames.to_matrix(q)
    dphi = body_increments(q)
    total = float(np.sum(np.linalg.norm(dphi, axis=1)))
    if eps_ref is not None:
        dphi = dphi / (1.0 + np.asarray(eps_ref, dtype=np.float64).reshape(1, 3))
    # Rows of R at the interval midpoint (trapezoid): row i of R is R^T's column i, the
    # body axis i expressed in J2000.
    r_mid = 0.5 * (r[1:] + r[:-1])
    rt_mid = np.ascontiguousarray(r_mid.transpose(0, 2, 1))
    step = float(np.median(np.diff(tau)))
    stride = max(1, int(grid_s / step)) if grid_s > 0 and step > 0 else 1
    grid = np.unique(np.r_[np.arange(0, n, stride), n - 1]).astype(np.int64)
    # Entry (i, j) of the error matrix gives the body error θ_ij Δφ_j along axis i, in
    # J2000 R[i, :] θ_ij Δφ_j: summed over each grid step, Σ Rᵀ[:, i] Δφ_j (a matmul).
    outer = _accumulate_on(rt_mid.reshape(n - 1, 9), dphi, grid, stride)  # (G, 9, 3)
    outer = outer.reshape(grid.size, 3, 3, 3).reshape(grid.size, 3, 9)  # [a, 3 i + j]
    gyro_cols = _GYRO_COLUMNS if n_gyro == 9 else np.array([0, 4, 8])
    sens = np.ascontiguousarray(outer[:, :, gyro_cols])
    # Rate bias (body-fixed): R[i, :] Δt.
    dt = np.diff(tau)[:, None]
    bias_sens = _accumulate_on(rt_mid.reshape(n - 1, 9), dt, grid, stride).reshape(-1, 3, 3)
    tg = tau[grid]
    rt_mean = np.diff(bias_sens, axis=0) / np.diff(tg)[:, None, None]
    walk_cov, walk_cross = _walk_moments(tg, rt_mean, bias_sens)
    return SuspendModel(
        history=history,
        tau=tau,
        matrix=r,
        grid=grid,
        axes_mid=rt_mid,
        rotation=dphi,
        sensitivity=sens,
        total_rotation=total,
        n_gyro=n_gyro,
        bias_sensitivity=bias_sens,
        walk_cov=walk_cov,
        walk_cross=walk_cross,
    )


def _accumulate_on(left: Array, right: Array, grid: IntArray, stride: int) -> Array:
    """Σ_{j<k} left[j] ⊗ right[j] at the grid's samples k (grid = 0, s, 2s, …, and the
    last): (G, a, b) from (N − 1, a) and (N − 1, b)."""
    g = grid.size
    a, b = left.shape[1], right.shape[1]
    blocks = np.empty((g - 1, a, b))
    whole = (g - 2) * stride
    lw = left[:whole].reshape(g - 2, stride, a).transpose(0, 2, 1)
    np.matmul(lw, right[:whole].reshape(g - 2, stride, b), out=blocks[:-1])
    blocks[-1] = left[whole:].T @ right[whole:]
    out = np.zeros((g, a, b))
    np.cumsum(blocks, axis=0, out=out[1:])
    return out


def _walk_moments(tau: Array, rt_mid: Array, m: Array) -> tuple[Array, Array]:
    """V(τ) and C(τ) = Cov(X(τ), X(T)) of the rate random walk (module doc).

    Exact when the attitude is constant within each interval (at the given value).

    Args:
        tau: (N,) s since the start.
        rt_mid: (N − 1, 3, 3) Rᵀ (body → J2000) within each interval.
        m: (N, 3, 3) M(τ) = ∫ Rᵀ ds, s.

    Returns:
        (N, 3, 3) each, per unit σ_rrw² (s³).
    """
    s0 = tau[:-1, None, None]
    s1 = tau[1:, None, None]
    dt = s1 - s0
    # K(τ) = ∫₀^τ s Rᵀ ds; within an interval K(s) = K_j + Rᵀ (s² − s_j²)/2.
    k = _accumulate(rt_mid * (0.5 * (s1**2 - s0**2)))
    k_int = k[:-1] * dt + rt_mid * ((s1**3 - s0**3) / 6.0 - 0.5 * s0**2 * dt)
    dv = k_int @ rt_mid.transpose(0, 2, 1)
    dv += dv.transpose(0, 2, 1)
    v = _accumulate(dv)
    c = v + k @ (m[-1][None] - m).transpose(0, 2, 1)
    return v, c
