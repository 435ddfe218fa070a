"""Player throughput under --max into one subscriber, beside its two limits.

Cases, each in a fresh private ROS world, interleaved, medians of ``REPEATS`` rounds:

* ``player``: :class:`PlayerNode` with ``max`` (flow control), IRU packets from a bag into
  one probe subscriber that acks every ``ACK_EVERY`` messages (:class:`Acknowledger`);
* ``bare``: the transport limit — an rclpy publisher → subscriber of the same type and
  the same serialized messages, with the player's own publisher QoS (what ``--max`` gives a
  reliable topic: keep-all) and the same subscriber QoS, on the same executor kind in the
  same process, no bag, lossless (publish a window of ``WINDOW`` pre-serialized messages,
  spin until all arrived, repeat);
* ``rosbags``: the storage limit — rosbags read + deserialize of the same bag.

Both cases spin the executor with the same loop (:func:`spin_until`). Both executors
(SingleThreadedExecutor, EventsExecutor) are measured (``--events-only``: the
EventsExecutor alone; ``--repeats N``). Prints msg/s and the ratio of the player to the
smaller of its two limits (goal ≥ 0.70), the read-ahead counters, the process CPU time
from the first to the last message received per case (what the machine's load moves much
less than wall time: on 2 cores the GIL serializes the Python threads, so CPU per message
is what the player costs beside the bare loop), and that CPU split per thread (the
executor's, the player's playback and read-ahead threads, the native DDS/rcl ones).
The goal line (EventsExecutor, the CLI's default) is the median of the ratios
within each round: the machine's load changes between rounds more than within one.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import report_ratio

GOAL = 0.70
N = 10_000
WINDOW = 64
ACK_EVERY = 16
REPEATS = 5
SAMPLES = 8  # IRU samples per packet
#: the QoS of the player's publisher (the bare case publishes with the same)
PLAYER_QOS: list[Any] = []


def write_bag(path: Path) -> None:
    """A bag of N IRU packets (8 samples each, 8 Hz)."""
    import numpy as np

    from gnc_replay.io.bags import open_writer

    t0 = 1_100_000_000_000_000_000
    with open_writer(path, "sqlite3") as bag:
        bag.add_topic("/iru/rates", "gnc_msgs/msg/IruPacket")
        Pkt = bag.store.types["gnc_msgs/msg/IruPacket"]
        Header = bag.store.types["std_msgs/msg/Header"]
        Time = bag.store.types["builtin_interfaces/msg/Time"]
        rng = np.random.default_rng(0)
        for k in range(N):
            stamps = t0 + (k * SAMPLES + np.arange(1, SAMPLES + 1)) * 125_000_000
            last = int(stamps[-1])
            msg = Pkt(
                header=Header(stamp=Time(sec=last // 10**9, nanosec=last % 10**9), frame_id="body"),
                seq=k,
                unit_id=1,
                sample_interval=0.125,
                stamp_ns=stamps.astype(np.int64),
                rate=rng.normal(0, 1e-4, 3 * SAMPLES),
                delta_angle=rng.normal(0, 1e-5, 3 * SAMPLES),
            )
            bag.write("/iru/rates", last, msg)


def executor_factory(kind: str) -> Callable[[Any], Any]:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental.events_executor import EventsExecutor

    if kind == "events":
        return lambda ctx: EventsExecutor(context=ctx)
    return lambda ctx: SingleThreadedExecutor(context=ctx)


def player_qos() -> Any:
    """The QoS the player gives a reliable recorded topic under ``--max`` (keep-all)."""
    from gnc_replay.io.bag.metadata import TopicInfo
    from gnc_replay.nodes.player.options import PlayerOptions
    from gnc_replay.nodes.player.topics import adapt_qos

    if PLAYER_QOS:  # what the player's publisher was given in this run
        return PLAYER_QOS[0]
    info = TopicInfo(name="/iru/rates", msgtype="gnc_msgs/msg/IruPacket")
    return adapt_qos(info, PlayerOptions(max=True, max_in_flight=WINDOW))


def describe(qos: Any) -> str:
    """A QoS profile in one phrase."""
    depth = f" {qos.depth}" if qos.history.name == "KEEP_LAST" else ""
    return f"{qos.reliability.name.lower()} {qos.history.name.lower()}{depth}"


def sub_qos() -> Any:
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        depth=WINDOW + 1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
    )


LAST_STATS: dict[str, Any] = {}
#: per case: process CPU s from the first to the last message received, one per round
CPU: dict[str, list[float]] = {}
#: per case: that CPU per group of threads (:func:`thread_group`), one dict per round
SPLIT: dict[str, list[dict[str, float]]] = {}


def thread_cpu() -> dict[int, tuple[str, float]]:
    """Every thread of this process: its group (:func:`thread_group`) and CPU time, s
    (``/proc/self/task/*/schedstat``, ns)."""
    names = {t.native_id: t.name for t in threading.enumerate()}
    out = {}
    for tid in os.listdir("/proc/self/task"):
        with contextlib.suppress(OSError, ValueError):
            ns = int(Path(f"/proc/self/task/{tid}/schedstat").read_text().split()[0])
            out[int(tid)] = (thread_group(int(tid), names), ns / 1e9)
    return out


def thread_group(tid: int, names: dict[int | None, str]) -> str:
    """``executor`` (the main thread, which spins), ``player`` (its playback thread),
    ``read-ahead``, another Python thread by name, or ``dds/rcl`` (native threads)."""
    if tid == threading.main_thread().native_id:
        return "executor"
    name = names.get(tid, "dds/rcl")
    return "read-ahead" if name == "player-read-ahead" else name


class Window:
    """Receive stamps (wall), the process CPU time and each thread's at the first and the
    last message."""

    def __init__(self) -> None:
        self.stamps: list[float] = []
        self.cpu = [0.0, 0.0]
        self.threads: list[dict[int, tuple[str, float]]] = [{}, {}]

    def hit(self) -> None:
        self.stamps.append(time.perf_counter())
        n = len(self.stamps)
        if n in (1, N):
            self.threads[n > 1] = thread_cpu()
            self.cpu[n > 1] = time.process_time()

    def rate(self, case: str) -> float:
        CPU.setdefault(case, []).append(self.cpu[1] - self.cpu[0])
        split: dict[str, float] = {}
        first, last = self.threads
        for tid, (group, t) in last.items():
            split[group] = split.get(group, 0.0) + t - first.get(tid, (group, 0.0))[1]
        # A thread that ended inside the window (the read-ahead, once it read the bag) is
        # gone from /proc: what the process spent beyond the threads still there.
        split["ended"] = max(0.0, self.cpu[1] - self.cpu[0] - sum(split.values()))
        SPLIT.setdefault(case, []).append(split)
        return (N - 1) / (self.stamps[-1] - self.stamps[0])


def spin_until(ros: Any, done: Callable[[], bool], timeout: float = 300.0) -> None:
    """Spin until ``done()``: the one loop of both cases (the same cost per spin)."""
    deadline = time.monotonic() + timeout
    spin = ros.executor.spin_once
    while not done():
        spin(timeout_sec=1.0)
        if time.monotonic() > deadline:
            raise SystemExit(f"no end within {timeout:.0f} s")


def run_player(bag: Path, kind: str) -> float:
    from gnc_msgs.msg import IruPacket
    from rclpy.parameter import Parameter

    from gnc_replay.nodes.flow import Acknowledger
    from gnc_replay.nodes.player import PlayerNode
    from gnc_replay.testing import RosHarness

    with RosHarness.open(executor_factory(kind)) as ros:
        window = Window()
        stamps = window.stamps
        acker = Acknowledger(ros.probe, ["/iru/rates"], every=ACK_EVERY)

        def on_msg(_msg: Any) -> None:
            window.hit()
            acker.processed("/iru/rates")

        ros.probe.create_subscription(IruPacket, "/iru/rates", on_msg, sub_qos())
        params = {
            "max": True,
            "max_in_flight": WINDOW,
            "progress": False,
            "wait_for_subscribers": 1,
        }
        node = PlayerNode(
            bags=[str(bag)],
            context=ros.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
        )
        ros.add(node)
        PLAYER_QOS[:] = [node.outputs["/iru/rates"].qos]
        spin_until(ros, lambda: len(stamps) >= N)
        ros.spin_until(node.done.is_set, timeout=60)
        if len(stamps) != N:
            raise SystemExit(f"player lost messages: {len(stamps)} of {N}")
        LAST_STATS[kind] = node.read_ahead_stats
        return window.rate(f"player {kind}")


def run_bare(bag: Path, kind: str) -> float:
    from gnc_msgs.msg import IruPacket
    from rosbags.rosbag2 import Reader

    from gnc_replay.testing import RosHarness

    with Reader(bag) as reader:
        payloads = [bytes(raw) for _, _, raw in reader.messages()]
    PAYLOAD_SIZE[:] = [len(payloads[0])]
    with RosHarness.open(executor_factory(kind)) as ros:
        got = [0]
        window = Window()

        def on_msg(_msg: Any) -> None:
            got[0] += 1
            window.hit()

        ros.probe.create_subscription(IruPacket, "/iru/rates", on_msg, sub_qos())
        pub = ros.probe.create_publisher(IruPacket, "/iru/rates", player_qos())
        ros.wait_for_subscribers(pub)
        sent = 0
        while sent < N:
            for data in payloads[sent : sent + WINDOW]:
                pub.publish(data)
            sent = min(N, sent + WINDOW)
            spin_until(ros, lambda s=sent: got[0] >= s)
        return window.rate(f"bare {kind}")


def run_rosbags(bag: Path) -> float:
    from rosbags.rosbag2 import Reader

    from gnc_replay.io.bags import typestore

    store = typestore()
    t = time.perf_counter()
    n = 0
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            store.deserialize_cdr(raw, conn.msgtype)
            n += 1
    return n / (time.perf_counter() - t)


PAYLOAD_SIZE: list[int] = []


def _load() -> str:
    """The 1-minute load average."""
    try:
        return Path("/proc/loadavg").read_text().split()[0]
    except OSError:
        return "?"


def main(argv: list[str]) -> int:
    import argparse

    from gnc_replay import rosenv

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=REPEATS, help="interleaved rounds")
    ap.add_argument("--events-only", action="store_true", help="the EventsExecutor alone")
    args = ap.parse_args(argv)
    kinds = ("events",) if args.events_only else ("single", "events")
    rosenv.configure()
    load = [_load()]
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "iru"
        write_bag(bag)
        cases: dict[str, Callable[[], float]] = {}
        for kind in kinds:
            cases[f"player {kind}"] = lambda k=kind: run_player(bag, k)
            cases[f"bare {kind}"] = lambda k=kind: run_bare(bag, k)
        cases["rosbags"] = lambda: run_rosbags(bag)
        rounds: dict[str, list[float]] = {name: [] for name in cases}
        for _ in range(args.repeats):
            for name, case in cases.items():
                rounds[name].append(case())
    med = {name: statistics.median(values) for name, values in rounds.items()}
    size = len(PAYLOAD_SIZE) and PAYLOAD_SIZE[0]
    print(
        f"IRU packets ({SAMPLES} samples each, {size} B of CDR), {N} messages, "
        f"window {WINDOW}, ack every {ACK_EVERY}"
    )
    print(
        "like with like: player and bare publish the same serialized gnc_msgs/IruPacket "
        f"messages with the same publisher QoS ({describe(player_qos())}), into the same "
        f"subscriber QoS ({describe(sub_qos())}), on the same executor kind, in one process"
    )
    print(f"load average before / after: {load[0]} / {_load()}")
    print(f"medians of {args.repeats} interleaved repeats, msg/s, and process CPU ms per {N} msgs:")
    for name, value in med.items():
        cpu = f"{statistics.median(CPU[name]) * 1e3:8.0f}" if name in CPU else ""
        print(f"  {name:16s} {value:10.0f} {cpu}")
    print("CPU ms per group of threads, medians (executor: the main thread, which spins):")
    for name, splits in SPLIT.items():
        groups = sorted({g for s in splits for g in s}, key=lambda g: -splits[0].get(g, 0.0))
        parts = [
            f"{g} {statistics.median(s.get(g, 0.0) for s in splits) * 1e3:.0f}" for g in groups
        ]
        print(f"  {name:16s} {', '.join(parts)}")
    for kind in kinds:
        limit = min(med[f"bare {kind}"], med["rosbags"])
        report_ratio(f"player --max ({kind} executor)", med[f"player {kind}"], limit, ">= 0.70")
        s = LAST_STATS.get(kind)
        if s is not None:
            how = (
                f"read inline (read_ahead_thread auto under max), {s.read_s * 1e3:.1f} ms reading"
                if s.inline
                else f"playback waited for the reader {s.starved} time(s), "
                f"{s.starved_s * 1e3:.1f} ms"
            )
            print(f"  read-ahead ({kind}): {s.messages} msgs in {s.batches} batches, {how}")
    ratios = [
        p / min(b, r)
        for p, b, r in zip(
            rounds["player events"], rounds["bare events"], rounds["rosbags"], strict=True
        )
    ]
    ratio = statistics.median(ratios)
    cpu_ratios = [b / p for p, b in zip(CPU["player events"], CPU["bare events"], strict=True)]
    print(
        "CPU per message, bare ÷ player (events executor; what load moves least, the wall "
        f"ratio on a loaded machine is not the code's), per round: "
        f"{' '.join(f'{x:.2f}' for x in cpu_ratios)}; median {statistics.median(cpu_ratios):.2f}"
    )
    print(
        f"goal: player --max (events executor) >= {GOAL:.2f} of the smaller limit, per round: "
        f"{' '.join(f'{x:.2f}' for x in ratios)}; median {ratio:.2f}: "
        + ("met" if ratio >= GOAL else f"NOT met ({ratio / GOAL:.0%} of the goal)")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
