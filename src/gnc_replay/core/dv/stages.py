"""The per-equation stages of :func:`gnc_replay.core.dv.events.compute_events`: eq. 1 of
every pulse row summed per phase run, the placing of accelerometer rows, and eq. 2–3 of each
main-engine maneuver, all summed into typed components. Times: POSIX s; ΔV m/s ICRF.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gnc_replay.core.dv.config import (
    Array,
    BoolArray,
    EventKind,
    IntArray,
    PropulsionConfig,
    Source,
)
from gnc_replay.core.dv.inputs import (
    AccelTable,
    AttitudeHistory,
    PulseTable,
    Rejection,
    RejectionKind,
)
from gnc_replay.core.dv.ledger import RejectionLedger
from gnc_replay.core.dv.main_engine import (
    BiasEstimate,
    MisalignmentCorrection,
    estimate_k_bias,
    event_misalignment,
    me_increment_dv,
    overlaps,
)
from gnc_replay.core.dv.rcs import RcsPulseResult, rcs_pulse_dv
from gnc_replay.core.dv.segments import PhaseIndex, Segment
from gnc_replay.core.telemetry import NS_PER_S, ControlMode, Phase


@dataclass(frozen=True)
class ComponentSum:
    """A component while its event is built: ΔV summed so far and the span of its samples.

    Attributes:
        dv_icrf: (3,) m/s ICRF.
        n_samples: samples summed.
        t0_s, t1_s: first and last instant of the samples, POSIX s.
    """

    dv_icrf: Array
    n_samples: int
    t0_s: float
    t1_s: float

    def plus(self, other: ComponentSum) -> ComponentSum:
        """This sum with ``other``'s samples added."""
        return ComponentSum(
            self.dv_icrf + other.dv_icrf,
            self.n_samples + other.n_samples,
            min(self.t0_s, other.t0_s),
            max(self.t1_s, other.t1_s),
        )


#: an event's components by (phase, source), in the order first summed
Components = dict[tuple[Phase, Source], ComponentSum]


def merge_component(comps: Components, key: tuple[Phase, Source], add: ComponentSum) -> None:
    """Add ``add`` to the component ``key`` (a new component when it has none yet)."""
    comps[key] = comps[key].plus(add) if key in comps else add


@dataclass(frozen=True)
class RcsRows:
    """Eq. 1 of every pulse row, with the phase run of each row and the sums per run.

    Attributes:
        result: eq. 1 per row.
        flat: (N,) flat phase-run index of each row (−1: before the first run).
        dv_sum, n, t0, t1: per flat run (last slot: before the first run): ΔV sum, accepted
            rows, first start and last end (POSIX s).
    """

    result: RcsPulseResult
    flat: IntArray
    dv_sum: Array
    n: IntArray
    t0: Array
    t1: Array

    def component(self, fi: int) -> ComponentSum | None:
        """The RCS component of flat run ``fi``, or None when no pulse was accepted in it."""
        if not self.n[fi]:
            return None
        return ComponentSum(
            self.dv_sum[fi].copy(), int(self.n[fi]), float(self.t0[fi]), float(self.t1[fi])
        )


@dataclass(frozen=True)
class AccelRows:
    """Where each accelerometer row falls: flat run, in a main-engine burn, segment."""

    flat: IntArray
    in_burn: BoolArray
    segment: IntArray


@dataclass(frozen=True)
class MePart:
    """What eq. 2–3 gave a main-engine maneuver."""

    components: Components
    correction: MisalignmentCorrection | None
    bias: BiasEstimate


def rcs_stage(
    pulses: PulseTable,
    config: PropulsionConfig,
    attitude: AttitudeHistory,
    topic: str,
    index: PhaseIndex,
    ledger: RejectionLedger,
    n_in: int,
) -> RcsRows:
    """Eq. 1 for every pulse row and its sums per phase run (a vectorized group-by);
    ``n_in``: rows before :func:`guard_inputs` (counted)."""
    res = rcs_pulse_dv(pulses, config, attitude, topic)
    p_flat = index.at(pulses.t)
    ledger.reject_at_times(res.rejections)
    acc = res.accepted
    ledger.counts["pulses"] = n_in
    ledger.counts["pulses_accepted"] = int(np.sum(acc))
    ledger.counts["pulses_coupled"] = int(np.sum(res.coupled))
    n_flat = index.size
    slot = np.where(p_flat >= 0, p_flat, n_flat)[acc]
    dv_sum = np.zeros((n_flat + 1, 3))
    np.add.at(dv_sum, slot, res.dv_icrf[acc])
    t0 = np.full(n_flat + 1, np.inf)
    t1 = np.full(n_flat + 1, -np.inf)
    np.minimum.at(t0, slot, pulses.t[acc])
    np.maximum.at(t1, slot, (pulses.t + np.nan_to_num(pulses.on_time))[acc])
    n = np.bincount(slot, minlength=n_flat + 1)
    return RcsRows(res, p_flat, dv_sum, np.asarray(n, dtype=np.int64), t0, t1)


