"""The suspend model's rate-random-walk moments (closed form against brute force)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from reacq_cases import T0_NS, profile

from gnc_replay.core import frames
from gnc_replay.core import reacq as rq


@settings(max_examples=20, deadline=None)
@given(
    rate=st.tuples(*[st.floats(-3e-3, 3e-3)] * 3),
    turn=st.tuples(*[st.floats(-3e-3, 3e-3)] * 3),
    minutes=st.integers(5, 60),
)
def test_rate_walk_moments_match_a_brute_force_double_sum(
    rate: tuple[float, float, float], turn: tuple[float, float, float], minutes: int
) -> None:
    """V(τ) and C(τ) = Cov(X(τ), X(T)) of X = ∫ Rᵀ r ds (r Brownian) by O(N) cumulative
    sums equal the O(N²) double sum Σ_i Σ_j R_iᵀ R_j ∬ min(s₁, s₂) over each pair of
    intervals; V(τ) and the band term V − C V(T)⁻¹ Cᵀ are positive semi-definite."""
    seconds = minutes * 60.0
    rates = profile([(seconds / 2, rate), (seconds / 2, turn)])[::40]  # 5 s steps
    n = rates.shape[0]
    stamp = T0_NS + np.arange(n + 1, dtype=np.int64) * 5_000_000_000
    q = frames.integrate(frames.normalize([0.1, 0.4, -0.2, 0.9]), rates * 5.0)
    model = rq.build_model(rq.SuspendHistory("w", stamp, q))
    rt = (0.5 * (model.matrix[1:] + model.matrix[:-1])).transpose(0, 2, 1)
    s_mid = 0.5 * (model.tau[1:] + model.tau[:-1])
    ds = np.diff(model.tau)
    weight = np.minimum.outer(s_mid, s_mid) * np.outer(ds, ds)
    # Within one interval [a, a + Δ]: ∬ min(s₁, s₂) = a Δ² + Δ³/3 (not the midpoint's).
    weight[np.diag_indices(n)] = model.tau[:-1] * ds**2 + ds**3 / 3
    pair = np.einsum("iab,jcb->ijac", rt, rt) * weight[:, :, None, None]
    cum = np.cumsum(np.cumsum(pair, axis=0), axis=1)  # [a-1, b-1]: sums over i < a, j < b
    for k in (n // 3, n // 2, n):
        v_brute, c_brute = cum[k - 1, k - 1], cum[k - 1, n - 1]
        assert_allclose(model.walk_cov[k], v_brute, rtol=0, atol=1e-9 * np.max(np.abs(v_brute)))
        top = np.max(np.abs(c_brute))
        assert_allclose(model.walk_cross[k], c_brute, rtol=0, atol=1e-9 * top)
    v_end = model.walk_cov[-1]
    assert_allclose(model.walk_cross[-1], v_end, rtol=1e-12, atol=1e-30)
    gain = model.walk_gain()
    top = np.max(np.abs(v_end))
    for k in range(0, n + 1, max(1, n // 7)):
        v = model.walk_cov[k]
        cond = v - gain[k] @ model.walk_cross[k].T
        assert np.min(np.linalg.eigvalsh(0.5 * (v + v.T))) > -1e-9 * top
        assert np.min(np.linalg.eigvalsh(0.5 * (cond + cond.T))) > -1e-9 * top


def test_rate_walk_moments_closed_form_without_rotation() -> None:
    """R constant: M(τ) = τ Rᵀ, V(τ) = τ³/3 I and C(τ) = (τ² T/2 − τ³/6) I (integrated
    Brownian motion)."""
    n = 3600
    stamp = T0_NS + np.arange(n + 1, dtype=np.int64) * 1_000_000_000
    q = np.tile(frames.normalize([0.3, -0.1, 0.2, 0.9]), (n + 1, 1))
    model = rq.build_model(rq.SuspendHistory("still", stamp, q))
    tau, t_end = model.tau, model.duration
    r0 = model.matrix[0]
    eye = np.eye(3)
    for k in (1, 600, 1800, n):
        t = tau[k]
        assert_allclose(model.walk_cov[k], t**3 / 3 * eye, rtol=1e-9, atol=1e-12 * t**3)
        expect = (t**2 * t_end / 2 - t**3 / 6) * eye
        assert_allclose(model.walk_cross[k], expect, rtol=1e-9, atol=1e-12 * t_end**3)
        assert_allclose(r0 @ model.bias_sensitivity[k], t * eye, rtol=1e-12, atol=1e-9)
