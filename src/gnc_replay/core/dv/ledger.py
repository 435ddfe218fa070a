"""The bookkeeping of one :func:`gnc_replay.core.dv.events.compute_events` call: rejected
samples, counters, and the flags of each segment's event."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import numpy as np

from gnc_replay.core.dv.inputs import Rejection
from gnc_replay.core.dv.segments import PhaseIndex, Segment


class RejectionLedger:
    """Rejections, counters and event flags, per segment of a segmentation.

    Args:
        segments: the segments events are built from (a rejection names its event id).
        index: their flattened phase runs (to place a rejection by its time).

    Attributes:
        counts: counters (accepted/rejected per kind, coupled pulses, quiescent samples…),
            in the order they were first counted.
        rejections: every rejected sample, in the order rejected, with its event id.
    """

    def __init__(self, segments: Sequence[Segment], index: PhaseIndex) -> None:
        self.counts: Counter[str] = Counter()
        self.rejections: list[Rejection] = []
        self._segments = segments
        self._index = index
        self._by_segment: dict[int, Counter[str]] = {}
        self._first: dict[tuple[int, str], str] = {}
        self._flags: dict[int, list[str]] = {}

    def flag(self, si: int, reason: str) -> None:
        """Flag segment ``si``'s event (once per reason; ``si`` < 0: no segment)."""
        if si >= 0 and reason not in self._flags.setdefault(si, []):
            self._flags[si].append(reason)

    def reject(self, r: Rejection, si: int) -> None:
        """Record a rejected sample of segment ``si`` (< 0: outside every segment)."""
        event_id = self._segments[si].event_id if si >= 0 else ""
        self.rejections.append(Rejection(r.kind, r.where, r.time_s, r.message, event_id))
        self.counts[r.kind.value] += 1
        if si >= 0:
            self._by_segment.setdefault(si, Counter())[r.kind.value] += 1
            self._first.setdefault((si, r.kind.value), f"{r.where}: {r.message}")

    def reject_at_times(self, rs: Sequence[Rejection]) -> None:
        """Record rejected samples in the segment of their time (none when not finite)."""
        times = np.array([r.time_s for r in rs], dtype=np.float64)
        known = np.isfinite(times)
        r_flat = np.full(times.shape, -1, dtype=np.int64)
        r_flat[known] = self._index.at(times[known])
        for r, fi in zip(rs, r_flat, strict=True):
            self.reject(r, int(self._index.segment[fi]))

    def flag_rejections(self, si: int) -> None:
        """Flag segment ``si`` with one line per kind of sample rejected in it."""
        first = self._first
        for kind_code, n in sorted(self._by_segment.get(si, Counter()).items()):
            self.flag(si, f"{n} sample(s) rejected, {kind_code} (first: {first[(si, kind_code)]})")

    def flags(self, si: int) -> tuple[str, ...]:
        """The flags of segment ``si``, in the order raised."""
        return tuple(self._flags.get(si, ()))

    def n_rejected(self, si: int) -> int:
        """Samples rejected inside segment ``si``."""
        return sum(self._by_segment.get(si, Counter()).values())
