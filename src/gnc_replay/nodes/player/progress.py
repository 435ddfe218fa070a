"""The player's progress line on stderr: bag time, % done, msg/s, ETA, × real time."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from datetime import UTC, datetime

from gnc_replay.nodes.player.clock import NS_PER_S


class Progress:
    """The progress line: sim time, % done, msg/s, ETA, × real time (stderr).

    Args:
        sent: messages published so far (read at each line).
        enabled: print at all.
        period: wall seconds between lines.
    """

    def __init__(self, sent: Callable[[], int], enabled: bool, period: float) -> None:
        self._sent = sent
        self._enabled = enabled
        self._period = period
        self._tty = sys.stderr.isatty()
        now = time.monotonic()
        self.next_at = now + period if enabled else math.inf
        self._last = (now, sent(), 0)
        self._printed = False

    def tick(self, now: float, position_ns: int, done_ns: int, total_ns: int, paused: bool) -> None:
        """Print a line when one is due at ``now`` (wall s; ``math.inf`` forces one).

        Args:
            now: wall time, s (monotonic).
            position_ns: bag time played up to, ns.
            done_ns: bag time played of ``total_ns`` over all segments, ns.
            total_ns: bag time of every segment, ns.
            paused: playback is paused.
        """
        if not self._enabled or now < self.next_at:
            return
        wall = time.monotonic()
        t0, n0, d0 = self._last
        dt = max(wall - t0, 1e-9)
        sent = self._sent()
        rate = (sent - n0) / dt
        speed = (done_ns - d0) / NS_PER_S / dt
        pct = 100.0 * done_ns / total_ns if total_ns > 0 else 100.0
        eta = (total_ns - done_ns) / NS_PER_S / speed if speed > 0 else math.inf
        line = (
            f"[player] {_fmt_time(position_ns)}  {min(pct, 100.0):5.1f}%  "
            f"{rate:8.0f} msg/s  ETA {_fmt_duration(eta)}  x{speed:.2f} real time"
            f"{'  [paused]' if paused else ''}"
        )
        if self._tty:
            sys.stderr.write("\r" + line.ljust(100))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()
        self._printed = True
        self._last = (wall, sent, done_ns)
        self.next_at = wall + self._period

    def close(self) -> None:
        """End the line on a terminal."""
        if self._printed and self._tty:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _fmt_time(ns: int) -> str:
    return datetime.fromtimestamp(ns / NS_PER_S, tz=UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3]


def _fmt_duration(s: float) -> str:
    if not math.isfinite(s) or s < 0:
        return "--:--"
    m, sec = divmod(round(s), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{sec:02d}"
