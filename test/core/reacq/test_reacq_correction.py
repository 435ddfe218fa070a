"""The corrected history's 1σ band: honest, and the same on the grid as at every sample."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose
from reacq_cases import GROUP_A_LIKE, SRU_SIGMA, measurement, profile, simulate

from gnc_replay.core import frames
from gnc_replay.core import reacq as rq


def test_band_is_honest_over_many_noise_realizations() -> None:
    """Truth drawn from the prior: ±1σ holds ~68 % per axis and the z-score variance ~1.

    Every error source of the model is drawn (scale factors, misalignments, drift, ARW,
    bias error, rate random walk, start error); the last three are inflated so that each
    carries weight in the band, which then is only right if its own algebra is.
    """
    cfg = rq.ReacqConfig(
        misalignment_sigma=2e-5,
        rate_random_walk=2e-10,
        bias_error_sigma=1e-8,
        start_attitude_sigma=np.array([30e-6, 10e-6, 10e-6]),
    )
    rng = np.random.default_rng(7)
    segments = [
        (300.0, (0.0, 0.0, 0.0)),
        (600.0, (1.5e-3, 0.0, 0.0)),
        (300.0, (0.0, -2.0e-3, 0.0)),
        (450.0, (0.0, 0.0, 1.8e-3)),
        (600.0, (-1.0e-3, 1.0e-3, 0.5e-3)),
        (600.0, (0.0, 0.0, 0.0)),
    ]
    rates = profile(segments)
    inside, zvar = [], []
    for trial in range(120):
        eps = cfg.scale_factor_mean + rng.normal(0, cfg.scale_factor_sigma)
        drift = rng.normal(0, cfg.drift_sigma)
        mis = np.zeros((3, 3))
        for i, j in rq.MISALIGNMENT_AXES:
            mis[i, j] = rng.normal(0, cfg.misalignment_sigma)
        truth = simulate(
            rates,
            eps=eps,
            drift=drift,
            arw=cfg.angle_random_walk,
            seed=trial,
            misalignment=mis,
            bias=rng.normal(0, cfg.bias_error_sigma, 3),
            rrw=cfg.rate_random_walk,
            start_error=rng.normal(0, cfg.start_attitude_sigma),
        )
        meas = measurement(truth, SRU_SIGMA, seed=1000 + trial)
        _, cor = rq.reconstruct(rq.SuspendHistory("e", truth.stamp_ns, truth.q_gyro), meas, cfg)
        err = frames.attitude_error(truth.q_true, cor.attitude)[1::50]
        sig = cor.sigma[1::50]
        inside.append(np.mean(np.abs(err) <= sig, axis=0))
        zvar.append(np.mean((err / sig) ** 2, axis=0))
    frac = np.mean(inside, axis=0)
    assert np.all((frac > 0.62) & (frac < 0.75)), frac
    assert np.all((np.mean(zvar, axis=0) > 0.8) & (np.mean(zvar, axis=0) < 1.2)), zvar


def test_band_on_the_one_second_grid_equals_every_sample() -> None:
    """The J2000 covariance and the rate-walk moments on the 1 s grid, interpolated, give
    the 8 Hz band and correction of a full per-sample evaluation (spin at 4.5 mrad/s)."""
    cfg = rq.ReacqConfig(rate_random_walk=1e-9)  # the rate walk weighs in the band
    truth = simulate(
        profile(GROUP_A_LIKE[:2]), eps=np.array([-7.6e-5, 2.6e-4, -2.9e-4]), arw=2.4e-7
    )
    hist = rq.SuspendHistory("g", truth.stamp_ns, truth.q_gyro)
    meas = measurement(truth, SRU_SIGMA)
    out = []
    for grid_s in (rq.GRID_S, 0.0):
        model = rq.build_model(hist, cfg.n_gyro, cfg.scale_factor_mean, grid_s=grid_s)
        out.append((model, rq.correct(model, rq.fit_suspend(model, meas, cfg), cfg)))
    (coarse, c_cor), (full, f_cor) = out
    assert coarse.grid.size < len(hist) // 7 and full.grid.size == len(hist)
    assert_allclose(coarse.walk_cov[-1], full.walk_cov[-1], rtol=1e-4)
    # Linear interpolation over 1 s of terms growing with the spin: < 1e-3 of the band.
    assert_allclose(c_cor.sigma, f_cor.sigma, rtol=1e-3, atol=1e-12)
    assert_allclose(c_cor.correction, f_cor.correction, rtol=0, atol=1e-10)
