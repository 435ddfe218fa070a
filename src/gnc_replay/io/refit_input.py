"""A suspend's refit input: what a refit against a new gyro prior needs, without a replay.

The reacquisition node writes ``<id>.refit.bin`` beside each finished suspend's
``<id>.bc/.csv/.json`` (the suspends :meth:`gnc_replay.core.reacq.ReacqPipeline.refit_changed`
would refit: ended, not a piece of a split one) and rewrites it with every later version.
The mission step (:mod:`gnc_replay.mission`) reads it back, rebuilds the product exactly as
the node held it (:func:`gnc_replay.core.reacq.products.make_product` on the same inputs)
and refits it with :func:`gnc_replay.core.reacq.refit`: the node's own refit path.

The file is one segment of :mod:`gnc_replay.io.checkpoint` (the magic, a JSON header, raw
little-endian arrays: written deterministically, read with ``numpy.frombuffer``):

* ``hist_t`` (N,) int64 UTC POSIX ns and ``hist_q`` (N, 4) the gyro-only history fitted
  (x, y, z, w, J2000 → body, as normalised for the fit);
* ``theta`` (3,) body rad and ``reacq_cov`` (3, 3) body rad²: θ_reacq and its noise;
* ``gyro_mean`` (9,) / ``gyro_cov`` (9, 9): the gyro prior of the current version (absent:
  the configured priors); ``start_cov`` (6, 6): the history's filter covariance at the start
  (absent: the configured start priors);
* ``meta``: UTF-8 JSON as uint8 (schema, version, names, flags, the fit settings, the
  report's entries the node adds, the clock and source bags of the CKs; floats exactly,
  as ``repr`` writes them).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnc_replay.core import reacq as rq
from gnc_replay.core.reacq.gaps import Flag
from gnc_replay.core.reacq.products import make_product
from gnc_replay.errors import InputError, OutputError
from gnc_replay.io.checkpoint import atomic_write, decode_segment, encode_segment
from gnc_replay.io.spice_set import DataClock, SourceBag

SCHEMA = "gnc_replay.refit_input"
VERSION = 1
SUFFIX = ".refit.bin"


def path_for(directory: Path, suspend_id: str) -> Path:
    """``directory/<suspend id>.refit.bin`` (one per suspend, whatever its version)."""
    return Path(directory) / f"{suspend_id}{SUFFIX}"


@dataclass(frozen=True)
class RefitInput:
    """One suspend's refit input as read back.

    Attributes:
        path: the file.
        meta: its JSON part.
        arrays: its arrays (see the module docstring).
    """

    path: Path
    meta: dict[str, Any]
    arrays: dict[str, NDArray[Any]]

    @property
    def suspend_id(self) -> str:
        """The suspend's id (the stem of its CK files)."""
        return str(self.meta["suspend_id"])

    @property
    def information_id(self) -> str:
        """Its information id over the mission (``suspend@<start ns>``)."""
        return str(self.meta["information_id"])

    @property
    def epoch_ns(self) -> int:
        """Its reacquisition time (the fit's end), UTC POSIX ns: the epoch of its prior."""
        return int(self.meta["epoch_ns"])

    @property
    def version(self) -> int:
        """The version on disk (1: the first fit)."""
        return int(self.meta["version"])

    @property
    def versions(self) -> list[str]:
        """The CK file names of every version so far, the current one last."""
        return [str(v) for v in self.meta["versions"]]

    @property
    def config(self) -> rq.ReacqConfig:
        """The settings the fit used (the pipeline's, or the product's own)."""
        return rq.ReacqConfig(**self.meta["config"])

    @property
    def report_extra(self) -> dict[str, Any]:
        """The entries the node adds to the suspend's JSON report (source, span, ...)."""
        return dict(self.meta["report_extra"])

    @property
    def gyro(self) -> rq.GyroPrior | None:
        """The gyro prior of the version on disk (None: the configured priors)."""
        if "gyro_mean" not in self.arrays:
            return None
        g = self.meta["gyro"]
        return rq.GyroPrior(
            self.arrays["gyro_mean"], self.arrays["gyro_cov"], g["source"], g["epoch_ns"]
        )

    @property
    def clock(self) -> DataClock:
        """The clock and frame the CKs are written against."""
        c = self.meta["clock"]
        kernels = tuple(Path(k) for k in c["kernels"])
        return DataClock(c["sclk_id"], c["frame_id"], c["frame_name"], kernels, c["origin"])

    @property
    def sources(self) -> list[SourceBag]:
        """The source bags named in the CKs' comments."""
        return [SourceBag(n, h) for n, h in self.meta["sources"]]

    @property
    def gap_threshold(self) -> float | None:
        """The CK interval threshold, s (None: 4 × the median step)."""
        v = self.meta["gap_threshold"]
        return None if v is None else float(v)

    def product(self) -> rq.SuspendProduct:
        """The product as the node held it: the same inputs through the same functions."""
        m, a = self.meta, self.arrays
        history = rq.SuspendHistory(m["suspend_id"], a["hist_t"], a["hist_q"], ended=True)
        # the stored attitude is the normalised one the fit used; normalising it again
        # could move a last bit, and the refit must be the node's to the bit
        object.__setattr__(history, "attitude", a["hist_q"])
        r = m["reacq"]
        meas = rq.ReacqMeasurement(
            int(r["stamp_ns"]),
            a["theta"],
            a["reacq_cov"],
            int(r["n_fixes"]),
            float(r["window"]),
            tuple(int(t) for t in r["left_out_ns"]),
        )
        start = None
        if "start_cov" in a:
            start = rq.StartPrior(a["start_cov"], int(m["start_stamp_ns"]))
        config = self.config
        flags = tuple(Flag(k, d) for k, d in m["flags"])
        product = make_product(history, meas, config, flags, rq.Priors(self.gyro, start))
        return replace(
            product,
            fallback=str(m["fallback"]),
            fit_config=config if m["own_config"] else None,
            information_id=self.information_id,
            version=self.version,
            changes=str(m["changes"]),
        )


