"""Accuracy of the reacquisition back-correction against simulator truth.

The four Grand Finale scenarios shipped as bags (one per Burk group) are simulated
in-process at the full IRU rate and fed to the pipeline as the node would
(``bench/reacq_accuracy.py`` has the harness and prints the table for all 14 revs).
Thresholds are the goals (corrected / uncorrected RMS ≤ 5 %, 15 % for the quiescent Group C,
and corrected RMS ≤ 40 µrad) where the method reaches them, and otherwise the documented
reachable level (docs/reacquisition.md) with a margin, so a regression fails. The last
tests check the Monte Carlo of ``bench/reacq_montecarlo.py`` (issue 23 item 6) on a small N.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from gnc_replay.core import reacq as rq
from gnc_replay.sim import campaign, scenario, simulate

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import reacq_accuracy as ra
import reacq_montecarlo as mc

SHIPPED = ["272", "273", "274", "283"]


@pytest.fixture(scope="module")
def config() -> rq.ReacqConfig:
    return ra.node_config()


@pytest.fixture(scope="module")
def suite(
    config: rq.ReacqConfig,
) -> dict[str, tuple[simulate.SimResult, rq.SuspendProduct, ra.Row]]:
    out = {}
    for path in ra.scenario_paths(SHIPPED):
        res = simulate.run(scenario.load(path))
        (product,) = ra.run_pipeline(res, config)
        out[path.name[3:6]] = (res, product, ra.grade(res, product, config))
    return out


def test_propagation_bias_is_the_onboard_bias_estimate(suite: dict) -> None:
    """The bias the onboard history removed is recovered from history vs IRU packets."""
    for res, product, _ in suite.values():
        hist = product.model.history
        stamps = res.stamp_ns(np.arange(res.timeline.n + 1))
        b = rq.propagation_bias(hist.stamp_ns, hist.attitude, stamps[1:], res.delta_meas)
        k = res.suspends[0].k_start
        # The HRG bias is ~2e-7 rad/s; the estimate is good to the quantum / T.
        assert np.max(np.abs(b - res.onboard.bias[k])) < 1e-10


def test_theta_reacq_matches_truth_within_its_sigma(suite: dict) -> None:
    """θ_reacq from 5 min of fixes, back-propagated with the *bias-corrected* gyro.

    Without the bias the back-propagation is off by b·Δt (~2e-7 rad/s x minutes, 15-25
    µrad per axis, 5-10 σ): this failed before the bias was removed.
    """
    z = []
    for res, product, _ in suite.values():
        meas = product.fit.reacq
        assert meas is not None and meas.n_fixes >= 250
        err = meas.theta - res.suspends[0].theta_true
        sig = np.sqrt(np.diag(meas.covariance))
        z.append(err / sig)
        assert np.all(np.abs(err) < 4 * sig + 2e-6)
    # Honest as a whole: the normalized errors have about unit scatter.
    assert 0.3 < float(np.sqrt(np.mean(np.square(z)))) < 2.0


def test_slewing_and_quiescent_groups_reach_the_goals(suite: dict) -> None:
    """Group B (5 h Z roll) and C (quiescent) meet the ratio goals near their floors.

    Since the campaign truth (issue 23) Rev 273's misalignments are the campaign's draw
    (θ_yz −25.9 µrad, 2σ of the prior): its X/Y circle, which no end vector sees, doubled,
    so Rev 273 is held to 1.5x its model floor (which carries the circle) rather than
    0.04 mrad; Rev 274 (quiescent: no circle) still meets 0.04 mrad and 2x its noise floor.
    """
    for rev in ("273", "274"):
        row = suite[rev][2]
        assert row.ratio <= ra.GOAL_RATIO[row.group]
    b, c = suite["273"][2], suite["274"][2]
    assert b.corrected_rms < 1.5 * b.model_floor
    assert c.corrected_rms <= ra.GOAL_ABS_RAD
    # Within 2x of what the gyro noise alone leaves (ARW bridge + measurement).
    assert c.corrected_rms < 2.0 * c.noise_floor
    assert suite["274"][1].fit.method is rq.Method.LINEAR_INTERPOLATION
    assert suite["273"][1].fit.method is rq.Method.SCALE_FACTOR_DRIFT


def test_group_a_and_d_reachable_levels(suite: dict) -> None:
    """Groups A and D: one 3-vector cannot separate ε from the drift (docs/reacquisition.md).

    Since the campaign truth (issue 23: one shared ε, the per-suspend drift matching Table
    1) the drift carries what Burk's per-rev ε_x fits did: Rev 283's J2000-X drift is
    −1.17e-7 rad/s (2.9σ of the drift prior) and the per-suspend fit puts it into ε_x
    (−0.033 % fitted, −0.007 % true); Rev 272's drift is 2σ on X. Neither meets a goal with
    a per-suspend fit (the joint fit and a calibration are issue 23's answer); the
    thresholds guard today's levels (272: 91 µrad, 5.5 %; 283: 315 µrad, 32 %) with a margin.
    """
    a, d = suite["272"][2], suite["283"][2]
    assert a.ratio < 0.075
    assert a.corrected_rms < 120e-6
    assert d.ratio < 0.42
    assert d.corrected_rms < 410e-6
    # Far better than no correction at all, and never worse on any axis.
    for row in (a, d):
        assert np.all(row.rms_axis < 0.3 * row.uncorrected_rms)


def test_bands_are_not_overconfident(suite: dict) -> None:
    """The 1σ band: errors within 2x the band's own RMS, pooled coverage near 68 %."""
    rows = [r for _, _, r in suite.values()]
    for row in rows:
        # Rev 283's true drift has a 2.9σ J2000-X component (campaign truth, issue 23):
        # one truth outside the prior's 2σ leaves its band at 2.3x; the others stay < 2x.
        assert row.corrected_rms < (2.5 if row.rev == "rev283" else 2.0) * row.model_floor
        assert row.model_floor >= 0.9 * row.noise_floor
    pooled = float(np.mean(ra.coverage(rows)))
    assert 0.45 < pooled < 0.9


def test_group_b_band_carries_the_misalignment_circle(suite: dict, config: rq.ReacqConfig) -> None:
    """Rev 273 (5 h roll about −Z): θ_xz, θ_yz × ω_z make an X/Y error circling in J2000
    (~18 µrad RMS) that θ_reacq cannot see; without the misalignments in the model the
    band is the ARW bridge alone and holds only a third of the samples on X and Y.
    Campaign truth (issue 23): θ_yz is −25.9 µrad, 2σ of the 13 µrad prior, so the circle
    is twice the prior's and the band holds ~0.36 / 0.59 of X / Y (it held > 0.6 with the
    hand-picked 10 µrad); without the misalignments in the model it holds less still."""
    res, product, row = suite["273"]
    assert np.all(row.within[:2] > 0.3), row.within
    burk = dataclasses.replace(config, misalignment_sigma=0.0)
    model = rq.build_model(product.model.history, burk.n_gyro, burk.scale_factor_mean)
    fit = rq.fit_suspend(model, product.fit.reacq, burk)
    cor = rq.correct(model, fit, burk)
    graded = ra.grade(res, rq.SuspendProduct(fit, cor, rq.summarize(fit, cor, burk), model), burk)
    assert np.all(graded.within[:2] < 0.5), graded.within
    # The band's X/Y RMS exceeds the ARW bridge σ√(T/6) by the circle's size.
    bridge = config.angle_random_walk * np.sqrt(product.fit.duration / 6)
    band_xy = np.sqrt(np.mean(product.corrected.sigma[:, :2] ** 2, axis=0))
    assert np.all(band_xy > 1.3 * bridge), (band_xy, bridge)


def test_hierarchical_joint_fit_between_shared_and_per_suspend(
    suite: dict, config: rq.ReacqConfig
) -> None:
    """spread 0: one shared ε; spread > 0: per-suspend ε, continuous at 0."""
    slewing = [suite[r][1] for r in ("272", "273", "283")]
    models = [p.model for p in slewing]
    reacqs = [p.fit.reacq for p in slewing]
    shared = rq.fit_joint(models, reacqs, config)
    eps = np.array([f.scale_factors for f in shared])
    assert np.ptp(eps, axis=0).max() == 0.0
    tiny = dataclasses.replace(config, joint_scale_factor_spread=np.full(3, 1e-12))
    near = rq.fit_joint(models, reacqs, tiny)
    for a, b in zip(shared, near, strict=True):
        np.testing.assert_allclose(a.state, b.state, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.sigma, b.sigma, rtol=1e-6, atol=1e-15)
    wide = dataclasses.replace(config, joint_scale_factor_spread=np.array([1e-4, 1e-5, 1e-5]))
    hier = rq.fit_joint(models, reacqs, wide)
    eps_h = np.array([f.scale_factors for f in hier])
    assert np.ptp(eps_h[:, 0]) > 1e-6  # X differs per suspend (Rev 283's −0.0356 %)
    for f_h, f_s in zip(hier, shared, strict=True):
        assert f_h.method is rq.Method.JOINT
        assert np.all(f_h.sigma[:3] >= f_s.sigma[:3] * (1 - 1e-9))  # less pooling, wider
        # θ_reacq is still matched within its noise.
        assert f_h.fit_residual < 30e-6


# --------------------------------------------------------------------------- Monte Carlo
# Issue 23 item 6: bench/reacq_montecarlo.py draws each campaign truth from the fit's own
# priors. A 5 µrad / 5e-6 calibration (the bound test/sim/test_campaign.py asserts on the
# EKF's calibration, ~2.3e-6 measured) keeps these tests free of the EKF run.
CAL_TEST_SIGMA = 5e-6


def test_monte_carlo_truth_follows_the_priors(config: rq.ReacqConfig) -> None:
    """Over 400 draws (no simulation) every drawn parameter, standardised by the fit's
    prior, has mean ≈ 0 and unit scatter; one reseeded truth would have zero scatter."""
    base = campaign.load(mc.CAMPAIGN)
    z = []
    for d in range(400):
        t = mc.draw_truth(base, config, np.random.default_rng([mc.MC_SEED, d]))
        eps = np.asarray(t.scale_factor_pct) / 100.0 - config.scale_factor_mean
        drift = [np.asarray(v) / config.drift_sigma for v in t.drift_j2000_rad_s.values()]
        z.append(
            np.concatenate(
                (
                    eps / config.scale_factor_sigma,
                    np.asarray(t.misalignment_rad) / config.misalignment_sigma,
                    *drift,
                )
            )
        )
    z_all = np.array(z)
    assert z_all.shape == (400, 3 + 6 + 3 * len(base.drift_j2000_rad_s))
    assert np.all(np.abs(z_all.mean(axis=0)) < 0.25)  # 5 standard errors
    assert np.all(np.abs(z_all.std(axis=0) - 1.0) < 0.15)  # 4 standard errors


@pytest.fixture(scope="module")
def monte_carlo(config: rq.ReacqConfig) -> list:
    """Two draws of Rev 272 (A) and 283 (D) at a 2 Hz IRU rate."""
    lam = np.eye(9) / CAL_TEST_SIGMA**2
    return mc.monte_carlo(
        2, ra.scenario_paths(["272", "283"]), config, 30.0, iru_rate_hz=2.0, calibration_matrix=lam
    )


def test_monte_carlo_simulates_each_draw(monte_carlo: list) -> None:
    """The calibration fit recovers each draw's own drift (posterior σ a fraction of the
    prior's): the simulation carried the drawn truth, not the campaign's."""
    cal = mc.select(monte_carlo, "calibration")
    assert len(cal) == 4 and {g.draw for g in cal} == {0, 1}
    for g in cal:
        n_g = g.fitted.size - 3
        err = g.fitted[n_g:] - g.truth[n_g:]
        assert np.all(np.abs(err) < 4.0 * g.sigma[n_g:]), (g.row.rev, err, g.sigma[n_g:])
        assert np.all(g.sigma[n_g:] < 0.5 * g.prior_sigma[n_g:])
    drifts = {(g.row.rev, g.draw): g.truth[-3:] for g in cal}
    assert not np.allclose(drifts[("rev283", 0)], drifts[("rev283", 1)])


def test_calibration_beats_per_suspend_fits_on_a_and_d(monte_carlo: list) -> None:
    """A month-old calibration's prior (issue 23's goal): A/D RMS well below the
    per-suspend fits', which cannot split θ_reacq between ε and the drift."""
    single = mc.stats(mc.select(monte_carlo, "per-suspend", "AD"))
    cal = mc.stats(mc.select(monte_carlo, "calibration", "AD"))
    assert cal.realised < 0.6 * single.realised, (cal.realised, single.realised)
    assert cal.information_floor < 0.5 * single.information_floor
    assert {g.label for g in mc.select(monte_carlo, "calibration")} == {"calibration, age 30 days"}


def test_mission_fits_take_the_store_with_their_own_item_left_out(monte_carlo: list) -> None:
    """The ``mission`` estimator (the campaign with one IRU store): the calibration plus
    the other suspend's information, never a suspend's own (its floor then equals the
    calibration-only floor of a suspend fitted alone beside it, not below it)."""
    mission = mc.select(monte_carlo, "mission")
    assert len(mission) == 4
    assert {g.label for g in mission} == {"mission: calibration 2017-07-06 + 2 suspends"}
    single = mc.stats(mc.select(monte_carlo, "per-suspend", "AD"))
    assert mc.stats(mission).information_floor < 0.5 * single.information_floor
