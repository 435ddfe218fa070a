"""Mission reprocessing: one ``gnc-replay run`` per bag, as tasks on ``dask.distributed``.

Dask runs a task in a worker thread of a long-lived worker process, while the graph needs
a process's main thread (its signal handlers) and holds its ROS domain id until that
process exits. So each task starts ``gnc-replay run BAG -o OUT/<unit>`` as a child
process, as a user would (its own private domain on loopback, chosen by ``run``), waits
for it and returns what it did (:class:`BagOutcome`). Phase one of a batch is therefore
exactly a serial ``run`` of each bag alone.

Failures are told apart by who failed:

* the bag's (the child exited 1 or 3, or 2 for options ``run`` refused): a result, never
  retried — the same input fails the same way;
* the worker's (the child was killed by a signal it did not ask for, or the worker process
  died and the scheduler lost the task): retried, up to ``retries`` times on any worker
  (the task's ``retries`` and the scheduler's ``allowed-failures`` both set to it); a
  child left behind by a dead worker is ended through its lifeline
  (:class:`~gnc_replay.graph.signals.Lifeline`) before the retry takes its directory.

Phase two, the mission step (:mod:`gnc_replay.mission`), runs on the same cluster once
every bag is done: the IRU store updated from every run's evidence in the plan's order,
then each suspend whose leave-one-out prior changed refitted as one cheap task (no
replay) and republished as a new CK version (:func:`run_all`).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from gnc_replay.errors import ConfigError, GncReplayError
from gnc_replay.io.outdir import unique_names

if TYPE_CHECKING:  # the mission step is imported when it runs
    from gnc_replay.core.iru import IruConfig
    from gnc_replay.mission import MissionResult

#: exit codes of ``gnc-replay run`` that are the bag's own outcome (never retried)
BAG_CODES = {0: "ok", 1: "failed", 2: "refused", 3: "partial"}
#: name of each child's log (its stdout and stderr) inside its unit directory
LOG_NAME = "batch.log"
#: the file counting the tasks started for a bag (one line each), inside its unit directory
ATTEMPTS_NAME = "batch.attempts"
#: seconds a retry waits for the directory lock of a child a lost worker left behind
LOCK_WAIT_S = 60.0


class WorkerLost(GncReplayError):
    """The child of a task was killed from outside (the worker's failure, retried)."""


@dataclass(frozen=True)
class BagOutcome:
    """What one task did.

    Attributes:
        bag: the bag's path as given.
        unit: its directory name under OUT (``OUT/<unit>`` is the child's OUTDIR).
        code: the child's exit code (``run``'s: 0, 1, 2, 3; 130/143/129 when stopped).
        status: ``ok``, ``partial``, ``failed``, ``refused`` or ``lost`` (the worker's).
        reason: the last line the child wrote on stderr when it did not exit 0 ("" else).
        wall_s: wall time of the child, s.
        cpu_s: user + system CPU time of the child and its own children, s.
        peak_rss_mib: the child's peak resident set size, MiB.
        attempts: tasks run for this bag (1 + retries used).
        worker: the Dask worker that ran it last ("" when not known).
        manifest: the child's ``OUT/<unit>/<unit>/manifest.json`` ({} when absent).
    """

    bag: str
    unit: str
    code: int
    status: str
    reason: str = ""
    wall_s: float = 0.0
    cpu_s: float = 0.0
    peak_rss_mib: float = 0.0
    attempts: int = 1
    worker: str = ""
    manifest: dict[str, Any] = field(default_factory=dict)


def _last_line(log: Path) -> str:
    try:
        lines = [ln.strip() for ln in log.read_text(errors="replace").splitlines()]
    except OSError:
        return ""
    useful = [ln for ln in lines if ln and not ln.startswith("[player]")]
    return useful[-1] if useful else ""


def _wait_for_directory(directory: Path, timeout_s: float) -> None:
    """Wait until no run holds ``directory``'s lock (a child of a lost worker, ending)."""
    deadline = time.monotonic() + timeout_s
    fd = os.open(directory, os.O_RDONLY)
    try:
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                    raise
                if time.monotonic() > deadline:
                    return  # the child's run then says who holds it, as a bag failure
                time.sleep(0.2)
                continue
            fcntl.flock(fd, fcntl.LOCK_UN)
            return
    finally:
        os.close(fd)


def replay_bag(bag: str, unit_dir: str, run_args: Sequence[str]) -> dict[str, Any]:
    """The task: ``gnc-replay run BAG -o UNIT_DIR RUN_ARGS…`` as a child process.

    Runs in a Dask worker (any process: it only needs this package importable). The
    child's output goes to ``UNIT_DIR/batch.log``; its resource use is read from the
    kernel (``wait4``) when it exits.

    Returns:
        :class:`BagOutcome` as a dict (what crosses the scheduler).

    Raises:
        WorkerLost: when the child was killed by a signal it did not ask for (SIGKILL of
            the OOM killer, say): the worker's failure, which Dask retries.
    """
    from gnc_replay.graph.signals import Lifeline

    unit = Path(unit_dir)
    unit.mkdir(parents=True, exist_ok=True)
    _wait_for_directory(unit, LOCK_WAIT_S)
    with (unit / ATTEMPTS_NAME).open("a") as tally:  # one line per task started
        tally.write(f"{time.time():.3f} {_worker_address()}\n")
    cmd = [sys.executable, "-m", "gnc_replay.cli", "run", bag, "-o", str(unit), *run_args]
    lifeline = Lifeline()
    env = {**os.environ, **lifeline.env()}
    started = time.monotonic()
    with (unit / LOG_NAME).open("w") as log:
        proc = subprocess.Popen(
            cmd, stdout=log, stderr=subprocess.STDOUT, env=env, pass_fds=(lifeline.read_fd,)
        )
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.monotonic() - started
    lifeline.close()  # both ends: the read end stayed open here only while the child ran
    code = int(proc.returncode)
    if code < 0:
        raise WorkerLost(f"{bag}: the run was killed by signal {signal.Signals(-code).name}")
    name = Path(unit).name
    manifest: dict[str, Any] = {}
    with contextlib.suppress(OSError, ValueError):
        manifest = json.loads((unit / name / "manifest.json").read_text())
    outcome = BagOutcome(
        bag=bag,
        unit=name,
        code=code,
        status=BAG_CODES.get(code, "stopped"),
        reason="" if code == 0 else _last_line(unit / LOG_NAME),
        wall_s=wall,
        cpu_s=usage.ru_utime + usage.ru_stime,
        peak_rss_mib=usage.ru_maxrss / 1024.0,
        attempts=_attempts(unit),
        worker=_worker_address(),
        manifest=manifest,
    )
    return asdict(outcome)


def _attempts(unit: Path) -> int:
    try:
        return max(1, len((unit / ATTEMPTS_NAME).read_text().splitlines()))
    except OSError:
        return 1


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return ""


@dataclass(frozen=True)
class BatchPlan:
    """What a batch replays.

    Attributes:
        bags: the bags, as given.
        output: OUT (each bag's run writes into ``OUT/<unit>/``).
        run_args: options passed to every ``gnc-replay run``.
        workers: worker processes of the embedded cluster (ignored with a scheduler).
        scheduler: address of an existing Dask scheduler ("" : an embedded LocalCluster).
        retries: retries of a task whose worker failed (not of a bag that failed).
        iru_store: the IRU store the mission step updates ("": no mission step).
        lock_wait_s: how long the mission step waits for another writer of the store.
        iru_config: the mission step's IRU knowledge settings (None: the configured ones).
        iru_overrides: the ``-p iru_calibration:...`` given (kept from the runs, which do not
            start that node; recorded in ``batch.json``).
    """

    bags: tuple[str, ...]
    output: Path
    run_args: tuple[str, ...] = ()
    workers: int = 2
    scheduler: str = ""
    retries: int = 2
    iru_store: str = ""
    lock_wait_s: float = 600.0
    iru_config: IruConfig | None = None
    iru_overrides: tuple[str, ...] = ()

    def units(self) -> list[str]:
        """Each bag's directory name under OUT (unique)."""
        return unique_names([Path(b) for b in self.bags])

    def unit_dirs(self, outcomes: Sequence[BagOutcome]) -> tuple[Path, ...]:
        """The run directories (``OUT/<unit>/<unit>``) of the bags that gave products, in
        the plan's order: the mission step's runs."""
        good = {o.unit for o in outcomes if o.status in ("ok", "partial")}
        return tuple(self.output / u / u for u in self.units() if u in good)


@dataclass(frozen=True)
class BatchResult:
    """Both phases: each bag's outcome (plan order), and the mission step's.

    Attributes:
        outcomes: phase one.
        mission: the mission step's result (None: not run, or it failed).
        mission_error: why the mission step failed ("" when it did not).
    """

    outcomes: list[BagOutcome]
    mission: MissionResult | None = None
    mission_error: str = ""


class Progress:
    """One line on a stream: bags done / running / failed, and the ETA.

    Args:
        total: bags in the batch.
        workers: tasks that can run at once.
        stream: where the line goes (a terminal gets it redrawn in place, anything else
            one line per change).
    """

    def __init__(self, total: int, workers: int, stream: TextIO) -> None:
        self.total, self.workers, self.stream = total, max(1, workers), stream
        self.done = self.failed = 0
        self.started = time.monotonic()
        self._tty = bool(getattr(stream, "isatty", lambda: False)())

    def line(self) -> str:
        """The progress line as it stands."""
        finished = self.done + self.failed
        running = min(self.workers, self.total - finished)
        elapsed = time.monotonic() - self.started
        if finished:
            eta_s = elapsed / finished * (self.total - finished)
            eta = time.strftime("%H:%M:%S", time.gmtime(eta_s))
        else:
            eta = "--:--:--"
        width = 24
        filled = round(width * finished / self.total) if self.total else width
        bar = "#" * filled + "." * (width - filled)
        return (
            f"[batch] [{bar}] {finished}/{self.total} bags: {self.done} done, {running} "
            f"running, {self.failed} failed; ETA {eta}"
        )

    def update(self, ok: bool) -> None:
        """One bag finished (``ok``: exit 0)."""
        if ok:
            self.done += 1
        else:
            self.failed += 1
        self.show()

    def show(self) -> None:
        """Write the line."""
        end = "\r" if self._tty and self.done + self.failed < self.total else "\n"
        self.stream.write(self.line() + end)
        self.stream.flush()


def _client(plan: BatchPlan) -> tuple[Any, Any]:
    """A Dask client on the plan's scheduler, or on an embedded LocalCluster (loopback)."""
    import dask
    from distributed import Client, LocalCluster

    dask.config.set({"distributed.scheduler.allowed-failures": plan.retries})
    if plan.scheduler:
        return Client(plan.scheduler, timeout="30s"), None  # type: ignore[no-untyped-call]
    cluster = LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=plan.workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        memory_limit=0,  # the replays run in the workers' children, not in the workers
        silence_logs=logging.ERROR,  # the progress line says what happens
    )
    return Client(cluster), cluster  # type: ignore[no-untyped-call]


