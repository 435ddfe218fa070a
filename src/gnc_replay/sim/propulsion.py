"""RCS pulses, main-engine burns and the true ΔV they impart (Roth et al. 2008).

Thruster geometry, thrust, time constants and mass come from
``config/cassini_propulsion.yaml`` (the flight software's values); the *true* values a
scenario may set under ``truth:`` (thrust, mass, accelerometer errors) differ from them,
so telemetry processed with the onboard values is not exactly the truth.

Pulse sources, per control interval:

* RCS slews: the angular impulse ``I·Δω_cmd`` of the commanded profile (accel/decel);
* the RCS limit cycle's turn-arounds (:func:`gnc_replay.sim.truth.limit_cycle`);
* "firing" segments (deadband tightening, post-burn cycling, wheel spin-down/bias):
  diagonal pairs of Z-facing thrusters, whose torques cancel, pulsed every 4 s so the
  total onboard ΔV is the segment's target;
* RCS burns: the four Z-facing thrusters held open until the virtual accelerometer
  (Roth eq. 1 with the onboard T, τ, m) reaches the commanded magnitude.

Angular impulses are allocated to thrusters by non-negative least squares over the four
uncoupled thrusters and the two coupled pairs. The true ΔV of each thruster is Roth eq. 1
per *contiguous* pulse (one rise and one tail-off) with the true thrust and current mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import nnls

from gnc_replay.core import frames
from gnc_replay.core.telemetry import ControlMode, Phase
from gnc_replay.sim.scenario import Segment

Array = frames.Array
G0 = 9.80665


@dataclass(frozen=True)
class Thrusters:
    """Thruster geometry and the onboard thrust model.

    Attributes:
        ids: (8,) thruster ids.
        position: (8, 3) body, m.
        direction: (8, 3) thrust (ΔV) direction, body.
        coupled: (8,) bool.
        thrust: onboard steady-state thrust T, N.
        tau_rise: s.
        tau_fall: s.
        isp: s.
    """

    ids: np.ndarray
    position: Array
    direction: Array
    coupled: np.ndarray
    thrust: float
    tau_rise: float
    tau_fall: float
    isp: float

    @classmethod
    def from_config(cls, prop: dict[str, Any]) -> Thrusters:
        """From ``cassini_propulsion.yaml``'s ``rcs`` section."""
        rcs = prop["rcs"]
        th = rcs["thrusters"]
        return cls(
            ids=np.array([t["id"] for t in th], dtype=np.int64),
            position=np.array([t["position_m"] for t in th], dtype=float),
            direction=np.array([t["direction"] for t in th], dtype=float),
            coupled=np.array([bool(t["coupled"]) for t in th]),
            thrust=float(rcs["thrust_n"]),
            tau_rise=float(rcs["tau_rise_s"]),
            tau_fall=float(rcs["tau_fall_s"]),
            isp=float(rcs.get("isp_s", 195.0)),
        )

    def torque_per_newton(self) -> Array:
        """(8, 3) torque per newton of thrust, body, m."""
        out: Array = np.cross(self.position, self.direction)
        return out

    def effective_width(self, w: Array | float, tau_rise: float, tau_fall: float) -> Array:
        """Roth eq. 1 bracket: ``w + (1 − e^{−w/τR})(τF − τR)`` (s)."""
        w_arr = np.asarray(w, dtype=float)
        out: Array = w_arr + (1.0 - np.exp(-w_arr / tau_rise)) * (tau_fall - tau_rise)
        return out

    def actuators(self) -> tuple[Array, list[list[int]]]:
        """Allocation columns: each uncoupled thruster alone and each coupled pair.

        Returns:
            (3, A) torque per second of on-time (N m, onboard thrust) and the thruster
            indices (into :attr:`ids`) of each column.
        """
        tpn = self.torque_per_newton() * self.thrust
        cols: list[Array] = []
        members: list[list[int]] = []
        seen: set[int] = set()
        id_index = {int(v): i for i, v in enumerate(self.ids)}
        for i in range(self.ids.size):
            if not self.coupled[i]:
                cols.append(tpn[i])
                members.append([i])
        for i in range(self.ids.size):
            if self.coupled[i] and i not in seen:
                # the pair: the coupled thruster whose torque sum has zero force
                partner = next(
                    j
                    for j in range(self.ids.size)
                    if j != i
                    and self.coupled[j]
                    and np.allclose(self.direction[i] + self.direction[j], 0.0)
                    and np.linalg.norm(tpn[i] + tpn[j]) > 1e-9
                    and j not in seen
                )
                seen.update((i, partner))
                cols.append(tpn[i] + tpn[partner])
                members.append([i, partner])
        del id_index
        return np.array(cols).T, members

    def balanced_pairs(self) -> list[tuple[int, int]]:
        """Pairs of uncoupled thrusters whose torques cancel (indices into :attr:`ids`)."""
        tpn = self.torque_per_newton()
        unc = [i for i in range(self.ids.size) if not self.coupled[i]]
        pairs = []
        used: set[int] = set()
        for i in unc:
            for j in unc:
                if (
                    j > i
                    and i not in used
                    and j not in used
                    and np.linalg.norm(tpn[i] + tpn[j]) < 1e-9
                ):
                    pairs.append((i, j))
                    used.update((i, j))
        return pairs


