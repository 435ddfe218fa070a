"""Whole events (gnc_replay.core.dv.events.compute_events): main-engine and RCS maneuvers,
wheel biases, damaged input flagged and nothing else lost."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from dv_scenarios import CFG, DT, T0, angle, build_me_maneuver, build_rcs_maneuver, ns
from numpy.testing import assert_allclose

from gnc_replay.core import dv
from gnc_replay.core.accuracy import Parameter
from gnc_replay.core.telemetry import (
    Phase,
)


def test_main_engine_maneuver_event() -> None:
    mv = build_me_maneuver()
    res = dv.compute_events(mv.modes, mv.pulses, mv.accel, mv.attitude, CFG)
    assert not res.rejections
    (ev,) = [e for e in res.events if e.event_id == "OTM-042"]
    assert ev.kind is dv.EventKind.MAIN_ENGINE_MANEUVER
    assert not ev.flagged, ev.flag_reason
    names = {(c.name, c.source) for c in ev.components}
    assert ("burn", dv.Source.MAIN_ENGINE) in names
    for n in ("deadband_tightening", "yaw_turn", "offset_turn", "post_burn"):
        assert (n, dv.Source.RCS) in names
    assert "roll_turn" not in {c.name for c in ev.components}  # coupled only
    assert ev.k_bias is not None and ev.k_bias.estimated
    assert ev.k_bias.k_bias == pytest.approx(2e-4, rel=0.01)
    mis = ev.misalignment
    assert mis is not None and mis.applied and mis.axis_source == "attitude"
    me = next(c for c in ev.components if c.source is dv.Source.MAIN_ENGINE)
    # corrected ME part matches the truth: direction and magnitude (1 DN, 0.2 % bias est.)
    assert angle(me.dv_icrf, mv.truth_me) < 1e-6
    assert math.degrees(angle(mis.dv_biased_icrf, mv.truth_me)) == pytest.approx(0.9, abs=1e-3)
    assert_allclose(me.dv_icrf, mv.truth_me, atol=2e-4)
    assert_allclose(ev.dv_telemetry_icrf, mv.truth_me + mv.truth_rcs, atol=2e-4)
    # the sum of the components and of the increments is the telemetry total
    assert_allclose(sum(c.dv_icrf for c in ev.components), ev.dv_telemetry_icrf, atol=1e-12)
    mine = res.increments.event == res.events.index(ev)
    assert_allclose(res.increments.dv_icrf[mine].sum(axis=0), ev.dv_telemetry_icrf, atol=1e-12)
    assert ns(mv.burn[0]) < ev.epoch_ns < ns(mv.burn[1])
    # Goodson ML beats Roth Table 2 on a 5 m/s burn: the estimate is the commanded burn
    # plus the telemetered turns, deadband and post-burn firings
    assert ev.source == "apriori"
    assert_allclose(ev.dv_icrf, mv.commanded + mv.truth_rcs, atol=1e-12)
    u, _, _ = dv.local_frame(ev.dv_icrf)
    burn_mag_sigma = math.hypot(1.8e-3, 3e-4 * np.linalg.norm(mv.commanded))
    assert float(u @ ev.covariance_icrf @ u) == pytest.approx(burn_mag_sigma**2, rel=0.05)
    ra, dec = ev.ra_dec_deg
    assert 0.0 <= ra < 360.0 and -90 <= dec <= 90
    assert ev.pointing_plane is not None


def test_misalignment_removes_the_pointing_bias_in_every_maneuver_attitude() -> None:
    """Without eq. 3 the ME part is 0.9 deg off; with it, on the truth."""
    mv = build_me_maneuver(with_offset_phase=False)  # axis from config
    res = dv.compute_events(mv.modes, mv.pulses, mv.accel, mv.attitude, CFG)
    (ev,) = [e for e in res.events if e.event_id == "OTM-042"]
    assert ev.misalignment is not None and ev.misalignment.axis_source == "config"
    me = next(c for c in ev.components if c.source is dv.Source.MAIN_ENGINE)
    assert angle(me.dv_icrf, mv.truth_me) < 1e-6


def test_pre_aim_lead_inside_the_burn_phase_is_the_quiescent_period() -> None:
    """The simulator's layout: the burn phase opens with the 15 s pre-aim lead, engine off."""
    mv = build_me_maneuver(k_bias=3e-4)
    b0 = ns(mv.burn[0])
    modes = [
        replace(m, stamp_ns=b0 - ns(T0 + 20.0) + ns(T0)) if m.phase == Phase.BURN else m
        for m in mv.modes
    ]
    res = dv.compute_events(modes, mv.pulses, mv.accel, mv.attitude, CFG)
    ev = next(e for e in res.events if e.event_id == "OTM-042")
    assert ev.k_bias is not None and ev.k_bias.estimated
    assert ev.k_bias.k_bias == pytest.approx(3e-4, rel=0.01)
    me = next(c for c in ev.components if c.source is dv.Source.MAIN_ENGINE)
    assert me.n_samples == round(30.0 / DT)
    assert_allclose(me.dv_icrf, mv.truth_me, atol=2e-4)