def run_batch(
    plan: BatchPlan,
    stream: TextIO = sys.stderr,
    on_submit: Callable[[Any], None] | None = None,
) -> list[BagOutcome]:
    """Phase one alone (:func:`run_all`'s outcomes; the mission step runs when the plan
    names a store)."""
    return run_all(plan, stream, on_submit).outcomes


def run_all(
    plan: BatchPlan,
    stream: TextIO = sys.stderr,
    on_submit: Callable[[Any], None] | None = None,
    on_phase_one: Callable[[list[BagOutcome]], None] | None = None,
) -> BatchResult:
    """Replay every bag of ``plan`` as one Dask task each, then (with ``plan.iru_store``)
    the mission step on the same cluster.

    Args:
        plan: what to replay.
        stream: where the progress line and the cluster's address go.
        on_submit: called with the client once the tasks are submitted (tests use it to
            kill a worker mid-batch).
        on_phase_one: called with the outcomes once every bag is done, before the mission
            step (tests keep a copy of phase one's products).
    """
    client, cluster = _client(plan)
    try:
        outcomes = _phase_one(plan, client, stream, on_submit)
        if on_phase_one is not None:
            on_phase_one(outcomes)
        if not plan.iru_store:
            return BatchResult(outcomes)
        return _mission(plan, outcomes, client, stream)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _mission(
    plan: BatchPlan, outcomes: list[BagOutcome], client: Any, stream: TextIO
) -> BatchResult:
    """Phase two on ``client``'s workers; a failure is reported, phase one stands."""
    from gnc_replay import mission

    units = plan.unit_dirs(outcomes)
    if not units:
        return BatchResult(outcomes, None, "no bag gave products: no mission step")
    mplan = mission.MissionPlan(units, Path(plan.iru_store), plan.lock_wait_s, plan.iru_config)
    try:
        result = mission.run_mission(mplan, mission.dask_runner(client), stream)
    except GncReplayError as exc:
        stream.write(f"[mission] failed: {exc}\n")
        return BatchResult(outcomes, None, str(exc))
    return BatchResult(outcomes, result)