@dataclass
class PulseTable:
    """On-times per (interval, thruster), s: ``on[k, j]``; pulses start at the interval start."""

    on: Array

    def add(self, k: int, j: int, w: float, dt: float) -> None:
        """Add on-time, clipped to the interval."""
        self.on[k, j] = min(dt, self.on[k, j] + w)


@dataclass(frozen=True)
class TrueProp:
    """True propulsion values (the scenario's ``truth:`` section, defaults below).

    Attributes:
        rcs_thrust: true steady RCS thrust, N (default onboard × 1.012, within Roth's
            1.7 % propulsion-model 1σ, §III-C).
        mass0: true initial mass, kg (default onboard × 0.997, within Roth's 0.5 %).
        me_thrust: true main-engine thrust, N (default onboard × 0.99).
        accel_scale_error: accelerometer scale error, fraction (default −0.095 %,
            Goodson's magnitude bias read as an accelerometer scale-factor error).
        accel_bias: accelerometer bias along its sensing axis, m/s² (ASSUMPTION 3e-5).
        gimbal_sigma: main-engine gimbal TVC motion about the pre-aim, rad 1σ
            (ASSUMPTION 1 mrad).
        me_misalignment_deg: true thrust misalignment, deg (Roth: 0.9°).
    """

    rcs_thrust: float
    mass0: float
    me_thrust: float
    accel_scale_error: float
    accel_bias: float
    gimbal_sigma: float
    me_misalignment_deg: float

    @classmethod
    def from_scenario(cls, truth: dict[str, Any], prop: dict[str, Any]) -> TrueProp:
        """Defaults from the onboard values (see the attribute docs)."""
        return cls(
            rcs_thrust=float(truth.get("rcs_thrust_n", prop["rcs"]["thrust_n"] * 1.012)),
            mass0=float(truth.get("mass_kg", prop["spacecraft"]["mass_kg"] * 0.997)),
            me_thrust=float(truth.get("me_thrust_n", prop["main_engine"]["thrust_n"] * 0.99)),
            accel_scale_error=float(truth.get("accel_scale_error", -0.00095)),
            accel_bias=float(truth.get("accel_bias_m_s2", 3.0e-5)),
            gimbal_sigma=float(truth.get("gimbal_sigma_rad", 1.0e-3)),
            me_misalignment_deg=float(
                truth.get("me_misalignment_deg", prop["main_engine"]["misalignment_deg"])
            ),
        )


