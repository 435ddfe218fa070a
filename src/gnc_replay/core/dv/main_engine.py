"""Roth eq. 2–3: the main engine's ΔV from accelerometer counts, and its misalignment.

- Eq. 2: per control interval ``(k_sf·ΔV_DN − k_bias·Δt)/(z_pre-aim + Δz)`` along the flight
  software's thrust direction u_i; k_bias from the quiescent (engine-off, thruster-free)
  accelerometer samples of the maneuver before the burn.
- Eq. 3: the ME part of a maneuver is rotated into the body frame of just before ignition,
  turned by 0.9° about the *anti*-offset-turn axis, and rotated back.

Frames: body = Cassini spacecraft coordinates; ICRF == J2000. SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from gnc_replay.core import frames
from gnc_replay.core.dv.config import (
    AccelerometerConfig,
    Array,
    BoolArray,
    IntArray,
    PropulsionConfig,
)
from gnc_replay.core.dv.inputs import AccelTable, AttitudeHistory, Rejection, RejectionKind
from gnc_replay.core.dv.segments import Segment
from gnc_replay.core.telemetry import NS_PER_S, Phase


@dataclass(frozen=True)
class BiasEstimate:
    """Accelerometer bias k_bias of eq. 2.

    Attributes:
        k_bias: m/s².
        quiescent_s: quiescent time it was estimated from (0 when defaulted).
        n_samples: samples used.
        estimated: True when from data, False when the configured default.
        sigma: 1σ from DN quantization of the accumulated count (k_sf/quiescent_s), m/s².
    """

    k_bias: float
    quiescent_s: float
    n_samples: int
    estimated: bool
    sigma: float


def estimate_k_bias(dn: ArrayLike, interval: ArrayLike, accel: AccelerometerConfig) -> BiasEstimate:
    """k_bias = k_sf·ΣDN / ΣΔt over quiescent samples, if they span ``min_quiescent_s``."""
    d = np.asarray(dn, dtype=np.float64).ravel()
    dt = np.asarray(interval, dtype=np.float64).ravel()
    total = float(np.sum(dt)) if dt.size else 0.0
    if d.size == 0 or total < accel.min_quiescent_s or total <= 0.0:
        return BiasEstimate(accel.k_bias_default, 0.0, 0, False, math.nan)
    return BiasEstimate(
        accel.k_sf * float(np.sum(d)) / total, total, int(d.size), True, accel.k_sf / total
    )


def me_increment_dv(
    accel: AccelTable,
    rows: IntArray,
    k_bias: float,
    config: PropulsionConfig,
    attitude: AttitudeHistory,
    topic: str = "/accel/counts",
) -> tuple[Array, Array, BoolArray, list[Rejection]]:
    """Roth eq. 2 for the given rows of an accelerometer table.

    Returns:
        ``(dv_icrf, dv_body, ok, rejections)`` for ``rows`` (in that order); rows without
        attitude or with a damaged projection are not ok and are zero.
    """
    ac = config.accelerometer
    z = accel.z_pre_aim[rows]
    z = np.where(np.isfinite(z) & (z > 0.0), z, ac.z_pre_aim)
    proj = z + accel.delta_z[rows]
    u = accel.thrust_direction[rows]
    un = np.linalg.norm(u, axis=1)
    dt = accel.interval[rows]
    good = (
        np.isfinite(proj)
        & (proj >= ac.min_projection)
        & np.isfinite(un)
        & (np.abs(un - 1.0) < 1e-3)
        & np.isfinite(dt)
        & (dt > 0.0)
    )
    rej: list[Rejection] = []
    for j in np.flatnonzero(~good):
        r = int(rows[j])
        rej.append(
            Rejection(
                RejectionKind.BAD_ACCEL,
                f"{topic} seq {int(accel.seq[r])}",
                float(accel.t_end[r]),
                f"damaged accelerometer sample: z_pre_aim + delta_z = {float(proj[j])!r}, "
                f"|u| = {float(un[j])!r}, interval = {float(dt[j])!r} s",
            )
        )
    mag = (ac.k_sf * accel.dn[rows].astype(np.float64) - k_bias * dt) / np.where(good, proj, 1.0)
    u_unit = u / np.where(un > 0.0, un, 1.0)[:, None]
    dv_body = mag[:, None] * u_unit
    q, att_ok = attitude.at(accel.t_end[rows] - 0.5 * np.where(good, dt, 0.0))
    for j in np.flatnonzero(good & ~att_ok):
        r = int(rows[j])
        rej.append(
            Rejection(
                RejectionKind.NO_ATTITUDE,
                f"{topic} seq {int(accel.seq[r])}",
                float(accel.t_end[r]),
                "burn without attitude: no attitude for this accelerometer interval",
            )
        )
    ok = good & att_ok
    dv_body[~ok] = 0.0
    dv_icrf = np.zeros_like(dv_body)
    if np.any(ok):
        dv_icrf[ok] = frames.rotate_to_j2000(q[ok], dv_body[ok])
    return dv_icrf, dv_body, ok, rej


def misalignment_rotation(
    q_pre_ignition: ArrayLike, anti_offset_axis_body: ArrayLike, angle_rad: float
) -> Array:
    """The matrix of Roth eq. 3 acting on ICRF vectors.

    ``ETOXᵀ Rᵀ Yᵀ STOIᵀ TURN STOI Y R ETOX`` with ``Y R ETOX = R(q_pre_ignition)`` (ICRF →
    body just before ignition), STOI the body → intermediate frame whose z axis is the
    anti-offset-turn axis, and TURN a rotation of the vector by ``angle_rad`` about that z.
    Equals a right-handed rotation by ``angle_rad`` about the anti-offset axis in ICRF.
    """
    z = np.asarray(anti_offset_axis_body, dtype=np.float64)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(z, helper)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    stoi = np.vstack((x, y, z))
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    m = frames.to_matrix(q_pre_ignition)
    return np.asarray(m.T @ stoi.T @ turn @ stoi @ m)


def correct_misalignment(
    dv_biased_icrf: ArrayLike,
    q_pre_ignition: ArrayLike,
    offset_turn_axis_body: ArrayLike,
    angle_rad: float,
) -> Array:
    """Roth eq. 3: remove the main-engine pointing bias from the ME part of a ΔV.

    Args:
        dv_biased_icrf: (..., 3) ME ΔV as the flight software summed it, ICRF.
        q_pre_ignition: attitude just before ignition (J2000 → body).
        offset_turn_axis_body: axis (body) of the offset turn; TURN acts about its
            opposite, the anti-offset-turn axis, which undoes the bias (turning about the
            offset axis itself would double it).
        angle_rad: the misalignment (0.9°).
    """
    axis = -np.asarray(offset_turn_axis_body, dtype=np.float64)
    m = misalignment_rotation(q_pre_ignition, axis, angle_rad)
    v = np.asarray(dv_biased_icrf, dtype=np.float64)
    return np.asarray(np.einsum("ij,...j->...i", m, v))


def offset_turn_from_attitude(q_before: ArrayLike, q_after: ArrayLike) -> tuple[Array, float]:
    """Body axis and angle (rad) of the rotation that took the body from q_before to q_after.

    With ``q_after = q(−φ) ⊗ q_before`` (the body turned by φ, body frame; see
    :func:`gnc_replay.core.frames.step`), returns ``(φ/|φ|, |φ|)``.
    """
    phi = -frames.attitude_error(q_after, q_before)
    angle = float(np.linalg.norm(phi))
    if angle == 0.0:
        return np.zeros(3), 0.0
    return phi / angle, angle


@dataclass(frozen=True)
class MisalignmentCorrection:
    """What eq. 3 did to an event.

    Attributes:
        applied: the correction was applied.
        angle_rad: TURN angle.
        offset_axis_body: offset-turn axis used (TURN acts about its opposite).
        axis_source: "attitude" (measured offset turn) or "config".
        measured_turn_rad: measured offset-turn angle (NaN if not measured).
        dv_biased_icrf: ME part before correction.
        dv_corrected_icrf: ME part after correction.
        rotation_icrf: (3, 3) the eq. 3 matrix acting on ICRF vectors (identity when not
            applied).
        note: why it was not applied, or the fallback taken.
    """

    applied: bool
    angle_rad: float
    offset_axis_body: Array
    axis_source: str
    measured_turn_rad: float
    dv_biased_icrf: Array
    dv_corrected_icrf: Array
    rotation_icrf: Array
    note: str = ""


def event_misalignment(
    sg: Segment,
    me_biased: Array,
    ignition_ns: int,
    attitude: AttitudeHistory,
    config: PropulsionConfig,
) -> MisalignmentCorrection:
    """Roth eq. 3 for the ME part ``me_biased`` (ICRF) of maneuver ``sg``: the offset-turn
    axis measured from the attitude across the offset turn (else the configured one), the
    attitude just before ``ignition_ns``."""
    me = config.main_engine
    axis = me.offset_turn_axis_body
    source = "config"
    measured = math.nan
    note = ""
    offset = [r for r in sg.runs if r.phase == Phase.OFFSET_TURN]
    if offset:
        q, ok = attitude.at([offset[0].start_ns / NS_PER_S, offset[0].end_ns / NS_PER_S])
        if ok[0] and ok[1]:
            ax, measured = offset_turn_from_attitude(q[0], q[1])
            if abs(measured - me.misalignment_rad) <= me.offset_turn_angle_tolerance_rad:
                axis, source = ax, "attitude"
            else:
                note = (
                    f"measured offset turn {math.degrees(measured):.3f} deg differs from "
                    f"{math.degrees(me.misalignment_rad):.3f} deg; configured axis used"
                )
        else:
            note = "no attitude across the offset turn; configured axis used"
    qi, oki = attitude.at([ignition_ns / NS_PER_S])
    if not oki[0]:
        return MisalignmentCorrection(
            False,
            me.misalignment_rad,
            axis,
            source,
            measured,
            me_biased,
            me_biased,
            np.eye(3),
            "no attitude just before ignition",
        )
    m = misalignment_rotation(qi[0], -axis, me.misalignment_rad)
    return MisalignmentCorrection(
        True, me.misalignment_rad, axis, source, measured, me_biased, m @ me_biased, m, note
    )


def overlaps(t0: Array, t1: Array, p0: Array, p1: Array) -> BoolArray:
    """Whether each span [t0, t1] overlaps any span [p0, p1] (POSIX s): a quiescent sample of
    eq. 2's k_bias must not overlap an uncoupled firing."""
    if p0.size == 0:
        return np.zeros(t0.shape, dtype=np.bool_)
    order = np.argsort(p0)
    p0s, p1s = p0[order], np.maximum.accumulate(p1[order])
    idx = np.searchsorted(p0s, t1, side="left")
    prev_end = np.where(idx > 0, p1s[np.clip(idx - 1, 0, None)], -np.inf)
    return np.asarray(prev_end > t0)
