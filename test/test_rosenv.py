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


def test_fastdds_profiles_are_the_projects_unless_the_user_has_some(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import os
    import xml.etree.ElementTree as ET

    monkeypatch.delenv("FASTRTPS_DEFAULT_PROFILES_FILE", raising=False)
    rosenv.configure()
    path = os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"]
    assert path.endswith("config/fastdds_profiles.xml")
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    writer = ET.parse(path).getroot().find("f:profiles/f:data_writer", ns)
    assert writer is not None and writer.get("is_default_profile") == "true"
    period = writer.find("f:times/f:heartbeatPeriod", ns)
    assert period is not None
    seconds = int(period.findtext("f:sec", namespaces=ns) or 0) + 1e-9 * int(
        period.findtext("f:nanosec", namespaces=ns) or 0
    )
    assert 0 < seconds < 3.0, "below Fast DDS's default of 3 s"
    monkeypatch.setenv("FASTRTPS_DEFAULT_PROFILES_FILE", "/theirs.xml")
    rosenv.configure()
    assert os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/theirs.xml"


def test_released_ids_are_taken_again_only_after_the_others() -> None:
    """A test process opens more private ROS worlds than there are domain ids: each gives
    its id back when it closes, and the next reservations move on to fresh ids first."""
    taken = []
    for _ in range(3 * len(rosenv.DOMAIN_RANGE)):
        d = rosenv.reserve_domain_id()
        taken.append(d)
        rosenv.release_domain_id(d)
    assert len(set(taken[:50])) == 50  # no id twice in a row of fresh ones
    a = rosenv.reserve_domain_id()
    b = rosenv.reserve_domain_id()
    assert a != b
    rosenv.release_domain_id(a)
    rosenv.release_domain_id(b)
