"""ΔV events of a stretch of telemetry: :func:`compute_events` and what it returns.

Events come from the AACS mode timeline (:func:`~gnc_replay.core.dv.segments.segment`):
each segment's phases sum Roth eq. 1 (RCS) and eq. 2–3 (main engine) into components, and
the sum gets its uncertainty (:mod:`~gnc_replay.core.dv.uncertainty`). Times: integer UTC
POSIX ns for events, float POSIX s for samples; ΔV m/s ICRF.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gnc_replay.core import frames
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
    check_times,
    data_span,
    guard_inputs,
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
from gnc_replay.core.dv.rcs import RcsPulseResult, rcs_pulse_dv, uncoupled_spans
from gnc_replay.core.dv.results import (
    DvComponent,
    DvEvent,
    DvResult,
    IncrementTable,
    VirtualAccelerometerCheck,
)
from gnc_replay.core.dv.segments import PHASE_NAMES, PhaseIndex, Segment, segment
from gnc_replay.core.dv.uncertainty import (
    EventUncertainty,
    PointingPlaneError,
    event_uncertainty,
    maneuver_uncertainty,
    pointing_plane_error,
)
from gnc_replay.core.telemetry import NS_PER_S, AacsModeState, ControlMode, Phase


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


def _merge(comps: Components, key: tuple[Phase, Source], add: ComponentSum) -> None:
    comps[key] = comps[key].plus(add) if key in comps else add


class _IncrementRows:
    """Per-row increments collected stage by stage (RCS rows, then each maneuver's)."""

    def __init__(self) -> None:
        self.t0: list[Array] = []
        self.t1: list[Array] = []
        self.dv: list[Array] = []
        self.source: list[IntArray] = []
        self.flat: list[IntArray] = []

    def add(self, t0: Array, t1: Array, dv: Array, source: Source, flat: IntArray) -> None:
        """Rows with span [t0, t1] (POSIX s), ΔV (m/s ICRF) and flat phase-run index."""
        self.t0.append(t0)
        self.t1.append(t1)
        self.dv.append(dv)
        self.source.append(np.full(t0.size, int(source), dtype=np.int64))
        self.flat.append(flat)


@dataclass(frozen=True)
class _RcsRows:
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
class _AccelRows:
    """Where each accelerometer row falls: flat run, in a main-engine burn, segment."""

    flat: IntArray
    in_burn: BoolArray
    segment: IntArray


@dataclass(frozen=True)
class _MePart:
    """What eq. 2–3 gave a main-engine maneuver."""

    components: Components
    correction: MisalignmentCorrection | None
    bias: BiasEstimate


def _rcs_stage(
    pulses: PulseTable,
    config: PropulsionConfig,
    attitude: AttitudeHistory,
    topic: str,
    index: PhaseIndex,
    ledger: RejectionLedger,
    n_in: int,
) -> _RcsRows:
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
    return _RcsRows(res, p_flat, dv_sum, np.asarray(n, dtype=np.int64), t0, t1)


def _accel_stage(
    accel: AccelTable,
    segs: Sequence[Segment],
    index: PhaseIndex,
    ledger: RejectionLedger,
    topic: str,
    n_in: int,
) -> _AccelRows:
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
    return _AccelRows(a_flat, in_burn, a_seg)


def _quiescent_bias(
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


def _main_engine_part(
    si: int,
    sg: Segment,
    accel: AccelTable,
    rows: _AccelRows,
    index: PhaseIndex,
    spans: tuple[Array, Array],
    attitude: AttitudeHistory,
    config: PropulsionConfig,
    topic: str,
    ledger: RejectionLedger,
) -> tuple[_MePart, IntArray, Array]:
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
    bias = _quiescent_bias(accel, mine, t_ign, spans, config)
    ledger.counts["accel_quiescent"] += bias.n_samples
    if not bias.estimated:
        ledger.flag(si, "no quiescent accelerometer period before the burn: configured k_bias used")
    burn_rows = np.flatnonzero(mine & rows.in_burn & (accel.t_end > t_ign + 1e-6))
    if burn_rows.size == 0:
        if burn_runs:
            ledger.flag(si, "burn phase without accelerometer counts")
        return _MePart({}, None, bias), np.zeros(0, dtype=np.int64), np.zeros((0, 3))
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
        _merge(
            comps,
            (sg.runs[int(index.run[fi])].phase, Source.MAIN_ENGINE),
            ComponentSum(
                dv_corr[sel].sum(axis=0),
                int(rws.size),
                float(np.min(accel.t_end[rws] - accel.interval[rws])),
                float(np.max(accel.t_end[rws])),
            ),
        )
    return _MePart(comps, correction, bias), okr, dv_corr[ok]


@dataclass(frozen=True)
class _Epochs:
    """|ΔV| weights of the increments per flat run (last slot: before the first run)."""

    weight: Array
    weighted_time: Array

    @classmethod
    def of(cls, flat: IntArray, t0: Array, t1: Array, dv: Array, n_flat: int) -> _Epochs:
        """From the increments' runs, spans (POSIX s) and ΔV."""
        slot = np.where(flat >= 0, flat, n_flat)
        w = np.linalg.norm(dv, axis=1)
        mid = 0.5 * (t0 + t1)
        return cls(
            np.asarray(np.bincount(slot, weights=w, minlength=n_flat + 1), dtype=np.float64),
            np.asarray(np.bincount(slot, weights=w * mid, minlength=n_flat + 1), dtype=np.float64),
        )

    def epoch_ns(self, sg: Segment, first: int) -> int:
        """Impulsive epoch of a segment: the |ΔV|-weighted mean time of its increments (the
        middle of the segment when it has none)."""
        runs = slice(first, first + len(sg.runs))
        w_sum = float(np.sum(self.weight[runs]))
        if w_sum > 0.0:
            return round(float(np.sum(self.weighted_time[runs])) / w_sum * NS_PER_S)
        return (sg.start_ns + sg.end_ns) // 2


def _components(comps: Components) -> tuple[DvComponent, ...]:
    """The components in time order (then eq. 1 before eq. 2)."""
    return tuple(
        DvComponent(
            PHASE_NAMES[ph],
            ph,
            src,
            round(v.t0_s * NS_PER_S),
            round(v.t1_s * NS_PER_S),
            np.asarray(v.dv_icrf, dtype=np.float64),
            int(v.n_samples),
        )
        for (ph, src), v in sorted(comps.items(), key=lambda kv: (kv[1].t0_s, kv[0][1]))
    )


def _virtual_accelerometer(
    sg: Segment, first: int, cmd: Array, pulses: PulseTable, rcs: _RcsRows
) -> VirtualAccelerometerCheck | None:
    """Roth §III-B check of an RCS maneuver's burn against its commanded magnitude."""
    flats = range(first, first + len(sg.runs))
    burn_flats = [fi for fi in flats if sg.runs[fi - first].phase == Phase.BURN]
    rows = np.flatnonzero(rcs.result.accepted & np.isin(rcs.flat, burn_flats))
    if not rows.size:
        return None
    dv = rcs.result.dv_icrf[rows]
    per_interval = _per_interval_magnitudes(pulses.t[rows], dv)
    cm = float(np.linalg.norm(cmd))
    bm = float(np.linalg.norm(dv.sum(axis=0)))
    tol = float(np.max(per_interval)) + 1e-3 * cm
    return VirtualAccelerometerCheck(cm, bm, bm - cm, tol, abs(bm - cm) <= tol)


def _pointing_plane(
    sg: Segment, cmd: Array | None, unc: EventUncertainty, attitude: AttitudeHistory
) -> PointingPlaneError | None:
    """Goodson's pointing-plane error of the estimate, at the burn attitude."""
    if cmd is None or not float(np.linalg.norm(cmd)) > 0.0:
        return None
    qb, okb = attitude.at([_burn_time_ns(sg) / NS_PER_S])
    if not okb[0]:
        return None
    sc_x = frames.rotate_to_j2000(qb[0], [1.0, 0.0, 0.0])
    return pointing_plane_error(unc.dv_icrf, cmd, sc_x, unc.covariance_icrf)


def _event(
    si: int,
    sg: Segment,
    comps: Components,
    me: _MePart | None,
    epoch_ns: int,
    pulses: PulseTable,
    rcs: _RcsRows,
    index: PhaseIndex,
    attitude: AttitudeHistory,
    config: PropulsionConfig,
    ledger: RejectionLedger,
) -> DvEvent:
    """The event of segment ``si`` from its components (telemetry sum, uncertainty, checks)."""
    maneuver = sg.kind in (EventKind.MAIN_ENGINE_MANEUVER, EventKind.RCS_MANEUVER)
    if not comps:
        ledger.flag(si, "maneuver without any dV input")
    ledger.flag_rejections(si)
    components = _components(comps)
    tel = np.sum([c.dv_icrf for c in components], axis=0) if components else np.zeros(3)
    cmd = sg.commanded_dv_icrf if maneuver else None
    burn_tel = np.zeros(3)
    for c in components:
        if c.phase == Phase.BURN:
            burn_tel = burn_tel + c.dv_icrf
    if cmd is not None and maneuver:
        unc = maneuver_uncertainty(burn_tel, tel - burn_tel, sg.kind, config, cmd)
    else:
        unc = event_uncertainty(tel, sg.kind, config, None)
    va = None
    if sg.kind == EventKind.RCS_MANEUVER and cmd is not None:
        va = _virtual_accelerometer(sg, int(index.first[si]), cmd, pulses, rcs)
    return DvEvent(
        event_id=sg.event_id,
        kind=sg.kind,
        start_ns=sg.start_ns,
        end_ns=sg.end_ns,
        epoch_ns=epoch_ns,
        dv_icrf=unc.dv_icrf,
        dv_telemetry_icrf=np.asarray(tel, dtype=np.float64),
        covariance_icrf=unc.covariance_icrf,
        components=components,
        uncertainty=unc,
        commanded_dv_icrf=cmd,
        pointing_plane=_pointing_plane(sg, cmd, unc, attitude),
        misalignment=me.correction if me is not None else None,
        k_bias=me.bias if me is not None else None,
        virtual_accelerometer=va,
        flag_reasons=ledger.flags(si),
        n_rejected=ledger.n_rejected(si),
    )


def compute_events(
    modes: Sequence[AacsModeState],
    pulses: PulseTable,
    accel: AccelTable,
    attitude: AttitudeHistory,
    config: PropulsionConfig,
    *,
    start_ns: int | None = None,
    end_ns: int | None = None,
    pulse_topic: str = "/thrusters/pulses",
    accel_topic: str = "/accel/counts",
    other_rcs_max_span_s: float | None = None,
) -> DvResult:
    """ΔV events of a stretch of telemetry (Roth eq. 1–3, segmentation, uncertainty).

    Args:
        modes: AACS mode records covering the stretch.
        pulses: RCS pulses.
        accel: accelerometer readings.
        attitude: attitude history (J2000 → body) covering the samples.
        config: propulsion configuration.
        start_ns, end_ns: span of the data (defaults: from the samples and modes).
        pulse_topic, accel_topic: names used in diagnostics.
        other_rcs_max_span_s: longest "other RCS" arc, s (see :func:`segment`; None: up
            to the next named event).

    Returns:
        Events (segments with ΔV input, and every named maneuver), per-row increments,
        rejections and counters. Bad samples (:func:`guard_inputs`, :func:`validate_pulses`,
        eq. 2 checks) are rejected and counted and their event flagged; nothing else is
        lost.

    Raises:
        InputError: when a mode record or ``start_ns``/``end_ns`` is not a time
            (\\|t\\| ≥ :data:`MAX_ABS_TIME_S`).
    """
    check_times(modes, start_ns, end_ns)
    n_pulses_in, n_accel_in = len(pulses), len(accel)
    pulses, accel, entry_rej = guard_inputs(pulses, accel, pulse_topic, accel_topic)
    start_ns, end_ns = data_span(modes, pulses, accel, config, start_ns, end_ns)
    span_ns = (
        round(other_rcs_max_span_s * NS_PER_S)
        if other_rcs_max_span_s is not None and math.isfinite(other_rcs_max_span_s)
        else None
    )
    segs = segment(modes, start_ns=start_ns, end_ns=end_ns, max_unnamed_span_ns=span_ns)
    index = PhaseIndex.of(segs)
    ledger = RejectionLedger(segs, index)
    ledger.reject_at_times(entry_rej)
    rcs = _rcs_stage(pulses, config, attitude, pulse_topic, index, ledger, n_pulses_in)
    rows = _accel_stage(accel, segs, index, ledger, accel_topic, n_accel_in)
    inc = _IncrementRows()
    acc = rcs.result.accepted
    iv = np.where(np.isfinite(pulses.interval), pulses.interval, pulses.on_time)
    inc.add(
        pulses.t[acc], pulses.t[acc] + iv[acc], rcs.result.dv_icrf[acc], Source.RCS, rcs.flat[acc]
    )
    spans = uncoupled_spans(pulses, rcs.result)
    me_parts: dict[int, _MePart] = {}
    for si, sg in enumerate(segs):
        if sg.kind == EventKind.MAIN_ENGINE_MANEUVER:
            me_parts[si], okr, dv = _main_engine_part(
                si, sg, accel, rows, index, spans, attitude, config, accel_topic, ledger
            )
            if okr.size:
                t1 = accel.t_end[okr]
                inc.add(t1 - accel.interval[okr], t1, dv, Source.MAIN_ENGINE, rows.flat[okr])
    return _assemble(segs, index, inc, me_parts, pulses, rcs, attitude, config, ledger)


def _assemble(
    segs: Sequence[Segment],
    index: PhaseIndex,
    inc: _IncrementRows,
    me_parts: Mapping[int, _MePart],
    pulses: PulseTable,
    rcs: _RcsRows,
    attitude: AttitudeHistory,
    config: PropulsionConfig,
    ledger: RejectionLedger,
) -> DvResult:
    """The events of the segments with ΔV input (and every named maneuver), the increment
    table in time order, and the counters."""
    flat = np.concatenate(inc.flat)
    t0, t1 = np.concatenate(inc.t0), np.concatenate(inc.t1)
    dv = np.concatenate(inc.dv).reshape(-1, 3)
    epochs = _Epochs.of(flat, t0, t1, dv, index.size)
    events: list[DvEvent] = []
    seg_event = np.full(len(segs) + 1, -1, dtype=np.int64)
    for si, sg in enumerate(segs):
        first = int(index.first[si])
        me = me_parts.get(si)
        comps = dict(me.components) if me is not None else {}
        for fi in range(first, first + len(sg.runs)):
            c = rcs.component(fi)
            if c is not None:
                _merge(comps, (sg.runs[fi - first].phase, Source.RCS), c)
        maneuver = sg.kind in (EventKind.MAIN_ENGINE_MANEUVER, EventKind.RCS_MANEUVER)
        if not comps and not (sg.named and maneuver):
            continue
        seg_event[si] = len(events)
        events.append(
            _event(
                si,
                sg,
                comps,
                me,
                epochs.epoch_ns(sg, first),
                pulses,
                rcs,
                index,
                attitude,
                config,
                ledger,
            )
        )
    order = np.argsort(t0, kind="stable")
    increments = IncrementTable(
        t0[order],
        t1[order],
        dv[order],
        np.concatenate(inc.source)[order],
        seg_event[index.segment[flat]][order],
    )
    counts = ledger.counts
    counts["events"] = len(events)
    counts["events_flagged"] = sum(1 for e in events if e.flagged)
    counts["rejected"] = len(ledger.rejections)
    return DvResult(tuple(events), increments, tuple(ledger.rejections), dict(counts))


def _burn_time_ns(sg: Segment) -> int:
    burn = [r for r in sg.runs if r.phase == Phase.BURN]
    return burn[0].start_ns if burn else sg.start_ns


def _per_interval_magnitudes(t: Array, dv: Array) -> Array:
    keys, inv = np.unique(np.round(t * NS_PER_S).astype(np.int64), return_inverse=True)
    sums = np.zeros((keys.size, 3))
    np.add.at(sums, inv, dv)
    return np.asarray(np.linalg.norm(sums, axis=1))
