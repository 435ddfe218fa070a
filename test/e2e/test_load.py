"""Load: a slow subscriber under ``--max``, and best-effort losses, counted.

In process, on the small clean bag of the hostile-input corpus (448 IRU packets, 447 SRU
fixes). The slow subscriber is :class:`gnc_replay.testing.SlowSubscriber`: every callback
takes 2 ms, then acks through the ``--max`` protocol.

* Reliable (the default): nothing is lost and the player is never more than its window
  ahead of the subscriber, so the replay goes at the subscriber's pace.
* Best effort (a QoS override) into a depth-1 subscriber: messages are lost for real; the
  player does not wait for acks that can never come, and the loss it reports per topic and
  node equals sent − received, the gap the packets' sequence numbers show.
* ``gnc-replay run`` with a best-effort override: the graph's reliable subscriptions
  cannot match, the run says so per topic and node in the manifest and exits 3; under
  ``-r`` (no acks) the cut-off subscriptions are still a problem of the run.
"""

from __future__ import annotations

import gc
import json
import re
from pathlib import Path

import pytest
from gnc_msgs.msg import IruPacket, SruFix
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from gnc_replay import cli
from gnc_replay.delivery import losses
from gnc_replay.graph import settings as graph
from gnc_replay.io.bag import Bag
from gnc_replay.nodes.player import PlayerNode
from gnc_replay.testing import RosHarness, SlowSubscriber

BAG = Path(__file__).resolve().parents[1] / "data" / "bad" / "clean"
TOPICS: dict[str, type] = {"/iru/rates": IruPacket, "/sru/attitude": SruFix}
DELAY_S = 0.002
WINDOW = graph.MAX_IN_FLIGHT

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]


def bag_seqs(topic: str) -> list[int]:
    """Sequence numbers of ``topic`` in the bag, in bag order."""
    bag = Bag.open(BAG)
    cls = TOPICS[topic]
    return [int(deserialize_message(m.data, cls).seq) for m in bag.messages([topic])]


def make_player(ros: RosHarness, **params: object) -> PlayerNode:
    values: dict[str, object] = {
        "progress": False,
        "clock_hz": 0.0,
        "max": True,
        "ackers": 1,
        "max_in_flight": WINDOW,
        "ack_wait_timeout": 20.0,
        "topics": list(TOPICS),
    }
    values.update(params)
    node = PlayerNode(
        bags=[str(BAG)],
        context=ros.context,
        parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
    )
    return ros.add(node)  # type: ignore[return-value]


def qos(depth: int, reliability: ReliabilityPolicy) -> QoSProfile:
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=reliability)


def test_slow_subscriber_under_max_loses_nothing_and_paces_the_player() -> None:
    leads: dict[str, int] = dict.fromkeys(TOPICS, 0)
    with RosHarness.open() as ros:
        holder: list[PlayerNode] = []

        def lead(topic: str) -> None:
            # At the start of a callback the subscriber has processed len(received)
            # messages of the topic; the player may be at most its window ahead of that.
            if holder:
                sent = holder[0].delivery()[topic][0]
                leads[topic] = max(leads[topic], sent - len(slow.received[topic]))

        slow = SlowSubscriber(
            TOPICS,
            DELAY_S,
            qos(WINDOW + 1, ReliabilityPolicy.RELIABLE),
            ack_every=graph.ACK_EVERY,
            on_message=lead,
            context=ros.context,
        )
        ros.add(slow)
        player = make_player(ros)
        holder.append(player)
        ros.spin_until(player.done.is_set, timeout=90, what="the replay")
        ros.spin_until(
            lambda: not losses(player.delivery()), timeout=10, what="every message acknowledged"
        )
        for topic in TOPICS:
            sent, acked = player.delivery()[topic]
            assert slow.received[topic] == bag_seqs(topic), f"{topic}: lost or reordered"
            assert sent == len(slow.received[topic]) == acked["/slow"]
            assert 0 < leads[topic] <= WINDOW, (topic, leads[topic])
        assert player.lossy == set()


