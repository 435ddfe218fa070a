"""CSV import: good rows imported, bad rows reported with file and line and left out."""

from __future__ import annotations

from pathlib import Path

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
