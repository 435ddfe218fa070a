"""Node checkpoints: a node's state on disk, so a restarted node resumes where it stopped.

A checkpoint lives in a directory of its own (one per node, e.g.
``OUTDIR/<bag>/checkpoints/ekf/``):

* ``state-NNNNNN.json`` — the commit record: format name and version, node, the bag time
  the state is at (``stamp_ns``, UTC POSIX ns), the writer's pid and run id, the node's
  JSON-able scalars (``meta``) and the segment files holding its arrays, in order; its
  number is that of the segment written with it, so the newest commit has the highest;
* ``seg-NNNNNN.bin`` — numeric arrays only, raw: the magic ``GNCSEG2\n``, a uint64
  (little-endian) header length, a JSON header listing each array's name, dtype, shape,
  offset and size, then the arrays' bytes (read back with ``numpy.frombuffer``: nothing
  but numbers is ever decoded). A segment is written once under a new name and never
  rewritten. Arrays of the same name in successive segments are concatenated on load,
  so an append-only history is checkpointed incrementally: each save writes only what
  is new, and a *full* save (every ``compact_every`` saves) replaces the chain by one;
* ``resumes.json`` — every resume from this checkpoint: the checkpoint's bag time, the
  first bag time processed after the restart, and the writer's pid.

A commit record is written to a temporary name and renamed to a name nothing has (then
the previous record is removed); a segment goes straight to its new name, as nothing
refers to it before the record naming it is in place. A reader — or a node killed
mid-write — sees the old commit or the new one, never a mix: the reader takes the
highest-numbered record. A rename *onto* an existing file would do the same in one step,
but ext4 (``auto_da_alloc``) then writes the new file's data out before the rename
returns: 0.6–3 ms a save on this project's machines against 0.08 ms for a new name, and
the nodes save hundreds of times per second of wall time under ``--max``.
``resumes.json`` (written once per restart) is replaced with :func:`os.replace`. Files
are not fsync'ed: a checkpoint survives the death of its process (the purpose), not a
power cut. A save is one small write per file (no zip container) and no directory
listing.
"""

from __future__ import annotations

import json
import math
import os
import re
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnc_replay.errors import CheckpointError

FORMAT = "gnc_replay.checkpoint"
VERSION = 3
#: the commit record of format version 2 (removed by :meth:`CheckpointStore.clear`)
LEGACY_STATE = "state.json"
RESUMES = "resumes.json"
_SEGMENT = re.compile(r"^seg-(\d{6})\.bin$")
_STATE = re.compile(r"^state-(\d{6})\.json$")
_TEMP = re.compile(r"^\.(state-\d{6}|state|resumes)\.json\.\d+\.tmp$")
_MAGIC = b"GNCSEG2\n"
_LENGTH = struct.Struct("<Q")


@dataclass(frozen=True)
class Checkpoint:
    """A node's state as read back.

    Attributes:
        node: the node that wrote it.
        stamp_ns: bag time the state is at, UTC POSIX ns.
        pid: process id of the writer.
        meta: the JSON-able part of the state.
        arrays: the numeric part, each name concatenated over the segment chain.
        run_id: the id of the run that wrote it ("" when it had none).
    """

    node: str
    stamp_ns: int
    pid: int
    meta: dict[str, Any]
    arrays: dict[str, NDArray[Any]] = field(default_factory=dict)
    run_id: str = ""


@dataclass(frozen=True)
class Resume:
    """One restart from a checkpoint.

    Attributes:
        checkpoint_ns: bag time of the state the node resumed from, UTC POSIX ns.
        resume_ns: first bag time the restarted node processed, UTC POSIX ns.
        pid: process id of the restarted node.
    """

    checkpoint_ns: int
    resume_ns: int
    pid: int


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it onto ``path``.

    Raises:
        OSError: when it cannot be written (``path`` is then unchanged).
    """
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with tmp.open("wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def _json_bytes(obj: Any) -> bytes:
    """Compact JSON: an ``indent`` would take the json module's pure-Python encoder (5× the
    time of a save's file work; ``python -m json.tool`` shows a record indented)."""
    text = json.dumps(obj, separators=(",", ":"), sort_keys=True, allow_nan=False)
    return (text + "\n").encode()


def encode_segment(arrays: Mapping[str, NDArray[Any]]) -> bytes:
    """Numeric arrays → the bytes of one segment file (see the module docstring).

    Raises:
        CheckpointError: when an array is not numeric (bool, int, uint or float).
    """
    entries: list[list[Any]] = []
    blobs: list[bytes] = []
    offset = 0
    for name, value in arrays.items():
        a = np.asarray(value)  # tobytes() is C order whatever the strides
        if a.dtype.kind not in "biuf":
            raise CheckpointError(f"checkpoint array {name!r} is not numeric")
        blob = a.tobytes()
        entries.append([str(name), a.dtype.str, list(a.shape), offset, len(blob)])
        blobs.append(blob + bytes(-len(blob) % 8))
        offset += len(blobs[-1])
    header = json.dumps({"arrays": entries}, separators=(",", ":")).encode()
    header += b" " * (-(len(_MAGIC) + _LENGTH.size + len(header)) % 8)
    return b"".join((_MAGIC, _LENGTH.pack(len(header)), header, *blobs))


