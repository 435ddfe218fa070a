"""The composed graph: player → EKF → reacquisition → ΔV, in one process or one each.

``gnc-replay node NAME`` starts one node alone (the ``ros2 run`` stand-in);
``gnc-replay run`` replays bags through the whole graph and writes the products.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gnc_replay.errors import ConfigError, GncReplayError


@dataclass(frozen=True)
class NodeSpec:
    """Where a node class lives."""

    name: str
    module: str
    cls: str
    help: str


NODES: dict[str, NodeSpec] = {
    spec.name: spec
    for spec in (
        NodeSpec("player", "gnc_replay.nodes.player", "PlayerNode", "replays bags"),
        NodeSpec("ekf", "gnc_replay.nodes.ekf", "EkfNode", "multiplicative attitude EKF"),
        NodeSpec(
            "reacquisition",
            "gnc_replay.nodes.reacquisition",
            "ReacquisitionNode",
            "back-corrects SID suspends, writes C-kernels",
        ),
        NodeSpec(
            "delta_v",
            "gnc_replay.nodes.delta_v",
            "DeltaVNode",
            "ΔV from thruster pulses and accelerometer counts",
        ),
        NodeSpec(
            "dashboard",
            "gnc_replay.nodes.dashboard.node",
            "DashboardNode",
            "live ops dashboard on 127.0.0.1",
        ),
        NodeSpec(
            "foxglove",
            "gnc_replay.nodes.foxglove_bridge",
            "FoxgloveBridgeNode",
            "Foxglove WebSocket bridge on 127.0.0.1",
        ),
    )
}


def node_class(name: str) -> Any:
    """The class of node ``name``.

    Raises:
        ConfigError: for an unknown or unavailable node.
    """
    try:
        spec = NODES[name]
    except KeyError as exc:
        raise ConfigError(f"unknown node '{name}'; known: {', '.join(NODES)}") from exc
    try:
        return getattr(importlib.import_module(spec.module), spec.cls)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"node '{name}' is not available: {exc}") from exc


def node_add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay node``."""
    parser.add_argument("name", choices=sorted(NODES), help="node to start")
    parser.add_argument(
        "--executor",
        choices=("events", "single"),
        default="events",
        help="rclpy executor (default: events, ~4x cheaper per message)",
    )
    parser.add_argument(
        "--network",
        action="store_true",
        help="use the ROS_* discovery settings of the environment "
        "(default: loopback only, private domain)",
    )
    parser.epilog = "Anything after the name, e.g. --ros-args -p key:=value, goes to ROS."


def node_run(args: argparse.Namespace) -> int:
    """Start one node and spin it until Ctrl-C / SIGTERM; shut down cleanly."""
    from gnc_replay import rosenv

    env = rosenv.configure(network=args.network or None)
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    cls = node_class(args.name)
    ros_args = list(getattr(args, "ros_args", []) or [])
    # Our own SIGINT/SIGTERM handling: stop spinning, flush with a live context (products
    # and last messages go out), then shut down. rclpy's handler would kill the context first.
    rclpy.init(
        args=[sys.argv[0], *ros_args],
        domain_id=env.domain_id,
        signal_handler_options=SignalHandlerOptions.NO,
    )
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node = None
    executor = _executor(args.executor, None)
    try:
        node = cls()
        executor.add_node(node)
        print(
            f"gnc-replay node {args.name}: domain {env.domain_id}, discovery {env.discovery_range}",
            file=sys.stderr,
        )
        failures: dict[str, int] = {}
        while not stop.is_set() and rclpy.utilities.ok():
            try:
                spin_until(executor, node, stop=stop)  # returns on SIGINT/SIGTERM
            except ExternalShutdownException:
                raise
            except Exception as exc:  # a callback raised: say so once per kind, go on
                key = f"{type(exc).__name__}: {exc}"
                failures[key] = failures.get(key, 0) + 1
                if failures[key] == 1:
                    print(
                        f"gnc-replay node {args.name}: internal error in a callback ({key}); "
                        "that message was skipped",
                        file=sys.stderr,
                    )
    except ExternalShutdownException:
        pass
    finally:
        if node is not None:
            flush = getattr(node, "flush", None)
            if callable(flush):
                flush()
                for _ in range(5):  # let the last messages leave
                    executor.spin_once(timeout_sec=0.02)
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.utilities.try_shutdown()
    return 0


# --- gnc-replay run ---------------------------------------------------------------------

