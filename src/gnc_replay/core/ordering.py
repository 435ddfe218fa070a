"""A node's input buffer: messages of several streams released in header-stamp order.

rosbag2 records (and the player replays) messages in receive order; a recorder whose
receive times jitter, or whose clock steps back, hands a node messages whose header stamps
run backwards. :class:`StampOrder` holds each message until the newest header stamp seen
(its clock) is ``window_s`` past it and then releases the held messages in stamp order
(ties in arrival order), so every message that arrives within the window of its place
reaches the node's pipeline in order. A message older than one its buffer already released
is late: it is dropped and counted per stream (:class:`Late`), never fed out of order.

Streams are held per group (by default each stream alone: the pipelines merge their
streams themselves, whatever their relative lag); all groups run on one clock, so a sparse
stream is released as the others pass it. A message stamped more than the window beyond
the clock moves the clock only when a later one confirms it (another beyond the clock and
within the window of it: a forward jump of the data, e.g. a gap of years, or a recorder
clock stepping back, which puts newer messages among older ones); alone it is an outlier:
held, in its place in stamp order, while the clock stays (one far-future stamp must not
turn the buffer off, nor jump ahead of the data still to come before it).

Stamps are UTC POSIX ns; a window of 0 turns the buffer off (messages pass through as
they come, as before it existed).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from gnc_replay.core.spec import setting

NS = 1_000_000_000

T = TypeVar("T")


def window_setting() -> Any:
    """The ``reorder_window_s`` setting shared by the nodes that order their input."""
    return setting(
        description=(
            "input held this long of header-stamp time and released in stamp order; "
            "older arrivals are dropped and counted (0: no reordering)"
        ),
        unit="s",
        low=0.0,
        high=3600.0,
    )


@dataclass
class Late:
    """The late messages of one stream (dropped: older than what was already released).

    Attributes:
        stream: the stream (topic) name.
        count: messages dropped.
        first_ns: header stamp of the first one, UTC POSIX ns.
        largest_ns: the largest lag behind the stamps already released, ns.
    """

    stream: str
    count: int
    first_ns: int
    largest_ns: int

    def describe(self, window_s: float) -> str:
        """One line: what, where, how many."""
        return (
            f"{self.stream}: {self.count} message(s) from t={self.first_ns} ns on arrived up "
            f"to {self.largest_ns / NS:.3f} s behind messages already processed (beyond the "
            f"{window_s:g} s reorder window): dropped"
        )


@dataclass
class _Group(Generic[T]):
    held: list[tuple[int, int, T]] = field(default_factory=list)
    released: int | None = None  # stamp of the last message released


def _entry_key(entry: tuple[int, int, Any]) -> tuple[int, int]:
    return entry[0], entry[1]


class StampOrder(Generic[T]):
    """Messages of several streams, released in header-stamp order within a window.

    Example::

        order = StampOrder[bytes](10.0)
        for item in order.push(stamp_ns, "/iru/rates", data):
            handle(item)
        ...
        for item in order.drain():  # end of data
            handle(item)

    Args:
        window_s: hold time in header-stamp seconds (0: pass everything through).
    """

    def __init__(self, window_s: float) -> None:
        self.window_ns = round(max(0.0, window_s) * NS)
        self._groups: dict[str, _Group[T]] = {}
        self._order = 0
        self._clock: int | None = None
        self._jump: tuple[int, str] | None = None  # an unconfirmed stamp beyond the window
        self._drained = False
        #: late (dropped) messages per stream, in the order first seen
        self.late: dict[str, Late] = {}
        #: messages that arrived with a stamp before an earlier arrival's, per stream
        self.reordered: dict[str, int] = {}
        #: messages stamped beyond the window that no other confirmed (held), per stream
        self.outliers: dict[str, int] = {}
        self._stream_newest: dict[str, int] = {}
        #: the least stamp held in any group (None: nothing held): a push that moves the
        #: release point to below it releases nothing, without a look at every group
        self._least: int | None = None
        self._late_total = 0

    @property
    def held(self) -> int:
        """Messages waiting in the buffer."""
        return sum(len(g.held) for g in self._groups.values())

    @property
    def late_count(self) -> int:
        """Messages dropped as late, all streams."""
        return self._late_total

    def push(self, stamp_ns: int, stream: str, item: T, group: str = "") -> list[T]:
        """Add one message; returns the messages now due, in stamp order (may be empty).

        Args:
            stamp_ns: the message's header stamp, UTC POSIX ns.
            stream: its stream (topic), for the counts.
            item: what to hand back when it is due.
            group: the buffer it shares ("": the stream's own).
        """
        stamp = int(stamp_ns)
        newest = self._stream_newest
        before = newest.get(stream)
        if before is not None and stamp < before:
            self.reordered[stream] = self.reordered.get(stream, 0) + 1
        else:
            newest[stream] = stamp
        if self.window_ns == 0 or self._drained:
            return [item]
        key = group or stream
        g = self._groups.get(key)
        if g is None:
            g = self._groups[key] = _Group()
        if g.released is not None and stamp < g.released:
            self._late(stream, stamp, g.released - stamp)
            return []
        clock = self._clock
        self._order += 1
        entry = (stamp, self._order, item)
        if clock is not None and stamp > clock + self.window_ns:
            jump, self._jump = self._jump, (stamp, stream)
            if jump is None or abs(stamp - jump[0]) > self.window_ns:
                self.outliers[stream] = self.outliers.get(stream, 0) + 1
                self._hold(g, entry)  # alone so far: held, and the clock stays
                return []
            self.outliers[jump[1]] -= 1  # confirmed: the data jumped forward
            if not self.outliers[jump[1]]:
                del self.outliers[jump[1]]
            self._jump = None
        self._hold(g, entry)
        if clock is None or stamp > clock:
            self._clock = clock = stamp
        upto = clock - self.window_ns
        least = self._least
        if least is None or upto < least:
            return []
        return self._release(upto)

    def _hold(self, g: _Group[T], entry: tuple[int, int, T]) -> None:
        heapq.heappush(g.held, entry)
        if self._least is None or entry[0] < self._least:
            self._least = entry[0]

    def drain(self) -> list[T]:
        """Every held message, in stamp order (the end of the data).

        What still arrives after it (messages in flight when the node was flushed) passes
        through as it comes, as without the buffer.
        """
        self._drained = True
        return self._release(None)

    def _release(self, upto_ns: int | None) -> list[T]:
        due: list[tuple[int, int, T]] = []
        least: int | None = None
        for g in self._groups.values():
            held = g.held
            if held and (upto_ns is None or held[0][0] <= upto_ns):
                while held and (upto_ns is None or held[0][0] <= upto_ns):
                    due.append(heapq.heappop(held))
                g.released = due[-1][0]
            if held and (least is None or held[0][0] < least):
                least = held[0][0]
        self._least = least
        if len(due) > 1 and len(self._groups) > 1:
            due.sort(key=_entry_key)
        return [entry[2] for entry in due]

    def _late(self, stream: str, stamp: int, lag: int) -> None:
        self._late_total += 1
        late = self.late.get(stream)
        if late is None:
            self.late[stream] = Late(stream, 1, stamp, lag)
        else:
            late.count += 1
            late.largest_ns = max(late.largest_ns, lag)
