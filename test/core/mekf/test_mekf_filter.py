"""The multiplicative EKF on synthetic truth: consistency, calibration, order, resets."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mekf_cases import DT, SF_BURK, Synth, feed, matched, nees, still, z_roll
from numpy.testing import assert_allclose
from scipy.stats import chi2

from gnc_replay.core import frames
from gnc_replay.core import telemetry as tm
from gnc_replay.core.mekf import (
    NOTHING,
    FilterMode,
    Mekf,
    MekfConfig,
    StepResult,
    correct_delta_angles,
)


@pytest.fixture(scope="module")
def long_run() -> tuple[Synth, StepResult]:
    syn = Synth(3600.0, z_roll(2e-3, 600.0, 2400.0), seed=11)
    return syn, Mekf(matched()).run(syn.iru, syn.fixes)


def test_nees_within_95_percent_band_with_continuous_fixes(
    long_run: tuple[Synth, StepResult],
) -> None:
    syn, res = long_run
    values = nees(syn, res)
    m = len(values)
    lo, hi = chi2.ppf([0.025, 0.975], 3 * m) / m
    assert m > 300
    assert lo <= values.mean() <= hi, (values.mean(), lo, hi)


def test_attitude_error_consistent_with_fix_noise(long_run: tuple[Synth, StepResult]) -> None:
    syn, res = long_run
    err = np.array(
        [
            frames.attitude_error(syn.q_true[syn.index(e.stamp_ns)], e.quaternion)
            for e in res.estimates[100:]
        ]
    )
    rms = np.sqrt((err**2).mean(axis=0))
    assert np.all(rms < syn.sigma)  # filtering beats a single fix
    assert np.all(rms > syn.sigma / 20)


def test_bias_converges(long_run: tuple[Synth, StepResult]) -> None:
    syn, res = long_run
    final = res.estimates[-1]
    sigma_b = np.sqrt(np.diag(final.covariance)[3:6])
    assert np.all(np.abs(final.bias - syn.bias) < 4 * sigma_b)
    assert np.all(sigma_b < 5e-9)


def test_covariance_symmetric_positive_definite(long_run: tuple[Synth, StepResult]) -> None:
    _, res = long_run
    for e in res.estimates[::50]:
        assert_allclose(e.covariance, e.covariance.T, atol=0)
        assert np.linalg.eigvalsh(e.covariance).min() > 0


def test_mode_and_time_since_fix(long_run: tuple[Synth, StepResult]) -> None:
    _, res = long_run
    assert {e.mode for e in res.estimates[1:]} == {FilterMode.STAR_AIDED}
    assert max(e.time_since_fix for e in res.estimates) <= 1.0 + 1e-9
    kinds = {u.kind for u in res.updates}
    assert kinds == {"initialize", "update"}


def test_calibration_mode_recovers_scale_factors_within_10_ppm() -> None:
    rate = np.radians(1.0)
    slew = np.pi / rate
    legs = [(0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)]

    def fn(t: np.ndarray) -> np.ndarray:
        w = np.zeros((len(t), 3))
        for k, (axis, sign) in enumerate(legs):
            a = k * (60.0 + slew) + 60.0
            w[(t >= a) & (t < a + slew), axis] = sign * rate
        return w

    mis = (1.2e-5, -8.0e-6, 1.5e-5, -1.0e-5, 6.0e-6, -1.4e-5)
    syn = Synth(len(legs) * (60 + slew) + 120, fn, sf=SF_BURK, mis=mis, seed=3)
    res = Mekf(matched(calibration=True)).run(syn.iru, syn.fixes)
    final = res.estimates[-1]
    assert final.n_states == 15
    err = final.scale_factor - np.array(SF_BURK)
    assert np.all(np.abs(err) < 1e-5), err
    assert np.all(np.abs(err) < 4 * np.sqrt(np.diag(final.covariance)[6:9]))
    assert np.all(np.abs(final.misalignment - np.array(mis)) < 2e-5)


def test_calibration_switch_at_stamp_resizes_state() -> None:
    syn = Synth(120.0, still, seed=2)
    f = Mekf(matched())
    half = int(syn.stamps[len(syn.stamps) // 2])
    f.set_calibration(True, half)
    res = f.run(syn.iru, syn.fixes)
    sizes = [(e.stamp_ns < half, e.n_states) for e in res.estimates]
    assert {n for before, n in sizes if before} == {6}
    assert {n for before, n in sizes if not before} == {15}
    f.set_calibration(False)
    assert f.n_states == 6
    assert f.P.shape == (6, 6)


def test_results_do_not_depend_on_arrival_order() -> None:
    syn = Synth(300.0, z_roll(2e-3, 0, 300), seed=4)
    a = feed(Mekf(matched()), syn)
    # fixes delivered before their IRU packets
    f = Mekf(matched())
    out = StepResult()
    fixes = list(syn.fixes)
    for p in syn.packets(8):
        while fixes and fixes[0].stamp_ns <= p.stamp_ns[-1] + 1 * tm.NS_PER_S:
            out += f.add_fix(fixes.pop(0))
        out += f.add_iru(p)
    b = out + f.flush()
    # fixes one second late, packets of 3
    c = feed(Mekf(matched()), syn, n=3)
    for other in (b, c):
        assert len(other.estimates) == len(a.estimates)
        assert not other.bad_inputs
        for x, y in zip(a.estimates, other.estimates, strict=True):
            assert x.stamp_ns == y.stamp_ns
            assert_allclose(x.quaternion, y.quaternion, atol=1e-15)
            assert_allclose(x.covariance, y.covariance, rtol=1e-9, atol=1e-30)


def test_time_jump_backwards_resets() -> None:
    syn = Synth(60.0, still, seed=15)
    f = Mekf(matched())
    first = f.run(syn.iru, syn.fixes)
    assert f.initialized and not first.resets
    again = f.run(syn.iru, syn.fixes)  # bag loop
    assert len(again.resets) == 1 and "backwards" in again.resets[0].reason
    assert again.updates[0].kind == "initialize"
    assert_allclose(again.estimates[-1].quaternion, first.estimates[-1].quaternion, atol=1e-12)


_SYN = Synth(40.0, z_roll(3e-3, 0, 40), seed=16)


_garbage = st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0, 1e-300])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.tuples(st.integers(0, len(_SYN.iru) - 1), st.integers(0, 5), _garbage), max_size=8),
    st.lists(
        st.tuples(st.integers(0, len(_SYN.fixes) - 1), st.integers(0, 3), _garbage), max_size=6
    ),
    st.lists(st.integers(-3 * tm.NS_PER_S, 3 * tm.NS_PER_S), max_size=4),
)
def test_filter_never_goes_nan(
    iru_hits: list[tuple[int, int, float]],
    fix_hits: list[tuple[int, int, float]],
    shifts: list[int],
) -> None:
    rate, phi = _SYN.iru.rate.copy(), _SYN.iru.delta_angle.copy()
    for i, c, v in iru_hits:
        (rate if c < 3 else phi)[i, c % 3] = v
    stamps = _SYN.iru.stamp_ns.copy()
    for k, s in enumerate(shifts):
        stamps[(k * 37) % len(stamps)] += s
    fixes = list(_SYN.fixes)
    for i, c, v in fix_hits:
        q = fixes[i].quaternion.copy()
        q[c] = v
        fixes[i] = replace(fixes[i], quaternion=q)
    f = Mekf(MekfConfig())
    out = StepResult()
    packets = [
        tm.IruSamples(stamps[a : a + 8], rate[a : a + 8], phi[a : a + 8], DT)
        for a in range(0, len(stamps), 8)
    ]
    queue = list(fixes)
    for p in packets:
        out += f.add_iru(p)
        while queue and queue[0].stamp_ns <= p.stamp_ns[-1]:
            out += f.add_fix(queue.pop(0))
    out += f.flush()
    for e in out.estimates:
        assert np.isfinite(e.quaternion).all()
        assert np.isfinite(e.covariance).all()
        assert np.isfinite(e.bias).all()
    assert np.isfinite(f.P).all() and np.isfinite(f.q).all()


_ROOT = Path(__file__).resolve().parents[3]


#: The Grand Finale suspends shipped as bags (bags/<scenario>); each is re-simulated from its
#: scenario (the bags are regenerated bit for bit from them), so truth is at hand.
SCENARIOS = sorted(
    p
    for p in (_ROOT / "config" / "scenarios").glob("rev*_group_*.yaml")
    if (_ROOT / "bags" / p.stem).exists()
)


@pytest.mark.slow
@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_grand_finale_suspend_reacquisition_against_simulator_truth(path: Path) -> None:
    """Burk Table 1 suspends (simulator truth): gyro-only attitude and θ_reacq.

    * the gyro-only attitude at the fix equals an independent integration of the same IRU
      samples (bias frozen at the suspend start) to < 1 µrad;
    * θ_reacq equals truth (gyro-only vs true attitude at the fix) within 3 × fix σ;
    * the bias is not touched by the reacquisition, and no fix is gated.
    """
    sc = pytest.importorskip("gnc_replay.sim.scenario")
    simulate = pytest.importorskip("gnc_replay.sim.simulate")
    res = simulate.run(sc.load(path))
    n = res.delta_meas.shape[0]
    dt = res.timeline.dt
    stamps = res.stamp_ns(np.arange(1, n + 1))  # sample j ends at state index j + 1
    iru = tm.IruSamples(stamps, res.delta_meas / dt, res.delta_meas, dt)
    fx = res.fixes
    fixes = [
        tm.SruFix(int(res.stamp_ns(int(k))), tm.SidState(int(s)), bool(v), q, fx.sigma, int(n_))
        for k, s, v, q, n_ in zip(fx.k, fx.state, fx.valid, fx.q, fx.stars, strict=True)
    ]
    f = Mekf(MekfConfig(output_interval_s=60.0))
    out = f.run(iru, fixes)
    assert not out.bad_inputs and not out.resets
    assert f.counters.get("gate_rejections", 0) == 0
    assert len(out.reacquisitions) == len(res.suspends) >= 1
    for r, truth in zip(out.reacquisitions, res.suspends, strict=True):
        kb = truth.k_reacq
        assert r.suspend_end_ns == res.stamp_ns(kb)
        assert r.suspend_start_ns == res.stamp_ns(truth.k_start)
        err = frames.attitude_error(res.q_true[kb], r.gyro_only_quaternion)
        assert np.all(np.abs(r.error_body - err) < 3 * fx.sigma), (r.error_body, err)
        # honest covariance: truth within 3σ of the gyro-only covariance (each axis)
        assert np.all(np.abs(err) < 3 * np.sqrt(np.diag(r.gyro_covariance)))
        # first estimate inside the suspend: gyro-only from there on, bias frozen
        before = next(e for e in out.estimates if e.stamp_ns >= r.suspend_start_ns)
        assert before.mode == FilterMode.GYRO_ONLY
        k0 = int(np.searchsorted(stamps, before.stamp_ns)) + 1
        phi = correct_delta_angles(res.delta_meas[k0:kb], np.full(kb - k0, dt), r.bias)
        q_ind = frames.integrate(before.quaternion, phi)[-1]
        assert np.linalg.norm(frames.attitude_error(q_ind, r.gyro_only_quaternion)) < 1e-6
        assert_allclose(r.bias, before.bias, rtol=0, atol=0)


def test_a_call_that_produces_nothing_hands_out_the_shared_empty_result() -> None:
    """A packet buffered or a fix queued gives :data:`NOTHING` (the node skips it), equal to
    an empty :class:`StepResult`; a call that produces anything gives its own result."""
    syn = Synth(20.0, still, seed=2)
    f = Mekf(matched())
    packets = syn.packets()
    assert f.add_iru(packets[0]) is NOTHING == StepResult()
    assert f.add_fix(syn.fixes[1]) is NOTHING  # waits for the IRU samples up to its stamp
    late = f.add_iru(packets[0])  # not after the samples already accepted
    assert late is not NOTHING and late.bad_inputs
