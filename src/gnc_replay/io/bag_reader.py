"""Read rosbag2 bags for playback: raw CDR in time order, robust to damaged input.

What :class:`Bag` opens:

* a rosbag2 directory (``metadata.yaml`` + one or more ``.db3`` / ``.mcap`` files; split
  bags are merged in time order across their files);
* a directory whose ``metadata.yaml`` is missing (its storage files are read directly, and
  the missing file is reported);
* a bare ``.mcap`` or ``.db3`` file.

Messages come out as :class:`BagMessage` tuples ``(timestamp, bag, position, topic, data)``
with the serialized CDR bytes untouched (the player publishes them as they are). Order is
deterministic: by timestamp, ties by file order within a split bag, then by the order the
messages were written (sqlite3 row id; MCAP chunk then record order). :func:`merge` merges
several bags by ``(timestamp, bag index, position)``.

Damage never stops the stream: a truncated or corrupt file, a missing split file, a type
with no embedded definition that the type store does not know either, all become
:class:`~gnc_replay.errors.BagError` entries in :attr:`Bag.problems` (each naming the bag,
the topic when known, and the position), and everything still readable is yielded.
"""

from __future__ import annotations

import heapq
import re
import sqlite3
import struct
import threading
from array import array
from binascii import crc32
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from enum import Enum
from io import BytesIO
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml

from gnc_replay.errors import BagError

#: MCAP magic bytes (start and end of a file).
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Messages per chunk of an MCAP salvage scan / per sqlite salvage block.
_SALVAGE_BLOCK = 256

_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MSG_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, crc


class BagMessage(NamedTuple):
    """One serialized message of a bag.

    Attributes:
        timestamp: receive (log) time, UTC POSIX nanoseconds.
        bag: index of the bag in the play list.
        position: 0-based index in the bag's play order (from the start of the stream).
        topic: topic name as recorded.
        data: serialized CDR bytes, as recorded.
    """

    timestamp: int
    bag: int
    position: int
    topic: str
    data: bytes


class Storage(Enum):
    """Storage formats."""

    SQLITE3 = "sqlite3"
    MCAP = "mcap"


@dataclass(frozen=True)
class QosInfo:
    """The parts of a recorded (offered) QoS profile the player adapts to.

    Attributes:
        reliability: ``"reliable"``, ``"best_effort"`` or ``""`` (unknown).
        durability: ``"volatile"``, ``"transient_local"`` or ``""``.
        history: ``"keep_last"``, ``"keep_all"`` or ``""``.
        depth: history depth (0 when unknown).
    """

    reliability: str = ""
    durability: str = ""
    history: str = ""
    depth: int = 0


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag.

    Attributes:
        name: topic name.
        msgtype: ``pkg/msg/Name``.
        count: messages recorded on the topic (from the metadata or the storage).
        definition: embedded message definition ("" when the bag has none).
        definition_format: ``"ros2msg"``, ``"ros2idl"`` or ``""``.
        offered_qos: QoS profiles the recorded publishers offered.
        serialization_format: ``"cdr"`` for every bag the player can replay.
    """

    name: str
    msgtype: str
    count: int = 0
    definition: str = ""
    definition_format: str = ""
    offered_qos: tuple[QosInfo, ...] = ()
    serialization_format: str = "cdr"


@dataclass(frozen=True)
class BagInfo:
    """What a bag holds.

    Attributes:
        path: the bag (directory or file) as given.
        storage: storage format.
        files: storage files, in bag order.
        topics: topics, in bag order.
        start_ns: timestamp of the first message (0 if empty).
        end_ns: timestamp of the last message (0 if empty).
        message_count: messages in the bag.
        has_metadata: True when a ``metadata.yaml`` was read.
    """

    path: Path
    storage: Storage
    files: tuple[Path, ...]
    topics: tuple[TopicInfo, ...]
    start_ns: int
    end_ns: int
    message_count: int
    has_metadata: bool

    def topic(self, name: str) -> TopicInfo | None:
        """The topic called ``name``, or None."""
        return next((t for t in self.topics if t.name == name), None)


# --- helpers ------------------------------------------------------------------------


def _natural_key(path: Path) -> list[Any]:
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", path.name)]


def _qos_from_yaml(text: Any) -> tuple[QosInfo, ...]:
    """Offered QoS profiles from rosbag2's YAML (string or list; v9 names or old ints)."""
    if not text:
        return ()
    try:
        items = yaml.safe_load(text) if isinstance(text, str) else text
    except yaml.YAMLError:
        return ()
    if not isinstance(items, list):
        return ()
    names = {
        "reliability": {1: "reliable", 2: "best_effort"},
        "durability": {1: "transient_local", 2: "volatile"},
        "history": {1: "keep_last", 2: "keep_all"},
    }
    out = []
    for item in items:
        if not isinstance(item, dict):
            continue
        values: dict[str, str] = {}
        for key, table in names.items():
            raw = item.get(key, "")
            values[key] = table.get(raw, "") if isinstance(raw, int) else str(raw).lower()
        depth = item.get("depth", 0)
        out.append(QosInfo(depth=int(depth) if isinstance(depth, int) else 0, **values))
    return tuple(out)


