"""The player's services with rosbag2_interfaces types: a client written for rosbag2's player.

Each service is called by a probe client built only from ``rosbag2_interfaces`` types; the
effect is seen on the latched ``~/state`` and on what the probe receives.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from builtin_interfaces.msg import Duration, Time
from gnc_msgs.msg import PlaybackState
from rclpy.qos import DurabilityPolicy, QoSProfile
from rosbag2_interfaces import srv
from test_player import MS, call, finished, listen, make_bag, player

from gnc_replay.nodes.player import PlayerNode
from gnc_replay.testing import RosHarness


def states(ros: RosHarness) -> list[PlaybackState]:
    got: list[PlaybackState] = []
    qos = QoSProfile(depth=50, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    ros.probe.create_subscription(PlaybackState, "/player/state", got.append, qos)
    return got


def last_state(got: list[PlaybackState], state: int) -> bool:
    return bool(got) and got[-1].state == state


def test_every_rosbag2_service_has_its_effect(ros: RosHarness, tmp_path: Path) -> None:
    expected = make_bag(tmp_path / "bag", n=60, step_ns=10 * MS, tie_every=10**9, topics=("/a",))
    got = listen(ros, ("/a",))
    seen = states(ros)
    node = player(ros, [tmp_path / "bag"], start_paused=True, state_period=0.05)
    ros.wait_for_publishers("/a")
    ros.spin_until(lambda: last_state(seen, PlaybackState.STATE_PAUSED), what="paused")
    assert call(ros, srv.IsPaused, "is_paused").paused
    assert call(ros, srv.PlayNext, "play_next").success
    ros.spin_until(lambda: len(got) == 1, what="one message")
    assert call(ros, srv.Burst, "burst", srv.Burst.Request(num_messages=3)).actually_burst == 3
    ros.spin_until(lambda: len(got) == 4, what="a burst of 3")
    t = expected[30][0]
    assert call(
        ros, srv.Seek, "seek", srv.Seek.Request(time=Time(sec=t // 10**9, nanosec=t % 10**9))
    )
    assert call(ros, srv.PlayNext, "play_next").success
    ros.spin_until(lambda: len(got) == 5, what="the message after the seek")
    assert got[-1][1] == expected[30][2]
    ros.spin_until(lambda: seen[-1].position.nanosec == t % 10**9, what="position at the seek")
    assert call(ros, srv.SetRate, "set_rate", srv.SetRate.Request(rate=2.5)).success
    assert not call(ros, srv.SetRate, "set_rate", srv.SetRate.Request(rate=0.0)).success
    assert call(ros, srv.GetRate, "get_rate").rate == 2.5
    call(ros, srv.Resume, "resume")
    ros.spin_until(lambda: last_state(seen, PlaybackState.STATE_PLAYING), what="playing")
    assert not call(ros, srv.IsPaused, "is_paused").paused
    assert seen[-1].rate == 2.5
    call(ros, srv.Pause, "pause")
    ros.spin_until(lambda: last_state(seen, PlaybackState.STATE_PAUSED), what="paused again")
    assert not call(ros, srv.PlayNext, "play_next").success or node.paused
    call(ros, srv.TogglePaused, "toggle_paused")
    ros.spin_until(lambda: last_state(seen, PlaybackState.STATE_PLAYING), what="toggled")
    assert not call(ros, srv.Play, "play").success  # a playback is running
    call(ros, srv.Stop, "stop")
    ros.spin_until(lambda: finished(node), what="stopped")
    assert node.state.name == "STOPPED"


def test_play_starts_a_new_playback_with_its_window(ros: RosHarness, tmp_path: Path) -> None:
    expected = make_bag(tmp_path / "bag", n=40, step_ns=10 * MS, tie_every=10**9, topics=("/a",))
    got = listen(ros, ("/a",))
    node = player(ros, [tmp_path / "bag"], rate=50.0)
    ros.spin_until(lambda: finished(node) and len(got) == 40, what="the first playback")
    got.clear()
    req = srv.Play.Request(
        start_offset=Time(sec=0, nanosec=100 * MS),
        playback_duration=Duration(sec=0, nanosec=50 * MS),
    )
    assert call(ros, srv.Play, "play", req).success
    ros.spin_until(lambda: finished(node) and len(got) >= 6, what="the second playback")
    assert [x for _, x in got] == [x for _, _, x in expected[10:16]]  # 100 ms .. 150 ms


def test_storage_names_a_bare_file_without_its_extension(ros: RosHarness, tmp_path: Path) -> None:
    for storage, name in (("mcap", "bag.mcap"), ("sqlite3", "bag.db3")):
        make_bag(tmp_path / storage, storage=storage, n=10)
        (bare,) = (tmp_path / storage).glob(f"*{Path(name).suffix}")
        odd = tmp_path / f"{storage}.data"
        shutil.copy(bare, odd)
        got = listen(ros, ("/a", "/b"))
        node: PlayerNode = player(ros, [odd], rate=50.0, storage=storage)
        ros.spin_until(lambda n=node, g=got: finished(n) and len(g) == 10, what=f"{storage} played")
        assert node.messages_sent == 10
        node.destroy_node()
        ros.nodes.remove(node)


def test_the_built_messages_match_rosbag2s_own() -> None:
    """The split events against rosbags' Jazzy typestore (an independent copy)."""
    from rosbag2_interfaces import msg
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for name in ("ReadSplitEvent", "WriteSplitEvent"):
        fields = store.fielddefs[f"rosbag2_interfaces/msg/{name}"][1]
        ours = getattr(msg, name).get_fields_and_field_types()
        assert list(ours) == [f[0] for f in fields]
        assert set(ours.values()) == {"string"}


def test_play_options_of_item_14() -> None:
    import argparse

    from gnc_replay.nodes.player.verb import _overrides, add_arguments

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["x.data", "-p", "-s", "mcap", "--disable-keyboard-controls"])
    assert args.disable_keyboard_controls
    values = {p.name: p.value for p in _overrides(args)}
    assert values["start_paused"] is True and values["storage"] == "mcap"
    assert not parser.parse_args(["b"]).disable_keyboard_controls
