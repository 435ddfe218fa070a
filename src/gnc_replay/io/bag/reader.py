"""Open a rosbag2 bag and stream its messages: files merged in time order, damage reported.

:meth:`Bag.open` finds the storage files (from ``metadata.yaml``, or the directory when
that is missing or unreadable), opens each with its storage's reader and combines what
they hold into a :class:`~gnc_replay.io.bag.metadata.BagInfo`; :meth:`Bag.messages` merges
their streams.
"""

from __future__ import annotations

import errno
import heapq
import re
import stat
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

from gnc_replay.errors import BagError
from gnc_replay.io.bag.compression import (
    SUFFIXES,
    decompress_message,
    open_file_copy,
    storage_suffix,
)
from gnc_replay.io.bag.mcap import McapFile
from gnc_replay.io.bag.metadata import (
    BagInfo,
    FileRecord,
    Storage,
    StorageFile,
    chunked,
    compression,
    listed_files,
    merge_info,
    read_metadata,
)
from gnc_replay.io.bag.problems import Report, is_damage
from gnc_replay.io.bag.sqlite3 import Sqlite3File

_STORAGES = {".db3": Storage.SQLITE3, ".mcap": Storage.MCAP}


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
    _files: list[StorageFile] = field(default_factory=list, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _seen: set[str] = field(default_factory=set, repr=False)
    _decompress: bool = field(default=False, repr=False)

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
    def open(cls, path: Path | str, index: int = 0, storage: str = "") -> Bag:
        """Open a bag directory or a bare storage file (``.db3``/``.mcap``, maybe ``.zstd``).

        ``storage`` (``sqlite3`` or ``mcap``) names the storage of a bare file whose name
        does not tell it (as ``ros2 bag play -s``); '' tells by the name.

        Raises:
            BagError: when nothing at all can be read (no such path, a symlink loop, not a
                regular file or directory, no storage file, an unsupported compression).
        """
        path = Path(path)
        bag = cls(info=BagInfo(path, Storage.SQLITE3, (), (), 0, 0, 0, False), index=index)
        _check_path(path)
        meta: dict[str, Any] | None = None
        if path.is_dir():
            meta = read_metadata(path, bag.report)
            files = _directory_files(path, meta, bag.report)
        elif storage_suffix(path) in _STORAGES or storage:
            files = [path]
        else:
            raise BagError(
                f"not a bag (directory, .db3 or .mcap): suffix {path.suffix!r}", str(path)
            )
        given = Storage(storage) if storage and not path.is_dir() else None
        kinds = {given or _STORAGES[storage_suffix(p)] for p in files}
        if len(kinds) > 1:
            raise BagError("bag mixes sqlite3 and mcap files", str(path))
        mode, fmt = compression(meta)
        if any(p.suffix in SUFFIXES for p in files):
            mode, fmt = "file", fmt or SUFFIXES[files[0].suffix]
        if mode not in ("", "file", "message") or (mode and fmt != "zstd"):
            raise BagError(
                f"unsupported compression (mode {mode!r}, format {fmt!r}); "
                "only zstd in file or message mode",
                str(path),
            )
        bag._decompress = mode == "message"
        opened = (_open_file(p, bag.report, given) for p in files)
        bag._files = [f for f in opened if f is not None]
        intact = not any(is_damage(p) for p in bag.problems)
        info = merge_info(path, kinds.pop(), files, bag._files, meta, bag.report, intact)
        bag.info = replace(info, compression=f"{mode}/{fmt}" if mode else "")
        return bag

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start: int | None = None,
        stop: int | None = None,
    ) -> Iterator[BagMessage]:
        """Messages in play order, ``start <= timestamp < stop`` (ns; None = open).

        Topics whose serialization is not CDR are never yielded (they are reported when the
        bag is opened); message-mode compressed data is yielded decompressed.

        Args:
            topics: topic names to read (None = all).
            start: first timestamp, inclusive.
            stop: last timestamp, exclusive.
        """
        for batch in self.batches(topics, start, stop):
            yield from batch

    def batches(
        self,
        topics: Iterable[str] | None = None,
        start: int | None = None,
        stop: int | None = None,
        size: int = 256,
    ) -> Iterator[list[BagMessage]]:
        """:meth:`messages` in lists of up to ``size`` (what the player's read-ahead
        queues: one bare file's rows go from its storage's fetch into the list without a
        generator step per message)."""
        playable = {t.name for t in self.info.topics if t.serialization_format == "cdr"}
        wanted = playable & set(topics) if topics is not None else playable
        index = self.index
        if len(self._files) == 1 and not self._decompress:
            position = 0
            new = tuple.__new__
            for records in self._files[0].batches(wanted, start, stop, size):
                yield [
                    new(BagMessage, (ts, index, position + k, topic, data))
                    for k, (ts, _, topic, data) in enumerate(records)
                ]
                position += len(records)
            return
        yield from chunked(self._merged(wanted, start, stop), size)

    def _merged(
        self, wanted: set[str], start: int | None, stop: int | None
    ) -> Iterator[BagMessage]:
        """The files' streams merged in time order (then file order), decompressed."""
        streams = [f.stream(wanted, start, stop) for f in self._files]
        keyed = [_keyed(s, k) for k, s in enumerate(streams)]
        source: Iterator[Any] = keyed[0] if len(keyed) == 1 else heapq.merge(*keyed)
        index = self.index
        position = 0
        for ts, _, _, topic, stored in source:
            data, why = decompress_message(stored) if self._decompress else (stored, "")
            if data is None:
                self.report(f"message left out: {why}", f"{topic} (t={ts} ns)")
                continue
            yield BagMessage(ts, index, position, topic, data)
            position += 1


