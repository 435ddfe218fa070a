"""The sqlite3 storage: one ``.db3`` file of a rosbag2 bag, read with the standard library.

Read-only and immutable (the path percent-quoted into the URI); a file shorter than its
header says, or one with a non-empty ``-wal``, is read from a private copy; rows whose
timestamp is not an integer or whose data is not a blob are left out; a damaged database is
salvaged row by row (every problem goes to the bag's report).
"""

from __future__ import annotations

import atexit
import shutil
import sqlite3
import struct
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import quote

from gnc_replay.io.bag.metadata import FileRecord, TopicInfo, chunked, qos_from_yaml
from gnc_replay.io.bag.problems import Report

#: Rows per sqlite salvage block.
_SALVAGE_BLOCK = 256

#: The rows a bag can hold: an integer timestamp and a blob (anything else is left out).
_GOOD_ROW = "typeof(timestamp) = 'integer' AND typeof(data) = 'blob'"


def _row_key(row: tuple[Any, ...]) -> tuple[int, int]:
    ts, rid = row[0], row[1]
    return (ts if isinstance(ts, int) else -1, rid if isinstance(rid, int) else -1)


def _private_dir() -> Path:
    """A temporary directory of this process, removed at exit."""
    tmp = Path(tempfile.mkdtemp(prefix="gnc_replay_sqlite3_"))
    atexit.register(shutil.rmtree, tmp, True)
    return tmp


class Sqlite3File:
    """One ``.db3`` file, read with the standard library's sqlite3 (read-only, immutable)."""

    def __init__(self, path: Path, report: Report, name: str = "") -> None:
        self.path = path
        self.name = name or path.name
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
            report(f"cannot read sqlite3 database: {exc}", self.name)

    def _connect(self) -> sqlite3.Connection:
        """A read-only, immutable connection: SQLite writes nothing (no journal, no -shm).

        The path is percent-quoted into the URI (a ``#``, ``?`` or ``%xx`` in a name is
        part of the name).
        """
        uri = f"file:{quote(str(self._read_path.absolute()))}?mode=ro&immutable=1"
        return sqlite3.connect(uri, uri=True, check_same_thread=False)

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
        wal = self.path.with_name(self.path.name + "-wal")
        if wal.is_file() and wal.stat().st_size:
            self._read_with_wal(wal)
            return
        if have >= pages and size % page_size == 0:
            return
        copy = _private_dir() / self.path.name
        data = bytearray(self.path.read_bytes()[: have * page_size])
        data[28:32] = struct.pack(">I", have)
        copy.write_bytes(bytes(data))
        self._read_path = copy
        self.report(
            f"file truncated: {size} bytes, header says {pages * page_size}; "
            f"reading the {have} whole page(s) left",
            self.name,
        )

    def _read_with_wal(self, wal: Path) -> None:
        """A recording not checkpointed: its ``-wal`` holds messages an immutable read of
        the database alone would miss. Read a private copy of both (SQLite applies the log
        there; the bag is never written)."""
        tmp = _private_dir()
        shutil.copyfile(self.path, tmp / self.path.name)
        shutil.copyfile(wal, tmp / wal.name)
        con = sqlite3.connect(tmp / self.path.name)
        try:
            con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        finally:
            con.close()
        self._read_path = tmp / self.path.name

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
            for tid, n in con.execute(
                f"SELECT topic_id, count(*) FROM messages WHERE {_GOOD_ROW} GROUP BY topic_id"
            ):
                counts[tid] = n
            row = con.execute(
                f"SELECT min(timestamp), max(timestamp) FROM messages WHERE {_GOOD_ROW}"
            ).fetchone()
            if row and row[0] is not None:
                self.start_ns, self.end_ns = int(row[0]), int(row[1])
            bad = con.execute(f"SELECT count(*) FROM messages WHERE NOT ({_GOOD_ROW})").fetchone()
            if bad[0]:
                self.report(
                    f"{bad[0]} row(s) whose timestamp is not an integer or whose data is not "
                    "a blob; left out",
                    self.name,
                )
        except sqlite3.DatabaseError as exc:
            # Counting needs every page: a damaged file still has its topics; the stream
            # reports what it cannot read.
            self.report(f"cannot count messages: {exc}", self.name)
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
                    offered_qos=qos_from_yaml(qos),
                    serialization_format=fmt,
                )
            )
        self.count = sum(counts.values())

    def stream(
        self, topics: set[str] | None, start: int | None, stop: int | None
    ) -> Iterator[FileRecord]:
        """Messages in (timestamp, row id) order; on damage, salvage row by row."""
        for batch in self.batches(topics, start, stop):
            yield from batch

    def batches(
        self, topics: set[str] | None, start: int | None, stop: int | None, size: int = 256
    ) -> Iterator[list[FileRecord]]:
        """:meth:`stream` in lists of up to ``size`` records (one ``fetchmany`` each)."""
        if not self.readable:
            return
        ids = {
            tid: name for tid, name in self.topic_ids.items() if topics is None or name in topics
        }
        if not ids:
            return
        where = [f"topic_id IN ({','.join('?' * len(ids))})", _GOOD_ROW]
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
                cursor = con.execute(query, args)
                while rows := cursor.fetchmany(size):
                    last = rows[-1][0], rows[-1][1]
                    yield [(ts, rid, ids[tid], data) for ts, rid, tid, data in rows]
                return
            except sqlite3.DatabaseError as exc:
                where_msg = (
                    f"{self.name}: after message id {last[1]} (t={last[0]} ns)"
                    if last
                    else f"{self.name}: before the first message"
                )
                self.report(f"database damaged ({exc}); salvaging the readable rows", where_msg)
            yield from chunked(self._salvage(con, ids, last, start, stop), size)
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
        rows.sort(key=_row_key)
        kept = 0
        for ts, rid, tid, data in rows:
            if not (isinstance(ts, int) and isinstance(data, bytes)):
                continue
            if tid not in ids or (after is not None and (ts, rid) <= after):
                continue
            if (start is not None and ts < start) or (stop is not None and ts >= stop):
                continue
            kept += 1
            yield ts, rid, ids[tid], data
        self.report(
            f"salvaged {kept} more message(s); at least {lost} row(s) unreadable",
            f"{self.name}: message ids {lo}..{hi if hi is not None else '?'}",
        )