def _known_type(msgtype: str) -> bool:
    """True when the project's type store (Jazzy + gnc_msgs) knows ``msgtype``."""
    from gnc_replay.io.bags import typestore

    return msgtype in typestore().fielddefs


# --- per-file readers ---------------------------------------------------------------

Report = Callable[[str, str], None]
#: (timestamp, sequence within the file, topic, data)
FileRecord = tuple[int, int, str, bytes]


class _Sqlite3File:
    """One ``.db3`` file, read with the standard library's sqlite3 (read-only, immutable)."""

    def __init__(self, path: Path, report: Report) -> None:
        self.path = path
        self.report = report
        self.topics: list[TopicInfo] = []
        self.topic_ids: dict[int, str] = {}
        self.start_ns = 0
        self.end_ns = 0
        self.count = 0
        self.readable = True
        self._read_path = path
        try:
            self._check_truncation()
            con = self._connect()
            try:
                self._read_topics(con)
            finally:
                con.close()
        except (sqlite3.Error, OSError) as exc:
            self.readable = False
            report(f"cannot read sqlite3 database: {exc}", f"{path.name}")

    def _connect(self) -> sqlite3.Connection:
        return sqlite3.connect(
            f"file:{self._read_path}?immutable=1&mode=ro", uri=True, check_same_thread=False
        )

    def _check_truncation(self) -> None:
        """A file shorter than its header says: read a copy whose header matches its size.

        SQLite refuses a database whose header counts more pages than the file holds; with
        the count patched, every intact page stays readable and the salvage finds them.
        """
        with self.path.open("rb") as f:
            header = f.read(100)
        if len(header) < 100 or not header.startswith(b"SQLite format 3\x00"):
            raise sqlite3.DatabaseError("not an SQLite 3 database (bad header)")
        (page_size,) = struct.unpack_from(">H", header, 16)
        page_size = 65536 if page_size == 1 else page_size
        (pages,) = struct.unpack_from(">I", header, 28)
        size = self.path.stat().st_size
        have = size // page_size
        if have >= pages and size % page_size == 0:
            return
        import atexit
        import shutil
        import tempfile

        tmp = Path(tempfile.mkdtemp(prefix="gnc_replay_salvage_"))
        atexit.register(shutil.rmtree, tmp, True)
        copy = tmp / self.path.name
        data = bytearray(self.path.read_bytes()[: have * page_size])
        data[28:32] = struct.pack(">I", have)
        copy.write_bytes(bytes(data))
        self._read_path = copy
        self.report(
            f"file truncated: {size} bytes, header says {pages * page_size}; "
            f"reading the {have} whole page(s) left",
            self.path.name,
        )

    def _read_topics(self, con: sqlite3.Connection) -> None:
        defs: dict[str, tuple[str, str]] = {}
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not {"messages", "topics"} <= tables:
            raise sqlite3.DatabaseError("no 'messages' and 'topics' tables")
        if "message_definitions" in tables:
            for name, enc, text in con.execute(
                "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
            ):
                defs[name] = (enc, text)
        cols = {r[1] for r in con.execute("PRAGMA table_info(topics)")}
        qos_col = "offered_qos_profiles" if "offered_qos_profiles" in cols else "''"
        counts: dict[int, int] = {}
        try:
            for tid, n in con.execute("SELECT topic_id, count(*) FROM messages GROUP BY topic_id"):
                counts[tid] = n
            row = con.execute("SELECT min(timestamp), max(timestamp) FROM messages").fetchone()
            if row and row[0] is not None:
                self.start_ns, self.end_ns = int(row[0]), int(row[1])
        except sqlite3.DatabaseError as exc:
            # Counting needs every page: a damaged file still has its topics; the stream
            # reports what it cannot read.
            self.report(f"cannot count messages: {exc}", self.path.name)
        for tid, name, msgtype, fmt, qos in con.execute(
            f"SELECT id, name, type, serialization_format, {qos_col} FROM topics ORDER BY id"
        ):
            enc, text = defs.get(msgtype, ("", ""))
            self.topic_ids[int(tid)] = name
            self.topics.append(
                TopicInfo(
                    name=name,
                    msgtype=msgtype,
                    count=counts.get(tid, 0),
                    definition=text if enc else "",
                    definition_format=enc if text else "",
                    offered_qos=_qos_from_yaml(qos),
                    serialization_format=fmt,
                )
            )
        self.count = sum(counts.values())

    def stream(
        self, topics: set[str] | None, start: int | None, stop: int | None
    ) -> Iterator[FileRecord]:
        """Messages in (timestamp, row id) order; on damage, salvage row by row."""
        if not self.readable:
            return
        ids = {
            tid: name for tid, name in self.topic_ids.items() if topics is None or name in topics
        }
        if not ids:
            return
        where = [f"topic_id IN ({','.join('?' * len(ids))})"]
        args: list[int] = list(ids)
        if start is not None:
            where.append("timestamp >= ?")
            args.append(start)
        if stop is not None:
            where.append("timestamp < ?")
            args.append(stop)
        query = (
            "SELECT timestamp, id, topic_id, data FROM messages WHERE "
            + " AND ".join(where)
            + " ORDER BY timestamp, id"
        )
        con = self._connect()
        last: tuple[int, int] | None = None
        try:
            try:
                for ts, rid, tid, data in con.execute(query, args):
                    last = (ts, rid)
                    yield ts, rid, ids[tid], data
                return
            except sqlite3.DatabaseError as exc:
                where_msg = (
                    f"{self.path.name}: after message id {last[1]} (t={last[0]} ns)"
                    if last
                    else f"{self.path.name}: before the first message"
                )
                self.report(f"database damaged ({exc}); salvaging the readable rows", where_msg)
            yield from self._salvage(con, ids, last, start, stop)
        finally:
            con.close()

    def _salvage(
        self,
        con: sqlite3.Connection,
        ids: dict[int, str],
        after: tuple[int, int] | None,
        start: int | None,
        stop: int | None,
    ) -> Iterator[FileRecord]:
        """Read rows by id in blocks, then one by one where a block fails; yield sorted."""
        try:
            lo, hi = con.execute("SELECT min(id), max(id) FROM messages").fetchone()
        except sqlite3.DatabaseError:
            lo, hi = 1, None
        if lo is None:
            return
        rows: list[tuple[int, int, int, bytes]] = []
        lost = 0
        empty = 0
        a = int(lo)
        select = "SELECT timestamp, id, topic_id, data FROM messages"
        while hi is None or a <= hi:
            try:
                got = con.execute(
                    f"{select} WHERE id >= ? AND id < ?", (a, a + _SALVAGE_BLOCK)
                ).fetchall()
            except sqlite3.DatabaseError:
                got = []
                for rid in range(a, a + _SALVAGE_BLOCK):
                    try:
                        row = con.execute(f"{select} WHERE id = ?", (rid,)).fetchone()
                    except sqlite3.DatabaseError:
                        lost += 1
                        continue
                    if row:
                        got.append(row)
            empty = 0 if got else empty + 1
            if hi is None and empty > 4:
                break
            rows.extend(got)
            a += _SALVAGE_BLOCK
        rows.sort()
        kept = 0
        for ts, rid, tid, data in rows:
            if tid not in ids or (after is not None and (ts, rid) <= after):
                continue
            if (start is not None and ts < start) or (stop is not None and ts >= stop):
                continue
            kept += 1
            yield ts, rid, ids[tid], data
        self.report(
            f"salvaged {kept} more message(s); at least {lost} row(s) unreadable",
            f"{self.path.name}: message ids {lo}..{hi if hi is not None else '?'}",
        )


