"""Throughput of ΔV: RCS pulses (Roth eq. 1) through the core and through the node.

Core: pulses/s through ``rcs_pulse_dv`` and through ``compute_events`` (segmentation,
eq. 1–3, uncertainty) on synthetic RCS limit cycling plus a main-engine burn, with an
8 Hz attitude history; and through ``IncrementStream`` (the live ``/dv/increment``), the
whole span as one open window advanced once per second of bag time, as the node does per
1 Hz attitude message: if the stream re-did earlier work its µs per advance would grow with
the window's length. Node: the same pulses as gnc_msgs/ThrusterPulses (one per control
interval) with /aacs/mode and /truth/attitude (1 Hz) published in-process to a real rclpy
``delta_v`` node, with 3 events and with a named event every ``--bias-every`` s (buffer
re-scans per event would make that quadratic), on the test harness
(``gnc_replay.testing.RosHarness``, one single-threaded executor): wall and process CPU
time from the first publish until every event is on ``/dv/event`` (delivery, conversion,
buffering, live increments, computation, publication). The probe
publishes in bursts of 500 and spins until the node has taken them (the node's QoS keeps
2000, so nothing is dropped). Figures only; no pass/fail.

    .venv/bin/python bench/bench_dv.py [--node-only] [--n N ...] [--bias-every S]
"""

from __future__ import annotations

import argparse
import functools
import time
from typing import Any

import numpy as np

from gnc_replay.core import dv, frames
from gnc_replay.core.telemetry import NS_PER_S, AacsModeState, ControlMode, Phase
from gnc_replay.io.propulsion_config import load_propulsion_config

T0 = 1.5e9
DT = 0.125


def synthetic(
    n_pulses: int, seed: int = 0, bias_every_s: float = 0.0
) -> tuple[list[AacsModeState], dv.PulseTable, dv.AccelTable, dv.AttitudeHistory]:
    """Limit cycling (a pulse every 0.5 s on average), one ME burn in the middle, and with
    ``bias_every_s`` a 60 s named wheel-bias event that often (many events)."""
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
        load_propulsion_config().main_engine.thrust_direction_body,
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
    if bias_every_s > 0.0:
        for k, t in enumerate(np.arange(T0 + bias_every_s, T0 + span, bias_every_s)):
            if abs(t - b0) < 300.0:
                continue
            modes += [
                AacsModeState(round(t * NS_PER_S), ControlMode.RCS, Phase.WHEEL_BIAS, f"B-{k}"),
                AacsModeState(round((t + 60) * NS_PER_S), ControlMode.RWA, Phase.NONE, ""),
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


def bench_stream(n: int) -> tuple[float, int, int]:
    """(wall s, advances, increments) of ``n`` pulses through one ``IncrementStream``."""
    from gnc_replay.core import telemetry as tm

    _, pulses, _, att = synthetic(n)
    cfg = load_propulsion_config()
    recs = [
        tm.ThrusterPulses(
            round(t * NS_PER_S), DT, pulses.thruster_id[j : j + 1], pulses.on_time[j : j + 1], seq=j
        )
        for j, t in enumerate(pulses.t)
    ]
    buf = dv.AttitudeBuffer(5.0)
    att_ns = [round(t * NS_PER_S) for t in att.t[::8]]
    t0 = time.perf_counter()
    st = dv.IncrementStream(cfg, recs[0].stamp_ns, "")
    j = n_inc = 0
    for tn, q in zip(att_ns, att.q[::8], strict=True):
        buf.add(tn, q)
        while j < len(recs) and recs[j].stamp_ns <= tn:
            st.add_pulses(recs[j])
            j += 1
        n_inc += len(st.advance(tn - 2 * NS_PER_S, buf))
    return time.perf_counter() - t0, len(att_ns), n_inc


def bench_node(n: int, bias_every_s: float = 0.0) -> tuple[float, float, int, int]:
    """(wall s, process CPU s, events, messages) of ``n`` pulses through ``delta_v``."""
    from geometry_msgs.msg import QuaternionStamped
    from gnc_msgs.msg import AacsMode, AccelCounts, DeltaVEvent, ThrusterPulses
    from rclpy.parameter import Parameter

    from gnc_replay.core import telemetry as tm
    from gnc_replay.nodes import msgs as cv
    from gnc_replay.nodes.delta_v import EVENT_QOS, DeltaVNode
    from gnc_replay.testing import PROBE_QOS, RosHarness

    modes, pulses, accel, att = synthetic(n, bias_every_s=bias_every_s)
    pulse_msgs = [
        cv.pulses_to_msg(
            tm.ThrusterPulses(
                round(t * NS_PER_S),
                DT,
                pulses.thruster_id[j : j + 1],
                pulses.on_time[j : j + 1],
                seq=j,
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
            return node.pipeline.buffered()

        t0, c0 = time.perf_counter(), time.process_time()
        for k in range(0, len(stream), 500):
            for _, kind, m in stream[k : k + 500]:
                pubs[kind].publish(m)
            sent = min(k + 500, len(stream))
            ros.spin_until(lambda n=sent: taken() >= n, 60.0, "burst taken")
        node.flush()
        n_events = len(node.events)
        ros.spin_until(lambda: len(events) >= n_events, 60.0, "events")
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return wall, cpu, n_events, len(stream)


def main() -> None:
    ap = argparse.ArgumentParser(description="ΔV throughput")
    ap.add_argument("--node-only", action="store_true")
    ap.add_argument("--n", type=int, nargs="*", default=None)
    ap.add_argument("--bias-every", type=float, default=600.0, help="s between named events")
    args = ap.parse_args()
    cfg = load_propulsion_config()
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
        print("bench_dv: live increments (IncrementStream, one window, 1 Hz advances)")
        for n in args.n or (10_000, 100_000):
            wall, n_adv, n_inc = bench_stream(n)
            print(
                f"  {n:>9} pulses: {n / wall:>10,.0f} pulses/s, {wall / n_adv * 1e6:6.0f} µs "
                f"per advance ({n_adv} advances, {n_inc} intervals, {wall:6.2f} s)"
            )
    print(
        "bench_dv: through the delta_v node (rclpy, in-process harness, one run; wall and "
        "process CPU: the machine may be shared)"
    )
    for every in (0.0, args.bias_every):
        label = f"a wheel-bias event every {every:g} s" if every else "3 events"
        for n in args.n or (10_000, 50_000):
            wall, cpu, n_events, n_msgs = bench_node(n, every)
            print(
                f"  {n:>9} pulses, {label} ({n_msgs} messages): {n / wall:>8,.0f} pulses/s "
                f"wall, {n / cpu:>8,.0f} pulses/s CPU ({wall:6.2f} s, {cpu:6.2f} s CPU, "
                f"{n_events} events)"
            )


if __name__ == "__main__":
    main()