def accel_stage(
    accel: AccelTable,
    segs: Sequence[Segment],
    index: PhaseIndex,
    ledger: RejectionLedger,
    topic: str,
    n_in: int,
) -> AccelRows:
    """Place each accelerometer row (burn, quiescent or idle); reject engine-on rows outside
    every main-engine burn phase. ``n_in``: rows before :func:`guard_inputs` (counted)."""
    a_flat = index.at(accel.t_end - 0.5 * accel.interval)
    burn_flat = np.array(
        [
            segs[int(si)].kind == EventKind.MAIN_ENGINE_MANEUVER
            and (
                segs[int(si)].runs[int(ri)].phase == Phase.BURN
                or segs[int(si)].runs[int(ri)].control == ControlMode.MAIN_ENGINE
            )
            for si, ri in zip(index.segment[:-1], index.run[:-1], strict=True)
        ]
        + [False],
        dtype=np.bool_,
    )
    in_burn = burn_flat[a_flat]
    a_seg = index.segment[a_flat]
    for j in np.flatnonzero(accel.engine_on & ~in_burn):
        ledger.reject(
            Rejection(
                RejectionKind.ACCEL_WITHOUT_BURN,
                f"{topic} seq {int(accel.seq[j])}",
                float(accel.t_end[j]),
                f"accelerometer counts ({int(accel.dn[j])} DN, engine on) outside any "
                "main-engine burn phase",
            ),
            int(a_seg[j]),
        )
    ledger.counts["accel_samples"] = n_in
    ledger.counts["accel_idle"] = int(np.sum(~accel.engine_on & ~in_burn))
    return AccelRows(a_flat, in_burn, a_seg)


def quiescent_bias(
    accel: AccelTable,
    mine: BoolArray,
    t_ign: float,
    spans: tuple[Array, Array],
    config: PropulsionConfig,
) -> BiasEstimate:
    """Eq. 2's k_bias from the engine-off samples of a maneuver before ignition (also those of
    the burn phase's pre-aim lead) with no uncoupled RCS pulse (``spans``) during them."""
    quiet = np.flatnonzero(mine & ~accel.engine_on & (accel.t_end <= t_ign + 1e-6))
    quiet = quiet[np.isfinite(accel.interval[quiet]) & (accel.interval[quiet] > 0.0)]
    if quiet.size:
        q_t1 = accel.t_end[quiet]
        quiet = quiet[~overlaps(q_t1 - accel.interval[quiet], q_t1, *spans)]
    return estimate_k_bias(accel.dn[quiet], accel.interval[quiet], config.accelerometer)


def main_engine_part(
    si: int,
    sg: Segment,
    accel: AccelTable,
    rows: AccelRows,
    index: PhaseIndex,
    spans: tuple[Array, Array],
    attitude: AttitudeHistory,
    config: PropulsionConfig,
    topic: str,
    ledger: RejectionLedger,
) -> tuple[MePart, IntArray, Array]:
    """Eq. 2–3 of main-engine maneuver ``si``.

    Returns:
        ``(part, okr, dv)``: its components, correction and bias; the accepted burn rows and
        their misalignment-corrected ΔV (m/s ICRF).
    """
    burn_runs = [
        r for r in sg.runs if r.phase == Phase.BURN or r.control == ControlMode.MAIN_ENGINE
    ]
    if not burn_runs:
        ledger.flag(si, "main-engine maneuver without a burn phase")
    mine = rows.segment == si
    fired = np.flatnonzero(mine & rows.in_burn & accel.engine_on)
    # ignition: start of the first engine-on interval (else the burn phase start)
    if fired.size:
        t_ign = float(np.min(accel.t_end[fired] - accel.interval[fired]))
        ignition_ns = round(t_ign * NS_PER_S)
    else:
        ignition_ns = burn_runs[0].start_ns if burn_runs else sg.start_ns
        t_ign = ignition_ns / NS_PER_S
    bias = quiescent_bias(accel, mine, t_ign, spans, config)
    ledger.counts["accel_quiescent"] += bias.n_samples
    if not bias.estimated:
        ledger.flag(si, "no quiescent accelerometer period before the burn: configured k_bias used")
    burn_rows = np.flatnonzero(mine & rows.in_burn & (accel.t_end > t_ign + 1e-6))
    if burn_rows.size == 0:
        if burn_runs:
            ledger.flag(si, "burn phase without accelerometer counts")
        return MePart({}, None, bias), np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    dv_i, _, ok, rej = me_increment_dv(accel, burn_rows, bias.k_bias, config, attitude, topic)
    for r in rej:
        ledger.reject(r, si)
    ledger.counts["accel_burn_accepted"] += int(np.sum(ok))
    correction = event_misalignment(sg, dv_i[ok].sum(axis=0), ignition_ns, attitude, config)
    if not correction.applied:
        ledger.flag(si, f"misalignment correction not applied: {correction.note}")
    dv_corr = dv_i @ correction.rotation_icrf.T
    okr = burn_rows[ok]
    comps: Components = {}
    for fi in np.unique(rows.flat[okr]):
        sel = ok & (rows.flat[burn_rows] == fi)
        rws = burn_rows[sel]
        merge_component(
            comps,
            (sg.runs[int(index.run[fi])].phase, Source.MAIN_ENGINE),
            ComponentSum(
                dv_corr[sel].sum(axis=0),
                int(rws.size),
                float(np.min(accel.t_end[rws] - accel.interval[rws])),
                float(np.max(accel.t_end[rws])),
            ),
        )
    return MePart(comps, correction, bias), okr, dv_corr[ok]