def _config_dict(config: rq.ReacqConfig) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in fields(config):
        v = getattr(config, f.name)
        out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
    return out


def write(
    directory: Path,
    product: rq.SuspendProduct,
    config: rq.ReacqConfig,
    *,
    versions: list[str],
    report_extra: dict[str, Any],
    clock: DataClock,
    sources: list[SourceBag],
    gap_threshold: float | None,
) -> Path:
    """Write the refit input of ``product`` (a finished, ended suspend) into ``directory``.

    Args:
        directory: the suspend's product directory.
        product: the version just written.
        config: the pipeline's settings (used when the product has none of its own).
        versions: the CK file names of every version so far, this one's last.
        report_extra: the entries the node added to its JSON report.
        clock: the CKs' clock and frame.
        sources: the source bags named in the CKs.
        gap_threshold: the CK interval threshold, s (None: the default).

    Raises:
        InputError: the product has no θ_reacq (a suspend that did not end).
        OutputError: when the file cannot be written.
    """
    fit = product.fit
    meas = fit.reacq
    if meas is None:
        raise InputError(f"{fit.suspend_id}: no reacquisition, nothing to refit")
    history = product.model.history
    cfg = product.fit_config or config
    arrays: dict[str, NDArray[Any]] = {
        "hist_t": np.asarray(history.stamp_ns, dtype=np.int64),
        "hist_q": np.asarray(history.attitude, dtype=np.float64),
        "theta": meas.theta,
        "reacq_cov": meas.covariance,
    }
    meta: dict[str, Any] = {
        "schema": SCHEMA,
        "version_of_schema": VERSION,
        "suspend_id": fit.suspend_id,
        "information_id": product.information_id,
        "epoch_ns": int(fit.end_ns),
        "version": product.version,
        "versions": list(versions),
        "changes": product.changes,
        "fallback": product.fallback,
        "flags": [[f.kind, f.detail] for f in product.flags],
        "own_config": product.fit_config is not None,
        "config": _config_dict(cfg),
        "reacq": {
            "stamp_ns": int(meas.stamp_ns),
            "n_fixes": int(meas.n_fixes),
            "window": float(meas.window),
            "left_out_ns": [int(t) for t in meas.left_out_ns],
        },
        "report_extra": report_extra,
        "clock": {
            "sclk_id": clock.sclk_id,
            "frame_id": clock.frame_id,
            "frame_name": clock.frame_name,
            "kernels": [str(k) for k in clock.kernels],
            "origin": clock.origin,
        },
        "sources": [[s.name, s.sha256] for s in sources],
        "gap_threshold": gap_threshold,
    }
    gyro, start = product.priors.gyro, product.priors.start
    if gyro is not None:
        arrays["gyro_mean"], arrays["gyro_cov"] = gyro.mean, gyro.covariance
        meta["gyro"] = {"source": gyro.source, "epoch_ns": gyro.epoch_ns}
    if start is not None:
        arrays["start_cov"] = start.covariance
        meta["start_stamp_ns"] = start.stamp_ns
    text = json.dumps(meta, sort_keys=True, allow_nan=False).encode()
    arrays["meta"] = np.frombuffer(text, dtype=np.uint8)
    path = path_for(directory, fit.suspend_id)
    try:
        atomic_write(path, encode_segment(arrays))
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc}") from exc
    return path


def read(path: Path) -> RefitInput:
    """Read a refit input.

    Raises:
        InputError: the file does not read or is not a refit input of this version.
    """
    path = Path(path)
    try:
        arrays = decode_segment(path.read_bytes())
        meta = json.loads(arrays.pop("meta").tobytes().decode())
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"refit input {path} does not read: {exc}") from exc
    if not isinstance(meta, dict) or meta.get("schema") != SCHEMA:
        raise InputError(f"{path} is not a {SCHEMA} file")
    if meta.get("version_of_schema") != VERSION:
        raise InputError(f"{path}: version {meta.get('version_of_schema')!r}, not {VERSION}")
    return RefitInput(path, meta, arrays)
