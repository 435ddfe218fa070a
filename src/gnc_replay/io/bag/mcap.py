"""The MCAP storage: one ``.mcap`` file of a rosbag2 bag.

An intact file is indexed from its summary (rosbags' reader); a damaged one is scanned
record by record, keeping every readable message. Chunks are decoded lazily, one at a
time, as the merged stream reaches them.
"""

from __future__ import annotations

import heapq
import struct
from array import array
from binascii import crc32
from collections.abc import Iterator
from dataclasses import dataclass, replace
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np

from gnc_replay.errors import BagError
from gnc_replay.io.bag.metadata import FileRecord, QosInfo, TopicInfo, chunked, qos_from_yaml
from gnc_replay.io.bag.problems import Report

#: MCAP magic bytes (start and end of a file).
MCAP_MAGIC = b"\x89MCAP0\r\n"

_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MSG_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, crc

#: The largest uncompressed chunk read (bytes); a chunk declaring more is skipped.
CHUNK_LIMIT = 1 << 30


@dataclass
class _Chunk:
    """Where an MCAP chunk (or a run of unchunked messages) lies.

    Attributes:
        offset: byte offset of the chunk record (-1 for loose top-level messages).
        start_ns: first message time the chunk announces.
        end_ns: last message time the chunk announces.
        expected: messages the index promises (-1 when unknown).
        records: records already read by a scan (loose messages, a cut-short chunk).
        length: the chunk record's length the index gives, opcode and length prefix
            included (-1 when unknown).
    """

    offset: int
    start_ns: int
    end_ns: int
    expected: int = -1
    records: bytes | None = None
    length: int = -1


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


class McapFile:
    """One ``.mcap`` file: index from its summary, or a record-by-record scan if damaged."""

    def __init__(self, path: Path, report: Report, name: str = "") -> None:
        self.path = path
        self.name = name or path.name
        self.report = report
        self.schemas: dict[int, tuple[str, str, str]] = {}  # id -> name, encoding, text
        # id -> topic, type, metadata, message encoding
        self.channels: dict[int, tuple[str, str, bytes, str]] = {}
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
                        length=chunk.chunk_length,
                    )
                )
            for cid, ch in reader.channels.items():
                self.channels[cid] = (ch.topic, ch.schema, ch.metadata, ch.message_encoding)
            for sid, sc in reader.schemas.items():
                self.schemas[sid] = (sc.name, sc.encoding, sc.data)
            for conn in reader.connections:
                self.counts[conn.id] = conn.msgcount
            self.count = reader.metadata.message_count
            if self.count:  # the chunk index, nearer the data than the statistics record
                self.start_ns = min(c.start_ns for c in self.chunks)
                self.end_ns = max(c.end_ns for c in self.chunks)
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
                self.report("not an MCAP file (bad magic)", self.name)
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
                self.name,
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
        encoding, off = _string(rec, off)
        (ln,) = _U32.unpack_from(rec, off)
        schema = self.schemas.get(sid, ("", "", ""))[0]
        self.channels.setdefault(cid, (topic, schema, rec[off + 4 : off + 4 + ln], encoding))

    def _make_topics(self) -> None:
        by_name = {name: (enc, text) for name, enc, text in self.schemas.values()}
        seen: dict[str, TopicInfo] = {}
        for cid, (topic, msgtype, meta, encoding) in sorted(self.channels.items()):
            count = self.counts.get(cid, 0)
            if topic in seen:
                seen[topic] = replace(seen[topic], count=seen[topic].count + count)
                continue
            enc, text = by_name.get(msgtype, ("", ""))
            seen[topic] = TopicInfo(
                name=topic,
                msgtype=msgtype,
                count=count,
                definition=text if enc else "",
                definition_format=enc if text else "",
                offered_qos=_qos_from_mcap_metadata(meta),
                serialization_format=encoding,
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
            for cid, (topic, *_) in self.channels.items()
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

    def batches(
        self, topics: set[str] | None, start: int | None, stop: int | None, size: int = 256
    ) -> Iterator[list[FileRecord]]:
        """:meth:`stream` in lists of up to ``size`` records."""
        return chunked(self.stream(topics, start, stop), size)

    def _chunk_messages(
        self, bio: Any, k: int, chunk: _Chunk, cids: dict[int, str], lo: int, hi: int
    ) -> Iterator[tuple[int, int, int, str, bytes]]:
        """One chunk's messages, stably sorted by time (decoded lazily, on first pull)."""
        # First a sentinel, so heapq.merge decodes a chunk only when its turn comes.
        yield (chunk.start_ns, k, -1, "", b"")
        where = f"{self.name}: chunk at byte {chunk.offset}, t={chunk.start_ns} ns"
        damage = ""
        if chunk.records is not None:
            records = chunk.records
        else:
            records, damage = _read_chunk(bio, chunk)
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


def _read_chunk(bio: Any, chunk: _Chunk) -> tuple[bytes, str]:
    """Read and decode the chunk record at ``chunk.offset`` (its length from the index when
    known: a damaged record header does not make it read past its end)."""
    bio.seek(chunk.offset)
    head = bio.read(9)
    if len(head) < 9:
        return b"", "chunk record header cut short"
    op, length = head[0], _U64.unpack_from(head, 1)[0]
    damage = ""
    if chunk.length >= 9 and (op != 0x06 or length != chunk.length - 9):
        damage = f"record header says op 0x{op:02x}, {length} bytes; the index {chunk.length - 9}"
        length = chunk.length - 9
    body = bio.read(length)
    records, why = _decode_chunk(body, partial=len(body) < length or not length)
    return records, damage or why


def _decode_chunk(body: bytes, partial: bool = False) -> tuple[bytes, str]:
    """Decompress a chunk record body, to at most its declared uncompressed size (and
    :data:`CHUNK_LIMIT`); check size and CRC.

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
    if usize > CHUNK_LIMIT:
        return b"", f"declared uncompressed size {usize} bytes is over {CHUNK_LIMIT}"
    try:
        if compression == "":
            raw = bytes(data)
        elif compression == "zstd":
            from backports import zstd

            raw = zstd.ZstdDecompressor().decompress(data, max_length=usize + 1)
        elif compression == "lz4":
            from lz4.frame import LZ4FrameDecompressor

            raw = LZ4FrameDecompressor().decompress(data, max_length=usize + 1)
        else:
            return b"", f"unsupported chunk compression {compression!r}"
    except Exception as exc:
        return b"", f"cannot decompress ({exc})"
    if short:
        return raw[:usize], f"compressed data cut short ({len(data)} of {csize} bytes)"
    if len(raw) > usize:
        return raw[:usize], f"inflates past its declared size of {usize} bytes"
    if len(raw) != usize:
        return raw, f"size mismatch: expected {usize} bytes, got {len(raw)}"
    if crc and crc32(raw) != crc:
        return raw, "checksum mismatch"
    return raw, ""


def _qos_from_mcap_metadata(meta: bytes) -> tuple[QosInfo, ...]:
    off = 0
    try:
        while off < len(meta):
            key, off = _string(meta, off)
            value, off = _string(meta, off)
            if key == "offered_qos_profiles":
                return qos_from_yaml(value)
    except (struct.error, UnicodeDecodeError):
        pass
    return ()
