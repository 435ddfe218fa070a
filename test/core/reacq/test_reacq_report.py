"""Reports of suspends: Burk's table quantities, an unended suspend."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from reacq_cases import GROUP_A_LIKE, SRU_SIGMA, measurement, profile, simulate

from gnc_replay.core import reacq as rq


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
