"""Every rclpy process of the project stays on loopback in a private domain by default."""

from __future__ import annotations

import pytest

from gnc_replay import rosenv


def test_default_is_loopback_and_private(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    monkeypatch.delenv("GNC_REPLAY_NETWORK", raising=False)
    monkeypatch.delenv("GNC_REPLAY_DOMAIN_ID", raising=False)
    monkeypatch.setenv("ROS_DOMAIN_ID", "0")
    env = rosenv.configure()
    import os

    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env.discovery_range == "LOCALHOST" and not env.network
    assert 1 <= env.domain_id <= 100
    assert os.environ["ROS_DOMAIN_ID"] == str(env.domain_id)


def test_reserved_ids_differ() -> None:
    a = rosenv.reserve_domain_id(50)
    b = rosenv.reserve_domain_id(50)
    assert a != b


def test_network_opt_in_keeps_user_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    env = rosenv.configure(network=True)
    assert env == rosenv.RosEnvironment(domain_id=42, discovery_range="SUBNET", network=True)


def test_bad_domain_id(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "x")
    with pytest.raises(rosenv.ConfigError):
        rosenv.configure(network=True)
