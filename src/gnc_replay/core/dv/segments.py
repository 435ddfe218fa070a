"""Segmentation of the AACS mode timeline into ΔV events.

A maneuver with its phases (wind turns, offset turn, burn, deadband tightening, unwinds,
post-burn), reaction-wheel biases, and other RCS activity as arcs (Roth §III-C). Times:
integer UTC POSIX nanoseconds, spans end-exclusive.
"""

from __future__ import annotations

import datetime
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gnc_replay.core.dv.config import Array, EventKind, IntArray
from gnc_replay.core.telemetry import NS_PER_S, AacsModeState, ControlMode, Phase

PHASE_NAMES: Mapping[Phase, str] = {p: p.name.lower() for p in Phase}
PHASE_NAMES = {**PHASE_NAMES, Phase.NONE: "other"}


@dataclass(frozen=True)
class PhaseRun:
    """A run of one AACS phase inside a segment (ns, end exclusive)."""

    phase: Phase
    control: ControlMode
    start_ns: int
    end_ns: int


@dataclass(frozen=True)
class Segment:
    """A span of the AACS mode timeline that forms one ΔV event.

    Attributes:
        event_id: id from /aacs/mode (synthesized "RCS@<start>" for unnamed activity).
        kind: event kind.
        start_ns, end_ns: span (end exclusive; the end of data for the last one).
        runs: its phase runs.
        commanded_dv_icrf: last valid commanded ΔV in the span, or None.
        named: the id came from the mode topic.
    """

    event_id: str
    kind: EventKind
    start_ns: int
    end_ns: int
    runs: tuple[PhaseRun, ...]
    commanded_dv_icrf: Array | None
    named: bool


def iso_utc(ns: int) -> str:
    """UTC POSIX ns → ISO 8601 with milliseconds and a Z (event ids, products)."""
    sec, rem = divmod(int(ns), NS_PER_S)
    d = datetime.datetime.fromtimestamp(sec, tz=datetime.UTC)
    return d.strftime("%Y-%m-%dT%H:%M:%S") + f".{rem // 1_000_000:03d}Z"


def _kind_of(runs: Sequence[PhaseRun]) -> EventKind:
    phases = {r.phase for r in runs}
    if any(r.control == ControlMode.MAIN_ENGINE for r in runs) or Phase.OFFSET_TURN in phases:
        return EventKind.MAIN_ENGINE_MANEUVER
    if Phase.BURN in phases:
        return EventKind.RCS_MANEUVER
    if Phase.WHEEL_BIAS in phases:
        return EventKind.WHEEL_BIAS
    return EventKind.OTHER_RCS


def segment(
    modes: Sequence[AacsModeState],
    *,
    start_ns: int | None = None,
    end_ns: int | None = None,
    max_unnamed_span_ns: int | None = None,
) -> list[Segment]:
    """Split the AACS mode timeline into event segments.

    Consecutive records with the same non-empty event id form one event. Records without an
    id, whatever their control mode, form one "other RCS" arc from the first of them to the
    next named record: Roth §III-C treats non-maneuver activity as small forces over arcs,
    not as one event per RWA/RCS switch. An arc longer than ``max_unnamed_span_ns`` is cut
    every ``max_unnamed_span_ns`` from its start. Time before the first record (from
    ``start_ns``) opens the arc of a first unnamed record, or is an arc of its own.

    Args:
        modes: mode records (any order; sorted by stamp here).
        start_ns: beginning of the data (default: first record).
        end_ns: end of the data (default: last record; the last segment ends there).
        max_unnamed_span_ns: longest "other RCS" arc, ns (None: until the next named record).
    """
    recs = sorted(modes, key=lambda m: m.stamp_ns)
    big = np.iinfo(np.int64).max
    t_end = end_ns if end_ns is not None else big
    span = max_unnamed_span_ns if max_unnamed_span_ns and max_unnamed_span_ns > 0 else None
    out: list[Segment] = []
    first = recs[0].stamp_ns if recs else t_end
    lead: list[PhaseRun] = []
    if start_ns is not None and start_ns < first:
        lead = [PhaseRun(Phase.NONE, ControlMode.RWA, start_ns, first)]
        if not recs or recs[0].event_id:
            out += _unnamed_arc(start_ns, first, lead, span, first if first != big else start_ns)
            lead = []
    groups: list[list[AacsModeState]] = []
    for m in recs:
        if groups and groups[-1][0].event_id == m.event_id:
            groups[-1].append(m)
        else:
            groups.append([m])
    for gi, g in enumerate(groups):
        g_end = groups[gi + 1][0].stamp_ns if gi + 1 < len(groups) else max(t_end, g[-1].stamp_ns)
        runs: list[PhaseRun] = []
        for j, m in enumerate(g):
            r_end = g[j + 1].stamp_ns if j + 1 < len(g) else g_end
            if runs and runs[-1].phase == m.phase and runs[-1].control == m.control:
                runs[-1] = PhaseRun(m.phase, m.control, runs[-1].start_ns, r_end)
            else:
                runs.append(PhaseRun(m.phase, m.control, m.stamp_ns, r_end))
        if not g[0].event_id:
            a0 = lead[0].start_ns if gi == 0 and lead else g[0].stamp_ns
            arc = (lead if gi == 0 else []) + runs
            limit = g_end if g_end != big else g[-1].stamp_ns
            out += _unnamed_arc(a0, g_end, arc, span, limit)
            continue
        cmd = next(
            (
                np.asarray(m.commanded_dv_icrf, dtype=np.float64)
                for m in reversed(g)
                if m.commanded_dv_icrf is not None
            ),
            None,
        )
        out.append(
            Segment(g[0].event_id, _kind_of(runs), g[0].stamp_ns, g_end, tuple(runs), cmd, True)
        )
    return out