def decode_segment(data: bytes) -> dict[str, NDArray[Any]]:
    """The bytes of one segment file → its arrays (writable copies).

    Raises:
        ValueError: when the bytes are not a whole segment of numeric arrays.
    """
    start = len(_MAGIC) + _LENGTH.size
    if len(data) < start or not data.startswith(_MAGIC):
        raise ValueError("not a gnc_replay checkpoint segment")
    (length,) = _LENGTH.unpack_from(data, len(_MAGIC))
    if start + length > len(data):
        raise ValueError(f"truncated header ({len(data)} bytes)")
    try:
        entries = json.loads(data[start : start + length])["arrays"]
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"damaged header: {exc}") from exc
    base = start + length
    out: dict[str, NDArray[Any]] = {}
    try:
        for name, dtype_str, shape, offset, size in entries:
            dtype = np.dtype(dtype_str)
            count = math.prod(int(n) for n in shape)
            if dtype.kind not in "biuf" or count * dtype.itemsize != size:
                raise ValueError(f"array {name!r}: {dtype_str} {shape} does not fit {size} bytes")
            if offset < 0 or base + offset + size > len(data):
                raise ValueError(f"array {name!r} runs past the end of the segment")
            flat = np.frombuffer(data, dtype=dtype, count=count, offset=base + offset)
            out[str(name)] = flat.reshape([int(n) for n in shape]).copy()
    except TypeError as exc:
        raise ValueError(f"damaged header: {exc}") from exc
    return out


