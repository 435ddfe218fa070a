"""Roth eq. 1–3, segmentation and event uncertainty (gnc_replay.core.dv), against analytic
cases and properties."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gnc_replay.core import dv, frames
from gnc_replay.core.accuracy import Parameter
from gnc_replay.core.telemetry import (
    NS_PER_S,
    AacsModeState,
    AccelCounts,
    ControlMode,
    Phase,
    ThrusterPulses,
)
from gnc_replay.errors import ConfigError, InputError

CFG = dv.load_propulsion_config()
T0 = 1.5e9  # POSIX s
DT = 0.125


def angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.atan2(float(np.linalg.norm(np.cross(a, b))), float(np.dot(a, b)))


def ns(t: float) -> int:
    return round(t * NS_PER_S)


# --- configuration --------------------------------------------------------------------


def test_config_values_and_geometry() -> None:
    assert CFG.mass_kg > 0
    assert CFG.main_engine.thrust_n == 445.0
    assert CFG.accelerometer.k_sf == pytest.approx(4e-5)
    assert CFG.accelerometer.z_pre_aim == pytest.approx(math.cos(math.radians(6.0)))
    assert math.degrees(CFG.main_engine.misalignment_rad) == pytest.approx(0.9)
    assert len(CFG.rcs.thrusters) == 8
    unc = [t for t in CFG.rcs.thrusters if not t.coupled]
    assert len(unc) == 4
    for t in unc:
        assert_allclose(t.direction, [0.0, 0.0, -1.0])
    # each coupled pair: zero net force, non-zero torque about Z only
    for t in CFG.rcs.thrusters:
        if t.coupled:
            p = CFG.rcs.thruster(t.pair or -1)
            assert p is not None
            assert_allclose(t.direction + p.direction, 0.0, atol=1e-12)
            torque = np.cross(t.position_m, t.direction) + np.cross(p.position_m, p.direction)
            assert_allclose(torque[:2], 0.0, atol=1e-12)
            assert abs(torque[2]) > 0.1
    g = CFG.gates[dv.EventKind.MAIN_ENGINE_MANEUVER]
    assert g.fixed_magnitude == pytest.approx(1.8e-3)
    assert g.proportional_magnitude == pytest.approx(3e-4)
    assert g.proportional_pointing == pytest.approx(0.55e-3)


def test_config_rejects_bad_values(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import yaml

    data = yaml.safe_load(dv.default_config_path().read_text())
    data["telemetry_accuracy"]["rcs_thrust_calibration_fraction"] = 0.01
    with pytest.raises(ConfigError, match="2 %"):
        dv.parse_propulsion_config(data)
    data = yaml.safe_load(dv.default_config_path().read_text())
    data["rcs"]["thrusters"][4]["direction"] = [0.0, 1.0, 0.0]
    with pytest.raises(ConfigError, match="cancel"):
        dv.parse_propulsion_config(data)
    with pytest.raises(ConfigError, match="Gates model"):
        dv.load_propulsion_config(gates_main_engine="nope")
    with pytest.raises(ConfigError, match="cannot read"):
        dv.load_propulsion_config(tmp_path / "missing.yaml")


# --- eq. 1 --------------------------------------------------------------------------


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


def test_pulse_without_attitude_rejected() -> None:
    att = dv.AttitudeHistory.from_arrays([T0 + 100, T0 + 101], [frames.identity()] * 2)
    res = dv.rcs_pulse_dv(dv.PulseTable.from_arrays([T0], [1], [0.1], DT), CFG, att)
    assert res.rejections[0].kind is dv.RejectionKind.NO_ATTITUDE
    assert_allclose(res.dv_icrf, 0.0)


def test_virtual_accelerometer_cutoff() -> None:
    inc = np.tile([0.0, 0.0, 1e-3], (10, 1))
    assert dv.virtual_accelerometer_cutoff(inc, 4.5e-3) == 4
    assert dv.virtual_accelerometer_cutoff(inc, 1.0) is None


# --- eq. 2 --------------------------------------------------------------------------


def test_k_bias_estimate() -> None:
    b = dv.estimate_k_bias([10] * 100, [DT] * 100, CFG.accelerometer)
    assert b.estimated and b.n_samples == 100
    assert_allclose(b.k_bias, CFG.accelerometer.k_sf * 10 / DT)
    short = dv.estimate_k_bias([1] * 10, [DT] * 10, CFG.accelerometer)
    assert not short.estimated and short.k_bias == CFG.accelerometer.k_bias_default


def test_main_engine_increment_analytic() -> None:
    att = dv.AttitudeHistory.from_arrays([T0 - 1, T0 + 5], [frames.identity()] * 2, max_gap_s=10.0)
    u = CFG.main_engine.thrust_direction_body
    acc = dv.AccelTable.from_arrays(
        [T0 + DT, T0 + 2 * DT], DT, [1000, 1001], u, 0.99, [0.001, -0.002], True
    )
    k_bias = 3e-4
    out, _, ok, rej = dv.me_increment_dv(acc, np.arange(2), k_bias, CFG, att)
    assert ok.all() and not rej
    k = CFG.accelerometer.k_sf
    assert_allclose(out[0], (k * 1000 - k_bias * DT) / (0.99 + 0.001) * u, rtol=1e-12)
    assert_allclose(out[1], (k * 1001 - k_bias * DT) / (0.99 - 0.002) * u, rtol=1e-12)
    bad = dv.AccelTable.from_arrays([T0 + DT], DT, [5], u, 0.3, 0.0, True)
    _, _, ok, rej = dv.me_increment_dv(bad, np.arange(1), 0.0, CFG, att)
    assert not ok[0] and rej[0].kind is dv.RejectionKind.BAD_ACCEL


# --- eq. 3 --------------------------------------------------------------------------


def _offset_turn_case() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Desired ΔV d; attitude q1 after an offset turn of +0.9 deg about body axis a."""
    n_body = CFG.main_engine.thrust_direction_body
    a = CFG.main_engine.offset_turn_axis_body
    ang = CFG.main_engine.misalignment_rad
    d = frames.unit_from_ra_dec(123.0, -34.0)
    # q0: nominal thrust direction along d
    axis = np.cross(n_body, [0.0, 0.0, 1.0])
    q_seed = frames.from_axis_angle(axis, 0.7)
    # rotate q_seed so that R(q0)^T n_body = d
    v = frames.rotate_to_j2000(q_seed, n_body)
    corr = np.cross(v, d)
    q0 = frames.multiply(q_seed, frames.from_axis_angle(corr, -angle(v, d)))
    assert_allclose(frames.rotate_to_j2000(q0, n_body), d, atol=1e-12)
    q1 = frames.step(q0, ang * a)
    m_body = frames.rotate_to_j2000(frames.from_axis_angle(a, ang), n_body)  # Rot(a, -ang)·n
    truth = frames.rotate_to_j2000(q1, m_body)
    tel = frames.rotate_to_j2000(q1, n_body)
    return d, q0, q1, truth, tel


