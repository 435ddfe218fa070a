"""The ΔV event windows of a replay: the ``delta_v`` node's whole logic, message-free.

An event window ends when the AACS mode moves to another event id; unnamed activity is one
"other RCS" window per arc between named events, cut every ``other_rcs_max_span_s``. The
open window's intervals are streamed (:class:`~gnc_replay.core.dv.stream.IncrementStream`)
up to the latest attitude − ``settle_s``; once the attitude has reached ``settle_s`` past a
window's end (or at :meth:`DvPipeline.flush`), the window is computed by
:func:`~gnc_replay.core.dv.events.compute_events`, its intervals not streamed yet are
emitted, and an interval streamed with another value (input that arrived out of time
order) gets one more increment at its stamp with the difference, so the increments always
sum to the events' telemetry ΔV. Times: integer UTC POSIX ns.
"""

from __future__ import annotations

from collections import OrderedDict, deque
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from gnc_replay.core.dv.config import Array, PropulsionConfig
from gnc_replay.core.dv.events import compute_events
from gnc_replay.core.dv.inputs import AccelTable, PulseTable
from gnc_replay.core.dv.results import DvEvent
from gnc_replay.core.dv.stream import (
    AttitudeBuffer,
    Increments,
    IncrementStream,
    TimeBuffer,
    per_interval,
)
from gnc_replay.core.telemetry import NS_PER_S, AacsModeState, AccelCounts, ThrusterPulses
from gnc_replay.errors import GncReplayError

#: Flag of an event whose window the end of the data closed (the bag's end, or a player
#: that stopped): its ΔV is what was replayed of it, not necessarily the whole event.
PARTIAL_EVENT = "partial: the data ended inside this event"
#: Flag of an event some of whose input arrived after a newer window had been closed or
#: the event had been computed: that input is left out (an event's ΔV never changes once
#: computed), so the event holds only what had arrived in time.
LATE_INPUT = "late input: records stamped inside this event arrived after it was closed; left out"


@dataclass(frozen=True)
class WindowSettings:
    """How the windows are cut and kept.

    Attributes:
        attitude_max_gap_s: attitude samples farther apart do not bracket a sample, s.
        settle_s: the attitude must reach this far past a window's end before it is
            computed (and past an interval before it is streamed), s.
        history_s: buffer retention before the oldest pending window, s.
        other_rcs_max_span_s: longest "other RCS" window, s.
    """

    attitude_max_gap_s: float
    settle_s: float
    history_s: float
    other_rcs_max_span_s: float


class Level(Enum):
    """Severity of a :class:`Note`."""

    INFO = "info"
    WARNING = "warning"
    ERROR = "error"


@dataclass(frozen=True)
class Note:
    """A line for the log."""

    level: Level
    text: str


@dataclass
class PipelineOutput:
    """What one input produced, in order.

    Attributes:
        increments: ``/dv/increment`` values (interval end ns, ΔV m/s ICRF): streamed,
            late, and revisions (differences) of streamed ones.
        events: events of the windows computed.
        notes: log lines.
        reflagged: events computed before that are flagged now (:data:`LATE_INPUT`); the
            products must be written again.
    """

    increments: list[tuple[int, Array]] = field(default_factory=list)
    events: list[DvEvent] = field(default_factory=list)
    notes: list[Note] = field(default_factory=list)
    reflagged: list[DvEvent] = field(default_factory=list)


