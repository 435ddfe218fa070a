"""Burst: the player at ``-r 100`` with every topic, through the whole in-process graph.

A load test. ``gnc-replay run -r 100`` 's composed graph (player → EKF → reacquisition
→ ΔV, one EventsExecutor, no ``--max`` flow control), with the player publishing every
topic of the bag (truth included, ``--truth`` off: as ``run`` does, truth excluded).
Figures, per node and per topic it subscribes to:

* **dropped** = messages the player published on the topic − messages that reached the
  node's callback (must be 0 under the default reliable QoS).
* **latency** p50 / p99 / max, ms: from the player's ``publish()`` call to the start of
  the node's subscription callback — DDS delivery plus the time the message waited in the
  subscription's queue for the executor, which is what a burst builds up.

How it is measured (in process, one monotonic clock): before the graph is built,
``Publisher.publish`` is wrapped to record ``time.perf_counter()`` for every serialized
message the player publishes, keyed by (topic, header stamp) — the stamp is read from
the CDR bytes as the player itself peeks at it — and ``Node.create_subscription`` wraps
every callback to look its message's (topic, header stamp) up on entry (read from the
CDR bytes too, for the nodes that take their input raw). Both wrappers cost a dict
operation; nothing in the nodes changes. Messages without a header (truth
parameters) are counted but not timed.

Second part (``--slow``, on by default): the player under ``--max`` into one
:class:`gnc_replay.testing.SlowSubscriber` that takes d ms per message: the replay rate
against the subscriber's capacity 1/d — the replay slows to what the subscriber takes.
"""

from __future__ import annotations

import argparse
import os
import struct
import sys
import tempfile
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import percentile

REPO = Path(__file__).resolve().parents[1]
DEFAULT_BAG = REPO / "bags" / "rcs_tcm_otm482"
SLOW_BAG = REPO / "test" / "data" / "bad" / "clean"


class Probe:
    """Publish times of the player's messages and callback entries of every node."""

    def __init__(self) -> None:
        self.published: dict[tuple[str, int], float] = {}
        self.sent: dict[str, int] = defaultdict(int)
        self.received: dict[tuple[str, str], int] = defaultdict(int)
        self.latency: dict[tuple[str, str], list[float]] = defaultdict(list)
        self.untimed: dict[tuple[str, str], int] = defaultdict(int)
        self._lock = threading.Lock()

    def install(self) -> Callable[[], None]:
        """Wrap ``Publisher.publish`` and ``Node.create_subscription``; return the undo."""
        from rclpy.node import Node
        from rclpy.publisher import Publisher

        publish, create = Publisher.publish, Node.create_subscription
        probe = self

        def timed_publish(pub: Any, msg: Any) -> None:
            if isinstance(msg, bytes | bytearray | memoryview):
                topic = pub.topic_name
                stamp = _cdr_stamp(bytes(msg[:12]))
                t = time.perf_counter()
                if stamp is not None:
                    probe.published[(topic, stamp)] = t
                probe.sent[topic] += 1
            publish(pub, msg)

        def timed_create(node: Any, msg_type: Any, topic: str, callback: Any, *a: Any, **k: Any):
            name = node.get_fully_qualified_name()
            resolved = node.resolve_topic_name(topic)

            def entry(msg: Any) -> Any:
                t = time.perf_counter()
                key = (name, resolved)
                probe.received[key] += 1
                stamp = _message_stamp(msg)
                t0 = None if stamp is None else probe.published.get((resolved, stamp))
                if t0 is not None:
                    probe.latency[key].append(t - t0)
                else:
                    probe.untimed[key] += 1
                return callback(msg)

            return create(node, msg_type, topic, entry, *a, **k)

        Publisher.publish = timed_publish  # type: ignore[method-assign]
        Node.create_subscription = timed_create  # type: ignore[method-assign]

        def undo() -> None:
            Publisher.publish = publish  # type: ignore[method-assign]
            Node.create_subscription = create  # type: ignore[method-assign]

        return undo