@dataclass
class _Chunk:
    """Where an MCAP chunk (or a run of unchunked messages) lies.

    Attributes:
        offset: byte offset of the chunk record (-1 for loose top-level messages).
        start_ns: first message time the chunk announces.
        end_ns: last message time the chunk announces.
        expected: messages the index promises (-1 when unknown).
        records: records already read by a scan (loose messages, a cut-short chunk).
    """

    offset: int
    start_ns: int
    end_ns: int
    expected: int = -1
    records: bytes | None = None


#: Record opcodes that may appear inside a chunk.
_CHUNK_OPS = frozenset((0x03, 0x04, 0x05))


_DTYPES = {"Q": np.uint64, "q": np.int64, "H": np.uint16}


class _ChunkIndex:
    """The selected messages of a decoded chunk, as flat arrays into its records buffer.

    Attributes:
        times: log time of each message.
        seqs: record index of each message among the chunk's messages.
        offsets: byte offset of each message's payload in the records buffer.
        lengths: payload length in bytes.
        channels: channel id.
    """

    __slots__ = ("channels", "lengths", "offsets", "seqs", "times")

    def __init__(self) -> None:
        self.times = array("Q")
        self.seqs = array("q")
        self.offsets = array("q")
        self.lengths = array("q")
        self.channels = array("H")

    def add(self, log_time: int, seq: int, offset: int, length: int, cid: int) -> None:
        """Append one message."""
        self.times.append(log_time)
        self.seqs.append(seq)
        self.offsets.append(offset)
        self.lengths.append(length)
        self.channels.append(cid)

    def messages(
        self, records: bytes, cids: dict[int, str], k: int
    ) -> Iterator[tuple[int, int, int, str, bytes]]:
        """The messages as ``(t, k, record index, topic, data)``, stably sorted by time.

        Args:
            records: the decompressed records the offsets point into.
            cids: topic of each channel id.
            k: the chunk's order in the file.
        """
        stamps = np.frombuffer(self.times, dtype=np.uint64)
        columns: tuple[array[int], ...] = (
            self.times,
            self.seqs,
            self.offsets,
            self.lengths,
            self.channels,
        )
        if len(stamps) > 1 and bool(np.any(stamps[1:] < stamps[:-1])):
            order = np.argsort(stamps, kind="stable")
            columns = tuple(
                array(c.typecode, np.frombuffer(c, dtype=_DTYPES[c.typecode])[order].tobytes())
                for c in columns
            )
        del stamps
        for t, seq, off, length, cid in zip(*columns, strict=True):
            yield t, k, seq, cids[cid], records[off : off + length]


