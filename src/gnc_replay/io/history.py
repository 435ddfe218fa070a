"""The continuous attitude history of a whole bag as one CK (issue 22 item 8).

``history.bc`` covers the bag: outside the corrected suspends, the ground EKF's attitude
(``/attitude/estimate``) where the graph ran one, else the onboard one
(``/aacs/attitude``); inside each suspend its corrected history. Every piece is its own
CK segment, labelled by its segment id:

=============================  ==========================================================
``EKF STAR-AIDED``             the EKF's estimate while it had star fixes
``EKF GYRO-ONLY``              the EKF gyro-only where no correction exists (rare: a
                               suspend the reacquisition node did not correct)
``ONBOARD AACS``               the telemetered onboard attitude (no EKF in the run)
``CORRECTED <id>``             the back-corrected suspend (``PRIOR ONLY`` / ``PARTIAL``
                               appended where that holds)
=============================  ==========================================================

``history.csv`` holds every sample of the CK in the suspend CSV layout (1σ from the EKF's
covariance, the corrected history's band; empty for the onboard attitude, which has
none) and ``history.json`` lists the segments.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnc_replay.io import ck, spice_set
from gnc_replay.io.products import write_json
from gnc_replay.io.spice_set import DataClock, SourceBag

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

EKF = "EKF"
ONBOARD = "ONBOARD AACS"


_UNKNOWN = (np.nan, np.nan, np.nan)


@dataclass
class AttitudeLog:
    """A growing record of one attitude stream: stamp, q, 1σ and star-aided flag.

    Samples are kept as given (one per message of a whole bag) and made arrays once, in
    :meth:`arrays`; a sample recorded with its variances (:meth:`add_variances`) gets its
    1σ there too.
    """

    stamps: list[int] = field(default_factory=list)
    quats: list[Any] = field(default_factory=list)
    #: per sample: (3,) 1σ rad body, or the variances of :meth:`add_variances`
    sigmas: list[Any] = field(default_factory=list)
    aided: list[bool] = field(default_factory=list)
    #: indices of the samples whose :attr:`sigmas` entry holds variances
    variance_rows: list[int] = field(default_factory=list)

    def add(self, stamp_ns: int, q: Any, sigma: Any = None, aided: bool = True) -> None:
        """Record one sample (``q``: (4,); ``sigma``: (3,) rad body, None when unknown)."""
        self.stamps.append(int(stamp_ns))
        self.quats.append(q)
        self.sigmas.append(_UNKNOWN if sigma is None else sigma)
        self.aided.append(bool(aided))

    def add_variances(self, stamp_ns: int, q: Any, variances: Any, aided: bool = True) -> None:
        """Record one sample whose 1σ is √max(variance, 0) (``variances``: (3,) rad², body)."""
        self.variance_rows.append(len(self.stamps))
        self.add(stamp_ns, q, variances, aided)

    def __len__(self) -> int:
        return len(self.stamps)

    def arrays(self) -> tuple[IntArray, Array, Array, NDArray[np.bool_]]:
        """The samples in stamp order, one per stamp (the first recorded wins)."""
        t = np.asarray(self.stamps, dtype=np.int64)
        order = np.argsort(t, kind="stable")
        keep = order[np.concatenate(([True], np.diff(t[order]) > 0))] if t.size else order
        sigma = np.asarray(self.sigmas, dtype=np.float64).reshape(-1, 3)
        if self.variance_rows:
            rows = np.asarray(self.variance_rows, dtype=np.int64)
            sigma[rows] = np.sqrt(np.clip(sigma[rows], 0.0, None))
        return (
            t[keep],
            np.asarray(self.quats, dtype=np.float64).reshape(-1, 4)[keep],
            sigma[keep],
            np.asarray(self.aided, dtype=bool)[keep],
        )


@dataclass(frozen=True)
class Corrected:
    """A suspend's corrected history for the continuous CK."""

    suspend_id: str
    stamp_ns: IntArray
    attitude: Array
    sigma: Array
    status: str = ""  # "PRIOR ONLY" / "PARTIAL" / ""