def _message_stamp(msg: Any) -> int | None:
    """Header stamp (ns) of a message taken deserialized or raw (CDR bytes), or None."""
    if isinstance(msg, bytes | bytearray | memoryview):
        return _cdr_stamp(bytes(msg[:12]))
    header = getattr(msg, "header", None)
    if header is None:
        return None
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _cdr_stamp(head: bytes) -> int | None:
    """The ``std_msgs/Header`` stamp (ns) at the front of a CDR message, or None."""
    if len(head) < 12:
        return None
    fmt = "<iI" if head[1] == 1 else ">iI"
    sec, nsec = struct.unpack_from(fmt, head, 4)
    return sec * 1_000_000_000 + nsec


def burst(bag: Path, rate: float, truth: bool, domain_id: int, out: Path) -> int:
    """One ``run -r RATE`` of ``bag`` through the in-process graph, instrumented."""
    from gnc_replay.graph import in_process, outcome, settings
    from gnc_replay.verbs import run as run_verb

    parser = argparse.ArgumentParser()
    run_verb.add_arguments(parser)
    args = parser.parse_args(["-r", str(rate), "--no-plots"])
    unit = outcome.ReplayUnit(bag.name, (bag,), out / bag.name)
    probe = Probe()
    player_overrides = settings.player_overrides

    def with_truth(*a: Any, **k: Any) -> list[Any]:
        params = player_overrides(*a, **k)
        return [p for p in params if p.name != "exclude_regex"] if truth else params

    undo = probe.install()
    settings.player_overrides = with_truth  # type: ignore[assignment]
    try:
        result = in_process.replay_in_process(unit, args, domain_id)
    finally:
        settings.player_overrides = player_overrides  # type: ignore[assignment]
        undo()
    speed = result.bag_span_s / result.wall_s
    what = "all topics, truth included" if truth else "truth excluded"
    print(
        f"\n{bag.name} at -r {rate:g} ({what}):"
        f" {result.sent} messages in {result.wall_s:.1f} s = "
        f"{result.sent / result.wall_s:.0f} msg/s "
        f"(x{speed:.0f} real time, asked x{rate:g})"
    )
    if result.problems or result.rejected:
        print(f"  problems: {result.problems} {result.rejected}")
    from gnc_replay.io.bag import Bag

    # Nodes that publish CDR bytes themselves (acks, estimates) pass the same wrapper:
    # only the bag's topics are the player's.
    bag_topics = {t.name for t in Bag.open(bag).info.topics}
    player_topics = set(probe.sent) & bag_topics
    rows = sorted(k for k in probe.received if k[1] in player_topics)
    hops = sorted(k for k in probe.received if k[1] in set(probe.sent) - bag_topics)
    print(
        f"  {'node':16s} {'topic':20s} {'sent':>7s} {'got':>7s} {'dropped':>7s} "
        f"{'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s}"
    )
    dropped_total = 0
    per_node: dict[str, list[float]] = defaultdict(list)
    for node, topic in rows:
        sent, got = probe.sent[topic], probe.received[(node, topic)]
        lat = [x * 1e3 for x in probe.latency[(node, topic)]]
        per_node[node] += lat
        dropped_total += max(0, sent - got)
        print(
            f"  {node:16s} {topic:20s} {sent:7d} {got:7d} {sent - got:7d} "
            f"{percentile(lat, 50):8.2f} {percentile(lat, 99):8.2f} "
            f"{max(lat, default=float('nan')):8.2f}"
        )
    print("  per node, every player topic it takes:")
    for node, lat in sorted(per_node.items()):
        print(
            f"    {node:16s} {len(lat):7d} timed  p50 {percentile(lat, 50):7.2f} ms  "
            f"p99 {percentile(lat, 99):7.2f} ms"
        )
    if hops:
        print("  between nodes (published as CDR bytes, same clock):")
        for node, topic in hops:
            lat = [x * 1e3 for x in probe.latency[(node, topic)]]
            got = probe.received[(node, topic)]
            print(
                f"    {node:16s} {topic:20s} {probe.sent[topic]:7d} {got:7d}  "
                f"p50 {percentile(lat, 50):6.2f} ms  p99 {percentile(lat, 99):6.2f} ms"
            )
    unsubscribed = sorted(player_topics - {t for _, t in rows})
    if unsubscribed:
        print(f"  published, no graph node subscribes: {', '.join(unsubscribed)}")
    print(f"  dropped messages in all: {dropped_total} (goal 0 with the default reliable QoS)")
    return dropped_total