def _phase_one(
    plan: BatchPlan, client: Any, stream: TextIO, on_submit: Callable[[Any], None] | None
) -> list[BagOutcome]:
    """Every bag as one task; outcomes in the plan's order."""
    from distributed import as_completed

    plan.output.mkdir(parents=True, exist_ok=True)
    units = plan.units()
    link = getattr(client, "dashboard_link", "") if plan.scheduler else ""
    where = plan.scheduler or f"embedded LocalCluster, {plan.workers} worker(s)"
    stream.write(f"[batch] {len(units)} bag(s) on {where}\n")
    if link:
        stream.write(f"[batch] Dask dashboard: {link}\n")
    n_workers = len(client.scheduler_info().get("workers", {})) or plan.workers
    progress = Progress(len(units), n_workers, stream)
    progress.show()
    futures = {}
    for bag, unit in zip(plan.bags, units, strict=True):
        fut = client.submit(
            replay_bag,
            str(bag),
            str(plan.output / unit),
            list(plan.run_args),
            key=f"replay-{unit}",
            retries=plan.retries,
            pure=False,
        )
        futures[fut] = (bag, unit)
    if on_submit is not None:
        on_submit(client)
    outcomes: dict[str, BagOutcome] = {}
    for fut in as_completed(list(futures)):  # type: ignore[no-untyped-call]
        bag, unit = futures[fut]
        outcomes[unit] = _outcome(fut, bag, unit, plan)
        progress.update(outcomes[unit].code == 0)
    return [outcomes[u] for u in units]


