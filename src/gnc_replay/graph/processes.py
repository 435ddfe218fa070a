"""``gnc-replay run --processes``: the player and each node in a process of its own.

A :class:`Supervisor` starts the node processes (``gnc-replay node NAME``), watches them
and restarts one that dies from its checkpoint; the player runs in a process of its own
(``python -m gnc_replay.graph.processes player SPEC``) and hands its
:class:`~gnc_replay.graph.outcome.ReplayOutcome` back as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import rclpy
from gnc_msgs.msg import PlaybackState
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from gnc_replay import rosenv
from gnc_replay.graph import outcome, settings, spin
from gnc_replay.graph.outcome import Ledger, ReplayOutcome, ReplayUnit
from gnc_replay.graph.registry import node_class
from gnc_replay.graph.settings import CHECKPOINTED, PIPELINE
from gnc_replay.graph.signals import STOP_SIGNALS, Interrupt, Lifeline, watch_parent
from gnc_replay.io import checkpoint
from gnc_replay.nodes.common import without_type_description
from gnc_replay.nodes.player import STATE_QOS

#: The pipeline node the others take estimates and events from: stopped before them.
UPSTREAM = PIPELINE[0]


def exit_text(code: int) -> str:
    """How a process ended: ``exit code N`` or ``killed by SIGNAME``."""
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def node_command(
    name: str, args: argparse.Namespace, params: list[Parameter], outcome: Path | None = None
) -> list[str]:
    """``gnc-replay node NAME`` with the run's executor, network and parameters (and the
    file its rejections go to at exit)."""
    cmd = [sys.executable, "-m", "gnc_replay.cli", "node", name, "--executor", args.executor]
    if args.network:
        cmd.append("--network")
    if outcome is not None:
        cmd += ["--outcome", str(outcome)]
    cmd.append("--ros-args")
    for p in params:
        cmd += ["-p", f"{p.name}:={_ros_value(p.value)}"]
    return cmd


def _ros_value(value: Any) -> str:
    """``value`` as ROS reads a ``-p`` value (YAML): a string quoted, so that one which
    looks like a number or a boolean stays a string."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_ros_value(v) for v in value) + "]"
    return str(value)


def _pipeline_command(
    name: str, unit: ReplayUnit, args: argparse.Namespace, resume: bool = False
) -> list[str]:
    """A pipeline node's command, with its checkpoint directory when it checkpoints.

    Its checkpoints carry the run's id; it resumes from one only when ``resume`` (a
    restart), and only from one of this run.
    """
    params = settings.downstream_overrides(name, unit.out, unit.bags)
    if name in CHECKPOINTED:
        params += [
            Parameter("checkpoint_path", value=str(unit.out / "checkpoints" / name)),
            Parameter("checkpoint_run_id", value=unit.run_id),
            Parameter("checkpoint_resume", value=resume),
        ]
    params += settings.user_overrides(args, name)
    return node_command(name, args, params, outcome_path(unit, name))


def outcome_path(unit: ReplayUnit, name: str) -> Path:
    """Where the node process ``name`` writes its rejections at exit."""
    return unit.out / "checkpoints" / f"{name}.outcome.json"