def test_offset_turn_makes_the_actual_thrust_point_as_desired() -> None:
    d, _, _, truth, tel = _offset_turn_case()
    assert angle(truth, d) < 1e-12
    assert math.degrees(angle(tel, d)) == pytest.approx(0.9, abs=1e-9)


def test_misalignment_correction_sign() -> None:
    """TURN about the ANTI-offset axis removes the 0.9 deg bias; about the offset axis it
    doubles it to 1.8 deg."""
    d, q0, q1, truth, tel = _offset_turn_case()
    a = CFG.main_engine.offset_turn_axis_body
    ang = CFG.main_engine.misalignment_rad
    for q_pre in (q0, q1):  # the axis is invariant under the turn: either frame works
        fixed = dv.correct_misalignment(5.0 * tel, q_pre, a, ang)
        assert angle(fixed, d) < 1e-9
        assert_allclose(np.linalg.norm(fixed), 5.0)
        doubled = dv.correct_misalignment(5.0 * tel, q_pre, -a, ang)
        assert math.degrees(angle(doubled, d)) == pytest.approx(1.8, abs=1e-9)
    assert_allclose(dv.correct_misalignment(tel, q1, a, ang), truth, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    rv=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    ax=st.lists(st.floats(-1, 1), min_size=3, max_size=3),
    v=st.lists(st.floats(-10, 10), min_size=3, max_size=3),
    ang=st.floats(0.0, 0.1),
)
def test_eq3_matrix_is_a_rotation_about_the_anti_offset_axis(
    rv: list[float], ax: list[float], v: list[float], ang: float
) -> None:
    a = np.asarray(ax)
    if np.linalg.norm(a) < 1e-3:
        return
    a = a / np.linalg.norm(a)
    q = frames.from_rotvec(rv)
    out = dv.correct_misalignment(v, q, a, ang)
    a_icrf = frames.rotate_to_j2000(q, a)
    # R(from_axis_angle(k, θ)) = exp(θ[k×]): rotate_to_body turns v by +θ about k
    expect = frames.rotate_to_body(frames.from_axis_angle(-a_icrf, ang), v)
    assert_allclose(out, expect, atol=1e-9)


def test_offset_turn_recovered_from_attitude() -> None:
    _, q0, q1, _, _ = _offset_turn_case()
    ax, ang = dv.offset_turn_from_attitude(q0, q1)
    assert_allclose(ax, CFG.main_engine.offset_turn_axis_body, atol=1e-9)
    assert ang == pytest.approx(CFG.main_engine.misalignment_rad, rel=1e-9)


# --- a whole main-engine maneuver --------------------------------------------------------


@dataclass
class Maneuver:
    modes: list[AacsModeState]
    pulses: dv.PulseTable
    accel: dv.AccelTable
    attitude: dv.AttitudeHistory
    truth_me: np.ndarray
    truth_rcs: np.ndarray
    desired: np.ndarray
    commanded: np.ndarray
    burn: tuple[float, float]


