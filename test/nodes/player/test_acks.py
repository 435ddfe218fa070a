"""The player's ack ledger (``--max`` windows) without ROS: acks as plain numbers."""

from __future__ import annotations

from gnc_replay.nodes.player.acks import AckLedger


def ledger(
    lossy: tuple[str, ...] = (), stall_timeout: float = 0.0
) -> tuple[AckLedger, list[str], list[str]]:
    problems: list[str] = []
    warnings: list[str] = []
    acks = AckLedger(
        {"/a": "/out/a", "/b": "/b"},
        set(lossy),
        max_in_flight=4,
        stall_timeout=stall_timeout,
        problem=lambda message, where: problems.append(f"{where}: {message}"),
        warn=warnings.append,
    )
    return acks, problems, warnings


def test_window_closes_at_max_in_flight_and_reopens_on_acks() -> None:
    acks, _p, _w = ledger()
    assert acks.is_open("/a")  # nobody acks it yet: no flow control
    assert acks.on_ack("/out/a", "/ekf", 1, 0)
    acks.sent["/a"] = 4
    assert not acks.is_open("/a")
    assert acks.on_ack("/out/a", "/ekf", 1, 1)
    assert acks.is_open("/a")
    assert acks.delivery() == {"/out/a": (4, {"/ekf": 1}), "/b": (0, {})}
    assert acks.ackers_known() == {"/ekf"}
    assert acks.ackers_of("/a") == 1 and acks.ackers_of("/b") == 0


def test_unknown_topic_and_stale_incarnation_do_not_count() -> None:
    acks, _p, _w = ledger()
    assert not acks.on_ack("/nowhere", "/ekf", 1, 3)
    assert acks.on_ack("/a", "", 5, 0)  # the bag name works too; a nameless node is "?"
    assert acks.ackers_known() == {"?"}
    assert not acks.on_ack("/out/a", "", 4, 9)  # an older incarnation's late ack


def test_a_late_joiner_starts_where_it_joined_and_a_restart_is_skipped() -> None:
    acks, _p, warnings = ledger()
    acks.sent["/a"] = 10
    acks.on_ack("/out/a", "/late", 1, 0)
    assert acks.delivery()["/out/a"] == (10, {"/late": 10})
    acks.sent["/a"] = 20
    acks.on_ack("/out/a", "/late", 1, 6)  # processed 16
    assert acks.on_ack("/out/a", "/late", 2, 0)  # restarted from nothing
    assert acks.rejoins == [{"node": "/late", "topic": "/out/a", "sent": 20, "processed": 10}]
    assert warnings and "came back on /out/a: 10 of 20" in warnings[0]
    assert acks.is_open("/a")  # what the restart lost is skipped, not waited for


def test_room_counts_what_the_window_still_takes() -> None:
    acks, _p, _w = ledger(lossy=("/b",))
    assert acks.room("/a") > 10**9 and acks.room("/b") > 10**9  # nobody acks / lossy
    acks.on_ack("/out/a", "/ekf", 1, 0)
    for sent, room in ((0, 4), (3, 1), (4, 0), (6, -2)):
        acks.sent["/a"] = sent
        assert acks.room("/a") == room and acks.is_open("/a") == (room > 0)


def test_lossy_topics_never_wait() -> None:
    acks, _p, _w = ledger(lossy=("/a",))
    acks.on_ack("/out/a", "/ekf", 1, 0)
    acks.sent["/a"] = 100
    assert acks.is_open("/a")


def test_a_stuck_acker_is_left_out_after_the_stall_timeout() -> None:
    acks, problems, _w = ledger(stall_timeout=2.0)
    acks.on_ack("/out/a", "/ok", 1, 0)
    acks.on_ack("/out/a", "/stuck", 1, 0)
    acks.sent["/a"] = 4
    acks.on_ack("/out/a", "/ok", 1, 4)
    assert not acks.is_open("/a")
    acks.check_stall("/a", 10.0)  # starts watching
    acks.check_stall("/a", 11.0)
    assert not acks.stalled
    acks.check_stall("/a", 12.5)
    assert acks.stalled == {("/a", "/stuck"): 0}
    assert problems == [
        "flow control: /stuck acknowledged nothing of /out/a for 2 s (at 0 of 4): left out "
        "of flow control; what it misses is reported"
    ]
    assert acks.is_open("/a")


def test_no_stall_watch_without_a_timeout() -> None:
    acks, problems, _w = ledger(stall_timeout=0.0)
    acks.on_ack("/out/a", "/stuck", 1, 0)
    acks.sent["/a"] = 4
    for now in (0.0, 100.0, 1e6):
        acks.check_stall("/a", now)
    assert not acks.stalled and not problems and not acks.is_open("/a")


def test_a_node_acking_no_played_topic_is_heard_not_known() -> None:
    """Issue 22 item 4: a node none of whose topics is in the bag says hello on topics the
    player does not play; it is up (the player need not wait for it) but acks nothing."""
    acks, _p, _w = ledger()
    assert not acks.on_ack("/thrusters/pulses", "/delta_v", 1, 0)
    assert acks.on_ack("/out/a", "/ekf", 1, 0)
    assert acks.ackers_heard() == {"/delta_v", "/ekf"}
    assert acks.ackers_known() == {"/ekf"}