def node_rejections(unit: ReplayUnit) -> tuple[dict[str, int], tuple[str, ...]]:
    """The pipeline nodes' rejections by ``node.kind`` and their last ones described, as
    the in-process graph collects them (a node that wrote no outcome: nothing)."""
    rejected: dict[str, int] = {}
    details: list[str] = []
    for name in PIPELINE:
        try:
            doc = json.loads(outcome_path(unit, name).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        counts = {str(k): int(v) for k, v in dict(doc.get("rejected", {})).items()}
        rejected.update({f"{name}.{k}": v for k, v in counts.items() if v})
        if counts and doc.get("last"):
            details.append(f"{name} last rejected {doc['last']}")
    return rejected, tuple(details)


class Supervisor:
    """Starts, watches and restarts the processes of one replay, then stops them.

    A pipeline node process that dies is restarted (at most ``--restarts`` times; it
    resumes from its checkpoint); one more death stops the replay. The display nodes are
    started and stopped but not watched: they take no part in the products. Each child
    runs in a session of its own (a terminal's Ctrl-C reaches the run alone, which stops
    the children in order: no child's exit is then mistaken for a death) and watches the
    run's :class:`~gnc_replay.graph.signals.Lifeline` (it ends when the run goes).

    Args:
        unit: the replay unit.
        args: the ``run`` arguments.
        env: the processes' environment.
        ledger: where restarts and deaths are recorded.
    """

    def __init__(
        self, unit: ReplayUnit, args: argparse.Namespace, env: dict[str, str], ledger: Ledger
    ) -> None:
        self.env = env
        self.ledger = ledger
        self.limit = int(args.restarts)
        self.commands = {name: _pipeline_command(name, unit, args) for name in PIPELINE}
        self.restart_commands = {
            name: _pipeline_command(name, unit, args, resume=True) for name in PIPELINE
        }
        self.lifeline = Lifeline()
        self.display_commands = {
            name: node_command(name, args, overrides)
            for name, overrides in settings.extras(args).items()
        }
        self.children: dict[str, subprocess.Popen[bytes]] = {}
        self.displays: dict[str, subprocess.Popen[bytes]] = {}
        self.player: subprocess.Popen[bytes] | None = None
        self.restarts = dict.fromkeys(PIPELINE, 0)
        self.stopping = False

    def start(self, player_command: list[str]) -> subprocess.Popen[bytes]:
        """Start the nodes, the displays and then the player; returns the player."""
        self.children = {name: self._popen(cmd) for name, cmd in self.commands.items()}
        self.displays = {name: self._popen(cmd) for name, cmd in self.display_commands.items()}
        self.player = self._popen(player_command)
        return self.player

    def watch(self, bag_time_ns: int) -> None:
        """Restart a node process that died; one too many stops the player (SIGINT)."""
        if self.stopping:
            return
        for name, child in list(self.children.items()):
            code = child.poll()
            if code is None:
                continue
            at = f"bag time {bag_time_ns / 1e9:.3f} s"
            if self.restarts[name] >= self.limit:
                self.ledger.note(
                    f"node process {name} died ({exit_text(code)}) at {at}; not restarted "
                    f"(--restarts {self.limit}): the replay stopped there"
                )
                self.stopping = True
                assert self.player is not None
                self.player.send_signal(signal.SIGINT)  # it stops, counts what was lost
                return
            self.restarts[name] += 1
            self.ledger.note(
                f"node process {name} died ({exit_text(code)}) at {at}; restarted "
                f"({self.restarts[name]} of {self.limit})"
                + (" from its checkpoint" if name in CHECKPOINTED else " from nothing")
            )
            self.ledger.interruptions.append(
                {"node": name, "exit": exit_text(code), "bag_time_ns": bag_time_ns}
            )
            self.children[name] = self._popen(self.restart_commands[name])

    def stop(self) -> None:
        """SIGINT to every process still running (each node flushes its products), upstream
        first as in one process: the player and the EKF, whose flush sends its last
        estimates (those it held for ordering, a pending /attitude/history chunk) and
        reacquisitions, have exited before the nodes taking them flush; then the other
        nodes and the displays together. Each stage is waited for (up to 120 s a process,
        then killed)."""
        upstream = [*([("player", self.player)] if self.player is not None else [])]
        upstream += [(n, c) for n, c in self.children.items() if n == UPSTREAM]
        rest = [(n, c) for n, c in self.children.items() if n != UPSTREAM]
        for stage in (upstream, [*rest, *self.displays.items()]):
            for _, child in stage:
                if child.poll() is None:
                    child.send_signal(signal.SIGINT)
            for name, child in stage:
                try:
                    child.wait(timeout=120)
                except subprocess.TimeoutExpired:
                    child.kill()
                    self.ledger.note(f"node process {name} did not stop; killed", loud=False)

    def _popen(self, cmd: list[str]) -> subprocess.Popen[bytes]:
        return subprocess.Popen(
            cmd,
            env={**self.env, **self.lifeline.env()},
            pass_fds=(self.lifeline.read_fd,),
            start_new_session=True,
        )


class _Position:
    """The player's bag time, from ``/player/state`` (for the lines about a death)."""

    def __init__(self, context: Context) -> None:
        self.ns = 0
        self.node = Node(
            "_run_monitor", context=context, parameter_overrides=without_type_description()
        )
        self.node.create_subscription(PlaybackState, "/player/state", self._on_state, STATE_QOS)

    def _on_state(self, msg: Any) -> None:
        self.ns = int(msg.position.sec) * 1_000_000_000 + int(msg.position.nanosec)


def _player_command(
    unit: ReplayUnit, args: argparse.Namespace, domain_id: int, result: Path
) -> list[str]:
    """``python -m gnc_replay.graph.processes player SPEC``: the player's command."""
    params = settings.player_overrides(list(unit.bags), args, len(PIPELINE))
    spec = {
        "parameters": {p.name: p.value for p in params},
        "executor": args.executor,
        "domain_id": domain_id,
        "acks": True,  # the nodes ack in every mode: the player process does the accounting
        "network": bool(args.network),
        "result": str(result),
    }
    return [sys.executable, "-m", "gnc_replay.graph.processes", "player", json.dumps(spec)]


def replay_processes(
    unit: ReplayUnit, args: argparse.Namespace, domain_id: int, stop: Interrupt | None = None
) -> ReplayOutcome:
    """Each node and the player in a process of its own, supervised.

    A node process that dies is restarted (at most ``--restarts`` times) and resumes from
    its checkpoint; under ``--max`` the player waits for it meanwhile (its window is
    full) and skips what the dead node never processed when it comes back, so the run
    goes on and the accounting reports the loss. A player that dies ends the replay: the
    nodes flush what they have (partial products) and the run exits 3. A signal caught
    by ``stop`` stops the player (SIGINT), then every node (each flushes).
    """
    for name in CHECKPOINTED:  # a replay starts from nothing: an older run's state must go
        checkpoint.CheckpointStore(unit.out / "checkpoints" / name, name).clear()
    env = dict(
        os.environ,
        GNC_REPLAY_DOMAIN_ID=str(domain_id),
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"],
    )
    result_path = unit.out / "checkpoints" / "player.json"
    result_path.unlink(missing_ok=True)
    for name in PIPELINE:
        outcome_path(unit, name).unlink(missing_ok=True)
    ledger = Ledger(unit.name)
    supervisor = Supervisor(unit, args, env, ledger)
    player = supervisor.start(_player_command(unit, args, domain_id, result_path))
    context = Context()
    rclpy.init(context=context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    executor = spin.executor(args.executor, context)
    position = _Position(context)
    executor.add_node(position.node)
    started = time.monotonic()
    try:
        while player.poll() is None:
            executor.spin_once(timeout_sec=0.1)
            if stop is not None and stop.event.is_set() and not supervisor.stopping:
                supervisor.stopping = True  # no child's exit is a death from here on
                player.send_signal(signal.SIGINT)
                ledger.note(outcome.interrupted_line(stop.name, position.ns))
            supervisor.watch(position.ns)
        wall_s = time.monotonic() - started
        spin.spin_for(executor, 1.0)
        played = _played(result_path)
        if played is None:
            ledger.note(
                f"the player process died mid-bag ({exit_text(player.returncode)}) at bag "
                f"time {position.ns / 1e9:.3f} s: the products are partial (each node "
                "flushed what it had; a suspend not ended has suspend_ended false)"
            )
            ledger.interruptions.append(
                {"node": "player", "exit": exit_text(player.returncode), "bag_time_ns": position.ns}
            )
            # messages went out (how many is unknown): products, not "nothing"
            played = ReplayOutcome(sent=1, wall_s=wall_s)
        else:
            ledger.problems += played.problems
            ledger.interruptions += [dict(i) for i in played.interruptions]
    finally:
        supervisor.stop()
        supervisor.lifeline.close()
        executor.remove_node(position.node)
        position.node.destroy_node()
        executor.shutdown()
        if context.ok():
            rclpy.shutdown(context=context)
    _resume_gaps(unit, ledger)
    rejected, details = node_rejections(unit)
    return ReplayOutcome(
        sent=played.sent,
        rejected=rejected,
        details=details,
        damaged=played.damaged,
        problems=tuple(ledger.problems),
        wall_s=played.wall_s,
        wait_s=played.wait_s,
        bag_span_s=played.bag_span_s,
        interruptions=tuple(ledger.interruptions),
        interrupted=stop.name if stop is not None else "",
    )


def _played(path: Path) -> ReplayOutcome | None:
    """The player process's outcome; None when it wrote none (it died)."""
    try:
        return ReplayOutcome.from_json(path.read_text())
    except (OSError, ValueError):
        return None


def _resume_gaps(unit: ReplayUnit, ledger: Ledger) -> None:
    """What each restarted node lost: [checkpoint, resume] bag-time gaps (also in the manifest)."""
    for name in CHECKPOINTED:
        store = checkpoint.CheckpointStore(unit.out / "checkpoints" / name, name)
        for r in store.resumes():
            ledger.interruptions.append(
                {"node": name, "lost_from_ns": r.checkpoint_ns, "lost_to_ns": r.resume_ns}
            )
            ledger.note(
                f"{name} resumed from its checkpoint: bag time [{r.checkpoint_ns / 1e9:.3f}, "
                f"{r.resume_ns / 1e9:.3f}] s ({(r.resume_ns - r.checkpoint_ns) / 1e9:.1f} s) "
                "not processed by it",
                loud=False,
            )


def player_process(spec_json: str) -> int:
    """The player of ``run --processes`` in its own process: plays, waits for the final
    acks, writes its :class:`ReplayOutcome` to the spec's ``result`` path."""
    watch_parent()
    spec = json.loads(spec_json)
    rosenv.configure(network=bool(spec["network"]) or None, domain_id=int(spec["domain_id"]))
    rclpy.init(domain_id=int(spec["domain_id"]), signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for signum in STOP_SIGNALS:
        signal.signal(signum, lambda *_: stop.set())
    executor = spin.executor(str(spec["executor"]), None)
    overrides = [Parameter(k, value=v) for k, v in spec["parameters"].items()]
    player = node_class("player")(parameter_overrides=overrides)
    executor.add_node(player)
    problems: list[str] = []
    try:
        started = time.monotonic()
        while not player.done.is_set() and not stop.is_set():
            spin.spin_until(executor, player, player.finished, stop)  # ends on SIGINT/SIGTERM
        if stop.is_set() and not player.done.is_set():
            problems.append("the player was stopped before the end of the bag")
        if spec["acks"]:
            problems += outcome.accounting(player, executor)
        wall_s, wait_s = outcome.replay_times(player, started)
        spin.spin_for(executor, 0.5)
        played = ReplayOutcome(
            sent=int(player.messages_sent),
            damaged=bool(player.damaged),
            problems=tuple(problems + outcome.damage(player)),
            wall_s=wall_s,
            wait_s=wait_s,
            bag_span_s=outcome.bag_span_s(player),
            interruptions=tuple(
                {"node": r["node"].lstrip("/"), "rejoin": r} for r in player.rejoins
            ),
        )
        path = Path(spec["result"])
        path.parent.mkdir(parents=True, exist_ok=True)
        checkpoint.atomic_write(path, played.to_json().encode())
    finally:
        executor.remove_node(player)
        player.destroy_node()
        executor.shutdown()
        rclpy.utilities.try_shutdown()
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "player":
        sys.exit(player_process(sys.argv[2]))
    print(
        "usage: python -m gnc_replay.graph.processes player SPEC_JSON (internal)", file=sys.stderr
    )
    sys.exit(2)
