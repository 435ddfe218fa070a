"""The player, in process: bags written in tmp_path, played into probe subscribers."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped
from gnc_msgs.msg import PlaybackState
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbag2_interfaces.srv import (
    Burst,
    GetRate,
    IsPaused,
    Pause,
    PlayNext,
    Seek,
    SetRate,
    Stop,
    TogglePaused,
)
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header, String

from gnc_replay import cli
from gnc_replay.io.bags import open_writer
from gnc_replay.nodes.flow import Acknowledger
from gnc_replay.nodes.player import PlayerNode, exit_code
from gnc_replay.testing import RosHarness

T0 = 1_700_000_000_000_000_000
MS = 1_000_000


def make_bag(
    path: Path,
    storage: str = "sqlite3",
    n: int = 20,
    step_ns: int = MS,
    t0: int = T0,
    topics: tuple[str, ...] = ("/a", "/b"),
    tie_every: int = 4,
) -> list[tuple[int, str, str]]:
    """Topics of std_msgs/String; every ``tie_every``-th message repeats the previous stamp."""
    order = []
    with open_writer(path, storage) as bag:
        for topic in topics:
            bag.add_topic(topic, "std_msgs/msg/String")
        t = t0
        for i in range(n):
            if i and i % tie_every:
                t += step_ns
            topic = topics[i % len(topics)]
            text = f"{path.name}:{i}"
            bag.write_raw(topic, t, serialize_message(String(data=text)))
            order.append((t, topic, text))
    return order


def player(ros: RosHarness, bags: list[Path], **params: Any) -> PlayerNode:
    params.setdefault("progress", False)
    params.setdefault("wait_for_subscribers", 1)
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = PlayerNode(
        bags=[str(b) for b in bags], context=ros.context, parameter_overrides=overrides
    )
    return ros.add(node)  # type: ignore[return-value]


def listen(ros: RosHarness, topics: tuple[str, ...] = ("/a", "/b")) -> list[tuple[str, str]]:
    """One list of (topic, text) in arrival order across ``topics``."""
    got: list[tuple[str, str]] = []
    for topic in topics:
        ros.probe.create_subscription(
            String, topic, lambda m, t=topic: got.append((t, m.data)), qos(1000)
        )
    return got


def acking_listener(
    ros: RosHarness, topic: str, depth: int = 10, every: int = 4
) -> tuple[list[str], Acknowledger]:
    """A probe subscriber that takes part in --max flow control."""
    got: list[str] = []
    acker = Acknowledger(ros.probe, [topic], every=every)

    def on_msg(m: String) -> None:
        got.append(m.data)
        acker.processed(topic)

    ros.probe.create_subscription(String, topic, on_msg, qos(depth))
    return got, acker


def qos(depth: int) -> QoSProfile:
    return QoSProfile(
        depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
    )


def call(ros: RosHarness, srv: Any, name: str, request: Any = None) -> Any:
    client = ros.probe.create_client(srv, f"/player/{name}")
    return ros.call(client, request if request is not None else srv.Request())


def finished(node: PlayerNode) -> bool:
    return node.done.is_set()


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_order_counts_content(ros: RosHarness, tmp_path: Path, storage: str) -> None:
    """Every message, in bag order (equal stamps too), bytes unchanged.

    Both topics are remapped onto one so a single subscription sees the publish order
    (an executor serves separate subscriptions in its own order, not arrival order).
    """
    expected = make_bag(tmp_path / "bag", storage, n=40)
    got = listen(ros, ("/all",))
    node = player(ros, [tmp_path / "bag"], rate=10.0, remap=["/a:=/all", "/b:=/all"])
    ros.spin_until(lambda: len(got) >= 40 and finished(node), what="all messages")
    assert [text for _, text in got] == [text for _, _, text in expected]
    assert node.messages_sent == 40
    assert exit_code(node) == 0


def test_clock_values(ros: RosHarness, tmp_path: Path) -> None:
    expected = make_bag(tmp_path / "bag", n=31, step_ns=10 * MS, tie_every=10**9)
    clock: list[int] = []
    ros.probe.create_subscription(
        Clock, "/clock", lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec), qos(1000)
    )
    got = listen(ros)
    node = player(ros, [tmp_path / "bag"], rate=1.0, clock_hz=100.0)
    ros.spin_until(lambda: finished(node) and len(got) == 31, what="playback")
    ros.spin_until(lambda: bool(clock) and clock[-1] == expected[-1][0], what="last /clock")
    assert clock[0] == expected[0][0]
    assert clock == sorted(clock)  # never backwards
    assert all(expected[0][0] <= c <= expected[-1][0] for c in clock)
    assert len(clock) >= 10  # ~30 at 100 Hz over 0.3 s


def test_rate_two_halves_the_wall_span(ros: RosHarness, tmp_path: Path) -> None:
    """At rate 2 the bag-time span is twice the wall-clock span of arrival (±10 %)."""
    expected = make_bag(tmp_path / "bag", n=25, step_ns=50 * MS, tie_every=10**9)
    arrivals: list[float] = []
    ros.probe.create_subscription(
        String, "/a", lambda m: arrivals.append(time.monotonic()), qos(1000)
    )
    ros.probe.create_subscription(
        String, "/b", lambda m: arrivals.append(time.monotonic()), qos(1000)
    )
    node = player(ros, [tmp_path / "bag"], rate=2.0)
    ros.spin_until(lambda: len(arrivals) == 25 and finished(node), what="playback")
    bag_span = (expected[-1][0] - expected[0][0]) / 1e9  # 1.2 s
    wall_span = arrivals[-1] - arrivals[0]  # ~0.6 s
    assert bag_span / wall_span == pytest.approx(2.0, rel=0.1)


def test_high_rate_keeps_topic_proportions(ros: RosHarness, tmp_path: Path) -> None:
    """At -r 50 a 10:1 pair of streams still arrives 10:1 all along (rosbag2 #2091).

    Both topics are remapped onto one so that arrival order is the order of publication.
    """
    with open_writer(tmp_path / "bag", "sqlite3") as bag:
        bag.add_topic("/fast", "std_msgs/msg/String")
        bag.add_topic("/slow", "std_msgs/msg/String")
        for i in range(400):  # 100 Hz and 10 Hz for 4 s of bag time
            bag.write_raw("/fast", T0 + i * 10 * MS, serialize_message(String(data="f")))
            if i % 10 == 0:
                bag.write_raw("/slow", T0 + i * 10 * MS, serialize_message(String(data="s")))
    arrivals: list[tuple[float, str]] = []
    ros.probe.create_subscription(
        String, "/mix", lambda m: arrivals.append((time.monotonic(), m.data)), qos(1000)
    )
    node = player(ros, [tmp_path / "bag"], rate=50.0, remap=["/fast:=/mix", "/slow:=/mix"])
    ros.spin_until(lambda: len(arrivals) == 440 and finished(node), what="playback")
    start, end = arrivals[0][0], arrivals[-1][0]
    assert end - start >= 0.5 * 4.0 / 50.0  # paced, not dumped at once (a busy machine is slower)
    for k in range(1, 4):  # at each quarter of the wall span, the same 10:1 mix
        cut = start + k * (end - start) / 4
        fast = sum(1 for t, kind in arrivals if t <= cut and kind == "f")
        slow = sum(1 for t, kind in arrivals if t <= cut and kind == "s")
        assert abs(fast - 10 * slow) <= 10, (k, fast, slow)


def test_pause_really_stops_and_resume_continues(ros: RosHarness, tmp_path: Path) -> None:
    make_bag(tmp_path / "bag", n=200, step_ns=10 * MS, tie_every=10**9, topics=("/a",))
    got = listen(ros, ("/a",))
    states: list[PlaybackState] = []
    ros.probe.create_subscription(
        PlaybackState,
        "/player/state",
        states.append,
        QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL),
    )
    node = player(ros, [tmp_path / "bag"], rate=1.0)
    ros.spin_until(lambda: len(got) >= 5, what="first messages")
    assert call(ros, Pause, "pause") is not None  # rosbag2: an empty response
    assert call(ros, IsPaused, "is_paused").paused
    ros.spin_until(lambda: node.state.name == "PAUSED", what="paused state")
    n = len(got)
    ros.spin_for(0.3)  # 30 messages would have come at rate 1
    assert len(got) == n
    assert node.messages_sent == n
    ros.spin_until(lambda: any(s.state == PlaybackState.STATE_PAUSED for s in states))
    assert call(ros, TogglePaused, "toggle_paused") is not None
    assert not call(ros, IsPaused, "is_paused").paused  # playing
    ros.spin_until(lambda: len(got) >= n + 5, what="playing again")
    assert [int(t.split(":")[1]) for _, t in got] == list(range(len(got)))
    assert call(ros, Stop, "stop") is not None
    ros.spin_until(lambda: finished(node), what="stopped")
    assert node.state.name == "STOPPED"
    assert node.messages_sent < 200


def test_play_next_burst_seek(ros: RosHarness, tmp_path: Path) -> None:
    expected = make_bag(tmp_path / "bag", n=60, step_ns=10 * MS, tie_every=10**9, topics=("/a",))
    got = listen(ros, ("/a",))
    node = player(ros, [tmp_path / "bag"], start_paused=True)
    ros.wait_for_publishers("/a")
    ros.spin_until(lambda: ros.probe.count_subscribers("/a") >= 1)
    # play_next: exactly one message each time.
    for k in range(3):
        assert call(ros, PlayNext, "play_next").success
        ros.spin_until(lambda k=k: len(got) >= k + 1, what="next message")
    ros.spin_for(0.2)
    assert got == [(t, x) for _, t, x in expected[:3]]
    # burst: N more.
    burst = call(ros, Burst, "burst", Burst.Request(num_messages=5))
    assert burst.actually_burst == 5
    ros.spin_until(lambda: len(got) >= 8, what="burst")
    ros.spin_for(0.1)
    assert got == [(t, x) for _, t, x in expected[:8]]
    # seek between messages 40 and 41: the next message is 41.
    target = expected[40][0] + 1
    assert call(
        ros, Seek, "seek", Seek.Request(time=Time(sec=target // 10**9, nanosec=target % 10**9))
    ).success
    assert call(ros, PlayNext, "play_next").success
    ros.spin_until(lambda: len(got) >= 9, what="message after seek")
    assert got[8] == (expected[41][1], expected[41][2])
    # seek backwards onto message 10's stamp exactly: message 10 comes next.
    t10 = expected[10][0]
    call(ros, Seek, "seek", Seek.Request(time=Time(sec=t10 // 10**9, nanosec=t10 % 10**9)))
    assert call(ros, PlayNext, "play_next").success
    ros.spin_until(lambda: len(got) >= 10)
    assert got[9] == (expected[10][1], expected[10][2])
    assert call(ros, IsPaused, "is_paused").paused
    assert node.messages_sent == 10


def test_set_and_get_rate(ros: RosHarness, tmp_path: Path) -> None:
    make_bag(tmp_path / "bag", n=4)
    player(ros, [tmp_path / "bag"], start_paused=True, wait_for_subscribers=0)
    assert call(ros, GetRate, "get_rate").rate == 1.0
    assert call(ros, SetRate, "set_rate", SetRate.Request(rate=3.5)).success
    assert call(ros, GetRate, "get_rate").rate == 3.5
    assert not call(ros, SetRate, "set_rate", SetRate.Request(rate=-1.0)).success


@pytest.mark.parametrize("thread", ["auto", "on"])
def test_max_is_lossless_into_a_shallow_queue(ros: RosHarness, tmp_path: Path, thread: str) -> None:
    """--max floods nothing: a depth-5 subscriber acking every 2 messages gets all 3000,
    read inline (the default under --max) or by a read-ahead thread."""
    expected = make_bag(tmp_path / "bag", n=3000, topics=("/a",), tie_every=10**9)
    got, _acker = acking_listener(ros, "/a", depth=5, every=2)
    node = player(ros, [tmp_path / "bag"], max=True, max_in_flight=4, read_ahead_thread=thread)
    ros.spin_until(lambda: len(got) >= 3000 and finished(node), timeout=60, what="all 3000")
    assert got == [x for _, _, x in expected]
    assert node.ackers_known() == {"/probe"}
    assert node.read_ahead_stats.inline is (thread == "auto")
    assert node.read_ahead_stats.messages == 3000


def test_a_stuck_acker_is_left_out_and_its_loss_reported(ros: RosHarness, tmp_path: Path) -> None:
    """An acker alive but stuck (it said hello, then acknowledges nothing) would hold --max
    forever: after ack_stall_timeout the player goes on without it, and says so."""
    from rclpy.node import Node

    make_bag(tmp_path / "bag", n=200, topics=("/a",), tie_every=10**9)
    got, _acker = acking_listener(ros, "/a", depth=50, every=2)
    stuck = ros.add(Node("stuck", context=ros.context))
    Acknowledger(stuck, ["/a"], every=2)  # its hello only: processed() is never called
    stuck.create_subscription(String, "/a", lambda _m: None, qos(50))
    node = player(
        ros, [tmp_path / "bag"], max=True, max_in_flight=4, ackers=2, ack_stall_timeout=0.5
    )
    ros.spin_until(lambda: len(got) >= 200 and finished(node), timeout=60, what="the bag")
    assert node.ackers_known() == {"/probe", "/stuck"}
    assert node.stalled == {("/a", "/stuck"): 0}
    assert any("/stuck acknowledged nothing of /a" in str(p) for p in node.problems)
    sent, acked = node.delivery()["/a"]
    assert sent == 200 and acked["/stuck"] == 0
    assert exit_code(node) == 3


def test_a_max_burst_beyond_the_window_takes_its_acks(ros: RosHarness, tmp_path: Path) -> None:
    """Under --max the acks come on the player's own executor, which a ``~/burst`` handler
    holds while it waits: the handler takes them itself, so a burst of five windows from a
    client whose subscriber is spun elsewhere is not cut at the first one."""
    import threading

    from rclpy.node import Node

    from gnc_replay.nodes.common import events_executor

    expected = make_bag(tmp_path / "bag", n=30, topics=("/a",), tie_every=10**9)
    far = Node("far", context=ros.context)
    got: list[str] = []
    acker = Acknowledger(far, ["/a"], every=2)
    far.create_subscription(
        String, "/a", lambda m: (got.append(m.data), acker.processed("/a")), qos(50)
    )
    executor = events_executor(ros.context)
    executor.add_node(far)
    stop = threading.Event()
    spinner = threading.Thread(
        target=lambda: [executor.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)]
    )
    spinner.start()
    try:
        node = player(ros, [tmp_path / "bag"], max=True, max_in_flight=4, start_paused=True)
        ros.spin_until(lambda: node.ackers_known() == {"/far"}, what="the far acker's hello")
        assert call(ros, Burst, "burst", Burst.Request(num_messages=20)).actually_burst == 20
        ros.spin_until(lambda: len(got) >= 20, what="the burst")
        assert got == [x for _, _, x in expected[:20]]
    finally:
        stop.set()
        spinner.join()
        executor.remove_node(far)
        far.destroy_node()
        executor.shutdown()


def test_topic_selection_and_remap(ros: RosHarness, tmp_path: Path) -> None:
    make_bag(tmp_path / "bag", n=12, topics=("/a", "/b", "/c"))
    got = listen(ros, ("/a", "/renamed", "/c"))
    node = player(
        ros,
        [tmp_path / "bag"],
        rate=20.0,
        regex="^/[ab]$",
        exclude_topics=["/c"],
        remap=["/b:=/renamed"],
    )
    ros.spin_until(lambda: finished(node) and len(got) >= 8, what="selection")
    assert {t for t, _ in got} == {"/a", "/renamed"}
    assert len(got) == 8
    node2_got = listen(ros, ("/c",))
    assert node2_got == []


def test_qos_overrides_from_yaml(ros: RosHarness, tmp_path: Path) -> None:
    make_bag(tmp_path / "bag", n=4)
    overrides = tmp_path / "qos.yaml"
    overrides.write_text("/a:\n  durability: transient_local\n  depth: 7\n")
    node = player(
        ros,
        [tmp_path / "bag"],
        qos_overrides_path=str(overrides),
        start_paused=True,
        wait_for_subscribers=0,
    )
    info = {i.node_name: i for i in node.get_publishers_info_by_topic("/a")}
    assert info["player"].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert node.outputs["/a"].qos.depth == 7  # the graph does not carry depth
    b = {i.node_name: i for i in node.get_publishers_info_by_topic("/b")}
    assert b["player"].qos_profile.durability == DurabilityPolicy.VOLATILE


def test_offset_duration_until_and_loop(ros: RosHarness, tmp_path: Path) -> None:
    expected = make_bag(tmp_path / "bag", n=20, step_ns=10 * MS, tie_every=10**9, topics=("/a",))
    got = listen(ros, ("/a",))
    node = player(ros, [tmp_path / "bag"], rate=10.0, start_offset=0.05, playback_duration=0.1)
    ros.spin_until(lambda: finished(node), what="window")
    ros.spin_until(lambda: len(got) == 11)
    assert got == [(t, x) for _, t, x in expected[5:16]]  # 50 ms .. 150 ms inclusive
    got.clear()
    until = expected[3][0]
    node.destroy_node()
    ros.nodes.remove(node)
    node = player(ros, [tmp_path / "bag"], rate=20.0, loop=True, playback_until_ns=until)
    ros.spin_until(lambda: len(got) >= 12, what="three loops")
    call(ros, Stop, "stop")
    ros.spin_until(lambda: finished(node))
    assert [x for _, x in got[:12]] == [x for _, _, x in expected[:4]] * 3


def test_several_bags_sequential_or_merged(ros: RosHarness, tmp_path: Path) -> None:
    first = make_bag(tmp_path / "one", n=6, tie_every=10**9, topics=("/a",))
    second = make_bag(tmp_path / "two", "mcap", n=6, tie_every=10**9, topics=("/a",))
    got = listen(ros, ("/a",))
    node = player(ros, [tmp_path / "one", tmp_path / "two"], rate=20.0)
    ros.spin_until(lambda: finished(node) and len(got) == 12, what="sequential")
    assert [x for _, x in got] == [x for _, _, x in first + second]
    node.destroy_node()
    ros.nodes.remove(node)
    got.clear()
    node = player(ros, [tmp_path / "one", tmp_path / "two"], rate=20.0, merge=True)
    ros.spin_until(lambda: finished(node) and len(got) == 12, what="merged")
    # equal stamps in both bags: bag order breaks the tie
    pairs = zip(first, second, strict=True)
    assert [x for _, x in got] == [x for pair in pairs for _, _, x in pair]


def test_state_is_latched(ros: RosHarness, tmp_path: Path) -> None:
    make_bag(tmp_path / "bag", n=4)
    node = player(ros, [tmp_path / "bag"], rate=50.0, wait_for_subscribers=0)
    ros.spin_until(lambda: finished(node))
    late: list[PlaybackState] = []
    ros.probe.create_subscription(
        PlaybackState,
        "/player/state",
        late.append,
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL),
    )
    ros.spin_until(lambda: bool(late), what="latched state")
    assert late[-1].state == PlaybackState.STATE_FINISHED
    assert late[-1].messages_total == 4


def _damage(path: Path, kind: str) -> None:
    store = next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
    if kind == "truncated":
        data = store.read_bytes()
        store.write_bytes(data[: len(data) * 6 // 10])
    elif kind == "corrupt":
        data = bytearray(store.read_bytes())
        mid = len(data) // 2 // 4096 * 4096
        data[mid : mid + 4096] = b"\xa5" * 4096
        store.write_bytes(bytes(data))
    else:
        (path / "metadata.yaml").unlink()


@pytest.mark.parametrize(
    ("storage", "kind", "thread"),
    [
        ("sqlite3", "truncated", "auto"),
        ("mcap", "truncated", "auto"),
        ("sqlite3", "corrupt", "auto"),
        ("sqlite3", "corrupt", "on"),
        ("mcap", "missing", "auto"),
    ],
)
def test_bad_bag_plays_the_readable_part(
    ros: RosHarness, tmp_path: Path, storage: str, kind: str, thread: str
) -> None:
    expected = make_bag(tmp_path / "bag", storage, n=4000, topics=("/a",), tie_every=10**9)
    _damage(tmp_path / "bag", kind)
    got, _acker = acking_listener(ros, "/a")
    node = player(  # max_in_flight ≤ the depth 10
        ros, [tmp_path / "bag"], max=True, max_in_flight=8, read_ahead_thread=thread
    )
    ros.spin_until(lambda: finished(node), timeout=30, what="playback")
    ros.spin_until(lambda: len(got) == node.messages_sent, what="delivery")
    assert 0 < len(got) <= len(expected)
    if kind == "missing":
        assert len(got) == len(expected)
    assert exit_code(node) == 3
    text = " ".join(str(p) for p in node.problems)
    assert str(tmp_path / "bag") in text


def test_unknown_type_is_skipped_and_reported(ros: RosHarness, tmp_path: Path) -> None:
    import sqlite3

    make_bag(tmp_path / "bag", n=6)
    db = next((tmp_path / "bag").glob("*.db3"))
    con = sqlite3.connect(db)
    con.execute("UPDATE topics SET type = 'alien_msgs/msg/Probe' WHERE name = '/b'")
    con.commit()
    con.close()
    got = listen(ros)
    node = player(ros, [tmp_path / "bag"], rate=50.0)
    ros.spin_until(lambda: finished(node) and len(got) == 3)
    assert {t for t, _ in got} == {"/a"}
    assert any(
        "alien_msgs/msg/Probe not installed" in str(p) and "/b" in str(p) for p in node.problems
    )
    assert exit_code(node) == 3


def stamped_bag(path: Path, stamps_s: list[int]) -> Path:
    """A bag of ``/h`` PointStamped messages with these header stamps (s), 1 ms apart."""
    with open_writer(path, "sqlite3") as bag:
        bag.add_topic("/h", "geometry_msgs/msg/PointStamped")
        for i, stamp_s in enumerate(stamps_s):
            msg = PointStamped(header=Header(stamp=Time(sec=stamp_s)))
            bag.write_raw("/h", T0 + i * MS, serialize_message(msg))
    return path


def test_header_stamp_backwards_is_reported(ros: RosHarness, tmp_path: Path) -> None:
    stamped_bag(tmp_path / "bag", [10, 11, 9, 12])
    got: list[PointStamped] = []
    ros.probe.create_subscription(PointStamped, "/h", got.append, qos(10))
    node = player(ros, [tmp_path / "bag"], rate=50.0)
    ros.spin_until(lambda: finished(node) and len(got) == 4)
    problems = [str(p) for p in node.problems]
    assert any("runs backwards by 2.0" in p and "/h message #2" in p for p in problems)
    assert exit_code(node) == 3


def test_header_stamp_backwards_is_reported_under_max_from_the_ack_callback(
    ros: RosHarness, tmp_path: Path
) -> None:
    """A window of 1: every message after the first goes out from the ack's callback
    (``_pump`` → ``_burst``'s inline publishing), stamps checked there too."""
    stamped_bag(tmp_path / "bag", [10, 11, 9, 12, 8])
    got: list[int] = []
    acker = Acknowledger(ros.probe, ["/h"], every=1)

    def on_msg(m: PointStamped) -> None:
        got.append(m.header.stamp.sec)
        acker.processed("/h")

    ros.probe.create_subscription(PointStamped, "/h", on_msg, qos(10))
    node = player(ros, [tmp_path / "bag"], max=True, max_in_flight=1)
    me = ros.probe.get_fully_qualified_name()
    # The last ack is taken by a callback after the last message went out: wait for it.
    ros.spin_until(
        lambda: finished(node) and len(got) == 5 and node.delivery()["/h"][1].get(me) == 5
    )
    assert got == [10, 11, 9, 12, 8]
    assert node.delivery()["/h"] == (5, {me: 5})
    problems = [str(p) for p in node.problems]
    assert any("runs backwards by 2.0" in p and "/h message #2" in p for p in problems)
    assert any("runs backwards 2 times on /h" in p for p in problems)


def test_cli_exit_codes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    make_bag(tmp_path / "good", n=5)
    assert cli.main(["play", str(tmp_path / "good"), "-r", "100", "--no-progress"]) == 0
    make_bag(tmp_path / "bad", n=2000, topics=("/a",))
    _damage(tmp_path / "bad", "truncated")
    assert cli.main(["play", str(tmp_path / "bad"), "--max", "--ackers", "0", "--no-progress"]) == 3
    err = capsys.readouterr().err
    assert "damaged" in err and str(tmp_path / "bad") in err
    assert cli.main(["play", str(tmp_path / "nothing"), "--no-progress"]) == 1
    assert "no such bag" in capsys.readouterr().err
    assert cli.main(["play", str(tmp_path / "good"), "--regex", "("]) == 2


def test_player_inside_one_shared_executor_with_a_busy_node(
    ros: RosHarness, tmp_path: Path
) -> None:
    """Timing does not depend on the shared executor being idle."""
    make_bag(tmp_path / "bag", n=30, step_ns=10 * MS, tie_every=10**9)
    busy = ros.probe.create_timer(0.0, lambda: None)  # keeps the executor saturated
    got = listen(ros)
    node = player(ros, [tmp_path / "bag"], rate=1.0)
    ros.spin_until(lambda: finished(node) and len(got) == 30, what="playback beside a busy timer")
    busy.cancel()
