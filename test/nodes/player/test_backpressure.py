"""``--max`` into subscribers that send no acks: DDS back-pressure, and the warning about
keep-last queues that can still lose messages inside their own process (issue 20, item 11).

The subscriber is an ordinary rclpy node in a process of its own (as ``ros2 topic echo``
or a user's node would be), on the harness's private domain.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_player import player

from gnc_replay.io.bags import open_writer
from gnc_replay.testing import CliRun, RosHarness

N = 4000
SUBSCRIBER = """
import sys, time, rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from gnc_msgs.msg import IruPacket

domain, depth, delay = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
rclpy.init(domain_id=domain)
node = Node("plain_sub")
history = HistoryPolicy.KEEP_LAST if depth else HistoryPolicy.KEEP_ALL
qos = QoSProfile(depth=depth or 1, history=history, reliability=ReliabilityPolicy.RELIABLE)
seqs = []

def on_msg(msg):
    seqs.append(int(msg.seq))
    time.sleep(delay)  # the subscriber's own work (a slow consumer), not a wait

node.create_subscription(IruPacket, "/iru/rates", on_msg, qos)
print("ready", flush=True)
last = time.monotonic()
while time.monotonic() - last < 3.0 or not seqs:
    before = len(seqs)
    rclpy.spin_once(node, timeout_sec=0.1)
    if len(seqs) != before:
        last = time.monotonic()
print(len(seqs), len(set(seqs)), flush=True)
"""


def iru_bag(path: Path, n: int = N) -> None:
    """``n`` IRU packets of 8 samples (about 600 bytes each), 1 s apart."""
    t0 = 1_700_000_000_000_000_000
    with open_writer(path, "sqlite3") as bag:
        bag.add_topic("/iru/rates", "gnc_msgs/msg/IruPacket")
        pkt = bag.store.types["gnc_msgs/msg/IruPacket"]
        header = bag.store.types["std_msgs/msg/Header"]
        stamp = bag.store.types["builtin_interfaces/msg/Time"]
        for k in range(n):
            t = t0 + k * 1_000_000_000
            msg = pkt(
                header=header(stamp=stamp(sec=t // 10**9, nanosec=0), frame_id="body"),
                seq=k,
                unit_id=1,
                sample_interval=0.125,
                stamp_ns=np.full(8, t, dtype=np.int64),
                rate=np.zeros(24),
                delta_angle=np.zeros(24),
            )
            bag.write("/iru/rates", t, msg)


def play_into_subscriber(
    tmp_path: Path, depth: int, delay_s: float
) -> tuple[tuple[int, int], list[str]]:
    """Play the bag under ``--max`` (no ackers) into the subscriber process; its
    (received, distinct) counts and the player's problems."""
    bag = tmp_path / "iru"
    iru_bag(bag)
    script = tmp_path / "plain_sub.py"
    script.write_text(SUBSCRIBER)
    with RosHarness.open() as ros:
        sub = subprocess.Popen(
            [sys.executable, str(script), str(ros.domain_id), str(depth), str(delay_s)],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert sub.stdout is not None and sub.stdout.readline().strip() == "ready"
            node = player(ros, [bag], max=True, ackers=0)
            ros.spin_until(node.done.is_set, timeout=120, what="replay finished")
            out, _ = sub.communicate(timeout=120)
        finally:
            if sub.poll() is None:
                sub.kill()
        got, distinct = (int(v) for v in out.split())
        return (got, distinct), [str(p) for p in node.problems]


def test_max_keep_all_plain_subscriber_receives_everything(tmp_path: Path) -> None:
    """Old code: 3,573 of 4,000 (keep-last publishers overwrote what the subscriber's
    DDS reader had not acknowledged yet)."""
    (got, distinct), problems = play_into_subscriber(tmp_path, depth=0, delay_s=0.0003)
    assert (got, distinct) == (N, N)
    assert problems == []


def test_max_deep_keep_last_plain_subscriber_receives_everything(tmp_path: Path) -> None:
    (got, distinct), problems = play_into_subscriber(tmp_path, depth=N, delay_s=0.0003)
    assert (got, distinct) == (N, N)
    assert problems == []


def test_max_shallow_slow_subscriber_is_named_once(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """A keep-last depth-5 subscriber that falls behind loses messages in its own queue
    (DDS acknowledged them on arrival): the player cannot prevent it, so it says so."""
    (got, _), _ = play_into_subscriber(tmp_path, depth=5, delay_s=0.002)
    assert got < N
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if "loses them in its own queue" in line]
    assert len(lines) == 1, err
    assert "/iru/rates" in lines[0] and "plain_sub" in lines[0]


def test_run_at_a_rate_faster_than_the_graph_falls_behind_and_loses_nothing(
    tmp_path: Path,
) -> None:
    """Issue 20 item 12. Old code: ``run -r 3000`` lost 1,803 of 2,483 /aacs/attitude
    messages at the reacquisition node and exited 3 blaming the input."""
    bag = Path(__file__).resolve().parents[3] / "bags" / "me_maneuver_otm480"
    if not bag.is_dir():
        pytest.skip(f"shipped bag {bag} absent")
    run = CliRun([str(bag), "-r", "3000", "-o", str(tmp_path), "--no-plots"])
    try:
        code = run.finish(timeout=240)
    finally:
        run.kill()
    log = run.log()
    assert code == 0, log[-3000:]
    assert "lost" not in log
    behind = [line for line in log.splitlines() if "falling behind" in line]
    assert len(behind) == 1, log[-3000:]
    assert "rate x3000" in behind[0] and "achieved x" in behind[0]
