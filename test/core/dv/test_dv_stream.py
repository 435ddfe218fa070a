"""/dv/increment live (gnc_replay.core.dv.stream): the streamed increments equal the batch."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from dv_scenarios import CFG, DT, angle, build_me_maneuver, build_rcs_maneuver, ns
from numpy.testing import assert_allclose

from gnc_replay.core import dv
from gnc_replay.core.telemetry import (
    NS_PER_S,
    AacsModeState,
    AccelCounts,
    ThrusterPulses,
)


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