def rcs_burn_width(thr: Thrusters, n_thrusters: int, mass: float, dv: float) -> float:
    """On-time (s) of ``n_thrusters`` held open so that onboard Roth eq. 1 gives ``dv``."""
    target = dv * mass / (n_thrusters * thr.thrust)
    lo, hi = 0.0, target + 10.0
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        if float(thr.effective_width(mid, thr.tau_rise, thr.tau_fall)) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def me_axes(prop: dict[str, Any], true: TrueProp) -> tuple[Array, Array, Array]:
    """Nominal (FSW) and true main-engine thrust directions and the accelerometer axis.

    The 0.9° offset turn rotates the body by +0.9° about ``offset_turn_axis_body`` so that
    the *true* thrust lands on the desired direction; hence ``u_true = Rot(axis, −0.9°)
    · u_nom`` (active). The ground removes the bias by rotating the telemetered ΔV by 0.9°
    about the anti-offset-turn axis (Roth eq. 3). The accelerometer sensing axis is the
    nominal thrust direction tilted 6° back toward −Z, so z_pre-aim = cos 6° (Roth §II)
    with Goodson's 7.2° nozzle offset (ASSUMPTION: the seeds give neither axis exactly).
    """
    me = prop["main_engine"]
    u_nom = np.asarray(me["thrust_direction_body"], dtype=float)
    u_nom /= np.linalg.norm(u_nom)
    axis = np.asarray(me["offset_turn_axis_body"], dtype=float)
    axis /= np.linalg.norm(axis)
    rot = frames.to_matrix(frames.from_axis_angle(axis, -math.radians(true.me_misalignment_deg)))
    # to_matrix(from_axis_angle(a, x)) is the active rotation by x about a.
    u_true = rot @ u_nom
    minus_z = np.array([0.0, 0.0, -1.0])
    tilt_axis = np.cross(u_nom, minus_z)
    off = math.acos(float(np.clip(u_nom @ minus_z, -1.0, 1.0)))
    if np.linalg.norm(tilt_axis) > 1e-12:
        tilt_axis /= np.linalg.norm(tilt_axis)
        sense = frames.to_matrix(frames.from_axis_angle(tilt_axis, off - math.radians(6.0)))
        s_axis = sense @ u_nom
    else:
        s_axis = minus_z
    return u_nom, u_true, s_axis


@dataclass
class AccelSample:
    """One accelerometer reading (Roth eq. 2 inputs) at the end of interval ``k``."""

    k: int
    interval: float
    dn: int
    gimbal: Array
    u_body: Array
    z_pre_aim: float
    delta_z: float
    engine_on: bool


@dataclass
class Propulsion:
    """Everything the propulsion simulation produces.

    Attributes:
        pulses: (N, 8) on-times, s.
        thrust_body: list of (k, t_offset_s, force-impulse N s body vector, source, phase):
            true impulses, applied at interval ``k``.
        accel: accelerometer readings.
        burn_end: per burn segment index, engine cutoff time from segment start, s.
        me_force: (k, impulse body N s) of the main engine per interval.
        mass: (N+1,) true mass at the states, kg.
    """

    pulses: Array
    impulses: list[tuple[int, Array, str]] = field(default_factory=list)
    accel: list[AccelSample] = field(default_factory=list)
    mass: Array = field(default_factory=lambda: np.zeros(0))


def settle_burns(
    segments: tuple[Segment, ...], prop: dict[str, Any], true: TrueProp, dt: float
) -> dict[int, float]:
    """Durations (s, whole intervals) of the burn segments: the burn plus 5 s of margin.

    RCS burns last the virtual-accelerometer on-time; main-engine burns are timed from the
    accelerometer model (true thrust and mass, onboard termination), plus the 15 s
    pre-aim lead (Roth §III-A) before ignition.
    """
    thr = Thrusters.from_config(prop)
    mass_ob = float(prop["spacecraft"]["mass_kg"])
    out: dict[int, float] = {}
    for i, seg in enumerate(segments):
        if seg.kind != "burn":
            continue
        if seg.engine == "rcs":
            n_unc = int(np.count_nonzero(~thr.coupled))
            w = rcs_burn_width(thr, n_unc, mass_ob, seg.dv_m_s)
            out[i] = math.ceil((w + 5.0) / dt) * dt
        else:
            lead = float(prop["main_engine"]["pre_aim_lead_s"])
            accel = true.me_thrust / true.mass0
            t_burn = seg.dv_m_s / accel * 1.02
            out[i] = math.ceil((lead + t_burn + 10.0) / dt) * dt
    return out


