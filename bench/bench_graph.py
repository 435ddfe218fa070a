"""Whole-graph replay (player → EKF → reacquisition → ΔV) beside the player alone.

For each Grand Finale suite bag (``bags/rev27*``, ``bags/rev28*``),
in the same run, interleaved, medians of ``--repeats`` rounds:

* ``player``: the player alone under ``--max`` with the graph's own settings (truth
  excluded, /clock at 40 Hz, at most ``graph.settings.MAX_IN_FLIGHT`` in flight) feeding one
  subscriber that takes every played topic and acks every ``graph.settings.ACK_EVERY`` messages;
* ``in-process``: ``gnc-replay run`` 's composed graph, all nodes on one executor;
* ``processes``: ``gnc-replay run --processes``, one process per node (fewer repeats:
  process start-up makes it the slowest case).

Each case is a fresh private ROS world on loopback. Every wall time runs from the first
message played until every acker has acknowledged the last one (``ReplayResult.wall_s``):
neither the wait for the ackers before it (DDS discovery and, with ``--processes``, the
node processes starting: printed as ``wait s``) nor the fixed drain after it is in it.
Prints × real time (bag span / wall)
and messages/s (played messages / wall) per bag and case, then the ratios against the
goals: the whole graph keeps ≥ 30 % of the player-alone rate, and a 5-hour suspend
(rev273_group_b) replays in under 30 s (≥ 600 × real time). Products go to a temporary
directory and are not summarized (``report.summarize`` and plots are not timed).

``--quick``: only rev273_group_b, 3 repeats in-process, 1 multi-process (about 2 minutes
on 2 cores once the graph meets its goal).

``--calibration``: the cost of the mission-level IRU knowledge node (issue 23: the
``iru_calibration`` node adds < 5 % to the graph's replay time). Per bag (default
rev273_group_b, the 5-h suspend, and gyro_calibration_rev282, whose calibration segment
and suspend both feed the node), interleaved rounds of the in-process graph without and
with ``--iru-store`` (a fresh store each round, so every round merges the same items);
prints the median wall times and their ratio, and the ratio of the medians of the
per-round ratios.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import interleaved

REPO = Path(__file__).resolve().parents[1]
SUITE = ("rev27*", "rev28*")
SUSPEND_BAG = "rev273_group_b"
CALIBRATION_BAGS = (SUSPEND_BAG, "gyro_calibration_rev282")
GOAL_CALIBRATION = 0.05
GOAL_FRACTION = 0.30
GOAL_SUSPEND_S = 30.0
GOAL_SPEED = 600.0


class Figure:
    """One replay: messages played, wall time, bag span."""

    def __init__(self, sent: int, wall_s: float, span_s: float, wait_s: float = 0.0) -> None:
        self.sent, self.wall_s, self.span_s, self.wait_s = sent, wall_s, span_s, wait_s

    @property
    def speed(self) -> float:
        """× real time."""
        return self.span_s / self.wall_s

    @property
    def rate(self) -> float:
        """Messages per second."""
        return self.sent / self.wall_s


def suite_bags() -> list[Path]:
    root = REPO / "bags"
    found = sorted({p for pat in SUITE for p in root.glob(pat) if (p / "metadata.yaml").exists()})
    if not found:
        raise SystemExit(f"no Grand Finale bags ({', '.join(SUITE)}) in {root}; run 'make bags'")
    return found


def graph_args(extra: list[str]) -> argparse.Namespace:
    from gnc_replay.verbs import run as run_verb

    parser = argparse.ArgumentParser()
    run_verb.add_arguments(parser)
    return parser.parse_args([*extra, "--no-plots"])


def run_graph(
    bag: Path, processes: bool, domain_id: int, out: Path, iru_store: Path | None = None
) -> Figure:
    """The graph as ``gnc-replay run`` runs it (without the summary and plots); with
    ``iru_store``, ``--iru-store`` too (the ``iru_calibration`` node)."""
    from gnc_replay.graph.in_process import replay_in_process
    from gnc_replay.graph.outcome import ReplayUnit
    from gnc_replay.graph.processes import replay_processes

    extra = ["--processes"] if processes else []
    if iru_store is not None:
        extra += ["--iru-store", str(iru_store)]
    args = graph_args(extra)
    unit = ReplayUnit(bag.name, (bag,), out / bag.name)
    result = (replay_processes if processes else replay_in_process)(unit, args, domain_id)
    if result.problems or result.rejected:
        print(f"  warning: {bag.name}: {result.problems} {result.rejected}", file=sys.stderr)
    return Figure(result.sent, result.wall_s, result.bag_span_s, result.wait_s)


def played_topics(bag: Path) -> list[tuple[str, str]]:
    """(topic, msgtype) the graph's player publishes from ``bag`` (truth excluded)."""
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        conns = {(c.topic, c.msgtype) for c in reader.connections}
    return sorted((t, m) for t, m in conns if not t.startswith("/truth/"))


