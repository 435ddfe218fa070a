"""Open a rosbag2 bag and stream its messages: files merged in time order, damage reported.

:meth:`Bag.open` finds the storage files (from ``metadata.yaml``, or the directory when
that is missing or unreadable), opens each with its storage's reader and combines what
they hold into a :class:`~gnc_replay.io.bag.metadata.BagInfo`; :meth:`Bag.messages` merges
their streams.
"""

from __future__ import annotations

import heapq
import re
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from gnc_replay.errors import BagError
from gnc_replay.io.bag.mcap import McapFile
from gnc_replay.io.bag.metadata import BagInfo, Storage, StorageFile, merge_info, read_metadata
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
        if path.is_dir():
            meta = read_metadata(path, bag.report)
            files = _directory_files(path, meta, bag.report)
        elif path.suffix in _STORAGES:
            files = [path]
        else:
            raise BagError(
                f"not a bag (directory, .db3 or .mcap): suffix {path.suffix!r}", str(path)
            )
        kinds = {_STORAGES[p.suffix] for p in files}
        if len(kinds) > 1:
            raise BagError("bag mixes sqlite3 and mcap files", str(path))
        opened = [_open_file(p, bag.report) for p in files]
        bag._files = opened
        intact = not any(is_damage(p) for p in bag.problems)
        bag.info = merge_info(path, kinds.pop(), files, opened, meta, bag.report, intact)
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


def merge(streams: list[Iterator[BagMessage]]) -> Iterator[BagMessage]:
    """Merge bags' streams by (timestamp, bag index, position): deterministic ties."""
    if len(streams) == 1:
        return streams[0]
    return heapq.merge(*streams)


def _directory_files(path: Path, meta: dict[str, Any] | None, report: Report) -> list[Path]:
    """A bag directory's storage files: those metadata.yaml lists and that exist (missing
    ones reported), else every ``.db3`` / ``.mcap`` in natural name order.

    Raises:
        BagError: when there is no storage file.
    """
    found = sorted([p for p in path.iterdir() if p.suffix in _STORAGES], key=_natural_key)
    files = found
    if meta is not None:
        listed = [path / Path(p).name for p in meta.get("relative_file_paths", [])]
        for p in listed:
            if not p.exists():
                report("split file listed in metadata.yaml is missing", p.name)
        files = [p for p in listed if p.exists()] or found
    if not files:
        raise BagError("no .db3 or .mcap storage file", str(path))
    return files


def _natural_key(path: Path) -> list[Any]:
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", path.name)]


def _open_file(path: Path, report: Report) -> StorageFile:
    if path.suffix == ".mcap":
        return McapFile(path, report)
    return Sqlite3File(path, report)