def build_me_maneuver(
    *,
    k_bias: float = 2e-4,
    burn_s: float = 30.0,
    quiescent_s: float = 20.0,
    with_offset_phase: bool = True,
) -> Maneuver:
    """Earth-point → roll, yaw, offset turn → burn → unwinds, at 8 Hz, with truth."""
    rng = np.random.default_rng(7)
    n_body = CFG.main_engine.thrust_direction_body
    a = CFG.main_engine.offset_turn_axis_body
    ang = CFG.main_engine.misalignment_rad
    roll, yaw = math.radians(-40.0), math.radians(-70.0)
    plan = [  # (phase, control, duration s, body rotation vector over the phase)
        (Phase.DEADBAND_TIGHTENING, ControlMode.RCS, 30.0, np.zeros(3)),
        (Phase.ROLL_TURN, ControlMode.RCS, 60.0, roll * np.array([0, 0, 1.0])),
        (Phase.YAW_TURN, ControlMode.RCS, 60.0, yaw * np.array([0, 1.0, 0])),
        (Phase.OFFSET_TURN, ControlMode.RCS, 20.0, ang * a),
        (Phase.NONE, ControlMode.RCS, quiescent_s + 5.0, np.zeros(3)),
        (Phase.BURN, ControlMode.MAIN_ENGINE, burn_s, np.zeros(3)),
        (Phase.OFFSET_UNWIND, ControlMode.RCS, 20.0, -ang * a),
        (Phase.YAW_UNWIND, ControlMode.RCS, 60.0, -yaw * np.array([0, 1.0, 0])),
        (Phase.ROLL_UNWIND, ControlMode.RCS, 60.0, -roll * np.array([0, 0, 1.0])),
        (Phase.POST_BURN, ControlMode.RCS, 30.0, np.zeros(3)),
    ]
    if not with_offset_phase:
        plan[3] = (Phase.NONE, ControlMode.RCS, 20.0, ang * a)
    q_earth = frames.from_rotvec([0.3, -1.1, 0.4])
    deltas = []
    modes = []
    t = T0
    bounds = {}
    for k, (ph, ctl, dur, rot) in enumerate(plan):
        steps = round(dur / DT)
        deltas.append(np.tile(rot / steps, (steps, 1)))
        modes.append(AacsModeState(ns(t), ctl, ph, "OTM-042", None, seq=k))
        bounds[ph] = (t, t + dur)
        t += dur
    modes.append(AacsModeState(ns(t), ControlMode.RWA, Phase.NONE, "", None, seq=len(plan)))
    q_hist = frames.integrate(q_earth, np.concatenate(deltas))
    t_hist = T0 + DT * np.arange(q_hist.shape[0])
    att = dv.AttitudeHistory.from_arrays(t_hist, q_hist)
    b0, b1 = bounds[Phase.BURN]
    q_burn = q_hist[round((b0 - T0) / DT)]
    m_body = frames.rotate_to_j2000(frames.from_axis_angle(a, ang), n_body)  # Rot(a, -ang)·n
    desired = frames.rotate_to_j2000(q_burn, m_body)
    acc_true = CFG.main_engine.thrust_n / CFG.mass_kg
    # accelerometer: quiescent (bias only) then burn, DN with carried quantization
    z = CFG.accelerometer.z_pre_aim
    k_sf = CFG.accelerometer.k_sf
    t_q = np.arange(b0 - quiescent_s, b0, DT) + DT
    t_b = np.arange(b0, b1, DT) + DT
    true_dv = np.concatenate((np.zeros(t_q.size), np.full(t_b.size, acc_true * DT)))
    counts = (true_dv * z + k_bias * DT) / k_sf
    cum = np.floor(np.cumsum(counts))
    dn = np.diff(np.concatenate(([0.0], cum))).astype(np.int64)
    t_a = np.concatenate((t_q, t_b))
    on = np.concatenate((np.zeros(t_q.size, bool), np.ones(t_b.size, bool)))
    accel = dv.AccelTable.from_arrays(t_a, DT, dn, n_body, z, 0.0, on)
    truth_me = acc_true * burn_s * desired
    # RCS: uncoupled pulses in turns, deadband tightening and post-burn; coupled in roll
    rows_t: list[float] = []
    rows_id: list[int] = []
    rows_w: list[float] = []
    for ph in (Phase.DEADBAND_TIGHTENING, Phase.YAW_TURN, Phase.OFFSET_TURN, Phase.POST_BURN):
        if ph not in bounds:
            continue
        lo, hi = bounds[ph]
        for tr in np.sort(rng.uniform(lo + 1, hi - 1, 6)):
            rows_t.append(T0 + DT * math.floor((tr - T0) / DT))
            rows_id.append(int(rng.integers(1, 5)))
            rows_w.append(float(rng.uniform(0.01, 0.1)))
    lo, hi = bounds[Phase.ROLL_TURN]
    for tt in (lo + 5, hi - 5):
        rows_t += [tt, tt]
        rows_id += [5, 7]
        rows_w += [0.1, 0.1]
    pulses = dv.PulseTable.from_arrays(rows_t, rows_id, rows_w, DT)
    truth_rcs = dv.rcs_pulse_dv(pulses, CFG, att).dv_icrf.sum(axis=0)
    commanded = acc_true * burn_s * desired
    modes = [replace(m, commanded_dv_icrf=commanded) if m.event_id else m for m in modes]
    return Maneuver(modes, pulses, accel, att, truth_me, truth_rcs, desired, commanded, (b0, b1))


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


# --- RCS maneuver, wheel bias, other RCS ------------------------------------------------------