class _McapFile:
    """One ``.mcap`` file: index from its summary, or a record-by-record scan if damaged."""

    def __init__(self, path: Path, report: Report) -> None:
        self.path = path
        self.report = report
        self.schemas: dict[int, tuple[str, str, str]] = {}  # id -> name, encoding, text
        self.channels: dict[int, tuple[str, str, bytes]] = {}  # id -> topic, type, metadata
        self.chunks: list[_Chunk] = []
        self.counts: dict[int, int] = {}
        self.start_ns = 0
        self.end_ns = 0
        self.count = 0
        self.readable = True
        self.topics: list[TopicInfo] = []
        try:
            self._open_indexed()
        except Exception as exc:  # any damage to the summary: fall back to a scan
            self.schemas.clear()
            self.channels.clear()
            self.chunks.clear()
            self.counts.clear()
            self._scan(str(exc).rstrip("."))
        self._make_topics()

    def _open_indexed(self) -> None:
        from rosbags.rosbag2.storage_mcap import McapReader

        reader = McapReader(self.path)
        reader.open()
        try:
            if not reader.chunks:
                raise BagError("no chunk index")
            for chunk in reader.chunks:
                self.chunks.append(
                    _Chunk(
                        chunk.chunk_start_offset,
                        chunk.message_start_time,
                        chunk.message_end_time,
                        sum(chunk.channel_count.values()),
                    )
                )
            for cid, ch in reader.channels.items():
                self.channels[cid] = (ch.topic, ch.schema, ch.metadata)
            for sid, sc in reader.schemas.items():
                self.schemas[sid] = (sc.name, sc.encoding, sc.data)
            for conn in reader.connections:
                self.counts[conn.id] = conn.msgcount
            self.count = reader.metadata.message_count
            if self.count:
                self.start_ns = reader.metadata.start_time
                self.end_ns = reader.metadata.end_time - 1
        finally:
            reader.close()
        self.chunks.sort(key=lambda c: c.offset)

    def _scan(self, why: str) -> None:
        """Walk the records from the start, keeping every readable message; stop at damage."""
        size = self.path.stat().st_size
        loose = BytesIO()
        loose_lo, loose_hi = 2**63 - 1, 0
        problem = ""
        with self.path.open("rb") as bio:
            if bio.read(8) != MCAP_MAGIC:
                self.readable = False
                self.report("not an MCAP file (bad magic)", self.path.name)
                return
            while True:
                pos = bio.tell()
                head = bio.read(9)
                if not head:
                    problem = "file ends without a footer (truncated)"
                    break
                if len(head) < 9:
                    problem = f"record header at byte {pos} cut short (truncated)"
                    break
                op, length = head[0], _U64.unpack_from(head, 1)[0]
                if op == 0x02:  # footer: the file is complete
                    break
                body = bio.read(min(length, max(0, size - pos - 9)))
                cut = len(body) < length
                if op == 0x06:
                    records, _ = _decode_chunk(body, partial=True)
                    _, times, _ = self._walk(records, None, -1, 2**63)
                    if times is not None:
                        self.chunks.append(
                            _Chunk(pos, times[0], times[1], times[2], records if cut else None)
                        )
                    # Damage inside the chunk is reported when it is streamed.
                elif op in _CHUNK_OPS and not cut:
                    _, times, _ = self._walk(head + body, None, -1, 2**63)
                    if op == 0x05 and times:
                        loose.write(head + body)
                        loose_lo, loose_hi = min(loose_lo, times[0]), max(loose_hi, times[1])
                if cut:
                    problem = f"record 0x{op:02x} at byte {pos} cut short (truncated file)"
                    break
        if loose.tell():
            self.chunks.append(_Chunk(-1, loose_lo, loose_hi, -1, loose.getvalue()))
        self.chunks.sort(key=lambda c: c.offset)
        self.count = sum(self.counts.values())
        if self.count:
            self.start_ns = min(c.start_ns for c in self.chunks)
            self.end_ns = max(c.end_ns for c in self.chunks)
        if problem:
            self.report(
                f"summary unreadable ({why}); {problem}; "
                f"{self.count} message(s) recovered by a scan",
                self.path.name,
            )

    def _walk(
        self, records: bytes, cids: dict[int, str] | None, lo: int, hi: int
    ) -> tuple[_ChunkIndex | None, tuple[int, int, int] | None, str]:
        """Parse records: schemas, channels and messages.

        With ``cids`` None, index only (register schemas/channels, count messages per
        channel). Otherwise index the messages of those channels with ``lo <= t < hi``.

        Returns:
            (the selected messages' index, None when ``cids`` is None; (first t, last t,
            n) or None; damage description or "").
        """
        out = None if cids is None else _ChunkIndex()
        wanted = cids or {}
        first, last, n = 2**63 - 1, 0, 0
        off, size, seq = 0, len(records), 0
        damage = ""
        while off < size:
            if off + 9 > size:
                damage = f"record header cut short at chunk byte {off}"
                break
            op = records[off]
            (length,) = _U64.unpack_from(records, off + 1)
            body = off + 9
            if op not in _CHUNK_OPS:
                damage = f"unexpected record 0x{op:02x} at chunk byte {off}"
                break
            if body + length > size:
                damage = f"record 0x{op:02x} cut short at chunk byte {off}"
                break
            try:
                if op == 0x05:
                    if length < _MSG_HEAD.size:
                        damage = f"message record too short at chunk byte {off}"
                        break
                    cid, _, log_time, _ = _MSG_HEAD.unpack_from(records, body)
                    if cid not in self.channels:
                        damage = f"message of unknown channel {cid} at chunk byte {off}"
                        break
                    first, last, n = min(first, log_time), max(last, log_time), n + 1
                    if out is None:
                        self.counts[cid] = self.counts.get(cid, 0) + 1
                    elif cid in wanted and lo <= log_time < hi:
                        hsize = _MSG_HEAD.size
                        out.add(log_time, seq, body + hsize, length - hsize, cid)
                    seq += 1
                elif op == 0x03:
                    self._schema(records[body : body + length])
                else:
                    self._channel(records[body : body + length])
            except (struct.error, UnicodeDecodeError) as exc:
                damage = f"record 0x{op:02x} at chunk byte {off} malformed ({exc})"
                break
            off = body + length
        return out, ((first, last, n) if n else None), damage

    def _schema(self, rec: bytes) -> None:
        (sid,) = _U16.unpack_from(rec, 0)
        name, off = _string(rec, 2)
        enc, off = _string(rec, off)
        text, _ = _string(rec, off)
        self.schemas.setdefault(sid, (name, enc, text))

    def _channel(self, rec: bytes) -> None:
        cid, sid = struct.unpack_from("<HH", rec, 0)
        topic, off = _string(rec, 4)
        _, off = _string(rec, off)  # message encoding
        (ln,) = _U32.unpack_from(rec, off)
        schema = self.schemas.get(sid, ("", "", ""))[0]
        self.channels.setdefault(cid, (topic, schema, rec[off + 4 : off + 4 + ln]))

    def _make_topics(self) -> None:
        by_name = {name: (enc, text) for name, enc, text in self.schemas.values()}
        seen: dict[str, TopicInfo] = {}
        for cid, (topic, msgtype, meta) in sorted(self.channels.items()):
            count = self.counts.get(cid, 0)
            if topic in seen:
                seen[topic] = _replace(seen[topic], count=seen[topic].count + count)
                continue
            enc, text = by_name.get(msgtype, ("", ""))
            seen[topic] = TopicInfo(
                name=topic,
                msgtype=msgtype,
                count=count,
                definition=text if enc else "",
                definition_format=enc if text else "",
                offered_qos=_qos_from_mcap_metadata(meta),
            )
        self.topics = list(seen.values())

    def stream(
        self, topics: set[str] | None, start: int | None, stop: int | None
    ) -> Iterator[FileRecord]:
        """Messages merged across chunks by (timestamp, chunk order, record order)."""
        if not self.readable or not self.chunks:
            return
        cids = {
            cid: topic
            for cid, (topic, _, _) in self.channels.items()
            if topics is None or topic in topics
        }
        if not cids:
            return
        lo = -1 if start is None else start
        hi = 2**63 if stop is None else stop
        with self.path.open("rb") as bio:
            sources = [
                self._chunk_messages(bio, k, chunk, cids, lo, hi)
                for k, chunk in enumerate(self.chunks)
                if chunk.end_ns >= lo and chunk.start_ns < hi
            ]
            merged = sources[0] if len(sources) == 1 else heapq.merge(*sources)
            for ts, _, seq, topic, data in merged:
                if seq >= 0:
                    yield ts, seq, topic, data

    def _chunk_messages(
        self, bio: Any, k: int, chunk: _Chunk, cids: dict[int, str], lo: int, hi: int
    ) -> Iterator[tuple[int, int, int, str, bytes]]:
        """One chunk's messages, stably sorted by time (decoded lazily, on first pull)."""
        # First a sentinel, so heapq.merge decodes a chunk only when its turn comes.
        yield (chunk.start_ns, k, -1, "", b"")
        where = f"{self.path.name}: chunk at byte {chunk.offset}, t={chunk.start_ns} ns"
        damage = ""
        if chunk.records is not None:
            records = chunk.records
        else:
            bio.seek(chunk.offset)
            head = bio.read(9)
            length = _U64.unpack_from(head, 1)[0] if len(head) == 9 else 0
            body = bio.read(length)
            records, damage = _decode_chunk(body, partial=len(body) < length or not length)
            del body
        index, times, walk_damage = self._walk(records, cids, lo, hi)
        found = times[2] if times else 0
        if damage or walk_damage or (chunk.expected >= 0 and found < chunk.expected):
            why = damage or walk_damage or "fewer messages than its index lists"
            self.report(
                f"chunk damaged ({why}); {found} of "
                f"{chunk.expected if chunk.expected >= 0 else '?'} message(s) readable",
                where,
            )
        if index is not None:
            yield from index.messages(records, cids, k)


