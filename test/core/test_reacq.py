"""Back-correction of SID-suspend attitude from the reacquisition error (Burk 2017 eq. 3–8)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gnc_replay.core import frames
from gnc_replay.core import reacq as rq
from gnc_replay.errors import InputError

DT = 0.125  # s, AACS control interval (8 Hz)
T0_NS = 1_500_000_000 * 10**9  # 2017-07-14, UTC POSIX ns


@dataclass(frozen=True)
class Truth:
    """A synthetic suspend: true and gyro-only attitude, and the true reacquisition error."""

    stamp_ns: np.ndarray
    q_true: np.ndarray
    q_gyro: np.ndarray
    theta_reacq: np.ndarray


def simulate(
    rates: np.ndarray,
    *,
    eps: np.ndarray,
    drift: np.ndarray | None = None,
    arw: float = 0.0,
    misalignment: np.ndarray | None = None,
    q0: np.ndarray | None = None,
    seed: int = 0,
    bias: np.ndarray | None = None,
    rrw: float = 0.0,
    start_error: np.ndarray | None = None,
) -> Truth:
    """Integrate true rates, and a gyro with Burk eq. 2's errors, exactly (frames.integrate).

    Args:
        rates: (N-1, 3) true body rates per 8 Hz interval, rad/s.
        eps: scale-factor errors (measured = (1 + eps) true).
        drift: inertially fixed drift rate, J2000 rad/s (Burk eq. 7).
        arw: angle random walk, rad/√s.
        misalignment: (3, 3) off-diagonal misalignment matrix (Burk eq. 2).
        q0: initial attitude.
        seed: noise seed.
        bias: body rate-bias error left by the estimate (rad/s), constant.
        rrw: rate random walk of that bias after the start, rad/s^1.5.
        start_error: body rad, the gyro-only history's error at the start
            (``q_true = q(e) ⊗ q_gyro`` there).
    """
    rng = np.random.default_rng(seed)
    n = rates.shape[0] + 1
    stamp = T0_NS + np.arange(n, dtype=np.int64) * 125_000_000
    q0 = frames.normalize([0.2, -0.3, 0.1, 0.9]) if q0 is None else q0
    dphi = rates * DT
    q_true = frames.integrate(q0, dphi)
    meas = dphi * (1.0 + eps)
    if misalignment is not None:
        meas = meas + dphi @ misalignment.T
    if drift is not None:
        r_mid = frames.to_matrix(frames.slerp(q_true[:-1], q_true[1:], 0.5))
        meas = meas + np.einsum("nij,j->ni", r_mid, drift) * DT
    if arw > 0:
        meas = meas + rng.normal(0.0, arw * np.sqrt(DT), meas.shape)
    rate_error = np.zeros(meas.shape)
    if bias is not None:
        rate_error += np.asarray(bias, dtype=float)
    if rrw > 0:
        rate_error += np.cumsum(rng.normal(0.0, rrw * np.sqrt(DT), meas.shape), axis=0)
    meas = meas + rate_error * DT
    g0 = q0 if start_error is None else frames.multiply(frames.from_rotvec(-start_error), q0)
    q_gyro = frames.integrate(g0, meas)
    theta = frames.attitude_error(q_true[-1], q_gyro[-1])
    return Truth(stamp, q_true, q_gyro, theta)


def profile(segments: list[tuple[float, tuple[float, float, float]]]) -> np.ndarray:
    """Piecewise-constant body-rate profile: (duration s, rate rad/s) segments at 8 Hz."""
    parts = [np.tile(np.asarray(w, dtype=float), (round(d / DT), 1)) for d, w in segments]
    return np.vstack(parts)


def rms(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


def measurement(truth: Truth, sigma: np.ndarray, seed: int = 1) -> rq.ReacqMeasurement:
    rng = np.random.default_rng(seed)
    cov = np.diag(np.asarray(sigma, dtype=float) ** 2)
    theta = truth.theta_reacq + rng.normal(0.0, sigma)
    return rq.ReacqMeasurement(int(truth.stamp_ns[-1]), theta, cov)


SRU_SIGMA = np.array([54e-6, 18e-6, 18e-6])  # roll about +X boresight 3x cross-boresight


def burk_only(**kw: object) -> rq.ReacqConfig:
    """Burk's model alone: scale factors, drift, ARW; none of the terms beyond it."""
    base: dict[str, object] = {
        "misalignment_sigma": 0.0,
        "rate_random_walk": 0.0,
        "bias_error_sigma": 0.0,
        "start_attitude_sigma": np.zeros(3),
    }
    base.update(kw)
    return rq.ReacqConfig(**base)  # type: ignore[arg-type]


