"""Benchmark: microseconds per IRU sample of the ground EKF.

Three figures from the same run, interleaved (medians of repeats):

* core: :class:`gnc_replay.core.mekf.Mekf` fed 8-sample IRU packets and 1 Hz SRU fixes
  the way the node feeds it (estimates at 1 Hz);
* node: the same stream published from a probe node to the ``ekf`` node in-process
  (EventsExecutor), one packet and one fix per step, waiting until each is processed;
* bare: one filterpy ``KalmanFilter`` 6-state predict + update per IRU sample — the
  reference cost of a textbook Kalman filter in Python. Goal: core within 2 × of bare.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np
from filterpy.kalman import KalmanFilter

from gnc_replay.core import frames
from gnc_replay.core import telemetry as tm
from gnc_replay.core.mekf import Mekf, MekfConfig
from timing import interleaved, report_ratio, wall

DT = 0.125
SECONDS = 600
T0 = 1_493_000_000 * tm.NS_PER_S
SIGMA = np.array([7.2e-5, 1.8e-5, 1.8e-5])


def make_stream() -> tuple[list[tm.IruSamples], list[tm.SruFix]]:
    """A Z roll at 3.9 mrad/s with a wobble, 8 Hz IRU in packets of 8, SRU at 1 Hz."""
    rng = np.random.default_rng(0)
    n = SECONDS * 8
    t = np.arange(1, n + 1) * DT
    w = np.column_stack((2e-4 * np.sin(t / 60), 1e-4 * np.cos(t / 90), np.full(n, 3.9e-3)))
    q = frames.integrate(frames.normalize([0.1, -0.2, 0.3, 0.9]), w * DT)[1:]
    phi = w * DT * np.array([1.0, 1.0, 1.000215]) + 1e-7 * DT
    phi += 2.4e-7 * np.sqrt(DT) * rng.standard_normal((n, 3))
    stamps = T0 + np.arange(1, n + 1, dtype=np.int64) * 125_000_000
    packets, fixes = [], []
    for k in range(SECONDS):
        sl = slice(8 * k, 8 * k + 8)
        packets.append(tm.IruSamples(stamps[sl], phi[sl] / DT, phi[sl], DT, seq=k))
        v = SIGMA * rng.standard_normal(3)
        qf = frames.normalize(frames.multiply(frames.from_rotvec(v), q[8 * k + 7]))
        fixes.append(tm.SruFix(int(stamps[8 * k + 7]), tm.SidState.TRACKING, True, qf, SIGMA))
    return packets, fixes


def core_case(packets: list[tm.IruSamples], fixes: list[tm.SruFix]) -> float:
    f = Mekf(MekfConfig())

    def run() -> None:
        for p, fx in zip(packets, fixes, strict=True):
            f.add_iru(p)
            f.add_fix(fx)
        f.flush()

    return wall(run) / (8 * len(packets)) * 1e6


def bare_case(n: int) -> float:
    kf = KalmanFilter(dim_x=6, dim_z=3)
    kf.F = np.eye(6)
    kf.F[0:3, 3:6] = np.eye(3) * DT
    kf.Q = np.eye(6) * 1e-14
    kf.H = np.eye(3, 6)
    kf.R = np.diag(SIGMA**2)
    kf.P = np.eye(6) * 1e-8
    z = np.array([1e-5, -2e-5, 3e-5])

    def run() -> None:
        for _ in range(n):
            kf.predict()
            kf.update(z)

    return wall(run) / n * 1e6


def node_case(packets: list[tm.IruSamples], fixes: list[tm.SruFix]) -> float:
    from rclpy.experimental import EventsExecutor  # type: ignore[attr-defined]
    from rclpy.parameter import Parameter

    from gnc_replay.nodes import msgs as cv
    from gnc_replay.nodes.ekf import EkfNode
    from gnc_replay.testing import PROBE_QOS, RosHarness

    with RosHarness.open(lambda c: EventsExecutor(context=c)) as ros:
        node = EkfNode(
            context=ros.context, parameter_overrides=[Parameter("use_sim_time", value=False)]
        )
        ros.add(node)
        from gnc_msgs.msg import IruPacket, SruFix

        pub_i = ros.probe.create_publisher(IruPacket, "/iru/rates", PROBE_QOS)
        pub_s = ros.probe.create_publisher(SruFix, "/sru/attitude", PROBE_QOS)
        ros.wait_for_subscribers(pub_i)
        ros.wait_for_subscribers(pub_s)
        msgs = [(cv.iru_to_msg(p), cv.sru_to_msg(f)) for p, f in zip(packets, fixes, strict=True)]

        def run() -> None:
            for k, (mi, ms) in enumerate(msgs, start=1):
                pub_i.publish(mi)
                pub_s.publish(ms)
                ros.spin_until(lambda k=k: node._fixes >= k, what="processed")  # type: ignore[misc]

        return wall(run) / (8 * len(packets)) * 1e6


def main() -> None:
    packets, fixes = make_stream()
    n = 8 * len(packets)
    figures = interleaved(
        {
            "core": lambda: core_case(packets, fixes),
            "bare": lambda: bare_case(n),
        },
        repeats=5,
    )
    node = node_case(packets, fixes)
    print(f"IRU samples per run: {n} (8 per packet, 1 fix per packet)")
    print(f"core filter      : {figures['core']:8.2f} us/sample")
    print(f"node in-process  : {node:8.2f} us/sample (EventsExecutor, incl. DDS transport)")
    print(f"bare filterpy 6x : {figures['bare']:8.2f} us/sample (predict + update)")
    report_ratio("core / bare filterpy step", figures["core"], figures["bare"], "<= 2")


if __name__ == "__main__":
    main()