def _string(buf: bytes, off: int) -> tuple[str, int]:
    (ln,) = _U32.unpack_from(buf, off)
    end = off + 4 + ln
    if end > len(buf):
        raise struct.error("string runs past its record")
    return buf[off + 4 : end].decode(), end


def _decode_chunk(body: bytes, partial: bool = False) -> tuple[bytes, str]:
    """Decompress a chunk record body; check size and CRC.

    Args:
        body: the chunk record's body (maybe cut short when ``partial``).
        partial: decode whatever a cut-short body still holds.

    Returns:
        (records, damage description or "").
    """
    try:
        _, _, usize, crc = _CHUNK_HEAD.unpack_from(body, 0)
        compression, off = _string(body, _CHUNK_HEAD.size)
        (csize,) = _U64.unpack_from(body, off)
    except (struct.error, UnicodeDecodeError) as exc:
        return b"", f"chunk header unreadable ({exc})"
    data = body[off + 8 : off + 8 + csize]
    short = len(data) < csize
    try:
        if compression == "":
            raw = bytes(data)
        elif compression == "zstd":
            from backports import zstd

            raw = zstd.ZstdDecompressor().decompress(data)
        elif compression == "lz4":
            from lz4.frame import LZ4FrameDecompressor

            raw = LZ4FrameDecompressor().decompress(data)
        else:
            return b"", f"unsupported chunk compression {compression!r}"
    except Exception as exc:
        return b"", f"cannot decompress ({exc})"
    if short:
        return raw, f"compressed data cut short ({len(data)} of {csize} bytes)"
    if len(raw) != usize:
        return raw, f"size mismatch: expected {usize} bytes, got {len(raw)}"
    if crc and crc32(raw) != crc:
        return raw, "checksum mismatch"
    return raw, ""


