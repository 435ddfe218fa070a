"""Segmentation of the AACS mode timeline (gnc_replay.core.dv.segments)."""

from __future__ import annotations

from dv_scenarios import CFG, DT, T0, ns
from numpy.testing import assert_allclose

from gnc_replay.core import dv, frames
from gnc_replay.core.telemetry import (
    AacsModeState,
    ControlMode,
    Phase,
)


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
