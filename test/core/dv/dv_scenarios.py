"""Synthetic ΔV scenarios shared by the ΔV tests (core and node): a main-engine maneuver
with its phases and an RCS maneuver, with their truth."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from gnc_replay.core import dv, frames
from gnc_replay.core.telemetry import (
    NS_PER_S,
    AacsModeState,
    ControlMode,
    Phase,
)
from gnc_replay.io.propulsion_config import load_propulsion_config

CFG = load_propulsion_config()
T0 = 1.5e9  # POSIX s
DT = 0.125


def angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.atan2(float(np.linalg.norm(np.cross(a, b))), float(np.dot(a, b)))


def ns(t: float) -> int:
    return round(t * NS_PER_S)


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
