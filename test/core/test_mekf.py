"""The multiplicative EKF core on synthetic truth (frames.integrate) and bad input."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.stats import chi2

from gnc_replay.core import frames
from gnc_replay.core import telemetry as tm
from gnc_replay.core.mekf import (
    FilterMode,
    Mekf,
    MekfConfig,
    StepResult,
    calibration_matrix,
    correct_delta_angles,
)
from gnc_replay.errors import ConfigError

T0 = 1_493_000_000 * tm.NS_PER_S  # 2017-04-24, Grand Finale era
DT = 0.125
SF_BURK = (2.2e-5, -5.5e-4, 2.15e-4)  # Burk §III final calibration, fractions
FIX_SIGMA = (7.2e-5, 1.8e-5, 1.8e-5)  # config/cassini_sensors.yaml: roll, cross-boresight


class Synth:
    """Truth attitude from true rates, gyro model of Burk eq. 2, SRU fixes = truth ⊗ noise."""

    def __init__(
        self,
        duration_s: float,
        rate_fn: object,
        *,
        bias: tuple[float, float, float] = (1.5e-7, -1.0e-7, 2.0e-7),
        sf: tuple[float, float, float] = (0.0, 0.0, 0.0),
        mis: tuple[float, ...] = (0.0,) * 6,
        arw: float = 2.4e-7,
        fix_every: int = 8,
        fix_sigma: tuple[float, float, float] = FIX_SIGMA,
        suspends: tuple[tuple[float, float], ...] = (),
        status_in_suspend: bool = True,
        seed: int = 0,
    ) -> None:
        rng = np.random.default_rng(seed)
        n = round(duration_s / DT)
        t = np.arange(1, n + 1) * DT
        w_true = np.asarray(rate_fn(t - DT / 2), dtype=float).reshape(n, 3)  # type: ignore[operator]
        self.q_true = frames.integrate(frames.normalize([0.1, -0.2, 0.3, 0.9]), w_true * DT)[1:]
        c = calibration_matrix(np.asarray(sf, float), np.asarray(mis, float))
        self.bias = np.asarray(bias, float)
        phi = (w_true * DT) @ c.T + self.bias * DT + arw * np.sqrt(DT) * rng.standard_normal((n, 3))
        self.stamps = T0 + np.round(t * 1e9).astype(np.int64)
        self.iru = tm.IruSamples(self.stamps, phi / DT, phi, DT)
        self.sigma = np.asarray(fix_sigma, float)
        self.fixes: list[tm.SruFix] = []
        for k in range(fix_every - 1, n, fix_every):
            if any(a <= t[k] < e for a, e in suspends):
                if status_in_suspend:
                    self.fixes.append(
                        tm.SruFix(
                            int(self.stamps[k]),
                            tm.SidState.SUSPENDED,
                            False,
                            np.array([0.0, 0, 0, 1]),
                            np.zeros(3),
                        )
                    )
                continue
            v = self.sigma * rng.standard_normal(3)
            q = frames.normalize(frames.multiply(frames.from_rotvec(v), self.q_true[k]))
            self.fixes.append(
                tm.SruFix(int(self.stamps[k]), tm.SidState.TRACKING, True, q, self.sigma, 6)
            )

    def index(self, stamp_ns: int) -> int:
        return int(np.searchsorted(self.stamps, stamp_ns))

    def packets(self, n: int = 8) -> list[tm.IruSamples]:
        return [_cut(self.iru, a, min(a + n, len(self.iru))) for a in range(0, len(self.iru), n)]


def _cut(s: tm.IruSamples, a: int, b: int) -> tm.IruSamples:
    return tm.IruSamples(s.stamp_ns[a:b], s.rate[a:b], s.delta_angle[a:b], s.sample_interval)


def still(t: np.ndarray) -> np.ndarray:
    return np.zeros((len(t), 3))


def z_roll(rate: float, start: float, stop: float):  # type: ignore[no-untyped-def]
    def fn(t: np.ndarray) -> np.ndarray:
        w = np.zeros((len(t), 3))
        m = (t >= start) & (t < stop)
        w[m, 2] = rate
        w[m, 0] = 2e-4 * np.sin(t[m] / 300.0)
        return w

    return fn


def matched(**kw: object) -> MekfConfig:
    """Filter whose model matches the synthetic truth (no unmodelled errors)."""
    base = {
        "arw": 2.4e-7,
        "rrw": 1e-12,
        "scale_factor_sigma": 0.0,
        "misalignment_sigma": 0.0,
        "drift_sigma": 0.0,
    }
    base.update(kw)
    return MekfConfig(**base)  # type: ignore[arg-type]


def feed(f: Mekf, syn: Synth, n: int = 8) -> StepResult:
    """Online: packets of n samples, each fix right after the packet that covers it."""
    out = StepResult()
    fixes = list(syn.fixes)
    for p in syn.packets(n):
        out += f.add_iru(p)
        while fixes and fixes[0].stamp_ns <= p.stamp_ns[-1]:
            out += f.add_fix(fixes.pop(0))
    for fix in fixes:
        out += f.add_fix(fix)
    return out + f.flush()


def nees(syn: Synth, res: StepResult, skip: int = 100, every: int = 10) -> np.ndarray:
    values = []
    for e in res.estimates[skip::every]:
        d = frames.attitude_error(syn.q_true[syn.index(e.stamp_ns)], e.quaternion)
        values.append(d @ np.linalg.solve(e.covariance[:3, :3], d))
    return np.array(values)


# --------------------------------------------------------------------------- accuracy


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


# --------------------------------------------------------------------------- suspends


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


# --------------------------------------------------------------------------- merge buffer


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


# --------------------------------------------------------------------------- bad input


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


def test_nonfinite_rates_dropped_bridged_and_counted() -> None:
    syn = Synth(60.0, z_roll(2e-3, 0, 60), seed=9)
    rate, phi = syn.iru.rate.copy(), syn.iru.delta_angle.copy()
    rate[100, 1] = np.nan
    phi[101] = np.inf
    phi[102, 0] = -np.inf
    iru = replace(syn.iru, rate=rate, delta_angle=phi)
    res = Mekf(matched()).run(iru, syn.fixes)
    kinds = [b.kind for b in res.bad_inputs]
    assert kinds == ["iru_nonfinite"]
    assert res.bad_inputs[0].count == 3
    assert all(np.isfinite(e.quaternion).all() for e in res.estimates)
    err = frames.attitude_error(syn.q_true[-1], res.estimates[-1].quaternion)
    assert np.all(np.abs(err) < 3 * syn.sigma)


def test_iru_gap_longer_than_n_samples_is_bridged_and_reported() -> None:
    syn = Synth(120.0, z_roll(2e-3, 0, 120), seed=10)
    keep = np.ones(len(syn.iru), dtype=bool)
    keep[400:430] = False  # 30 samples, 3.75 s
    iru = tm.IruSamples(syn.iru.stamp_ns[keep], syn.iru.rate[keep], syn.iru.delta_angle[keep], DT)
    fixes = [fx for fx in syn.fixes if not (syn.stamps[399] < fx.stamp_ns <= syn.stamps[430])]
    f = Mekf(matched(max_gap_samples=8))
    res = f.run(iru, fixes)
    gaps = [b for b in res.bad_inputs if b.kind == "iru_gap"]
    assert len(gaps) == 1 and gaps[0].count == 30 and "bridged" in gaps[0].detail
    assert not res.resets
    assert all(u.accepted for u in res.updates)


def test_iru_gap_too_long_loses_attitude_until_next_fix() -> None:
    syn = Synth(300.0, still, seed=12)
    keep = np.ones(len(syn.iru), dtype=bool)
    keep[400:1200] = False  # 100 s
    iru = tm.IruSamples(syn.iru.stamp_ns[keep], syn.iru.rate[keep], syn.iru.delta_angle[keep], DT)
    res = Mekf(matched(max_bridge_s=60.0)).run(iru, syn.fixes)
    assert any("too long" in b.detail for b in res.bad_inputs)
    assert "reinitialize" in [u.kind for u in res.updates]


def test_damaged_fixes_rejected_and_counted() -> None:
    syn = Synth(60.0, still, seed=13)
    f = Mekf(matched())
    fixes = list(syn.fixes)
    damaged = [
        replace(fixes[10], quaternion=np.zeros(4)),
        replace(fixes[11], quaternion=fixes[11].quaternion * 1.01),
        replace(fixes[12], quaternion=np.array([np.nan, 0, 0, 1.0])),
        replace(fixes[13], sigma=np.array([0.0, 1e-5, 1e-5])),
    ]
    fixes[10:14] = damaged
    res = f.run(syn.iru, fixes)
    assert f.counters["fix_quaternion"] == 3
    assert f.counters["fix_sigma"] == 1
    assert all(np.isfinite(e.quaternion).all() for e in res.estimates)


def test_future_and_out_of_order_fixes_rejected() -> None:
    syn = Synth(60.0, still, seed=14)
    f = Mekf(matched())
    out = StepResult()
    for p in syn.packets(8)[:10]:
        out += f.add_iru(p)
        out += f.add_fix(next(fx for fx in syn.fixes if fx.stamp_ns == p.stamp_ns[-1]))
    future = replace(
        syn.fixes[30], stamp_ns=syn.fixes[9].stamp_ns + 3600 * tm.NS_PER_S // 3600 * 10
    )
    out += f.add_fix(future)
    out += f.add_fix(syn.fixes[8])  # older than the last one
    kinds = [b.kind for b in out.bad_inputs]
    assert kinds == ["fix_future", "fix_out_of_order"]


def test_time_jump_backwards_resets() -> None:
    syn = Synth(60.0, still, seed=15)
    f = Mekf(matched())
    first = f.run(syn.iru, syn.fixes)
    assert f.initialized and not first.resets
    again = f.run(syn.iru, syn.fixes)  # bag loop
    assert len(again.resets) == 1 and "backwards" in again.resets[0].reason
    assert again.updates[0].kind == "initialize"
    assert_allclose(again.estimates[-1].quaternion, first.estimates[-1].quaternion, atol=1e-12)


def test_config_is_validated() -> None:
    with pytest.raises(ConfigError):
        Mekf(MekfConfig(arw=-1.0))
    with pytest.raises(ConfigError):
        Mekf(MekfConfig(gate_probability=1.0))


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


# --------------------------------------------------------------------------- Grand Finale

_ROOT = Path(__file__).resolve().parents[2]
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
