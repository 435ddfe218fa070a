"""Keyboard controls of ``gnc-replay play`` when stdin is a terminal (as ``ros2 bag play``).

Space pauses or resumes, → publishes the next message while paused, ↑ and ↓ change the
rate by 0.1 (a rate that would not be > 0 is refused). The terminal is put in cbreak mode
(keys arrive one by one, unechoed; Ctrl-C still interrupts) and restored on :meth:`close`.
No ROS here: the keys drive any object with the player's control methods.
"""

from __future__ import annotations

import contextlib
import os
import select
import sys
import termios
import threading
import tty
from collections.abc import Callable
from enum import Enum
from typing import Any, Protocol

#: Rate change of one ↑ or ↓ press (as rosbag2: an absolute step of 0.1).
RATE_STEP = 0.1


class Key(Enum):
    """The keys the player acts on (their bytes in a terminal)."""

    SPACE = b" "
    RIGHT = b"\x1b[C"
    UP = b"\x1b[A"
    DOWN = b"\x1b[B"


#: What each key does, as shown at start.
HELP = {
    Key.SPACE: "pause/resume",
    Key.RIGHT: "play next message",
    Key.UP: f"rate +{RATE_STEP:g}",
    Key.DOWN: f"rate -{RATE_STEP:g}",
}
_NAMES = {
    Key.SPACE: "SPACE",
    Key.RIGHT: "CURSOR_RIGHT",
    Key.UP: "CURSOR_UP",
    Key.DOWN: "CURSOR_DOWN",
}


class Playback(Protocol):
    """The controls the keys drive (:class:`~gnc_replay.nodes.player.node.PlayerNode`)."""

    @property
    def rate(self) -> float: ...

    def toggle_paused(self) -> bool: ...

    def play_next(self) -> bool: ...

    def set_rate(self, rate: float) -> bool: ...


def parse_keys(data: bytes) -> tuple[list[Key], bytes]:
    """Split terminal input into keys.

    Args:
        data: bytes read so far.

    Returns:
        The keys found, in order (other bytes and escape sequences are ignored), and the
        tail that may be the start of an escape sequence (to prepend to the next read).
    """
    keys: list[Key] = []
    i = 0
    while i < len(data):
        if data[i : i + 1] == b"\x1b":
            seq = data[i : i + 3]
            if len(seq) < 3 and b"\x1b[".startswith(seq):
                return keys, data[i:]
            key = next((k for k in Key if k.value == seq), None)
            if key is not None:
                keys.append(key)
                i += 3
                continue
            i += 1
            continue
        if data[i : i + 1] == Key.SPACE.value:
            keys.append(Key.SPACE)
        i += 1
    return keys, b""


def stdin_fd() -> int | None:
    """stdin's file descriptor, None when it has none (closed, replaced by a test harness)."""
    try:
        return sys.stdin.fileno()
    except (AttributeError, OSError, ValueError):
        return None


def act(key: Key, playback: Playback) -> None:
    """Do what ``key`` asks of ``playback``."""
    if key is Key.SPACE:
        playback.toggle_paused()
    elif key is Key.RIGHT:
        playback.play_next()
    else:
        step = RATE_STEP if key is Key.UP else -RATE_STEP
        playback.set_rate(round(playback.rate + step, 9))


class KeyboardControls:
    """Read keys from a terminal on a thread of its own and act on them.

    Args:
        playback: what the keys drive.
        fd: the terminal's file descriptor (stdin's by default: :func:`stdin_fd`).
        log: where the key help goes at :meth:`start`.
    """

    def __init__(
        self, playback: Playback, fd: int | None = None, log: Callable[[str], None] = print
    ) -> None:
        self._playback = playback
        self._fd = stdin_fd() if fd is None else fd
        self._log = log
        self._saved: list[Any] | None = None
        self._wake_r, self._wake_w = -1, -1
        self._thread: threading.Thread | None = None

    def start(self) -> bool:
        """Start when the fd is a terminal; returns False (and does nothing) otherwise."""
        if self._fd is None or not os.isatty(self._fd):
            return False
        try:
            self._saved = termios.tcgetattr(self._fd)
            tty.setcbreak(self._fd)
        except termios.error:
            return False
        self._wake_r, self._wake_w = os.pipe()
        self._thread = threading.Thread(target=self._read, name="player-keys", daemon=True)
        self._thread.start()
        for key, what in HELP.items():
            self._log(f"press {_NAMES[key]} for {what}")
        return True

    def _read(self) -> None:
        assert self._fd is not None
        pending = b""
        while True:
            ready, _, _ = select.select([self._fd, self._wake_r], [], [])
            if self._wake_r in ready:
                return
            try:
                data = os.read(self._fd, 64)
            except OSError:
                return
            if not data:
                return
            keys, pending = parse_keys(pending + data)
            for key in keys:
                act(key, self._playback)

    def close(self) -> None:
        """Stop reading and give the terminal its settings back."""
        if self._thread is not None:
            os.write(self._wake_w, b"x")
            self._thread.join(timeout=5.0)
            for fd in (self._wake_r, self._wake_w):
                os.close(fd)
            self._thread = None
        if self._saved is not None and self._fd is not None:
            with contextlib.suppress(termios.error):
                termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
            self._saved = None
