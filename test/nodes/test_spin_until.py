"""``graph.spin_until``: one executor call per wait, ended by a future, a stop flag or a
raising callback.

rclpy's EventsExecutor leaves one Python object behind per ``spin_until_future_complete``
call (``bench/bench_leaks.py``), so the graph's long waits must not be cut into short
slices; a watch timer is what lets a signal handler's ``stop`` end the wait.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.task import Future
from std_msgs.msg import String

from gnc_replay.graph import spin as graph
from gnc_replay.nodes.common import events_executor
from gnc_replay.testing import RosHarness

EXECUTORS: dict[str, Callable[[Context], Executor]] = {
    "events": events_executor,
    "single": lambda context: SingleThreadedExecutor(context=context),
}


class Counting:
    """An executor stand-in that counts the ``spin_until_future_complete`` calls."""

    def __init__(self, executor: Any) -> None:
        self.executor = executor
        self.context = executor.context
        self.calls = 0

    def spin_until_future_complete(self, future: Any, timeout_sec: float | None = None) -> None:
        self.calls += 1
        self.executor.spin_until_future_complete(future, timeout_sec=timeout_sec)


@pytest.fixture(params=sorted(EXECUTORS))
def world(request: pytest.FixtureRequest) -> Iterator[RosHarness]:
    with RosHarness.open(EXECUTORS[request.param]) as harness:
        yield harness


def test_a_wait_is_one_call_and_ends_with_its_future(world: RosHarness) -> None:
    until = Future()
    got: list[str] = []
    world.probe.create_subscription(String, "/spin_until", lambda m: got.append(m.data), 50)
    pub = world.probe.create_publisher(String, "/spin_until", 50)
    world.wait_for_subscribers(pub)
    sent = threading.Event()

    def burst() -> None:
        for i in range(20):
            pub.publish(String(data=str(i)))
        sent.set()

    counting = Counting(world.executor)
    # the burst, then the end 1.2 s later: over two watch periods, so the wait must not
    # end on a timer tick
    timers = [threading.Timer(0.3, burst), threading.Timer(1.5, until.set_result, (None,))]
    started = time.monotonic()
    for timer in timers:
        timer.start()
    graph.spin_until(counting, world.probe, until, longest_s=30.0)
    waited = time.monotonic() - started
    for timer in timers:
        timer.join(timeout=5.0)
    assert until.done() and sent.is_set()
    assert counting.calls == 1
    assert 1.4 <= waited < 10.0
    assert len(got) == 20  # callbacks ran during the one call
    assert not until._callbacks  # its done callback was taken off again


def test_stop_ends_the_wait_within_the_watch_period(world: RosHarness) -> None:
    stop = threading.Event()
    threading.Timer(0.2, stop.set).start()
    counting = Counting(world.executor)
    started = time.monotonic()
    graph.spin_until(counting, world.probe, stop=stop, watch_s=0.1, longest_s=30.0)
    assert stop.is_set()
    assert time.monotonic() - started < 5.0
    assert counting.calls == 1
    assert not list(world.probe.timers)  # the watch timer is gone


def test_a_finished_future_returns_at_once(world: RosHarness) -> None:
    until = Future()
    until.set_result(None)
    counting = Counting(world.executor)
    graph.spin_until(counting, world.probe, until, longest_s=30.0)
    assert counting.calls <= 1


def test_a_raising_callback_ends_the_wait_with_its_exception(world: RosHarness) -> None:
    def boom(_msg: String) -> None:
        raise RuntimeError("boom in a callback")

    world.probe.create_subscription(String, "/spin_until_boom", boom, 10)
    pub = world.probe.create_publisher(String, "/spin_until_boom", 10)
    world.wait_for_subscribers(pub)
    pub.publish(String(data="x"))
    with pytest.raises(RuntimeError, match="boom in a callback"):
        graph.spin_until(world.executor, world.probe, Future(), longest_s=30.0)
    assert not list(world.probe.timers)