class CheckpointStore:
    """Writes and reads one node's checkpoint directory.

    Args:
        directory: the node's checkpoint directory (created on the first save).
        node: the node's name (checked on load).
        compact_every: an incremental save after this many segments is made full.
        run_id: the run's id, written into every commit.
    """

    def __init__(
        self, directory: Path, node: str, compact_every: int = 64, run_id: str = ""
    ) -> None:
        self.directory = Path(directory)
        self.node = node
        self.run_id = run_id
        self.compact_every = max(1, int(compact_every))
        self._segments: list[str] = []
        self._next = 1
        self._made = False  # the directory exists
        self._stale: list[str] = []  # segment and record files no commit refers to
        self._record: str | None = None  # the commit record this store wrote last
        self.saves = 0

    @property
    def exists(self) -> bool:
        """A committed checkpoint is there."""
        return bool(_records(self.directory))

    @property
    def wants_full(self) -> bool:
        """The next save should be full (no chain yet, or the chain is long)."""
        return not self._segments or len(self._segments) >= self.compact_every

    def save(
        self,
        stamp_ns: int,
        meta: Mapping[str, Any],
        arrays: Mapping[str, NDArray[Any]],
        *,
        full: bool = True,
    ) -> None:
        """Commit a checkpoint.

        Args:
            stamp_ns: bag time of the state, UTC POSIX ns.
            meta: JSON-able scalars, lists and mappings (no NaN: use None).
            arrays: numeric arrays; with ``full`` the whole state, else only what was
                appended since the previous save (concatenated on load).
            full: replace the segment chain by this one segment.

        Raises:
            CheckpointError: when it cannot be written (the previous commit stays valid).
        """
        segment = encode_segment(arrays)
        try:
            if not self._made:
                self.directory.mkdir(parents=True, exist_ok=True)
                self._made = True
            if self._next == 1:
                on_disk = self._on_disk()
                self._stale += [n for n in on_disk if n not in self._segments]
                self._next = 1 + max((_number(n) for n in on_disk), default=0)
            number = self._next
            name = f"seg-{number:06d}.bin"
            self._next += 1
            self._stale.append(name)  # until the commit below names it
            with open(self.directory / name, "wb") as fh:  # a new name: nothing refers to it
                fh.write(segment)
            chain = [name] if full else [*self._segments, name]
            record = {
                "format": FORMAT,
                "version": VERSION,
                "node": self.node,
                "stamp_ns": int(stamp_ns),
                "pid": os.getpid(),
                "run_id": self.run_id,
                "segments": chain,
                "meta": dict(meta),
            }
            committed = f"state-{number:06d}.json"
            # a name no file has: no rename onto a file (see the module docstring)
            atomic_write(self.directory / committed, _json_bytes(record))
        except (OSError, ValueError, TypeError) as exc:
            raise CheckpointError(f"cannot write checkpoint in {self.directory}: {exc}") from exc
        dropped = [old for old in [*self._segments, *self._stale] if old not in chain]
        if self._record is not None:
            dropped.append(self._record)
        self._record = committed
        self._segments = chain
        self._stale = []
        self.saves += 1
        for old in dropped:  # replaced, or written by a writer that died before its commit
            (self.directory / old).unlink(missing_ok=True)

    def load(self) -> Checkpoint:
        """Read the committed checkpoint and continue its chain on the next save.

        Raises:
            CheckpointError: when there is none, or it is of another format, version or
                node, or a segment is missing or damaged.
        """
        found = read_committed(self.directory)
        if found is None:
            raise CheckpointError(f"{self.directory}: no readable checkpoint commit record")
        path, record = found
        if record.get("format") != FORMAT:
            raise CheckpointError(f"{path}: not a {FORMAT} file")
        if record.get("version") != VERSION:
            raise CheckpointError(
                f"{path}: checkpoint version {record.get('version')!r}, this build reads {VERSION}"
            )
        if record.get("node") != self.node:
            raise CheckpointError(f"{path}: checkpoint of node {record.get('node')!r}")
        chain = [str(s) for s in record.get("segments", [])]
        parts: dict[str, list[NDArray[Any]]] = {}
        for seg in chain:
            if not _SEGMENT.match(seg):
                raise CheckpointError(f"{path}: bad segment name {seg!r}")
            try:
                for key, value in decode_segment((self.directory / seg).read_bytes()).items():
                    parts.setdefault(key, []).append(value)
            except (OSError, ValueError) as exc:
                raise CheckpointError(f"{self.directory / seg}: damaged segment: {exc}") from exc
        arrays = {k: (v[0] if len(v) == 1 else np.concatenate(v, axis=0)) for k, v in parts.items()}
        self._segments = chain
        on_disk = self._on_disk()
        self._stale = [n for n in on_disk if n not in chain]
        self._next = 1 + max((_number(n) for n in [*chain, *on_disk]), default=0)
        meta = record.get("meta", {})
        return Checkpoint(
            node=self.node,
            stamp_ns=int(record["stamp_ns"]),
            pid=int(record.get("pid", 0)),
            meta=meta if isinstance(meta, dict) else {},
            arrays=arrays,
            run_id=str(record.get("run_id", "")),
        )

    def run_id_on_disk(self) -> str:
        """The run id of the committed checkpoint ("" when none or unreadable)."""
        found = read_committed(self.directory)
        return "" if found is None else str(found[1].get("run_id", ""))

    def clear(self) -> None:
        """Remove the checkpoint's own files (commit records, ``resumes.json``, segments and
        their temporaries, a version 2 ``state.json``); anything else in the directory
        stays."""
        if not self.directory.is_dir():
            return
        for f in self.directory.iterdir():
            own = f.name in (LEGACY_STATE, RESUMES) or _TEMP.match(f.name) or _number(f.name)
            if own and f.is_file():
                f.unlink()
        self._segments = []
        self._stale = []
        self._record = None
        self._next = 1

    def add_resume(self, resume: Resume) -> None:
        """Append a resume record to ``resumes.json``.

        Raises:
            CheckpointError: when it cannot be written.
        """
        entries = [r.__dict__ for r in self.resumes()] + [resume.__dict__]
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            atomic_write(self.directory / RESUMES, _json_bytes(entries))
        except OSError as exc:
            raise CheckpointError(f"cannot write {self.directory / RESUMES}: {exc}") from exc

    def resumes(self) -> list[Resume]:
        """The resume records so far (none when the file is missing or damaged)."""
        try:
            data = json.loads((self.directory / RESUMES).read_text())
            return [
                Resume(int(d["checkpoint_ns"]), int(d["resume_ns"]), int(d["pid"])) for d in data
            ]
        except (OSError, ValueError, KeyError, TypeError):
            return []

    def _on_disk(self) -> list[str]:
        """The segment files and commit records in the directory."""
        if not self.directory.is_dir():
            return []
        return sorted(f.name for f in self.directory.iterdir() if _number(f.name))


def _number(name: str) -> int:
    """The number of a segment file or commit record (0: neither)."""
    m = _SEGMENT.match(name) or _STATE.match(name)
    return int(m.group(1)) if m else 0


def _records(directory: Path) -> list[str]:
    """The commit records in ``directory``, newest first."""
    try:
        names = [f.name for f in directory.iterdir() if _STATE.match(f.name)]
    except OSError:
        return []
    return sorted(names, reverse=True)


def read_committed(directory: Path) -> tuple[Path, dict[str, Any]] | None:
    """The newest readable commit record in a checkpoint directory, and its path.

    A writer may commit (and remove the record read) while this reads: the listing is
    then taken again. A record that is not a JSON object is passed over for the one
    before it.

    Returns:
        (path, record), or None when there is no readable record.
    """
    for _ in range(8):
        vanished = False
        for name in _records(Path(directory)):
            path = Path(directory) / name
            try:
                record = json.loads(path.read_bytes())
            except FileNotFoundError:
                vanished = True
                break
            except (OSError, ValueError):
                continue
            if isinstance(record, dict):
                return path, record
        if not vanished:
            return None
    return None