def test_best_effort_losses_are_counted_per_topic_and_node(tmp_path: Path) -> None:
    overrides = tmp_path / "qos.yaml"
    overrides.write_text("/iru/rates:\n  reliability: best_effort\n  depth: 1\n")
    topic = "/iru/rates"
    with RosHarness.open() as ros:
        slow = SlowSubscriber(
            {topic: IruPacket},
            DELAY_S,
            qos(1, ReliabilityPolicy.BEST_EFFORT),
            ack_every=graph.ACK_EVERY,
            context=ros.context,
        )
        ros.add(slow)
        player = make_player(ros, topics=[topic], qos_overrides_path=str(overrides))
        assert player.lossy == {topic}
        ros.spin_until(player.done.is_set, timeout=60, what="the replay (never held by acks)")
        ros.spin_for(0.5)  # the last queued message, then the tail ack (every 0.25 s)
        received = slow.received[topic]
        ros.spin_until(
            lambda: player.delivery()[topic][1].get("/slow") == len(received),
            timeout=10,
            what="the tail acknowledgement",
        )
        sent = player.delivery()[topic][0]
        (loss,) = losses(player.delivery(), player.lossy)
    seqs = bag_seqs(topic)
    assert sent == len(seqs), "every message was sent: lost ones do not stall --max"
    assert loss.node == "/slow" and loss.topic == topic
    assert loss.lost == sent - len(received) > 0, "a depth-1 2-ms subscriber must lose some"
    assert len(set(seqs) - set(received)) == loss.lost, "the seq gaps are the loss"
    assert str(loss) == (
        f"{topic}: /slow processed {len(received)} of {sent} messages "
        f"({loss.lost} lost; published best effort)"
    )


def test_run_with_a_best_effort_override_reports_losses_and_exits_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    overrides = tmp_path / "qos.yaml"
    overrides.write_text("/aacs/mode:\n  reliability: best_effort\n")
    out = tmp_path / "out"
    code = cli.main(
        [
            "run",
            str(BAG),
            "-o",
            str(out),
            "--no-plots",
            "--qos-profile-overrides-path",
            str(overrides),
        ]
    )
    err = capsys.readouterr().err
    assert code == 3, err
    manifest = json.loads((out / "clean" / "manifest.json").read_text())
    assert manifest["config"]["qos_overrides"] == str(overrides)
    lost = [
        m
        for line in manifest["skipped"]
        if (
            m := re.fullmatch(
                r"/aacs/mode: (/\w+) processed 0 of (\d+) messages \((\d+) lost; .*", line
            )
        )
    ]
    nodes = {m.group(1) for m in lost}
    assert {"/ekf", "/delta_v"} <= nodes, manifest["skipped"]
    assert all(m.group(2) == m.group(3) == "6" for m in lost)
    assert all("incompatible QoS" in m.group(0) for m in lost)
    assert not any(line.startswith(("/iru/rates", "/sru/attitude")) for line in manifest["skipped"])
    assert "gnc-replay run: input damaged or partial" in err.strip().splitlines()[-1]


def test_run_at_a_rate_reports_subscriptions_that_cannot_receive(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Under -r the nodes ack too (no flow control, but the accounting): a subscription the
    override cut off shows as every message of that topic lost, with the reason."""
    overrides = tmp_path / "qos.yaml"
    overrides.write_text("/aacs/mode:\n  reliability: best_effort\n")
    out = tmp_path / "out"
    args = ["run", str(BAG), "-o", str(out), "--no-plots", "-r", "200"]
    code = cli.main([*args, "--qos-profile-overrides-path", str(overrides)])
    err = capsys.readouterr().err
    assert code == 3, err
    skipped = json.loads((out / "clean" / "manifest.json").read_text())["skipped"]
    cut = [s for s in skipped if s.startswith("/aacs/mode: ")]
    assert len(cut) >= 2, skipped  # the EKF and the ΔV node take /aacs/mode
    for line in cut:
        m = re.fullmatch(
            r"/aacs/mode: /\w+ processed 0 of 6 messages \(6 lost; (\d+) subscription\(s\) "
            r"with an incompatible QoS, published best effort\)",
            line,
        )
        assert m and int(m.group(1)) >= 2, line


def test_the_replay_is_collected_before_the_summary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A replay's nodes are cyclic garbage when it ends (their callbacks hold them), with
    everything they held; the summary must not stack its memory on top of theirs."""
    from rclpy.node import Node

    from gnc_replay import report

    alive: list[int] = []
    summarize = report.summarize

    def spy(*args: object, **kwargs: object) -> report.BagSummary:
        alive.append(sum(isinstance(o, Node) for o in gc.get_objects()))
        return summarize(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(report, "summarize", spy)
    assert cli.main(["run", str(BAG), "-o", str(tmp_path), "--no-plots"]) == 0
    assert alive == [0]
