"""The fit of one suspend (Burk 2017 eq. 3–8): analytic cases, multi-axis, properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from reacq_cases import (
    DT,
    GROUP_A_LIKE,
    GROUP_D_LIKE,
    SRU_SIGMA,
    burk_only,
    measurement,
    profile,
    rms,
    simulate,
)

from gnc_replay.core import frames
from gnc_replay.core import reacq as rq


def test_pure_z_roll_reacquisition_error_is_eps_times_slew_angle() -> None:
    """Burk §IV: ε_z ≈ θ_reacq / θ_slew; a pure Z roll gives exactly θ = ε θ_slew ẑ."""
    eps = np.array([0.0, 0.0, 2.15e-4])  # the 2016 calibration's Z magnitude
    rates = profile([(3600.0, (0.0, 0.0, 3.9e-3))])
    truth = simulate(rates, eps=eps)
    slew = 3.9e-3 * 3600.0
    assert_allclose(truth.theta_reacq, [0.0, 0.0, eps[2] * slew], rtol=0, atol=1e-12)
    # Positive ε on a positive rotation gives positive θ (measured − true).
    assert truth.theta_reacq[2] > 0
    # The model's own forward prediction (Burk eq. 4–8) at the end is the same vector.
    hist = rq.SuspendHistory("z", truth.stamp_ns, truth.q_gyro)
    model = rq.build_model(hist, eps_ref=eps)
    z = np.concatenate((eps, np.zeros(rq.N_OWN)))
    assert_allclose(model.end_design() @ z, truth.theta_reacq, atol=1e-12)
    # Without the measured → true rescaling the model is off by ε² θ_slew.
    naive = rq.build_model(hist).end_design() @ z
    assert naive[2] - truth.theta_reacq[2] == pytest.approx(eps[2] ** 2 * slew, rel=1e-3)
    assert model.total_rotation == pytest.approx(slew * (1 + eps[2]), rel=1e-9)


def test_pure_z_roll_fit_recovers_eps_and_corrects_every_sample() -> None:
    eps = np.array([-3e-5, 2.6e-4, -2.8e-4])
    rates = profile([(3600.0, (0.0, 0.0, -3.9e-3))])
    truth = simulate(rates, eps=eps)
    # Tiny drift prior and tiny noise: the Z error must all be scale factor.
    cfg = burk_only(drift_sigma=np.full(3, 1e-12), angle_random_walk=1e-12)
    meas = rq.ReacqMeasurement(int(truth.stamp_ns[-1]), truth.theta_reacq, np.eye(3) * 1e-16)
    fit, cor = rq.reconstruct(rq.SuspendHistory("z", truth.stamp_ns, truth.q_gyro), meas, cfg)
    assert fit.method is rq.Method.SCALE_FACTOR_DRIFT
    slew = -3.9e-3 * 3600.0
    # Exact up to the measured → true rescaling by the prior (1 + ε_ref): relative
    # error ε_ref − ε = 2e-5 (see build_model).
    assert fit.scale_factors[2] == pytest.approx(truth.theta_reacq[2] / slew, rel=3e-5)
    assert fit.scale_factors[2] == pytest.approx(eps[2], rel=3e-5)
    # X, Y scale factors are unobservable in a Z roll: they stay at the prior.
    assert_allclose(fit.scale_factors[:2], cfg.scale_factor_mean[:2], rtol=1e-6)
    assert fit.fit_residual < 1e-8
    # Correction grows linearly with roll angle; corrected history equals truth.
    err = frames.attitude_error(truth.q_true, cor.attitude)
    assert np.max(np.linalg.norm(err, axis=1)) < 1e-8
    assert_allclose(
        cor.correction[:, 2], eps[2] * np.arange(len(truth.stamp_ns)) * DT * -3.9e-3, atol=1e-9
    )
    assert_allclose(cor.correction[0], 0.0, atol=0)
    assert_allclose(cor.attitude[0], frames.normalize(truth.q_gyro[0]), atol=1e-15)


def test_quiescent_suspend_is_interpolated_linearly_in_time() -> None:
    """Burk Group C: no slew, drift 4.7e-8–6.9e-8 rad/s; linear in time, method says so."""
    drift = np.array([3.0e-8, -4.0e-8, 2.0e-8])  # |w| = 5.4e-8 rad/s
    duration = 3 * 3600.0 + 4 * 60 + 32
    rates = np.zeros((round(duration / DT), 3))
    truth = simulate(rates, eps=np.zeros(3), drift=drift)
    magnitude = np.linalg.norm(truth.theta_reacq)
    assert magnitude == pytest.approx(np.linalg.norm(drift) * duration, rel=1e-6)
    assert 0.5e-3 < magnitude < 0.85e-3  # Table 1 Group C range
    cfg = rq.ReacqConfig()
    cov = np.diag(SRU_SIGMA**2)
    meas = rq.ReacqMeasurement(int(truth.stamp_ns[-1]), truth.theta_reacq, cov)
    fit, cor = rq.reconstruct(rq.SuspendHistory("q", truth.stamp_ns, truth.q_gyro), meas, cfg)
    assert fit.method is rq.Method.LINEAR_INTERPOLATION
    assert fit.total_rotation < cfg.quiescent_threshold
    assert fit.fit_residual == 0.0
    err = frames.attitude_error(truth.q_true, cor.attitude)
    assert np.max(np.linalg.norm(err, axis=1)) < 1e-9
    frac = (truth.stamp_ns - truth.stamp_ns[0]) / (truth.stamp_ns[-1] - truth.stamp_ns[0])
    assert_allclose(cor.correction, frac[:, None] * truth.theta_reacq[None, :], atol=1e-9)
    # Band: the start error's σ at the start, the measurement's σ at the end, and in
    # between both bridges (ARW; rate walk about its chord, closed form for R constant:
    # τ³/3 − (τ/T)·2(τ²T/2 − τ³/6) + (τ/T)² T³/3), (1 − τ/T)² σ_start² and (τ/T)² C.
    assert_allclose(cor.sigma[0], cfg.start_attitude_sigma, rtol=1e-9)
    assert_allclose(cor.sigma[-1], SRU_SIGMA, rtol=1e-6)
    mid = len(frac) // 3
    f = frac[mid]
    tau = f * duration
    bridge = cfg.angle_random_walk**2 * duration * f * (1 - f)
    walk = cfg.rate_random_walk**2 * (
        tau**3 / 3 - 2 * f * (tau**2 * duration / 2 - tau**3 / 6) + f**2 * duration**3 / 3
    )
    start = ((1 - f) * cfg.start_attitude_sigma) ** 2
    expect = np.sqrt(bridge + walk + start + (f * SRU_SIGMA) ** 2)
    assert_allclose(cor.sigma[mid], expect, rtol=1e-3)
    assert walk > 0.01 * bridge  # the rate walk's share is not negligible here
    # The drift that absorbs everything is the reported J2000 rate.
    assert_allclose(fit.drift_rate_j2000, drift, rtol=1e-5)


def test_slewing_suspend_can_be_forced_to_linear_and_rotation_threshold_is_configurable() -> None:
    rates = profile([(600.0, (0.0, 1e-4, 0.0))])  # 0.06 rad
    truth = simulate(rates, eps=np.array([0, 2.6e-4, 0]))
    meas = measurement(truth, SRU_SIGMA)
    hist = rq.SuspendHistory("s", truth.stamp_ns, truth.q_gyro)
    assert rq.reconstruct(hist, meas, rq.ReacqConfig())[0].method is rq.Method.SCALE_FACTOR_DRIFT
    loose = rq.ReacqConfig(quiescent_threshold=0.1)
    assert rq.reconstruct(hist, meas, loose)[0].method is rq.Method.LINEAR_INTERPOLATION


@pytest.mark.parametrize(
    ("rev", "eps", "drift", "limit"),
    [
        # Burk Table 5's fits as truth. 279's scale factors are the prior's typical values
        # but its drift is 2σ; one reacquisition still leaves ~8 % of the error.
        ("279", [-3.0e-5, 2.6e-4, -3.0e-4], [1.0e-7, -1.0e-8, 0.0], 0.12),
        # 283's X scale factor (−0.0356 %) is 1.6σ from the prior mean; one 3-vector
        # cannot separate it from the drift, so only part of the error is removed.
        ("283", [-3.56e-4, 2.6e-4, -3.0e-4], [0.0, 1.2e-8, 0.0], 0.40),
    ],
)
def test_multi_axis_suspend_correction_beats_uncorrected(
    rev: str, eps: list[float], drift: list[float], limit: float
) -> None:
    """Group D-like slews; truth adds ARW and misalignment that the fit does not model."""
    mis = np.zeros((3, 3))
    mis[0, 1], mis[1, 2], mis[2, 0] = 5e-6, -4e-6, 3e-6
    truth = simulate(
        profile(GROUP_D_LIKE),
        eps=np.array(eps),
        drift=np.array(drift),
        arw=2.4e-7,
        misalignment=mis,
    )
    meas = measurement(truth, SRU_SIGMA)
    cfg = rq.ReacqConfig()
    fit, cor = rq.reconstruct(rq.SuspendHistory(rev, truth.stamp_ns, truth.q_gyro), meas, cfg)
    before = frames.attitude_error(truth.q_true, truth.q_gyro)
    after = frames.attitude_error(truth.q_true, cor.attitude)
    assert rms(before) > 0.3e-3
    assert rms(after) < limit * rms(before)
    assert fit.fit_residual < 3 * np.linalg.norm(SRU_SIGMA)
    # Even when the split is wrong the band says so: the error stays inside 4σ.
    assert np.all(np.abs(after[1:]) < 4 * cor.sigma[1:])
    # Posterior is tighter than the prior, most of all where the slews look.
    prior_var = np.r_[cfg.scale_factor_sigma, cfg.drift_sigma] ** 2
    assert np.all(np.diag(fit.covariance) <= prior_var * (1 + 1e-9))
    assert np.diag(fit.covariance)[0] < 0.7 * prior_var[0]


def test_misalignment_option_extends_the_state() -> None:
    cfg = rq.ReacqConfig(misalignment_sigma=2e-5)
    assert cfg.n_gyro == 9
    mis = np.zeros((3, 3))
    mis[1, 0] = 3e-5
    truth = simulate(
        profile(GROUP_A_LIKE), eps=np.array([-7.6e-5, 2.6e-4, -2.9e-4]), misalignment=mis
    )
    meas = measurement(truth, SRU_SIGMA)
    fit, _cor = rq.reconstruct(rq.SuspendHistory("m", truth.stamp_ns, truth.q_gyro), meas, cfg)
    assert fit.state.shape == (9 + rq.N_OWN,)
    assert fit.covariance.shape == (6, 6)
    assert fit.misalignments.shape == (6,)
    # The model's forward prediction with the true misalignment matches the truth.
    model = rq.build_model(
        rq.SuspendHistory("m", truth.stamp_ns, truth.q_gyro), 9, [-7.6e-5, 2.6e-4, -2.9e-4]
    )
    z = np.zeros(9 + rq.N_OWN)
    z[:3] = [-7.6e-5, 2.6e-4, -2.9e-4]
    z[3 + rq.MISALIGNMENT_AXES.index((1, 0))] = 3e-5
    # Per-sample accumulation and the grid's sensitivities agree on the parameter order.
    p9 = np.arange(1.0, 10.0) * 1e-5
    assert_allclose(model.accumulated(p9, np.zeros(3))[-1], model.sensitivity[-1] @ p9, rtol=1e-12)
    with_mis = np.linalg.norm(model.end_design() @ z - truth.theta_reacq)
    z[3:9] = 0.0
    without = np.linalg.norm(model.end_design() @ z - truth.theta_reacq)
    assert with_mis < 1e-6  # second-order terms of a 2.7 mrad error
    assert with_mis < 0.02 * without, (with_mis, without)


@settings(max_examples=25, deadline=None)
@given(
    eps=st.tuples(*[st.floats(-5e-4, 5e-4)] * 3),
    drift=st.tuples(*[st.floats(-1e-7, 1e-7)] * 3),
    rate=st.tuples(*[st.floats(-5e-3, 5e-3)] * 3),
    minutes=st.integers(2, 30),
    fix_sigma=st.floats(1e-7, 1e-3),
    arw=st.floats(0.0, 1e-6),
    seed=st.integers(0, 1000),
)
def test_posterior_is_psd_and_band_is_sane(
    eps: tuple[float, float, float],
    drift: tuple[float, float, float],
    rate: tuple[float, float, float],
    minutes: int,
    fix_sigma: float,
    arw: float,
    seed: int,
) -> None:
    rates = profile([(minutes * 30.0, rate), (minutes * 30.0, (rate[2], -rate[0], rate[1]))])
    truth = simulate(rates, eps=np.array(eps), drift=np.array(drift), arw=arw, seed=seed)
    cfg = rq.ReacqConfig(angle_random_walk=arw)
    meas = measurement(truth, np.full(3, fix_sigma), seed=seed)
    fit, cor = rq.reconstruct(rq.SuspendHistory("h", truth.stamp_ns, truth.q_gyro), meas, cfg)
    for cov in (fit.state_covariance, fit.covariance):
        assert_allclose(cov, cov.T, rtol=0, atol=1e-12 * np.max(np.abs(cov)))
        scale = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
        corr = cov / np.outer(scale, scale)
        assert np.min(np.linalg.eigvalsh(corr)) > -1e-9
    model = rq.build_model(
        rq.SuspendHistory("h", truth.stamp_ns, truth.q_gyro), 9, cfg.scale_factor_mean
    )
    _prior_mean, root = rq.fit.prior(cfg, model)
    prior_var = np.diag(root @ root.T)
    assert fit.method is rq.Method.LINEAR_INTERPOLATION or np.all(
        np.diag(fit.state_covariance) <= prior_var * (1 + 1e-9) + 1e-30
    )
    assert np.all(np.isfinite(cor.sigma)) and np.all(cor.sigma >= 0)
    assert_allclose(np.linalg.norm(cor.attitude, axis=1), 1.0, atol=1e-12)
    # At the start the correction is the estimated start error, nothing else.
    assert_allclose(
        cor.correction[0], model.matrix[0] @ fit.start_error_j2000, rtol=1e-9, atol=1e-18
    )
    # Never worse than the measurement at the end by more than the noise allows.
    end_err = np.linalg.norm(frames.attitude_error(truth.q_true[-1], cor.attitude[-1]))
    assert end_err < 6 * fix_sigma * np.sqrt(3) + 1e-9


@settings(max_examples=20, deadline=None)
@given(theta=st.tuples(*[st.floats(-1e-2, 1e-2)] * 3), sigma=st.floats(1e-7, 1e-3))
def test_fit_is_linear_in_the_measurement(theta: tuple[float, float, float], sigma: float) -> None:
    """The MAP mean is affine in θ_reacq, and the posterior covariance does not depend on it."""
    rates = profile([(600.0, (1e-3, -2e-3, 3e-3))])
    truth = simulate(rates, eps=np.zeros(3))
    model = rq.build_model(rq.SuspendHistory("l", truth.stamp_ns, truth.q_gyro))
    cfg = rq.ReacqConfig()
    cov = np.eye(3) * sigma**2
    end = int(truth.stamp_ns[-1])
    f0 = rq.fit_suspend(model, rq.ReacqMeasurement(end, np.zeros(3), cov), cfg)
    f1 = rq.fit_suspend(model, rq.ReacqMeasurement(end, np.array(theta), cov), cfg)
    f2 = rq.fit_suspend(model, rq.ReacqMeasurement(end, 2 * np.array(theta), cov), cfg)
    assert_allclose(f2.state - f1.state, f1.state - f0.state, rtol=1e-6, atol=1e-18)
    assert_allclose(f1.state_covariance, f0.state_covariance, rtol=1e-9, atol=1e-30)
