"""The playback clock without ROS: a fake monotonic time source, no sleeps."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from gnc_replay.nodes.player.clock import NS_PER_S, PlaybackClock

T0 = 1_700_000_000 * NS_PER_S


class FakeTime:
    """A monotonic clock that moves only when told to (s)."""

    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


def clock(rate: float = 1.0, paused: bool = False) -> tuple[PlaybackClock, FakeTime]:
    wall = FakeTime()
    return PlaybackClock(T0, rate, paused, monotonic=wall), wall


def test_runs_at_the_rate_from_its_start() -> None:
    c, wall = clock(rate=2.0)
    assert c.now() == T0
    assert c.rate == 2.0 and not c.is_paused
    wall.advance(1.5)
    assert c.now() == T0 + 3 * NS_PER_S


def test_due_and_until() -> None:
    c, wall = clock(rate=4.0)
    assert c.due(T0 + 2 * NS_PER_S) == pytest.approx(100.5)
    assert c.until(T0 + 2 * NS_PER_S) == pytest.approx(0.5)
    wall.advance(0.5)
    assert c.until(T0 + 2 * NS_PER_S) == pytest.approx(0.0)
    assert c.until(T0) == pytest.approx(-0.5)  # in the past: due at once


def test_rate_change_mid_play_keeps_bag_time_continuous() -> None:
    c, wall = clock(rate=1.0)
    wall.advance(2.0)
    c.set_rate(10.0)
    assert c.now() == T0 + 2 * NS_PER_S  # no jump at the change
    wall.advance(0.5)
    assert c.now() == T0 + 7 * NS_PER_S
    assert c.due(T0 + 12 * NS_PER_S) == pytest.approx(wall.t + 0.5)
    c.set_rate(0.5)
    wall.advance(2.0)
    assert c.now() == T0 + 8 * NS_PER_S


def test_pause_and_resume_keep_the_position() -> None:
    c, wall = clock()
    wall.advance(3.0)
    c.pause()
    assert c.is_paused
    wall.advance(60.0)
    assert c.now() == T0 + 3 * NS_PER_S
    assert c.due(T0 + 4 * NS_PER_S) == math.inf
    assert c.until(T0 + 4 * NS_PER_S) == math.inf
    c.pause()  # idempotent
    c.resume()
    assert not c.is_paused
    assert c.now() == T0 + 3 * NS_PER_S
    assert c.due(T0 + 4 * NS_PER_S) == pytest.approx(wall.t + 1.0)
    wall.advance(1.0)
    c.resume()  # idempotent: no re-anchoring while playing
    assert c.now() == T0 + 4 * NS_PER_S


def test_set_rate_while_paused_applies_on_resume() -> None:
    c, wall = clock(paused=True)
    assert c.is_paused and c.now() == T0
    c.set_rate(3.0)
    wall.advance(5.0)
    assert c.now() == T0
    c.resume()
    wall.advance(1.0)
    assert c.now() == T0 + 3 * NS_PER_S


def test_jump_forward_and_backward() -> None:
    c, wall = clock(rate=2.0)
    wall.advance(1.0)
    c.jump(T0 + 100 * NS_PER_S)
    assert c.now() == T0 + 100 * NS_PER_S
    wall.advance(1.0)
    assert c.now() == T0 + 102 * NS_PER_S
    c.jump(T0 + 10 * NS_PER_S)
    assert c.now() == T0 + 10 * NS_PER_S
    assert c.due(T0 + 11 * NS_PER_S) == pytest.approx(wall.t + 0.5)


def test_jump_while_paused_moves_the_paused_position() -> None:
    c, wall = clock()
    c.pause()
    c.jump(T0 + 42 * NS_PER_S)
    assert c.is_paused and c.now() == T0 + 42 * NS_PER_S
    wall.advance(10.0)
    c.resume()
    wall.advance(1.0)
    assert c.now() == T0 + 43 * NS_PER_S


def test_hold_stops_the_clock_at_a_message_not_yet_played() -> None:
    c, wall = clock()
    c.hold_at(T0 + NS_PER_S)
    wall.advance(5.0)
    assert c.now() == T0 + NS_PER_S
    assert c.due(T0 + 2 * NS_PER_S) == pytest.approx(102.0)  # due is not held
    c.set_rate(2.0)  # goes on from the held time, not from where it would be
    c.hold_at(None)
    wall.advance(1.0)
    assert c.now() == T0 + 3 * NS_PER_S
    c.hold_at(T0 + 4 * NS_PER_S)
    wall.advance(10.0)
    c.pause()
    assert c.now() == T0 + 4 * NS_PER_S


@pytest.mark.parametrize("rate", [0.0, -1.0, math.inf, math.nan])
def test_a_rate_not_finite_and_positive_is_rejected(rate: float) -> None:
    with pytest.raises(ValueError, match="rate"):
        PlaybackClock(T0, rate, monotonic=FakeTime())
    c, _wall = clock(rate=2.0)
    with pytest.raises(ValueError, match="rate"):
        c.set_rate(rate)
    assert c.rate == 2.0


def test_the_clock_module_imports_no_ros() -> None:
    code = (
        "import sys\n"
        "import gnc_replay.nodes.player.clock\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosgraph_msgs',"
        " 'builtin_interfaces', 'gnc_msgs'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", out.stdout
