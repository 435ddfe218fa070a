"""What every node of the graph shares: QoS profiles, sim time from config, ``main()``."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Sequence
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def sensor_qos(depth: int) -> QoSProfile:
    """Reliable, keep-last ``depth``, volatile: a sensor or estimate stream."""
    return QoSProfile(
        depth=depth,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def event_qos(depth: int) -> QoSProfile:
    """Reliable, keep-last ``depth``, transient local: rare events late joiners still get."""
    return QoSProfile(
        depth=depth,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


TYPE_DESCRIPTION_SERVICE = "start_type_description_service"


def without_type_description(overrides: Sequence[Parameter] | None = None) -> list[Parameter]:
    """``overrides`` plus ``start_type_description_service: false``, unless they set it.

    For nodes a long-lived process creates again and again (the in-process graph makes its
    nodes anew for every bag; the player's hidden flow node; the run monitor). The rclpy of
    the Jazzy wheels never finalizes a node's ``~/get_type_description`` service (REP 2011):
    its rcl and rmw state, ~1.1 KiB per node, stays allocated after ``destroy_node``
    (measured with ``bench/bench_leaks.py``). A node started once (``gnc-replay node``)
    keeps the service. Read-only in rclpy: it must be given when the node is created.
    """
    given = list(overrides or [])
    if any(p.name == TYPE_DESCRIPTION_SERVICE for p in given):
        return given
    return [*given, Parameter(TYPE_DESCRIPTION_SERVICE, value=False)]


def use_sim_time_from_config(node: Node, defaults: dict[str, Any], kwargs: dict[str, Any]) -> None:
    """Take ``use_sim_time`` from the node's config unless the caller or the CLI set it."""
    if "use_sim_time" not in defaults:
        return
    given = {p.name for p in kwargs.get("parameter_overrides", []) or []}
    given |= set(getattr(node, "_parameter_overrides", {}) or {})
    if "use_sim_time" in given:
        return
    node.set_parameters([Parameter("use_sim_time", value=bool(defaults["use_sim_time"]))])


def main_for(name: str, args: Sequence[str] | None = None) -> int:
    """``python -m gnc_replay.nodes.<name>``: the same as ``gnc-replay node <name>``."""
    from gnc_replay.cli import main

    return main(["node", name, *(sys.argv[1:] if args is None else args)])


def events_executor(context: Any) -> Any:
    """rclpy's EventsExecutor on ``context``.

    It enables faulthandler on ``sys.stderr``, which needs a real file descriptor (not a
    capture object), so it is created with the process's own stderr in place.
    """
    from rclpy.experimental.events_executor import EventsExecutor

    with contextlib.redirect_stderr(sys.__stderr__ or sys.stderr):
        return EventsExecutor(context=context)