# ----------------------------------------------------------------- analytic cases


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


# ------------------------------------------------------- synthetic multi-axis cases

GROUP_D_LIKE = [  # three-axis slews, ~2 h, ~5 rad in all (Burk Group D, Rev 283-like)
    (900.0, (0.0, 0.0, 0.0)),
    (1200.0, (1.5e-3, 0.0, 0.0)),
    (600.0, (0.0, -2.0e-3, 0.0)),
    (900.0, (0.0, 0.0, 1.8e-3)),
    (1200.0, (-1.0e-3, 1.0e-3, 0.5e-3)),
    (1800.0, (0.0, 0.0, 0.0)),
]
GROUP_A_LIKE = [  # Z turn then multi-revolution X spin at 4.5 mrad/s (Rev 272-like)
    (600.0, (0.0, 0.0, 2.0e-3)),
    (7800.0, (4.5e-3, 0.0, 0.0)),
    (800.0, (0.0, 0.0, 0.0)),
]
GROUP_B_LIKE = [(17_880.0, (0.0, 0.0, -3.9e-3))]  # 5 h roll about Z (Rev 273-like)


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


def test_joint_fit_recovers_shared_scale_factors_and_beats_single_fits() -> None:
    """Rev 283's X scale factor shared by an A-, B-, D-like and a Y-spin suspend.

    Alone, the D-like suspend cannot tell ε_x from drift (see the test above); the X spin
    of the A-like one pins ε_x, and the joint fit hands that to the D-like suspend.
    """
    eps = np.array([-3.56e-4, 2.6e-4, -2.9e-4])
    cfg = rq.ReacqConfig()
    drifts = [
        np.array([-6e-8, 0, -4e-8]),
        np.array([8.5e-9, 6.6e-8, -5e-9]),
        np.array([0, 1.2e-8, 0]),
        np.array([2e-8, 8e-8, 1e-8]),
    ]
    profiles = [
        GROUP_A_LIKE,
        GROUP_B_LIKE,
        GROUP_D_LIKE,
        [(4000.0, (0.0, 3.0e-3, 0.0)), (1000.0, (0.0, 0.0, 0.0))],
    ]
    q0s = [None, frames.normalize([0.5, 0.1, -0.2, 0.8]), frames.normalize([0, 0.7, 0, 0.7]), None]
    truths = [
        simulate(profile(p), eps=eps, drift=d, arw=2.4e-7, q0=q, seed=i)
        for i, (p, d, q) in enumerate(zip(profiles, drifts, q0s, strict=True))
    ]
    models = [
        rq.build_model(rq.SuspendHistory(f"s{i}", t.stamp_ns, t.q_gyro))
        for i, t in enumerate(truths)
    ]
    meas = [measurement(t, SRU_SIGMA, seed=10 + i) for i, t in enumerate(truths)]
    joint = rq.fit_joint(models, meas, cfg)
    single = [rq.fit_suspend(m, r, cfg) for m, r in zip(models, meas, strict=True)]
    assert all(f.method is rq.Method.JOINT for f in joint)
    # One set of scale factors, recovered within the posterior's own 3σ; that σ is set by
    # the drift a single roll cannot tell from a scale factor (σ_w T / θ_slew ≈ 1e-5).
    for f in joint:
        assert_allclose(f.scale_factors, joint[0].scale_factors, atol=0)
    sig = np.sqrt(np.diag(joint[0].covariance))[:3]
    assert np.all(np.abs(joint[0].scale_factors - eps) < 3 * sig), (joint[0].scale_factors, sig)
    assert np.all(sig < 0.5 * cfg.scale_factor_sigma), sig
    assert abs(joint[0].scale_factors[0] - eps[0]) < 0.1 * cfg.scale_factor_sigma[0]
    # Sharing information: tighter posterior than any single fit, and better attitude.
    for f_j, f_s in zip(joint, single, strict=True):
        assert np.all(np.diag(f_j.covariance)[:3] <= np.diag(f_s.covariance)[:3] * (1 + 1e-9))
    err_joint, err_single = [], []
    for m, t, f_j, f_s in zip(models, truths, joint, single, strict=True):
        err_joint.append(rms(frames.attitude_error(t.q_true, rq.correct(m, f_j, cfg).attitude)))
        err_single.append(rms(frames.attitude_error(t.q_true, rq.correct(m, f_s, cfg).attitude)))
    # Never (materially) worse anywhere, and far better for the D-like suspend.
    assert np.all(np.array(err_joint) < 1.05 * np.array(err_single)), (err_joint, err_single)
    assert err_joint[2] < 0.5 * err_single[2], (err_joint, err_single)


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


