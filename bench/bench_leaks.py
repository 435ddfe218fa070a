"""What a long-lived process keeps per cycle: contexts and nodes, executor spins, replays.

A load test. The soak replays bag after bag in one process; whatever one cycle leaves
allocated grows without bound. This measures, each after warm-up cycles and with the heap
handed back (``heap.release``) before every reading:

* a context with five nodes, made and destroyed: the C heap in use (glibc ``mallinfo2``)
  per cycle with the nodes' ``~/get_type_description`` service on (rclpy's default) and off
  (``start_type_description_service: false``, what the graph does, see
  ``gnc_replay.nodes.common.without_type_description``). rclpy's Jazzy wheels never
  finalize that service, so "on" leaks its rcl/rmw state every cycle;
* one EventsExecutor, spun with ``spin_until_future_complete`` (on a future already done),
  with ``spin_once`` and with the graph's ``spin_until`` (one ``spin_until_future_complete``
  per wait): live Python allocator blocks (``sys.getallocatedblocks``) per call;
* ``--bag B`` (default ``bags/rev272_group_a``; ``--replays 0`` to skip): the in-process
  graph replaying it again and again, as ``gnc-replay run`` does: C heap and Python blocks
  per replay.

Figures are differences of readings over many cycles (a least-squares slope), so one-off
allocations (caches filled by the first cycle) do not count.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from array import array
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import least_squares_slope

REPO = Path(__file__).resolve().parents[1]
KIB = 1024.0


def per_cycle(cycle: Callable[[], None], n: int, warmup: int) -> tuple[float, float]:
    """(C heap bytes, Python blocks) per call of ``cycle``: slopes over ``n`` calls.

    Before each reading the interpreter's method cache is cleared: it holds one attribute
    name string per (type, name) slot, up to 4096, and every ``PyObject_GetAttrString``
    (rosidl's message conversions, pybind11) makes a new one, so its content churns and
    would blur the block count by tens per cycle while bounded.
    """
    from gnc_replay import heap

    for _ in range(warmup):
        cycle()
    # preallocated C doubles: a list would keep a new float per reading, two blocks a cycle
    heaps = array("d", bytes(8 * n))
    blocks = array("d", bytes(8 * n))
    for i in range(n):
        cycle()
        sys._clear_type_cache()
        heap.release()
        heaps[i] = heap.in_use_bytes() or 0
        blocks[i] = sys.getallocatedblocks()
    xs = [float(i) for i in range(n)]
    return least_squares_slope(xs, list(heaps)), least_squares_slope(xs, list(blocks))


def node_cycle(domain_id: int, type_description: bool) -> Callable[[], None]:
    import rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from gnc_replay.nodes.common import TYPE_DESCRIPTION_SERVICE

    def cycle() -> None:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain_id)
        nodes = [
            Node(
                f"leak_probe_{i}",
                context=context,
                parameter_overrides=[Parameter(TYPE_DESCRIPTION_SERVICE, value=type_description)],
            )
            for i in range(5)
        ]
        for node in nodes:
            node.create_publisher(String, f"~/out_{node.get_name()}", 10)
            node.create_subscription(String, "/leak_probe_in", lambda _m: None, 10)
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)

    return cycle


def spin_cycles(domain_id: int, n: int) -> dict[str, float]:
    """Python blocks per call of each spin method on one EventsExecutor."""
    import rclpy
    from rclpy.node import Node
    from rclpy.task import Future

    from gnc_replay.graph import spin
    from gnc_replay.nodes.common import events_executor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    executor = events_executor(context)
    node = Node("leak_probe_spin", context=context)
    executor.add_node(node)
    done = Future()
    done.set_result(None)
    out: dict[str, float] = {}
    try:
        for name, call in {
            "spin_until_future_complete": lambda: executor.spin_until_future_complete(
                done, timeout_sec=0.0
            ),
            "spin_once": lambda: executor.spin_once(timeout_sec=0.0),
            "spin.spin_until (a watch timer made and destroyed)": lambda: spin.spin_until(
                executor, node, done
            ),
        }.items():

            def hundred(call: Callable[[], None] = call) -> None:
                for _ in range(100):
                    call()

            _, blocks = per_cycle(hundred, n, warmup=3)
            out[name] = blocks / 100.0
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.shutdown(context=context)
    return out


def replay_cycle(bag: Path, out: Path, domain_id: int) -> Callable[[], None]:
    from gnc_replay.graph import in_process, outcome
    from gnc_replay.verbs import run as run_verb

    parser = argparse.ArgumentParser()
    run_verb.add_arguments(parser)
    args = parser.parse_args(["--no-plots"])

    def cycle() -> None:
        unit = outcome.ReplayUnit(bag.name, (bag,), out / bag.name)
        result = in_process.replay_in_process(unit, args, domain_id)
        if result.problems:
            raise SystemExit(f"replay of {bag} had problems: {result.problems}")

    return cycle


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=40, help="context+node cycles per case")
    parser.add_argument("--spins", type=int, default=30, help="rounds of 100 spin calls")
    parser.add_argument("--bag", type=Path, default=REPO / "bags" / "rev272_group_a")
    parser.add_argument("--replays", type=int, default=12, help="replays of --bag (0: none)")
    opts = parser.parse_args(argv)

    from gnc_replay import heap, rosenv

    if heap.in_use_bytes() is None:
        print("bench_leaks: needs glibc (mallinfo2)")
        return 1
    env = rosenv.configure()
    print("context + 5 nodes (each a publisher and a subscription), made and destroyed:")
    for on in (True, False):
        c_heap, blocks = per_cycle(node_cycle(env.domain_id, on), opts.cycles, warmup=3)
        print(
            f"  ~/get_type_description {'on ' if on else 'off'}: C heap {c_heap / KIB:+6.2f} "
            f"KiB/cycle ({c_heap / 5 / KIB:+.2f} per node), Python blocks {blocks:+.1f}/cycle"
        )
    print("EventsExecutor, live Python blocks per call:")
    for name, blocks in spin_cycles(env.domain_id, opts.spins).items():
        print(f"  {name}: {blocks:+.2f}")
    if opts.replays > 0:
        if not (opts.bag / "metadata.yaml").exists():
            print(f"no bag at {opts.bag}; run 'make bags' (or --replays 0)")
            return 1
        with tempfile.TemporaryDirectory(prefix="bench_leaks_") as tmp:
            c_heap, blocks = per_cycle(
                replay_cycle(opts.bag, Path(tmp), env.domain_id), opts.replays, warmup=2
            )
        print(
            f"in-process graph replaying {opts.bag.name} (no summary): C heap "
            f"{c_heap / KIB:+.2f} KiB/replay, Python blocks {blocks:+.1f}/replay"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