@dataclass(frozen=True)
class Piece:
    """One segment of the continuous history."""

    label: str
    stamp_ns: IntArray
    attitude: Array
    sigma: Array


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, stop) index ranges where ``mask`` holds."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def pieces(base: AttitudeLog, base_kind: str, corrected: Sequence[Corrected]) -> list[Piece]:
    """Split the base stream outside the corrected spans and add the corrected pieces.

    Args:
        base: the EKF's or the onboard attitude over the bag.
        base_kind: :data:`EKF` or :data:`ONBOARD`.
        corrected: the suspends' corrected histories (later ones of a suspend id win).

    Returns:
        The pieces in time order (each with ≥ 2 samples).
    """
    latest = {c.suspend_id: c for c in corrected}
    cor = sorted(latest.values(), key=lambda c: int(c.stamp_ns[0]))
    t, q, s, aided = base.arrays()
    outside = np.ones(t.size, dtype=bool)
    for c in cor:
        outside &= (t < c.stamp_ns[0]) | (t > c.stamp_ns[-1])
    out: list[Piece] = []
    for a, b in _runs(outside):
        for lo, hi, on in _mode_runs(aided[a:b], a):
            if hi - lo < 2:
                continue
            label = (
                base_kind
                if base_kind == ONBOARD
                else f"{EKF} {'STAR-AIDED' if on else 'GYRO-ONLY'}"
            )
            out.append(Piece(label, t[lo:hi], q[lo:hi], s[lo:hi]))
    for c in cor:
        if c.stamp_ns.size >= 2:
            label = f"CORRECTED {c.suspend_id}" + (f" {c.status}" if c.status else "")
            out.append(Piece(label, c.stamp_ns, c.attitude, c.sigma))
    out.sort(key=lambda p: int(p.stamp_ns[0]))
    return out


def _mode_runs(aided: NDArray[np.bool_], offset: int) -> list[tuple[int, int, bool]]:
    runs = [(a + offset, b + offset, True) for a, b in _runs(aided)]
    runs += [(a + offset, b + offset, False) for a, b in _runs(~aided)]
    return sorted(runs)


def write_history(
    directory: Path,
    parts: Sequence[Piece],
    clock: DataClock,
    sources: Sequence[SourceBag],
    *,
    gap_threshold: float | None = None,
) -> ck.CkProducts:
    """Write ``history.bc`` / ``.csv`` / ``.json`` of the pieces (see the module docstring).

    Raises:
        InputError: no piece.
        OutputError: when a file cannot be written.
    """
    directory = Path(directory)
    stem = spice_set.HISTORY_STEM
    labels = sorted({p.label.split(" ", 1)[0] for p in parts})
    comments = spice_set.ck_comments(
        "gnc_replay continuous attitude history of the whole bag, one segment per piece",
        clock,
        sources,
        "outside suspends the ground EKF's star-aided attitude (segment id EKF STAR-AIDED) "
        "or, without an EKF, the onboard attitude (ONBOARD AACS); inside each suspend its "
        "corrected history (CORRECTED <suspend id>, with PRIOR ONLY / PARTIAL where that "
        "holds)",
        [f"{len(parts)} segment(s): {', '.join(p.label for p in parts)}"],
        [f"status: segment kinds {', '.join(labels)}"],
    )
    segments = [ck.CkSegment(p.label, p.stamp_ns, p.attitude) for p in parts]
    written = ck.write_segments(
        directory / f"{stem}.bc", segments, clock, comments=comments, gap_threshold=gap_threshold
    )
    t = np.concatenate([p.stamp_ns for p in parts])
    csv_path = ck.write_csv(
        directory / f"{stem}.csv",
        t,
        np.concatenate([p.attitude for p in parts]),
        np.concatenate([p.sigma for p in parts]),
    )
    report = {
        "kind": "continuous_history",
        "segments": [
            {
                "segment_id": p.label[:40],
                "start_ns": int(p.stamp_ns[0]),
                "end_ns": int(p.stamp_ns[-1]),
                "samples": int(p.stamp_ns.size),
            }
            for p in parts
        ],
        "sources": [{"bag": b.name, "sha256": b.sha256} for b in sources],
        "products": ck.products_entry(written, csv_path),
    }
    json_path = write_json(directory / f"{stem}.json", report)
    return ck.CkProducts(written.ck, written.kernels, clock, csv_path, json_path)