def _replace(topic: TopicInfo, **changes: Any) -> TopicInfo:
    from dataclasses import replace

    return replace(topic, **changes)


def _qos_from_mcap_metadata(meta: bytes) -> tuple[QosInfo, ...]:
    off = 0
    try:
        while off < len(meta):
            key, off = _string(meta, off)
            value, off = _string(meta, off)
            if key == "offered_qos_profiles":
                return _qos_from_yaml(value)
    except (struct.error, UnicodeDecodeError):
        pass
    return ()


def _open_file(path: Path, report: Report) -> _Sqlite3File | _McapFile:
    if path.suffix == ".mcap":
        return _McapFile(path, report)
    return _Sqlite3File(path, report)


# --- bags ---------------------------------------------------------------------------


@dataclass
class Bag:
    """An open bag: its :class:`BagInfo`, its problems, and a message stream.

    Use :meth:`open`; then :meth:`messages` as often as needed (each call is a fresh
    stream, so seeking and looping re-read from the storage).

    Attributes:
        info: what the bag holds.
        index: position of this bag in the play list (``BagMessage.bag``).
        problems: damage found so far (grows while streaming; thread-safe appends).
    """

    info: BagInfo
    index: int = 0
    problems: list[BagError] = field(default_factory=list)
    _files: list[_Sqlite3File | _McapFile] = field(default_factory=list, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _seen: set[str] = field(default_factory=set, repr=False)

    def report(self, message: str, where: str) -> None:
        """Record a problem once (``where`` is prefixed with the bag path)."""
        full = f"{self.info.path}: {where}" if where else str(self.info.path)
        key = f"{full}|{message}"
        with self._lock:
            if key in self._seen:
                return
            self._seen.add(key)
            self.problems.append(BagError(message, full))

    @classmethod
    def open(cls, path: Path | str, index: int = 0) -> Bag:
        """Open a bag directory or a bare storage file.

        Raises:
            BagError: when nothing at all can be read (no such path, no storage file,
                unreadable metadata and no storage file).
        """
        path = Path(path)
        bag = cls(info=BagInfo(path, Storage.SQLITE3, (), (), 0, 0, 0, False), index=index)
        if not path.exists():
            raise BagError("no such bag", str(path))
        meta: dict[str, Any] | None = None
        files: list[Path]
        if path.is_dir():
            meta_path = path / "metadata.yaml"
            if meta_path.exists():
                try:
                    loaded = yaml.safe_load(meta_path.read_text())
                    meta = loaded["rosbag2_bagfile_information"]
                    if not isinstance(meta, dict):
                        raise TypeError("not a mapping")
                except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
                    bag.report(f"metadata.yaml unreadable ({exc}); reading storage files", "")
                    meta = None
            else:
                bag.report("metadata.yaml missing; reading the storage files directly", "")
            found = sorted(
                [p for p in path.iterdir() if p.suffix in (".db3", ".mcap")], key=_natural_key
            )
            if meta is not None:
                listed = [path / Path(p).name for p in meta.get("relative_file_paths", [])]
                missing = [p for p in listed if not p.exists()]
                for p in missing:
                    bag.report("split file listed in metadata.yaml is missing", p.name)
                files = [p for p in listed if p.exists()] or found
            else:
                files = found
            if not files:
                raise BagError("no .db3 or .mcap storage file", str(path))
        elif path.suffix in (".db3", ".mcap"):
            files = [path]
        else:
            raise BagError(
                f"not a bag (directory, .db3 or .mcap): suffix {path.suffix!r}", str(path)
            )
        storages = {".db3": Storage.SQLITE3, ".mcap": Storage.MCAP}
        kinds = {storages[p.suffix] for p in files}
        if len(kinds) > 1:
            raise BagError("bag mixes sqlite3 and mcap files", str(path))
        opened = [_open_file(p, bag.report) for p in files]
        bag._files = opened
        intact = not any(is_damage(p) for p in bag.problems)
        bag.info = _merge_info(path, kinds.pop(), files, opened, meta, bag.report, intact)
        return bag

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start: int | None = None,
        stop: int | None = None,
    ) -> Iterator[BagMessage]:
        """Messages in play order, ``start <= timestamp < stop`` (ns; None = open).

        Args:
            topics: topic names to read (None = all).
            start: first timestamp, inclusive.
            stop: last timestamp, exclusive.
        """
        wanted = set(topics) if topics is not None else None
        streams = [f.stream(wanted, start, stop) for f in self._files]
        if len(streams) == 1:
            source: Iterator[Any] = ((ts, 0, seq, t, d) for ts, seq, t, d in streams[0])
        else:
            source = heapq.merge(
                *(((ts, k, seq, t, d) for ts, seq, t, d in s) for k, s in enumerate(streams))
            )
        index = self.index
        for position, (ts, _, _, topic, data) in enumerate(source):
            yield BagMessage(ts, index, position, topic, data)