def build_rcs_maneuver(
    commanded_m_s: float = 0.05,
) -> tuple[list[AacsModeState], dv.PulseTable, dv.AttitudeHistory, np.ndarray]:
    q = frames.from_rotvec([0.2, 0.5, -0.3])
    att = dv.AttitudeHistory.from_arrays([T0 - 10, T0 + 1000], [q, q], max_gap_s=2000.0)
    direction = frames.rotate_to_j2000(q, [0.0, 0.0, -1.0])
    cmd = commanded_m_s * direction
    # virtual accelerometer: all four Z thrusters on until eq. 1 reaches the command
    b0 = T0 + 60.0
    n_max = 20000
    t = b0 + DT * np.arange(n_max)
    rows_t = np.repeat(t, 4)
    ids = np.tile([1, 2, 3, 4], n_max)
    w = np.full(4 * n_max, DT)
    full = dv.PulseTable.from_arrays(rows_t, ids, w, DT)
    inc = dv.rcs_pulse_dv(full, CFG, att).dv_icrf.reshape(n_max, 4, 3).sum(axis=1)
    k = dv.virtual_accelerometer_cutoff(inc, commanded_m_s)
    assert k is not None
    n_burn = k + 1
    b1 = b0 + n_burn * DT
    post = [b1 + 130.0 + 0.5 * j for j in range(8)]  # deadband tightening firings
    pulses = dv.PulseTable.from_arrays(
        np.concatenate((rows_t[: 4 * n_burn], post)),
        np.concatenate((ids[: 4 * n_burn], [1, 2, 3, 4] * 2)),
        np.concatenate((w[: 4 * n_burn], [0.04] * 8)),
        DT,
    )
    modes = [
        AacsModeState(ns(T0), ControlMode.RWA, Phase.YAW_TURN, "OTM-100", cmd),
        AacsModeState(ns(b0), ControlMode.RCS, Phase.BURN, "OTM-100", cmd),
        AacsModeState(ns(b1), ControlMode.RCS, Phase.POST_BURN, "OTM-100", cmd),
        AacsModeState(ns(b1 + 120), ControlMode.RCS, Phase.DEADBAND_TIGHTENING, "OTM-100", cmd),
        AacsModeState(ns(b1 + 200), ControlMode.RWA, Phase.YAW_UNWIND, "OTM-100", cmd),
        AacsModeState(ns(b1 + 300), ControlMode.RWA, Phase.NONE, "", None),
        AacsModeState(ns(b1 + 400), ControlMode.RCS, Phase.WHEEL_BIAS, "RWA-BIAS-1", None),
        AacsModeState(ns(b1 + 500), ControlMode.RCS, Phase.NONE, "", None),
        AacsModeState(ns(b1 + 600), ControlMode.RWA, Phase.NONE, "", None),
    ]
    extra = dv.PulseTable.from_arrays(
        [b1 + 410, b1 + 420, b1 + 550, b1 + 560], [1, 3, 2, 4], [0.1, 0.1, 0.03, 0.03], DT
    )
    pulses = dv.PulseTable.from_arrays(
        np.concatenate((pulses.t, extra.t)),
        np.concatenate((pulses.thruster_id, extra.thruster_id)),
        np.concatenate((pulses.on_time, extra.on_time)),
        DT,
    )
    return modes, pulses, att, cmd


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


# --- uncertainty -------------------------------------------------------------------------


def test_event_uncertainty_choices_goodson_ml_vs_conservative() -> None:
    d = frames.unit_from_ra_dec(200.0, 30.0)
    cmd = 5.0 * d
    tel = 5.003 * frames.unit_from_ra_dec(200.05, 30.02)
    kind = dv.EventKind.MAIN_ENGINE_MANEUVER
    ml = dv.event_uncertainty(tel, kind, CFG, cmd)
    sig = {c.parameter: c for c in ml.choices}
    assert sig[Parameter.MAGNITUDE].sigma_telemetry == pytest.approx(6.47e-3)
    assert sig[Parameter.MAGNITUDE].sigma_apriori == pytest.approx(math.hypot(1.8e-3, 5 * 3e-4))
    assert sig[Parameter.RA_NORMALIZED].sigma_telemetry == pytest.approx(5 * math.radians(0.056))
    assert ml.source == "apriori"
    assert_allclose(ml.dv_icrf, cmd, atol=1e-12)
    cons = dv.load_propulsion_config(gates_main_engine="goodson_conservative")
    c = dv.event_uncertainty(tel, kind, cons, cmd)
    assert c.source == "telemetry"
    assert_allclose(c.dv_icrf, tel, atol=1e-12)
    u, east, north = dv.local_frame(tel)
    assert_allclose(c.covariance_icrf @ u, 6.47e-3**2 * u, atol=1e-15)
    assert_allclose(east @ c.covariance_icrf @ east, (5 * math.radians(0.056)) ** 2)
    assert_allclose(north @ c.covariance_icrf @ north, (5 * math.radians(0.046)) ** 2)
    # no commanded dV: telemetry only
    assert dv.event_uncertainty(tel, kind, CFG, None).source == "telemetry"


def test_hybrid_estimate_mixes_parameters() -> None:
    cfg = replace(
        CFG,
        gates={
            **CFG.gates,
            dv.EventKind.MAIN_ENGINE_MANEUVER: dv.GatesModel(1.8e-3, 3e-4, 0.0, 2e-3),
        },
    )
    cmd = 5.0 * frames.unit_from_ra_dec(10.0, -20.0)
    tel = 5.01 * frames.unit_from_ra_dec(10.1, -20.05)
    u = dv.event_uncertainty(tel, dv.EventKind.MAIN_ENGINE_MANEUVER, cfg, cmd)
    assert u.source == "telemetry+apriori"
    ra, dec = frames.ra_dec_deg(u.dv_icrf)
    assert float(np.linalg.norm(u.dv_icrf)) == pytest.approx(5.0)  # a-priori magnitude
    assert float(ra) == pytest.approx(10.1) and float(dec) == pytest.approx(-20.05)


def test_maneuver_uncertainty_adds_the_telemetered_small_forces() -> None:
    kind = dv.EventKind.MAIN_ENGINE_MANEUVER
    cmd = 5.0 * frames.unit_from_ra_dec(40.0, 10.0)
    burn = 5.002 * frames.unit_from_ra_dec(40.01, 10.0)
    other = np.array([0.003, -0.004, 0.001])
    m = dv.maneuver_uncertainty(burn, other, kind, CFG, cmd)
    b = dv.event_uncertainty(burn, kind, CFG, cmd)
    o = dv.event_uncertainty(other, dv.EventKind.OTHER_RCS, CFG)
    assert_allclose(m.dv_icrf, b.dv_icrf + other)
    assert_allclose(m.covariance_icrf, b.covariance_icrf + o.covariance_icrf)
    assert m.choices == b.choices


