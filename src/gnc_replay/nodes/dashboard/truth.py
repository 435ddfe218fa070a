"""The truth attitude history the dashboard compares estimates with."""

from __future__ import annotations

import numpy as np

from gnc_replay.core import frames


class TruthHistory:
    """Truth attitude history (J2000→body), chunked, bounded, reset on a backward seek."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.chunks: list[tuple[np.ndarray, np.ndarray]] = []
        self.count = 0
        self.last_ns: int | None = None
        #: (chunks, recent) → their concatenation, for the current chunks only
        self._joined: dict[int | None, tuple[np.ndarray, np.ndarray]] = {}

    def extend(self, items: list[tuple[int, tuple[float, float, float, float]]]) -> None:
        if not items:
            return
        items.sort(key=lambda it: it[0])
        self._joined.clear()
        if self.last_ns is not None and items[0][0] < self.last_ns:
            self.chunks.clear()  # a seek back: the old history would break the search
            self.count = 0
        t = np.fromiter((it[0] for it in items), dtype=np.int64, count=len(items))
        q = np.array([it[1] for it in items], dtype=np.float64)
        self.chunks.append((t, q))
        self.count += len(items)
        self.last_ns = int(t[-1])
        while self.count > self.limit and len(self.chunks) > 1:
            self.count -= self.chunks.pop(0)[0].shape[0]

    def load(self, t: np.ndarray, q: np.ndarray) -> None:
        """Replace the history with a whole bag's truth (sorted stamps), thinned to the limit."""
        self._joined.clear()
        step = max(1, -(-t.shape[0] // self.limit))
        self.chunks = [(t[::step], q[::step])]
        self.count = self.chunks[0][0].shape[0]
        self.last_ns = int(t[-1]) if t.shape[0] else None

    def at(
        self, stamps_ns: np.ndarray, tolerance_ns: int, recent_chunks: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Truth at ``stamps_ns`` by slerp between bracketing samples.

        Returns:
            (ok mask (N,), q (N, 4)); rows without truth within ``tolerance_ns`` are not ok.
        """
        n = stamps_ns.shape[0]
        chunks = self.chunks if recent_chunks is None else self.chunks[-recent_chunks:]
        if not chunks or n == 0:
            return np.zeros(n, dtype=bool), np.tile(frames.identity(), (n, 1))
        joined = self._joined.get(recent_chunks)
        if joined is None:
            joined = (
                np.concatenate([c[0] for c in chunks]),
                np.concatenate([c[1] for c in chunks]),
            )
            self._joined[recent_chunks] = joined
        tt, tq = joined
        hi = np.clip(np.searchsorted(tt, stamps_ns, side="left"), 0, tt.shape[0] - 1)
        lo = np.clip(hi - 1, 0, None)
        exact = tt[hi] == stamps_ns
        lo = np.where(exact, hi, lo)
        gap = tt[hi] - tt[lo]
        inside = (tt[lo] <= stamps_ns) & (stamps_ns <= tt[hi])
        near = np.minimum(np.abs(stamps_ns - tt[lo]), np.abs(tt[hi] - stamps_ns)) <= tolerance_ns
        ok = (exact | (inside & (gap <= 2 * tolerance_ns))) | (near & (gap == 0))
        frac = np.where(gap > 0, (stamps_ns - tt[lo]) / np.where(gap > 0, gap, 1), 0.0)
        q = frames.slerp(tq[lo], tq[hi], np.clip(frac, 0.0, 1.0))
        return ok, q