def test_no_quiescent_period_uses_configured_bias_and_flags() -> None:
    mv = build_me_maneuver(k_bias=0.0, quiescent_s=2.0)
    res = dv.compute_events(mv.modes, mv.pulses, mv.accel, mv.attitude, CFG)
    (ev,) = [e for e in res.events if e.event_id == "OTM-042"]
    assert ev.k_bias is not None and not ev.k_bias.estimated
    assert "quiescent" in ev.flag_reason
    me = next(c for c in ev.components if c.source is dv.Source.MAIN_ENGINE)
    assert_allclose(me.dv_icrf, mv.truth_me, atol=2e-4)


def test_accel_counts_without_a_burn_rejected_nothing_else_lost() -> None:
    mv = build_me_maneuver()
    clean = dv.compute_events(mv.modes, mv.pulses, mv.accel, mv.attitude, CFG)
    stray_t = mv.burn[1] + 100.0  # during the unwinds
    a = mv.accel
    accel = dv.AccelTable.from_arrays(
        np.append(a.t_end, stray_t),
        np.append(a.interval, DT),
        np.append(a.dn, 5000),
        np.vstack((a.thrust_direction, a.thrust_direction[:1])),
        np.append(a.z_pre_aim, a.z_pre_aim[0]),
        np.append(a.delta_z, 0.0),
        np.append(a.engine_on, True),
        np.append(a.seq, 99999),
    )
    res = dv.compute_events(mv.modes, mv.pulses, accel, mv.attitude, CFG)
    assert [r.kind for r in res.rejections] == [dv.RejectionKind.ACCEL_WITHOUT_BURN]
    assert "seq 99999" in res.rejections[0].where
    assert res.counts["accel_without_burn"] == 1
    ev = next(e for e in res.events if e.event_id == "OTM-042")
    ev_c = next(e for e in clean.events if e.event_id == "OTM-042")
    assert ev.flagged and "accel_without_burn" in ev.flag_reason and ev.n_rejected == 1
    assert_allclose(ev.dv_telemetry_icrf, ev_c.dv_telemetry_icrf, atol=1e-15)


def test_burn_without_attitude_rejected_and_flagged() -> None:
    mv = build_me_maneuver()
    keep = (mv.attitude.t < mv.burn[0] + 5) | (mv.attitude.t > mv.burn[1] - 5)
    att = dv.AttitudeHistory.from_arrays(mv.attitude.t[keep], mv.attitude.q[keep], max_gap_s=1.0)
    res = dv.compute_events(mv.modes, mv.pulses, mv.accel, att, CFG)
    ev = next(e for e in res.events if e.event_id == "OTM-042")
    n_gap = int(
        np.sum(
            (mv.accel.t_end - DT / 2 > mv.burn[0] + 5.5)
            & (mv.accel.t_end - DT / 2 < mv.burn[1] - 5.5)
        )
    )
    assert res.counts["no_attitude"] >= n_gap > 0
    assert ev.flagged and "no_attitude" in ev.flag_reason
    assert all("burn without attitude" in r.message for r in res.rejections)
    # the rest of the burn is kept
    me = next(c for c in ev.components if c.source is dv.Source.MAIN_ENGINE)
    assert 0.0 < me.magnitude < np.linalg.norm(mv.truth_me)