def slow(delays_ms: list[float], domain_id: int) -> None:
    """Player --max into a subscriber taking d ms per message: replay rate vs 1/d."""
    import rclpy
    from gnc_msgs.msg import IruPacket, SruFix
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from gnc_replay.graph import settings, spin
    from gnc_replay.nodes.player import PlayerNode
    from gnc_replay.testing import SlowSubscriber

    topics: dict[str, type] = {"/iru/rates": IruPacket, "/sru/attitude": SruFix}
    qos = QoSProfile(
        depth=settings.MAX_IN_FLIGHT + 1,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
    )
    print(
        f"\nslow subscriber under --max ({SLOW_BAG.name} bag, /iru/rates + /sru/attitude, "
        f"{settings.MAX_IN_FLIGHT} in flight, ack every {settings.ACK_EVERY}):"
    )
    print(f"  {'delay ms':>8s} {'capacity msg/s':>14s} {'replay msg/s':>12s} {'ratio':>6s} lost")
    for d in delays_ms:
        context = Context()
        rclpy.init(context=context, domain_id=domain_id)
        executor = spin.executor("events", context)
        sub = SlowSubscriber(topics, d / 1e3, qos, settings.ACK_EVERY, context=context)
        executor.add_node(sub)
        params = {
            "progress": False,
            "clock_hz": 0.0,
            "max": True,
            "ackers": 1,
            "max_in_flight": settings.MAX_IN_FLIGHT,
            "topics": list(topics),
        }
        player = PlayerNode(
            bags=[str(SLOW_BAG)],
            context=context,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
        )
        executor.add_node(player)
        try:
            while not player.done.is_set():
                executor.spin_once(timeout_sec=0.1)
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline and sum(map(len, sub.received.values())) < int(
                player.messages_sent
            ):
                executor.spin_once(timeout_sec=0.05)
            sent = int(player.messages_sent)
            got = sum(len(v) for v in sub.received.values())
            assert sub.first_at is not None and sub.last_at is not None
            cap = 1e3 / d if d > 0 else float("inf")
            rate = (got - 1) / (sub.last_at - sub.first_at)
            ratio = f"{rate / cap:6.2f}" if d > 0 else "     -"
            print(f"  {d:8.2f} {cap:14.0f} {rate:12.0f} {ratio} {sent - got}")
        finally:
            for node in (player, sub):
                executor.remove_node(node)
                node.destroy_node()
            executor.shutdown()
            rclpy.shutdown(context=context)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bag", type=Path, default=DEFAULT_BAG, help="bag (rcs_tcm_otm482)")
    parser.add_argument("-r", "--rate", type=float, default=100.0, help="playback rate (100)")
    parser.add_argument("--no-truth", action="store_true", help="exclude /truth/* as run does")
    parser.add_argument(
        "--slow-ms",
        type=float,
        nargs="*",
        default=[0.0, 0.5, 1.0, 2.0, 5.0],
        help="slow-subscriber delays, ms (none: skip that part)",
    )
    opts = parser.parse_args(argv)

    from gnc_replay import rosenv

    env = rosenv.configure()
    with tempfile.TemporaryDirectory(prefix="bench_burst_") as tmp:
        dropped = burst(opts.bag, opts.rate, not opts.no_truth, env.domain_id, Path(tmp))
    if opts.slow_ms:
        slow(opts.slow_ms, env.domain_id)
    return 0 if dropped == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
