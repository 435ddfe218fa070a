"""Keyboard controls: key bytes parsed, a terminal (a pty) read, the actions rosbag2 binds."""

from __future__ import annotations

import os
import queue
import termios

import pytest

from gnc_replay.nodes.player.keyboard import RATE_STEP, Key, KeyboardControls, act, parse_keys


class FakePlayback:
    """Records each control call on a queue (the test waits on it, never sleeps)."""

    def __init__(self, rate: float = 1.0) -> None:
        self.rate = rate
        self.paused = False
        self.calls: queue.Queue[tuple[str, object]] = queue.Queue()

    def toggle_paused(self) -> bool:
        self.paused = not self.paused
        self.calls.put(("toggle", self.paused))
        return self.paused

    def play_next(self) -> bool:
        self.calls.put(("next", None))
        return True

    def set_rate(self, rate: float) -> bool:
        ok = rate > 0
        if ok:
            self.rate = rate
        self.calls.put(("rate", rate))
        return ok


def test_keys_are_parsed_from_terminal_bytes() -> None:
    keys, rest = parse_keys(b" \x1b[C\x1b[A\x1b[Bq\x1b[D ")
    assert keys == [Key.SPACE, Key.RIGHT, Key.UP, Key.DOWN, Key.SPACE]
    assert rest == b""


def test_an_escape_sequence_split_across_reads_is_kept() -> None:
    keys, rest = parse_keys(b" \x1b[")
    assert (keys, rest) == ([Key.SPACE], b"\x1b[")
    assert parse_keys(rest + b"A") == ([Key.UP], b"")


def test_the_actions_are_rosbag2s() -> None:
    p = FakePlayback(rate=1.0)
    act(Key.SPACE, p)
    assert p.calls.get_nowait() == ("toggle", True)
    act(Key.RIGHT, p)
    assert p.calls.get_nowait() == ("next", None)
    act(Key.UP, p)
    assert p.calls.get_nowait() == ("rate", 1.1) and RATE_STEP == 0.1
    act(Key.DOWN, p)
    act(Key.DOWN, p)
    assert [p.calls.get_nowait(), p.calls.get_nowait()] == [("rate", 1.0), ("rate", 0.9)]
    slow = FakePlayback(rate=0.1)
    act(Key.DOWN, slow)
    assert slow.calls.get_nowait() == ("rate", 0.0) and slow.rate == 0.1  # refused


def test_keys_typed_on_a_terminal_drive_the_player() -> None:
    master, slave = os.openpty()
    p = FakePlayback()
    log: list[str] = []
    keys = KeyboardControls(p, slave, log.append)
    try:
        before = termios.tcgetattr(slave)
        assert keys.start()
        assert not termios.tcgetattr(slave)[3] & termios.ICANON  # keys arrive one by one
        assert any("SPACE" in line for line in log)
        os.write(master, b" ")
        assert p.calls.get(timeout=5) == ("toggle", True)
        os.write(master, b"\x1b[C\x1b")
        os.write(master, b"[A")
        assert p.calls.get(timeout=5) == ("next", None)
        assert p.calls.get(timeout=5) == ("rate", pytest.approx(1.1))
    finally:
        keys.close()
        assert termios.tcgetattr(slave) == before  # the terminal is given back
        os.close(master)
        os.close(slave)


def test_no_terminal_no_keyboard() -> None:
    r, w = os.pipe()
    try:
        keys = KeyboardControls(FakePlayback(), r, print)
        assert not keys.start()
        keys.close()
    finally:
        os.close(r)
        os.close(w)
