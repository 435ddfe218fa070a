"""Faults across the whole graph: nodes killed and restarted from their
checkpoints, the player dying mid-bag, a disk that refuses to take a product.

Launch-free: ``gnc-replay run`` in a process of its own (real node processes, real
rclpy), SIGKILL sent to the process named in a node's checkpoint; every wait is a poll
with a deadline. The bag is the shortest shipped one with a suspend (Rev 283, 2.1 h).
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnc_replay.core import mekf, reacq
from gnc_replay.core import telemetry as tm
from gnc_replay.errors import CheckpointError
from gnc_replay.io import checkpoint as ckpt
from gnc_replay.testing import poll_until

REPO = Path(__file__).resolve().parents[2]
BAG = REPO / "bags" / "rev283_group_d"
NS = tm.NS_PER_S
#: Rev 283's SID suspend in bag time (its scenario: 300 s after the start, 7647 s long).
SUSPEND = (1499929500 * NS, 1499937147 * NS)


def _run(
    out: Path, *extra: str, preexec: Callable[[], None] | None = None
) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "gnc_replay.cli", "run", str(BAG), "-o", str(out), "--no-plots"]
    return subprocess.Popen(
        [*cmd, *extra],
        cwd=REPO,
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        start_new_session=True,  # its own group: cleaned up by id below if a test fails
        preexec_fn=preexec,  # noqa: PLW1509 (only setrlimit and a signal disposition)
    )


def _state(out: Path, node: str) -> dict[str, Any] | None:
    """The node's committed checkpoint record (None before the first one)."""
    found = ckpt.read_committed(out / BAG.name / "checkpoints" / node)
    return None if found is None else found[1]


def _wait(what: str, cond: Callable[[], Any], proc: subprocess.Popen[str], timeout: float) -> Any:
    return poll_until(what, cond, timeout, proc)


def _finish(proc: subprocess.Popen[str], timeout: float = 150.0) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, err


def _in_suspend(out: Path, node: str, after_ns: int) -> dict[str, Any] | None:
    s = _state(out, node)
    if s is None or s["stamp_ns"] < after_ns:
        return None
    if node == "ekf" and not s["meta"]["filter"]["_in_suspend"]:
        return None
    return s if s["stamp_ns"] < SUSPEND[1] else None


def _products(out: Path) -> dict[str, Any]:
    summary = json.loads((out / BAG.name / "summary.json").read_text())["summary"]
    for product in summary["products"]:
        assert Path(product).is_file(), product
    return dict(summary)