def test_configured_crossovers() -> None:
    x = dv.configured_crossovers(CFG)[dv.EventKind.MAIN_ENGINE_MANEUVER]
    mag = x[0]
    assert mag.magnitude == pytest.approx(math.sqrt(6.47**2 - 1.8**2) / 0.0003 / 1000, rel=1e-9)
    assert not mag.telemetry_better_below  # the a priori wins for small maneuvers
    assert 20.0 < mag.magnitude < 21.0  # near Roth's 20.5 m/s
    # Goodson ML pointing (fixed ~0) beats the 0.056/0.046 deg telemetry at any magnitude
    for c in x[1:]:
        assert c.magnitude < 1e-4 and c.telemetry_better_below
    cons = dv.configured_crossovers(
        dv.load_propulsion_config(gates_main_engine="goodson_conservative")
    )
    c = cons[dv.EventKind.MAIN_ENGINE_MANEUVER]
    assert c[0].magnitude == pytest.approx(math.sqrt(6.47**2 - 1.8**2) / 0.002 / 1000, rel=1e-9)
    assert "crossover" in c[0].describe()


def test_pointing_plane_error_analytic() -> None:
    cmd = np.array([2.0, 0.0, 0.0])
    sc_x = np.array([0.3, 1.0, 0.0])  # projects onto ICRF +Y in the pointing plane
    ach = np.array([2.001, 0.002, -0.001])
    pp = dv.pointing_plane_error(ach, cmd, sc_x, np.diag([1e-6, 4e-6, 9e-6]))
    # pointing plane: X = +Y_icrf (projected s/c X), Y = Z × X = +Z_icrf
    assert pp.x == pytest.approx(0.002) and pp.y == pytest.approx(-0.001)
    assert pp.magnitude_error == pytest.approx(float(np.linalg.norm(ach)) - 2.0)
    assert pp.angle_rad == pytest.approx(math.atan2(math.hypot(0.002, 0.001), 2.001))
    assert_allclose(pp.covariance_xy, np.diag([4e-6, 9e-6]))
    f = dv.pointing_plane_frame(cmd, sc_x)
    assert_allclose(f @ f.T, np.eye(3), atol=1e-12)
    assert_allclose(np.cross(f[0], f[1]), f[2], atol=1e-12)


def test_ra_wraps_to_0_360() -> None:
    att = dv.AttitudeHistory.from_arrays([T0 - 1, T0 + 1], [frames.identity()] * 2)
    ev = dv.event_uncertainty([1.0, -1e-6, 0.0], dv.EventKind.OTHER_RCS, CFG)
    ra, _ = frames.ra_dec_deg(ev.dv_icrf)
    assert 359.0 < float(ra) < 360.0
    del att


def test_segmentation_of_modes() -> None:
    m = [
        AacsModeState(ns(T0), ControlMode.RCS, Phase.NONE, ""),
        AacsModeState(ns(T0 + 10), ControlMode.RCS, Phase.ROLL_TURN, "OTM-1"),
        AacsModeState(ns(T0 + 20), ControlMode.RCS, Phase.ROLL_TURN, "OTM-1"),
        AacsModeState(ns(T0 + 30), ControlMode.MAIN_ENGINE, Phase.BURN, "OTM-1"),
        AacsModeState(ns(T0 + 40), ControlMode.RWA, Phase.NONE, ""),
        AacsModeState(ns(T0 + 50), ControlMode.RCS, Phase.NONE, ""),
    ]
    segs = dv.segment(m, start_ns=ns(T0 - 5), end_ns=ns(T0 + 60))
    # the lead-in joins the first unnamed arc; RWA and RCS after the maneuver are one arc
    assert [s.kind for s in segs] == [
        dv.EventKind.OTHER_RCS,
        dv.EventKind.MAIN_ENGINE_MANEUVER,
        dv.EventKind.OTHER_RCS,
    ]
    assert (segs[0].start_ns, segs[0].end_ns) == (ns(T0 - 5), ns(T0 + 10))
    me = segs[1]
    assert [r.phase for r in me.runs] == [Phase.ROLL_TURN, Phase.BURN]
    assert me.runs[0].end_ns == ns(T0 + 30) and me.end_ns == ns(T0 + 40)
    after = segs[2]
    assert (after.start_ns, after.end_ns) == (ns(T0 + 40), ns(T0 + 60))
    assert [r.control for r in after.runs] == [ControlMode.RWA, ControlMode.RCS]
    assert after.event_id == "RCS@2017-07-14T02:40:40.000Z"
    assert all(not s.named for s in segs if s.event_id.startswith("RCS@"))
    # a first named record: the lead-in is an arc of its own
    segs = dv.segment(m[1:], start_ns=ns(T0 - 5), end_ns=ns(T0 + 60))
    assert [(s.kind, s.start_ns) for s in segs][:2] == [
        (dv.EventKind.OTHER_RCS, ns(T0 - 5)),
        (dv.EventKind.MAIN_ENGINE_MANEUVER, ns(T0 + 10)),
    ]


