"""The IRU knowledge's store: every item of evidence, kept across bags and runs.

One JSON file the user names (``run --iru-store PATH``, the ``iru_calibration`` node's
``store_path``)::

    {"schema": "gnc_replay.iru_store", "version": 1, "revision": N,
     "evidence": [{"source_id": ..., "kind": ..., "epoch_ns": ...,
                   "matrix": [81 numbers, row-major], "vector": [9 numbers]}, ...]}

Numbers are written exactly (JSON keeps a float's shortest repr). A write takes an
``flock`` on ``PATH.lock`` (as :class:`gnc_replay.io.outdir.OutdirLock` does on a
directory), reads what is there, merges its own items in (an item replaces the stored
one of its id), writes a temporary file and renames it over the store: two processes
writing at once both keep their items, and a crash leaves the old store or the new one.
A store that does not read (not JSON, another schema or version, a damaged item) is an
error naming the file and is never overwritten.

:meth:`IruStore.hold` keeps that lock over several reads and writes (the mission step of
``gnc-replay batch``, :mod:`gnc_replay.mission`, holds it from its first read to its last
write): any other writer (a run's ``iru_calibration`` node, another mission step) waits
until it is released; the holder itself may wait a bounded time for it and is refused with
a line naming the store when it stays busy. :meth:`IruStore.write_all` writes a new store
holding exactly the items given (the per-run evidence file of the reacquisition node).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from gnc_replay.core.iru import Evidence
from gnc_replay.errors import InputError, StoreError

SCHEMA = "gnc_replay.iru_store"
VERSION = 1


class IruStore:
    """The store at ``path`` (it need not exist yet; its directory must).

    Args:
        path: the JSON file.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.lock_path = self.path.with_name(self.path.name + ".lock")
        #: the store's revision as last read or written (0: none yet)
        self.revision = 0
        self._held_fd: int | None = None

    def load(self) -> list[Evidence]:
        """Every stored item ([] when there is no store yet).

        Raises:
            StoreError: the store does not read; it is left as it is.
        """
        with self._locked():
            return self._read()

    def read_finished(self) -> list[Evidence]:
        """Every item, read without the lock (and without a lock file): for a file no one
        writes any more, e.g. a finished run's ``iru_evidence.store``.

        Raises:
            StoreError: the file does not read.
        """
        return self._read()

    def merge(self, items: Iterable[Evidence]) -> list[Evidence]:
        """Add ``items`` to the store (each replaces the stored item of its id).

        Returns:
            every item now in the store, by epoch then id.

        Raises:
            StoreError: the store does not read (then nothing is written), or the new one
                cannot be written (the old one is kept).
        """
        with self._locked():
            stored = {e.source_id: e for e in self._read()}
            changed = False
            for item in items:
                old = stored.get(item.source_id)
                if old is None or not old.same(item):
                    stored[item.source_id] = item
                    changed = True
            merged = sorted(stored.values(), key=lambda e: (e.epoch_ns, e.source_id))
            if changed or not self.path.exists():
                self._write(merged, self.revision + 1)
            return merged

    def write_all(self, items: Iterable[Evidence]) -> None:
        """Write a store of exactly ``items`` (by epoch then id; revision 1), whatever was
        there: a run's own record of its evidence, not a store shared across runs (so no
        lock and no lock file).

        Raises:
            StoreError: when it cannot be written (the old file is kept).
        """
        merged = {e.source_id: e for e in items}
        self._write(sorted(merged.values(), key=lambda e: (e.epoch_ns, e.source_id)), 1)

    @contextlib.contextmanager
    def hold(
        self, wait_s: float | None = None, on_wait: Callable[[str], None] | None = None
    ) -> Iterator[IruStore]:
        """Hold the store's lock for a block of reads and writes (:meth:`load`,
        :meth:`merge` inside it take no lock of their own); other writers wait meanwhile.

        Args:
            wait_s: how long to wait for another writer to release it (None: as long as
                it takes; 0: not at all).
            on_wait: called once with a line when the lock is busy (before waiting).

        Raises:
            StoreError: the lock stayed busy ``wait_s`` seconds (nothing was read or
                written), or it cannot be taken.
        """
        if self._held_fd is not None:
            yield self
            return
        fd = self._open_lock()
        try:
            self._acquire(fd, wait_s, on_wait)
            self._held_fd = fd
            yield self
        finally:
            self._held_fd = None
            os.close(fd)  # releases the lock

    # ------------------------------------------------------------------ internals
    def _open_lock(self) -> int:
        try:
            return os.open(self.lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise StoreError(f"IRU store {self.path}: cannot lock ({exc})") from exc

    def _acquire(
        self, fd: int, wait_s: float | None, on_wait: Callable[[str], None] | None
    ) -> None:
        """Take the lock on ``fd``: at once, or after waiting (see :meth:`hold`)."""
        if self._try_lock(fd):
            return
        busy = f"IRU store {self.path} is being written by another process ({self.lock_path})"
        if on_wait is not None:
            how = "" if wait_s is None else f" up to {wait_s:g} s"
            on_wait(f"{busy}: waiting{how}")
        if wait_s is None:
            fcntl.flock(fd, fcntl.LOCK_EX)
            return
        deadline = time.monotonic() + wait_s
        while not self._try_lock(fd):
            if time.monotonic() >= deadline:
                raise StoreError(
                    f"{busy} and stayed locked for {wait_s:g} s: nothing read or written "
                    "(run again when that writer is done)"
                )
            time.sleep(0.1)

    def _try_lock(self, fd: int) -> bool:
        """Whether the lock on ``fd`` was free (now ours)."""
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise StoreError(f"IRU store {self.path}: cannot lock ({exc})") from exc
            return False
        return True

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        if self._held_fd is not None:  # inside hold(): the lock is ours already
            yield
            return
        fd = self._open_lock()
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)  # releases the lock

    def _read(self) -> list[Evidence]:
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            self.revision = 0
            return []
        except (OSError, UnicodeDecodeError) as exc:
            raise self._damaged(f"cannot read it ({exc})") from exc
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise self._damaged(f"not JSON ({exc})") from exc
        if not isinstance(data, dict) or data.get("schema") != SCHEMA:
            raise self._damaged(f"not a {SCHEMA} file")
        if data.get("version") != VERSION:
            raise self._damaged(f"version {data.get('version')!r}, this gnc_replay reads {VERSION}")
        try:
            items = [_item(row) for row in data["evidence"]]
            revision = int(data["revision"])
        except (KeyError, TypeError, ValueError, InputError) as exc:
            raise self._damaged(f"a damaged entry ({exc})") from exc
        if len({e.source_id for e in items}) != len(items):
            raise self._damaged("two entries of one source_id")
        self.revision = revision
        return items

    def _write(self, items: list[Evidence], revision: int) -> None:
        data = {
            "schema": SCHEMA,
            "version": VERSION,
            "revision": revision,
            "evidence": [_row(e) for e in items],
        }
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        try:
            with open(tmp, "w", encoding="utf-8") as f:
                json.dump(data, f, indent=1, allow_nan=False)
                f.write("\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except OSError as exc:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise StoreError(
                f"IRU store {self.path}: cannot write it ({exc}); kept as it was"
            ) from exc
        self.revision = revision

    def _damaged(self, why: str) -> StoreError:
        return StoreError(
            f"IRU store {self.path} is damaged: {why}; it is left as it is (move it aside "
            "to start a new one, or repair it)"
        )


def _row(e: Evidence) -> dict[str, Any]:
    return {
        "source_id": e.source_id,
        "kind": e.kind,
        "epoch_ns": int(e.epoch_ns),
        "matrix": [float(v) for v in e.matrix.reshape(-1)],
        "vector": [float(v) for v in e.vector],
    }


def _item(row: Any) -> Evidence:
    if not isinstance(row, dict):
        raise TypeError(f"entry {row!r} is not an object")
    epoch = row["epoch_ns"]
    if not isinstance(epoch, int) or isinstance(epoch, bool):
        raise TypeError(f"epoch_ns {epoch!r} is not an integer")
    matrix = np.array(row["matrix"], dtype=np.float64)
    if matrix.shape != (81,):
        raise ValueError(f"matrix of {matrix.size} numbers, not 81")
    return Evidence(
        str(row["source_id"]),
        epoch,
        matrix.reshape(9, 9),
        np.array(row["vector"], dtype=np.float64),
        str(row["kind"]),
    )
