"""Hostile signals, concurrent runs and files (issue 21 items 5, 6 and 7), through the CLI.

Every case is a ``gnc-replay run`` subprocess of the hostile corpus's clean bag
(``test/data/bad/clean``, 330 s of bag time) at ``-r 10``, so that a signal lands mid-bag:
each is sent once the player has reported progress on stderr (waits on output with
deadlines, no sleeps). Verdicts: the documented exit code (130 / 143 / 129), the products
so far with the manifest marked partial, the summary, one line naming the signal; no
orphan process, no foreign checkpoint resumed, no file outside OUTDIR touched.
"""

from __future__ import annotations

import json
import os
import queue
import re
import select
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import pytest
from test_hostile_input import CORPUS

from gnc_replay.io import checkpoint as ckpt

CLEAN = CORPUS / "clean"
pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]


class Running:
    """A ``gnc-replay run`` subprocess whose stderr is read line by line as it comes."""

    def __init__(self, *args: str | Path, cwd: Path | None = None, session: bool = True) -> None:
        cmd = [sys.executable, "-m", "gnc_replay.cli", "run", *map(str, args)]
        self.proc = subprocess.Popen(
            cmd,
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=session,  # its own group: a Ctrl-C to it reaches nothing else
        )
        self.lines: list[str] = []
        self._new: queue.Queue[str | None] = queue.Queue()
        self.stdout = ""
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=self._read_stdout, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))
            self._new.put(line)
        self._new.put(None)

    def _read_stdout(self) -> None:
        assert self.proc.stdout is not None
        self.stdout = self.proc.stdout.read()

    def wait_for(self, pattern: str, timeout: float = 90.0) -> str:
        """The first stderr line matching ``pattern`` (fails after ``timeout`` s)."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        seen = 0
        while True:
            for line in self.lines[seen:]:
                if rx.search(line):
                    return line
            seen = len(self.lines)
            left = deadline - time.monotonic()
            try:
                if left <= 0 or self._new.get(timeout=left) is None:
                    for line in self.lines[seen:]:
                        if rx.search(line):
                            return line
                    pytest.fail(f"no {pattern!r} on stderr; it said:\n{self.stderr[-3000:]}")
            except queue.Empty:
                pytest.fail(f"no {pattern!r} within {timeout} s:\n{self.stderr[-3000:]}")

    def progress(self) -> None:
        """Wait until the player has played something (its progress line)."""
        self.wait_for(r"^\[player\] .*%", timeout=120)

    def finish(self, timeout: float = 120.0) -> int:
        code = self.proc.wait(timeout=timeout)
        self._new.put(None)
        return code

    @property
    def stderr(self) -> str:
        return "\n".join(self.lines)

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


@contextmanager
def running(*args: str | Path, **kw: Any) -> Iterator[Running]:
    r = Running(*args, **kw)
    try:
        yield r
    finally:
        r.kill()


def _manifest(unit: Path) -> dict[str, Any]:
    return dict(json.loads((unit / "manifest.json").read_text()))


def _children(pid: int) -> list[int]:
    """The child processes of ``pid`` (from /proc)."""
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with suppress(OSError):
            found += [int(c) for c in (task / "children").read_text().split()]
    return found


def _cmdline(pid: int) -> str:
    """A process's command line (its tail: the node and its parameters), '' once gone."""
    with suppress(OSError):
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()[-160:]
    return ""


def _gone_within(pids: list[int], timeout: float) -> list[int]:
    """Wait (on pidfds, with a deadline) until every process of ``pids`` has ended; returns
    those still running at the deadline."""
    fds: dict[int, int] = {}
    for pid in pids:
        try:
            fds[os.pidfd_open(pid)] = pid
        except ProcessLookupError:
            continue
    deadline = time.monotonic() + timeout
    try:
        while fds and (left := deadline - time.monotonic()) > 0:
            ready, _, _ = select.select(list(fds), [], [], left)
            for fd in ready:
                os.close(fd)
                del fds[fd]
        return sorted(fds.values())
    finally:
        for fd in fds:
            os.close(fd)


def _assert_stopped_with_partial_products(
    r: Running, code: int, sig: signal.Signals, out: Path
) -> None:
    assert code == 128 + sig, r.stderr[-3000:]
    assert "Traceback" not in r.stderr and "terminate called" not in r.stderr
    assert f"interrupted ({sig.name})" in r.lines[-1] and f"exit {128 + sig}" in r.lines[-1]
    manifest = _manifest(out / "clean")
    assert manifest["partial"] is True and manifest["interrupted"] == sig.name
    assert any(s.startswith(f"interrupted by {sig.name} at bag time") for s in manifest["skipped"])
    assert "manifest.json" in manifest["created"] and len(manifest["run_id"]) == 12
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] == sig.name and summary["partial"] is True
    assert [b["name"] for b in summary["bags"]] == ["clean"]
    assert json.loads((out / "clean" / "summary.json").read_text())["partial"] is True
    assert "products:" in r.stdout  # the tables of what was done


