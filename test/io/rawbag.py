"""An independent raw reader of rosbag2 storage files, for comparing with the project's reader.

Standard library only (plus ``backports.zstd`` for compressed MCAP chunks): sqlite3 for
``.db3``, a plain record walker for ``.mcap``. No index, no summary, no salvage: it reads
every message record in file order and says which file it came from.
"""

from __future__ import annotations

import os
import sqlite3
import struct
from pathlib import Path
from typing import NamedTuple
from urllib.parse import quote

#: The real bags recorded by rosbag2 (read-only; absent in a fresh clone). ``../shared/data``
#: beside the repository; ``GNC_REPLAY_SHARED_DATA`` names another (e.g. from a git worktree).
SHARED = Path(
    os.environ.get("GNC_REPLAY_SHARED_DATA")
    or Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
)
REAL = SHARED / "rosbag2"

MAGIC = b"\x89MCAP0\r\n"


class RawMessage(NamedTuple):
    """One message as stored: file index, log time, topic, payload."""

    file: int
    timestamp: int
    topic: str
    data: bytes


def read_db3(path: Path, file: int = 0) -> list[RawMessage]:
    """Every row of a ``.db3`` file's messages table, in row-id order."""
    uri = "file:" + quote(str(path.resolve())) + "?mode=ro&immutable=1"
    con = sqlite3.connect(uri, uri=True)
    try:
        names = dict(con.execute("SELECT id, name FROM topics"))
        rows = con.execute("SELECT timestamp, topic_id, data FROM messages ORDER BY id")
        return [RawMessage(file, ts, names[tid], bytes(data)) for ts, tid, data in rows]
    finally:
        con.close()


def _string(buf: bytes, off: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, off)
    return buf[off + 4 : off + 4 + n].decode(), off + 4 + n


def _records(buf: bytes, off: int, end: int):  # type: ignore[no-untyped-def]
    while off + 9 <= end:
        op = buf[off]
        (n,) = struct.unpack_from("<Q", buf, off + 1)
        yield op, buf[off + 9 : off + 9 + n]
        off += 9 + n


def read_mcap(path: Path, file: int = 0) -> list[RawMessage]:
    """Every message record of an ``.mcap`` file (inside chunks too), in file order."""
    buf = path.read_bytes()
    assert buf[:8] == MAGIC, path
    channels: dict[int, str] = {}
    out: list[RawMessage] = []

    def walk(data: bytes, off: int, end: int) -> None:
        for op, body in _records(data, off, end):
            if op == 0x04:
                cid = struct.unpack_from("<H", body, 0)[0]
                channels[cid], _ = _string(body, 4)
            elif op == 0x05:
                cid, _, log_time, _ = struct.unpack_from("<HIQQ", body, 0)
                out.append(RawMessage(file, log_time, channels[cid], bytes(body[22:])))
            elif op == 0x06:
                compression, o = _string(body, 28)
                (size,) = struct.unpack_from("<Q", body, o)
                records = body[o + 8 : o + 8 + size]
                if compression == "zstd":
                    from backports import zstd

                    records = zstd.decompress(records)
                elif compression == "lz4":
                    import lz4.frame

                    records = lz4.frame.decompress(records)
                walk(records, 0, len(records))
            elif op == 0x02:
                return

    walk(buf, 8, len(buf))
    return out


def read_file(path: Path, file: int = 0) -> list[RawMessage]:
    """The messages of one storage file."""
    return read_mcap(path, file) if path.suffix == ".mcap" else read_db3(path, file)


def storage_files(bag: Path) -> list[Path]:
    """A bag's storage files: itself when a file, else its ``.db3``/``.mcap`` by name."""
    if bag.is_file():
        return [bag]
    import re

    def key(p: Path) -> list[object]:
        return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", p.name)]

    return sorted((p for p in bag.iterdir() if p.suffix in (".db3", ".mcap")), key=key)


def read_bag(bag: Path) -> list[RawMessage]:
    """Every message of every storage file of a bag (file order, then stored order)."""
    return [m for k, f in enumerate(storage_files(bag)) for m in read_file(f, k)]


def real_bags() -> list[Path]:
    """Every bag under :data:`REAL`: each directory holding storage files, each bare file."""
    if not REAL.is_dir():
        return []
    bags: set[Path] = set()
    for f in REAL.rglob("*"):
        if f.suffix not in (".db3", ".mcap") or not f.is_file():
            continue
        bare = not (f.parent / "metadata.yaml").exists() and f.parent.name == "bags"
        bags.add(f if bare else f.parent)
    return sorted(bags)
