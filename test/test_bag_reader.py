"""Bag reading for playback: order, ties, split and bare bags, damaged input."""

from __future__ import annotations

import os
import shutil
import sqlite3
from pathlib import Path

import pytest
import yaml
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String

from gnc_replay.errors import BagError
from gnc_replay.io.bag import Bag, Storage, is_damage, merge
from gnc_replay.io.bags import open_writer

T0 = 1_700_000_000_000_000_000
STORAGES = ["sqlite3", "mcap"]


def make_bag(path: Path, storage: str, n: int = 30, tie_every: int = 3, t0: int = T0) -> list:
    """Two topics; every ``tie_every``-th message shares the previous timestamp.

    Returns the expected play order as (timestamp, topic, text).
    """
    order = []
    with open_writer(path, storage) as bag:
        bag.add_topic("/a", "std_msgs/msg/String")
        bag.add_topic("/b", "std_msgs/msg/String")
        t = t0
        for i in range(n):
            if i % tie_every:
                t += 1_000_000
            topic = "/a" if i % 2 else "/b"
            text = f"{path.name}:{i}"
            bag.write_raw(topic, t, serialize_message(String(data=text)))
            order.append((t, topic, text))
    return order


def texts(bag: Bag, **kw: object) -> list[tuple[int, str, str]]:
    return [
        (m.timestamp, m.topic, deserialize_message(m.data, String).data)
        for m in bag.messages(**kw)  # type: ignore[arg-type]
    ]


def storage_file(path: Path) -> Path:
    return next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))


@pytest.mark.parametrize("storage", STORAGES)
def test_order_ties_and_info(tmp_path: Path, storage: str) -> None:
    expected = make_bag(tmp_path / "b", storage)
    bag = Bag.open(tmp_path / "b")
    assert bag.info.storage is Storage(storage)
    assert bag.info.message_count == 30
    assert bag.info.start_ns == expected[0][0]
    assert bag.info.end_ns == expected[-1][0]
    assert {t.name: t.count for t in bag.info.topics} == {"/a": 15, "/b": 15}
    assert all(t.definition for t in bag.info.topics)
    assert texts(bag) == expected  # equal stamps keep bag order
    assert [m.position for m in bag.messages()] == list(range(30))
    assert bag.problems == []


@pytest.mark.parametrize("storage", STORAGES)
def test_topic_filter_and_window(tmp_path: Path, storage: str) -> None:
    expected = make_bag(tmp_path / "b", storage)
    bag = Bag.open(tmp_path / "b")
    assert texts(bag, topics=["/a"]) == [e for e in expected if e[1] == "/a"]
    lo, hi = expected[5][0], expected[20][0]
    assert texts(bag, start=lo, stop=hi) == [e for e in expected if lo <= e[0] < hi]


@pytest.mark.parametrize("storage", STORAGES)
def test_bare_file_and_missing_metadata(tmp_path: Path, storage: str) -> None:
    expected = make_bag(tmp_path / "b", storage)
    bare = Bag.open(storage_file(tmp_path / "b"))
    assert texts(bare) == expected
    assert not bare.info.has_metadata
    assert bare.problems == []
    (tmp_path / "b" / "metadata.yaml").unlink()
    bag = Bag.open(tmp_path / "b")
    assert texts(bag) == expected
    assert len(bag.problems) == 1
    assert "metadata.yaml missing" in str(bag.problems[0])
    assert str(tmp_path / "b") in str(bag.problems[0])


