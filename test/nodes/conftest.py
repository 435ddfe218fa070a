"""Node-test harness: a fresh rclpy Context on loopback, a private domain id, an executor
and a probe node per test (see :class:`gnc_replay.testing.RosHarness`)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from gnc_replay.testing import RosHarness


@pytest.fixture
def ros() -> Iterator[RosHarness]:
    """A private ROS world, torn down in order (nodes, executor, context)."""
    with RosHarness.open() as harness:
        yield harness