def test_other_rcs_arcs_are_cut_at_the_maximum_span() -> None:
    """An unnamed arc is cut every max span from its start, runs split at the cut; a named
    record ends it early."""
    m = [
        AacsModeState(ns(T0), ControlMode.RWA, Phase.NONE, ""),
        AacsModeState(ns(T0 + 250), ControlMode.RCS, Phase.NONE, ""),
        AacsModeState(ns(T0 + 330), ControlMode.RWA, Phase.NONE, ""),
        AacsModeState(ns(T0 + 350), ControlMode.RCS, Phase.WHEEL_BIAS, "RWA-BIAS-7"),
        AacsModeState(ns(T0 + 360), ControlMode.RWA, Phase.NONE, ""),
    ]
    segs = dv.segment(m, end_ns=ns(T0 + 500), max_unnamed_span_ns=ns(T0 + 100) - ns(T0))
    spans = [(s.start_ns - ns(T0), s.end_ns - ns(T0)) for s in segs]
    assert [(a / 1e9, b / 1e9) for a, b in spans] == [
        (0, 100),
        (100, 200),
        (200, 300),
        (300, 350),
        (350, 360),
        (360, 460),
        (460, 500),
    ]
    third = segs[2]
    assert [(r.control, r.start_ns, r.end_ns) for r in third.runs] == [
        (ControlMode.RWA, ns(T0 + 200), ns(T0 + 250)),
        (ControlMode.RCS, ns(T0 + 250), ns(T0 + 300)),
    ]
    assert segs[3].runs[0].control == ControlMode.RCS  # the run across the cut keeps its mode
    assert segs[4].event_id == "RWA-BIAS-7" and segs[4].kind is dv.EventKind.WHEEL_BIAS
    assert len({s.event_id for s in segs}) == len(segs)
    # no span limit: one arc up to the named event
    assert len(dv.segment(m, end_ns=ns(T0 + 500))) == 3


def test_limit_cycling_across_mode_switches_is_one_other_rcs_event() -> None:
    """RWA<->RCS switches outside a named event do not split its ΔV into tiny events; the arc's
    ΔV is the sum of its pulses either way."""
    q = frames.from_rotvec([0.1, -0.4, 0.2])
    att = dv.AttitudeHistory.from_arrays([T0 - 10, T0 + 4000], [q, q], max_gap_s=1e4)
    modes = []
    rows_t: list[float] = []
    for k in range(12):  # RCS 60 s then RWA 240 s, limit-cycle pulses in each RCS spell
        t = T0 + 300.0 * k
        modes.append(AacsModeState(ns(t), ControlMode.RCS, Phase.NONE, ""))
        modes.append(AacsModeState(ns(t + 60), ControlMode.RWA, Phase.NONE, ""))
        rows_t += [t + 10.0, t + 30.0]
    pulses = dv.PulseTable.from_arrays(rows_t, [1, 3] * 12, [0.02] * 24, DT)
    empty = dv.AccelTable.from_messages([])
    res = dv.compute_events(modes, pulses, empty, att, CFG, end_ns=ns(T0 + 3600))
    (ev,) = res.events
    assert ev.kind is dv.EventKind.OTHER_RCS and ev.start_ns == ns(T0)
    total = dv.rcs_pulse_dv(pulses, CFG, att).dv_icrf.sum(axis=0)
    assert_allclose(ev.dv_telemetry_icrf, total, rtol=1e-12)
    cut = dv.compute_events(
        modes, pulses, empty, att, CFG, end_ns=ns(T0 + 3600), other_rcs_max_span_s=1200.0
    )
    assert [e.start_ns - ns(T0) for e in cut.events] == [
        0,
        ns(T0 + 1200) - ns(T0),
        ns(T0 + 2400) - ns(T0),
    ]
    assert_allclose(sum(e.dv_telemetry_icrf for e in cut.events), total, rtol=1e-12)


def test_event_to_dict_is_json_ready() -> None:
    import json

    mv = build_me_maneuver()
    res = dv.compute_events(mv.modes, mv.pulses, mv.accel, mv.attitude, CFG)
    for e in res.events:
        d = json.loads(json.dumps(dv.event_to_dict(e)))
        assert d["event_id"] == e.event_id
        assert_allclose(d["dv_icrf_m_s"], e.dv_icrf)
        assert len(d["covariance_icrf_m2_s2"]) == 9


def test_named_telemetry_accuracy_models() -> None:
    """Roth's model is the default ("roth08"); "simulator" overrides per kind and key; its
    proportional ME magnitude bias is applied to the telemetry estimate."""
    assert CFG.telemetry.name == "roth08"
    assert set(CFG.telemetry.names) >= {"roth08", "simulator"}
    me = CFG.telemetry.by_kind[dv.EventKind.MAIN_ENGINE_MANEUVER]
    assert me.magnitude_fixed == pytest.approx(6.47e-3) and me.magnitude_fraction == 0.0
    assert not CFG.telemetry.apply_biases
    sim = dv.load_propulsion_config(telemetry_model="simulator")
    assert sim.telemetry.name == "simulator" and sim.telemetry.apply_biases
    sme = sim.telemetry.by_kind[dv.EventKind.MAIN_ENGINE_MANEUVER]
    assert sme.magnitude_fraction == pytest.approx(0.044e-2)
    assert sme.magnitude_bias_fraction == pytest.approx(0.136e-2)
    assert math.degrees(sme.ra) == pytest.approx(0.021)
    # keys the alternative does not name are the default's
    assert (
        sim.telemetry.propulsion_model_sigma_fraction
        == CFG.telemetry.propulsion_model_sigma_fraction
    )
    rcs = sim.telemetry.by_kind[dv.EventKind.RCS_MANEUVER]
    assert (
        rcs.magnitude_fraction
        == CFG.telemetry.by_kind[dv.EventKind.RCS_MANEUVER].magnitude_fraction
    )
    assert dv.load_propulsion_config(telemetry_model="roth08").telemetry == CFG.telemetry
    with pytest.raises(ConfigError, match="telemetry accuracy model 'nope'"):
        dv.load_propulsion_config(telemetry_model="nope")
    tel = np.array([0.0, 0.0, 2.5])
    u_roth = dv.event_uncertainty(tel, dv.EventKind.MAIN_ENGINE_MANEUVER, CFG)
    u_sim = dv.event_uncertainty(tel, dv.EventKind.MAIN_ENGINE_MANEUVER, sim)
    assert np.linalg.norm(u_roth.dv_icrf) == pytest.approx(2.5)
    assert np.linalg.norm(u_sim.dv_icrf) == pytest.approx(2.5 * 1.00136)
    assert math.sqrt(u_sim.covariance_icrf[2, 2]) == pytest.approx(
        math.hypot(0.2e-3, 2.5 * 1.00136 * 0.044e-2)
    )