def _outcome(fut: Any, bag: str, unit: str, plan: BatchPlan) -> BagOutcome:
    """The future's outcome; a task the workers kept losing becomes status ``lost``."""
    try:
        data = fut.result()
    except Exception as exc:
        return BagOutcome(
            bag=str(bag),
            unit=unit,
            code=1,
            status="lost",
            reason=f"{type(exc).__name__}: {exc}",
            attempts=_attempts(plan.output / unit),
        )
    return BagOutcome(**data)


def exit_code(outcomes: Sequence[BagOutcome], mission_error: str = "") -> int:
    """``run``'s exit codes for a batch: 0 every bag clean (and the mission step, when one
    ran, done); 1 no bag gave products; 3 else (a mission step that failed included)."""
    if not outcomes:
        return 1
    if all(o.status in ("failed", "refused", "lost") for o in outcomes):
        return 1
    if all(o.code == 0 for o in outcomes) and not mission_error:
        return 0
    return 3


def summary_table(outcomes: Sequence[BagOutcome], mission: MissionResult | None = None) -> str:
    """The table printed at the end: one row per bag, then the mission step's rows."""
    rows = [
        f"{'bag':28s} {'status':8s} {'exit':>4s} {'wall s':>8s} {'cpu s':>8s} "
        f"{'peak MiB':>8s} {'tries':>5s}  reason"
    ]
    for o in outcomes:
        rows.append(
            f"{o.unit[:28]:28s} {o.status:8s} {o.code:4d} {o.wall_s:8.1f} {o.cpu_s:8.1f} "
            f"{o.peak_rss_mib:8.1f} {o.attempts:5d}  {o.reason[:100]}"
        )
    if mission is not None:
        from gnc_replay.mission import summary_lines

        rows += summary_lines(mission)
    return "\n".join(rows)


def write_summary(
    plan: BatchPlan,
    outcomes: Sequence[BagOutcome],
    wall_s: float,
    result: BatchResult | None = None,
) -> Path:
    """``OUT/batch.json``: the plan, each bag's outcome, the mission step's, the exit code."""
    error = result.mission_error if result is not None else ""
    mission = result.mission.as_dict() if result is not None and result.mission else None
    doc = {
        "bags": list(plan.bags),
        "run_args": list(plan.run_args),
        "workers": plan.workers,
        "scheduler": plan.scheduler or None,
        "retries": plan.retries,
        "wall_s": wall_s,
        "exit_code": exit_code(outcomes, error),
        "outcomes": [asdict(o) for o in outcomes],
        "iru_store": plan.iru_store or None,
        "iru_overrides": list(plan.iru_overrides),
        "mission": mission,
        "mission_error": error or None,
    }
    path = plan.output / "batch.json"
    path.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    return path


def check_plan(plan: BatchPlan) -> None:
    """Refuse a plan that cannot run (before any cluster starts).

    Raises:
        ConfigError: no bags, a missing bag, fewer than one worker, negative retries.
    """
    if not plan.bags:
        raise ConfigError("no bags given")
    missing = [b for b in plan.bags if not Path(b).exists()]
    if missing:
        raise ConfigError(f"no such bag: {missing[0]}")
    if plan.workers < 1:
        raise ConfigError(f"--workers {plan.workers}: at least 1")
    if plan.retries < 0:
        raise ConfigError(f"--retries {plan.retries}: 0 or more")
    store_dir = Path(plan.iru_store).parent
    if plan.iru_store and store_dir != plan.output and not store_dir.is_dir():
        raise ConfigError(f"--iru-store {plan.iru_store}: its directory does not exist")