#: Downstream nodes of the graph, in the order they are created.
PIPELINE = ("ekf", "reacquisition", "delta_v")
#: Flow control under --max: downstream nodes ack every ACK_EVERY messages per topic and
#: the player keeps at most MAX_IN_FLIGHT unacknowledged ones (so two streams can skew by
#: at most that many messages at a node: the EKF's merge latency covers it, config/ekf.yaml).
ACK_EVERY = 8
MAX_IN_FLIGHT = 32
REPO = Path(__file__).resolve().parents[2]


def default_bags() -> list[Path]:
    """The bags shipped in the repository's ``bags/`` (the embedded default of ``run``)."""
    root = REPO / "bags"
    found = (
        sorted(p for p in root.iterdir() if (p / "metadata.yaml").exists()) if root.is_dir() else []
    )
    if not found:
        raise ConfigError(f"no bags in {root}; run 'make bags' or name a bag")
    return found


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay run``."""
    parser.add_argument("bags", nargs="*", type=Path, help="bags (default: the shipped bags/)")
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        default=Path("out"),
        help="output directory; each bag's products go to OUTDIR/<bag>/",
    )
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument(
        "-r",
        "--rate",
        type=float,
        default=None,
        help="replay at this rate (1 = real time) instead of --max",
    )
    pace.add_argument(
        "--max", action="store_true", help="as fast as the graph takes it, lossless (the default)"
    )
    parser.add_argument(
        "--merge", action="store_true", help="merge all bags into one replay in time order"
    )
    parser.add_argument(
        "--processes",
        action="store_true",
        help="each node in its own process (as a deployment would run them)",
    )
    parser.add_argument(
        "--executor",
        choices=("events", "single"),
        default="events",
        help="executor of the composed graph (default: events)",
    )
    parser.add_argument("--dashboard", action="store_true", help="serve the ops dashboard")
    parser.add_argument("--foxglove", action="store_true", help="serve the Foxglove bridge")
    parser.add_argument(
        "--dashboard-port",
        type=int,
        default=None,
        metavar="PORT",
        help="TCP port of the dashboard (default: config/dashboard.yaml; 0: a free one, logged)",
    )
    parser.add_argument(
        "--foxglove-port",
        type=int,
        default=None,
        metavar="PORT",
        help="TCP port of the Foxglove bridge (default: config/dashboard.yaml; 0: a free one)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument(
        "--restarts",
        type=int,
        default=3,
        metavar="N",
        help="--processes: restart a node process that dies at most N times (from its "
        "checkpoint; default 3; 0: a dead node stops the replay)",
    )
    parser.add_argument(
        "--qos-profile-overrides-path",
        type=Path,
        default=None,
        help="the player's per-topic QoS overrides (rosbag2 format); a best-effort topic "
        "can lose messages: each node's loss is counted and makes the run exit 3",
    )
    parser.add_argument(
        "--network", action="store_true", help="use the ROS_* discovery settings of the environment"
    )


@dataclass
class ReplayResult:
    """Outcome of one replay unit (a bag, or the merged bags)."""

    name: str
    bags: list[Path]
    out: Path
    sent: int = 0
    damaged: bool = False
    problems: list[str] = field(default_factory=list)
    rejected: dict[str, int] = field(default_factory=dict)
    details: list[str] = field(default_factory=list)
    #: from the first message played until every node has acknowledged the last, s
    wall_s: float = 0.0
    #: before the first message: the player waiting for its ackers (discovery, start-up), s
    wait_s: float = 0.0
    bag_span_s: float = 0.0
    #: processes that died, restarts and what each restarted node lost (manifest)
    interruptions: list[dict[str, Any]] = field(default_factory=list)


def _executor(kind: str, context: Any) -> Any:
    """An rclpy executor: ``events`` (EventsExecutor) or ``single`` (SingleThreadedExecutor)."""
    from rclpy.executors import SingleThreadedExecutor

    if kind == "events":
        from gnc_replay.nodes.common import events_executor

        return events_executor(context)
    return SingleThreadedExecutor(context=context)


class _Guarded:
    """An executor whose ``spin_once`` survives a callback that raises.

    A node callback that raises on some input (a bug the input exposed) must not end the
    replay and lose every product: the error is recorded as a problem of the unit (so the
    run exits 3 and the manifest lists it), printed once per kind on stderr, and the
    replay goes on with the next message.
    """

    def __init__(self, executor: Any, unit: ReplayResult) -> None:
        self.executor = executor
        self.unit = unit
        self.errors: dict[str, int] = {}

    def spin_once(self, timeout_sec: float) -> None:
        """Run one callback, waiting up to ``timeout_sec`` for it."""
        try:
            self.executor.spin_once(timeout_sec=timeout_sec)
        except Exception as exc:
            self.record("a callback", exc)

    def spin_until(self, node: Any, until: Any) -> None:
        """Spin until the future ``until`` completes (see :func:`spin_until`)."""
        try:
            spin_until(self.executor, node, until)
        except Exception as exc:
            self.record("a callback", exc)

    def call(self, what: str, fn: Any) -> None:
        """Run ``fn()`` (a node's flush), recording instead of raising."""
        try:
            fn()
        except Exception as exc:
            self.record(what, exc)

    def record(self, what: str, exc: BaseException) -> None:
        import traceback

        frames = traceback.extract_tb(exc.__traceback__)
        at = f" at {Path(frames[-1].filename).name}:{frames[-1].lineno}" if frames else ""
        key = f"{type(exc).__name__}{at}"
        self.errors[key] = self.errors.get(key, 0) + 1
        if self.errors[key] == 1:
            line = (
                f"internal error in {what} ({type(exc).__name__}{at}: {exc}); "
                "that message was skipped, the replay went on"
            )
            self.unit.problems.append(line)
            print(f"gnc-replay run: {self.unit.name}: {line}", file=sys.stderr)


def spin_until(
    executor: Any,
    node: Any,
    until: Any = None,
    stop: threading.Event | None = None,
    *,
    watch_s: float = 0.5,
    longest_s: float = 60.0,
) -> None:
    """Let ``executor`` run callbacks until the future ``until`` completes or ``stop`` is set.

    The wait is one ``spin_until_future_complete`` call (of at most ``longest_s``, then
    another): the EventsExecutor stays in C++ between callbacks, where one ``spin_once`` per
    callback costs a Python round trip (~8 % of a whole-graph replay, bench/bench_graph.py).
    Each such call leaves one Python object behind (1.0 block per call in
    bench/bench_leaks.py: the done callback it makes is a pybind11 function, whose record
    object pybind11 3 never frees), so a long wait must not be cut into short slices. A
    steady-clock timer on ``node`` runs every ``watch_s`` (s): its Python callback on the
    spinning thread is where the interpreter runs a pending signal handler (it never does
    while the executor waits in C++), so a Ctrl-C or a SIGTERM that sets ``stop`` ends the
    wait within ``watch_s``. A callback that raises ends the wait early, with its
    exception.

    Args:
        executor: an rclpy executor (events or single-threaded).
        node: a node of ``executor``'s context to hold the watch timer.
        until: an ``rclpy.task.Future``; None waits for ``stop`` (or the context's end).
        stop: set (by a signal handler, another thread) to end the wait.
        watch_s: period of the watch timer, s.
        longest_s: the longest single executor call, s.
    """
    from rclpy.clock import Clock
    from rclpy.clock_type import ClockType
    from rclpy.task import Future

    ended = Future()

    def end(_future: Any = None) -> None:
        if not ended.done():
            ended.set_result(None)

    def watch() -> None:
        if stop is not None and stop.is_set():
            end()

    if until is not None:
        until.add_done_callback(end)
    timer = node.create_timer(watch_s, watch, clock=Clock(clock_type=ClockType.STEADY_TIME))
    try:
        while not ended.done() and not (stop is not None and stop.is_set()):
            if not executor.context.ok():
                return
            executor.spin_until_future_complete(ended, timeout_sec=longest_s)
    finally:
        node.destroy_timer(timer)
        if until is not None:
            until.remove_done_callback(end)


def _replay_times(player: Any, started: float) -> tuple[float, float]:
    """(wall, wait) of a replay that has just ended (its last ack is in), s.

    ``wall`` runs from the player's first message to now; ``wait`` from ``started`` (the
    player created) to that first message: its wait for the ackers.
    """
    ended = time.monotonic()
    first = player.play_started if player.play_started is not None else ended
    return ended - min(first, ended), max(0.0, first - started)


def _spin_for(executor: Any, seconds: float) -> None:
    """Spin for ``seconds`` of wall time: lets messages already sent be taken.

    Used only after the player's messages are all acknowledged, for the last hops between
    nodes (estimates, reacquisition events), which take milliseconds.
    """
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        executor.spin_once(timeout_sec=left)


def _downstream_overrides(name: str, out: Path) -> list[Any]:
    """A pipeline node's parameters in the run. It acknowledges what it processed in every
    mode: under ``--max`` that is the flow control, and in any mode the player waits for
    every acker's hello before it plays (so a node process that starts late misses nothing).
    """
    from rclpy.parameter import Parameter

    values: dict[str, Any] = {"use_sim_time": True, "ack_every": ACK_EVERY}
    if name == "reacquisition":
        values["output_dir"] = str(out / "attitude")
    elif name == "delta_v":
        values["output_dir"] = str(out / "dv")
    return [Parameter(k, value=v) for k, v in values.items()]


def _extras(args: argparse.Namespace) -> dict[str, list[Any]]:
    """The display nodes asked for (``--dashboard``, ``--foxglove``) and their overrides."""
    from rclpy.parameter import Parameter

    wanted = {
        "dashboard": (args.dashboard, args.dashboard_port),
        "foxglove": (args.foxglove, args.foxglove_port),
    }
    return {
        name: [] if port is None else [Parameter("port", value=int(port))]
        for name, (on, port) in wanted.items()
        if on
    }


def graph_node(name: str, context: Any, overrides: list[Any]) -> Any:
    """Node ``name`` of the in-process graph on ``context``, with ``overrides``.

    The graph makes its nodes anew for every bag in one process, so they go without the
    ``~/get_type_description`` service, whose state rclpy never frees
    (:func:`~gnc_replay.nodes.common.without_type_description`).
    """
    from gnc_replay.nodes.common import without_type_description

    return node_class(name)(
        context=context, parameter_overrides=without_type_description(overrides)
    )


def _player_overrides(bags: list[Path], args: argparse.Namespace, ackers: int) -> list[Any]:
    from rclpy.parameter import Parameter

    values: dict[str, Any] = {
        "bags": [str(b) for b in bags],
        "exclude_regex": "^/truth/",
        "clock_hz": 40.0,
        "merge": bool(args.merge),
        "progress": True,
    }
    if getattr(args, "qos_profile_overrides_path", None):
        values["qos_overrides_path"] = str(args.qos_profile_overrides_path)
    values.update(ackers=ackers, wait_for_ackers=True, ack_wait_timeout=60.0)
    if args.rate is None:
        values.update(max=True, max_in_flight=MAX_IN_FLIGHT)
    else:
        values["rate"] = float(args.rate)
    return [Parameter(k, value=v) for k, v in values.items()]


def _replay_in_process(unit: ReplayResult, args: argparse.Namespace, domain_id: int) -> None:
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    executor = _executor(args.executor, context)
    nodes: list[Any] = []
    try:
        for name in PIPELINE:
            node = graph_node(name, context, _downstream_overrides(name, unit.out))
            nodes.append(node)
            executor.add_node(node)
        for name, overrides in _extras(args).items():
            node = graph_node(name, context, overrides)
            nodes.append(node)
            executor.add_node(node)
        ackers = sum(1 for n in nodes if getattr(n, "_ack", None) is not None)
        player = graph_node("player", context, _player_overrides(unit.bags, args, ackers))
        executor.add_node(player)
        guarded = _Guarded(executor, unit)
        started = time.monotonic()
        while not player.done.is_set():
            guarded.spin_until(player, player.finished)
        unit.problems += _accounting(player, guarded)  # every mode: the nodes always ack
        unit.wall_s, unit.wait_s = _replay_times(player, started)
        _spin_for(guarded, 0.5)
        unit.sent = int(player.messages_sent)
        unit.damaged = bool(player.damaged)
        unit.problems += _damage(player)
        unit.bag_span_s = sum(s.duration_ns for s in player.segments) / 1e9
        unended = _unended_suspend(nodes[0], unit)
        if unended:
            unit.problems.append(unended)
        for node in nodes:  # upstream first: the EKF's last estimates reach the others
            flush = getattr(node, "flush", None)
            if callable(flush):
                guarded.call(f"{node.get_name()}.flush", flush)
                _spin_for(guarded, 0.3)
        for node in nodes:
            for key, value in _rejections(node).items():
                unit.rejected[f"{node.get_name()}.{key}"] = value
            detail = _last_rejection(node)
            if detail and _rejections(node):
                unit.details.append(f"{node.get_name()} last rejected {detail}")
        nodes.append(player)
    finally:
        for node in reversed(nodes):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        if context.ok():
            rclpy.shutdown(context=context)


def _accounting(player: Any, executor: Any, timeout_s: float = 5.0) -> list[str]:
    """Every message the player sent must be acknowledged by every node that acks its topic.

    Spins until the final (tail) acknowledgements have arrived; returns the mismatches
    (:class:`gnc_replay.delivery.Loss`, one line per topic and node). A best-effort topic's
    losses never settle: for those, 1 s (four tail-ack periods) is waited at most.
    """
    from gnc_replay.delivery import losses

    outputs = {n: o.output for n, o in player.outputs.items()}
    lossy = {outputs[n] for n in getattr(player, "lossy", ())}
    incompatible = {outputs[n]: c for n, c in getattr(player, "qos_incompatible", {}).items()}
    start = time.monotonic()
    while True:
        missing = losses(player.delivery(), lossy, incompatible)
        waited = time.monotonic() - start
        settled = all(m.topic in lossy or m.topic in incompatible for m in missing)
        if not missing or waited > timeout_s or (settled and waited > 1.0):
            return [str(m) for m in missing]
        executor.spin_once(timeout_sec=0.05)


def _damage(player: Any) -> list[str]:
    """The player's problems that mean damaged input (not mere notices)."""
    from gnc_replay.io.bag import is_damage

    return [str(p) for p in player.problems if is_damage(p)]


def _rejections(node: Any) -> dict[str, int]:
    """Counts of input a node rejected (whatever counters it keeps)."""
    out: dict[str, int] = {}
    for attr in ("bad_counts", "rejections"):
        value = getattr(node, attr, None)
        if isinstance(value, dict):
            out.update({str(k): int(v) for k, v in value.items() if int(v)})
    rejected = getattr(node, "rejected", 0)
    if isinstance(rejected, int) and rejected:
        out["rejected"] = rejected
    return out


def _unended_suspend(ekf: Any, unit: ReplayResult) -> str:
    """A problem line when the replay ended inside a SID suspend (else "").

    With no reacquisition fix there is no θ_reacq: the suspend cannot be back-corrected
    and only the gyro-only history exists for it.
    """
    filt = getattr(ekf, "filter", None)
    if not getattr(filt, "_in_suspend", False):
        return ""
    start = getattr(filt, "_suspend_start", None)
    since = f" (started at t={start} ns)" if isinstance(start, int) else ""
    return (
        f"{unit.bags[-1]}: the bag ends inside a SID suspend{since}: no reacquisition fix, "
        "so that suspend has no theta_reacq and no corrected attitude"
    )


def _last_rejection(node: Any) -> str:
    """The last rejection a node described (topic, seq and reason), or ""."""
    text = getattr(node, "last_problem", None)
    if isinstance(text, str) and text:
        return text
    bad = getattr(node, "_last_bad", None)
    detail = getattr(bad, "detail", None)
    return detail if isinstance(detail, str) else ""


def _node_command(name: str, unit: ReplayResult, args: argparse.Namespace) -> list[str]:
    """``gnc-replay node NAME`` with the run's parameters (and its checkpoint directory)."""
    cmd = [sys.executable, "-m", "gnc_replay.cli", "node", name, "--executor", args.executor]
    if args.network:
        cmd.append("--network")
    cmd.append("--ros-args")
    params = _downstream_overrides(name, unit.out)
    values = {p.name: p.value for p in params}
    if name in CHECKPOINTED:
        values["checkpoint_path"] = str(unit.out / "checkpoints" / name)
    for key, value in values.items():
        text = str(value).lower() if isinstance(value, bool) else value
        cmd += ["-p", f"{key}:={text}"]
    return cmd


#: Nodes that checkpoint their state in --processes mode (and resume when restarted).
CHECKPOINTED = ("ekf", "reacquisition")
#: How long a restarted node may take to come back before the run gives up on it, s.
RESTART_TIMEOUT_S = 60.0


def _exit_text(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def _replay_processes(unit: ReplayResult, args: argparse.Namespace, domain_id: int) -> None:
    """Each node and the player in a process of its own, supervised.

    A node process that dies is restarted (at most ``--restarts`` times) and resumes from
    its checkpoint; under ``--max`` the player waits for it meanwhile (its window is
    full) and skips what the dead node never processed when it comes back, so the run
    goes on and the accounting reports the loss. A player that dies ends the replay: the
    nodes flush what they have (partial products) and the run exits 3.
    """
    import json
    import os
    import subprocess

    import rclpy
    from gnc_msgs.msg import PlaybackState
    from rclpy.context import Context
    from rclpy.node import Node

    from gnc_replay.io import checkpoint
    from gnc_replay.nodes.common import without_type_description
    from gnc_replay.nodes.player import STATE_QOS

    for name in CHECKPOINTED:  # a replay starts from nothing: an older run's state must go
        checkpoint.CheckpointStore(unit.out / "checkpoints" / name, name).clear()
    env = dict(
        os.environ,
        GNC_REPLAY_DOMAIN_ID=str(domain_id),
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"],
    )
    commands = {name: _node_command(name, unit, args) for name in PIPELINE}
    children = {name: subprocess.Popen(cmd, env=env) for name, cmd in commands.items()}
    displays = {  # not supervised: they take no part in the products
        name: subprocess.Popen(
            [sys.executable, "-m", "gnc_replay.cli", "node", name, "--executor", args.executor]
            + (["--network"] if args.network else [])
            + ["--ros-args"]
            + [a for p in overrides for a in ("-p", f"{p.name}:={p.value}")],
            env=env,
        )
        for name, overrides in _extras(args).items()
    }
    restarts = dict.fromkeys(PIPELINE, 0)
    result_path = unit.out / "checkpoints" / "player.json"
    result_path.unlink(missing_ok=True)
    spec = {
        "parameters": {p.name: p.value for p in _player_overrides(unit.bags, args, len(PIPELINE))},
        "executor": args.executor,
        "domain_id": domain_id,
        "acks": True,  # the nodes ack in every mode: the player process does the accounting
        "network": bool(args.network),
        "result": str(result_path),
    }
    player = subprocess.Popen(
        [sys.executable, "-m", "gnc_replay.graph", "player", json.dumps(spec)], env=env
    )
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    executor = _executor(args.executor, context)
    monitor = Node("_run_monitor", context=context, parameter_overrides=without_type_description())
    position = {"ns": 0}

    def on_state(msg: Any) -> None:
        position["ns"] = int(msg.position.sec) * 1_000_000_000 + int(msg.position.nanosec)

    monitor.create_subscription(PlaybackState, "/player/state", on_state, STATE_QOS)
    executor.add_node(monitor)
    started = time.monotonic()
    stopping = False
    try:
        while player.poll() is None:
            executor.spin_once(timeout_sec=0.1)
            for name, child in list(children.items()):
                code = child.poll()
                if code is None or stopping:
                    continue
                at = f"bag time {position['ns'] / 1e9:.3f} s"
                if restarts[name] < args.restarts:
                    restarts[name] += 1
                    line = (
                        f"node process {name} died ({_exit_text(code)}) at {at}; restarted "
                        f"({restarts[name]} of {args.restarts})"
                        + (" from its checkpoint" if name in CHECKPOINTED else " from nothing")
                    )
                    print(f"gnc-replay run: {unit.name}: {line}", file=sys.stderr)
                    unit.problems.append(line)
                    unit.interruptions.append(
                        {"node": name, "exit": _exit_text(code), "bag_time_ns": position["ns"]}
                    )
                    children[name] = subprocess.Popen(commands[name], env=env)
                else:
                    line = (
                        f"node process {name} died ({_exit_text(code)}) at {at}; not restarted "
                        f"(--restarts {args.restarts}): the replay stopped there"
                    )
                    print(f"gnc-replay run: {unit.name}: {line}", file=sys.stderr)
                    unit.problems.append(line)
                    stopping = True
                    player.send_signal(signal.SIGINT)  # it stops, counts what was lost
        unit.wall_s = time.monotonic() - started
        _spin_for(executor, 1.0)
        try:
            result = json.loads(result_path.read_text())
        except (OSError, ValueError):
            result = None
        if result is None:
            line = (
                f"the player process died mid-bag ({_exit_text(player.returncode)}) at bag "
                f"time {position['ns'] / 1e9:.3f} s: the products are partial (each node "
                "flushed what it had; a suspend not ended has suspend_ended false)"
            )
            print(f"gnc-replay run: {unit.name}: {line}", file=sys.stderr)
            unit.problems.append(line)
            unit.interruptions.append(
                {
                    "node": "player",
                    "exit": _exit_text(player.returncode),
                    "bag_time_ns": position["ns"],
                }
            )
            unit.sent = 1  # messages went out (how many is unknown): products, not "nothing"
        else:
            unit.sent = int(result["sent"])
            unit.damaged = bool(result["damaged"])
            unit.problems += [str(x) for x in result["problems"]]
            unit.bag_span_s = float(result["bag_span_s"])
            unit.wall_s = float(result["wall_s"])
            unit.wait_s = float(result.get("wait_s", 0.0))
            for r in result.get("rejoins", []):
                unit.interruptions.append({"node": r["node"].lstrip("/"), "rejoin": r})
    finally:
        if player.poll() is None:
            player.send_signal(signal.SIGINT)
        for _, child in children.items():  # SIGINT: each node flushes its products, then exits
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
        for child in displays.values():
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
        for name, child in [("player", player), *children.items(), *displays.items()]:
            try:
                child.wait(timeout=120)
            except subprocess.TimeoutExpired:
                child.kill()
                unit.problems.append(f"node process {name} did not stop; killed")
        executor.remove_node(monitor)
        monitor.destroy_node()
        executor.shutdown()
        if context.ok():
            rclpy.shutdown(context=context)
    unit.problems += _resume_gaps(unit)


def _resume_gaps(unit: ReplayResult) -> list[str]:
    """What each restarted node lost: [checkpoint, resume] bag-time gaps (also in the manifest)."""
    from gnc_replay.io import checkpoint

    lines = []
    for name in CHECKPOINTED:
        store = checkpoint.CheckpointStore(unit.out / "checkpoints" / name, name)
        for r in store.resumes():
            unit.interruptions.append(
                {"node": name, "lost_from_ns": r.checkpoint_ns, "lost_to_ns": r.resume_ns}
            )
            lines.append(
                f"{name} resumed from its checkpoint: bag time [{r.checkpoint_ns / 1e9:.3f}, "
                f"{r.resume_ns / 1e9:.3f}] s ({(r.resume_ns - r.checkpoint_ns) / 1e9:.1f} s) "
                "not processed by it"
            )
    return lines


def player_process(spec_json: str) -> int:
    """The player of ``run --processes`` in its own process (``python -m gnc_replay.graph
    player SPEC``): plays, waits for the final acks, writes its outcome to ``result``."""
    import json

    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from gnc_replay import rosenv
    from gnc_replay.io.checkpoint import atomic_write

    spec = json.loads(spec_json)
    rosenv.configure(network=bool(spec["network"]) or None, domain_id=int(spec["domain_id"]))
    rclpy.init(domain_id=int(spec["domain_id"]), signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    executor = _executor(str(spec["executor"]), None)
    overrides = [Parameter(k, value=v) for k, v in spec["parameters"].items()]
    player = node_class("player")(parameter_overrides=overrides)
    executor.add_node(player)
    problems: list[str] = []
    try:
        started = time.monotonic()
        while not player.done.is_set() and not stop.is_set():
            spin_until(executor, player, player.finished, stop)  # returns on SIGINT/SIGTERM
        if stop.is_set() and not player.done.is_set():
            problems.append("the player was stopped before the end of the bag")
        if spec["acks"]:
            problems += _accounting(player, executor)
        wall, wait = _replay_times(player, started)
        _spin_for(executor, 0.5)
        result = {
            "sent": int(player.messages_sent),
            "damaged": bool(player.damaged),
            "problems": problems + _damage(player),
            "bag_span_s": sum(s.duration_ns for s in player.segments) / 1e9,
            "wall_s": wall,
            "wait_s": wait,
            "rejoins": list(getattr(player, "rejoins", [])),
        }
        path = Path(spec["result"])
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, (json.dumps(result, indent=1) + "\n").encode())
    finally:
        executor.remove_node(player)
        player.destroy_node()
        executor.shutdown()
        rclpy.utilities.try_shutdown()
    return 0


def run(args: argparse.Namespace) -> int:
    """``gnc-replay run``: replay each bag through the graph, write products and summary."""
    from gnc_replay import heap, report, rosenv
    from gnc_replay.io import products

    env = rosenv.configure(network=args.network or None)
    bags = [Path(b) for b in args.bags] or default_bags()
    missing = [b for b in bags if not b.exists()]
    if missing:
        raise ConfigError(f"no such bag: {', '.join(map(str, missing))}")
    qos_path = getattr(args, "qos_profile_overrides_path", None)
    if qos_path is not None and not Path(qos_path).is_file():
        raise ConfigError(f"no such QoS overrides file: {qos_path}")
    out_root = Path(args.output)
    products.check_writable(out_root)
    units = (
        [ReplayResult("merged", bags, out_root / "merged")]
        if args.merge
        else [
            ReplayResult(
                b.stem if b.is_file() else b.name,
                [b],
                out_root / (b.stem if b.is_file() else b.name),
            )
            for b in bags
        ]
    )
    summaries = []
    exit_code = 0
    for unit in units:
        products.check_writable(unit.out)
        for sub in ("attitude", "dv", "plots", "checkpoints"):  # this run's only (no resume)
            old = unit.out / sub
            if old.is_dir():
                for f in old.iterdir():
                    if f.is_file():
                        f.unlink()
        print(f"== {unit.name}: {', '.join(map(str, unit.bags))} -> {unit.out}", file=sys.stderr)
        try:
            (_replay_processes if args.processes else _replay_in_process)(unit, args, env.domain_id)
        except GncReplayError as exc:
            unit.problems.append(str(exc))
        # The replay's nodes are cyclic garbage now (callbacks hold their node), with all
        # they held: collected here, the summary reuses their memory instead of adding its
        # own on top (one pass's peak, and the allocator arenas it leaves, stay lower).
        heap.release()
        t0 = time.monotonic()
        try:
            summary = report.summarize(unit.name, unit.bags[0], unit.out, plots=not args.no_plots)
        except GncReplayError as exc:
            summary = report.BagSummary(unit.name, str(unit.bags[0]), problems=[str(exc)])
        # The input's own damage first (it is what the last stderr line names), then what
        # the nodes rejected, then what the summary could not do.
        summary.problems = (
            unit.problems
            + [f"{k}: {v}" for k, v in sorted(unit.rejected.items())]
            + unit.details
            + summary.problems
        )
        manifest = products.Manifest(
            config={
                "mode": "processes" if args.processes else "in-process",
                "executor": args.executor,
                "rate": args.rate or "max",
                "domain_id": env.domain_id,
                "merge": bool(args.merge),
                "qos_overrides": None if qos_path is None else str(qos_path),
            },
            products=summary.products,
            skipped=summary.problems,
            interruptions=unit.interruptions,
            timings={
                "replay_wall": unit.wall_s,
                "ackers_wait": unit.wait_s,
                "bag_span": unit.bag_span_s,
                "summary": time.monotonic() - t0,
            },
        )
        for b in unit.bags:
            manifest.add_input(b)
        if qos_path is not None:
            manifest.add_input(Path(qos_path))
        for cfg in sorted((REPO / "config").glob("*.yaml")):
            manifest.add_input(cfg)
        manifest.write(unit.out / "manifest.json")
        products.write_json(
            unit.out / "summary.json",
            {"summary": summary.as_dict(), "manifest": str(unit.out / "manifest.json")},
        )
        summaries.append(summary)
        heap.release()  # this bag's DDS threads and arrays are gone: give their pages back
        speed = unit.bag_span_s / unit.wall_s if unit.wall_s > 0 else float("nan")
        print(
            f"   {unit.sent} messages in {unit.wall_s:.1f} s ({speed:.0f}x real time)"
            + (f" after {unit.wait_s:.1f} s waiting for the nodes" if unit.wait_s >= 0.05 else ""),
            file=sys.stderr,
        )
        if not unit.sent and not summary.suspends and not summary.dv_events:
            exit_code = max(exit_code, 1)
        elif unit.damaged or unit.problems or unit.rejected:
            exit_code = 3 if exit_code != 1 else 1
    products.write_json(out_root / "summary.json", {"bags": [s.as_dict() for s in summaries]})
    print(report.format_tables(summaries))
    print(f"\nproducts: {out_root}/ (summary.json, manifest.json, attitude/, dv/, plots/)")
    if exit_code == 3:
        unit, first = next(
            (u, p) for u, s in zip(units, summaries, strict=True) for p in s.problems
        )
        where = "" if str(unit.bags[0]) in first else f"{unit.bags[0]}: "
        node = first.split(".", 1)[0]
        more = next((d for d in unit.details if d.startswith(node + " ")), "")
        print(
            f"gnc-replay run: input damaged or partial: {where}{first}"
            + (f" ({more})" if more else ""),
            file=sys.stderr,
        )
    elif exit_code == 1:
        empty = [str(u.bags[0]) for u in units if not u.sent]
        why = next(
            (p for u in units for p in u.problems),
            "no message could be replayed (the bag is empty or unreadable)",
        )
        print(
            "gnc-replay run: nothing useful could be produced from "
            f"{', '.join(empty) or 'the input'}: {why}",
            file=sys.stderr,
        )
    return exit_code


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "player":
        sys.exit(player_process(sys.argv[2]))
    print("usage: python -m gnc_replay.graph player SPEC_JSON (internal)", file=sys.stderr)
    sys.exit(2)