# --- /dv/increment live: the streaming form ----------------------------------------------


def _records(
    pulses: dv.PulseTable, accel: dv.AccelTable
) -> tuple[list[ThrusterPulses], list[AccelCounts]]:
    p_recs = []
    for k, t in enumerate(np.unique(pulses.t)):
        rows = pulses.t == t
        p_recs.append(
            ThrusterPulses(ns(t), DT, pulses.thruster_id[rows], pulses.on_time[rows], seq=k)
        )
    a_recs = [
        AccelCounts(
            ns(accel.t_end[j]),
            float(accel.interval[j]),
            int(accel.dn[j]),
            np.zeros(2),
            accel.thrust_direction[j],
            float(accel.z_pre_aim[j]),
            float(accel.delta_z[j]),
            bool(accel.engine_on[j]),
            seq=j,
        )
        for j in range(len(accel))
    ]
    return p_recs, a_recs


def _stream(
    modes: list[AacsModeState],
    pulses: dv.PulseTable,
    accel: dv.AccelTable,
    att: dv.AttitudeHistory,
    step_s: float,
    settle_s: float = 2.0,
) -> tuple[dict[str, dv.Increments], dict[str, dv.IncrementStream], dict[str, int]]:
    """Replay in time order as the node sees it: records arrive at their stamp, the horizon
    is the latest attitude − settle, a window per event closes at the next mode record.
    (Compare with the batch on the tables of the same records: :func:`_as_received`.)"""
    p_recs, a_recs = _records(pulses, accel)
    buf = dv.AttitudeBuffer(att.max_gap_s)
    arrivals: list[tuple[int, int, Any]] = [(m.stamp_ns, 0, m) for m in modes]
    arrivals += [(p.stamp_ns, 1, p) for p in p_recs] + [(a.stamp_ns, 2, a) for a in a_recs]
    arrivals += [(ns(t), 3, q) for t, q in zip(att.t, att.q, strict=True)]
    arrivals.sort(key=lambda x: (x[0], x[1]))
    out: dict[str, list[dv.Increments]] = {}
    streams: dict[str, dv.IncrementStream] = {}
    ends: dict[str, int] = {}
    cur: dv.IncrementStream | None = None
    last_adv = -(2**62)
    for stamp, kind, rec in arrivals:
        if kind == 0:
            if cur is None or rec.event_id != cur.event_id:
                if cur is not None:
                    ends[cur.event_id or f"@{cur.start_ns}"] = stamp
                cur = dv.IncrementStream(CFG, stamp, rec.event_id)
                streams[cur.event_id or f"@{stamp}"] = cur
            cur.add_mode(rec)
        elif cur is not None and kind == 1:
            cur.add_pulses(rec)
        elif cur is not None and kind == 2:
            cur.add_accel(rec)
        elif kind == 3:
            buf.add(stamp, rec)
            if cur is not None and stamp - last_adv >= ns(step_s) - ns(0.0):
                last_adv = stamp
                inc = cur.advance(stamp - round(settle_s * NS_PER_S), buf)
                out.setdefault(cur.event_id or f"@{cur.start_ns}", []).append(inc)
    got = {
        k: dv.Increments(
            np.concatenate([i.stamp_ns for i in v]), np.concatenate([i.dv_icrf for i in v])
        )
        for k, v in out.items()
    }
    return got, streams, ends


def _as_received(
    pulses: dv.PulseTable, accel: dv.AccelTable, att: dv.AttitudeHistory
) -> tuple[dv.PulseTable, dv.AccelTable, dv.AttitudeHistory]:
    """The tables of the records the node receives (times as integer ns)."""
    p_recs, a_recs = _records(pulses, accel)
    t = np.array([ns(x) for x in att.t], dtype=np.int64) / NS_PER_S
    return (
        dv.PulseTable.from_messages(p_recs),
        dv.AccelTable.from_messages(a_recs),
        dv.AttitudeHistory.from_arrays(t, att.q, att.max_gap_s),
    )


def _assert_streamed_equals_batch(
    got: dv.Increments, batch: dv.Increments, horizon_ns: int, hold_s: float
) -> None:
    assert np.all(np.diff(got.stamp_ns) > 0)  # each interval once
    idx = np.searchsorted(batch.stamp_ns, got.stamp_ns)
    assert np.all(batch.stamp_ns[np.clip(idx, 0, len(batch) - 1)] == got.stamp_ns)
    assert_allclose(got.dv_icrf, batch.dv_icrf[idx], rtol=1e-9, atol=1e-15)
    # everything but the last few open intervals was streamed
    settled = batch.stamp_ns[batch.stamp_ns <= horizon_ns - round(hold_s * NS_PER_S)]
    assert set(settled.tolist()) <= set(got.stamp_ns.tolist())


