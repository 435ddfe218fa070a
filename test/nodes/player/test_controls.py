"""The mailbox between the player's services and its playback thread, without ROS."""

from __future__ import annotations

import math
import threading

from gnc_replay.nodes.player.controls import Controls, Taken


def requesting(c: Controls, **changes: object) -> tuple[threading.Thread, list[int]]:
    """A service handler's request, posted from a thread of its own (it waits)."""
    result: list[int] = []
    caller = threading.Thread(target=lambda: result.append(c.request(10.0, **changes)))
    caller.start()
    return caller, result


def test_requests_are_taken_once_and_dirty_marks_changes() -> None:
    c = Controls(paused=True, rate=1.0)
    assert c.dirty and c.paused and c.rate == 1.0 and not c.stopped
    assert c.take() == Taken(stop=False, seek_ns=None, steps=0, paused=True, rate=1.0)
    assert not c.dirty
    assert not c.toggle_paused()  # now playing
    assert c.dirty
    assert c.set_rate(2.5)
    for bad in (0.0, -1.0, math.inf, math.nan):
        assert not c.set_rate(bad)
    c.stop()
    assert c.take() == Taken(stop=True, seek_ns=None, steps=0, paused=False, rate=2.5)


def test_a_step_request_waits_for_the_playback_thread() -> None:
    c = Controls(paused=True, rate=1.0)
    c.take()
    caller, result = requesting(c, steps=3)
    while not c.dirty:
        c.wait(0.01)
    taken = c.take()
    assert taken.steps == 3 and c.dirty  # stays dirty while steps remain
    assert [c.step_done() for _ in range(3)] == [2, 1, 0]
    caller.join(10.0)
    assert result == [3]


def test_a_seek_is_taken_once_and_released() -> None:
    c = Controls(paused=False, rate=1.0)
    caller, result = requesting(c, seek_ns=42)
    while True:
        taken = c.take()
        if taken.seek_ns is not None:
            break
        c.wait(0.01)
    assert taken.seek_ns == 42 and c.take().seek_ns is None
    c.release()
    caller.join(10.0)
    assert result == [0]


def test_the_end_of_a_segment_ends_the_steps() -> None:
    c = Controls(paused=True, rate=1.0)
    caller, result = requesting(c, steps=5)
    while c.take().steps == 0:
        c.wait(0.01)
    c.step_done()
    c.end_steps()
    caller.join(10.0)
    assert result == [1] and c.take().steps == 0


def test_wait_returns_at_once_when_woken_before() -> None:
    c = Controls(paused=False, rate=1.0)
    c.wake()
    c.wait(60.0)  # would hang the test if the wake were lost