def test_ekf_then_reacquisition_killed_mid_suspend_resume_from_checkpoints(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _run(out, "--processes")
    try:
        first = _wait(
            "an EKF checkpoint 1000 s into the suspend",
            lambda: _in_suspend(out, "ekf", SUSPEND[0] + 1000 * NS),
            proc,
            90,
        )
        os.kill(first["pid"], signal.SIGKILL)
        ekf_dir = out / BAG.name / "checkpoints" / "ekf"
        _wait("the EKF resumed", lambda: ckpt.CheckpointStore(ekf_dir, "ekf").resumes(), proc, 60)
        (resume,) = ckpt.CheckpointStore(ekf_dir, "ekf").resumes()
        victim = _wait(
            "a reacquisition checkpoint 600 s after the EKF resumed, still in the suspend",
            lambda: _in_suspend(out, "reacquisition", resume.resume_ns + 600 * NS),
            proc,
            60,
        )
        assert _in_suspend(out, "ekf", 0) is not None, "the EKF is still inside the suspend"
        os.kill(victim["pid"], signal.SIGKILL)
    finally:
        code, err = _finish(proc)
    assert code == 3, err[-3000:]
    last = err.strip().splitlines()[-1]
    assert "input damaged or partial" in last and "node process ekf died" in last, last
    assert "killed by SIGKILL" in last
    # The state each node resumed from was at most one checkpoint period plus what was in
    # flight (32 s of 1 Hz packets) before the kill.
    assert resume.checkpoint_ns == first["stamp_ns"] or resume.checkpoint_ns > first["stamp_ns"]
    assert 0 < resume.resume_ns - resume.checkpoint_ns < 60 * NS

    manifest = json.loads((out / BAG.name / "manifest.json").read_text())
    gaps = {i["node"]: i for i in manifest["interruptions"] if "lost_from_ns" in i}
    assert set(gaps) == {"ekf", "reacquisition"}, manifest["interruptions"]
    for gap in gaps.values():
        assert SUSPEND[0] < gap["lost_from_ns"] < gap["lost_to_ns"] < SUSPEND[1]
    died = [i for i in manifest["interruptions"] if "exit" in i]
    assert [d["node"] for d in died] == ["ekf", "reacquisition"]
    summary = _products(out)
    problems = "\n".join(summary["problems"])
    assert "ekf resumed from its checkpoint: bag time [" in problems
    # What the restarted nodes never processed is counted by the accounting (not hidden).
    assert any("/iru/rates" in p and "ekf" in p for p in summary["problems"]), problems
    assert any("/iru/rates" in p and "reacquisition" in p for p in summary["problems"]), problems

    # The suspend is still back-corrected: the EKF bridged its gap through the suspend
    # and reported the reacquisition; the reacquisition node kept its history so far, and
    # its own lost IRU interval is left out of the bias it removes (reacq.propagation_bias):
    # 0.31 mrad RMS, as without a kill (uncorrected 0.97 mrad; the per-suspend level of the
    # one-instrument truth, test_reacq_accuracy.py; docs/failures.md).
    assert len(summary["suspends"]) == 1, summary["suspends"]  # (a flake once: say which)
    (suspend,) = summary["suspends"]
    assert suspend["suspend_ended"] is True
    assert suspend["rev"] == "rev283"
    assert suspend["corrected_rms_rad"] < 0.42 * suspend["uncorrected_rms_rad"], suspend
    report = json.loads((out / BAG.name / "attitude" / "rev283.json").read_text())
    (hole,) = report["interruptions"]
    assert hole["lost_from_ns"] == gaps["reacquisition"]["lost_from_ns"]


def test_player_killed_mid_bag_partial_products_marked(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _run(out, "--processes")
    try:
        _wait(
            "an EKF checkpoint 2000 s into the suspend",
            lambda: _in_suspend(out, "ekf", SUSPEND[0] + 2000 * NS),
            proc,
            90,
        )
        (player,) = _children(proc.pid, "gnc_replay.graph.processes")
        os.kill(player, signal.SIGKILL)
    finally:
        code, err = _finish(proc)
    assert code == 3, err[-3000:]
    last = err.strip().splitlines()[-1]
    assert "the player process died mid-bag (killed by SIGKILL)" in last, last
    summary = _products(out)
    (suspend,) = summary["suspends"]
    assert suspend["suspend_ended"] is False  # flushed as it stood: prior-only correction
    assert SUSPEND[0] - 10 * NS <= suspend["start"] * NS < SUSPEND[1]  # from its anchor
    assert suspend["end"] * NS < SUSPEND[1]
    manifest = json.loads((out / BAG.name / "manifest.json").read_text())
    assert [i["node"] for i in manifest["interruptions"]] == ["player"]


def test_file_size_limit_fails_at_the_first_write_and_keeps_the_rest(tmp_path: Path) -> None:
    """A 'disk full' without root: RLIMIT_FSIZE in the run's process, SIGXFSZ ignored, so
    a write past 128 KiB fails with EFBIG. The suspend's C-kernel (~250 KB) is the first
    product over it: it must be reported and leave no partial file; the small products
    (manifest, summary) are still written whole."""
    limit = 128 * 1024

    def cap() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    out = tmp_path / "out"
    code, err = _finish(_run(out, preexec=cap))
    assert code == 3, err[-3000:]
    last = err.strip().splitlines()[-1]
    assert "reacquisition.output_failed" in last and "rev283" in last, last
    assert "File too large" in err or "EFBIG" in err or "Errno 27" in err, err[-2000:]
    summary = _products(out)
    assert summary["suspends"] == []
    assert not list((out / BAG.name / "attitude").glob("rev283.*")), "no half-written product"
    json.loads((out / BAG.name / "manifest.json").read_text())


def _children(pid: int, needle: str) -> list[int]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmdline = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if int(fields[1]) == pid and needle in cmdline:
            found.append(int(stat.parent.name))
    return found


# --- the checkpoint format and the cores' state round trips (no ROS) --------------------


def test_checkpoint_store_atomic_versioned_incremental(tmp_path: Path) -> None:
    store = ckpt.CheckpointStore(tmp_path / "n", "node", compact_every=3)
    store.save(10, {"a": 1}, {"t": np.arange(3)})
    for k in range(4):
        store.save(11 + k, {"a": 2 + k}, {"t": np.arange(3 + k, 4 + k)}, full=False)
    back = ckpt.CheckpointStore(tmp_path / "n", "node").load()
    assert back.stamp_ns == 14 and back.meta == {"a": 5} and back.pid == os.getpid()
    assert back.arrays["t"].tolist() == [0, 1, 2, 3, 4, 5, 6]
    assert len(list((tmp_path / "n").glob("seg-*.bin"))) == 5
    store.save(20, {"a": 9}, {"t": np.arange(2)})  # full: the chain is replaced
    names = sorted(p.name for p in (tmp_path / "n").iterdir())
    assert names == ["seg-000006.bin", "state-000006.json"]  # no rename onto a file: a new name
    with pytest.raises(CheckpointError, match="checkpoint of node 'node'"):
        ckpt.CheckpointStore(tmp_path / "n", "other").load()
    record = json.loads((tmp_path / "n" / "state-000006.json").read_text())
    record["version"] = 99
    (tmp_path / "n" / "state-000006.json").write_text(json.dumps(record))
    with pytest.raises(CheckpointError, match="version 99"):
        store.load()
    with pytest.raises(CheckpointError, match="not numeric"):
        store.save(1, {}, {"o": np.array([object()])})


def test_checkpoint_segments_round_trip_and_reject_damage(tmp_path: Path) -> None:
    arrays = {
        "f": np.arange(12.0).reshape(3, 4) * 1e-9,
        "i": np.array([2**62, -1, 0], dtype=np.int64),
        "b": np.array([True, False, True]),
        "u": np.zeros((0, 3), dtype=np.uint8),
        "s": np.float64(7.5),
    }
    data = ckpt.encode_segment(arrays)
    back = ckpt.decode_segment(data)
    assert list(back) == list(arrays)
    for k, v in arrays.items():
        assert back[k].dtype == np.asarray(v).dtype and back[k].shape == np.shape(v)
        np.testing.assert_array_equal(back[k], v)
    back["f"][0, 0] = 1.0  # writable copies, not views of the file's bytes
    for damaged in (
        data[:-3],
        data[:20],
        b"GNCSEG1\n" + data[8:],
        data.replace(b"[3,4]", b"[4,4]"),
    ):
        with pytest.raises(ValueError):
            ckpt.decode_segment(damaged)


def test_checkpoint_store_removes_segments_no_commit_names(tmp_path: Path) -> None:
    store = ckpt.CheckpointStore(tmp_path / "n", "node")
    store.save(1, {}, {"t": np.arange(2)})
    (tmp_path / "n" / "seg-000007.bin").write_bytes(b"half a segment of a killed writer")
    again = ckpt.CheckpointStore(tmp_path / "n", "node")
    assert again.load().arrays["t"].tolist() == [0, 1]
    again.save(2, {}, {"t": np.arange(3)})
    names = sorted(p.name for p in (tmp_path / "n").iterdir())
    assert names == ["seg-000008.bin", "state-000008.json"]
    (tmp_path / "n" / "seg-000008.bin").write_bytes(b"damaged")
    with pytest.raises(CheckpointError, match="damaged segment"):
        ckpt.CheckpointStore(tmp_path / "n", "node").load()


def test_checkpoint_reader_takes_the_newest_commit_even_while_one_is_written(
    tmp_path: Path,
) -> None:
    d = tmp_path / "n"
    store = ckpt.CheckpointStore(d, "node")
    store.save(1, {"a": 1}, {"t": np.arange(2)})
    first = (d / "state-000001.json").read_bytes()
    store.save(2, {"a": 2}, {"t": np.arange(3)})
    assert not (d / "state-000001.json").exists(), "a commit removes the record before it"
    (d / "state-000001.json").write_bytes(first)  # a writer killed before removing it
    found = ckpt.read_committed(d)
    assert found is not None and found[0].name == "state-000002.json"
    again = ckpt.CheckpointStore(d, "node")
    assert again.load().meta == {"a": 2}
    again.save(3, {"a": 3}, {"t": np.arange(1)})
    assert sorted(p.name for p in d.iterdir()) == ["seg-000003.bin", "state-000003.json"]

    seen: list[int] = []
    stop = threading.Event()

    def read() -> None:
        while not stop.is_set():
            got = ckpt.read_committed(d)
            seen.append(-1 if got is None else int(got[1]["stamp_ns"]))

    reader = threading.Thread(target=read)
    reader.start()
    try:
        for k in range(4, 400):
            again.save(k, {"a": k}, {"t": np.arange(2)}, full=k % 5 == 0)
    finally:
        stop.set()
        reader.join()
    assert seen and -1 not in seen, "a reader found no commit while one was being replaced"
    assert seen == sorted(seen)
    assert ckpt.CheckpointStore(d, "node").load().meta == {"a": 399}


def _synthetic(n_s: int) -> tuple[tm.IruSamples, list[tm.SruFix]]:
    """A slow roll about +Z at 8 Hz with 1 Hz fixes and a suspend over [200, 900) s."""
    dt = 0.125
    k = np.arange(1, int(n_s / dt) + 1)
    stamps = (k * dt * NS).astype(np.int64) + 10**18
    rate = np.tile([1e-5, -2e-5, 3e-4], (k.size, 1))
    iru = tm.IruSamples(stamps, rate, rate * dt, dt)
    q0 = np.array([0.0, 0.0, 0.0, 1.0])
    fixes = []
    for t in range(1, n_s):
        angle = 3e-4 * t  # the same roll, sign as v_body = R(q) v_J2000 under +Z rate
        q = np.array([0.0, 0.0, -np.sin(angle / 2), np.cos(angle / 2)])
        state = tm.SidState.SUSPENDED if 200 <= t < 900 else tm.SidState.TRACKING
        valid = state == tm.SidState.TRACKING
        sig = np.array([1e-4, 2e-5, 2e-5])
        fixes.append(tm.SruFix(10**18 + t * NS, state, valid, q if valid else q0, sig))
    return iru, fixes


def test_mekf_state_round_trip_continues_identically() -> None:
    iru, fixes = _synthetic(1200)
    half = int(np.searchsorted(iru.stamp_ns, 10**18 + 500 * NS))
    cut = int(iru.stamp_ns[half - 1])
    a = mekf.Mekf(mekf.MekfConfig())
    a.run(mekf.slice_samples(iru, 0, half), [f for f in fixes if f.stamp_ns <= cut])
    assert a.mode == mekf.FilterMode.GYRO_ONLY and a.pending == 0
    meta, arrays = a.export_state()
    b = mekf.Mekf(mekf.MekfConfig())
    b.import_state(json.loads(json.dumps(meta)), arrays)  # through JSON, as on disk
    rest = [f for f in fixes if f.stamp_ns > cut]
    ra = a.run(mekf.slice_samples(iru, half, len(iru)), rest)
    rb = b.run(mekf.slice_samples(iru, half, len(iru)), rest)
    assert len(ra.reacquisitions) == len(rb.reacquisitions) == 1
    np.testing.assert_array_equal(ra.reacquisitions[0].error_body, rb.reacquisitions[0].error_body)
    np.testing.assert_array_equal(ra.estimates[-1].covariance, rb.estimates[-1].covariance)
    np.testing.assert_array_equal(ra.estimates[-1].quaternion, rb.estimates[-1].quaternion)


def test_reacq_state_increments_rebuild_the_pipeline() -> None:
    rng = np.random.default_rng(3)
    pipe = reacq.ReacqPipeline(reacq.ReacqConfig.from_mapping({}))
    exports = []
    newest = None
    for k in range(5):
        t0 = k * 100 * NS
        for j in range(10):
            q = rng.normal(size=4)
            pipe.add_history(t0 + j * 10 * NS, q / np.linalg.norm(q), True)
        pipe.add_iru(t0 + np.arange(1, 101) * NS, rng.normal(scale=1e-4, size=(100, 3)))
        pipe.add_fix(t0 + 5 * NS, True, [0, 0, 0, 1], [1e-4, 2e-5, 2e-5])
        meta, arrays = pipe.export_state(newest)
        exports.append(arrays)
        newest = meta["newest_ns"]
    joined = {k: np.concatenate([e[k] for e in exports]) for k in exports[0]}
    again = reacq.ReacqPipeline(reacq.ReacqConfig.from_mapping({}))
    again.import_state(meta, joined)
    full_meta, full = pipe.export_state()
    back_meta, back = again.export_state()
    assert back_meta == full_meta
    for key in full:
        np.testing.assert_array_equal(back[key], full[key])
