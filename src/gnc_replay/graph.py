"""The composed graph: player → EKF → reacquisition → ΔV, in one process or one each.

``gnc-replay node NAME`` starts one node alone (the ``ros2 run`` stand-in);
``gnc-replay run`` replays bags through the whole graph and writes the products.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
from dataclasses import dataclass
from typing import Any

from gnc_replay.errors import ConfigError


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
            "gnc_replay.nodes.dashboard",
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
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    cls = node_class(args.name)
    ros_args = list(getattr(args, "ros_args", []) or [])
    rclpy.init(args=[sys.argv[0], *ros_args], domain_id=env.domain_id)
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = None
    executor = SingleThreadedExecutor()
    try:
        node = cls()
        executor.add_node(node)
        print(
            f"gnc-replay node {args.name}: domain {env.domain_id}, discovery {env.discovery_range}",
            file=sys.stderr,
        )
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            finalize = getattr(node, "finalize", None)
            if callable(finalize):
                finalize()
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return 0