def test_unknown_thruster_in_a_maneuver_flags_it_and_keeps_the_rest() -> None:
    mv = build_me_maneuver()
    p = mv.pulses
    t_bad = mv.burn[1] + 30.0
    pulses = dv.PulseTable.from_arrays(
        np.append(p.t, t_bad), np.append(p.thruster_id, 42), np.append(p.on_time, 0.05), DT
    )
    res = dv.compute_events(mv.modes, pulses, mv.accel, mv.attitude, CFG)
    clean = dv.compute_events(mv.modes, mv.pulses, mv.accel, mv.attitude, CFG)
    ev = next(e for e in res.events if e.event_id == "OTM-042")
    ev_c = next(e for e in clean.events if e.event_id == "OTM-042")
    assert ev.flagged and "unknown_thruster" in ev.flag_reason
    assert res.counts["unknown_thruster"] == 1
    assert_allclose(ev.dv_telemetry_icrf, ev_c.dv_telemetry_icrf, atol=1e-15)


def test_rcs_maneuver_virtual_accelerometer_and_other_events() -> None:
    modes, pulses, att, cmd = build_rcs_maneuver()
    res = dv.compute_events(modes, pulses, dv.AccelTable.from_messages([]), att, CFG)
    kinds = {e.event_id: e.kind for e in res.events}
    assert kinds["OTM-100"] is dv.EventKind.RCS_MANEUVER
    assert kinds["RWA-BIAS-1"] is dv.EventKind.WHEEL_BIAS
    others = [e for e in res.events if e.kind is dv.EventKind.OTHER_RCS]
    assert len(others) == 1 and others[0].event_id.startswith("RCS@")
    ev = next(e for e in res.events if e.event_id == "OTM-100")
    va = ev.virtual_accelerometer
    assert va is not None and va.terminated
    assert va.burn == pytest.approx(0.05, abs=va.tolerance)
    assert {c.name for c in ev.components} == {"burn", "deadband_tightening"}
    assert not ev.flagged
    # telemetry along the burn attitude; estimate = hybrid per parameter
    assert angle(ev.dv_telemetry_icrf, cmd) < 1e-12
    mag = next(c for c in ev.uncertainty.choices if c.parameter is Parameter.MAGNITUDE)
    assert mag.sigma_telemetry == pytest.approx(0.02 * 0.05)  # 2 % thrust calibration


def test_wheel_bias_uncertainty_is_two_percent_and_one_degree() -> None:
    modes, pulses, att, _ = build_rcs_maneuver()
    res = dv.compute_events(modes, pulses, dv.AccelTable.from_messages([]), att, CFG)
    ev = next(e for e in res.events if e.event_id == "RWA-BIAS-1")
    y = ev.magnitude
    assert ev.source == "telemetry"
    u, east, north = dv.local_frame(ev.dv_icrf)
    assert_allclose(u @ ev.covariance_icrf @ u, (0.02 * y) ** 2, rtol=1e-9)
    assert_allclose(east @ ev.covariance_icrf @ east, (y * math.radians(1.0)) ** 2, rtol=1e-9)
    assert_allclose(north @ ev.covariance_icrf @ north, (y * math.radians(1.0)) ** 2, rtol=1e-9)
    assert_allclose(ev.covariance_icrf, ev.covariance_icrf.T)
    assert np.all(np.linalg.eigvalsh(ev.covariance_icrf) > 0)
