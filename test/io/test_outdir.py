"""The output directory (issue 21 items 6 and 7): its lock, safe unit names, the files a run
deletes, and the run id every checkpoint carries (resumed only by a restart of that run)."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnc_replay.errors import OutputError
from gnc_replay.io import checkpoint as ckpt
from gnc_replay.io import outdir
from gnc_replay.nodes.checkpointing import NodeCheckpoint
from gnc_replay.params import ResumableSettings

# --- safe names: never ".", "..", empty or a path -----------------------------------------


def test_safe_name_of_dot_dot_is_the_directory_it_stands_for(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "mybag" / "sub").mkdir(parents=True)
    monkeypatch.chdir(tmp_path / "mybag" / "sub")
    assert outdir.safe_name(Path("..")) == "mybag"
    assert outdir.safe_name(Path(".")) == "sub"
    assert outdir.safe_name(Path("/")) == "bag"
    (tmp_path / "rev 283;$(x).mcap").write_bytes(b"")
    assert outdir.safe_name(tmp_path / "rev 283;$(x).mcap") == "rev_283_x"
    assert outdir.safe_name(Path("/data/.hidden")) == "bag.hidden"
    assert outdir.unique_names([Path("/a/x"), Path("/b/x"), Path("/c/y")]) == ["x", "x-2", "y"]


def test_units_stay_inside_the_output_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from gnc_replay.graph.run import units

    (tmp_path / "bag" / "sub").mkdir(parents=True)
    monkeypatch.chdir(tmp_path / "bag" / "sub")
    out = Path("../../X/runout")
    (unit,) = units([Path("..")], out, merge=False, run_id="r1")
    assert unit.out == out / "bag" and unit.run_id == "r1"
    assert outdir.inside(unit.out, out) and not outdir.inside(tmp_path / "X" / "attitude", out)


# --- the lock: one run per OUTDIR, and who holds it ---------------------------------------


def test_a_second_lock_says_who_holds_it_and_release_frees_it(tmp_path: Path) -> None:
    first = outdir.OutdirLock(tmp_path, "aaaa1111")
    with first:
        info = json.loads((tmp_path / outdir.HOLDER_NAME).read_text())
        assert info["pid"] == os.getpid() and info["run_id"] == "aaaa1111"
        with pytest.raises(OutputError) as err:
            outdir.OutdirLock(tmp_path, "bbbb2222").acquire()
        text = str(err.value)
        assert f"pid {os.getpid()}" in text and socket.gethostname() in text
        assert "run aaaa1111" in text and info["started"] in text
    assert not (tmp_path / outdir.HOLDER_NAME).exists()
    with outdir.OutdirLock(tmp_path, "bbbb2222"):
        pass


# --- deleting only what a run created -----------------------------------------------------


def _tree(root: Path, *names: str) -> None:
    for n in names:
        (root / n).parent.mkdir(parents=True, exist_ok=True)
        (root / n).write_text(n)


def test_only_the_files_a_run_listed_as_created_are_removed(tmp_path: Path) -> None:
    unit = tmp_path / "out" / "bag"
    _tree(unit, "attitude/mine.txt", "attitude/s1.json", "dv/dv_events.json", "plots/p.png")
    _tree(tmp_path, "outside.txt")
    manifest = {"created": ["attitude/s1.json", "dv/dv_events.json", "../../outside.txt"]}
    (unit / "manifest.json").write_text(json.dumps(manifest))
    assert outdir.remove_created(unit) == ["attitude/s1.json", "dv/dv_events.json"]
    assert (unit / "attitude/mine.txt").exists() and (unit / "plots/p.png").exists()
    assert (tmp_path / "outside.txt").exists()


def test_a_killed_runs_files_are_found_from_its_stand_in_manifest(tmp_path: Path) -> None:
    _tree(tmp_path, "attitude/mine.txt")
    outdir.begin(tmp_path, "r1", outdir.snapshot(tmp_path))
    _tree(tmp_path, "attitude/unended-1.json", "checkpoints/ekf/state-000001.json")
    assert outdir.remove_created(tmp_path) == [
        "attitude/unended-1.json",
        "checkpoints/ekf/state-000001.json",
        "manifest.json",
    ]
    assert sorted(outdir.snapshot(tmp_path)) == ["attitude/mine.txt"]


def test_an_older_manifests_products_are_removed_and_nothing_else(tmp_path: Path) -> None:
    _tree(tmp_path, "attitude/mine.txt", "attitude/s1.csv")
    old = {"products": [str(tmp_path / "attitude/s1.csv"), "/etc/passwd"]}
    (tmp_path / "manifest.json").write_text(json.dumps(old))
    assert outdir.remove_created(tmp_path) == ["attitude/s1.csv"]
    assert (tmp_path / "attitude/mine.txt").exists()


def test_created_since_lists_new_and_rewritten_files(tmp_path: Path) -> None:
    _tree(tmp_path, "a.txt", "b.txt")
    before = outdir.snapshot(tmp_path)
    _tree(tmp_path, "c/d.txt")
    (tmp_path / "b.txt").write_text("longer now")
    assert outdir.created_since(tmp_path, before) == ["b.txt", "c/d.txt"]


# --- run ids in checkpoints ---------------------------------------------------------------


def test_checkpoints_carry_the_run_id_and_clear_keeps_other_files(tmp_path: Path) -> None:
    store = ckpt.CheckpointStore(tmp_path, "ekf", run_id="r1")
    store.save(5, {"x": 1}, {"a": np.arange(2)})
    store.add_resume(ckpt.Resume(5, 9, 1))
    (tmp_path / "notes.txt").write_text("mine")
    assert store.run_id_on_disk() == "r1"
    assert ckpt.CheckpointStore(tmp_path, "ekf").load().run_id == "r1"
    store.clear()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


class _Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def info(self, text: str) -> None:
        self.lines.append(text)

    warning = info


class _Node:
    """What NodeCheckpoint uses of a node: its settings and its logger."""

    def __init__(self, path: Path, run_id: str, resume: bool) -> None:
        self.settings = ResumableSettings(
            ack_every=0,
            checkpoint_path=str(path),
            checkpoint_run_id=run_id,
            checkpoint_resume=resume,
            checkpoint_period_s=20.0,
        )
        self.log = _Logger()

    def get_logger(self) -> _Logger:
        return self.log


def _resume(path: Path, run_id: str, resume: bool) -> tuple[list[Any], list[str], bool]:
    """Start a NodeCheckpoint on ``path``: (what was restored, reports, checkpoint left)."""
    restored: list[Any] = []
    reports: list[str] = []
    node = _Node(path, run_id, resume)
    nc = NodeCheckpoint(
        node,  # type: ignore[arg-type]
        "ekf",
        str(path),
        20.0,
        None,
        lambda kind, _ns, detail: reports.append(f"{kind}: {detail}"),
    )
    nc.resume(lambda cp: restored.append(cp.meta) or "", lambda: None)
    return restored, reports, ckpt.CheckpointStore(path, "ekf").exists


def test_a_node_resumes_only_when_asked_and_only_its_own_runs_checkpoint(tmp_path: Path) -> None:
    def orphan_checkpoint() -> None:
        ckpt.CheckpointStore(tmp_path, "ekf", run_id="orphan").save(7, {"x": 1}, {})

    orphan_checkpoint()
    assert _resume(tmp_path, "r2", resume=False) == ([], [], False)  # a first start: removed
    orphan_checkpoint()
    restored, reports, _ = _resume(tmp_path, "r2", resume=True)  # a restart, another run's
    assert restored == [] and reports == [
        "checkpoint_unreadable: not resumed (of run orphan, this is run r2): starting afresh"
    ]
    orphan_checkpoint()
    assert _resume(tmp_path, "orphan", resume=True)[:2] == ([{"x": 1}], [])  # its own run's


# --- a fixed run id (issue 22 item 5: plots state it; reproducible products) ---------------


def test_run_id_is_random_or_the_one_the_environment_fixes(monkeypatch: pytest.MonkeyPatch) -> None:
    from gnc_replay.errors import ConfigError

    monkeypatch.delenv(outdir.RUN_ID_ENV, raising=False)
    a, b = outdir.new_run_id(), outdir.new_run_id()
    assert a != b and len(a) == 12
    monkeypatch.setenv(outdir.RUN_ID_ENV, "digest")
    assert outdir.new_run_id() == "digest"
    monkeypatch.setenv(outdir.RUN_ID_ENV, "../x")
    with pytest.raises(ConfigError, match="GNC_REPLAY_RUN_ID"):
        outdir.new_run_id()