def simulate_propulsion(
    segments: tuple[Segment, ...],
    seg_start: np.ndarray,
    control: np.ndarray,
    omega_cmd: Array,
    lc_k: np.ndarray,
    lc_dw: Array,
    inertia: Array,
    prop: dict[str, Any],
    true: TrueProp,
    dt: float,
    rng: np.random.Generator,
) -> Propulsion:
    """Pulses, main-engine burn and accelerometer readings over the whole timeline."""
    n = int(seg_start[-1])
    thr = Thrusters.from_config(prop)
    a_mat, members = thr.actuators()
    pulses = PulseTable(np.zeros((n, thr.ids.size)))
    impulses: list[tuple[int, Array, str]] = []
    accel: list[AccelSample] = []
    mass_ob = float(prop["spacecraft"]["mass_kg"])
    rcs_mode = control == int(ControlMode.RCS)

    def allocate(k: int, h: Array) -> None:
        if not np.any(h):
            return
        w, _ = nnls(a_mat, h)
        for col, width in enumerate(w):
            if width > 1e-6:
                # NNLS gives the effective width (impulse / T); the commanded on-time is
                # shorter by the rise/tail-off term of Roth eq. 1.
                on_time = rcs_burn_width(thr, 1, thr.thrust, float(width))
                for j in members[col]:
                    pulses.add(k, j, on_time, dt)

    # 1. RCS slews: angular impulse of the commanded rate change over each interval.
    dw = np.diff(omega_cmd, axis=0)
    moving = np.flatnonzero(rcs_mode & np.any(np.abs(dw) > 0.0, axis=1))
    for k in moving:
        allocate(int(k), inertia @ dw[k])
    # 2. limit-cycle turn-arounds.
    for k, d in zip(lc_k, lc_dw, strict=True):
        allocate(int(k), inertia @ d)
    # 3. firings and burns.
    pairs = thr.balanced_pairs()
    me_cfg = prop["main_engine"]
    u_nom, u_true, s_axis = me_axes(prop, true)
    k_sf = float(prop["accelerometer"]["k_sf_m_s_per_dn"])
    for i, seg in enumerate(segments):
        a, b = int(seg_start[i]), int(seg_start[i + 1])
        if seg.kind == "firing" and seg.dv_m_s > 0.0 and pairs:
            every = max(1, round(4.0 / dt))
            ks = np.arange(a + every // 2, b, every)
            per = seg.dv_m_s / max(1, ks.size)
            # onboard eq. 1 for one balanced pair: 2·eff(w)·T/m = per
            w = min(rcs_burn_width(thr, 2, mass_ob, per), dt)
            for m, k in enumerate(ks):
                p = pairs[m % len(pairs)]
                for j in p:
                    pulses.add(int(k), j, w, dt)
        elif seg.kind == "burn" and seg.engine == "rcs":
            unc = np.flatnonzero(~thr.coupled)
            w = rcs_burn_width(thr, unc.size, mass_ob, seg.dv_m_s)
            full = int(w // dt)
            for jj in unc.tolist():
                j = int(jj)
                pulses.on[a : a + full, j] = dt
                if a + full < b:
                    pulses.on[a + full, j] = w - full * dt
        elif seg.kind == "burn" and seg.engine == "main_engine":
            accel.extend(
                _me_burn(
                    a, b, seg, u_nom, u_true, s_axis, k_sf, me_cfg, true, prop, dt, rng, impulses
                )
            )
    # True impulses of the RCS pulses (contiguous pulses merged, Roth eq. 1 per pulse).
    on = pulses.on
    for j in range(thr.ids.size):
        ks = np.flatnonzero(on[:, j] > 0.0)
        if ks.size == 0:
            continue
        start = 0
        while start < ks.size:
            end = start
            while end + 1 < ks.size and ks[end + 1] == ks[end] + 1 and on[ks[end], j] >= dt - 1e-9:
                end += 1
            width = float(on[ks[start : end + 1], j].sum())
            eff = float(thr.effective_width(width, thr.tau_rise, thr.tau_fall))
            k_mid = int(ks[start] + min(end - start, int(0.5 * width / dt)))
            impulses.append((k_mid, thr.direction[j] * true.rcs_thrust * eff, "rcs"))
            start = end + 1
    impulses.sort(key=lambda x: x[0])
    # Mass: RCS and main-engine propellant, in time order.
    burn = np.zeros(n)
    for k_imp, imp, src in impulses:
        isp = thr.isp if src == "rcs" else float(me_cfg["isp_s"])
        burn[int(k_imp)] += float(np.linalg.norm(imp)) / (isp * G0)
    mass = true.mass0 - np.concatenate(([0.0], np.cumsum(burn)))
    return Propulsion(pulses=on, impulses=impulses, accel=accel, mass=mass)


def _me_burn(
    a: int,
    b: int,
    seg: Segment,
    u_nom: Array,
    u_true: Array,
    s_axis: Array,
    k_sf: float,
    me_cfg: dict[str, Any],
    true: TrueProp,
    prop: dict[str, Any],
    dt: float,
    rng: np.random.Generator,
    impulses: list[tuple[int, Array, str]],
) -> list[AccelSample]:
    """Main-engine burn: pre-aim lead, ignition, accelerometer-terminated cutoff."""
    lead = round(float(me_cfg["pre_aim_lead_s"]) / dt)
    ignition = a + lead
    z_pre = float(u_nom @ s_axis)
    acc = prop["accelerometer"]
    min_quiet = float(acc["min_quiescent_s"])
    mass = true.mass0
    mdot = true.me_thrust / (float(me_cfg["isp_s"]) * G0)
    # onboard k_bias: the mean of the quiescent (pre-ignition) readings, as Roth §II says.
    samples: list[AccelSample] = []
    carry = 0.0
    dv_onboard = 0.0
    k_bias_ob = 0.0
    engine = False
    cut = False
    gimbal = np.zeros(2)
    quiet_dn: list[int] = []
    a_corr = float(np.exp(-dt / 20.0))
    for k in range(a, b):
        frac = 0.0
        if k >= ignition and not cut:
            engine = True
            frac = 1.0
        if engine and not cut:
            gimbal = a_corr * gimbal + math.sqrt(1 - a_corr**2) * true.gimbal_sigma * (
                rng.standard_normal(2)
            )
        tilt = frames.to_matrix(frames.from_rotvec(np.array([gimbal[0], gimbal[1], 0.0])))
        u_t = tilt @ u_true
        u_fsw = tilt @ u_nom
        delta_z = float(u_fsw @ s_axis) - z_pre
        acc_sense = true.me_thrust / mass * float(u_t @ s_axis)
        if engine and not cut:
            # cutoff inside this interval when the onboard dV would pass the command
            step = acc_sense * (1.0 + true.accel_scale_error) * dt
            per_unit = (step - k_bias_ob * dt) / (z_pre + delta_z)
            if dv_onboard + per_unit >= seg.dv_m_s:
                frac = max(0.0, (seg.dv_m_s - dv_onboard) / per_unit)
                cut = True
        raw = (acc_sense * (1.0 + true.accel_scale_error) * frac + true.accel_bias) * dt
        carry += raw / k_sf
        dn = round(carry)
        carry -= dn
        if k < ignition:
            quiet_dn.append(dn)
            if (k - a + 1) * dt >= min_quiet:
                k_bias_ob = float(np.mean(quiet_dn)) * k_sf / dt
        else:
            dv_onboard += (k_sf * dn - k_bias_ob * dt) / (z_pre + delta_z)
        if frac > 0.0:
            impulse = true.me_thrust * frac * dt
            impulses.append((k, u_t * impulse, "me"))
            mass -= mdot * frac * dt
        samples.append(
            AccelSample(
                k=k,
                interval=dt,
                dn=int(dn),
                gimbal=gimbal.copy(),
                u_body=u_fsw,
                z_pre_aim=z_pre,
                delta_z=delta_z,
                engine_on=frac > 0.0,
            )
        )
        if cut and frac == 0.0 and k > ignition + 1:
            engine = False
    return samples


def phase_name(phase: int) -> str:
    """Lower-case phase name."""
    return Phase(phase).name.lower()
