"""``gnc-replay batch`` on a two-worker ``LocalCluster``: phase one is serial ``run``, the
mission step is the serial mission step.

One batch of four bags serves every assertion: the clean corpus bag (its worker is
killed while its run is under way: the task is retried elsewhere), the same bag under
another name, an empty bag (the bag's own failure: reported, never retried) and the base
scenario a month later (``later``, simulated here: a second suspend). Phase one's products
(copied before the mission step) are compared with a serial ``gnc-replay run`` of the bag
alone, byte for byte with timings, paths and domain ids taken out
(``tools/products_digest.py``'s digest); the mission step's (on the cluster) with the same
step run serially on another copy of phase one.
"""

from __future__ import annotations

import fcntl
import importlib.util
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from gnc_replay import batch, mission
from gnc_replay.core import iru
from gnc_replay.errors import StoreError
from gnc_replay.io import ck, refit_input
from gnc_replay.io.iru_store import IruStore
from gnc_replay.testing import poll_until

pytestmark = [pytest.mark.ros, pytest.mark.timeout(900)]

TOP = Path(__file__).resolve().parents[2]
CORPUS = TOP / "test" / "data" / "bad"
RUN_ID = "batchtest"


def _digest_module() -> Any:
    spec = importlib.util.spec_from_file_location(
        "products_digest", TOP / "tools" / "products_digest.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _kill_worker_of(unit_dir: Path, deadline_s: float = 300.0) -> Any:
    """``on_submit``: SIGKILL the worker whose task for ``unit_dir`` has started its run."""

    def kill(client: Any) -> None:
        tally = unit_dir / batch.ATTEMPTS_NAME
        log = unit_dir / batch.LOG_NAME
        poll_until(
            "the task starting its run",
            lambda: tally.exists() and log.exists() and log.stat().st_size > 0,
            deadline_s,
            interval=0.1,
        )
        address = tally.read_text().split()[1]
        pid = client.run(os.getpid, workers=[address])[address]
        os.kill(pid, signal.SIGKILL)

    return kill


GOOD = ("clean", "twin")
#: the bags of the mission step (plan order)
REFITTED = ("clean", "twin", "later")


def _later_bag(path: Path) -> None:
    """The corpus' base scenario a month later: another suspend (another information id)."""
    sys.path.insert(0, str(CORPUS))
    try:
        import make_corpus
    finally:
        sys.path.remove(str(CORPUS))
    from gnc_replay.sim import bagout, scenario, simulate

    text = make_corpus.BASE_SCENARIO.replace("2017-05-15T19:00:00Z", "2017-06-15T19:00:00Z")
    scn = scenario.parse(yaml.safe_load(text), text, "later", "test_batch.py")
    bagout.write(simulate.run(scn), path, "mcap")


def _serial(bag: Path, root: Path) -> subprocess.CompletedProcess[str]:
    """``gnc-replay run BAG`` alone, into ``root/<bag>``."""
    cmd = [sys.executable, "-m", "gnc_replay.cli", "run", str(bag), "-o", str(root / bag.name)]
    return subprocess.run(
        [*cmd, "--no-plots"], capture_output=True, text=True, timeout=600, check=False
    )


@pytest.fixture(scope="module")
def batch_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    root = tmp_path_factory.mktemp("batch")
    bags = root / "bags"
    bags.mkdir()
    shutil.copytree(CORPUS / "clean", bags / "clean")
    shutil.copytree(CORPUS / "clean", bags / "twin")
    shutil.copytree(CORPUS / "empty", bags / "empty")
    _later_bag(bags / "later")
    mp = pytest.MonkeyPatch()
    mp.setenv("GNC_REPLAY_RUN_ID", RUN_ID)  # the workers inherit it: plots compare too
    plan = batch.BatchPlan(
        bags=tuple(str(bags / n) for n in ("clean", "twin", "empty", "later")),
        output=root / "out",
        run_args=("--no-plots",),
        workers=2,
        retries=2,
        iru_store=str(root / "out" / "iru_store.json"),
    )
    progress = io.StringIO()
    digest = _digest_module().digest
    phase_one: dict[str, dict[str, str]] = {}

    def keep_phase_one(_: list[batch.BagOutcome]) -> None:
        phase_one.update({u: digest(root / "out" / u / u) for u in REFITTED})
        shutil.copytree(root / "out", root / "phase1")

    try:
        result = batch.run_all(
            plan,
            progress,
            on_submit=_kill_worker_of(root / "out" / "clean"),
            on_phase_one=keep_phase_one,
        )
        with ThreadPoolExecutor(max_workers=2) as pool:
            serial = dict(
                zip(GOOD, pool.map(lambda n: _serial(bags / n, root / "serial"), GOOD), strict=True)
            )
    finally:
        mp.undo()
    outcomes = result.outcomes
    # the serial step on phase one's products at the same paths (so nothing but the
    # step can differ): the cluster's moved aside, phase one's copy put back
    on_dask = {u: digest(root / "out" / u / u) for u in REFITTED}
    dask_store = (root / "out" / "iru_store.json").read_bytes()
    shutil.move(root / "out", root / "out_dask")
    shutil.copytree(root / "phase1", root / "out")
    assert [u.name for u in plan.unit_dirs(outcomes)] == list(REFITTED)
    serial_plan = mission.MissionPlan(plan.unit_dirs(outcomes), Path(plan.iru_store))
    serial_mission = mission.run_mission(serial_plan, stream=io.StringIO())
    yield {
        "phase_one": phase_one,
        "on_dask": on_dask,
        "dask_store": dask_store,
        "plan": plan,
        "result": result,
        "serial_mission": serial_mission,
        "outcomes": {o.unit: o for o in outcomes},
        "order": [o.unit for o in outcomes],
        "progress": progress.getvalue(),
        "serial": serial,
        "root": root,
    }


def test_phase_one_equals_serial_run_byte_for_byte(batch_run: dict[str, Any]) -> None:
    digest = _digest_module().digest
    root = batch_run["root"]
    for unit in GOOD:
        serial = batch_run["serial"][unit]
        assert serial.returncode == 0, serial.stderr[-2000:]
        ref = digest(root / "serial" / unit / unit)
        assert len(ref) > 5
        assert batch_run["phase_one"][unit] == ref, unit
        assert "attitude/s1.refit.bin" in ref and "attitude/iru_evidence.store" in ref


def test_the_mission_step_equals_the_serial_one_byte_for_byte(batch_run: dict[str, Any]) -> None:
    digest = _digest_module().digest
    root, result = batch_run["root"], batch_run["result"]
    assert result.mission_error == "" and result.mission is not None
    done, serial = result.mission, batch_run["serial_mission"]
    assert [(d.unit, d.ck) for d in done.refits] == [(u, "s1.v2.bc") for u in REFITTED]
    assert [(d.unit, d.ck, d.changes) for d in serial.refits] == [
        (d.unit, d.ck, d.changes) for d in done.refits
    ]
    for unit in REFITTED:
        after = batch_run["on_dask"][unit]
        assert after == digest(root / "out" / unit / unit), unit
        assert after != batch_run["phase_one"][unit], unit
    assert batch_run["dask_store"] == (root / "out" / "iru_store.json").read_bytes()
    # clean and twin hold the same suspend: one item; later's is the other
    assert (done.revision, done.evidence, done.merged, done.suspends) == (1, 2, 3, 3)


def test_the_new_version_is_published_and_loaded_last(batch_run: dict[str, Any]) -> None:
    unit = batch_run["root"] / "out" / "later" / "later"
    attitude = unit / "attitude"
    report = json.loads((attitude / "s1.v2.json").read_text())
    assert report["version"] == 2 and report["versions"] == ["s1.bc", "s1.v2.bc"]
    assert report["gyro_prior"]["source"] == "iru_calibration"
    assert report["gyro_prior"]["excluded"].startswith("suspend@")
    assert b"changes: version 2: refit against the" in (attitude / "s1.v2.bc").read_bytes()
    kernels = (attitude / "gnc_replay.tm").read_text()
    assert kernels.index("s1.bc'") < kernels.index("s1.v2.bc'") < kernels.index("history.bc'")
    manifest = json.loads((unit / "manifest.json").read_text())
    assert manifest["mission"]["refits"][0]["ck"] == "s1.v2.bc"
    assert "attitude/s1.v2.bc" in manifest["created"]
    # history.bc's corrected piece is the new version's
    t_hist, q_hist, _ = ck.read_csv(attitude / "history.csv")
    t_new, q_new, _ = ck.read_csv(attitude / "s1.v2.csv")
    k = int(np.searchsorted(t_hist, t_new[0]))
    assert q_hist[k : k + len(q_new)].tolist() == q_new.tolist()
    # the refit input rebuilds the product the node held, to the bit
    inp = refit_input.read(attitude / "s1.refit.bin")
    assert inp.version == 2
    assert inp.product().corrected.attitude.tolist() == q_new.tolist()
    assert inp.product().corrected.stamp_ns.tolist() == t_new.tolist()


def test_a_second_mission_step_refits_nothing(batch_run: dict[str, Any]) -> None:
    out = batch_run["root"] / "out"
    batch.write_summary(
        batch_run["plan"], list(batch_run["outcomes"].values()), 1.0, batch_run["result"]
    )
    before = _digest_module().digest(out)
    proc = subprocess.run(
        [sys.executable, "-m", "gnc_replay.cli", "mission", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "0 of 3 suspend(s) refitted" in proc.stdout
    after = _digest_module().digest(out)
    assert {k: v for k, v in after.items() if k != "batch.json"} == {
        k: v for k, v in before.items() if k != "batch.json"
    }


def test_the_store_is_locked_while_the_mission_step_writes_it(tmp_path: Path) -> None:
    path = tmp_path / "iru_store.json"
    seen: list[str] = []

    def second_writer(held: IruStore) -> None:  # the step holds the lock from here on
        fd = os.open(held.lock_path, os.O_RDWR)
        try:
            with pytest.raises(BlockingIOError):
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        finally:
            os.close(fd)
        item = iru.Evidence("other", 1, np.eye(9), np.zeros(9))
        waiter = threading.Thread(target=IruStore(path).merge, args=([item],))
        waiter.start()
        waiter.join(0.5)
        seen.append("waited" if waiter.is_alive() else "did not wait")
        threads.append(waiter)

    threads: list[threading.Thread] = []
    mission.run_mission(
        mission.MissionPlan((), path), stream=io.StringIO(), on_locked=second_writer
    )
    threads[0].join(60)
    assert seen == ["waited"] and not threads[0].is_alive()
    assert [e.source_id for e in IruStore(path).load()] == ["other"]  # after the step's
    fd = os.open(IruStore(path).lock_path, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)  # another writer holds it: the step is refused
        lines = io.StringIO()
        with pytest.raises(StoreError) as exc:
            mission.run_mission(mission.MissionPlan((), path, lock_wait_s=0), stream=lines)
    finally:
        os.close(fd)
    assert f"IRU store {path} is being written by another process" in str(exc.value)
    assert "stayed locked for 0 s: nothing read or written" in str(exc.value)
    assert "waiting up to 0 s" in lines.getvalue()


def test_a_killed_worker_is_retried_and_a_failing_bag_is_not(batch_run: dict[str, Any]) -> None:
    out = batch_run["outcomes"]
    assert batch_run["order"] == ["clean", "twin", "empty", "later"]
    assert out["clean"].status == "ok" and out["clean"].code == 0
    assert out["clean"].attempts == 2  # the killed worker's task ran again
    assert out["twin"].status == "ok" and out["twin"].attempts == 1
    empty = out["empty"]
    assert (empty.status, empty.code, empty.attempts) == ("failed", 1, 1)
    assert "nothing useful could be produced" in empty.reason
    assert batch.exit_code(list(out.values())) == 3
    for o in out.values():
        assert o.peak_rss_mib > 10 and o.wall_s > 0, o
    assert not out["clean"].manifest["partial"]


def test_progress_and_summary(batch_run: dict[str, Any]) -> None:
    text = batch_run["progress"]
    assert "embedded LocalCluster, 2 worker(s)" in text
    batch_lines = [ln for ln in text.splitlines() if ln.startswith("[batch]")]
    assert batch_lines[-1].startswith("[batch] [####")  # the bar's last, then the mission's
    assert "4/4 bags: 3 done, 0 running, 1 failed" in text
    assert "[mission] IRU store" in text and "3 of 3 suspend(s) to refit" in text
    outcomes = list(batch_run["outcomes"].values())
    result = batch_run["result"]
    path = batch.write_summary(batch_run["plan"], outcomes, 1.0, result)
    doc = json.loads(path.read_text())
    assert doc["exit_code"] == 3 and len(doc["outcomes"]) == 4
    assert len(doc["mission"]["refits"]) == 3 and doc["mission_error"] is None
    table = batch.summary_table(outcomes, result.mission)
    assert "empty" in table and "failed" in table
    assert "3 of 3 suspend(s) refitted" in table
    assert "later" in table.splitlines()[-1] and "versions s1.v2.bc" in table.splitlines()[-1]


def test_the_verb_refuses_a_missing_bag(tmp_path: Path) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "gnc_replay.cli",
            "batch",
            str(tmp_path / "nope"),
            "-o",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2
    assert (
        proc.stderr.strip().splitlines()[-1]
        == f"gnc-replay batch: no such bag: {tmp_path / 'nope'}"
    )


def test_the_store_takes_every_run_in_the_plan_order(tmp_path: Path) -> None:
    """The EKF's calibration segments and the suspends' items of every run; an id two runs
    hold differently is the later run's in the plan (never the first task to finish)."""

    def item(source: str, value: float, kind: str = iru.KIND_SUSPEND) -> iru.Evidence:
        return iru.Evidence(source, 10, np.eye(9) * value, np.full(9, value), kind)

    runs = {}
    for name, items in (
        ("a", [item("ekf-calibration-1", 1.0, iru.KIND_EKF), item("suspend@5", 2.0)]),
        ("b", [item("suspend@5", 3.0)]),
    ):
        (tmp_path / name / "attitude").mkdir(parents=True)
        IruStore(tmp_path / name / "attitude" / "iru_evidence.store").write_all(items)
        runs[name] = tmp_path / name
    for order, kept in ((("a", "b"), 3.0), (("b", "a"), 2.0)):
        store = tmp_path / f"store-{''.join(order)}.json"
        plan = mission.MissionPlan(tuple(runs[n] for n in order), store)
        result = mission.run_mission(plan, stream=io.StringIO())
        assert (result.merged, result.evidence, result.refits) == (3, 2, ())
        held = {e.source_id: e for e in IruStore(store).load()}
        assert held["ekf-calibration-1"].kind == iru.KIND_EKF
        assert held["suspend@5"].vector[0] == kept
