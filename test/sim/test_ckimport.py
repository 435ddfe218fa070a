"""``gnc-replay import-ck``: the real Cassini C-kernel's records, exactly, into a bag."""

from __future__ import annotations

import contextlib
import datetime
import io
from pathlib import Path

import cassini_data
import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from gnc_replay.cli import main
from gnc_replay.core import telemetry as tm
from gnc_replay.errors import SampleRejected
from gnc_replay.io.bags import typestore
from gnc_replay.nodes import cdr


@pytest.fixture(scope="module")
def imported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The real CK imported with its SCLK and leap-second kernels: (bag, stdout)."""
    cassini_data.require()
    bag = tmp_path_factory.mktemp("ck") / "bag"
    k = cassini_data.KERNELS
    argv = ["import-ck", str(cassini_data.CK), "--kernels", str(k / "cas00172.tsc")]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main([*argv, str(k / "naif0012.tls"), "-o", str(bag)]) == 0
    return bag, out.getvalue()


def _messages(bag: Path) -> list[tuple[bytes, object]]:
    store = typestore()
    with Reader(bag) as reader:
        return [
            (raw, store.deserialize_cdr(raw, conn.msgtype)) for conn, _, raw in reader.messages()
        ]


def _utc_ns(iso: str) -> int:
    t = datetime.datetime.fromisoformat(iso).replace(tzinfo=datetime.UTC)
    whole = int(t.replace(microsecond=0).timestamp())
    return whole * tm.NS_PER_S + t.microsecond * 1000


def test_every_record_comes_out_as_stored(imported: tuple[Path, str]) -> None:
    """q as stored (1e-15), body rate (1e-12 rad/s) and time (1 µs) of every CSV record."""
    rec = cassini_data.records()
    msgs = [m for _, m in _messages(imported[0])]
    assert len(msgs) == len(rec["q"]) == 57032
    stamps = np.array([m.header.stamp.sec * tm.NS_PER_S + m.header.stamp.nanosec for m in msgs])
    q = np.array([[m.attitude.x, m.attitude.y, m.attitude.z, m.attitude.w] for m in msgs])
    rate = np.array([[m.rate.x, m.rate.y, m.rate.z] for m in msgs])
    csv_ns = np.array([_utc_ns(t) for t in rec["t_utc_iso"]])
    assert np.abs(q - rec["q"]).max() <= 1e-15
    assert np.abs(rate - rec["rate"]).max() <= 1e-12
    assert np.abs(stamps - csv_ns).max() <= 1000
    assert {m.mode for m in msgs} == {int(tm.OnboardMode.UNKNOWN)}
    assert [m.seq for m in msgs] == list(range(len(msgs)))
    off = np.abs(np.linalg.norm(q, axis=1) - 1.0)
    assert off.max() > 2e-5  # not renormalised: as stored


def test_the_nodes_take_every_record_with_their_tolerance(imported: tuple[Path, str]) -> None:
    """The nodes' check (quaternion_norm_tolerance 3.2e-5) accepts every real record, mode
    unknown; the strict 1e-6 rule would reject most."""
    norm = tm.UnitNorm(3.2e-5)
    strict = 0
    for raw, _ in _messages(imported[0]):
        att = cdr.onboard_from_cdr(raw, norm=norm)
        assert att.mode is tm.OnboardMode.UNKNOWN
        try:
            cdr.onboard_from_cdr(raw)
        except SampleRejected:
            strict += 1
    assert norm.renormalised == 57032 and norm.largest_offset < 2.9e-5
    assert strict > 0.9 * 57032


def test_intervals_gaps_and_mode_are_reported(
    imported: tuple[Path, str], capsys: pytest.CaptureFixture[str]
) -> None:
    out = imported[1]
    assert "/aacs/attitude: 57032 records (as stored, not interpolated)" in out
    assert out.count("covered: ") == 3
    gaps = [line for line in out.splitlines() if line.startswith("gap: ")]
    assert len(gaps) == 2
    assert "2013-02-25T07:16:49.72" in gaps[0] and "(36.000 s)" in gaps[0]
    assert "2013-02-26T14:26:49.01" in gaps[1] and "(139.999 s)" in gaps[1]
    assert "mode: unknown (MODE_UNKNOWN): a C-kernel carries no AACS estimator mode" in out
    assert main(["info", str(imported[0])]) == 0
    info = capsys.readouterr().out
    assert "Topic: /aacs/attitude | Type: gnc_msgs/msg/OnboardAttitude | Count: 57032" in info


def test_a_meta_kernel_does_as_the_kernels(tmp_path: Path) -> None:
    """A meta-kernel naming the SCLK and leap-second kernels gives the same first record."""
    cassini_data.require()
    k = cassini_data.KERNELS
    tm_file = tmp_path / "cassini.tm"
    tm_file.write_text(
        "\\begindata\nKERNELS_TO_LOAD = (\n"
        f"  '{k / 'cas00172.tsc'}'\n  '{k / 'naif0012.tls'}'\n)\n\\begintext\n"
    )
    from gnc_replay.sim.ckimport import read_records

    rec = read_records(cassini_data.CK, [tm_file])
    csv = cassini_data.records()
    assert len(rec.stamp_ns) == 57032 and len(rec.gaps) == 2
    assert abs(int(rec.stamp_ns[0]) - _utc_ns(str(csv["t_utc_iso"][0]))) <= 1000
    assert np.abs(rec.et - csv["t_et"]).max() < 1e-6


def test_what_is_not_a_ck_fails_with_a_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bogus = tmp_path / "x.bc"
    bogus.write_bytes(b"not a DAF" * 100)
    lsk = tmp_path / "none.tls"
    code = main(["import-ck", str(bogus), "--kernels", str(lsk), "-o", str(tmp_path / "b")])
    assert code == 1
    err = capsys.readouterr().err
    assert "gnc-replay import-ck:" in err and "x.bc" in err
    assert not (tmp_path / "b").exists()
