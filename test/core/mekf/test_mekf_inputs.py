"""The EKF's bad input: damaged IRU samples, gaps, damaged and misplaced fixes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from mekf_cases import DT, Synth, matched, still, z_roll

from gnc_replay.core import frames
from gnc_replay.core import telemetry as tm
from gnc_replay.core.mekf import (
    Mekf,
    StepResult,
)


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