# ------------------------------------------------------------- unended, reports


def test_suspend_that_never_ended_is_flushed_with_prior_and_said_so() -> None:
    rates = profile([(1800.0, (0.0, 0.0, 3.9e-3))])
    truth = simulate(rates, eps=np.array([0, 0, -3e-4]))
    hist = rq.SuspendHistory("cut", truth.stamp_ns, truth.q_gyro, ended=False)
    cfg = rq.ReacqConfig()
    fit, cor = rq.reconstruct(hist, None, cfg)
    assert not fit.suspend_ended
    assert fit.reacq is None
    assert_allclose(fit.scale_factors, cfg.scale_factor_mean)
    assert np.isnan(fit.fit_residual) and np.isnan(fit.reacq_magnitude)
    # No end constraint: the band grows monotonically (random walk + prior), never shrinks.
    mag = np.linalg.norm(cor.sigma, axis=1)
    assert np.all(np.diff(mag) >= -1e-15)
    assert mag[-1] > 3 * cfg.angle_random_walk * np.sqrt(1800.0)
    report = rq.summarize(fit, cor, cfg).to_dict()
    assert report["suspend_ended"] is False
    assert report["fit_residual"] is None
    assert report["reacq_error_body"] == [None, None, None]


def test_report_has_burk_table_quantities_and_magnetometer_nt() -> None:
    rates = profile(GROUP_A_LIKE)
    truth = simulate(
        rates,
        eps=np.array([-6.5e-5, 2.6e-4, -3e-4]),
        drift=np.array([2e-8, 8e-8, 1e-8]),
        arw=2.4e-7,
    )
    meas = measurement(truth, SRU_SIGMA)
    cfg = rq.ReacqConfig()
    fit, cor = rq.reconstruct(rq.SuspendHistory("rev285", truth.stamp_ns, truth.q_gyro), meas, cfg)
    rep = rq.summarize(fit, cor, cfg)
    assert rep.reacq_magnitude == pytest.approx(np.linalg.norm(meas.theta))
    assert rep.fit_residual == pytest.approx(np.linalg.norm(fit.accum_error_end_body - meas.theta))
    assert rep.random_walk_contribution == pytest.approx(
        np.linalg.norm(fit.accum_error_end_no_drift_body) - np.linalg.norm(fit.accum_error_end_body)
    )
    # Burk eq. 8 with and without drift, by hand from the state.
    model = rq.build_model(
        rq.SuspendHistory("rev285", truth.stamp_ns, truth.q_gyro), cfg.n_gyro, cfg.scale_factor_mean
    )
    r_end = model.matrix[-1]
    no_drift = r_end @ model.sensitivity[-1] @ fit.state[: cfg.n_gyro]
    assert_allclose(fit.accum_error_end_no_drift_body, no_drift, atol=1e-15)
    assert_allclose(
        fit.accum_error_end_body,
        no_drift + r_end @ fit.drift_rate_j2000 * model.duration,
        atol=1e-15,
    )
    # §II: 0.5 mrad at 20,000 nT ≈ 10 nT.
    assert rq.magnetometer_equivalent_nt(0.5e-3) == pytest.approx(10.0)
    assert rep.mag_corrected_1sigma_nt == pytest.approx(20_000 * rep.max_sigma)
    assert rep.mag_uncorrected_nt > 10 * rep.mag_corrected_1sigma_nt
    d = rep.to_dict()
    assert d["method"] == "scale_factor_drift"
    assert len(d["covariance"]) == 6 and len(d["covariance"][0]) == 6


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


