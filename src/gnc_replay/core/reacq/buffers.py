"""Growable numpy buffers of samples in stamp order (the pipeline's held inputs)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

IntArray = NDArray[np.int64]


class Series:
    """Samples in stamp order, held in growable numpy buffers (no object per sample).

    Stamps are int64 (UTC POSIX ns, strictly rising); each column has a fixed width (0: a
    scalar per sample) and dtype. Rows are only ever appended after the last one or dropped
    from the front, and a full buffer is replaced by a new one, so the arrays :attr:`t` and
    :meth:`col` return never change under their holder.
    """

    def __init__(self, *columns: tuple[int, type]) -> None:
        self._widths = tuple(w for w, _ in columns)
        self._t: IntArray = np.empty(0, dtype=np.int64)
        self._cols: list[NDArray[Any]] = [np.empty((0, w) if w else 0, dtype=d) for w, d in columns]
        self._lo = self._n = 0
        self._last = 0  # the last stamp appended (held iff _n > _lo), a Python int

    def __len__(self) -> int:
        return self._n - self._lo

    @property
    def t(self) -> IntArray:
        """Stamps held, ns."""
        return self._t[self._lo : self._n]

    def col(self, k: int) -> NDArray[Any]:
        """Column ``k`` of the samples held."""
        return self._cols[k][self._lo : self._n]

    @property
    def first_ns(self) -> int | None:
        return int(self._t[self._lo]) if self._n > self._lo else None

    @property
    def last_ns(self) -> int | None:
        return self._last if self._n > self._lo else None

    def last(self, k: int) -> Any:
        """Column ``k`` of the last sample held (None when empty)."""
        return self._cols[k][self._n - 1] if self._n > self._lo else None

    def search(self, stamp_ns: int, side: str = "left") -> int:
        """Index among the samples held where ``stamp_ns`` would go (as :mod:`bisect`)."""
        return int(self._t[self._lo : self._n].searchsorted(stamp_ns, side=side))  # type: ignore[call-overload]

    def extend(self, t: IntArray, *values: ArrayLike) -> None:
        """Append rows (stamps after :attr:`last_ns`, in rising order)."""
        rows = int(t.shape[0])
        if self._n + rows > self._t.shape[0]:
            self._grow(rows)
        end = self._n + rows
        self._t[self._n : end] = t
        for buf, v in zip(self._cols, values, strict=True):
            buf[self._n : end] = v
        self._n = end
        if rows:
            self._last = int(self._t[end - 1])

    def append(self, stamp_ns: int, *values: ArrayLike) -> None:
        """Append one row."""
        n = self._n
        if n == self._t.shape[0]:
            self._grow(1)
            n = self._n
        self._t[n] = stamp_ns
        for buf, v in zip(self._cols, values, strict=True):
            buf[n] = v
        self._n = n + 1
        self._last = int(stamp_ns)

    def drop_before(self, stamp_ns: int) -> None:
        """Forget the samples stamped before ``stamp_ns``."""
        self._lo += self.search(stamp_ns)

    def replace(self, t: IntArray, *values: NDArray[Any]) -> None:
        """Hold exactly these samples (a restored checkpoint).

        Raises:
            ValueError: when a column does not fit the stamps.
        """
        n = int(t.shape[0])
        self._t = np.array(t, dtype=np.int64).reshape(n)
        self._cols = [
            np.array(v, dtype=buf.dtype).reshape((n, w) if w else n)
            for buf, v, w in zip(self._cols, values, self._widths, strict=True)
        ]
        self._lo, self._n = 0, n
        self._last = int(self._t[n - 1]) if n else 0

    def _grow(self, rows: int) -> None:
        held = self._n - self._lo
        cap = max(64, 2 * (held + rows))
        t = np.empty(cap, dtype=np.int64)
        t[:held] = self.t
        cols = []
        for buf, w in zip(self._cols, self._widths, strict=True):
            new = np.empty((cap, w) if w else cap, dtype=buf.dtype)
            new[:held] = buf[self._lo : self._n]
            cols.append(new)
        self._t, self._cols, self._lo, self._n = t, cols, 0, held
