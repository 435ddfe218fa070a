"""CSV import: good rows imported, bad rows reported with file and line and left out."""

from __future__ import annotations

import datetime
from pathlib import Path

import cassini_data
import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from gnc_replay.cli import main
from gnc_replay.io.bags import typestore

GOOD = """# a small table
stream,t,values
iru,1494300000.000,0.0,0.0,-0.0039
iru,1494300000.125,0.0,0.0,-0.0039
iru,1494300000.250,0.0,0.0,-0.0039,0.0,0.0,-0.0004875
sru,1494300000.250,0,0,0,1,tracking
sru,1494300001.250,0,0,0,1,suspended
mode,1494300000.0,rwa,sid_suspend,rev273
thr,1494300000.5,0.125,1,0.02,3,0.02
acc,1494300000.625,0.125,12,1,0.9945,0.0
att,1494300000.5,0,0,0,1,gyro_only
"""
BAD = """iru,1494300000.375,0.0,nan,0.0
iru,1494300000.100,0.0,0.0,0.0
sru,1494300002.250,0.1,0,0,1,reacquired
sru,1494300003.250,0,0,0,1,lost
thr,1494300000.6,0.125,1,0.5
gyro,1494300000.7,1,2,3
iru,abc,1,2,3
"""


def test_clean_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    table = tmp_path / "t.csv"
    table.write_text(GOOD)
    assert main(["import", str(table), "-o", str(tmp_path / "bag")]) == 0
    out = capsys.readouterr().out
    assert "iru: kept 3, dropped 0" in out and "total: kept 9, dropped 0" in out
    store = typestore()
    with Reader(tmp_path / "bag") as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
        for conn, _, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/iru/rates":
                assert list(msg.stamp_ns)[-1] == 1494300000250000000
                assert msg.delta_angle[-1] == pytest.approx(-0.0004875)
    assert topics["/iru/rates"] == 1 and topics["/sru/attitude"] == 2


def test_bad_rows_reported_and_left_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    table = tmp_path / "t.csv"
    table.write_text(GOOD + BAD)
    assert main(["import", str(table), "-o", str(tmp_path / "bag")]) == 3
    cap = capsys.readouterr()
    n = GOOD.count("\n")
    assert f"{table}:{n + 1}: iru value is nan" in cap.err
    assert f"{table}:{n + 2}: time 1494300000.100 is not after the previous iru row" in cap.err
    assert f"{table}:{n + 3}: quaternion norm" in cap.err
    assert f"{table}:{n + 4}: sid_state 'lost' unknown" in cap.err
    assert f"{table}:{n + 5}: on_time 0.5 outside [0, interval]" in cap.err
    assert f"{table}:{n + 6}: unknown stream 'gyro'" in cap.err
    assert f"{table}:{n + 7}: time 'abc' is not a number" in cap.err
    assert "iru: kept 3, dropped 3" in cap.out and "total: kept 9, dropped 7" in cap.out
    with Reader(tmp_path / "bag") as reader:
        assert {c.topic: c.msgcount for c in reader.connections}["/sru/attitude"] == 2


def test_nothing_valid(tmp_path: Path) -> None:
    table = tmp_path / "t.csv"
    table.write_text("".join(line + "\n" for i, line in enumerate(BAD.splitlines()) if i != 1))
    assert main(["import", str(table), "-o", str(tmp_path / "bag")]) == 1


def _posix(iso: str) -> str:
    """``2013-02-25T00:00:01.643211`` (UTC) → decimal POSIX seconds, exact."""
    day, frac = iso.split(".")
    whole = datetime.datetime.fromisoformat(day).replace(tzinfo=datetime.UTC).timestamp()
    return f"{int(whole)}.{frac}"


def test_real_quantised_attitude_is_all_kept_and_the_renormalised_counted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The first 2 h of the real Cassini records (quantised: | |q| - 1 | up to 2.8e-5) as
    `att` rows: every row kept, the renormalised ones counted in the summary."""
    rec = cassini_data.records()
    first = rec["t_et"] - rec["t_et"][0] < 7200.0
    q = rec["q"][first]
    lines = [
        f"att,{_posix(t)},{x},{y},{z},{w},star_aided"
        for t, (x, y, z, w) in zip(rec["t_utc_iso"][first], q.tolist(), strict=True)
    ]
    table = tmp_path / "cassini.csv"
    table.write_text("\n".join(lines) + "\n")
    assert main(["import", str(table), "-o", str(tmp_path / "bag")]) == 0
    out = capsys.readouterr().out
    off = np.abs(np.linalg.norm(q, axis=1) - 1.0)
    n = len(lines)
    assert n > 3500 and off.max() > 2e-5 and (off > 1e-6).sum() > 3000
    assert f"att: kept {n}, dropped 0" in out
    assert (
        f"quaternions renormalised: {(off > 1e-12).sum()} (| |q| - 1 | up to {off.max():.3g}" in out
    )
    with Reader(tmp_path / "bag") as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {"/aacs/attitude": n}


@pytest.mark.parametrize(("off", "code"), [(2e-5, 0), (1e-3, 3)])
def test_the_quaternion_tolerance_accepts_quantisation_and_rejects_damage(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], off: float, code: int
) -> None:
    table = tmp_path / "t.csv"
    table.write_text(
        f"att,1494300000.0,0,0,0,1,star_aided\natt,1494300000.5,0,0,0,{1.0 + off!r},star_aided\n"
    )
    assert main(["import", str(table), "-o", str(tmp_path / "bag")]) == code
    cap = capsys.readouterr()
    if code:
        assert "quaternion norm 1.001 is not 1 within 3.2e-05" in cap.err
    else:
        assert "quaternions renormalised: 1 (| |q| - 1 | up to 2e-05" in cap.out
    stricter = ["--quaternion-tolerance", "1e-6"]
    assert main(["import", str(table), "-o", str(tmp_path / "b2"), *stricter]) == 3