def test_in_process_run_stops_on_sigint_sigterm_sighup_with_partial_products(
    tmp_path: Path,
) -> None:
    """Item 5: three runs at once, one signal each, sent once the player reports progress."""
    sigs = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    runs = {s: Running(CLEAN, "-o", tmp_path / s.name, "-r", "10", "--no-plots") for s in sigs}
    try:
        for s, r in runs.items():
            r.progress()
            r.proc.send_signal(s)
        for s, r in runs.items():
            _assert_stopped_with_partial_products(r, r.finish(), s, tmp_path / s.name)
            assert any(f"clean: interrupted by {s.name}" in line for line in r.lines)
    finally:
        for r in runs.values():
            r.kill()


def test_processes_ctrl_c_is_no_death_and_the_outdir_is_locked(tmp_path: Path) -> None:
    """Items 5 and 6: a terminal's Ctrl-C (SIGINT to the whole group) stops a --processes
    run in order, no node reported dead or restarted; meanwhile a second run into the same
    OUTDIR is refused, naming the holder."""
    out = tmp_path / "out"
    with running(CLEAN, "-o", out, "-r", "10", "--no-plots", "--processes") as r:
        r.progress()
        second = subprocess.run(
            [sys.executable, "-m", "gnc_replay.cli", "run", str(CLEAN), "-o", str(out)],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert second.returncode == 1, second.stderr
        last = second.stderr.strip().splitlines()[-1]
        assert f"{out} is in use by another gnc-replay run (pid {r.proc.pid} on host" in last
        assert re.search(r"since \d{4}-\d\d-\d\dT.*, run [0-9a-f]{12}\)", last), last
        os.killpg(r.proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        code = r.finish()
        _assert_stopped_with_partial_products(r, code, signal.SIGINT, out)
        assert "died" not in r.stderr and "restarted" not in r.stderr, r.stderr[-3000:]


def test_processes_parent_killed_leaves_no_orphan_and_no_checkpoint_is_resumed(
    tmp_path: Path,
) -> None:
    """Item 6: SIGKILL of a --processes run: every node process ends within seconds; the
    rerun into the same OUTDIR resumes nothing and removes the killed run's files only."""
    out = tmp_path / "out"
    mine = out / "clean" / "attitude" / "my_notes.txt"
    mine.parent.mkdir(parents=True)
    mine.write_text("the user's")
    with running(CLEAN, "-o", out, "-r", "10", "--no-plots", "--processes") as r:
        r.progress()
        r.wait_for(r"^\[player\] \S+\s+(?:[5-9]|\d\d)\.\d%")  # past the first checkpoint
        kids = _children(r.proc.pid)
        assert len(kids) == 4, kids  # three nodes and the player
        names = {k: _cmdline(k) for k in kids}
        os.kill(r.proc.pid, signal.SIGKILL)
        r.finish()
        left = _gone_within(kids, 30.0)
        assert left == [], f"orphan node processes still running: {[names[k] for k in left]}"
    found = ckpt.read_committed(out / "clean" / "checkpoints" / "ekf")
    assert found is not None, "the killed run left no EKF checkpoint"
    killed = found[1]
    with running(CLEAN, "-o", out, "--no-plots", "--processes") as again:
        assert again.finish(240) == 0, again.stderr[-3000:]
    assert "resumed" not in again.stderr, again.stderr[-3000:]
    manifest = _manifest(out / "clean")
    assert manifest["run_id"] != killed["run_id"] and manifest["partial"] is False
    assert mine.read_text() == "the user's"
    assert not list((out / "clean" / "attitude").glob("unended-*"))  # the killed run's


def test_dot_dot_bag_writes_only_inside_outdir_and_head_ends_quietly(tmp_path: Path) -> None:
    """Item 7: ``cd bag/sub; gnc-replay run .. -o X/runout | head -n 0`` names the products
    after the bag, leaves the user's X/attitude, X/dv, X/plots alone, and a reader that
    goes early (head) ends no run in BrokenPipeError."""
    bag = tmp_path / "bag"
    shutil.copytree(CLEAN, bag)
    (bag / "sub").mkdir()
    x = tmp_path / "X"
    for d in ("attitude", "dv", "plots"):
        (x / d).mkdir(parents=True)
        (x / d / "mine.txt").write_text(d)
    cmd = f"{sys.executable} -m gnc_replay.cli run .. -o ../../X/runout --no-plots | head -n 0"
    done = subprocess.run(
        ["bash", "-c", cmd + "; exit ${PIPESTATUS[0]}"],
        cwd=bag / "sub",
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "BrokenPipeError" not in done.stderr and "Traceback" not in done.stderr
    for d in ("attitude", "dv", "plots"):
        assert (x / d / "mine.txt").read_text() == d
    assert sorted(p.name for p in x.iterdir()) == ["attitude", "dv", "plots", "runout"]
    assert sorted(p.name for p in (x / "runout").iterdir()) == ["bag", "summary.json"]
    assert (x / "runout" / "bag" / "dv" / "dv_events.json").exists()
    assert _manifest(x / "runout" / "bag")["created"]
