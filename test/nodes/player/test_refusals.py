"""What the player plays and refuses (issue 20, items 3, 5, 2 and 8): service events, a
topic ROS will not publish, non-CDR and empty topics; each refusal one line."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import pytest
import yaml
from rcl_interfaces.srv import GetParameters_Event
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from gnc_replay import cli
from gnc_replay.io.bags import open_writer
from gnc_replay.nodes.player import PlayerNode, exit_code
from gnc_replay.testing import RosHarness

T0 = 1_700_000_000_000_000_000
MS = 1_000_000
EVENTS = "/params/_service_event"
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def service_bag(path: Path, n: int = 4) -> None:
    """A plain topic /a and the events of service /params (rcl_interfaces GetParameters)."""
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import StoragePlugin

    writer = Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3)
    with writer:
        a = writer.add_connection(
            "/a", "std_msgs/msg/String", msgdef="string data", rihs01="RIHS01_00"
        )
        ev = writer.add_connection(
            EVENTS, "rcl_interfaces/srv/GetParameters_Event", msgdef="", rihs01="RIHS01_00"
        )
        for i in range(n):
            writer.write(a, T0 + i * MS, serialize_message(String(data=str(i))))
            event = GetParameters_Event()
            event.info.sequence_number = i
            writer.write(ev, T0 + i * MS, serialize_message(event))


def play(ros: RosHarness, bag: Path, **params: Any) -> PlayerNode:
    params.setdefault("progress", False)
    params.setdefault("max", True)
    params.setdefault("ackers", 0)
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = PlayerNode(bags=[str(bag)], context=ros.context, parameter_overrides=overrides)
    ros.add(node)
    ros.spin_until(node.done.is_set, what="played")
    return node


@pytest.mark.parametrize(
    ("params", "played"),
    [
        ({}, {"/a", EVENTS}),  # Jazzy plays service events by default
        ({"services": ["/params"]}, {EVENTS}),  # services only: no plain topic
        ({"services": [EVENTS]}, {EVENTS}),  # the event topic's name works too
        ({"topics": ["/a"]}, {"/a"}),  # topics only: no service
        ({"topics": ["/a"], "services": ["/params"]}, {"/a", EVENTS}),
        ({"exclude_services": ["/params"]}, {"/a"}),
    ],
)
def test_service_events_play_like_jazzy(
    ros: RosHarness, tmp_path: Path, params: dict[str, Any], played: set[str]
) -> None:
    service_bag(tmp_path / "bag")
    got: dict[str, list[bytes]] = {"/a": [], EVENTS: []}
    ros.probe.create_subscription(String, "/a", got["/a"].append, KEEP_ALL, raw=True)
    ros.probe.create_subscription(
        GetParameters_Event, EVENTS, got[EVENTS].append, KEEP_ALL, raw=True
    )
    node = play(ros, tmp_path / "bag", wait_for_subscribers=1, **params)
    assert set(node.outputs) == played
    ros.spin_until(lambda: all(len(got[t]) == 4 for t in played), what="delivery")
    assert exit_code(node) == 0, [str(p) for p in node.problems]


def test_a_topic_of_another_type_in_this_process_is_one_line(
    ros: RosHarness, tmp_path: Path
) -> None:
    """/iru/rates as sensor_msgs/Imu while the process subscribes it as String: rmw refuses
    the publisher (``RCLError``); the player refuses that topic and plays the rest."""
    from sensor_msgs.msg import Imu

    with open_writer(tmp_path / "bag", "sqlite3") as bag:
        bag.add_topic("/iru/rates", "sensor_msgs/msg/Imu")
        bag.add_topic("/a", "std_msgs/msg/String")
        for i in range(3):
            bag.write_raw("/iru/rates", T0 + i * MS, serialize_message(Imu()))
            bag.write_raw("/a", T0 + i * MS, serialize_message(String(data="x")))
    ros.probe.create_subscription(String, "/iru/rates", lambda _m: None, 10)
    node = play(ros, tmp_path / "bag")
    assert set(node.outputs) == {"/a"}
    lines = [str(p) for p in node.problems if "/iru/rates" in str(p)]
    assert len(lines) == 1 and "cannot publish" in lines[0] and "\n" not in lines[0], lines
    assert node.messages_sent == 3
    assert exit_code(node) == 3


def test_invalid_topic_name_and_non_cdr_topic_are_refused_in_one_line_each(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    with open_writer(tmp_path / "bag", "sqlite3") as bag:
        for topic in ("/a", "/bad name!", "/json", "/empty_json"):
            bag.add_topic(topic, "std_msgs/msg/String")
        for i in range(3):
            for topic in ("/a", "/bad name!", "/json"):
                bag.write_raw(topic, T0 + i * MS, serialize_message(String(data="x")))
    db = next((tmp_path / "bag").glob("*.db3"))
    con = sqlite3.connect(db)
    con.execute("UPDATE topics SET serialization_format = 'json' WHERE name LIKE '%json'")
    con.commit()
    con.close()
    code = cli.main(["play", str(tmp_path / "bag"), "--max", "--ackers", "0", "--no-progress"])
    err = capfd.readouterr().err
    assert code == 3, err
    assert "Traceback" not in err
    assert sum("/bad name!" in line and "cannot publish" in line for line in err.splitlines()) >= 1
    json_lines = [line for line in err.splitlines() if "/json:" in line and "WARN" in line]
    assert len(json_lines) == 1 and "not cdr" in json_lines[0], err
    assert not any("/empty_json" in line and "WARN" in line for line in err.splitlines()), err


def test_empty_refused_topic_and_the_users_filter_are_not_damage(
    ros: RosHarness, tmp_path: Path
) -> None:
    """A type not installed on an empty topic, or a topic the user excluded (whatever the
    reader says about it), leaves a clean replay: exit 0."""
    with open_writer(tmp_path / "bag", "sqlite3") as bag:
        bag.add_topic("/a", "std_msgs/msg/String")
        bag.add_topic("/alien", "std_msgs/msg/String")
        bag.add_topic("/alien_empty", "std_msgs/msg/String")
        for i in range(3):
            bag.write_raw("/a", T0 + i * MS, serialize_message(String(data="x")))
            bag.write_raw("/alien", T0 + i * MS, serialize_message(String(data="x")))
    db = next((tmp_path / "bag").glob("*.db3"))
    con = sqlite3.connect(db)
    con.execute("UPDATE topics SET type = 'alien_msgs/msg/Probe' WHERE name LIKE '/alien%'")
    con.commit()
    con.close()
    meta = tmp_path / "bag" / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    for entry in doc["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if entry["topic_metadata"]["name"].startswith("/alien"):
            entry["topic_metadata"]["type"] = "alien_msgs/msg/Probe"
    meta.write_text(yaml.safe_dump(doc))
    node = play(ros, tmp_path / "bag", exclude_topics=["/alien"])
    assert node.messages_sent == 3
    assert exit_code(node) == 0, [str(p) for p in node.problems]
    assert not any(": /alien:" in str(p) for p in node.problems)
    assert sum("/alien_empty" in str(p) for p in node.problems) == 1


def test_bag_time_past_builtin_time_is_one_line_not_a_wrapped_clock(
    ros: RosHarness, tmp_path: Path
) -> None:
    """int64 ns log times past 2038: ``builtin_interfaces/Time`` (int32 s) cannot hold them;
    /clock saturates instead of wrapping (rclpy does not check the range), reported once."""
    from rosgraph_msgs.msg import Clock

    late = 2**63 - 10**9
    with open_writer(tmp_path / "bag", "sqlite3") as bag:
        bag.add_topic("/a", "std_msgs/msg/String")
        for i in range(3):
            bag.write_raw("/a", late + i * MS, serialize_message(String(data="x")))
    clocks = ros.subscribe("/clock", Clock)
    node = play(ros, tmp_path / "bag", clock_hz=200.0, max=False, rate=1.0)
    ros.spin_until(lambda: bool(clocks), what="/clock")
    assert node.messages_sent == 3
    assert all(c.clock.sec == 2**31 - 1 for c in clocks)
    lines = [str(p) for p in node.problems if "builtin_interfaces/Time" in str(p)]
    assert len(lines) == 1
    assert exit_code(node) == 3
