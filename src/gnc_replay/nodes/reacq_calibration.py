"""The reacquisition node's side of ``/iru/calibration``: the gyro prior of each suspend, and
what its products say about it (issue 23 item 4).

:class:`CalibrationPriors` keeps the latest valid ``gnc_msgs/IruCalibration`` as an
:class:`~gnc_replay.core.iru.IruKnowledge` and serves
:attr:`gnc_replay.core.reacq.ReacqPipeline.gyro_priors`: a suspend's prior is the
knowledge's ``prior_for(reacquisition time, exclude=its information id)``, so the
suspend's own information, once the ``iru_calibration`` node holds it, never counts twice
and never changes its own prior (no refit of a suspend because of itself). A knowledge
with no item other than the suspend's own is no calibration: the configured priors.

The same functions serve the mission step (:mod:`gnc_replay.mission`), which refits
without a replay: :meth:`CalibrationPriors.use` sets a knowledge directly,
:func:`suspend_report` builds a version's JSON report as the node does, and
:class:`EvidenceLog` is the run's record of what it heard about the IRU
(``iru_evidence.store``: JSON in the store's format, not named ``.json`` so that no
reader of the suspends' ``*.json`` reports takes it for one). No ROS import at module
level: the mission step imports this module in Dask workers and the driver.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gnc_replay.core import reacq as rq
from gnc_replay.core.iru import Evidence, IruKnowledge
from gnc_replay.errors import GncReplayError
from gnc_replay.io.iru_store import IruStore

#: The source a prior served from /iru/calibration is named by (products, CK comments).
SOURCE = "iru_calibration"
#: A run's record of the evidence on the IRU it heard or made, in its attitude directory.
EVIDENCE_NAME = "iru_evidence.store"


class CalibrationPriors:
    """The latest ``/iru/calibration`` and the leave-one-out priors it serves.

    Args:
        warn: called with a line when a prior cannot be computed (the configured priors
            are used then).
    """

    def __init__(self, warn: Any = None) -> None:
        self.knowledge: Any = None  # gnc_replay.core.iru.IruKnowledge (None: no calibration)
        #: the revision of the message in use (None: none received yet)
        self.revision: int | None = None
        self._warn = warn

    def take(self, msg: Any) -> bool:
        """Take a ``gnc_msgs/IruCalibration``; True when its revision is newer than the one
        in use (then the suspends' priors may have changed), False for a repeat or older.

        Raises:
            SampleRejected: a damaged message (the one in use is kept).
        """
        from gnc_replay.nodes import msgs as cv

        revision = int(msg.revision)
        if self.revision is not None and revision <= self.revision:
            return False
        knowledge = cv.iru_knowledge_from_msg(msg) if msg.valid else None
        self.use(knowledge, revision)
        return True

    def use(self, knowledge: IruKnowledge | None, revision: int | None) -> None:
        """Serve priors from ``knowledge`` (None: the configured priors), of ``revision``."""
        self.knowledge, self.revision = knowledge, revision

    def prior(self, info_id: str, epoch_ns: int) -> rq.GyroPrior | None:
        """The gyro prior of the suspend ``info_id`` (its information id, "" for none)
        reacquired at ``epoch_ns`` (UTC POSIX ns); None: the configured priors."""
        k = self.knowledge
        if k is None or not any(e.source_id != info_id for e in k.evidence):
            return None
        try:
            mean, cov = k.prior_for(int(epoch_ns), exclude=info_id or None)
            return rq.GyroPrior(mean, cov, SOURCE, int(epoch_ns))
        except GncReplayError as exc:
            if self._warn is not None:
                self._warn(f"no calibration prior for {info_id or 'a suspend'}: {exc}")
            return None


def report_entries(
    product: rq.SuspendProduct, revision: int | None, versions: list[str]
) -> dict[str, Any]:
    """The JSON report's entries of a product fitted against a served prior or refitted
    (none for a first fit against the configured priors: its products stay as they were).

    Args:
        product: the suspend's product.
        revision: the ``/iru/calibration`` revision in use when it was fitted.
        versions: the CK file names of every version so far, this one's last.
    """
    out: dict[str, Any] = {}
    gyro = product.priors.gyro
    if gyro is not None:
        out["gyro_prior"] = {
            "source": gyro.source,
            "revision": revision,
            "epoch_ns": gyro.epoch_ns,
            "excluded": product.information_id,
            "mean": gyro.mean.tolist(),
            "sigma": gyro.sigma.tolist(),
        }
    if product.version > 1:
        out["version"] = product.version
        out["changes"] = product.changes
        out["versions"] = list(versions)
    return out


def suspend_report(
    product: rq.SuspendProduct,
    extra: dict[str, Any],
    revision: int | None,
    versions: list[str],
) -> dict[str, Any]:
    """A version's JSON report: the fit's report, the node's ``extra`` entries (source,
    the suspend's span, fixes left out, interruptions) and :func:`report_entries`."""
    report = product.report.to_dict()
    report.update(extra)
    report.update(report_entries(product, revision, versions))
    return report


class EvidenceLog:
    """What one run heard or made about the IRU: the EKF's calibration segments and each
    suspend's information, written as ``iru_evidence.store`` (the store's format,
    :meth:`gnc_replay.io.iru_store.IruStore.write_all`) for the mission step."""

    def __init__(self) -> None:
        self.items: dict[str, Evidence] = {}

    def add(self, item: Evidence) -> None:
        """Record ``item`` (a later item of its id replaces the earlier one)."""
        self.items[item.source_id] = item

    def write(self, directory: Path) -> Path | None:
        """Write ``directory/iru_evidence.store`` (None: nothing to write).

        Raises:
            StoreError: when it cannot be written.
        """
        if not self.items:
            return None
        path = Path(directory) / EVIDENCE_NAME
        IruStore(path).write_all(self.items.values())
        return path


def product_name(suspend_id: str, version: int) -> str:
    """The file stem of a version: the first keeps today's ``<id>``, later ones
    ``<id>.v<version>`` (:func:`gnc_replay.io.spice_set.version_of` reads it back)."""
    return suspend_id if version <= 1 else f"{suspend_id}.v{version}"
