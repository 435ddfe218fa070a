"""The bag reader on what rosbag2 and rosbags write and on hostile input (issue 20).

Compressed bags (file and message mode, zstd) are written with rosbags' writer here; odd
and broken variants are made from them. Each case: what can be read is read, exactly; each
problem is one reported line; nothing raises but :class:`BagError` from :meth:`Bag.open`.
"""

from __future__ import annotations

import os
import sqlite3
import struct
from pathlib import Path

import pytest
from backports import zstd
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from std_msgs.msg import String

from gnc_replay.cli import main
from gnc_replay.errors import BagError
from gnc_replay.io.bag import Bag, is_damage
from gnc_replay.io.bags import typestore

T0 = 1_700_000_000_000_000_000
PLUGINS = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}


def payloads(n: int = 40) -> list[tuple[int, str, bytes]]:
    return [
        (T0 + i * 1000, "/a" if i % 2 else "/b", serialize_message(String(data=f"m{i}" * 5)))
        for i in range(n)
    ]


def write_bag(path: Path, storage: str, mode: CompressionMode | None = None, n: int = 40) -> list:
    """A rosbags-written bag of ``payloads(n)``; returns them."""
    msgs = payloads(n)
    writer = Writer(path, version=9, storage_plugin=PLUGINS[storage])
    if mode is not None:
        writer.set_compression(mode, CompressionFormat.ZSTD)
    writer.open()
    conns = {
        t: writer.add_connection(t, "std_msgs/msg/String", typestore=typestore())
        for t in ("/a", "/b")
    }
    for ts, topic, data in msgs:
        writer.write(conns[topic], ts, data)
    writer.close()
    return msgs


def read(bag: Bag) -> list[tuple[int, str, bytes]]:
    return [(m.timestamp, m.topic, m.data) for m in bag.messages()]


def storage_file(path: Path) -> Path:
    return next(p for p in path.iterdir() if p.name != "metadata.yaml")


# --- 1. compression ----------------------------------------------------------------------


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
@pytest.mark.parametrize("mode", [CompressionMode.FILE, CompressionMode.MESSAGE])
def test_compressed_bags_read_exactly(
    tmp_path: Path, storage: str, mode: CompressionMode, capsys: pytest.CaptureFixture[str]
) -> None:
    expected = write_bag(tmp_path / "b", storage, mode)
    if mode is CompressionMode.FILE:
        assert storage_file(tmp_path / "b").suffix == ".zstd"
    bag = Bag.open(tmp_path / "b")
    assert read(bag) == expected  # decompressed: the CDR bytes, never the zstd frames
    assert bag.problems == []
    assert bag.info.compression == f"{mode.name.lower()}/zstd"
    assert main(["info", str(tmp_path / "b")]) == 0
    out, err = capsys.readouterr()
    assert "Messages:          40" in out and err == ""


def test_file_mode_bare_file_and_corrupt_stream(tmp_path: Path) -> None:
    expected = write_bag(tmp_path / "b", "sqlite3", CompressionMode.FILE)
    f = storage_file(tmp_path / "b")
    assert read(Bag.open(f)) == expected  # a bare x.db3.zstd
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    bag = Bag.open(tmp_path / "b")
    assert read(bag) == []
    assert any("zstd" in str(p) and f.name in str(p) for p in bag.problems)


def test_message_mode_corrupt_frame_is_left_out(tmp_path: Path) -> None:
    expected = write_bag(tmp_path / "b", "sqlite3", CompressionMode.MESSAGE)
    db = storage_file(tmp_path / "b")
    con = sqlite3.connect(db)
    con.execute("UPDATE messages SET data = x'00112233' WHERE id = 3")
    con.execute("UPDATE messages SET data = ? WHERE id = 5", (serialize_message(String()),))
    con.commit()
    con.close()
    bag = Bag.open(tmp_path / "b")
    got = read(bag)
    assert got == [e for i, e in enumerate(expected) if i not in (2, 4)]
    assert sum("message left out" in str(p) for p in bag.problems) == 2


# --- 2. MCAP message encoding ---------------------------------------------------------------


