"""Every bag recorded by the real rosbag2 (``../shared/data/rosbag2``) against a raw reader.

One module-scoped pass reads each bag with :class:`Bag` and with :mod:`rawbag` (stdlib
sqlite3, a plain MCAP record walker); per topic the counts and payload bytes must agree,
and the order must be time order with ties in file order. ``gnc-replay info`` exits 0 on
each valid bag and 3 on the ones rosbag2 refuses (a line per problem, then the summary).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import pytest
import rawbag

from gnc_replay.cli import main
from gnc_replay.io.bag import Bag

pytestmark = pytest.mark.skipif(
    not rawbag.REAL.is_dir(), reason=f"no real rosbag2 bags at {rawbag.REAL} (a fresh clone)"
)

BAGS = rawbag.real_bags()
IDS = [str(b.relative_to(rawbag.REAL)) for b in BAGS] or ["none"]

#: Bags ``info`` must call damaged (exit 3, one line): rosbag2 refuses them too.
BROKEN = {"wrong_rmw_test": "wrong_format", "multiple_files": "metadata.yaml missing"}


def _broken(bag: Path) -> str:
    return next((why for name, why in BROKEN.items() if name in bag.parts), "")


@pytest.fixture(scope="module")
def read_all() -> dict[Path, tuple[list, list, Bag]]:
    out = {}
    for b in BAGS:
        bag = Bag.open(b)
        got = [(m.timestamp, m.topic, m.data) for m in bag.messages()]
        out[b] = (rawbag.read_bag(b), got, bag)
    return out


def _per_topic(msgs: list) -> dict[str, list[bytes]]:
    by: dict[str, list[bytes]] = defaultdict(list)
    for ts, topic, data in msgs:
        by[topic].append((ts, data))
    return {t: sorted(v) for t, v in by.items()}


@pytest.mark.parametrize("bag", BAGS or [None], ids=IDS)
def test_counts_and_bytes_equal_a_raw_reader(bag: Path, read_all: dict) -> None:
    raw, got, opened = read_all[bag]
    playable = {t.name for t in opened.info.topics if t.serialization_format == "cdr"}
    expected = [(m.timestamp, m.topic, m.data) for m in raw if m.topic in playable]
    assert _per_topic(got) == _per_topic(expected)
    assert {t.name: t.count for t in opened.info.topics if t.name in playable} == {
        t: sum(1 for m in raw if m.topic == t) for t in playable
    }


@pytest.mark.parametrize("bag", BAGS or [None], ids=IDS)
def test_time_order_ties_in_file_order(bag: Path, read_all: dict) -> None:
    raw, got, opened = read_all[bag]
    playable = {t.name for t in opened.info.topics if t.serialization_format == "cdr"}
    # raw is file order then stored order; a stable sort by time gives the play order
    # (within a file rosbag2 stores in time order, so stored order breaks ties there).
    expected = sorted(
        ((m.timestamp, m.topic, m.data) for m in raw if m.topic in playable), key=lambda m: m[0]
    )
    assert got == expected


def test_wbag_ties_across_files_come_in_file_order(read_all: dict) -> None:
    """The real wbag: timestamp 2623 in wbag_3 and wbag_4 (issue 20, item 4)."""
    for bag, (raw, got, _) in read_all.items():
        if bag.name != "wbag":
            continue
        files = {(m.timestamp, m.topic, m.data): m.file for m in raw}
        tied = [files[g] for g in got if g[0] == 2623]
        assert len(set(tied)) > 1 and tied == sorted(tied), tied


def test_wbag_lying_window_storage_wins(read_all: dict) -> None:
    """The real wbag's metadata says start 2623, 411 ns long; the storage 1000..2998."""
    wbags = [(b, v) for b, v in read_all.items() if b.name == "wbag"]
    assert wbags
    for _, (raw, got, bag) in wbags:
        assert (bag.info.start_ns, bag.info.end_ns) == (1000, 2998)
        assert bag.info.message_count == len(raw) == len(got)
        window = [p for p in bag.problems if "bag window" in str(p)]
        assert len(window) == 1 and "using the storage's" in str(window[0])


@pytest.mark.parametrize("bag", BAGS or [None], ids=IDS)
def test_info_exit_code(bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["info", str(bag)])
    out, err = capsys.readouterr()
    why = _broken(bag)
    if why:
        assert code == 3, err
        lines = err.strip().splitlines()
        assert lines[-1].startswith("gnc-replay info: bag damaged") and why in lines[-1], err
        assert all(str(bag) in ln for ln in lines), err  # one line per problem, no traceback
    else:
        assert code == 0, err
        assert err == ""
        assert "damaged" not in out
    assert "Messages:" in out
    for t in Bag.open(bag).info.topics:
        assert f"Serialization Format: {t.serialization_format}" in out
