"""Roth eq. 1 (gnc_replay.core.dv.rcs) against analytic cases and properties."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
from dv_scenarios import CFG, DT, T0
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gnc_replay.core import dv, frames


def test_effective_pulse_width_analytic() -> None:
    tr, tf = 0.02, 0.04
    assert dv.effective_pulse_width(0.0, tr, tf) == 0.0
    assert_allclose(dv.effective_pulse_width(10.0, tr, tf), 10.0 + tf - tr)
    w = 0.01
    assert_allclose(dv.effective_pulse_width(w, tr, tf), w + (1 - math.exp(-w / tr)) * (tf - tr))


def test_single_pulse_dv_and_attitude_rotation() -> None:
    q = frames.frame_rotation([1.0, 0.0, 0.0], math.pi / 2)  # body turned +90 deg about X
    att = dv.AttitudeHistory.from_arrays([T0 - 10, T0 + 10], [q, q], max_gap_s=30.0)
    w = 0.1
    pulses = dv.PulseTable.from_arrays([T0], [1], [w], DT)
    res = dv.rcs_pulse_dv(pulses, CFG, att)
    expect = (
        dv.effective_pulse_width(w, CFG.rcs.tau_rise_s, CFG.rcs.tau_fall_s)
        * CFG.rcs.thrust_n
        / CFG.mass_kg
    )
    assert_allclose(res.dv_body[0], [0.0, 0.0, -expect], rtol=1e-12)
    # body -Z, turned +90 deg about J2000 X, points along J2000 +Y
    assert_allclose(res.dv_icrf[0], [0.0, expect, 0.0], atol=1e-15, rtol=1e-12)
    assert res.accepted.all()


def test_coupled_pairs_impart_nothing() -> None:
    att = dv.AttitudeHistory.from_arrays([T0 - 1, T0 + 1], [frames.identity()] * 2)
    pulses = dv.PulseTable.from_arrays([T0] * 4, [5, 7, 6, 8], [0.1] * 4, DT)
    res = dv.rcs_pulse_dv(pulses, CFG, att)
    assert_allclose(res.dv_icrf, 0.0)
    assert res.coupled.all() and not res.accepted.any() and not res.rejections


def _chopped(total: float, cuts: list[float]) -> tuple[list[float], list[float]]:
    edges = [0.0, *sorted(cuts), total]
    starts = [T0 + a for a in edges[:-1]]
    widths = [b - a for a, b in itertools.pairwise(edges)]
    return starts, widths


@settings(max_examples=50, deadline=None)
@given(
    total=st.floats(0.01, 0.9),
    cuts=st.lists(st.floats(0.01, 0.99), min_size=0, max_size=8, unique=True),
)
def test_contiguous_pieces_sum_to_one_pulse(total: float, cuts: list[float]) -> None:
    """However a continuous firing is split across intervals, eq. 1 of the whole pulse."""
    att = dv.AttitudeHistory.from_arrays([T0 - 1, T0 + 2], [frames.identity()] * 2)
    starts, widths = _chopped(total, [c * total for c in cuts])
    assume(min(widths) > 1e-3)
    res = dv.rcs_pulse_dv(dv.PulseTable.from_arrays(starts, [2] * len(widths), widths), CFG, att)
    one = dv.effective_pulse_width(total, CFG.rcs.tau_rise_s, CFG.rcs.tau_fall_s)
    assert_allclose(res.effective_width.sum(), one, rtol=1e-9)
    assert np.all(res.effective_width >= 0.0)


def test_continuous_firing_is_one_pulse_unless_merging_is_off() -> None:
    att = dv.AttitudeHistory.from_arrays([T0 - 1, T0 + 5], [frames.identity()] * 2, max_gap_s=10.0)
    n = 16
    pulses = dv.PulseTable.from_arrays(T0 + DT * np.arange(n), [3] * n, [DT] * n, DT)
    tr, tf = CFG.rcs.tau_rise_s, CFG.rcs.tau_fall_s
    merged = dv.rcs_pulse_dv(pulses, CFG, att).effective_width.sum()
    assert_allclose(merged, dv.effective_pulse_width(n * DT, tr, tf), rtol=1e-12)
    cfg = replace(CFG, rcs=replace(CFG.rcs, merge_contiguous_pulses=False))
    chopped = dv.rcs_pulse_dv(pulses, cfg, att).effective_width.sum()
    assert_allclose(chopped, n * dv.effective_pulse_width(DT, tr, tf), rtol=1e-12)
    # a gap breaks the chain
    gap = dv.PulseTable.from_arrays([T0, T0 + 0.5], [3, 3], [DT, DT], DT)
    assert_allclose(
        dv.rcs_pulse_dv(gap, CFG, att).effective_width.sum(),
        2 * dv.effective_pulse_width(DT, tr, tf),
        rtol=1e-12,
    )


def test_pulse_without_attitude_rejected() -> None:
    att = dv.AttitudeHistory.from_arrays([T0 + 100, T0 + 101], [frames.identity()] * 2)
    res = dv.rcs_pulse_dv(dv.PulseTable.from_arrays([T0], [1], [0.1], DT), CFG, att)
    assert res.rejections[0].kind is dv.RejectionKind.NO_ATTITUDE
    assert_allclose(res.dv_icrf, 0.0)


def test_virtual_accelerometer_cutoff() -> None:
    inc = np.tile([0.0, 0.0, 1e-3], (10, 1))
    assert dv.virtual_accelerometer_cutoff(inc, 4.5e-3) == 4
    assert dv.virtual_accelerometer_cutoff(inc, 1.0) is None
