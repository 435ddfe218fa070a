"""Throughput of ΔV: RCS pulses (Roth eq. 1) through the core and through the node.

Core: pulses/s through ``rcs_pulse_dv`` and through ``compute_events`` (segmentation,
eq. 1–3, uncertainty) on synthetic RCS limit cycling plus a main-engine burn, with an
8 Hz attitude history. Node: the same pulses as gnc_msgs/ThrusterPulses (one per control
interval) with /aacs/mode and /truth/attitude (1 Hz) published in-process to a real rclpy
``delta_v`` node on the test harness (``gnc_replay.testing.RosHarness``, one
single-threaded executor): wall time from the first publish until every event is on
``/dv/event`` (delivery, conversion, buffering, computation, publication). The probe
publishes in bursts of 500 and spins until the node has taken them (the node's QoS keeps
2000, so nothing is dropped). Figures only; no pass/fail.

    .venv/bin/python bench/bench_dv.py [--node-only] [--n N ...]
"""

from __future__ import annotations

import argparse
import functools
import time
from typing import Any

import numpy as np

from gnc_replay.core import dv, frames
from gnc_replay.core.telemetry import NS_PER_S, AacsModeState, ControlMode, Phase

T0 = 1.5e9
DT = 0.125


def synthetic(
    n_pulses: int, seed: int = 0
) -> tuple[list[AacsModeState], dv.PulseTable, dv.AccelTable, dv.AttitudeHistory]:
    rng = np.random.default_rng(seed)
    span = n_pulses * 0.5
    n_att = int(span / DT) + 2
    phi = rng.normal(0.0, 1e-5, (n_att - 1, 3))
    q = frames.integrate(frames.from_rotvec([0.1, 0.2, 0.3]), phi)
    att = dv.AttitudeHistory.from_arrays(T0 + DT * np.arange(n_att), q)
    slots = np.sort(rng.choice(int(span / DT) - 1, n_pulses, replace=False))
    pulses = dv.PulseTable.from_arrays(
        T0 + DT * slots, rng.integers(1, 9, n_pulses), rng.uniform(0.005, 0.1, n_pulses), DT
    )
    b0 = T0 + span / 2
    n_acc = 240
    accel = dv.AccelTable.from_arrays(
        b0 + DT * (1 + np.arange(n_acc)),
        DT,
        np.full(n_acc, 515),
        dv.load_propulsion_config().main_engine.thrust_direction_body,
        0.9945,
        0.0,
        True,
    )
    modes = []
    for k in range(0, int(span), 3600):
        modes.append(AacsModeState(round((T0 + k) * NS_PER_S), ControlMode.RCS, Phase.NONE, ""))
    modes += [
        AacsModeState(round((b0 - 60) * NS_PER_S), ControlMode.RCS, Phase.OFFSET_TURN, "OTM-1"),
        AacsModeState(round(b0 * NS_PER_S), ControlMode.MAIN_ENGINE, Phase.BURN, "OTM-1"),
        AacsModeState(round((b0 + 30) * NS_PER_S), ControlMode.RCS, Phase.POST_BURN, "OTM-1"),
        AacsModeState(round((b0 + 90) * NS_PER_S), ControlMode.RCS, Phase.NONE, ""),
    ]
    modes.sort(key=lambda m: m.stamp_ns)
    return modes, pulses, accel, att


