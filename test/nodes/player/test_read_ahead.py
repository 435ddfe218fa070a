"""The player's two readers (a thread ahead of playback, or inline): one behaviour."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from gnc_replay.io.bag import BagMessage
from gnc_replay.nodes.player.read_ahead import InlineRead, ReadAhead, Reader


def msg(k: int) -> BagMessage:
    return BagMessage(1000 + k, 0, k, "/a", bytes([0, 1, 0, 0, k % 256]))


def make(kind: str, source: Iterator[list[BagMessage]]) -> Reader:
    return ReadAhead(source, batches=2) if kind == "thread" else InlineRead(source)


def drain(reader: Reader) -> list[int]:
    out = []
    while (m := reader.peek()) is not None:
        out.append(m.position)
        reader.advance()
    return out


KINDS = ["thread", "inline"]


@pytest.mark.parametrize("kind", KINDS)
def test_batches_in_order_empty_ones_skipped(kind: str) -> None:
    batches = [[msg(0), msg(1)], [], [msg(2)], [msg(3), msg(4), msg(5)]]
    reader = make(kind, iter(batches))
    assert drain(reader) == [0, 1, 2, 3, 4, 5]
    assert reader.peek() is None and reader.error is None
    stats = reader.stats
    assert (stats.batches, stats.messages, stats.inline) == (3, 6, kind == "inline")
    reader.close()


@pytest.mark.parametrize("kind", KINDS)
def test_ready_and_consumed_to(kind: str) -> None:
    reader = make(kind, iter([[msg(0), msg(1), msg(2)], [msg(3)]]))
    reader.peek()  # the thread's first batch, waited for
    batch, k = reader.ready()
    assert [m.position for m in batch[k:]] == [0, 1, 2]
    reader.consumed_to(3)
    assert reader.peek() is not None  # the next batch (the thread: waited for)
    batch, k = reader.ready()
    assert [m.position for m in batch[k:]] == [3]
    reader.consumed_to(k + 1)
    assert reader.peek() is None
    assert reader.ready() == ([], 0)
    reader.close()


@pytest.mark.parametrize("kind", KINDS)
def test_a_reading_error_keeps_what_came_before(kind: str) -> None:
    def source() -> Iterator[list[BagMessage]]:
        yield [msg(0), msg(1)]
        raise OSError("disk gone")

    reader = make(kind, source())
    assert drain(reader) == [0, 1]
    assert isinstance(reader.error, OSError) and "disk gone" in str(reader.error)
    reader.close()


@pytest.mark.parametrize("kind", KINDS)
def test_close_releases_the_source(kind: str) -> None:
    closed: list[bool] = []

    def source() -> Iterator[list[BagMessage]]:
        try:
            k = 0
            while True:
                yield [msg(k)]
                k += 1
        finally:
            closed.append(True)

    reader = make(kind, source())
    assert reader.peek() is not None
    reader.close()
    reader.close()  # idempotent
    if kind == "inline":  # the thread's generator is released with the thread
        assert closed == [True]
        reader.advance()
        assert reader.peek() is None  # nothing read after the close