class DvPipeline:
    """The event windows of a replay, from records as they arrive.

    Feed it pulses, accelerometer counts, mode records and attitude samples (each in the
    order it arrives; the streams may interleave in any order); each call returns what it
    produced. :meth:`flush` closes the open window at the end of the data.

    Args:
        config: propulsion configuration.
        settings: window settings.

    Attributes:
        events: every event computed so far.
        counts: counters (those of :func:`compute_events` summed, and the stream's).
        rejections: input rejected or products lost, by kind.
        last_problem: the last rejection or failure described ("" none).
    """

    def __init__(self, config: PropulsionConfig, settings: WindowSettings) -> None:
        self.config = config
        self.settings = settings
        self.settle_ns = round(settings.settle_s * NS_PER_S)
        self.history_ns = round(settings.history_s * NS_PER_S)
        self._span_ns = round(settings.other_rcs_max_span_s * NS_PER_S)
        self._margin_ns = round((config.rcs.max_on_time_s + 1.0) * NS_PER_S)
        self._modes: TimeBuffer[AacsModeState] = TimeBuffer()
        self._pulses: TimeBuffer[ThrusterPulses] = TimeBuffer()
        self._accel: TimeBuffer[AccelCounts] = TimeBuffer()  # key: mid-interval
        self._att = AttitudeBuffer(settings.attitude_max_gap_s)
        self._latest_att: int | None = None
        self._pruned_cut: int | None = None
        self._open_start: int | None = None
        self._open_id = ""
        self._last_end = -(2**63)  # end of the last window closed
        self._stream: IncrementStream | None = None
        self._pending: deque[tuple[int, int, str]] = deque()
        #: streamed increments not yet compared with their window's compute_events
        self._streamed: OrderedDict[int, Array] = OrderedDict()
        self._cut_by_end: int | None = None
        self._computed_end = -(2**63)  # end of the last window computed
        self._late_ns: list[int] = []  # stamps of late records inside closed windows
        self._reflagged: list[DvEvent] = []
        self.events: list[DvEvent] = []
        self.counts: dict[str, int] = {}
        self.rejections: dict[str, int] = {}
        self.last_problem = ""

    # ------------------------------------------------------------------ state
    @property
    def pending(self) -> int:
        """Windows closed and waiting for the attitude to settle."""
        return len(self._pending)

    def buffered(self) -> int:
        """Records held in the buffers (pulses, accelerometer, modes, attitude)."""
        return len(self._pulses) + len(self._accel) + len(self._modes) + len(self._att)

    def count(self, key: str, n: int = 1, rejected: bool = False) -> None:
        """Add ``n`` to counter ``key`` (and to the rejections when ``rejected``)."""
        self.counts[key] = self.counts.get(key, 0) + n
        if rejected:
            self.rejections[key] = self.rejections.get(key, 0) + n

    def reject(self, key: str, problem: str) -> None:
        """One input or product lost outside the computation (``key``: its kind)."""
        self.count(key, rejected=True)
        self.last_problem = problem

    # ------------------------------------------------------------------ inputs
    def add_pulses(self, p: ThrusterPulses) -> None:
        """A pulse record (one stamped inside a window already computed is left out)."""
        if p.stamp_ns < self._computed_end:
            self._late("late_pulses", p.stamp_ns, f"pulses seq {p.seq}")
            return
        self._tick(p.stamp_ns, p.stamp_ns)
        self._pulses.add(p.stamp_ns, p)
        if self._stream is not None and p.stamp_ns >= self._stream.start_ns:
            self._stream.add_pulses(p)

    def add_accel(self, a: AccelCounts) -> None:
        """An accelerometer record (its window: its mid-interval, as compute_events puts it)."""
        key = round((a.stamp_ns / NS_PER_S - 0.5 * a.interval) * NS_PER_S)
        if key < self._computed_end:
            self._late("late_accel", key, f"accelerometer seq {a.seq}")
            return
        self._tick(a.stamp_ns, key - round(0.5 * a.interval * NS_PER_S))
        self._accel.add(key, a)
        if self._stream is not None and key >= self._stream.start_ns:
            self._stream.add_accel(a)

    def add_mode(self, m: AacsModeState) -> PipelineOutput:
        """A mode record: another event id closes the open window (a record stamped before
        the end of a window already closed is left out: windows never reopen)."""
        if m.stamp_ns < self._last_end:
            self._late("late_mode", m.stamp_ns, f"mode seq {m.seq} ({m.event_id or 'no event'})")
            out = PipelineOutput()
            self._process(out, final=False)
            return out
        self._tick(m.stamp_ns, m.stamp_ns)
        self._modes.add(m.stamp_ns, m)
        if self._open_start is None or m.event_id != self._open_id:
            self._close(m.stamp_ns)
            self._open(m.stamp_ns, m.event_id, m)
        elif self._stream is not None:
            if m.stamp_ns < self._open_start and m.stamp_ns >= self._last_end:
                # the first record of this window, overtaken by data of another topic
                self._open_start = self._stream.start_ns = m.stamp_ns
            self._stream.add_mode(m)
        out = PipelineOutput()
        self._process(out, final=False)
        return out

    def add_attitude(self, stamp_ns: int, q: Array) -> PipelineOutput:
        """An attitude sample (J2000 → body): streams and computes what it settles."""
        self._att.add(stamp_ns, q)
        if self._latest_att is None or stamp_ns > self._latest_att:
            self._latest_att = stamp_ns
        self._tick(stamp_ns)
        out = PipelineOutput()
        self._advance(out)
        self._process(out, final=False)
        return out

    def flush(self) -> PipelineOutput:
        """Close the open window at the end of the data and compute everything pending (the
        events of a window the data ended inside are flagged :data:`PARTIAL_EVENT`)."""
        if self._open_start is not None:
            ends = [m.stamp_ns + 1 for m in (self._modes.last,) if m is not None]
            ends += [a.stamp_ns + 1 for a in (self._accel.last,) if a is not None]
            ends += [
                p.stamp_ns + round(p.interval * NS_PER_S) + 1
                for p in (self._pulses.last,)
                if p is not None
            ]
            end = max(ends, default=self._open_start)
            if end > self._open_start:
                self._close(end)
                self._cut_by_end = end
                self._open(end, self._open_id)
        out = PipelineOutput()
        self._process(out, final=True)
        return out

    def _late(self, kind: str, stamp_ns: int, what: str) -> None:
        """A record that arrived after the window holding it was closed: left out, counted,
        and the event it belongs to flagged (now, or when its window is computed)."""
        self.reject(
            kind,
            f"{what} stamped {stamp_ns} ns arrived after the window holding it was closed; "
            "left out (its event is flagged)",
        )
        self.flag_late(stamp_ns)

    def flag_late(self, stamp_ns: int) -> None:
        """Flag the event whose window holds ``stamp_ns`` (now, or when it is computed):
        input stamped there was left out (e.g. dropped by the node's reorder window)."""
        if stamp_ns >= self._computed_end:
            self._late_ns.append(stamp_ns)
            return
        for k, e in enumerate(self.events):
            if e.start_ns <= stamp_ns < e.end_ns and LATE_INPUT not in e.flag_reasons:
                self.events[k] = replace(e, flag_reasons=(*e.flag_reasons, LATE_INPUT))
                self._reflagged.append(self.events[k])

    # ------------------------------------------------------------------ windows
    def _open(self, start_ns: int, event_id: str, record: AacsModeState | None = None) -> None:
        self._open_start, self._open_id = start_ns, event_id
        self._stream = IncrementStream(self.config, start_ns, event_id)
        if record is not None:
            self._stream.add_mode(record)

    def _close(self, end_ns: int) -> None:
        """End the open window (a window of no length, e.g. before a late mode, is dropped:
        its data are in the buffers for the window that covers them)."""
        if self._open_start is not None and end_ns > self._open_start:
            self._pending.append((self._open_start, end_ns, self._open_id))
            self._last_end = end_ns

    def _tick(self, stamp_ns: int, data_start_ns: int | None = None) -> None:
        """Time reached ``stamp_ns``: the first data open an unnamed window; an unnamed
        window is cut at its maximum span (as :func:`~gnc_replay.core.dv.segments.segment`
        cuts)."""
        if self._open_start is None:
            if data_start_ns is None:
                return
            self._open(data_start_ns if data_start_ns < stamp_ns else stamp_ns, "")
        while not self._open_id and self._open_start is not None:
            cut = self._open_start + self._span_ns
            if stamp_ns < cut:
                break
            self._close(cut)
            self._open(cut, "")

    def _advance(self, out: PipelineOutput) -> None:
        """Stream the open window's intervals up to the latest attitude − settle_s."""
        if self._stream is None or self._latest_att is None:
            return
        horizon = self._latest_att - self.settle_ns
        if horizon <= self._stream.horizon_ns:
            return
        try:
            inc = self._stream.advance(horizon, self._att)
        except GncReplayError as exc:
            self.reject("stream_failed", f"live increments: {exc}")
            return
        if not inc.stamp_ns.shape[0]:
            return  # the usual sample: nothing settled yet
        for k, dv_i in zip(inc.stamp_ns.tolist(), inc.dv_icrf, strict=True):
            out.increments.append((k, dv_i))
            self._streamed[k] = dv_i
        if len(inc):
            self.count("increments_streamed", len(inc))

    def _process(self, out: PipelineOutput, final: bool) -> None:
        latest_att = self._latest_att
        while self._pending:
            start, end, event_id = self._pending[0]
            if not final and (latest_att is None or latest_att < end + self.settle_ns):
                break
            self._pending.popleft()
            self._compute(out, start, end, event_id)
            self._computed_end = max(self._computed_end, end)
        if self._reflagged:
            out.reflagged, self._reflagged = self._reflagged, []
        for e in out.reflagged:
            out.notes.append(Note(Level.WARNING, f"delta_v: {e.event_id} FLAGGED: {LATE_INPUT}"))
        self._prune()

    def _window_modes(self, start_ns: int, end_ns: int, event_id: str) -> list[AacsModeState]:
        modes = self._modes.window(start_ns, end_ns)
        if not event_id and (not modes or modes[0].stamp_ns > start_ns):
            prev = self._modes.last_before(start_ns)  # an arc cut at its span: its state
            if prev is not None and not prev.event_id:
                modes = [replace(prev, stamp_ns=start_ns), *modes]
        return modes

    def _compute(self, out: PipelineOutput, start_ns: int, end_ns: int, event_id: str) -> None:
        modes = self._window_modes(start_ns, end_ns, event_id)
        pulses = PulseTable.from_messages(self._pulses.window(start_ns, end_ns))
        accel = AccelTable.from_messages(self._accel.window(start_ns, end_ns))
        if not len(pulses) and not len(accel) and not any(m.event_id for m in modes):
            self._reconcile(out, Increments.empty(), end_ns)
            return
        try:
            att = self._att.history(start_ns - self._margin_ns, end_ns + self._margin_ns)
            res = compute_events(
                modes,
                pulses,
                accel,
                att,
                self.config,
                start_ns=start_ns,
                end_ns=end_ns,
                other_rcs_max_span_s=self.settings.other_rcs_max_span_s,
            )
        except GncReplayError as exc:
            self.reject("compute_failed", f"event {start_ns}-{end_ns}: {exc}")
            out.notes.append(Note(Level.ERROR, f"delta_v: {self.last_problem}"))
            return
        for key, n in res.counts.items():
            self.count(key, n)
        for r in res.rejections:
            self.rejections[r.kind.value] = self.rejections.get(r.kind.value, 0) + 1
        for r in res.rejections[:5]:
            out.notes.append(Note(Level.WARNING, f"delta_v: rejected {r.where}: {r.message}"))
        if res.rejections:
            r = res.rejections[-1]
            self.last_problem = f"{r.kind.value} {r.where}: {r.message}"
        self._reconcile(out, per_interval(res.increments), end_ns)
        events = list(res.events)
        if end_ns == self._cut_by_end:  # the replay ended (or the player died) inside it
            events = [replace(e, flag_reasons=(*e.flag_reasons, PARTIAL_EVENT)) for e in events]
        if any(start_ns <= t < end_ns for t in self._late_ns):
            events = [replace(e, flag_reasons=(*e.flag_reasons, LATE_INPUT)) for e in events]
        self._late_ns = [t for t in self._late_ns if t >= end_ns]
        for e in self._repeated(events):
            events.remove(e)
            self.reject(
                "duplicate_event",
                f"event {e.event_id} computed again (window {start_ns}-{end_ns} ns): the one "
                "already exported is kept",
            )
            out.notes.append(Note(Level.WARNING, f"delta_v: {self.last_problem}"))
        for e in events:
            self.events.append(e)
            out.events.append(e)
            out.notes.append(
                Note(
                    Level.INFO,
                    f"delta_v: {e.event_id} {e.kind.name.lower()} {e.magnitude * 1e3:.3f} mm/s "
                    f"RA {e.ra_dec_deg[0]:.3f} Dec {e.ra_dec_deg[1]:.3f} ({e.source})"
                    + (f" FLAGGED: {e.flag_reason}" if e.flagged else ""),
                )
            )

    def _repeated(self, events: list[DvEvent]) -> list[DvEvent]:
        """The named events among ``events`` whose id an event computed before has."""
        done = {e.event_id for e in self.events if e.event_id}
        return [e for e in events if e.event_id and e.event_id in done]

    def _reconcile(self, out: PipelineOutput, batch: Increments, end_ns: int) -> None:
        """Emit the window's intervals that were not streamed, and the difference where a
        streamed one differs from the window's compute_events (or has no counterpart)."""
        revised = 0
        late = 0
        for k, b in zip(batch.stamp_ns.tolist(), batch.dv_icrf, strict=True):
            s = self._streamed.pop(k, None)
            if s is None:
                out.increments.append((k, b))
                late += 1
            elif float(np.linalg.norm(b - s)) > 1e-9 * float(np.linalg.norm(b)) + 1e-15:
                out.increments.append((k, b - s))
                revised += 1
        while self._streamed:
            k = next(iter(self._streamed))
            if k > end_ns:
                break
            out.increments.append((k, -self._streamed.pop(k)))
            revised += 1
        if late:
            self.count("increments_at_event", late)
        if revised:
            self.count("increments_revised", revised)
            self.last_problem = (
                f"{revised} streamed increment(s) revised at the event ending {end_ns} "
                "(input out of time order)"
            )
            out.notes.append(Note(Level.WARNING, f"delta_v: {self.last_problem}"))

    def _prune(self) -> None:
        oldest = self._pending[0][0] if self._pending else self._open_start
        if oldest is None:
            return
        cut = oldest - self.history_ns
        # the cut moves only when a window opens or is computed: prune then
        if cut == self._pruned_cut:
            return
        self._pruned_cut = cut
        self._modes.prune(cut, keep=1)
        self._pulses.prune(cut)
        self._accel.prune(cut)
        self._att.prune(cut, keep=1)
