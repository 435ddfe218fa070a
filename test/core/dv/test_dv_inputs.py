"""ΔV inputs (gnc_replay.core.dv.inputs): entry guards, rejections, attitude history."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from dv_scenarios import CFG, DT, T0, build_me_maneuver, build_rcs_maneuver
from numpy.testing import assert_allclose

from gnc_replay.core import dv, frames
from gnc_replay.errors import InputError


def test_bad_pulses_rejected_and_nothing_else_lost() -> None:
    att = dv.AttitudeHistory.from_arrays([T0 - 1, T0 + 5], [frames.identity()] * 2, max_gap_s=10.0)
    clean = dv.PulseTable.from_arrays([T0, T0 + 1, T0 + 2], [1, 2, 3], [0.05, 0.06, 0.07], DT)
    bad_t = [T0, T0 + 0.5, T0 + 1, T0 + 1.2, T0 + 1.4, T0 + 2]
    bad = dv.PulseTable.from_arrays(
        bad_t, [1, 9, 2, 4, 4, 3], [0.05, 0.05, 0.06, -0.01, 3.0, 0.07], DT
    )
    res_c = dv.rcs_pulse_dv(clean, CFG, att)
    res_b = dv.rcs_pulse_dv(bad, CFG, att)
    assert_allclose(res_b.dv_icrf.sum(axis=0), res_c.dv_icrf.sum(axis=0), rtol=1e-12)
    kinds = sorted(r.kind.value for r in res_b.rejections)
    assert kinds == ["bad_on_time", "bad_on_time", "unknown_thruster"]
    assert any("unknown thruster id 9" in r.message for r in res_b.rejections)
    nan = dv.PulseTable.from_arrays([T0], [1], [math.nan], DT)
    assert dv.rcs_pulse_dv(nan, CFG, att).rejections[0].kind is dv.RejectionKind.BAD_ON_TIME


@pytest.mark.parametrize("bad", [math.inf, -math.inf, 1e308, -1e308, 0.0, -0.125, 11.0])
def test_absurd_intervals_and_on_times_rejected_at_the_entry(bad: float) -> None:
    """inf / 1e308 / zero / negative intervals and on-times: the row is rejected and counted,
    its event flagged, every other row computed as without it (no overflow, no hang)."""
    modes, pulses, att, _ = build_rcs_maneuver()
    empty = dv.AccelTable.from_messages([])
    clean = dv.compute_events(modes, pulses, empty, att, CFG)
    t_bad = pulses.t[40]
    for on, iv, kind in ((0.05, bad, "bad_interval"), (bad, DT, "bad_on_time")):
        if kind == "bad_on_time" and bad == 0.0:
            continue  # a zero on-time is a valid (empty) pulse
        hurt = dv.PulseTable.from_arrays(
            np.append(pulses.t, t_bad),
            np.append(pulses.thruster_id, 2),
            np.append(pulses.on_time, on),
            np.append(pulses.interval, iv),
        )
        res = dv.compute_events(modes, hurt, empty, att, CFG)
        assert [r.kind.value for r in res.rejections] == [kind]
        assert res.counts[kind] == 1 and res.counts["pulses"] == len(pulses) + 1
        ev = next(e for e in res.events if e.event_id == "OTM-100")
        assert ev.flagged and kind in ev.flag_reason
        for e, c in zip(res.events, clean.events, strict=True):
            assert_allclose(e.dv_telemetry_icrf, c.dv_telemetry_icrf, rtol=1e-12)
    mv = build_me_maneuver()
    a = mv.accel
    j = 5  # a quiescent sample
    iv = a.interval.copy()
    iv[j] = bad
    res = dv.compute_events(
        mv.modes,
        mv.pulses,
        dv.AccelTable(
            a.t_end, iv, a.dn, a.thrust_direction, a.z_pre_aim, a.delta_z, a.engine_on, a.seq
        ),
        mv.attitude,
        CFG,
    )
    assert [r.kind.value for r in res.rejections] == ["bad_accel"]
    ev = next(e for e in res.events if e.event_id == "OTM-042")
    assert ev.flagged and ev.k_bias is not None and ev.k_bias.estimated
    assert ev.k_bias.k_bias == pytest.approx(2e-4, rel=0.01)


def test_sample_times_that_are_not_times_rejected() -> None:
    modes, pulses, att, _ = build_rcs_maneuver()
    hurt = dv.PulseTable.from_arrays(
        np.append(pulses.t, [math.nan, 1e300]),
        np.append(pulses.thruster_id, [1, 1]),
        np.append(pulses.on_time, [0.05, 0.05]),
        DT,
    )
    empty = dv.AccelTable.from_messages([])
    res = dv.compute_events(modes, hurt, empty, att, CFG)
    assert res.counts["bad_time"] == 2
    clean = dv.compute_events(modes, pulses, empty, att, CFG)
    assert [e.event_id for e in res.events] == [e.event_id for e in clean.events]
    with pytest.raises(InputError):
        dv.compute_events(
            [*modes[:-1], replace(modes[-1], stamp_ns=2**70)], pulses, empty, att, CFG
        )


def test_attitude_history_interpolation_and_gaps() -> None:
    q0 = frames.identity()
    q1 = frames.from_axis_angle([0, 0, 1], 0.2)
    att = dv.AttitudeHistory.from_arrays([T0, T0 + 1, T0 + 20], [q0, q1, q1], max_gap_s=2.0)
    q, ok = att.at([T0 + 0.5, T0 - 0.9, T0 - 1.1, T0 + 10, T0 + 20.9, T0 + 21.1])
    assert ok.tolist() == [True, True, False, False, True, False]
    assert_allclose(frames.to_rotvec(q[0]), [0, 0, 0.1], atol=1e-12)