def _keyed(stream: Iterator[FileRecord], k: int) -> Iterator[tuple[int, int, int, str, bytes]]:
    """A file's records keyed ``(timestamp, file index k, sequence)`` for the merge."""
    for ts, seq, topic, data in stream:
        yield ts, k, seq, topic, data


def merge(streams: list[Iterator[BagMessage]]) -> Iterator[BagMessage]:
    """Merge bags' streams by (timestamp, bag index, position): deterministic ties."""
    if len(streams) == 1:
        return streams[0]
    return heapq.merge(*streams)


def _check_path(path: Path) -> None:
    """Refuse what cannot be a bag before touching it: nothing there, a symlink loop, a
    FIFO, socket or device (reading one could block forever).

    Raises:
        BagError: naming the path and why.
    """
    try:
        mode = path.stat().st_mode
    except OSError as exc:
        if exc.errno == errno.ENOENT:
            raise BagError("no such bag", str(path)) from None
        why = "symlink loop" if exc.errno == errno.ELOOP else exc.strerror or str(exc)
        raise BagError(f"cannot open: {why}", str(path)) from None
    if not (stat.S_ISDIR(mode) or stat.S_ISREG(mode)):
        raise BagError(f"not a regular file or directory ({_file_kind(mode)})", str(path))


def _file_kind(mode: int) -> str:
    kinds = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a device"))
    return next((name for test, name in kinds if test(mode)), "a special file")


def _is_storage(path: Path, report: Report) -> bool:
    """True for a regular storage file; a storage-named entry that is not one is reported."""
    if storage_suffix(path) not in _STORAGES:
        return False
    try:
        mode = path.stat().st_mode
    except OSError as exc:
        report(f"storage file cannot be opened ({exc.strerror or exc}); left out", path.name)
        return False
    if stat.S_ISREG(mode):
        return True
    what = "a directory" if stat.S_ISDIR(mode) else _file_kind(mode)
    report(f"storage file name on {what}, not a regular file; left out", path.name)
    return False


def _directory_files(path: Path, meta: dict[str, Any] | None, report: Report) -> list[Path]:
    """A bag directory's storage files: those metadata.yaml lists and that exist (missing
    ones reported), else every ``.db3`` / ``.mcap`` in natural name order.

    Raises:
        BagError: when there is no storage file, or the directory cannot be listed.
    """
    try:
        entries = sorted(path.iterdir(), key=_natural_key)
    except OSError as exc:
        raise BagError(f"cannot list the directory ({exc.strerror or exc})", str(path)) from None
    found = [p for p in entries if _is_storage(p, report if meta is None else _quiet)]
    files = found
    names = listed_files(meta, report) if meta is not None else None
    if names is not None:
        listed = [path / Path(p).name for p in names]
        for p in listed:
            if not p.exists() and not p.is_symlink():
                report("split file listed in metadata.yaml is missing", p.name)
        files = _once([p for p in listed if p.exists() and _is_storage(p, report)], report)
        files = files or found
    elif meta is not None:
        files = [p for p in entries if _is_storage(p, report)]
    if not files:
        raise BagError("no .db3 or .mcap storage file", str(path))
    return files


def _once(files: list[Path], report: Report) -> list[Path]:
    """``files`` with each file once: a name listed again, or another name of the same file
    (a symlink or hard link), is one file, read once and reported."""
    out: list[Path] = []
    seen: dict[tuple[int, int], Path] = {}
    for p in files:
        st = p.stat()
        first = seen.setdefault((st.st_dev, st.st_ino), p)
        if first is p:
            out.append(p)
        elif first.name == p.name:
            report("metadata.yaml lists this storage file more than once; read once", p.name)
        else:
            report(f"the same storage file as {first.name} (a link); read once", p.name)
    return out


def _quiet(message: str, where: str) -> None:
    """A report that drops the problem (files metadata.yaml lists are reported instead)."""


def _natural_key(path: Path) -> list[Any]:
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", path.name)]


def _open_file(path: Path, report: Report, kind: Storage | None = None) -> StorageFile | None:
    """Open one storage file (a file-mode compressed one through a decompressed copy), of
    storage ``kind`` (None: by its name)."""
    read = path
    if path.suffix in SUFFIXES:
        copy = open_file_copy(path, report)
        if copy is None:
            return None
        read = copy
    try:
        if (kind or _STORAGES.get(storage_suffix(path))) is Storage.MCAP:
            return McapFile(read, report, name=path.name)
        return Sqlite3File(read, report, name=path.name)
    except OSError as exc:
        report(f"cannot read ({exc.strerror or exc}); left out", path.name)
        return None
