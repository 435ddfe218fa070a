"""The dashboard's raw pages and truth from the played bag (nodes/dashboard/bagfeed.py).

Session 10 measured the dashboard at 1.41× the graph's replay time, most of it the raw
pages' four extra subscriptions and the truth read on a thread of the graph's process;
now a child process reads the bag and the page gets each sample once the sim time has
reached it. These tests: the release (played so far, paused stands still, a seek back
starts over), the child's feed of a small bag, and the node taking its raw pages from the
bag with none of the raw topics subscribed.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest
from geometry_msgs.msg import QuaternionStamped
from gnc_msgs.msg import (
    AacsMode,
    AccelCounts,
    IruPacket,
    OnboardAttitude,
    PlaybackState,
    SruFix,
    ThrusterPulses,
)
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from gnc_replay.io.bags import open_writer
from gnc_replay.nodes import msgs as conv
from gnc_replay.nodes.dashboard import DashboardNode
from gnc_replay.nodes.dashboard.bagfeed import (
    STREAM_ROWS_PER_UPDATE,
    TYPES,
    BagFeed,
    RawRelease,
    read_feed,
    read_feed_in_child,
)
from gnc_replay.nodes.dashboard.conversions import dashboard_playback
from gnc_replay.testing import RosHarness

T0 = 1_500_000_000 * 1_000_000_000
NS = 1_000_000_000
RAW_TOPICS = ("/iru/rates", "/thrusters/pulses", "/accel/counts", "/aacs/attitude")


def rows(times: range) -> list[list[Any]]:
    return [[float(t), {"seq": t}] for t in times]


def seqs(out: dict[str, list[list[Any]]], page: str) -> list[int]:
    return [r[1]["seq"] for r in out.get(page, [])]


def test_release_hands_out_what_the_replay_has_reached() -> None:
    release = RawRelease({"iru": rows(range(101)), "thrusters": rows(range(31))})
    first = release.until(50.0)
    assert len(first["iru"]) == STREAM_ROWS_PER_UPDATE and seqs(first, "iru")[-1] == 50
    assert seqs(first, "thrusters") == list(range(31))  # events: every message
    assert release.until(50.0) == {}  # paused: nothing new, the page stands still
    assert seqs(release.until(53.5), "iru") == [51, 52, 53]
    back = release.until(20.0)  # a seek back: the latest sample before it, then on
    assert seqs(back, "iru") == [20] and seqs(back, "thrusters") == [20]
    assert seqs(release.until(21.0), "iru") == [21]


def write_bag(path: Path, seconds: int = 40) -> None:
    """IRU and SRU each second, onboard every 2 s, thrusters and accelerometer in the first
    10 s, truth at 4 Hz, one AACS mode."""
    types = {**TYPES, "/truth/attitude": "geometry_msgs/msg/QuaternionStamped"}
    with open_writer(path, "sqlite3") as bag:
        for topic, kind in types.items():
            bag.add_topic(topic, kind)

        def put(topic: str, t: int, msg: Any) -> None:
            msg.header.stamp = conv.ns_to_time(t)
            bag.write_raw(topic, t, serialize_message(msg))

        put("/aacs/mode", T0, AacsMode(phase=AacsMode.PHASE_NONE))
        for k in range(seconds * 4):
            t = T0 + k * NS // 4
            put("/truth/attitude", t, QuaternionStamped())
            if k % 4:
                continue
            s = k // 4
            rate = [s * 1e-3, 0.0, 0.0]
            iru = IruPacket(unit_id=1, seq=s, sample_interval=1.0, stamp_ns=[t], rate=rate)
            iru.delta_angle = rate
            put("/iru/rates", t, iru)
            put("/sru/attitude", t, SruFix(seq=s, valid=s < 20, sid_state=int(s >= 20)))
            if s % 2 == 0:
                put("/aacs/attitude", t, OnboardAttitude(seq=s))
            if s < 10:
                pulses = ThrusterPulses(seq=s, interval=0.25, thruster_ids=[1, 3])
                pulses.on_time = [0.01, 0.02]
                put("/thrusters/pulses", t, pulses)
                put("/accel/counts", t, AccelCounts(seq=s, interval=1.0, delta_v_dn=2))


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("bagfeed") / "short"
    write_bag(path)
    return path


def test_child_reads_truth_first_then_the_pages(bag: Path, tmp_path: Path) -> None:
    seen: list[BagFeed] = []
    feed = read_feed_in_child([str(bag)], on_truth=lambda f: seen.append(f) or None)
    assert seen and seen[0] is feed and feed.has_truth and feed.truth_t.shape == (160,)
    assert {page: len(r) for page, r in feed.raw.items()} == {
        "iru": 40, "sru": 40, "onboard": 20, "thrusters": 10, "accel": 10,
    }  # fmt: skip
    assert feed.raw["iru"][5][1]["rate_mrad_s"] == [5.0, 0.0, 0.0]
    last = feed.raw["thrusters"][-1][1]
    assert last["pulses_total"] == {"1": 10, "3": 10} and feed.raw["accel"][-1][1]["dn_total"] == 20
    assert len(feed.onboard) == 20 and not feed.notes
    assert [k for k, _ in feed.states] == ["mode", "sru", "sru"]  # with the truth
    assert read_feed([bag]).states == feed.states  # a review's, in process
    missing = read_feed_in_child([str(tmp_path / "nothing")], pages=False)
    assert missing.notes and not missing.has_truth


def test_node_takes_raw_pages_from_the_bag_without_their_topics(ros: RosHarness, bag: Path) -> None:
    node = DashboardNode(
        context=ros.context,
        parameter_overrides=[Parameter("port", value=0), Parameter("update_period_s", value=0.05)],
    )
    ros.add(node)
    playback = PlaybackState(bag=str(bag), position=conv.ns_to_time(T0))
    node._on_playback(dashboard_playback(playback))  # the player names its bag
    deadline = time.monotonic() + 30.0
    while node.model._raw_feed is None and time.monotonic() < deadline:
        ros.executor.spin_once(timeout_sec=0.05)
    assert node.model._raw_feed is not None, "no raw feed from the bag"
    subscribed = {s.topic_name for s in node.subscriptions}
    # no callbacks for the raw pages, and no bag topic without acks (the player would poll)
    assert not subscribed & {*RAW_TOPICS, "/sru/attitude", "/aacs/mode"}, subscribed
    node.model.add("clock", T0 + 12 * NS)  # the replay has reached 12 s
    deadline = time.monotonic() + 10.0
    while len(node.model.raw.get("thrusters", ())) < 10 and time.monotonic() < deadline:
        ros.executor.spin_once(timeout_sec=0.05)
    assert node.model.raw["iru"][-1][0] == T0 / NS + 12  # nothing after the sim time
    assert max(r[0] for r in node.model.raw["onboard"]) == T0 / NS + 12
    assert len(node.model.raw["thrusters"]) == 10 and node.model.state["truth"]