def _merge_info(
    path: Path,
    storage: Storage,
    files: list[Path],
    opened: list[_Sqlite3File | _McapFile],
    meta: dict[str, Any] | None,
    report: Report,
    intact: bool = True,
) -> BagInfo:
    """Combine metadata.yaml (when present: its counts and times win) with the files.

    When the storage files were read without damage (``intact``), metadata.yaml must agree
    with them: a per-topic count or a type that differs is reported (the storage wins for
    types; the larger count is kept for progress estimates).
    """
    topics: dict[str, TopicInfo] = {}
    for f in opened:
        for t in f.topics:
            old = topics.get(t.name)
            if old is None:
                topics[t.name] = t
            elif old.msgtype != t.msgtype:
                report(f"type {t.msgtype} differs from {old.msgtype} in an earlier file", t.name)
            else:
                topics[t.name] = _replace(
                    old,
                    count=old.count + t.count,
                    definition=old.definition or t.definition,
                    definition_format=old.definition_format or t.definition_format,
                )
    live = [f for f in opened if f.count]
    start_ns = min((f.start_ns for f in live), default=0)
    end_ns = max((f.end_ns for f in live), default=0)
    count = sum(f.count for f in opened)
    if meta is not None:
        for entry in meta.get("topics_with_message_count", []) or []:
            try:
                tm = entry["topic_metadata"]
                name, msgtype = tm["name"], tm["type"]
                n = int(entry.get("message_count", 0))
            except (KeyError, TypeError, ValueError):
                continue
            qos = _qos_from_yaml(tm.get("offered_qos_profiles", ""))
            old = topics.get(name)
            if old is None:
                topics[name] = TopicInfo(
                    name=name,
                    msgtype=msgtype,
                    count=n,
                    offered_qos=qos,
                    serialization_format=tm.get("serialization_format", "cdr"),
                )
            else:
                if msgtype != old.msgtype:
                    report(
                        f"metadata.yaml says type {msgtype}, the storage {old.msgtype}; "
                        "playing it as the storage's type",
                        f"metadata.yaml: {name}",
                    )
                if intact and n != old.count:
                    report(
                        f"metadata.yaml says {n} message(s), the storage holds {old.count}",
                        f"metadata.yaml: {name}",
                    )
                topics[name] = _replace(
                    old, count=max(n, old.count), offered_qos=qos or old.offered_qos
                )
        try:
            m_count = int(meta["message_count"])
            m_start = int(meta["starting_time"]["nanoseconds_since_epoch"])
            m_end = m_start + int(meta["duration"]["nanoseconds"])
            if m_count >= count and m_count:
                count, start_ns, end_ns = m_count, m_start, m_end
        except (KeyError, TypeError, ValueError):
            pass
    for t in topics.values():
        if t.serialization_format != "cdr":
            report(f"serialization format {t.serialization_format!r} is not cdr", t.name)
        if not t.definition and not _known_type(t.msgtype):
            report(f"type {t.msgtype} unknown and no definition embedded", t.name)
        if t.count == 0:
            report(f"topic has no messages ({t.msgtype})", t.name)
    return BagInfo(
        path=path,
        storage=storage,
        files=tuple(files),
        topics=tuple(topics.values()),
        start_ns=start_ns,
        end_ns=end_ns,
        message_count=count,
        has_metadata=meta is not None,
    )


def merge(streams: list[Iterator[BagMessage]]) -> Iterator[BagMessage]:
    """Merge bags' streams by (timestamp, bag index, position): deterministic ties."""
    if len(streams) == 1:
        return streams[0]
    return heapq.merge(*streams)


def is_damage(problem: BagError) -> bool:
    """True for problems that mean damaged or partial input (exit code 3).

    An empty topic is reported but is not damage: rosbag2 records topics nobody published.
    """
    return "topic has no messages" not in str(problem)
