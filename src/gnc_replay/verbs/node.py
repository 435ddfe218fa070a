"""``gnc-replay node NAME``: start one node alone (the ``ros2 run`` stand-in)."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading

from gnc_replay import rosenv
from gnc_replay.errors import ConfigError, PortInUseError
from gnc_replay.graph.registry import NODES, node_class

#: Wall time a stopping node still spins before its flush, s: takes what its upstream
#: nodes sent as they stopped (``run --processes`` stops them first), a few ms' worth.
DRAIN_S = 0.2


def _write_outcome(path: str, rejected: dict[str, int], last: str) -> None:
    """The node's rejections as JSON at ``path`` (written whole: a temporary file renamed)."""
    tmp = f"{path}.tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump({"rejected": rejected, "last": last}, fh)
    os.replace(tmp, path)


def add_arguments(parser: argparse.ArgumentParser) -> None:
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
        "(default: loopback only; the domain is ROS_DOMAIN_ID's, 0 when unset)",
    )
    parser.add_argument(
        "--outcome",
        metavar="FILE",
        help="at exit, write the node's rejections (counts by kind, the last one described) "
        "to FILE as JSON (run --processes reads them)",
    )
    parser.epilog = (
        "Everything from --ros-args on goes to ROS (--ros-args -p key:=value). "
        "gnc-replay node NAME --help lists NAME's parameters."
    )
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    for action in parser._actions:  # argparse's own -h: this one lists NAME's parameters too
        if isinstance(action, argparse._HelpAction):
            action.__class__ = _NodeHelp
            action.help = "show this help (after NAME: also NAME's parameters) and exit"


class _NodeHelp(argparse._HelpAction):
    """``--help``: the verb's help, and after ``NAME`` that node's parameters (name, type,
    allowed values, meaning: :func:`gnc_replay.graph.node_params.describe`)."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: object,
        option_string: str | None = None,
    ) -> None:
        name = getattr(namespace, "name", None)
        if name:
            from gnc_replay.graph import node_params

            lines = node_params.describe(str(name))
            parser.epilog = (
                f"{parser.epilog}\n\nparameters of {name} (set with --ros-args -p NAME:=VALUE; "
                f"defaults: config/<node>.yaml):\n" + "\n".join(lines)
            )
        parser.print_help()
        parser.exit()


def main(args: argparse.Namespace) -> int:
    """Start one node and spin it until Ctrl-C / SIGTERM / SIGHUP; shut down cleanly (exit 0).

    Started by ``run --processes``, it also ends when the run goes
    (:func:`gnc_replay.graph.signals.watch_parent`).
    """
    from gnc_replay.graph.signals import STOP_SIGNALS, watch_parent

    watch_parent()
    env = rosenv.configure(network=args.network or None, private=False)
    import rclpy  # after configure, and not for --help (see gnc_replay.verbs)
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from gnc_replay.graph import spin
    from gnc_replay.nodes.protocol import as_graph_node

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
    for signum in STOP_SIGNALS:
        signal.signal(signum, lambda *_: stop.set())
    node = None
    executor = spin.executor(args.executor, None)
    try:
        try:
            node = cls()
        except PortInUseError as exc:  # a display's port is taken
            taken = exc.for_options("--ros-args -p port:=0", "-p port:=PORT")
            print(f"gnc-replay node {args.name}: {taken}", file=sys.stderr)
            return 2
        except ConfigError as exc:  # a bad parameter is a usage error, as for play
            print(f"gnc-replay node {args.name}: {exc}", file=sys.stderr)
            return 2
        executor.add_node(node)
        print(f"gnc-replay node {args.name}: {env.describe()}", file=sys.stderr)
        failures: dict[str, int] = {}
        while not stop.is_set() and rclpy.utilities.ok():
            try:
                spin.spin_until(executor, node, stop=stop)  # returns on SIGINT/SIGTERM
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
            view = as_graph_node(node)
            if rclpy.utilities.ok():  # what upstream nodes sent before they stopped first
                spin.spin_for(executor, DRAIN_S)
            view.flush()
            if args.outcome:
                _write_outcome(args.outcome, view.rejections(), view.last_rejection())
            for _ in range(5):  # let the last messages leave
                executor.spin_once(timeout_sec=0.02)
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.utilities.try_shutdown()
    return 0