def _unnamed_arc(
    a0: int, a1: int, runs: Sequence[PhaseRun], span: int | None, limit: int
) -> list[Segment]:
    """An "other RCS" arc [a0, a1) as segments of at most ``span`` ns (cuts before ``limit``)."""
    cuts = [a0]
    if span is not None:
        cuts += range(a0 + span, max(limit, a0), span)
    out = []
    for k, c in enumerate(cuts):
        d = cuts[k + 1] if k + 1 < len(cuts) else a1
        piece = tuple(
            PhaseRun(r.phase, r.control, max(r.start_ns, c), min(r.end_ns, d))
            for r in runs
            if r.start_ns < d and r.end_ns > c
        )
        if not piece:  # a zero-length arc (records sharing a stamp)
            piece = (PhaseRun(Phase.NONE, ControlMode.RWA, c, d),)
        out.append(Segment(f"RCS@{iso_utc(c)}", EventKind.OTHER_RCS, c, d, piece, None, False))
    return out


@dataclass(frozen=True)
class PhaseIndex:
    """The phase runs of a list of segments, flattened in their order.

    Attributes:
        starts_ns: (R,) start of each run, ns (non-decreasing).
        segment: (R + 1,) segment of each run; the last slot (−1, "before the first run")
            holds −1.
        run: (R + 1,) index of each run in its segment; −1 in the last slot.
        first: (S,) flat index of each segment's first run.
    """

    starts_ns: IntArray
    segment: IntArray
    run: IntArray
    first: IntArray

    @classmethod
    def of(cls, segments: Sequence[Segment]) -> PhaseIndex:
        """Flatten the runs of ``segments``."""
        starts: list[int] = []
        seg_of: list[int] = []
        run_of: list[int] = []
        for si, s in enumerate(segments):
            for ri, r in enumerate(s.runs):
                starts.append(r.start_ns)
                seg_of.append(si)
                run_of.append(ri)
        seg = np.asarray(seg_of, dtype=np.int64)
        return cls(
            np.asarray(starts, dtype=np.int64),
            np.append(seg, -1),
            np.append(np.asarray(run_of, dtype=np.int64), -1),
            np.searchsorted(seg, np.arange(len(segments)), side="left"),
        )

    @property
    def size(self) -> int:
        """Number of runs R."""
        return int(self.starts_ns.size)

    def at(self, t_s: Array) -> IntArray:
        """Flat index of the run containing each time (POSIX s); −1 before the first."""
        return flat_index(t_s, self.starts_ns)


def flat_index(t_s: Array, starts_ns: IntArray) -> IntArray:
    """Index of the phase run containing each time; −1 (the last slot) before the first."""
    t_ns = np.round(t_s * NS_PER_S).astype(np.int64)
    return np.asarray(np.searchsorted(starts_ns, t_ns, side="right") - 1, dtype=np.int64)
