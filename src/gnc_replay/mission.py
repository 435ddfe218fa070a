"""The mission step of a batch: the IRU knowledge of every bag, then each suspend refitted
against it and republished, without a replay (issue 25 items 2 and 5).

Phase one (:mod:`gnc_replay.batch`) replays each bag alone with the configured priors; each
run leaves, per finished suspend, its refit input (``<id>.refit.bin``,
:mod:`gnc_replay.io.refit_input`) and, per run, ``iru_evidence.store`` (the EKF's calibration
segments and every suspend's information). The mission step then, holding the IRU store's
lock from its first read to its last write (:meth:`gnc_replay.io.iru_store.IruStore.hold`):

1. merges every run's evidence into the store, in the plan's order of bags (an item
   replaces the stored one of its id; the store's items are kept by epoch then id), so the
   result never depends on which task finished first;
2. serves each suspend its leave-one-out prior from that knowledge at its reacquisition
   time (:class:`gnc_replay.nodes.reacq_calibration.CalibrationPriors`, the node's own);
3. refits each suspend whose prior changed (:func:`refit_suspend`: one cheap task each, on
   Dask or in this process) with :func:`gnc_replay.core.reacq.refit` — the node's refit
   path — and writes its next version ``<id>.vN.bc/.csv/.json`` (the CK comment says what
   changed) and its refit input;
4. per run (one task each: a run's files are its own, :func:`finish_run`): rewrites
   ``history.bc/.csv/.json`` with the newest versions, the meta-kernel ``gnc_replay.tm``
   (the newest version is loaded last of its suspend: it wins) and adds a ``mission``
   entry to its ``manifest.json``.

A suspend's own information never enters its own prior, and a refit does not change that
information: a second mission step over the same store refits nothing.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from gnc_replay import params
from gnc_replay.core import iru
from gnc_replay.core import reacq as rq
from gnc_replay.core.reacq.priors import same_prior
from gnc_replay.errors import InputError
from gnc_replay.graph import node_params
from gnc_replay.io import ck, history, refit_input, spice_set
from gnc_replay.io.iru_store import IruStore
from gnc_replay.io.products import write_json
from gnc_replay.nodes.reacq_calibration import (
    EVIDENCE_NAME,
    CalibrationPriors,
    product_name,
    suspend_report,
)

#: where a run keeps its attitude products, under its unit directory
ATTITUDE = "attitude"
#: seconds the step waits for another writer of the store by default
LOCK_WAIT_S = 600.0

#: (task function, its argument tuples) -> results in the same order
Runner = Callable[[Callable[..., dict[str, Any]], list[tuple[Any, ...]]], list[dict[str, Any]]]


@dataclass(frozen=True)
class MissionPlan:
    """What the mission step works on.

    Attributes:
        units: each run's unit directory (``OUT/<bag>/<bag>``: its ``manifest.json`` and
            ``attitude/``), in the plan's order of bags.
        store: the IRU store to update.
        lock_wait_s: how long to wait for another writer of the store (then refused).
        iru_config: the knowledge's prior and walk (None: ``config/iru_calibration.yaml``).
    """

    units: tuple[Path, ...]
    store: Path
    lock_wait_s: float = LOCK_WAIT_S
    iru_config: iru.IruConfig | None = None


#: the node whose parameters the mission step's knowledge takes
IRU_NODE = "iru_calibration"


def is_iru_override(text: str) -> bool:
    """True for a ``-p`` of the ``iru_calibration`` node (``iru_calibration:NAME:=VALUE``)."""
    return node_params.parse_override(text)[0] == IRU_NODE


def iru_config_of(files: Sequence[Path], overrides: Sequence[str]) -> iru.IruConfig:
    """The IRU knowledge's settings the mission step uses: ``config/iru_calibration.yaml``
    with the user's ``iru_calibration`` parameters over it, as ``run --iru-store`` gives them
    to the node (params files' ``iru_calibration`` and ``/**`` sections, then
    ``-p iru_calibration:NAME:=VALUE`` and ``-p NAME:=VALUE``). The other nodes' parameters
    are checked as for a run of every node, and left to the runs.

    Raises:
        ConfigError: an unknown node or parameter, a bad value, or ``store_path`` (the
            step's store is its own option).
    """
    given = node_params.load(
        files, overrides, list(node_params.SETTINGS), {IRU_NODE: ["store_path"]}
    )
    values = {**params.node_defaults(IRU_NODE), **given.of(IRU_NODE)}
    return iru.IruConfig.from_mapping(values)


@dataclass(frozen=True)
class RefitDone:
    """One suspend refitted and written as a new version.

    Attributes:
        unit: the run's unit name.
        suspend_id: the suspend.
        version: the version written (2, 3, ...).
        ck: its CK file name.
        changes: the line its CK comment carries.
        files: the files written, relative to the unit directory.
    """

    unit: str
    suspend_id: str
    version: int
    ck: str
    changes: str
    files: tuple[str, ...] = ()


@dataclass(frozen=True)
class MissionResult:
    """What the mission step did.

    Attributes:
        store: the store's path.
        revision: its revision after the merge.
        evidence: items in it.
        merged: items the runs contributed.
        suspends: suspends with a refit input.
        refits: the suspends refitted, in the plan's order.
        wall_s: wall time of the step, s.
    """

    store: str
    revision: int
    evidence: int
    merged: int
    suspends: int
    refits: tuple[RefitDone, ...] = field(default_factory=tuple)
    wall_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return asdict(self)


def serial_runner(fn: Callable[..., dict[str, Any]], args: list[tuple[Any, ...]]) -> list[Any]:
    """Run the tasks one after the other in this process (``gnc-replay mission``)."""
    return [fn(*a) for a in args]


def dask_runner(client: Any) -> Runner:
    """Run the tasks on ``client``'s workers; results in the order of the arguments."""

    def run(fn: Callable[..., dict[str, Any]], args: list[tuple[Any, ...]]) -> list[Any]:
        futures = [
            client.submit(fn, *a, key=f"{fn.__name__}-{k}-{Path(a[0]).name}", pure=False)
            for k, a in enumerate(args)
        ]
        return list(client.gather(futures))

    return run


def refit_suspend(
    path: str,
    mean: Any,
    covariance: Any,
    source: str,
    epoch_ns: int,
    revision: int,
) -> dict[str, Any]:
    """The task: refit one suspend against a gyro prior and write its next version.

    Reads the refit input ``path``, rebuilds the product as the node held it, refits it
    with :func:`gnc_replay.core.reacq.refit` and writes ``<id>.vN.bc/.csv/.json`` and the
    refit input of the new version beside it (no meta-kernel: :func:`finish_unit` writes
    it once per run).

    Returns:
        :class:`RefitDone` as a dict, without the unit's name.
    """
    inp = refit_input.read(Path(path))
    directory = inp.path.parent
    gyro = rq.GyroPrior(np.asarray(mean), np.asarray(covariance), source, epoch_ns)
    config = inp.config
    new = rq.refit(inp.product(), gyro, config)
    name = product_name(inp.suspend_id, new.version)
    versions = [*inp.versions, f"{name}.bc"]
    report = suspend_report(new, inp.report_extra, revision, versions)
    cor = new.corrected
    written = ck.write_products(
        directory,
        name,
        cor.stamp_ns,
        cor.attitude,
        cor.sigma,
        report,
        gap_threshold=inp.gap_threshold,
        clock=inp.clock,
        sources=inp.sources,
    )
    refit_input.write(
        directory,
        new,
        config,
        versions=versions,
        report_extra=inp.report_extra,
        clock=inp.clock,
        sources=inp.sources,
        gap_threshold=inp.gap_threshold,
    )
    files = (written.ck, written.csv, written.report)
    return {
        "suspend_id": inp.suspend_id,
        "version": new.version,
        "ck": f"{name}.bc",
        "changes": new.changes,
        "files": [f"{ATTITUDE}/{Path(p).name}" for p in files if p is not None],
    }


def gather_evidence(units: Sequence[Path]) -> list[iru.Evidence]:
    """Every run's ``iru_evidence.store`` items, in the order of ``units`` (each run's by
    epoch then id).

    Raises:
        StoreError: a run's evidence file does not read.
    """
    out: list[iru.Evidence] = []
    for unit in units:
        path = unit / ATTITUDE / EVIDENCE_NAME
        if path.is_file():
            out += IruStore(path).read_finished()
    return out


def refit_inputs(unit: Path) -> list[Path]:
    """The refit inputs of one run, by suspend id."""
    return sorted((unit / ATTITUDE).glob(f"*{refit_input.SUFFIX}"))


def run_mission(
    plan: MissionPlan,
    runner: Runner = serial_runner,
    stream: TextIO = sys.stderr,
    on_locked: Callable[[IruStore], None] | None = None,
) -> MissionResult:
    """The mission step (module docstring), its refits through ``runner``.

    Args:
        plan: the runs and the store.
        runner: runs the refit tasks (:func:`serial_runner`, :func:`dask_runner`).
        stream: where its lines go.
        on_locked: called once the store is held, before anything is read (tests).

    Raises:
        StoreError: the store is damaged, or another writer held it ``lock_wait_s``.
        GncReplayError: a refit input or product that does not read or write.
    """
    started = time.monotonic()
    store = IruStore(plan.store)
    config = plan.iru_config or iru.IruConfig.from_mapping(params.node_defaults("iru_calibration"))

    def say(line: str) -> None:
        stream.write(f"[mission] {line}\n")
        stream.flush()

    with store.hold(plan.lock_wait_s, say):
        if on_locked is not None:
            on_locked(store)
        contributed = gather_evidence(plan.units)
        merged = store.merge(contributed)
        revision = store.revision
        priors = CalibrationPriors(say)
        priors.use(iru.IruKnowledge(config, merged), revision)
        tasks, owners, n_suspends = _plan_refits(plan.units, priors, revision)
        say(
            f"IRU store {store.path}: revision {revision}, {len(merged)} item(s) "
            f"({len(contributed)} from {len(plan.units)} run(s)); {len(tasks)} of "
            f"{n_suspends} suspend(s) to refit"
        )
        results = runner(refit_suspend, tasks) if tasks else []
        done = [
            RefitDone(unit=owners[k].name, **{**r, "files": tuple(r["files"])})
            for k, r in enumerate(results)
        ]
        finishing = [
            (str(u), [asdict(d) for d in done if d.unit == u.name], str(store.path), revision)
            for u in plan.units
            if any(d.unit == u.name for d in done)
        ]
        if finishing:  # each run's files are its own: one task per run
            runner(finish_run, finishing)
    result = MissionResult(
        store=str(store.path),
        revision=revision,
        evidence=len(merged),
        merged=len(contributed),
        suspends=n_suspends,
        refits=tuple(done),
        wall_s=time.monotonic() - started,
    )
    say(f"{len(done)} suspend(s) refitted in {result.wall_s:.1f} s")
    return result


def _plan_refits(
    units: Sequence[Path], priors: CalibrationPriors, revision: int
) -> tuple[list[tuple[Any, ...]], list[Path], int]:
    """The refit tasks (in the plan's order, each run's by suspend id), their runs, and
    how many suspends there are."""
    tasks: list[tuple[Any, ...]] = []
    owners: list[Path] = []
    count = 0
    for unit in units:
        for path in refit_inputs(unit):
            count += 1
            inp = refit_input.read(path)
            new = priors.prior(inp.information_id, inp.epoch_ns)
            if new is None or same_prior(new, inp.gyro):
                continue
            tasks.append((str(path), new.mean, new.covariance, new.source, new.epoch_ns, revision))
            owners.append(unit)
    return tasks, owners, count


def finish_run(unit: str, done: list[dict[str, Any]], store: str, revision: int) -> dict[str, Any]:
    """The task of :func:`finish_unit` (plain arguments: what crosses the scheduler)."""
    refits = [RefitDone(**{**d, "files": tuple(d["files"])}) for d in done]
    finish_unit(Path(unit), refits, IruStore(store), revision)
    return {"unit": Path(unit).name, "refits": len(refits)}


def finish_unit(unit: Path, done: Sequence[RefitDone], store: IruStore, revision: int) -> None:
    """One run after its refits: the continuous history with the newest versions, the
    meta-kernel and the manifest's ``mission`` entry (nothing when none was refitted).

    Raises:
        GncReplayError: a product that does not read or write.
    """
    if not done:
        return
    directory = unit / ATTITUDE
    inp = refit_input.read(refit_input.path_for(directory, done[0].suspend_id))
    written = _rewrite_history(directory, done, inp)
    spice_set.write_meta_kernel(directory, inp.clock)
    _update_manifest(unit, done, written, store, revision)


def _rewrite_history(
    directory: Path, done: Sequence[RefitDone], inp: refit_input.RefitInput
) -> list[str]:
    """``history.bc/.csv/.json`` again, each refitted suspend's piece its newest version
    (the other pieces as they were, from ``history.csv``: its quaternions are exact)."""
    doc_path = directory / f"{spice_set.HISTORY_STEM}.json"
    if not doc_path.is_file():
        return []
    doc = json.loads(doc_path.read_text())
    t, q, s = ck.read_csv(directory / f"{spice_set.HISTORY_STEM}.csv")
    pieces: list[history.Piece] = []
    at = 0
    for seg in doc["segments"]:
        n = int(seg["samples"])
        label = str(seg["segment_id"])
        pieces.append(history.Piece(label, t[at : at + n], q[at : at + n], s[at : at + n]))
        at += n
    if at != t.size:
        raise InputError(f"{doc_path}: its segments do not add up to history.csv's rows")
    for d in done:
        head = f"CORRECTED {d.suspend_id}"
        for k, p in enumerate(pieces):
            if p.label == head or p.label.startswith(head + " "):
                nt, nq, ns = ck.read_csv(directory / f"{Path(d.ck).stem}.csv")
                pieces[k] = history.Piece(p.label, nt, nq, ns)
    history.write_history(
        directory, pieces, inp.clock, inp.sources, gap_threshold=inp.gap_threshold
    )
    stem = spice_set.HISTORY_STEM
    return [f"{ATTITUDE}/{stem}{ext}" for ext in (".bc", ".csv", ".json")]


def _update_manifest(
    unit: Path, done: Sequence[RefitDone], history_files: list[str], store: IruStore, revision: int
) -> None:
    path = unit / "manifest.json"
    if not path.is_file():
        return
    manifest = json.loads(path.read_text())
    new_files = [f for d in done for f in d.files]
    changed = [*new_files, *history_files, f"{ATTITUDE}/{spice_set.META_KERNEL}"]
    created = list(manifest.get("created", []))
    manifest["created"] = created + [f for f in changed if f not in created]
    products = list(manifest.get("products", []))
    manifest["products"] = products + [str(unit / f) for f in new_files]
    manifest["mission"] = {
        "iru_store": str(store.path),
        "revision": revision,
        "refits": [
            {"suspend_id": d.suspend_id, "version": d.version, "ck": d.ck, "changes": d.changes}
            for d in done
        ],
        "meta_kernel": f"{ATTITUDE}/{spice_set.META_KERNEL}",
    }
    write_json(path, manifest)


def summary_lines(result: MissionResult) -> list[str]:
    """The mission step's rows under the batch's table."""
    by_unit: dict[str, list[RefitDone]] = {}
    for d in result.refits:
        by_unit.setdefault(d.unit, []).append(d)
    rows = [
        f"mission step: IRU store {result.store} revision {result.revision} "
        f"({result.evidence} item(s), {result.merged} from the runs); "
        f"{len(result.refits)} of {result.suspends} suspend(s) refitted in {result.wall_s:.1f} s"
    ]
    rows += [
        f"  {unit[:28]:28s} refitted {len(ds):3d}  versions {', '.join(d.ck for d in ds)}"
        for unit, ds in by_unit.items()
    ]
    return rows


def units_of(out: Path) -> list[Path]:
    """The runs of a finished batch's ``OUT`` (``batch.json``'s bags that gave products,
    in its order), or else every ``*/manifest.json`` and ``*/*/manifest.json``, by path.

    Raises:
        InputError: no run found.
    """
    summary = out / "batch.json"
    if summary.is_file():
        doc = json.loads(summary.read_text())
        units = [
            out / o["unit"] / o["unit"] for o in doc["outcomes"] if o["status"] in ("ok", "partial")
        ]
    else:  # a run's OUTDIR (<unit>/manifest.json) or a batch's (<unit>/<unit>/...)
        found = [*out.glob("*/manifest.json"), *out.glob("*/*/manifest.json")]
        units = sorted({p.parent for p in found})
    units = [u for u in units if (u / "manifest.json").is_file()]
    if not units:
        raise InputError(f"{out}: no finished run in it (no batch.json, no */manifest.json)")
    return units
