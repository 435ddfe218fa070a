"""Roth eq. 2–3 (gnc_replay.core.dv.main_engine) against analytic cases and properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dv_scenarios import CFG, DT, T0, angle
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gnc_replay.core import dv, frames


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
