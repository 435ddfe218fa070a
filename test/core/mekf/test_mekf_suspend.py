"""The EKF's fixes and suspends: reacquisition, gyro-only propagation, gate."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from mekf_cases import DT, SF_BURK, T0, Synth, feed, matched, still, z_roll
from numpy.testing import assert_allclose
from scipy.stats import chi2

from gnc_replay.core import frames
from gnc_replay.core import telemetry as tm
from gnc_replay.core.mekf import (
    FilterMode,
    Mekf,
    MekfConfig,
    StepResult,
    correct_delta_angles,
)


@pytest.fixture(scope="module")
def suspend_run() -> tuple[Synth, StepResult]:
    syn = Synth(5400.0, z_roll(3.9e-3, 1000.0, 4600.0), sf=SF_BURK, suspends=((900.0, 4700.0),))
    return syn, feed(Mekf(MekfConfig()), syn)


def test_reacquisition_error_equals_truth_within_fix_sigma(
    suspend_run: tuple[Synth, StepResult],
) -> None:
    syn, res = suspend_run
    assert len(res.reacquisitions) == 1
    r = res.reacquisitions[0]
    truth = frames.attitude_error(syn.q_true[syn.index(r.suspend_end_ns)], r.gyro_only_quaternion)
    assert np.all(np.abs(r.error_body - truth) < 3 * syn.sigma)
    # Burk §IV: ε_z Θ_z dominates; 3.9 mrad/s for 3600 s at 2.15e-4
    assert r.error_body[2] == pytest.approx(SF_BURK[2] * 3.9e-3 * 3600.0, rel=0.05)
    # honest covariance: within 3σ of the gyro-only covariance
    d = r.error_body
    assert d @ np.linalg.solve(r.covariance, d) < chi2.ppf(0.9973, 3)
    assert r.suspend_id == "suspend-1"
    assert r.suspend_start_ns == T0 + 900 * tm.NS_PER_S
    assert r.suspend_end_ns == T0 + 4700 * tm.NS_PER_S
    assert r.duration_s == pytest.approx(3800.0)
    assert_allclose(r.covariance, r.gyro_covariance + np.diag(syn.sigma**2))


def test_gyro_only_attitude_matches_independent_integration(
    suspend_run: tuple[Synth, StepResult],
) -> None:
    syn, res = suspend_run
    r = res.reacquisitions[0]
    before = [e for e in res.estimates if e.stamp_ns <= r.suspend_start_ns][-1]
    a, b = syn.index(before.stamp_ns), syn.index(r.suspend_end_ns)
    phi = correct_delta_angles(
        syn.iru.delta_angle[a + 1 : b + 1], np.full(b - a, DT), r.bias, None, None
    )
    q = frames.integrate(before.quaternion, phi)[-1]
    assert np.linalg.norm(frames.attitude_error(q, r.gyro_only_quaternion)) < 1e-6


def test_batched_propagation_gives_the_same_estimates(
    suspend_run: tuple[Synth, StepResult],
) -> None:
    """batch_s > 0: a suspend goes through in vectorized multi-second batches; every
    estimate (stamp, attitude, covariance) and the reacquisition are those of the
    packet-by-packet filter, to rounding."""
    syn, ref = suspend_run
    res = feed(Mekf(MekfConfig(batch_s=10.0)), syn)
    assert [e.stamp_ns for e in res.estimates] == [e.stamp_ns for e in ref.estimates]
    q = np.array([e.quaternion for e in res.estimates])
    q_ref = np.array([e.quaternion for e in ref.estimates])
    assert np.abs(frames.attitude_error(q_ref, q)).max() < 1e-12
    p = np.array([e.covariance for e in res.estimates])
    p_ref = np.array([e.covariance for e in ref.estimates])
    assert_allclose(p, p_ref, rtol=1e-9, atol=1e-24)
    (r,), (r_ref,) = res.reacquisitions, ref.reacquisitions
    assert_allclose(r.error_body, r_ref.error_body, rtol=0, atol=1e-12)
    assert_allclose(r.covariance, r_ref.covariance, rtol=1e-9)


def test_bias_unaffected_by_reacquisition_jump(suspend_run: tuple[Synth, StepResult]) -> None:
    syn, res = suspend_run
    r = res.reacquisitions[0]
    last_before = [e for e in res.estimates if e.stamp_ns < r.suspend_end_ns][-1]
    first_after = next(e for e in res.estimates if e.stamp_ns >= r.suspend_end_ns)
    assert_allclose(first_after.bias, last_before.bias, rtol=0, atol=0)
    assert_allclose(r.bias, last_before.bias, rtol=0, atol=0)
    assert_allclose(
        first_after.covariance[3:6, 3:6], last_before.covariance[3:6, 3:6], atol=1e-17
    )  # only the rate random walk of one second apart
    # and the reset attitude is the fix, with the fix's covariance
    att = first_after.covariance[:3, :3]
    assert np.all(np.diag(att) < 2 * syn.sigma**2)
    # the jump was not gated and later fixes are accepted
    later = [u for u in res.updates if u.stamp_ns > r.suspend_end_ns]
    assert later and all(u.accepted for u in later)
    final = res.estimates[-1]
    assert np.all(np.abs(final.bias - syn.bias) < 4 * np.sqrt(np.diag(final.covariance)[3:6]))


def test_mode_is_gyro_only_through_suspend(suspend_run: tuple[Synth, StepResult]) -> None:
    _, res = suspend_run
    r = res.reacquisitions[0]
    inside = [e for e in res.estimates if r.suspend_start_ns < e.stamp_ns < r.suspend_end_ns]
    assert inside and all(e.mode == FilterMode.GYRO_ONLY for e in inside)
    assert inside[-1].time_since_fix > 3700
    # the covariance grows through the suspend
    tr = [np.trace(e.covariance[:3, :3]) for e in inside]
    assert tr[-1] > 100 * tr[0]


def test_long_gap_without_status_counts_as_suspend() -> None:
    syn = Synth(1200.0, z_roll(2e-3, 0, 1200), suspends=((200.0, 900.0),), status_in_suspend=False)
    res = Mekf(MekfConfig()).run(syn.iru, syn.fixes)
    assert len(res.reacquisitions) == 1
    r = res.reacquisitions[0]
    assert r.duration_s == pytest.approx(900 - 200 + 1, abs=1.01)


def test_fix_between_samples_uses_fraction_of_next_sample() -> None:
    syn = Synth(120.0, z_roll(5e-3, 0, 120), seed=6, fix_sigma=(1e-7, 1e-7, 1e-7))
    shifted = [replace(fx, stamp_ns=fx.stamp_ns - 62_500_000) for fx in syn.fixes]
    # truth at the midpoint between samples
    for i, fx in enumerate(shifted):
        k = syn.index(syn.fixes[i].stamp_ns)
        mid = frames.slerp(syn.q_true[k - 1], syn.q_true[k], 0.5)
        shifted[i] = replace(fx, quaternion=mid)
    res = Mekf(matched()).run(syn.iru, shifted)
    assert all(u.accepted for u in res.updates)
    err = frames.attitude_error(
        syn.q_true[syn.index(res.estimates[-1].stamp_ns)], res.estimates[-1].quaternion
    )
    assert np.linalg.norm(err) < 1e-6


def test_gate_rejects_outlier_and_counts() -> None:
    syn = Synth(200.0, still, seed=7)
    bad = syn.fixes[100]
    q = frames.multiply(frames.from_rotvec([0.0, 5e-3, 0.0]), bad.quaternion)
    syn.fixes[100] = replace(bad, quaternion=q)
    res = Mekf(matched()).run(syn.iru, syn.fixes)
    gated = [u for u in res.updates if not u.accepted]
    assert [u.stamp_ns for u in gated] == [bad.stamp_ns]
    assert gated[0].mahalanobis2 > chi2.ppf(0.99999, 3)


def test_consecutive_rejections_reinitialize_from_fix() -> None:
    syn = Synth(200.0, still, seed=8)
    jump = frames.from_rotvec([0.0, 0.0, 0.01])
    syn.fixes = syn.fixes[:50] + [
        replace(fx, quaternion=frames.multiply(jump, fx.quaternion)) for fx in syn.fixes[50:]
    ]
    f = Mekf(matched(max_consecutive_rejections=5))
    res = f.run(syn.iru, syn.fixes)
    assert f.counters["gate_rejections"] == 5
    assert len(res.resets) == 1 and "5 fixes gated" in res.resets[0].reason
    assert all(u.accepted for u in res.updates[56:])


def test_open_suspend_start_is_public_while_the_suspend_lasts() -> None:
    syn = Synth(1200.0, z_roll(2e-3, 0, 1200), suspends=((300.0, 900.0),))
    f = Mekf(MekfConfig())
    seen: set[int | None] = set()
    fixes = list(syn.fixes)
    for p in syn.packets(8):
        f.add_iru(p)
        while fixes and fixes[0].stamp_ns <= p.stamp_ns[-1]:
            f.add_fix(fixes.pop(0))
            seen.add(f.open_suspend_start_ns)
    assert seen == {None, T0 + 300 * tm.NS_PER_S}
    assert f.open_suspend_start_ns is None  # reacquired before the end
    unended = Mekf(MekfConfig())
    fixes = list(syn.fixes)
    for p in syn.packets(8):
        if p.stamp_ns[-1] > T0 + 600 * tm.NS_PER_S:
            break  # the data ends inside the suspend
        unended.add_iru(p)
        while fixes and fixes[0].stamp_ns <= p.stamp_ns[-1]:
            unended.add_fix(fixes.pop(0))
    assert unended.open_suspend_start_ns == T0 + 300 * tm.NS_PER_S
