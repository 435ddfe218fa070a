"""The IRU knowledge against the batch solution of the same linear-Gaussian problem."""

from __future__ import annotations

import json

import numpy as np
import pytest
from iru_cases import DAY_NS, batch, config, evidence, problem

from gnc_replay.core.iru import (
    CalibrationSegments,
    Evidence,
    IruConfig,
    IruKnowledge,
    information_from_posterior,
)
from gnc_replay.core.mekf import Estimate, FilterMode, MekfConfig, Reset, StepResult
from gnc_replay.errors import ConfigError, InputError


def close(a: np.ndarray, b: np.ndarray, scale: np.ndarray) -> None:
    np.testing.assert_allclose(a / scale, b / scale, rtol=0, atol=1e-7)


def check(g_mean, g_cov, b_mean, b_cov) -> None:
    sig = np.sqrt(np.diag(b_cov))
    close(g_mean, b_mean, sig)
    close(g_cov, b_cov, np.outer(sig, sig))


def test_smoother_is_the_batch_solution_at_every_kind_of_epoch() -> None:
    items = problem()
    cfg = config()
    k = IruKnowledge(cfg, evidence(items))
    first, last = items[0].epoch_ns, items[-1].epoch_ns
    for t in (first - 30 * DAY_NS, first, (first + last) // 2, items[2].epoch_ns, last + DAY_NS):
        g = k.posterior(t)
        check(g.mean, g.covariance, *batch(cfg, items, t))


def test_leave_one_out_prior_is_the_batch_without_that_item() -> None:
    items = problem(seed=3)
    cfg = config()
    k = IruKnowledge(cfg, evidence(items))
    for left in items:
        mean, cov = k.prior_for(left.epoch_ns, exclude=left.source_id)
        others = [i for i in items if i.source_id != left.source_id]
        check(mean, cov, *batch(cfg, others, left.epoch_ns))
        # the item's own information on top of its prior is the full posterior: it
        # counts once
        lam = np.linalg.inv(cov) + left.matrix
        full = k.posterior(left.epoch_ns)
        check(
            np.linalg.solve(lam, np.linalg.solve(cov, mean) + left.vector),
            np.linalg.inv(lam),
            full.mean,
            full.covariance,
        )


def test_estimate_is_causal_the_forward_filter() -> None:
    items = problem(seed=11)
    cfg = config()
    k = IruKnowledge(cfg, evidence(items))
    t = items[3].epoch_ns + DAY_NS
    g = k.estimate(t)
    check(g.mean, g.covariance, *batch(cfg, [i for i in items if i.epoch_ns <= t], t))
    later = k.estimate(items[-1].epoch_ns)  # at the newest epoch, forward = smoother
    full = k.posterior(items[-1].epoch_ns)
    check(later.mean, later.covariance, full.mean, full.covariance)


def test_no_evidence_is_the_prior_walked_to_the_epoch() -> None:
    cfg = config()
    g = IruKnowledge(cfg).posterior(cfg.prior_epoch_ns + 100 * DAY_NS)
    expect = cfg.prior_covariance + np.diag(cfg.walk_variance * 100 * 86_400)
    check(g.mean, g.covariance, cfg.prior_mean, expect)


def test_an_item_of_the_same_id_replaces_and_revisions_count() -> None:
    items = problem(n=3)
    k = IruKnowledge(config(), evidence(items))
    assert k.revision == 3
    assert not k.add(items[0])  # the same item again: nothing changes
    again = Evidence("s0", items[0].epoch_ns, items[0].matrix * 2, items[0].vector * 2)
    assert k.add(again) and k.revision == 4 and len(k) == 3
    assert k.remove("s1") and not k.remove("s1") and len(k) == 2


@pytest.mark.parametrize(
    "matrix, vector",
    [
        (np.eye(3), np.zeros(9)),
        (-np.eye(9), np.zeros(9)),
        (np.eye(9), np.full(9, np.nan)),
        (np.full((9, 9), 1e308), np.zeros(9)),
    ],
)
def test_damaged_evidence_is_refused(matrix: np.ndarray, vector: np.ndarray) -> None:
    with pytest.raises(InputError):
        Evidence("x", 0, matrix, vector)


def test_the_prior_id_and_bad_settings_are_refused() -> None:
    with pytest.raises(InputError):
        IruKnowledge().add(Evidence("prior", 0, np.eye(9), np.zeros(9)))
    with pytest.raises(ConfigError):
        IruConfig(prior_misalignment_sigma=0.0)


def test_walk_rates_are_burks_aging() -> None:
    cfg = IruConfig()
    month = 30.436875 * 86_400
    assert cfg.scale_factor_walk * month**0.5 == pytest.approx(7.5e-6, rel=1e-4)  # %/month
    assert cfg.misalignment_walk * (365.2425 * 86_400) ** 0.5 == pytest.approx(2e-6, rel=1e-4)


def test_the_configured_walk_ages_the_axes_the_campaign_truth_ages() -> None:
    """config/iru_calibration.yaml walks ε_z at Burk's 0.00075 %/month and ε_x, ε_y not
    at all, as the Grand Finale campaign's truth ages Z only (before session 11 X and Y
    walked at Z's rate: the calibration's X band was too wide, X coverage 0.75)."""
    from gnc_replay.params import node_defaults
    from gnc_replay.sim import campaign

    q = IruConfig.from_mapping(node_defaults("iru_calibration")).walk_variance[:3]
    month = 30.436875 * 86_400
    assert q[0] == q[1] == 0.0
    assert np.sqrt(q[2] * month) == pytest.approx(7.5e-6, rel=1e-4)
    aging = np.asarray(campaign.load("grand_finale_iru").aging_pct_per_month)
    np.testing.assert_array_equal(aging != 0.0, q > 0.0)


def test_posterior_information_less_prior_is_the_data_information() -> None:
    rng = np.random.default_rng(5)
    h = rng.normal(size=(6, 9))  # 6 rows: three directions unseen
    r_inv = np.eye(6) * 1e10
    m0 = rng.normal(size=9) * 1e-4
    p0 = np.diag(rng.uniform(1, 4, size=9) * 1e-8)
    y = rng.normal(size=6) * 1e-4
    lam_post = np.linalg.inv(p0) + h.T @ r_inv @ h
    cov = np.linalg.inv(lam_post)
    mean = cov @ (np.linalg.solve(p0, m0) + h.T @ r_inv @ y)
    lam, eta = information_from_posterior(mean, cov, m0, p0)
    np.testing.assert_allclose(lam, h.T @ r_inv @ h, rtol=0, atol=1e-4 * 1e10)
    np.testing.assert_allclose(
        eta, h.T @ r_inv @ y, rtol=0, atol=1e-4 * np.abs(h.T @ r_inv @ y).max()
    )


def _estimate(t: int, n: int, sf: float, cov_scale: float = 1.0) -> Estimate:
    return Estimate(
        stamp_ns=t,
        quaternion=np.array([0, 0, 0, 1.0]),
        rate=np.zeros(3),
        bias=np.zeros(3),
        scale_factor=np.full(3, sf),
        misalignment=np.zeros(6),
        n_states=n,
        covariance=np.eye(n) * 1e-10 * cov_scale,
        mode=FilterMode.STAR_AIDED,
        time_since_fix=0.0,
    )


def test_calibration_segments_follow_the_ekfs_mode_and_resets() -> None:
    seg = CalibrationSegments(MekfConfig())
    s = 1_000_000_000
    assert (
        seg.feed(StepResult(estimates=(_estimate(1 * s, 6, 1e-5), _estimate(2 * s, 15, 2e-5))))
        == []
    )
    done = seg.feed(StepResult(estimates=(_estimate(3 * s, 15, 3e-5), _estimate(4 * s, 6, 3e-5))))
    assert len(done) == 1
    one = done[0]
    assert (one.start_ns, one.end_ns, one.source_id) == (2 * s, 3 * s, f"ekf-calibration-{2 * s}")
    np.testing.assert_array_equal(one.prior_mean[:3], np.full(3, 1e-5))  # applied before
    np.testing.assert_array_equal(one.mean[:3], np.full(3, 3e-5))
    assert one.prior_covariance[0, 0] == pytest.approx(1e-6)  # initial_scale_factor_sigma²
    ev = one.evidence()
    assert ev.kind == "ekf_calibration" and ev.epoch_ns == 3 * s
    # a reset ends a segment; the next one starts from no applied calibration
    seg.feed(StepResult(estimates=(_estimate(5 * s, 15, 4e-5),)))
    done = seg.feed(
        StepResult(estimates=(_estimate(7 * s, 15, 5e-5),), resets=(Reset(6 * s, "x"),))
    )
    assert [d.end_ns for d in done] == [5 * s]
    (last,) = seg.close()
    assert last.start_ns == 7 * s and not last.prior_mean.any()
    assert seg.close() == []


def test_calibration_segments_survive_a_checkpoint() -> None:
    s = 1_000_000_000
    seg = CalibrationSegments(MekfConfig())
    seg.feed(StepResult(estimates=(_estimate(1 * s, 6, 1e-5), _estimate(2 * s, 15, 2e-5))))
    again = CalibrationSegments(MekfConfig())
    again.import_state(json.loads(json.dumps(seg.export_state())))
    (a,), (b,) = seg.close(), again.close()
    assert (a.start_ns, a.end_ns, a.source_id) == (b.start_ns, b.end_ns, b.source_id)
    np.testing.assert_array_equal(a.prior_mean, b.prior_mean)
    np.testing.assert_array_equal(a.covariance, b.covariance)
