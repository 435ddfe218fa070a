"""The reacquisition node's SPICE products: suspend CKs, the continuous history, the kernel set.

:class:`CkWriter` resolves the data's clock once (:func:`gnc_replay.io.spice_set.resolve_clock`:
the ``spice_kernels`` parameter, an ``import-ck`` bag's record, or the simulated ids),
names the source bags with their SHA-256 in every CK's comment area, records the EKF's
(``/attitude/estimate``) and the onboard attitude over the bag, and at the end writes the
continuous ``history.bc`` (:mod:`gnc_replay.io.history`). The meta-kernel is rewritten
after every CK, so a run stopped early still leaves a loadable set.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from gnc_replay.core import reacq as rq
from gnc_replay.errors import GncReplayError
from gnc_replay.io import ck, history, spice_set
from gnc_replay.io.products import sha256_of
from gnc_replay.io.spice_set import SIMULATED, DataClock, SourceBag


class CkWriter:
    """The CK-writing half of :class:`~gnc_replay.nodes.reacquisition.ReacquisitionNode`."""

    def __init__(self, node: Any) -> None:
        self.node = node
        settings = node.settings
        self.output_dir: Path | None = node.output_dir
        self.gap_threshold: float | None = node.gap_threshold
        self.bags = [Path(b) for b in settings.source_bags.split(os.pathsep) if b]
        self._kernels = [k for k in settings.spice_kernels.split(os.pathsep) if k]
        self._frame = int(settings.ck_frame_id)
        self._clock: DataClock | None = None
        self._sources: list[SourceBag] | None = None
        #: the EKF's estimate and the onboard attitude over the bag
        self.ekf = history.AttitudeLog()
        self.onboard = history.AttitudeLog()
        self.corrected: list[history.Corrected] = []
        self.history: ck.CkProducts | None = None

    @property
    def clock(self) -> DataClock:
        """The data's clock, resolved on first use (a bad ``spice_kernels`` is logged and
        the simulated ids are used)."""
        if self._clock is None:
            try:
                self._clock, note = spice_set.resolve_clock(self._kernels, self._frame, self.bags)
            except GncReplayError as exc:
                self._clock, note = SIMULATED, f"{exc}: the CKs use the simulated ids"
            if note:
                self.node.get_logger().warning(f"reacquisition: {note}")
            c = self._clock
            self.node.get_logger().info(
                f"reacquisition: CKs on SCLK {c.sclk_id}, frame {c.frame_id} {c.frame_name} "
                f"({c.origin})"
            )
        return self._clock

    @property
    def sources(self) -> list[SourceBag]:
        """The source bags with their hashes (computed once)."""
        if self._sources is None:
            self._sources = [
                SourceBag(b.name, sha256_of(b) if b.exists() else "(absent)") for b in self.bags
            ]
        return self._sources

    def add_estimate(self, stamp_ns: int, q: Any, covariance: Any, gyro_only: bool) -> None:
        """Record one EKF estimate: stamp (UTC POSIX ns), q J2000→body and its n × n
        covariance (the 1σ from its attitude block, rad)."""
        cov = np.asarray(covariance, dtype=np.float64)
        if cov.size < 9:
            self.ekf.add(stamp_ns, q, None, aided=not gyro_only)
            return
        variances = (cov.diagonal() if cov.ndim == 2 else np.diag(cov))[:3].copy()
        self.ekf.add_variances(stamp_ns, q, variances, aided=not gyro_only)

    def write_suspend(
        self, name: str, cor: rq.CorrectedHistory, report: dict[str, Any], version: int = 1
    ) -> ck.CkProducts:
        """Write one suspend's CK, CSV and JSON, then the meta-kernel (``version`` > 1: a
        refit, which replaces its suspend's earlier version in the continuous history).

        Raises:
            GncReplayError: when a file cannot be written.
        """
        assert self.output_dir is not None
        written = ck.write_products(
            self.output_dir,
            name,
            cor.stamp_ns,
            cor.attitude,
            cor.sigma,
            report,
            gap_threshold=self.gap_threshold,
            clock=self.clock,
            sources=self.sources,
        )
        lines = " ".join(spice_set.status_lines(report))
        status = " ".join(w for w in ("PRIOR ONLY", "PARTIAL") if w in lines)
        entry = history.Corrected(cor.suspend_id, cor.stamp_ns, cor.attitude, cor.sigma, status)
        # a later version replaces its suspend's entry: history.bc holds the newest
        same = [k for k, c in enumerate(self.corrected) if c.suspend_id == cor.suspend_id]
        if same and version > 1:
            self.corrected[same[0]] = entry
        else:
            self.corrected.append(entry)
        spice_set.write_meta_kernel(self.output_dir, self.clock)
        return written

    def finish(self) -> None:
        """Write the continuous history and the meta-kernel (end of the replay)."""
        if self.output_dir is None or self.history is not None:
            return
        base, kind = (self.ekf, history.EKF) if len(self.ekf) else (self.onboard, history.ONBOARD)
        parts = history.pieces(base, kind, self.corrected)
        if not parts:
            return
        try:
            self.history = history.write_history(
                self.output_dir, parts, self.clock, self.sources, gap_threshold=self.gap_threshold
            )
            spice_set.write_meta_kernel(self.output_dir, self.clock)
        except GncReplayError as exc:
            self.node._fail("output_failed", f"continuous history not written: {exc}")