def best_of(fn: object, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()  # type: ignore[operator]
        times.append(time.perf_counter() - t)
    return min(times)


def bench_node(n: int) -> tuple[float, int, int]:
    """(wall s, events, messages) of ``n`` pulses through the ``delta_v`` node."""
    from geometry_msgs.msg import QuaternionStamped
    from gnc_msgs.msg import AacsMode, AccelCounts, DeltaVEvent, ThrusterPulses
    from rclpy.parameter import Parameter

    from gnc_replay.core import telemetry as tm
    from gnc_replay.nodes import conversions as cv
    from gnc_replay.nodes.delta_v import EVENT_QOS, DeltaVNode
    from gnc_replay.testing import PROBE_QOS, RosHarness

    modes, pulses, accel, att = synthetic(n)
    pulse_msgs = [
        cv.pulses_to_msg(
            tm.ThrusterPulses(
                round(t * NS_PER_S), DT, [int(pulses.thruster_id[j])], [pulses.on_time[j]], seq=j
            )
        )
        for j, t in enumerate(pulses.t)
    ]
    accel_msgs = [
        cv.accel_to_msg(
            tm.AccelCounts(
                round(accel.t_end[j] * NS_PER_S),
                float(accel.interval[j]),
                int(accel.dn[j]),
                np.zeros(2),
                accel.thrust_direction[j],
                float(accel.z_pre_aim[j]),
                float(accel.delta_z[j]),
                bool(accel.engine_on[j]),
                seq=j,
            )
        )
        for j in range(len(accel))
    ]
    att_msgs = []
    for j in range(0, len(att), 8):
        m = QuaternionStamped()
        m.header.stamp = cv.ns_to_time(round(att.t[j] * NS_PER_S))
        m.quaternion = cv.array_to_quaternion(att.q[j])
        att_msgs.append(m)
    mode_msgs = [cv.mode_to_msg(m) for m in modes]
    # one time-ordered stream, as the player sends it
    stream: list[tuple[int, int, Any]] = []
    for kind, msgs in enumerate((mode_msgs, att_msgs, pulse_msgs, accel_msgs)):
        for m in msgs:
            stamp = m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec
            stream.append((stamp, kind, m))
    stream.sort(key=lambda e: (e[0], e[1]))
    with RosHarness.open() as ros:
        node = DeltaVNode(
            context=ros.context,
            parameter_overrides=[
                Parameter("use_sim_time", value=False),
                Parameter("attitude_topic", value="/truth/attitude"),
                Parameter("diagnostics_period_s", value=60.0),
                Parameter("history_s", value=1e8),  # keep every buffer: taken() counts them
            ],
        )
        ros.add(node)
        events = ros.subscribe("/dv/event", DeltaVEvent, EVENT_QOS)
        pubs = [
            ros.probe.create_publisher(t, name, PROBE_QOS)
            for t, name in (
                (AacsMode, "/aacs/mode"),
                (QuaternionStamped, "/truth/attitude"),
                (ThrusterPulses, "/thrusters/pulses"),
                (AccelCounts, "/accel/counts"),
            )
        ]
        for pub in pubs:
            ros.wait_for_subscribers(pub)

        def taken() -> int:
            return len(node._pulses) + len(node._accel) + len(node._modes) + len(node._att_t)

        t0 = time.perf_counter()
        for k in range(0, len(stream), 500):
            for _, kind, m in stream[k : k + 500]:
                pubs[kind].publish(m)
            sent = min(k + 500, len(stream))
            ros.spin_until(lambda n=sent: taken() >= n, 60.0, "burst taken")
        node.flush()
        n_events = len(node.events)
        ros.spin_until(lambda: len(events) >= n_events, 60.0, "events")
        wall = time.perf_counter() - t0
    return wall, n_events, len(stream)


def main() -> None:
    ap = argparse.ArgumentParser(description="ΔV throughput")
    ap.add_argument("--node-only", action="store_true")
    ap.add_argument("--n", type=int, nargs="*", default=None)
    args = ap.parse_args()
    cfg = dv.load_propulsion_config()
    if not args.node_only:
        print("bench_dv: ΔV core throughput (best of 3)")
        for n in args.n or (10_000, 100_000, 1_000_000):
            modes, pulses, accel, att = synthetic(n)
            t1 = best_of(functools.partial(dv.rcs_pulse_dv, pulses, cfg, att))
            t2 = best_of(functools.partial(dv.compute_events, modes, pulses, accel, att, cfg))
            res = dv.compute_events(modes, pulses, accel, att, cfg)
            print(
                f"  {n:>9} pulses: eq. 1 {n / t1:>12,.0f} pulses/s ({t1 * 1e3:7.1f} ms); "
                f"compute_events {n / t2:>12,.0f} pulses/s ({t2 * 1e3:7.1f} ms, "
                f"{len(res.events)} events)"
            )
    print("bench_dv: through the delta_v node (rclpy, in-process harness, one run)")
    for n in args.n or (10_000, 50_000):
        wall, n_events, n_msgs = bench_node(n)
        print(
            f"  {n:>9} pulses ({n_msgs} messages): {n / wall:>10,.0f} pulses/s, "
            f"{n_msgs / wall:>8,.0f} msg/s ({wall:6.2f} s, {n_events} events)"
        )


if __name__ == "__main__":
    main()
