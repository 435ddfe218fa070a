"""``gnc-replay play``: the command line of the player (rosbag2's names where they exist)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from gnc_replay.errors import BagError, ConfigError
from gnc_replay.io.bag import is_damage
from gnc_replay.nodes.common import events_executor
from gnc_replay.nodes.player.clock import NS_PER_S
from gnc_replay.nodes.player.node import PlayerNode


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gnc-replay play`` (rosbag2 names where they exist)."""
    a = parser.add_argument
    a("bags", nargs="*", help="bag directories or bare .mcap/.db3 files")
    a("-i", "--input", action="append", default=[], help="another bag (repeatable)")
    a("-r", "--rate", type=float, help="playback rate (default 1)")
    a("--clock", nargs="?", type=float, const=40.0, help="publish /clock at HZ (default 40)")
    a("-l", "--loop", action="store_true", default=None, help="loop playback")
    a("--start-offset", type=float, help="start this many s into the bag")
    a("--playback-duration", type=float, help="play this many s of bag time")
    a("--playback-until-sec", type=float, help="stop after this bag time (POSIX s)")
    a("--playback-until-nsec", type=int, help="stop after this bag time (POSIX ns)")
    a("--start-paused", action="store_true", default=None, help="start paused")
    a("-d", "--delay", type=float, help="wait this many s before playing")
    a("--topics", nargs="+", help="play only these topics")
    a("--exclude-topics", nargs="+", help="skip these topics")
    a("-e", "--regex", help="play only topics matching this regular expression")
    a("-x", "--exclude-regex", help="skip topics matching this regular expression")
    a("-m", "--remap", nargs="+", help="remap topics: from:=to ...")
    a("--qos-profile-overrides-path", help="YAML file of per-topic QoS overrides")
    a("--merge", action="store_true", default=None, help="merge several bags in time order")
    a("--max", action="store_true", default=None, help="as fast as acks allow, losslessly")
    a("--max-in-flight", type=int, help="--max: unacknowledged messages per topic (64)")
    a("--ackers", type=int, help="--max: ackers to wait for (1)")
    a(
        "--ack-stall-timeout",
        type=float,
        help="--max: leave out an acker stuck this many s (30; 0: wait forever)",
    )
    a(
        "--wait-for-ackers",
        action="store_true",
        default=None,
        help="wait for the ackers without --max too",
    )
    a("--wait-for-subscribers", type=int, help="wait until each topic has N subscribers")
    a("--read-ahead-queue-size", type=int, help="read-ahead queue, batches")
    a("--no-progress", action="store_true", help="no progress line")
    a("--executor", choices=("events", "single"), default="events", help="rclpy executor")
    a(
        "--network",
        action="store_true",
        help="use the real network (see README, Network); the domain is ROS_DOMAIN_ID's "
        "(0 when unset) either way",
    )
    a("--ros-args", nargs=argparse.REMAINDER, dest="ros_args_tail", help="ROS arguments")


def _overrides(args: argparse.Namespace) -> list[Parameter]:
    values: dict[str, Any] = {}
    bags = [*args.bags, *args.input]
    if bags:
        values["bags"] = bags
    simple = {
        "rate": "rate",
        "clock": "clock_hz",
        "loop": "loop",
        "start_offset": "start_offset",
        "playback_duration": "playback_duration",
        "start_paused": "start_paused",
        "delay": "delay",
        "regex": "regex",
        "exclude_regex": "exclude_regex",
        "qos_profile_overrides_path": "qos_overrides_path",
        "merge": "merge",
        "max": "max",
        "max_in_flight": "max_in_flight",
        "ackers": "ackers",
        "wait_for_ackers": "wait_for_ackers",
        "ack_stall_timeout": "ack_stall_timeout",
        "wait_for_subscribers": "wait_for_subscribers",
        "read_ahead_queue_size": "read_ahead_batches",
    }
    for arg, param in simple.items():
        value = getattr(args, arg)
        if value is not None:
            values[param] = value
    for arg in ("topics", "exclude_topics", "remap"):
        if getattr(args, arg):
            values[arg] = list(getattr(args, arg))
    if args.playback_until_nsec is not None:
        values["playback_until_ns"] = int(args.playback_until_nsec)
    elif args.playback_until_sec is not None:
        values["playback_until_ns"] = round(args.playback_until_sec * NS_PER_S)
    if args.no_progress:
        values["progress"] = False
    return [Parameter(k, value=v) for k, v in values.items()]


def exit_code(player: PlayerNode) -> int:
    """0 clean, 3 damaged or partial input, 1 nothing played."""
    if player.messages_sent == 0:
        return 1
    return 3 if player.damaged else 0


def run(args: argparse.Namespace) -> int:
    """``gnc-replay play``: play until finished or stopped; return the exit code."""
    import rclpy
    from rclpy.utilities import ok

    from gnc_replay import rosenv

    env = rosenv.configure(network=True if args.network else None, private=False)
    print(f"gnc-replay play: {env.describe()}", file=sys.stderr)
    ros_args = list(getattr(args, "ros_args", None) or [])
    tail = getattr(args, "ros_args_tail", None)
    if tail is not None:
        ros_args = ["--ros-args", *tail, *ros_args]
    elif ros_args and "--ros-args" not in ros_args:
        print(f"gnc-replay play: unrecognized arguments: {' '.join(ros_args)}", file=sys.stderr)
        return 2
    rclpy.init(args=["gnc-replay", *ros_args])
    player: PlayerNode | None = None
    executor: Any = None
    try:
        try:
            player = PlayerNode(parameter_overrides=_overrides(args))
        except ConfigError as exc:
            print(f"gnc-replay play: {exc}", file=sys.stderr)
            return 2
        except BagError as exc:
            print(f"gnc-replay play: {exc}", file=sys.stderr)
            return 1
        events = args.executor == "events"
        executor = events_executor(None) if events else SingleThreadedExecutor()
        executor.add_node(player)
        while not player.done.is_set():
            executor.spin_once(timeout_sec=0.1)
        code = exit_code(player)
        damage = [p for p in player.problems if is_damage(p)]
        if code == 1:
            reason = str(damage[0]) if damage else "no message selected or readable"
            print(f"gnc-replay play: nothing played: {reason}", file=sys.stderr)
        elif code == 3:
            print(
                f"gnc-replay play: input damaged or partial ({len(damage)} problem(s)); "
                f"first: {damage[0]}",
                file=sys.stderr,
            )
        return code
    finally:
        if executor is not None and player is not None:
            executor.remove_node(player)
        if player is not None:
            player.destroy_node()
        if executor is not None:
            executor.shutdown()
        if ok():
            rclpy.shutdown()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gnc_replay.nodes.player BAG ...`` (same as ``gnc-replay play``)."""
    from gnc_replay.cli import main as cli_main

    return cli_main(["play", *(sys.argv[1:] if argv is None else argv)])
