"""``gnc-replay play``'s options as ``ros2 bag play`` takes them, and its Ctrl-C.

Bad numbers are one line and exit 2 before ROS starts; negative ``--playback-duration`` /
``--playback-until-*`` mean "no limit"; Ctrl-C (the only way to end ``--loop``) stops the
player cleanly with exit 130; ``--clock`` drops the bag's own ``/clock``, and
``--clock-topics`` / ``--clock-topics-all`` publish ``/clock`` at the time of the messages.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from test_domains import cli_run
from test_player import MS, T0, finished, listen, make_bag, player, qos

from gnc_replay import cli
from gnc_replay.io.bags import open_writer
from gnc_replay.testing import RosHarness

PLAY = (sys.executable, "-m", "gnc_replay.cli", "play")
BAD = [
    (["-r", "-2"], "-r/--rate must be > 0, not -2"),
    (["-r", "0"], "-r/--rate must be > 0, not 0"),
    (["-r", "nan"], "-r/--rate must be a finite number, not nan"),
    (["-d", "-1"], "-d/--delay must be >= 0, not -1"),
    (["--start-offset", "-1"], "--start-offset must be >= 0, not -1"),
    (["--clock", "0"], "--clock must be > 0, not 0"),
    (["--clock", "-5"], "--clock must be > 0, not -5"),
    (["--max-in-flight", "0"], "--max-in-flight must be > 0, not 0"),
    (["--read-ahead-queue-size", "-1"], "--read-ahead-queue-size must be > 0, not -1"),
    (["--wait-for-subscribers", "-1"], "--wait-for-subscribers must be >= 0, not -1"),
    (["--ack-stall-timeout", "-3"], "--ack-stall-timeout must be >= 0, not -3"),
    (["--playback-until-sec", "inf"], "--playback-until-sec must be a finite number, not inf"),
]


@pytest.mark.parametrize(("extra", "line"), BAD, ids=[" ".join(e) for e, _ in BAD])
def test_out_of_range_numbers_are_one_line_and_exit_2(
    extra: list[str], line: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["play", str(tmp_path / "bag"), *extra]) == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"gnc-replay play: {line}"]


@pytest.mark.parametrize(
    "extra",
    [
        ["--playback-duration", "-1"],
        ["--playback-until-sec", "-1"],
        ["--playback-until-nsec", "-1"],
        ["--playback-duration", "-1.5", "--playback-until-sec", "-1"],
    ],
)
def test_negative_duration_and_until_mean_no_limit(
    extra: list[str], ros: RosHarness, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    order = make_bag(tmp_path / "bag", n=12, topics=("/a",))
    got = listen(ros, ("/a",))
    env = {**os.environ, "ROS_DOMAIN_ID": str(ros.domain_id)}
    proc = subprocess.Popen(
        [*PLAY, str(tmp_path / "bag"), "-r", "20", "--wait-for-subscribers", "1", *extra],
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while proc.poll() is None and time.monotonic() < deadline:
        ros.spin_for(0.1)
    if proc.poll() is None:
        proc.kill()
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    ros.spin_until(lambda: len(got) == len(order), timeout=5.0, what="every message")


def test_until_options_are_exclusive(tmp_path: Path) -> None:
    argv = ["play", str(tmp_path), "--playback-until-sec", "1", "--playback-until-nsec", "1"]
    assert cli.main(argv) == cli.EXIT_USAGE
    assert cli.main(["play", str(tmp_path), "--clock", "--clock-topics-all"]) == cli.EXIT_USAGE


def test_ctrl_c_during_loop_stops_cleanly_with_130(tmp_path: Path) -> None:
    make_bag(tmp_path / "bag", n=400, step_ns=10 * MS, topics=("/a",))
    proc = subprocess.Popen(
        [*PLAY, str(tmp_path / "bag"), "--loop"],
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: list[str] = []
    try:
        assert proc.stderr is not None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            assert line, f"play ended early: {lines}"
            lines.append(line)
            if line.startswith("[player] "):  # the first progress line
                break
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=30)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    err = "".join(lines) + rest
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "Exception" not in err, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("gnc-replay play: interrupted (SIGINT) after "), last


def _bag_with_clock(path: Path) -> list[int]:
    """/a (String) and a recorded /clock at 1 s of its own; the times of /a."""
    times = []
    with open_writer(path, "sqlite3") as bag:
        bag.add_topic("/a", "std_msgs/msg/String")
        bag.add_topic("/b", "std_msgs/msg/String")
        bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for i in range(12):
            t = T0 + i * MS
            if i % 3 == 2:
                recorded = Clock()
                recorded.clock.sec = 1  # nothing the player would publish
                bag.write_raw("/clock", t, serialize_message(recorded))
            else:
                topic = "/a" if i % 3 == 0 else "/b"
                bag.write_raw(topic, t, serialize_message(String(data=str(i))))
                if topic == "/a":
                    times.append(t)
    return times


def _clocks(ros: RosHarness) -> list[int]:
    got: list[int] = []
    ros.probe.create_subscription(
        Clock, "/clock", lambda m: got.append(m.clock.sec * 10**9 + m.clock.nanosec), qos(1000)
    )
    return got


def test_clock_drops_the_recorded_clock(ros: RosHarness, tmp_path: Path) -> None:
    _bag_with_clock(tmp_path / "bag")
    clocks = _clocks(ros)
    got = listen(ros)
    node = player(ros, [tmp_path / "bag"], rate=1.0, clock_hz=200.0)
    assert "/clock" not in node.outputs
    ros.spin_until(lambda: finished(node) and len(got) == 8, what="playback")
    ros.spin_for(0.2)
    assert clocks and all(c >= T0 for c in clocks), "a recorded /clock was published"
    assert not [p for p in node.problems if "/clock" in str(p)]


def test_without_clock_the_recorded_clock_plays(ros: RosHarness, tmp_path: Path) -> None:
    _bag_with_clock(tmp_path / "bag")
    clocks = _clocks(ros)
    listen(ros)
    node = player(ros, [tmp_path / "bag"], rate=1.0)
    assert "/clock" in node.outputs
    ros.spin_until(lambda: finished(node) and len(clocks) == 4, what="the recorded /clock")
    assert clocks == [10**9] * 4


@pytest.mark.parametrize("which", ["topics", "all"])
def test_clock_topics_publish_at_the_times_of_their_messages(
    which: str, ros: RosHarness, tmp_path: Path
) -> None:
    a_times = _bag_with_clock(tmp_path / "bag")
    clocks = _clocks(ros)
    got = listen(ros)
    params = {"clock_topics": ["/a"]} if which == "topics" else {"clock_topics_all": True}
    node = player(ros, [tmp_path / "bag"], rate=1.0, **params)
    assert "/clock" not in node.outputs
    ros.spin_until(lambda: finished(node) and len(got) == 8, what="playback")
    first, last = T0, T0 + 11 * MS  # the segment's ends are published too
    want = a_times if which == "topics" else sorted(T0 + i * MS for i in range(12) if i % 3 != 2)
    ros.spin_until(lambda: set(want) <= set(clocks), timeout=5.0, what="/clock of each message")
    assert set(clocks) <= {*want, first, last}
    assert clocks == sorted(clocks)


def test_clock_topics_cannot_name_clock(ros: RosHarness, tmp_path: Path) -> None:
    _bag_with_clock(tmp_path / "bag")
    with pytest.raises(cli.ConfigError, match="/clock is not played"):
        player(ros, [tmp_path / "bag"], clock_topics=["/clock"])


def test_node_player_with_a_bad_parameter_is_a_usage_error(tmp_path: Path) -> None:
    make_bag(tmp_path / "bag", n=2)
    bags = f"bags:=[{tmp_path / 'bag'}]"
    proc = cli_run("node", "player", "--ros-args", "-p", "rate:=-2.0", "-p", bags)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "parameter rate" in lines[0] and "out of range" in lines[0], lines