def _teardown(executor: Any, context: Any, nodes: list[Any]) -> None:
    """Remove and destroy the nodes (None: never made), then the executor and context."""
    import rclpy

    for node in nodes:
        if node is not None:
            executor.remove_node(node)
            node.destroy_node()
    executor.shutdown()
    if context.ok():
        rclpy.shutdown(context=context)


def run_player(bag: Path, domain_id: int) -> Figure:
    """The player alone with the graph's settings into one acking subscriber."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from gnc_replay.graph import outcome, registry, settings, spin
    from gnc_replay.nodes import flow
    from gnc_replay.nodes.player.topics import import_type

    args = graph_args([])
    topics = played_topics(bag)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    executor = spin.executor(args.executor, context)
    qos = QoSProfile(
        depth=settings.MAX_IN_FLIGHT + 1,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
    )
    sink = Node("sink", context=context)
    player = None
    try:
        ack = flow.Acknowledger(sink, [t for t, _ in topics], every=settings.ACK_EVERY)
        got = [0]

        def subscriber(topic: str) -> Callable[[Any], None]:
            def on_msg(_msg: Any) -> None:
                got[0] += 1
                ack.processed(topic)

            return on_msg

        for topic, msgtype in topics:
            cls = import_type(msgtype)
            sink.create_subscription(cls, topic, subscriber(topic), qos)
        executor.add_node(sink)
        player = registry.node_class("player")(
            context=context, parameter_overrides=settings.player_overrides([bag], args, 1)
        )
        executor.add_node(player)
        started = time.monotonic()
        while not player.done.is_set():
            spin.spin_until(executor, player, player.finished)  # as the graph spins
        problems = outcome.accounting(player, executor)  # the tail acks, as the graph waits
        wall_s, wait_s = outcome.replay_times(player, started)  # as ReplayResult's
        spin.spin_for(executor, 0.5)  # and its drain
        if problems:
            print(f"  warning: {problems}", file=sys.stderr)
        sent = int(player.messages_sent)
        span_s = sum(s.duration_ns for s in player.segments) / 1e9
        # /clock and other player-made topics are not acked; every bag message must arrive.
        if got[0] < sent - 0:
            print(f"  warning: sink got {got[0]} of {sent} messages", file=sys.stderr)
        return Figure(sent, wall_s, span_s, wait_s)
    finally:
        _teardown(executor, context, [player, sink])


#: The graph's subscriptions per node (player topics acked), as the real nodes make them.
SKELETON = {
    "ekf": ("/iru/rates", "/sru/attitude", "/aacs/mode"),
    "reacquisition": ("/iru/rates", "/sru/attitude", "/aacs/attitude"),
    "delta_v": ("/thrusters/pulses", "/accel/counts", "/aacs/mode"),
}


def run_skeleton(bag: Path, domain_id: int) -> Figure:
    """The graph's message flow with no work in it: the same nodes' subscriptions and acks,
    and an "EKF" that publishes one prebuilt estimate per IRU packet, and a prebuilt chunk
    of ``history_chunk`` of them every as many packets, to the "reacquisition" and "ΔV"
    nodes.

    What rclpy and DDS alone cost in this topology: the most the graph could keep of
    the player-alone rate with callbacks that cost nothing.
    """
    import rclpy
    from gnc_msgs.msg import AttitudeEstimate, AttitudeHistory
    from rclpy.context import Context
    from rclpy.node import Node

    from gnc_replay.graph import outcome, registry, settings, spin
    from gnc_replay.nodes import cdr, flow
    from gnc_replay.nodes.common import sensor_qos
    from gnc_replay.nodes.player.topics import import_type
    from gnc_replay.params import node_defaults

    args = graph_args([])
    types = dict(played_topics(bag))
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    executor = spin.executor(args.executor, context)
    qos = sensor_qos(100)
    nodes: list[Any] = []
    player = None
    try:
        estimate = AttitudeEstimate(n_states=6, covariance=[0.0] * 36)
        size = int(node_defaults("ekf")["history_chunk"])
        import numpy as np

        q, block = np.array([0.0, 0.0, 0.0, 1.0]), np.zeros((6, 6))
        chunk = cdr.history_to_cdr(1, list(range(size)), [q] * size, [0] * size, [block] * size)
        packets = [0]

        def ekf_iru(pub: Any, history: Any) -> None:
            pub.publish(estimate)
            packets[0] += 1
            if packets[0] % size == 0:
                history.publish(chunk)

        for name, topics in SKELETON.items():
            node = Node(f"skeleton_{name}", context=context)
            nodes.append(node)
            present = [t for t in topics if t in types]
            ack = flow.acknowledger(node, present, settings.ACK_EVERY)
            pub = node.create_publisher(AttitudeEstimate, "/attitude/estimate", 100)
            history = node.create_publisher(AttitudeHistory, cdr.HISTORY_TOPIC, 100)
            for topic in present:
                cls = import_type(types[topic])
                if name == "ekf" and topic == "/iru/rates":
                    cb = flow.acking(ack, topic, lambda _m, p=pub, h=history: ekf_iru(p, h))
                else:
                    cb = flow.acking(ack, topic, lambda _m: None)
                node.create_subscription(cls, topic, cb, qos)
            if name in ("reacquisition", "delta_v"):
                node.create_subscription(
                    AttitudeHistory, cdr.HISTORY_TOPIC, lambda _m: None, qos, raw=True
                )
            executor.add_node(node)
        player = registry.node_class("player")(
            context=context, parameter_overrides=settings.player_overrides([bag], args, len(nodes))
        )
        executor.add_node(player)
        started = time.monotonic()
        while not player.done.is_set():
            spin.spin_until(executor, player, player.finished)  # as the graph spins
        problems = outcome.accounting(player, executor)
        wall_s, wait_s = outcome.replay_times(player, started)  # as ReplayResult's
        spin.spin_for(executor, 0.5)
        if problems:
            print(f"  warning: {problems}", file=sys.stderr)
        span_s = sum(s.duration_ns for s in player.segments) / 1e9
        return Figure(int(player.messages_sent), wall_s, span_s, wait_s)
    finally:
        _teardown(executor, context, [player, *nodes])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"only {SUSPEND_BAG}, fewer repeats")
    parser.add_argument("--repeats", type=int, default=None, help="in-process rounds (3)")
    parser.add_argument(
        "--process-repeats", type=int, default=None, help="multi-process rounds (1 quick, 3)"
    )
    parser.add_argument("--no-processes", action="store_true", help="skip the multi-process case")
    parser.add_argument("--bag", action="append", type=Path, help="bags instead of the suite")
    parser.add_argument(
        "--calibration",
        action="store_true",
        help="the iru_calibration node's cost: the graph without and with --iru-store",
    )
    opts = parser.parse_args(argv)

    from gnc_replay import rosenv

    env = rosenv.configure()
    if opts.calibration:
        bags = (
            [Path(b) for b in opts.bag]
            if opts.bag
            else [REPO / "bags" / b for b in CALIBRATION_BAGS]
        )
        return calibration_cost(bags, opts.repeats or 5, env.domain_id)
    bags = [Path(b) for b in opts.bag] if opts.bag else suite_bags()
    if opts.quick and not opts.bag:
        bags = [b for b in bags if b.name == SUSPEND_BAG] or bags[:1]
    repeats = opts.repeats or 3
    p_repeats = 0 if opts.no_processes else (opts.process_repeats or (1 if opts.quick else 3))
    print(
        f"bags: {', '.join(b.name for b in bags)}; medians of {repeats} interleaved rounds "
        f"({p_repeats} multi-process); executor events; --max, ack every 8, 32 in flight"
    )
    results: dict[str, dict[str, Figure]] = {}
    t_all = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
        out = Path(tmp)
        for bag in bags:
            results[bag.name] = bench_bag(bag, repeats, p_repeats, env.domain_id, out)
            show(bag.name, results[bag.name])
    print(f"\nbenchmark wall time {time.monotonic() - t_all:.0f} s")
    summary(results)
    return 0


def bench_bag(
    bag: Path, repeats: int, p_repeats: int, domain_id: int, out: Path
) -> dict[str, Figure]:
    """Median figures of each case on one bag (player and in-process interleaved)."""
    figs: dict[str, list[Figure]] = {
        "player": [],
        "skeleton": [],
        "in-process": [],
        "processes": [],
    }

    def case(name: str, fn: Callable[[], Figure]) -> Callable[[], float]:
        def run() -> float:
            f = fn()
            figs[name].append(f)
            print(f"  round: {bag.name} {name}: {f.wall_s:.1f} s", flush=True)
            return f.wall_s

        return run

    interleaved(
        {
            "player": case("player", lambda: run_player(bag, domain_id)),
            "skeleton": case("skeleton", lambda: run_skeleton(bag, domain_id)),
            "in-process": case("in-process", lambda: run_graph(bag, False, domain_id, out)),
        },
        repeats=repeats,
    )
    proc = case("processes", lambda: run_graph(bag, True, domain_id, out))
    for _ in range(p_repeats):
        proc()
    return {k: median_figure(v) for k, v in figs.items() if v}


def median_figure(figs: list[Figure]) -> Figure:
    """The figure of median wall time (messages and span are the same every round)."""
    wall = statistics.median(f.wall_s for f in figs)
    wait = statistics.median(f.wait_s for f in figs)
    return Figure(figs[0].sent, wall, figs[0].span_s, wait)


def show(name: str, figs: dict[str, Figure]) -> None:
    span = next(iter(figs.values())).span_s
    print(f"\n{name}: {span / 3600:.2f} h of data")
    print(
        f"  {'case':12s} {'messages':>9s} {'wall s':>8s} {'x real':>8s} {'msg/s':>8s} "
        f"{'wait s':>7s}"
    )
    for case, f in figs.items():
        print(
            f"  {case:12s} {f.sent:9d} {f.wall_s:8.1f} {f.speed:8.0f} {f.rate:8.0f} {f.wait_s:7.1f}"
        )


def summary(results: dict[str, dict[str, Figure]]) -> None:
    print("\nratios against the goals:")
    for name, figs in results.items():
        alone = figs["player"]
        for case in ("skeleton", "in-process", "processes"):
            if case in figs:
                r = figs[case].rate / alone.rate
                ok = "ok" if r >= GOAL_FRACTION else "MISSED"
                print(
                    f"  {name:16s} {case:10s}: {r:5.2f} of the player-alone rate "
                    f"(goal >= {GOAL_FRACTION:.2f}) {ok}"
                )
    for name, figs in results.items():
        if name != SUSPEND_BAG:
            continue
        for case in ("in-process", "processes"):
            if case in figs:
                f = figs[case]
                ok = "ok" if f.wall_s < GOAL_SUSPEND_S else "MISSED"
                print(
                    f"  5-h suspend {case:10s}: {f.wall_s:5.1f} s = {f.speed:4.0f} x real time "
                    f"(goal < {GOAL_SUSPEND_S:.0f} s, >= {GOAL_SPEED:.0f} x): "
                    f"{f.wall_s / GOAL_SUSPEND_S:.2f} of the limit {ok}"
                )


def calibration_cost(bags: list[Path], repeats: int, domain_id: int) -> int:
    """The ``--calibration`` arm (module doc): interleaved rounds without / with the node.

    Besides the wall time, the process's CPU time over each replay (every node runs in this
    process, so the difference is the node's own work; far less sensitive than the wall
    time to what else loads the machine).
    """
    print(
        f"bags: {', '.join(b.name for b in bags)}; {repeats} interleaved rounds of the "
        "in-process graph without and with --iru-store (a fresh store each round)"
    )
    t_all = time.monotonic()
    lines = []
    with tempfile.TemporaryDirectory(prefix="bench_graph_cal_") as tmp:
        out = Path(tmp)
        for bag in bags:
            walls: dict[str, list[float]] = {"without": [], "with": []}
            cpus: dict[str, list[float]] = {"without": [], "with": []}
            for k in range(repeats):
                for name in ("without", "with") if k % 2 == 0 else ("with", "without"):
                    store = out / f"{bag.name}-{k}.json" if name == "with" else None
                    cpu0 = time.process_time()
                    f = run_graph(bag, False, domain_id, out, store)
                    cpus[name].append(time.process_time() - cpu0)
                    walls[name].append(f.wall_s)
                    print(
                        f"  round {k + 1}: {bag.name} {name:7s} the node: {f.wall_s:.2f} s wall, "
                        f"{cpus[name][-1]:.2f} s CPU",
                        flush=True,
                    )
            lines.append(_cost_line(bag.name, walls, cpus))
    print(f"\nbenchmark wall time {time.monotonic() - t_all:.0f} s")
    print("\nthe iru_calibration node's cost (medians):")
    print("\n".join(lines))
    per_item = node_work_per_item()
    print(
        f"  the node's own work per item of evidence, alone (store merge under its lock, "
        f"knowledge, message): {per_item * 1e3:.2f} ms (median of 20)"
    )
    return 0


def node_work_per_item(repeats: int = 20) -> float:
    """Median wall time of what the node does per item (``IruCalibrationNode.take``
    without the publish call): merge into a fresh store, rebuild the knowledge, build the
    ``/iru/calibration`` message over the prior and one item. Load-robust beside the
    replay's wall time: it is the part of the difference that is the node's own."""
    import numpy as np

    from gnc_replay.core import iru
    from gnc_replay.io.iru_store import IruStore
    from gnc_replay.nodes import msgs as cv
    from gnc_replay.params import node_defaults

    cfg = iru.IruConfig.from_mapping(node_defaults("iru_calibration"))
    lam = np.eye(iru.N_STATES) * 1e10
    item = iru.Evidence(
        "suspend@1", cfg.prior_epoch_ns, lam, lam @ cfg.prior_mean, iru.KIND_SUSPEND
    )
    times = []
    with tempfile.TemporaryDirectory(prefix="bench_graph_item_") as tmp:
        for k in range(repeats):
            store = IruStore(Path(tmp) / f"{k}.json")
            store.merge([])
            t0 = time.perf_counter()
            knowledge = iru.IruKnowledge(cfg, store.merge([item]))
            cv.iru_calibration_to_msg(knowledge)
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _cost_line(name: str, walls: dict[str, list[float]], cpus: dict[str, list[float]]) -> str:
    """One bag's medians and ratios, with the verdict on the wall-time ratio."""

    def ratios(values: dict[str, list[float]]) -> tuple[float, float, float, float]:
        base, cal = (statistics.median(values[n]) for n in ("without", "with"))
        per_round = statistics.median(
            c / b for b, c in zip(values["without"], values["with"], strict=True)
        )
        return base, cal, cal / base - 1.0, per_round - 1.0

    wb, wc, wr, wp = ratios(walls)
    cb, cc, cr, cp = ratios(cpus)
    ok = "ok" if wr < GOAL_CALIBRATION else "MISSED"
    return (
        f"  {name:24s}: wall {wb:6.2f} s without, {wc:6.2f} s with: {wr * 100:+5.1f} % "
        f"(per-round median {wp * 100:+5.1f} %; goal < {GOAL_CALIBRATION * 100:.0f} %) {ok}; "
        f"CPU {cb:6.2f} s without, {cc:6.2f} s with: {cr * 100:+5.1f} % "
        f"(per-round median {cp * 100:+5.1f} %)"
    )


if __name__ == "__main__":
    sys.exit(main())