def _set_mcap_encoding(path: Path, topic: str, encoding: str) -> None:
    """Rewrite a channel's message_encoding (same length, so offsets stay)."""
    data = path.read_bytes()
    name = topic.encode()
    old = struct.pack("<I", len(name)) + name + struct.pack("<I", 3) + b"cdr"
    assert len(encoding) == 3
    new = struct.pack("<I", len(name)) + name + struct.pack("<I", 3) + encoding.encode()
    assert data.count(old) >= 1
    path.write_bytes(data.replace(old, new))


def test_mcap_non_cdr_channel_is_reported_and_skipped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    expected = write_bag(tmp_path / "b", "mcap")
    _set_mcap_encoding(storage_file(tmp_path / "b"), "/a", "jsn")
    bag = Bag.open(tmp_path / "b")
    assert bag.info.topic("/a").serialization_format == "jsn"
    assert read(bag) == [e for e in expected if e[1] == "/b"]
    assert [m for m in bag.messages(topics=["/a"])] == []
    assert any("'jsn' is not cdr" in str(p) and "/a" in str(p) for p in bag.problems)
    assert main(["info", str(tmp_path / "b")]) == 3
    out, _ = capsys.readouterr()
    assert "Serialization Format: jsn" in out


def test_metadata_serialization_format_not_cdr(tmp_path: Path) -> None:
    expected = write_bag(tmp_path / "b", "sqlite3")
    meta = tmp_path / "b" / "metadata.yaml"
    meta.write_text(
        meta.read_text().replace("serialization_format: cdr", "serialization_format: json", 1)
    )
    bag = Bag.open(tmp_path / "b")
    skipped = {t.name for t in bag.info.topics if t.serialization_format == "json"}
    assert len(skipped) == 1
    assert read(bag) == [e for e in expected if e[1] not in skipped]


# --- 6. metadata.yaml vs storage ---------------------------------------------------------------