def test_bad_inputs_are_rejected() -> None:
    t = T0_NS + np.array([0, 2, 1], dtype=np.int64)
    with pytest.raises(InputError):
        rq.SuspendHistory("bad", t, np.tile([0, 0, 0, 1.0], (3, 1)))
    with pytest.raises(InputError):
        rq.SuspendHistory("short", t[:1], np.array([[0, 0, 0, 1.0]]))
    hist = rq.SuspendHistory("ok", T0_NS + np.arange(5) * 10**9, np.tile([0, 0, 0, 1.0], (5, 1)))
    far = rq.ReacqMeasurement(T0_NS + 60 * 10**9, np.zeros(3), np.eye(3) * 1e-10)
    with pytest.raises(InputError):
        rq.reconstruct(hist, far, rq.ReacqConfig())
    with pytest.raises(InputError):
        rq.ReacqMeasurement(T0_NS, np.zeros(3), -np.eye(3))


# --------------------------------------------------- θ_reacq from several fixes


def _post_reacq(
    seed: int, n_fix: int, rate: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Truth after reacquisition: a slow slew, fixes every 2 s, IRU at 8 Hz."""
    rng = np.random.default_rng(seed)
    n = int(320 / DT)
    stamp = T0_NS + np.arange(n + 1, dtype=np.int64) * 125_000_000
    q_true = frames.integrate(
        frames.normalize([0.3, 0.1, -0.4, 0.8]), np.tile(np.array(rate) * DT, (n, 1))
    )
    arw = 2.4e-7
    dphi = np.tile(np.array(rate) * DT, (n, 1)) + rng.normal(0, arw * np.sqrt(DT), (n, 3))
    theta_true = np.array([0.8e-3, -1.1e-3, 0.3e-3])
    q_gyro_ref = frames.multiply(frames.conjugate(frames.from_rotvec(theta_true)), q_true[0])
    idx = np.arange(0, 16 * n_fix, 16)
    noise = rng.normal(0, SRU_SIGMA, (idx.size, 3))
    fixes = frames.multiply(frames.from_rotvec(noise), q_true[idx])
    iru_delta = np.vstack((np.zeros(3), dphi))
    return stamp, q_gyro_ref, stamp[idx], fixes, iru_delta, theta_true


def test_single_fix_estimate_is_the_attitude_error() -> None:
    stamp, q_ref, t_fix, fixes, dphi, _ = _post_reacq(0, 1, (0, 0, 0))
    m = rq.estimate_reacquisition(
        int(stamp[0]),
        q_ref,
        t_fix,
        fixes,
        np.tile(SRU_SIGMA, (1, 1)),
        stamp,
        dphi,
        rq.ReacqConfig(),
    )
    assert m.n_fixes == 1
    assert_allclose(m.theta, frames.attitude_error(fixes[0], q_ref), atol=1e-15)
    assert_allclose(np.sqrt(np.diag(m.covariance)), SRU_SIGMA, rtol=1e-12)


def test_several_minutes_of_fixes_beat_one_fix_and_covariance_is_honest() -> None:
    cfg = rq.ReacqConfig(reacq_window=300.0)
    err_one, err_many, nees = [], [], []
    for seed in range(60):
        stamp, q_ref, t_fix, fixes, dphi, theta = _post_reacq(seed, 150, (0.0, 2e-4, 1e-4))
        one = rq.estimate_reacquisition(
            int(stamp[0]), q_ref, t_fix[:1], fixes[:1], np.tile(SRU_SIGMA, (1, 1)), stamp, dphi, cfg
        )
        many = rq.estimate_reacquisition(
            int(stamp[0]),
            q_ref,
            t_fix,
            fixes,
            np.tile(SRU_SIGMA, (t_fix.size, 1)),
            stamp,
            dphi,
            cfg,
        )
        assert many.n_fixes == 150
        err_one.append(one.theta - theta)
        err_many.append(many.theta - theta)
        e = many.theta - theta
        nees.append(e @ np.linalg.solve(many.covariance, e))
    e1 = np.sqrt(np.mean(np.square(err_one), axis=0))
    em = np.sqrt(np.mean(np.square(err_many), axis=0))
    assert np.all(em < 0.4 * e1), (e1, em)
    # NEES of a 3-vector averages 3; 60 trials: 95 % band of the mean ≈ [2.4, 3.7].
    assert 2.0 < float(np.mean(nees)) < 4.2


# ------------------------------------------------------------------- properties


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


def test_core_defaults_are_the_config_file_values() -> None:
    """config/reacquisition.yaml and ReacqConfig's defaults say the same thing."""
    from pathlib import Path

    import yaml

    path = Path(__file__).resolve().parents[2] / "config" / "reacquisition.yaml"
    params = yaml.safe_load(path.read_text())["reacquisition"]["ros__parameters"]
    from_file = rq.ReacqConfig.from_mapping(params)
    default = rq.ReacqConfig()
    for name in default.__dataclass_fields__:
        assert_allclose(getattr(from_file, name), getattr(default, name), rtol=1e-12, err_msg=name)


# ------------------------------------------------------------------- pipeline


def _stream(
    seed: int = 3, cut_before_end: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int]:
    """Onboard-like telemetry: 10 min star-aided, a 1 h X-spin suspend, 6 min after.

    The onboard history comes every 2 s (as /aacs/attitude), the IRU at 8 Hz, fixes at
    1 Hz. Before and after the suspend the onboard attitude is the truth (star-aided).
    """
    rng = np.random.default_rng(seed)
    pre, sus, post = 600.0, 3600.0, 360.0
    segments = [
        (pre, (0.0, 0.0, 0.0)),
        (sus * 0.1, (0.0, 0.0, 2e-3)),
        (sus * 0.9, (4.5e-3, 0.0, 0.0)),
        (post, (0.0, 0.0, 0.0)),
    ]
    rates = profile(segments)
    n = rates.shape[0]
    eps = np.array([-7.6e-5, 2.6e-4, -2.9e-4])
    dphi_true = rates * DT
    q_true = frames.integrate(frames.normalize([0.2, -0.3, 0.1, 0.9]), dphi_true)
    drift = np.array([-6e-8, 0.0, -4e-8])
    meas = dphi_true * (1 + eps) + rng.normal(0, 2.4e-7 * np.sqrt(DT), (n, 3))
    meas += frames.rotate_to_body(q_true[:-1], drift) * DT
    stamp = T0_NS + np.arange(n + 1, dtype=np.int64) * 125_000_000
    k0, k1 = round(pre / DT), round((pre + sus) / DT)
    q_gyro = q_true.copy()
    q_gyro[k0:] = frames.integrate(q_true[k0], meas[k0:])  # gyro-only from the start
    return stamp, q_true, q_gyro, meas, k0, k1


def test_pipeline_corrects_a_streamed_suspend_like_the_node_will() -> None:
    stamp, q_true, q_gyro, meas, k0, k1 = _stream()
    cfg = rq.ReacqConfig()
    pipe = rq.ReacqPipeline(cfg)
    rng = np.random.default_rng(5)
    products = []
    for k in range(stamp.size):
        if k % 8 == 0 and k > 0:  # an IRU packet of 8 samples per second
            pipe.add_iru(stamp[k - 7 : k + 1], meas[k - 8 : k])
            gyro = k0 <= k <= k1
            q_fix = frames.multiply(frames.from_rotvec(rng.normal(0, SRU_SIGMA)), q_true[k])
            pipe.add_fix(int(stamp[k]), not (k0 < k < k1), q_fix, SRU_SIGMA)
            if k == k1:
                pipe.add_event("rev272", int(stamp[k0]), int(stamp[k1]), q_fix)
        if k % 16 == 0:  # /aacs/attitude every 2 s: gyro-only inside, truth outside
            gyro = k0 <= k <= k1
            pipe.add_history(int(stamp[k]), q_gyro[k] if gyro else q_true[k], gyro)
        if k % 80 == 0:
            products += pipe.advance()
    products += pipe.flush()
    assert len(products) == 1
    prod = products[0]
    assert prod.fit.suspend_id == "rev272" and prod.fit.suspend_ended
    # θ_reacq from 5 minutes of fixes, close to the truth at the end.
    truth_theta = frames.attitude_error(q_true[k1], q_gyro[k1])
    assert prod.fit.reacq is not None and prod.fit.reacq.n_fixes > 250
    assert np.all(
        np.abs(prod.fit.reacq.theta - truth_theta) < 3 * np.sqrt(np.diag(prod.fit.reacq.covariance))
    )
    # The corrected 2 s history against truth: far better than the uncorrected one.
    cor = prod.corrected
    idx = ((cor.stamp_ns - stamp[0]) // 125_000_000).astype(int)
    before = frames.attitude_error(q_true[idx], q_gyro[idx])
    after = frames.attitude_error(q_true[idx], cor.attitude)
    assert rms(after) < 0.05 * rms(before), (rms(after), rms(before))
    assert prod.report.reacq_n_fixes == prod.fit.reacq.n_fixes


def test_pipeline_flushes_an_unended_suspend() -> None:
    stamp, q_true, q_gyro, _meas, k0, k1 = _stream()
    pipe = rq.ReacqPipeline(rq.ReacqConfig())
    stop = k0 + (k1 - k0) // 2
    for k in range(0, stop, 16):
        pipe.add_history(int(stamp[k]), q_gyro[k] if k >= k0 else q_true[k], k >= k0)
    assert pipe.advance() == []
    out = pipe.flush()
    assert len(out) == 1
    assert not out[0].fit.suspend_ended
    assert out[0].report.to_dict()["suspend_ended"] is False
    assert out[0].corrected.stamp_ns[0] <= stamp[k0]
    assert out[0].corrected.stamp_ns[-1] == stamp[stop - 1 - (stop - 1) % 16]


def test_gyro_rotation_handles_partial_intervals() -> None:
    """Constant rate: the rotation between arbitrary instants is rate × elapsed, exactly."""
    w = np.array([1e-3, -2e-3, 4.5e-3])
    t = T0_NS + np.arange(0, 81, dtype=np.int64) * 125_000_000
    d = rq.gyro_rotation(
        t, np.tile(w * DT, (t.size, 1)), int(t[3] + 40_000_000), np.array([t[50] + 10_000_000])
    )
    elapsed = (t[50] + 10_000_000 - t[3] - 40_000_000) / 1e9
    assert_allclose(d[0], frames.from_rotvec(-w * elapsed), atol=1e-15)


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


@settings(max_examples=50, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    packet=st.integers(1, 9),
)
def test_iru_packets_keep_what_sample_by_sample_keeps(seed: int, packet: int) -> None:
    """add_iru on whole packets (its vectorized in-order path) keeps and drops the same
    samples as one call per sample: out-of-order stamps skipped, damaged rows counted."""
    rng = np.random.default_rng(seed)
    n = 40
    t = 10**18 + np.cumsum(rng.integers(1, 3, n)) * 125_000_000
    t[rng.random(n) < 0.1] -= 10**9  # some stamps run backwards
    d = rng.normal(0, 1e-4, (n, 3))
    d[rng.random(n) < 0.1, int(rng.integers(0, 3))] = rng.choice([np.nan, np.inf, 5.0])
    whole, single = rq.ReacqPipeline(rq.ReacqConfig()), rq.ReacqPipeline(rq.ReacqConfig())
    for a in range(0, n, packet):
        whole.add_iru(t[a : a + packet], d[a : a + packet])
    for k in range(n):
        single.add_iru(t[k : k + 1], d[k : k + 1])
    assert whole._deltas.t.tolist() == single._deltas.t.tolist()
    assert_allclose(whole._deltas.col(0), single._deltas.col(0))
    assert whole.dropped_iru == single.dropped_iru


def test_propagation_bias_skips_holes_in_the_iru_stream() -> None:
    """The history removed b from the IRU delta angles; b comes back whole, also when a
    stretch of IRU samples is missing (a node that was down): those intervals are left
    out instead of being read as bias."""
    dt_ns = 125_000_000
    n = 8 * 3600
    it = 10**18 + dt_ns * np.arange(1, n + 1)
    rate = np.array([1e-3, -2e-3, 3.9e-3])
    bias = np.array([2e-7, -1e-7, 5e-8])
    dphi = np.tile(rate * 0.125, (n, 1))
    q_hist_all = frames.integrate(frames.identity(), dphi - bias * 0.125)
    every = 16  # a history sample every 2 s
    t_hist = np.concatenate(([it[0] - dt_ns], it))[::every]
    q_hist = q_hist_all[::every]
    assert_allclose(rq.propagation_bias(t_hist, q_hist, it, dphi), bias, rtol=0, atol=1e-12)
    hole = slice(n // 3, n // 3 + 8 * 60)  # one minute of IRU samples lost
    keep = np.ones(n, dtype=bool)
    keep[hole] = False
    got = rq.propagation_bias(t_hist, q_hist, it[keep], dphi[keep])
    assert_allclose(got, bias, rtol=0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    steps=st.lists(
        st.tuples(st.sampled_from(["one", "many", "drop"]), st.integers(0, 70)),
        min_size=1,
        max_size=40,
    )
)
def test_series_holds_what_a_list_model_holds(steps: list[tuple[str, int]]) -> None:
    """The pipeline's sample buffer against lists: appends, bulk appends past a grow, front
    drops; arrays handed out earlier never change under their holder."""
    series = rq.buffers.Series((3, np.float64), (0, np.bool_))
    model: list[tuple[int, tuple[float, float, float], bool]] = []
    handed: list[tuple[np.ndarray, np.ndarray, list[int]]] = []
    stamp = 0
    for op, n in steps:
        if op == "one":
            stamp += 1
            row = (float(stamp), -float(stamp), 0.5), stamp % 2 == 0
            series.append(stamp, row[0], row[1])
            model.append((stamp, *row))
        elif op == "many":
            t = stamp + 1 + np.arange(n, dtype=np.int64)
            stamp += n
            d = np.stack([t * 1.0, -t * 1.0, np.full(n, 0.5)], axis=1)
            series.extend(t, d, t % 2 == 0)
            model += [
                (int(s), tuple(r), int(s) % 2 == 0) for s, r in zip(t, d.tolist(), strict=True)
            ]
        else:
            cut = stamp - n
            series.drop_before(cut)
            model = [m for m in model if m[0] >= cut]
        assert len(series) == len(model)
        assert series.t.tolist() == [m[0] for m in model]
        assert_allclose(
            series.col(0).reshape(-1, 3), np.array([m[1] for m in model]).reshape(-1, 3)
        )
        assert series.col(1).tolist() == [m[2] for m in model]
        assert series.first_ns == (model[0][0] if model else None)
        assert series.last_ns == (model[-1][0] if model else None)
        handed.append((series.t, series.col(0), [m[0] for m in model]))
    for t, col, stamps in handed:
        assert t.tolist() == stamps
        assert col[:, 0].tolist() == [float(s) for s in stamps]
