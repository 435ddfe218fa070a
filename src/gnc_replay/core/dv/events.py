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
    EventKind,
    IntArray,
    PropulsionConfig,
    Source,
)
from gnc_replay.core.dv.inputs import (
    AccelTable,
    AttitudeHistory,
    PulseTable,
    check_times,
    data_span,
    guard_inputs,
)
from gnc_replay.core.dv.ledger import RejectionLedger
from gnc_replay.core.dv.rcs import uncoupled_spans
from gnc_replay.core.dv.results import (
    DvComponent,
    DvEvent,
    DvResult,
    IncrementTable,
    VirtualAccelerometerCheck,
)
from gnc_replay.core.dv.segments import PHASE_NAMES, PhaseIndex, Segment, segment
from gnc_replay.core.dv.stages import (
    Components,
    MePart,
    RcsRows,
    accel_stage,
    main_engine_part,
    merge_component,
    rcs_stage,
)
from gnc_replay.core.dv.uncertainty import (
    EventUncertainty,
    PointingPlaneError,
    event_uncertainty,
    maneuver_uncertainty,
    pointing_plane_error,
)
from gnc_replay.core.telemetry import NS_PER_S, AacsModeState, Phase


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
    sg: Segment, first: int, cmd: Array, pulses: PulseTable, rcs: RcsRows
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
    me: MePart | None,
    epoch_ns: int,
    pulses: PulseTable,
    rcs: RcsRows,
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
    rcs = rcs_stage(pulses, config, attitude, pulse_topic, index, ledger, n_pulses_in)
    rows = accel_stage(accel, segs, index, ledger, accel_topic, n_accel_in)
    inc = _IncrementRows()
    acc = rcs.result.accepted
    iv = np.where(np.isfinite(pulses.interval), pulses.interval, pulses.on_time)
    inc.add(
        pulses.t[acc], pulses.t[acc] + iv[acc], rcs.result.dv_icrf[acc], Source.RCS, rcs.flat[acc]
    )
    spans = uncoupled_spans(pulses, rcs.result)
    me_parts: dict[int, MePart] = {}
    for si, sg in enumerate(segs):
        if sg.kind == EventKind.MAIN_ENGINE_MANEUVER:
            me_parts[si], okr, dv = main_engine_part(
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
    me_parts: Mapping[int, MePart],
    pulses: PulseTable,
    rcs: RcsRows,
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
                merge_component(comps, (sg.runs[fi - first].phase, Source.RCS), c)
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