@pytest.mark.parametrize(
    "edit",
    [
        ("duration", lambda m: m["duration"].update(nanoseconds=m["duration"]["nanoseconds"] // 2)),
        ("late start", lambda m: m["starting_time"].update(nanoseconds_since_epoch=T0 + 20_000)),
        ("lying window", lambda m: m["starting_time"].update(nanoseconds_since_epoch=1)),
        ("count", lambda m: m.update(message_count=7)),
    ],
    ids=lambda e: e[0],
)
def test_storage_wins_over_metadata_window(tmp_path: Path, edit: tuple) -> None:
    import yaml

    expected = write_bag(tmp_path / "b", "mcap")
    path = tmp_path / "b" / "metadata.yaml"
    doc = yaml.safe_load(path.read_text())
    edit[1](doc["rosbag2_bagfile_information"])
    path.write_text(yaml.safe_dump(doc))
    bag = Bag.open(tmp_path / "b")
    assert (bag.info.start_ns, bag.info.end_ns) == (expected[0][0], expected[-1][0])
    assert bag.info.message_count == 40
    assert read(bag) == expected
    assert len(bag.problems) == 1 and not is_damage(bag.problems[0])
    assert "using the storage's" in str(bag.problems[0])


# --- 7. paths ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["tcm#2", "what?x=1", "a%20b", "p%3"])
def test_sqlite3_paths_with_uri_characters(tmp_path: Path, name: str) -> None:
    write_bag(tmp_path / "tcm", "sqlite3", n=4)  # the sibling a bad URI would open
    expected = write_bag(tmp_path / "src", "sqlite3")
    bag_dir = tmp_path / name
    bag_dir.mkdir()
    src = storage_file(tmp_path / "src")
    (bag_dir / f"{name}.db3").write_bytes(src.read_bytes())
    before = sorted(p.name for p in tmp_path.rglob("*"))
    for target in (bag_dir, bag_dir / f"{name}.db3"):
        bag = Bag.open(target)
        assert read(bag) == expected, target
        assert bag.problems == [] or all("metadata.yaml missing" in str(p) for p in bag.problems)
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing written


def test_sqlite3_reader_never_writes(tmp_path: Path) -> None:
    write_bag(tmp_path / "b", "sqlite3")
    for p in tmp_path.rglob("*"):
        p.chmod(0o555 if p.is_dir() else 0o444)
    before = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")}
    read(Bag.open(tmp_path / "b"))
    assert {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")} == before


def test_sqlite3_wal_not_checkpointed_is_read(tmp_path: Path) -> None:
    expected = write_bag(tmp_path / "b", "sqlite3")
    db = storage_file(tmp_path / "b")
    con = sqlite3.connect(db)
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA wal_autocheckpoint=0")
    extra = serialize_message(String(data="late"))
    con.execute(
        "INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)", (T0 + 10**6, extra)
    )
    con.commit()
    wal = Path(f"{db}-wal")
    copy = {p.name: p.read_bytes() for p in (db, wal)}
    con.close()  # closing checkpoints: put the un-checkpointed pair back
    for name, data in copy.items():
        (tmp_path / "b" / name).write_bytes(data)
    assert wal.stat().st_size
    bag = Bag.open(tmp_path / "b")
    got = read(bag)
    assert len(got) == 41 and got[:40] == expected and got[40][2] == extra


# --- 8. malformed metadata, odd files, bad rows -------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        "rosbag2_bagfile_information:\n  relative_file_paths: null\n",
        "rosbag2_bagfile_information:\n  relative_file_paths: b_0.db3\n",
        "rosbag2_bagfile_information:\n  relative_file_paths: 7\n  topics_with_message_count: 3\n",
        "rosbag2_bagfile_information:\n  topics_with_message_count: [1, {topic_metadata: 2}]\n",
        "a: " + "[" * 5000 + "]" * 5000 + "\n",
        "\x00\xff\xfe binary",
        "rosbag2_bagfile_information: [1, 2]\n",
    ],
    ids=["null", "string", "int", "bad topics", "deep", "binary", "list"],
)
def test_malformed_metadata_is_one_problem(tmp_path: Path, text: str) -> None:
    expected = write_bag(tmp_path / "b", "sqlite3")
    path = tmp_path / "b" / "metadata.yaml"
    path.write_bytes(text.encode("latin-1"))
    bag = Bag.open(tmp_path / "b")
    assert read(bag) == expected
    assert bag.problems and all("metadata.yaml" in str(p) for p in bag.problems)
    assert main(["info", str(tmp_path / "b")]) in (0, 3)


def test_symlink_loop_fifo_and_directory_named_like_storage(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    loop = tmp_path / "loop.mcap"
    loop.symlink_to(tmp_path / "loop.mcap")
    fifo = tmp_path / "pipe.db3"
    os.mkfifo(fifo)
    for path, why in ((loop, "symlink loop"), (fifo, "FIFO")):
        with pytest.raises(BagError, match=why):
            Bag.open(path)
        assert main(["info", str(path)]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and why in err[0]
    expected = write_bag(tmp_path / "b", "mcap")
    (tmp_path / "b" / "x.mcap").mkdir()
    os.mkfifo(tmp_path / "b" / "y.mcap")
    (tmp_path / "b" / "metadata.yaml").unlink()
    bag = Bag.open(tmp_path / "b")  # does not hang on the FIFO
    assert read(bag) == expected
    text = " ".join(str(p) for p in bag.problems)
    assert "x.mcap: storage file name on a directory" in text
    assert "y.mcap: storage file name on a FIFO" in text
    with pytest.raises(BagError, match=r"no \.db3 or \.mcap"):
        Bag.open(tmp_path / "b" / "x.mcap")


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files whatever their mode")
def test_unreadable_storage_file(tmp_path: Path) -> None:
    write_bag(tmp_path / "b", "mcap")
    storage_file(tmp_path / "b").chmod(0)
    bag = Bag.open(tmp_path / "b")
    assert read(bag) == []
    assert any("Permission denied" in str(p) for p in bag.problems)


@pytest.mark.parametrize("column", ["timestamp", "data"])
def test_text_in_sqlite3_columns_skips_those_rows(tmp_path: Path, column: str) -> None:
    expected = write_bag(tmp_path / "b", "sqlite3")
    con = sqlite3.connect(storage_file(tmp_path / "b"))
    con.execute(f"UPDATE messages SET {column} = 'oops' WHERE id IN (3, 30)")
    con.commit()
    con.close()
    bag = Bag.open(tmp_path / "b")
    got = read(bag)
    assert got == [e for i, e in enumerate(expected) if i not in (2, 29)]
    assert all(isinstance(d, bytes) for _, _, d in got)
    assert [str(p) for p in bag.problems if "2 row(s)" in str(p)]
    assert bag.info.message_count == 38


# --- 9. bounded MCAP chunks -------------------------------------------------------------------


def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(offset, record length incl. header) of each top-level chunk record."""
    out, off = [], 8
    while off + 9 <= len(data):
        op, n = data[off], struct.unpack_from("<Q", data, off + 1)[0]
        if op == 0x06:
            out.append((off, 9 + n))
        if op == 0x02:
            break
        off += 9 + n
    return out


def _many_chunks(tmp_path: Path) -> tuple[Path, list]:
    """An MCAP bag (rosbags' writer, zstd chunks) with several chunks."""
    msgs = []
    writer = Writer(tmp_path / "b", version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    conn = writer.add_connection("/a", "std_msgs/msg/String", typestore=typestore())
    for i in range(6000):
        data = serialize_message(String(data=os.urandom(200).hex()))
        writer.write(conn, T0 + i, data)
        msgs.append((T0 + i, "/a", data))
    writer.close()
    f = storage_file(tmp_path / "b")
    assert len(_chunks(f.read_bytes())) >= 3
    return f, msgs


def test_chunk_bomb_is_capped_at_its_declared_size(tmp_path: Path) -> None:
    f, msgs = _many_chunks(tmp_path)
    data = bytearray(f.read_bytes())
    off, _ = _chunks(bytes(data))[1]
    body = off + 9
    usize = struct.unpack_from("<Q", data, body + 16)[0]
    (clen,) = struct.unpack_from("<I", data, body + 28)
    csize_at = body + 32 + clen
    (csize,) = struct.unpack_from("<Q", data, csize_at)
    bomb = zstd.compress(b"\0" * (256 << 20))  # 256 MiB in a few KB
    assert len(bomb) < csize
    data[csize_at + 8 : csize_at + 8 + len(bomb)] = bomb
    data[csize_at : csize_at + 8] = struct.pack("<Q", len(bomb))
    f.write_bytes(bytes(data))
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    bag = Bag.open(tmp_path / "b")
    got = read(bag)
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown < 100 * 1024, f"RSS grew {grown} KiB"  # not 256 MiB
    assert usize < 256 << 20
    lost = [p for p in bag.problems if "chunk damaged" in str(p)]
    assert len(lost) == 1 and f"byte {off}" in str(lost[0])
    assert len(got) < len(msgs) and set(got) < set(msgs)
    assert got[-1] == msgs[-1]  # the chunks after it are read


@pytest.mark.parametrize("damage", ["bad length", "bad data"])
def test_corrupt_chunk_is_named_and_the_rest_read(tmp_path: Path, damage: str) -> None:
    f, msgs = _many_chunks(tmp_path)
    data = bytearray(f.read_bytes())
    off, _ = _chunks(bytes(data))[1]
    if damage == "bad length":
        data[off + 1 : off + 9] = struct.pack("<Q", 2**62)
    else:  # the zstd frame's magic and header (rosbags writes no chunk CRC to catch more)
        (clen,) = struct.unpack_from("<I", data, off + 9 + 28)
        start = off + 9 + 32 + clen + 8
        data[start : start + 8] = b"\xff" * 8
    f.write_bytes(bytes(data))
    bag = Bag.open(tmp_path / "b")
    got = read(bag)
    named = [p for p in bag.problems if f"chunk at byte {off}" in str(p)]
    assert len(named) == 1, bag.problems
    assert got[-1] == msgs[-1] and got[0] == msgs[0]
    assert set(got) <= set(msgs)
