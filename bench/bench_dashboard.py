"""Benchmark: what the ops dashboard costs a replay.

The composed graph (player → EKF → reacquisition → ΔV) is not committed yet, so this
measures the replay the graph will sit on: the real player in ``--max`` mode (lossless,
paced by acks) replaying a bag shaped like the simulator's output — per bag second one
8-sample IRU packet, 8 truth attitudes (every IRU sample, as ``sim/bagout.py`` writes
them), one SRU fix, one onboard attitude and one EKF-style estimate — into a bare acking
subscriber on the graph's input topics (the stand-in for the EKF), all on one
EventsExecutor in one process. Cases, interleaved, medians of repeats:

* ``bare``: player + acking subscriber;
* ``dashboard``: the same plus the dashboard node on the same executor (in-process);
* ``dashboard-process``: the same plus the dashboard in its own process
  (``gnc-replay node dashboard``) on the same private domain.

Printed: wall time per case, messages/s, the slowdown ratio against the goal (≤ 1.10)
and the dashboard's extra wall time per message it receives over ROS (µs; with the
default ``truth_source: auto`` it reads the truth from the bag file in a thread, which is
included in the extra time). A bare acking subscriber does
no work, so this is the harshest ratio the dashboard can get; against the real graph
(EKF ~35-80 µs per IRU sample) the same absolute cost is a smaller fraction.

Run: ``.venv/bin/python bench/bench_dashboard.py [--seconds 1800] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from geometry_msgs.msg import QuaternionStamped
from gnc_msgs.msg import AttitudeEstimate, IruPacket, OnboardAttitude, SruFix
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from gnc_replay.core import frames
from gnc_replay.io.bags import open_writer
from gnc_replay.nodes import conversions as conv
from gnc_replay.nodes.dashboard import DashboardNode
from gnc_replay.nodes.player import Acknowledger, PlayerNode
from gnc_replay.testing import RosHarness
from timing import interleaved, report_ratio

T0 = 1_500_000_000 * 1_000_000_000
NS = 1_000_000_000
GRAPH_INPUTS = ("/iru/rates", "/sru/attitude", "/aacs/attitude")
QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)


def write_bag(path: Path, seconds: int) -> int:
    """Write the benchmark bag; return its message count."""
    n = 0
    with open_writer(path, "sqlite3") as bag:
        bag.add_topic("/iru/rates", "gnc_msgs/msg/IruPacket")
        bag.add_topic("/truth/attitude", "geometry_msgs/msg/QuaternionStamped")
        bag.add_topic("/sru/attitude", "gnc_msgs/msg/SruFix")
        bag.add_topic("/aacs/attitude", "gnc_msgs/msg/OnboardAttitude")
        bag.add_topic("/attitude/estimate", "gnc_msgs/msg/AttitudeEstimate")
        for s in range(seconds):
            t_s = T0 + s * NS
            stamps = [t_s + k * NS // 8 for k in range(1, 9)]
            iru = IruPacket(seq=s, sample_interval=0.125, stamp_ns=stamps)
            iru.rate = np.zeros(24)
            iru.delta_angle = np.zeros(24)
            iru.header.stamp = conv.ns_to_time(stamps[-1])
            bag.write_raw("/iru/rates", stamps[-1], serialize_message(iru))
            for t in stamps:
                q = frames.frame_rotation([0.0, 0.0, 1.0], 1e-4 * (t - T0) / NS)
                truth = QuaternionStamped(quaternion=conv.array_to_quaternion(q))
                truth.header.stamp = conv.ns_to_time(t)
                truth.header.frame_id = "body"
                bag.write_raw("/truth/attitude", t, serialize_message(truth))
            sru = SruFix(seq=s, valid=True, sigma=np.array([7e-5, 2e-5, 2e-5]))
            sru.header.stamp = conv.ns_to_time(t_s)
            bag.write_raw("/sru/attitude", t_s, serialize_message(sru))
            onboard = OnboardAttitude(seq=s)
            onboard.header.stamp = conv.ns_to_time(t_s)
            bag.write_raw("/aacs/attitude", t_s, serialize_message(onboard))
            est = AttitudeEstimate(seq=s, n_states=15)
            est.covariance = np.eye(15).ravel() * 1e-9
            est.header.stamp = conv.ns_to_time(t_s)
            bag.write_raw("/attitude/estimate", t_s, serialize_message(est))
            n += 12
    return n


class GraphStandIn(Node):
    """Subscribes to the graph's input topics and acknowledges them (no work)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("graph_stand_in", **kwargs)  # type: ignore[arg-type]
        self.ack = Acknowledger(self, list(GRAPH_INPUTS), every=16)
        self.count = 0
        for topic, cls in zip(GRAPH_INPUTS, (IruPacket, SruFix, OnboardAttitude), strict=True):
            self.create_subscription(cls, topic, self._callback(topic), QOS)

    def _callback(self, topic: str) -> object:
        def cb(_msg: object) -> None:
            self.count += 1
            self.ack.processed(topic)

        return cb