@pytest.mark.parametrize("storage", STORAGES)
def test_split_bag_merges_files_in_time_order(tmp_path: Path, storage: str) -> None:
    first = make_bag(tmp_path / "p0", storage, n=12)
    second = make_bag(tmp_path / "p1", storage, n=12, t0=T0 + 5_500_000)
    split = tmp_path / "split"
    split.mkdir()
    suffix = ".db3" if storage == "sqlite3" else ".mcap"
    names = []
    for k, part in enumerate(("p0", "p1")):
        name = f"split_{k}{suffix}"
        shutil.copy(storage_file(tmp_path / part), split / name)
        names.append(name)
    meta = yaml.safe_load((tmp_path / "p0" / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = names
    info["message_count"] = 24
    times = [e[0] for e in first + second]
    info["duration"]["nanoseconds"] = max(times) - min(times)
    for entry in info["topics_with_message_count"]:
        entry["message_count"] *= 2
    (split / "metadata.yaml").write_text(yaml.safe_dump(meta))
    bag = Bag.open(split)
    expected = sorted(first + second, key=lambda e: e[0])  # stable: file order on ties
    assert texts(bag) == expected
    assert bag.info.message_count == 24
    assert bag.problems == []
    # A split file gone: the rest is read and the loss reported.
    (split / names[1]).unlink()
    bag = Bag.open(split)
    assert texts(bag) == first
    assert any("missing" in str(p) and names[1] in str(p) for p in bag.problems)


def test_several_bags_merge_ties_by_bag_order(tmp_path: Path) -> None:
    a = make_bag(tmp_path / "a", "sqlite3", n=10)
    b = make_bag(tmp_path / "b", "mcap", n=10)
    bags = [Bag.open(tmp_path / "a", 0), Bag.open(tmp_path / "b", 1)]
    got = [(m.timestamp, m.bag, m.position) for m in merge([x.messages() for x in bags])]
    assert got == sorted(got)
    assert len(got) == len(a) + len(b)
    # Same timestamps in both bags: bag 0 first.
    assert [g[1] for g in got[:2]] == [0, 1]


def test_truncated_sqlite_plays_what_is_readable(tmp_path: Path) -> None:
    expected = make_bag(tmp_path / "b", "sqlite3", n=6000, tie_every=10**9)
    db = storage_file(tmp_path / "b")
    data = db.read_bytes()
    db.write_bytes(data[: len(data) * 6 // 10])
    bag = Bag.open(tmp_path / "b")
    got = texts(bag)
    assert 0 < len(got) < len(expected)
    assert got == [e for e in expected if e in set(got)]  # in order, nothing invented
    assert len(got) > len(expected) // 3
    damage = [p for p in bag.problems if is_damage(p)]
    assert damage
    assert all(str(tmp_path / "b") in str(p) for p in damage)
    assert any("truncated" in str(p) and db.name in str(p) for p in damage)
    assert any("after message id" in str(p) for p in damage)  # position named


def test_corrupt_sqlite_salvages_around_the_damage(tmp_path: Path) -> None:
    expected = make_bag(tmp_path / "b", "sqlite3", n=6000, tie_every=10**9)
    db = storage_file(tmp_path / "b")
    data = bytearray(db.read_bytes())
    mid = len(data) // 2 // 4096 * 4096
    data[mid : mid + 4096] = os.urandom(4096)
    db.write_bytes(bytes(data))
    bag = Bag.open(tmp_path / "b")
    got = texts(bag)
    assert len(expected) * 0.9 < len(got) < len(expected)
    assert got == sorted(got)
    assert any(is_damage(p) and db.name in str(p) for p in bag.problems)


def test_truncated_mcap_plays_what_is_readable(tmp_path: Path) -> None:
    expected = make_bag(tmp_path / "b", "mcap", n=6000, tie_every=10**9)
    f = storage_file(tmp_path / "b")
    data = f.read_bytes()
    f.write_bytes(data[: len(data) * 6 // 10])
    bag = Bag.open(tmp_path / "b")
    got = texts(bag)
    assert len(expected) // 2 < len(got) < len(expected)
    assert got == expected[: len(got)]
    msgs = " ".join(str(p) for p in bag.problems)
    assert "truncated" in msgs
    assert f.name in msgs
    assert "byte" in msgs  # the position


def test_corrupt_mcap_chunk(tmp_path: Path) -> None:
    expected = make_bag(tmp_path / "b", "mcap", n=6000, tie_every=10**9)
    f = storage_file(tmp_path / "b")
    data = bytearray(f.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = b"\xff" * 64
    f.write_bytes(bytes(data))
    bag = Bag.open(tmp_path / "b")
    # Without a chunk CRC (rosbags writes none) the message the damage starts in cannot be
    # told from a good one; everything up to it is intact, nothing after it is invented.
    got = [(m.timestamp, m.topic) for m in bag.messages()]
    assert len(expected) // 3 < len(got) < len(expected)
    assert got[:-1] == [(t, topic) for t, topic, _ in expected[: len(got) - 1]]
    assert any("chunk damaged" in str(p) and "byte" in str(p) for p in bag.problems)


def test_unknown_type_without_definition_is_reported(tmp_path: Path) -> None:
    make_bag(tmp_path / "b", "sqlite3", n=4)
    db = storage_file(tmp_path / "b")
    con = sqlite3.connect(db)
    con.execute("UPDATE topics SET type = 'alien_msgs/msg/Probe' WHERE name = '/a'")
    con.execute("DELETE FROM message_definitions WHERE topic_type = 'std_msgs/msg/String'")
    con.commit()
    con.close()
    meta_path = tmp_path / "b" / "metadata.yaml"
    meta_path.write_text(
        meta_path.read_text().replace("std_msgs/msg/String", "alien_msgs/msg/Probe", 1)
    )
    bag = Bag.open(tmp_path / "b")
    problems = [str(p) for p in bag.problems]
    assert any(
        "alien_msgs/msg/Probe unknown and no definition embedded" in p and "/a" in p
        for p in problems
    )
    assert len(list(bag.messages())) == 4  # the reader still yields; the player decides


def test_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such bag"):
        Bag.open(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match=r"no \.db3 or \.mcap"):
        Bag.open(tmp_path / "empty")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    bag = Bag.open(junk)
    assert list(bag.messages()) == []
    assert any("bad magic" in str(p) for p in bag.problems)


def test_mcap_chunk_written_topic_by_topic(tmp_path: Path) -> None:
    """A chunk whose records are out of time order plays sorted; ties keep record order."""
    written = []
    with open_writer(tmp_path / "b", "mcap") as bag:
        for topic in ("/b", "/a"):
            bag.add_topic(topic, "std_msgs/msg/String")
        for topic in ("/b", "/a"):
            for i in range(20):
                t = T0 + (i // 2) * 1_000_000
                text = f"{topic}:{i}"
                bag.write_raw(topic, t, serialize_message(String(data=text)))
                written.append((t, topic, text))
    opened = Bag.open(tmp_path / "b")
    assert texts(opened) == sorted(written, key=lambda w: w[0])
    assert texts(opened, topics=["/a"]) == [w for w in written if w[1] == "/a"]
    assert opened.problems == []


def _flat(bag: Bag, size: int) -> list[tuple[int, int, int, str, bytes]]:
    batches = list(bag.batches(size=size))
    assert all(0 < len(b) <= size for b in batches)
    return [tuple(m) for b in batches for m in b]


@pytest.mark.parametrize("storage", STORAGES)
def test_batches_are_the_stream_in_lists(tmp_path: Path, storage: str) -> None:
    make_bag(tmp_path / "b", storage, n=40)
    bag = Bag.open(tmp_path / "b", index=3)
    every = [tuple(m) for m in bag.messages()]
    assert len(every) == 40
    assert [m[2] for m in every] == list(range(40))  # positions count on across batches
    assert {m[1] for m in every} == {3}
    for size in (1, 7, 40, 1000):
        assert _flat(bag, size) == every


@pytest.mark.parametrize("damage", ["truncated", "corrupt"])
def test_batches_lose_nothing_where_a_fetch_fails(tmp_path: Path, damage: str) -> None:
    """A fetch that fails inside a batch salvages from the last batch handed out: what a
    batch of 7 and one of 5000 give is the same (none of the failed batch's rows lost, or
    given twice)."""
    make_bag(tmp_path / "b", "sqlite3", n=6000, tie_every=10**9)
    db = storage_file(tmp_path / "b")
    data = bytearray(db.read_bytes())
    if damage == "truncated":
        data = data[: len(data) * 6 // 10]
    else:
        mid = len(data) // 2 // 4096 * 4096
        data[mid : mid + 4096] = os.urandom(4096)
    db.write_bytes(bytes(data))
    small, large = (_flat(Bag.open(tmp_path / "b"), size) for size in (7, 5000))
    assert 0 < len(small) < 6000
    assert small == large
