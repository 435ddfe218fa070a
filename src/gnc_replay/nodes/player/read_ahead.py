"""The bag side of the player: the timeline of segments and the readers.

Bags play one after another, each a :class:`Segment` with its own time anchor, or all
merged into one (``merge``). A :class:`ReadAhead` thread reads a segment's messages into a
bounded queue of batches, so the playback thread never waits on storage in the steady state;
under ``--max`` an :class:`InlineRead` reads each batch in the thread that publishes.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from gnc_replay.io.bag import Bag, BagMessage, merge
from gnc_replay.io.bag.metadata import chunked
from gnc_replay.nodes.player.clock import NS_PER_S
from gnc_replay.nodes.player.options import PlayerOptions


@dataclass(frozen=True)
class Segment:
    """A stretch of the timeline played with one time anchor: one bag, or all merged.

    Attributes:
        bags: indexes of the bags read.
        start_ns: first bag time played (inclusive).
        stop_ns: last bag time played (inclusive).
    """

    bags: tuple[int, ...]
    start_ns: int
    stop_ns: int

    @property
    def duration_ns(self) -> int:
        """Length in bag time."""
        return max(0, self.stop_ns - self.start_ns)


@dataclass(frozen=True)
class ReadAheadStats:
    """How the read-ahead kept up.

    Attributes:
        batches: batches handed to playback.
        messages: messages handed to playback.
        starved: times playback found the queue empty while the reader was still reading.
        starved_s: total time playback waited for the reader, s.
        read_s: time the reader thread spent reading (including waits on a full queue), s;
            inline: the time playback spent reading.
        inline: read in the playing thread (:class:`InlineRead`), not a thread.
    """

    batches: int = 0
    messages: int = 0
    starved: int = 0
    starved_s: float = 0.0
    read_s: float = 0.0
    inline: bool = False

    def __add__(self, other: ReadAheadStats) -> ReadAheadStats:
        """Counters of two read-aheads (e.g. one per segment) together."""
        return ReadAheadStats(
            self.batches + other.batches,
            self.messages + other.messages,
            self.starved + other.starved,
            self.starved_s + other.starved_s,
            self.read_s + other.read_s,
            self.inline or other.inline,
        )


_END = object()


class _Batches:
    """The playback side of a reader: the batch in hand and what is consumed of it.

    Subclasses say where the next batch comes from (:meth:`_fetch`).
    """

    #: reads in the playing thread (:attr:`ReadAheadStats.inline`)
    inline = False

    def __init__(self) -> None:
        self._current: list[BagMessage] = []
        self._index = 0
        self._done = False
        self._stats = {"batches": 0, "messages": 0, "starved": 0, "starved_s": 0.0, "read_s": 0.0}
        self.error: BaseException | None = None
        self.closed = False

    def _fetch(self, wait: bool) -> Any:
        """The next batch, ``_END``, or (``wait`` False) None when none is ready yet."""
        raise NotImplementedError

    def peek(self) -> BagMessage | None:
        """The next message without consuming it (None at the end); blocks for the reader."""
        if self._index < len(self._current):
            return self._current[self._index]
        if self._done:
            return None
        return self._take(self._fetch(True))

    def _take(self, item: Any) -> BagMessage | None:
        """Make ``item`` the batch in hand; its first message (None: the end)."""
        if item is _END:
            self._done = True
            return None
        self._current, self._index = item, 0
        self._stats["batches"] += 1
        self._stats["messages"] += len(item)
        return self._current[0]

    def peek_ready(self) -> BagMessage | None:
        """The next message when it is in the batch in hand or the next batch is ready,
        else None (never waits for a reader thread; None also at the end)."""
        if self._index < len(self._current):
            return self._current[self._index]
        if self._done:
            return None
        item = self._fetch(False)
        return None if item is None else self._take(item)

    def advance(self) -> None:
        """Consume the message :meth:`peek` returned."""
        self._index += 1

    def ready(self) -> tuple[list[BagMessage], int]:
        """The batch in hand and the index of its next message, the next batch taken when
        this one is used up; ``([], 0)`` when none is ready (also at the end). Consume with
        :meth:`consumed_to`."""
        if self._index >= len(self._current) and self.peek_ready() is None:
            return [], 0
        return self._current, self._index

    def consumed_to(self, index: int) -> None:
        """The batch :meth:`ready` returned is consumed up to ``index`` (exclusive)."""
        self._index = index

    def close(self) -> None:
        """Stop reading (idempotent)."""
        self.closed = True

    @property
    def stats(self) -> ReadAheadStats:
        """Counters so far."""
        s = self._stats
        return ReadAheadStats(
            int(s["batches"]),
            int(s["messages"]),
            int(s["starved"]),
            s["starved_s"],
            s["read_s"],
            self.inline,
        )


class ReadAhead(_Batches):
    """Read batches of messages in a thread into a bounded queue.

    Args:
        source: the batches, in play order (consumed in the reader thread; an empty batch
            is skipped).
        batches: queue capacity in batches.
    """

    def __init__(self, source: Iterator[list[BagMessage]], batches: int = 64) -> None:
        super().__init__()
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=max(1, batches))
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._read, args=(source,), name="player-read-ahead", daemon=True
        )
        self._thread.start()

    def _put(self, item: Any) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _read(self, source: Iterator[list[BagMessage]]) -> None:
        t0 = time.perf_counter()
        try:
            for batch in source:
                if batch and not self._put(batch):
                    return
        except BaseException as exc:  # reported by the consumer
            self.error = exc
        finally:
            self._stats["read_s"] = time.perf_counter() - t0
            self._put(_END)

    def _fetch(self, wait: bool) -> Any:
        try:
            return self._queue.get_nowait()
        except queue.Empty:
            if not wait:
                return None
        t0 = time.perf_counter()
        item = self._queue.get()
        self._stats["starved"] += 1
        self._stats["starved_s"] += time.perf_counter() - t0
        return item

    def close(self) -> None:
        """Stop the reader thread and wait for it (idempotent)."""
        if self.closed:
            return
        self.closed = True
        self._stop.set()
        while self._thread.is_alive():
            with contextlib.suppress(queue.Empty):
                self._queue.get(timeout=0.05)
        self._thread.join()


class InlineRead(_Batches):
    """Read each batch in the thread that plays, when the batch in hand is used up.

    Under ``--max`` the publishing thread never waits, and Python's sqlite3 releases the
    GIL around every row it steps: a reader thread beside it then trades the GIL with the
    publisher once per row, which cost the publisher more than the reading itself
    (``bench/bench_player.py``). Reading inline costs the reading alone.

    Args:
        source: the batches, in play order (an empty batch is skipped).
    """

    inline = True

    def __init__(self, source: Iterator[list[BagMessage]]) -> None:
        super().__init__()
        self._source = source

    def _fetch(self, wait: bool) -> Any:
        if self.closed:
            return _END
        t0 = time.perf_counter()
        try:
            batch: Any = next(self._source, _END)
            while batch is not _END and not batch:
                batch = next(self._source, _END)
        except BaseException as exc:  # reported by the consumer, as the thread's
            self.error = exc
            batch = _END
        self._stats["read_s"] += time.perf_counter() - t0
        return batch

    def close(self) -> None:
        """Stop reading and release the storage (idempotent)."""
        if not self.closed:
            self.closed = True
            close = getattr(self._source, "close", None)
            if close is not None:
                close()


Reader = ReadAhead | InlineRead


def timeline(bags: Sequence[Bag], opts: PlayerOptions) -> list[Segment]:
    """The segments to play: one per bag with messages, or one for all under ``merge``;
    each cut to ``start_offset``, ``playback_duration`` and ``playback_until_ns``.

    ``bags[i]`` must be the bag of index ``i``.
    """
    live = [b for b in bags if b.info.message_count]
    groups = [tuple(b.index for b in live)] if opts.merge else [(b.index,) for b in live]
    segments = []
    for group in groups:
        if not group:
            continue
        start = min(bags[i].info.start_ns for i in group)
        end = max(bags[i].info.end_ns for i in group)
        lo = start + round(opts.start_offset * NS_PER_S)
        hi = end
        if opts.playback_duration > 0:
            hi = min(hi, lo + round(opts.playback_duration * NS_PER_S))
        if opts.playback_until_ns > 0:
            hi = min(hi, opts.playback_until_ns)
        if lo <= hi:
            segments.append(Segment(group, lo, hi))
    return segments


def estimate_total(
    bags: Sequence[Bag], segments: Sequence[Segment], topics: Collection[str]
) -> int:
    """Messages of ``topics`` the segments hold (exact for whole bags; scaled by time for a
    window)."""
    total = 0.0
    for seg in segments:
        for i in seg.bags:
            info = bags[i].info
            n = sum(t.count for t in info.topics if t.name in topics)
            span = info.end_ns - info.start_ns
            overlap = min(seg.stop_ns, info.end_ns) - max(seg.start_ns, info.start_ns)
            total += n if span <= 0 or overlap >= span else n * max(0, overlap) / span
    return round(total)


def segment_batches(
    bags: Sequence[Bag], seg: Segment, start_ns: int, topics: list[str], size: int
) -> Iterator[list[BagMessage]]:
    """The messages of ``topics`` in ``seg`` from ``start_ns`` on, in time order, in lists
    of up to ``size``."""
    stop = seg.stop_ns + 1
    if len(seg.bags) == 1:
        return bags[seg.bags[0]].batches(topics, start=start_ns, stop=stop, size=size)
    streams = [bags[i].messages(topics, start=start_ns, stop=stop) for i in seg.bags]
    return chunked(merge(streams), size)