@contextlib.contextmanager
def dashboard_process(domain_id: int) -> Iterator[subprocess.Popen[bytes]]:
    env = dict(os.environ, GNC_REPLAY_DOMAIN_ID=str(domain_id), ROS_DOMAIN_ID=str(domain_id))
    exe = Path(sys.executable).with_name("gnc-replay")
    proc = subprocess.Popen(
        [str(exe), "node", "dashboard", "--ros-args", "-p", "port:=0"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        yield proc
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def replay(bag: Path, total: int, mode: str) -> float:
    """Wall time (s) of one lossless replay of ``bag``."""
    with RosHarness.open(lambda ctx: EventsExecutor(context=ctx)) as ros:
        graph = GraphStandIn(context=ros.context)
        ros.add(graph)
        extra: contextlib.AbstractContextManager[object] = contextlib.nullcontext()
        dash = None
        if mode == "dashboard":
            dash = DashboardNode(
                context=ros.context, parameter_overrides=[Parameter("port", value=0)]
            )
            ros.add(dash)
        elif mode == "dashboard-process":
            extra = dashboard_process(ros.domain_id)
        with extra:
            if mode == "dashboard-process":
                ros.spin_until(
                    lambda: ros.probe.count_subscribers("/attitude/estimate") >= 1,
                    30.0,
                    "dashboard process subscribed",
                )
            player = PlayerNode(
                bags=[str(bag)],
                context=ros.context,
                parameter_overrides=[
                    Parameter("max", value=True),
                    Parameter("progress", value=False),
                    Parameter("max_in_flight", value=64),
                ],
            )
            start = time.perf_counter()
            ros.add(player)
            expected = total // 12 * len(GRAPH_INPUTS)
            ros.spin_until(
                lambda: player.done.is_set() and graph.count >= expected, 600.0, "replay done"
            )
            elapsed = time.perf_counter() - start
            if dash is not None:
                ros.spin_until(
                    lambda: dash.model._counts["/attitude/estimate"] >= total // 12,
                    30.0,
                    "dashboard caught up",
                )
        return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--seconds", type=int, default=1800, help="bag length, s")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "bench"
        total = write_bag(bag, args.seconds)
        cases = {
            mode: (lambda m=mode: replay(bag, total, m))
            for mode in ("bare", "dashboard", "dashboard-process")
        }
        med = interleaved(cases, repeats=args.repeats)
    seen = total // 12 * 2  # estimate + SRU per bag second; truth comes from the bag file
    print(f"bag: {args.seconds} s, {total} messages ({seen} to the dashboard over ROS)")
    for mode, t in med.items():
        print(
            f"  {mode:18s} {t:7.3f} s  {total / t:8.0f} msg/s  {args.seconds / t:7.0f} x real time"
        )
    for mode in ("dashboard", "dashboard-process"):
        extra_us = (med[mode] - med["bare"]) / seen * 1e6
        print(f"  {mode}: {extra_us:.1f} us per message the dashboard receives")
        report_ratio(f"{mode} / bare wall time", med[mode], med["bare"] * 1.10, "<= 1.00")


if __name__ == "__main__":
    main()