def test_streamed_increments_equal_the_batch_main_engine() -> None:
    """ME maneuver: live intervals (eq. 2 with k_bias, eq. 3's rotation, RCS pieces) equal
    compute_events' increments of the closed window."""
    mv = build_me_maneuver()
    got, streams, ends = _stream(mv.modes, mv.pulses, mv.accel, mv.attitude, step_s=1.0)
    st = streams["OTM-042"]
    start, end = st.start_ns, ends["OTM-042"]
    res = dv.compute_events(
        [m for m in mv.modes if start <= m.stamp_ns < end],
        *_as_received(mv.pulses, mv.accel, mv.attitude),
        CFG,
        start_ns=start,
        end_ns=end,
    )
    (ev,) = [e for e in res.events if e.event_id == "OTM-042"]
    batch = dv.per_interval(res.increments)
    _assert_streamed_equals_batch(got["OTM-042"], batch, st.horizon_ns, hold_s=1.0)
    # the burn was streamed rotated by eq. 3: the streamed ME intervals sum to the corrected
    b0, b1 = ns(mv.burn[0]), ns(mv.burn[1])
    g = got["OTM-042"]
    in_burn = (g.stamp_ns > b0) & (g.stamp_ns <= b1)
    assert ev.misalignment is not None
    streamed_burn = g.dv_icrf[in_burn].sum(axis=0)
    assert_allclose(streamed_burn, ev.misalignment.dv_corrected_icrf, rtol=1e-9)
    assert angle(streamed_burn, ev.misalignment.dv_biased_icrf) == pytest.approx(
        CFG.main_engine.misalignment_rad, rel=1e-3
    )
    assert int(in_burn.sum()) == round((mv.burn[1] - mv.burn[0]) / DT)


def test_streamed_increments_equal_the_batch_contiguous_rcs_burn() -> None:
    """RCS maneuver: four thrusters held open for ~100 intervals; each interval's share of
    eq. 1 (rise spread, tail-off in the last piece) streamed equals the batch's."""
    modes, pulses, att, _ = build_rcs_maneuver()
    empty = dv.AccelTable.from_messages([])
    dense_t = np.arange(att.t[0], att.t[-1], 0.5)
    dense = dv.AttitudeHistory.from_arrays(
        dense_t, np.repeat(att.q[:1], dense_t.size, axis=0), max_gap_s=5.0
    )
    got, streams, ends = _stream(modes, pulses, empty, dense, step_s=0.5)
    st = streams["OTM-100"]
    res = dv.compute_events(
        [m for m in modes if st.start_ns <= m.stamp_ns < ends["OTM-100"]],
        *_as_received(pulses, empty, dense),
        CFG,
        start_ns=st.start_ns,
        end_ns=ends["OTM-100"],
    )
    batch = dv.per_interval(res.increments)
    _assert_streamed_equals_batch(got["OTM-100"], batch, st.horizon_ns, hold_s=1.0)
    n_burn = int(np.sum(pulses.t < modes[2].stamp_ns / NS_PER_S)) // 4
    assert n_burn > 50 and len(got["OTM-100"]) >= n_burn
    # a burn piece is a share, not an isolated pulse: the first carries the rise loss
    first, mid = got["OTM-100"].dv_icrf[0], got["OTM-100"].dv_icrf[n_burn // 2]
    assert np.linalg.norm(first) < 0.99 * np.linalg.norm(mid)
    # linear: each row once, plus the open pieces again at each advance
    n_adv = math.ceil((st.horizon_ns - st.start_ns) / NS_PER_S / 0.5) + 2
    assert st.rows_processed <= len(pulses) + 4 * n_adv


def test_streamed_increments_of_limit_cycling_match_and_stream_is_causal() -> None:
    """Isolated limit-cycle pulses stream with ~one interval of delay; nothing after the
    horizon is returned."""
    modes, pulses, att, _ = build_rcs_maneuver()
    empty = dv.AccelTable.from_messages([])
    t = pulses.t
    sel = (t > modes[6].stamp_ns / NS_PER_S) & (t < modes[7].stamp_ns / NS_PER_S)  # wheel bias
    p = dv.PulseTable.from_arrays(t[sel], pulses.thruster_id[sel], pulses.on_time[sel], DT)
    st = dv.IncrementStream(CFG, modes[6].stamp_ns, modes[6].event_id)
    buf = dv.AttitudeBuffer(att.max_gap_s)
    for t, q in zip(att.t, att.q, strict=True):
        buf.add(ns(t), q)
    p_recs, _ = _records(p, empty)
    for r in p_recs:
        st.add_pulses(r)
    t_first = p_recs[0].stamp_ns
    # (an interval end is the float sum stamp + interval: within 256 ns of the exact one)
    assert len(st.advance(t_first + ns(DT) - ns(0.0) - 1000, buf)) == 0  # interval not over
    inc = st.advance(t_first + ns(0.2) - ns(0.0), buf)
    assert len(inc) == 1 and abs(int(inc.stamp_ns[0]) - (t_first + ns(DT) - ns(0.0))) < 300
    res = dv.compute_events(
        modes[6:7],
        *_as_received(p, empty, att),
        CFG,
        start_ns=modes[6].stamp_ns,
        end_ns=modes[7].stamp_ns,
    )
    rest = st.advance(modes[7].stamp_ns, buf)
    got = np.concatenate((inc.dv_icrf, rest.dv_icrf))
    assert_allclose(got, dv.per_interval(res.increments).dv_icrf, rtol=1e-12)
