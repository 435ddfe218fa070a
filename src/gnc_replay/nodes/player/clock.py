"""The playback clock: bag time against a monotonic wall clock, with no ROS in it.

Like rosbag2's ``PlayerClock``: bag time runs at ``rate`` from an anchor (a bag time and
the wall time it was set at), stands still while paused and moves only by a jump. The
player paces every message with :meth:`PlaybackClock.due` and publishes ``/clock`` from
:meth:`PlaybackClock.now`; the wall time source is injected, so tests need no sleeps.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

NS_PER_S = 1_000_000_000


class PlaybackClock:
    """Bag time (POSIX ns) as a function of wall time (s of a monotonic clock).

    While playing, ``now = anchor_bag + (wall - anchor_wall) * rate``, but never past the
    hold set by :meth:`hold_at` (the player holds it at the next message not yet played,
    so a late playback does not run the clock ahead of what it published). While paused,
    ``now`` is the bag time it was paused at (or jumped to since).

    Args:
        start_ns: bag time to start at, ns.
        rate: bag seconds per wall second (> 0).
        paused: start paused.
        monotonic: the wall time source, s (``time.monotonic``; a fake one in tests).

    Raises:
        ValueError: ``rate`` is not a finite number > 0.
    """

    def __init__(
        self,
        start_ns: int,
        rate: float = 1.0,
        paused: bool = False,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        self._monotonic = monotonic
        self._rate = _checked(rate)
        self._paused = paused
        self._hold: int | None = None
        self._anchor_bag = int(start_ns)
        self._anchor_wall = monotonic()

    @property
    def rate(self) -> float:
        """Bag seconds per wall second."""
        return self._rate

    @property
    def is_paused(self) -> bool:
        """True while bag time stands still."""
        return self._paused

    def now(self) -> int:
        """Bag time now, ns (held, and frozen while paused)."""
        if self._paused:
            return self._anchor_bag
        elapsed = self._monotonic() - self._anchor_wall
        t = self._anchor_bag + int(elapsed * self._rate * NS_PER_S)
        return t if self._hold is None else min(t, self._hold)

    def due(self, bag_ns: int) -> float:
        """Wall time (s of the monotonic clock) at which bag time reaches ``bag_ns``.

        Returns ``math.inf`` while paused (nothing is due until resumed). A bag time at or
        before the anchor is due at once or in the past.
        """
        if self._paused:
            return math.inf
        return self._anchor_wall + (bag_ns - self._anchor_bag) / (self._rate * NS_PER_S)

    def until(self, bag_ns: int) -> float:
        """Wall seconds from now until ``bag_ns`` is due (≤ 0: due now; inf while paused)."""
        return self.due(bag_ns) - self._monotonic()

    def set_rate(self, rate: float) -> None:
        """Run at ``rate`` from now on; bag time goes on from where it is (no jump).

        Raises:
            ValueError: ``rate`` is not a finite number > 0.
        """
        rate = _checked(rate)
        if not self._paused:
            self._anchor_bag, self._anchor_wall = self.now(), self._monotonic()
        self._rate = rate

    def pause(self) -> None:
        """Stop bag time where it is now (idempotent)."""
        if not self._paused:
            self._anchor_bag = self.now()
            self._paused = True

    def resume(self) -> None:
        """Let bag time run again from where it stood (idempotent)."""
        if self._paused:
            self._paused = False
            self._anchor_wall = self._monotonic()

    def jump(self, bag_ns: int) -> None:
        """Move bag time to ``bag_ns`` (forward or backward), playing or paused."""
        self._anchor_bag, self._anchor_wall = int(bag_ns), self._monotonic()

    def hold_at(self, bag_ns: int | None) -> None:
        """Never let :meth:`now` run past ``bag_ns`` (None: no hold)."""
        self._hold = None if bag_ns is None else int(bag_ns)


def _checked(rate: float) -> float:
    rate = float(rate)
    if not (rate > 0 and math.isfinite(rate)):
        raise ValueError(f"playback rate must be a finite number > 0, not {rate!r}")
    return rate
