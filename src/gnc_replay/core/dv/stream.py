"""Live ΔV increments of an open event window (``/dv/increment``) and the time-ordered
buffers the window is cut from.

Times: integer UTC POSIX nanoseconds (keys) and float POSIX seconds (samples); ΔV m/s ICRF.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from gnc_replay.core import frames
from gnc_replay.core.dv.config import Array, BoolArray, EventKind, IntArray, PropulsionConfig
from gnc_replay.core.dv.inputs import AccelTable, AttitudeHistory, PulseTable
from gnc_replay.core.dv.main_engine import (
    estimate_k_bias,
    event_misalignment,
    me_increment_dv,
    overlaps,
)
from gnc_replay.core.dv.rcs import (
    chain_offsets,
    chain_widths,
    chains,
    thruster_lookup,
    validate_pulses,
)
from gnc_replay.core.dv.results import IncrementTable
from gnc_replay.core.dv.segments import flat_index, segment
from gnc_replay.core.telemetry import (
    MAX_SAMPLE_INTERVAL_S,
    NS_PER_S,
    AacsModeState,
    AccelCounts,
    ControlMode,
    Phase,
    ThrusterPulses,
)

_T = TypeVar("_T")


class TimeBuffer(Generic[_T]):
    """Items in time order (integer ns keys): appends and pruning amortized O(1), windows by
    bisection. An item older than the newest is inserted in place."""

    def __init__(self) -> None:
        self._keys: list[int] = []
        self._items: list[_T] = []
        self._head = 0

    def __len__(self) -> int:
        return len(self._keys) - self._head

    def add(self, key: int, item: _T) -> None:
        """Insert ``item`` at ``key`` (after the items of equal key)."""
        keys = self._keys
        if len(keys) == self._head or key >= keys[-1]:  # empty, or after the newest
            keys.append(key)
            self._items.append(item)
        else:
            i = bisect.bisect_right(self._keys, key, lo=self._head)
            self._keys.insert(i, key)
            self._items.insert(i, item)

    @property
    def last_key(self) -> int | None:
        """Largest key, or None when empty."""
        return self._keys[-1] if len(self) else None

    @property
    def last(self) -> _T | None:
        """The item of the largest key (the last added of them), or None when empty."""
        return self._items[-1] if len(self) else None

    @property
    def first_key(self) -> int | None:
        """Smallest key, or None when empty."""
        return self._keys[self._head] if len(self) else None

    def window(self, lo: int, hi: int) -> list[_T]:
        """Items with ``lo <= key < hi``, in key order."""
        a = bisect.bisect_left(self._keys, lo, lo=self._head)
        b = bisect.bisect_left(self._keys, hi, lo=a)
        return self._items[a:b]

    def around(self, lo: int, hi: int) -> tuple[list[int], list[_T]]:
        """Keys and items with ``lo <= key <= hi`` and one neighbour on each side."""
        a = max(bisect.bisect_left(self._keys, lo, lo=self._head) - 1, self._head)
        b = min(bisect.bisect_right(self._keys, hi, lo=a) + 1, len(self._keys))
        return self._keys[a:b], self._items[a:b]

    def last_before(self, key: int) -> _T | None:
        """The last item with a key < ``key``, or None."""
        i = bisect.bisect_left(self._keys, key, lo=self._head)
        return self._items[i - 1] if i > self._head else None

    def prune(self, cut: int, keep: int = 0) -> None:
        """Drop the items with key < ``cut`` except the last ``keep`` of them."""
        i = bisect.bisect_left(self._keys, cut, lo=self._head) - keep
        self._head = max(i, self._head)
        if self._head > 1024 and self._head * 2 > len(self._keys):
            del self._keys[: self._head]
            del self._items[: self._head]
            self._head = 0


class AttitudeBuffer(TimeBuffer[Array]):
    """Attitude samples (J2000 → body quaternions, as received) by stamp, ns."""

    def __init__(self, max_gap_s: float = 5.0) -> None:
        super().__init__()
        self.max_gap_s = float(max_gap_s)

    def history(self, lo_ns: int, hi_ns: int) -> AttitudeHistory:
        """The samples from ``lo_ns`` to ``hi_ns`` with one neighbour on each side: for any
        query in that span it interpolates exactly as the whole buffer would.

        Raises:
            InputError: on non-finite samples.
        """
        keys, qs = self.around(lo_ns, hi_ns)
        t = np.asarray(keys, dtype=np.int64) / NS_PER_S
        return AttitudeHistory.from_arrays(
            t, np.asarray(qs, dtype=np.float64).reshape(-1, 4), self.max_gap_s
        )


@dataclass(frozen=True)
class Increments:
    """ΔV per control interval: the sum of the rows whose interval ends at each stamp.

    Attributes:
        stamp_ns: (N,) interval ends, UTC POSIX ns, increasing.
        dv_icrf: (N, 3) m/s ICRF (ME rows misalignment-corrected).
    """

    stamp_ns: IntArray
    dv_icrf: Array

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

    @classmethod
    def of_rows(cls, stamp_ns: ArrayLike, dv_icrf: ArrayLike) -> Increments:
        """Sum rows (interval end ns, ΔV) per interval end."""
        keys, inv = np.unique(np.asarray(stamp_ns, dtype=np.int64), return_inverse=True)
        sums = np.zeros((keys.size, 3))
        np.add.at(sums, inv.ravel(), np.asarray(dv_icrf, dtype=np.float64).reshape(-1, 3))
        return cls(np.asarray(keys, dtype=np.int64), sums)

    @classmethod
    def empty(cls) -> Increments:
        """No increment."""
        return cls(np.zeros(0, dtype=np.int64), np.zeros((0, 3)))


def per_interval(table: IncrementTable) -> Increments:
    """The rows of a :class:`DvResult`'s increments summed per control interval (what
    ``/dv/increment`` carries)."""
    return Increments.of_rows(_ns(table.t_end), table.dv_icrf)


def _ns(t_s: Array) -> IntArray:
    return np.asarray(np.round(t_s * NS_PER_S).astype(np.int64))


class IncrementStream:
    """``/dv/increment`` live: the per-interval ΔV of one open event window, each interval
    computed once, as soon as its input is complete, with the values :func:`compute_events`
    gives the closed window.

    Feed it the window's records (stamps ≥ ``start_ns``) as they arrive and call
    :meth:`advance` with the horizon up to which the input is complete (the node: latest
    attitude − ``settle_s``). Every input of an interval is causal: eq. 1's share of a pulse
    held open across intervals needs its pieces so far and whether the next interval
    continues it (known once the input has passed the piece's end); eq. 2's k_bias comes
    from the quiescent samples before ignition and eq. 3's rotation from the attitude at
    ignition and across the offset turn, all known at the first engine-on sample. Each row
    is processed once (cost linear in the window's length); a row still open (a piece that
    may continue, a burn-phase sample before ignition is seen) holds back its interval and
    every later one. Assumes the input arrives in time order, as a replay sends it; input
    that does not is only in the closed window's :func:`compute_events`, which the caller
    compares with what was streamed.

    Args:
        config: propulsion configuration.
        start_ns: start of the window, UTC POSIX ns.
        event_id: the window's event id ("" for unnamed RCS activity: no main engine).
    """

    def __init__(self, config: PropulsionConfig, start_ns: int, event_id: str = "") -> None:
        self.config = config
        self.start_ns = int(start_ns)
        self.event_id = event_id
        self.horizon_ns = int(start_ns)
        self._index, self._dirs, self._coupled = thruster_lookup(config.rcs)
        self._pulses: list[ThrusterPulses] = []
        self._accel: list[AccelCounts] = []
        self._modes: list[AacsModeState] = []
        self._carry = PulseTable.from_arrays([], [], [])
        self._carry_base = np.zeros(0)
        self._carry_due = math.inf  # a carried piece may end its pulse once the horizon passes
        self._spans: list[tuple[Array, Array]] = []
        self._quiet: list[AccelCounts] = []
        self._held: list[AccelCounts] = []
        self._ignition_s: float | None = None
        self._k_bias = config.accelerometer.k_bias_default
        self._rotation = np.eye(3)
        self._out_keys: list[IntArray] = []
        self._out_dv: list[Array] = []
        #: pulse rows taken through eq. 1 (an open piece again at each advance): the work done
        self.rows_processed = 0

    def add_pulses(self, p: ThrusterPulses) -> None:
        """A pulse record of the window (one with a damaged interval is left to the batch,
        which rejects it)."""
        iv = p.interval
        if math.isnan(iv) or 0.0 < iv <= MAX_SAMPLE_INTERVAL_S:
            self._pulses.append(p)

    def add_accel(self, a: AccelCounts) -> None:
        """An accelerometer record of the window (one with a damaged interval: see above)."""
        if 0.0 < a.interval <= MAX_SAMPLE_INTERVAL_S:
            self._accel.append(a)

    def add_mode(self, m: AacsModeState) -> None:
        """A mode record of the window (its own event id)."""
        self._modes.append(m)

    def advance(self, horizon_ns: int, attitude: AttitudeBuffer) -> Increments:
        """Compute what the input up to ``horizon_ns`` settles; return the intervals that
        are complete and not returned before.

        Raises:
            InputError: on a non-finite attitude sample.
        """
        if horizon_ns <= self.horizon_ns:
            return _NO_INCREMENTS
        self.horizon_ns = int(horizon_ns)
        h = horizon_ns / NS_PER_S
        ready_p = [p for p in self._pulses if p.stamp_ns <= horizon_ns] if self._pulses else []
        if ready_p:
            self._pulses = [p for p in self._pulses if p.stamp_ns > horizon_ns]
        if ready_p or (h > self._carry_due and len(self._carry)):
            self._rcs(PulseTable.from_messages(ready_p), h, attitude)
        if self.event_id and self._accel:
            ready_a = [a for a in self._accel if a.stamp_ns <= horizon_ns]
            if ready_a:
                self._accel = [a for a in self._accel if a.stamp_ns > horizon_ns]
                self._main_engine(ready_a, attitude)
        return self._emit()

    # eq. 1 -----------------------------------------------------------------------------
    def _rcs(self, fresh: PulseTable, h: float, attitude: AttitudeBuffer) -> None:
        rcs = self.config.rcs
        c = self._carry
        p = PulseTable(
            np.concatenate((c.t, fresh.t)),
            np.concatenate((c.thruster_id, fresh.thruster_id)),
            np.concatenate((c.on_time, fresh.on_time)),
            np.concatenate((c.interval, fresh.interval)),
            np.concatenate((c.seq, fresh.seq)),
        )
        base = np.concatenate((self._carry_base, np.zeros(len(fresh))))
        self.rows_processed += len(p)
        k, valid, _ = validate_pulses(p, rcs, lookup=self._index)
        coupled = np.zeros(len(p), dtype=np.bool_)
        coupled[valid] = self._coupled[k[valid]]
        use = valid & ~coupled
        if self.event_id and self._ignition_s is None:
            fresh_use = use.copy()
            fresh_use[: len(c)] = False
            fresh_use &= p.on_time > 0.0
            self._spans.append((p.t[fresh_use], p.t[fresh_use] + p.on_time[fresh_use]))
        rows = np.flatnonzero(use)
        if rows.size == 0:
            self._carry, self._carry_base = PulseTable.from_arrays([], [], []), np.zeros(0)
            self._carry_due = math.inf
            return
        srt = rows[np.lexsort((p.t[rows], p.thruster_id[rows]))]
        t, w = p.t[srt], p.on_time[srt]
        new, last = chains(p.thruster_id[srt], t, w, rcs)
        e = chain_offsets(w, new, base[srt][new])
        # a pulse's last piece so far is open while its continuation may still arrive
        open_ = last & (t + w + rcs.contiguity_tolerance_s >= h)
        keep = srt[open_]
        self._carry = p.take(keep)
        self._carry_base = (e - w)[open_]
        self._carry_due = (
            float(np.min(t[open_] + w[open_])) + rcs.contiguity_tolerance_s
            if np.any(open_)
            else math.inf
        )
        done = ~open_
        if not np.any(done):
            return
        rows_d = srt[done]
        width = chain_widths(w[done], e[done], last[done], rcs)
        scale = rcs.thrust_n / self.config.mass_kg
        dv_body = (width * scale)[:, None] * self._dirs[k[rows_d]]
        tq = p.t[rows_d] + 0.5 * p.on_time[rows_d]
        hist = attitude.history(
            math.floor(float(np.min(tq)) * NS_PER_S), math.ceil(float(np.max(tq)) * NS_PER_S)
        )
        q, ok = hist.at(tq)
        if not np.any(ok):
            return
        iv = p.interval[rows_d]
        t_end = p.t[rows_d] + np.where(np.isfinite(iv), iv, p.on_time[rows_d])
        self._out_keys.append(_ns(t_end[ok]))
        self._out_dv.append(frames.rotate_to_j2000(q[ok], dv_body[ok]))

    # eq. 2 and 3 -------------------------------------------------------------------------
    def _main_engine(self, ready: list[AccelCounts], attitude: AttitudeBuffer) -> None:
        segs = [
            sg
            for sg in segment(self._modes, start_ns=self.start_ns, end_ns=self.horizon_ns + 1)
            if sg.named
        ]
        sg = segs[0] if segs else None
        me = sg is not None and sg.kind == EventKind.MAIN_ENGINE_MANEUVER
        burn_like = np.array(
            [r.phase == Phase.BURN or r.control == ControlMode.MAIN_ENGINE for r in sg.runs]
            if sg is not None
            else [],
            dtype=np.bool_,
        )
        starts = np.array([r.start_ns for r in sg.runs] if sg else [], dtype=np.int64)

        def in_burn(a: AccelTable) -> BoolArray:
            if not me or a.t_end.size == 0:
                return np.zeros(len(a), dtype=np.bool_)
            fi = flat_index(a.t_end - 0.5 * a.interval, starts)
            return np.asarray((fi >= 0) & burn_like[np.clip(fi, 0, None)])

        if self._ignition_s is not None:
            table = AccelTable.from_messages(ready)
            rows = np.flatnonzero(in_burn(table) & (table.t_end > self._ignition_s + 1e-6))
            self._burn_rows(table, rows, attitude)
            return
        table = AccelTable.from_messages(ready)
        burn = in_burn(table)
        self._quiet += [a for a, on in zip(ready, table.engine_on, strict=True) if not on]
        self._held += [a for a, b in zip(ready, burn, strict=True) if b]
        fired = burn & table.engine_on
        if not np.any(fired) or sg is None:
            return
        t_ign = float(np.min(table.t_end[fired] - table.interval[fired]))
        self._ignition_s = t_ign
        quiet = AccelTable.from_messages(
            [a for a in self._quiet if a.stamp_ns / NS_PER_S <= t_ign + 1e-6]
        )
        if len(quiet) and self._spans:
            p0 = np.concatenate([s0 for s0, _ in self._spans])
            p1 = np.concatenate([s1 for _, s1 in self._spans])
            ov = overlaps(quiet.t_end - quiet.interval, quiet.t_end, p0, p1)
            quiet = quiet.take(~ov)
        self._k_bias = estimate_k_bias(quiet.dn, quiet.interval, self.config.accelerometer).k_bias
        ignition_ns = round(t_ign * NS_PER_S)
        offset = [r for r in sg.runs if r.phase == Phase.OFFSET_TURN]
        lo = offset[0].start_ns if offset else ignition_ns
        hist = attitude.history(
            min(lo, ignition_ns), max(ignition_ns, offset[0].end_ns if offset else 0)
        )
        self._rotation = event_misalignment(
            sg, np.zeros(3), ignition_ns, hist, self.config
        ).rotation_icrf
        held = AccelTable.from_messages(self._held)
        self._quiet, self._held, self._spans = [], [], []
        self._burn_rows(held, np.flatnonzero(held.t_end > t_ign + 1e-6), attitude)

    def _burn_rows(self, table: AccelTable, rows: IntArray, attitude: AttitudeBuffer) -> None:
        if rows.size == 0:
            return
        t1 = table.t_end[rows]
        t0 = t1 - table.interval[rows]
        hist = attitude.history(
            math.floor(float(np.min(t0)) * NS_PER_S), math.ceil(float(np.max(t1)) * NS_PER_S)
        )
        dv_i, _, ok, _ = me_increment_dv(table, rows, self._k_bias, self.config, hist)
        if np.any(ok):
            self._out_keys.append(_ns(t1[ok]))
            self._out_dv.append((dv_i @ self._rotation.T)[ok])

    def _emit(self) -> Increments:
        if not self._out_keys:
            return _NO_INCREMENTS
        frontier = self.horizon_ns
        if len(self._carry):
            iv = self._carry.interval
            ends = self._carry.t + np.where(np.isfinite(iv), iv, self._carry.on_time)
            frontier = min(frontier, int(np.min(_ns(ends))) - 1)
        if self._held:
            frontier = min(frontier, min(a.stamp_ns for a in self._held) - 1)
        keys = np.concatenate(self._out_keys) if len(self._out_keys) > 1 else self._out_keys[0]
        if int(np.min(keys)) > frontier:
            self._out_keys = [keys]
            self._out_dv = [np.concatenate(self._out_dv).reshape(-1, 3)]
            return _NO_INCREMENTS
        dv = np.concatenate(self._out_dv).reshape(-1, 3)
        now = keys <= frontier
        if np.all(now):
            self._out_keys, self._out_dv = [], []
        else:
            self._out_keys, self._out_dv = [keys[~now]], [dv[~now]]
        return Increments.of_rows(keys[now], dv[now])


_NO_INCREMENTS = Increments.empty()
