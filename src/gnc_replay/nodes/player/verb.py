"""``gnc-replay play``: the command line of the player (rosbag2's names where they exist)."""

from __future__ import annotations

import argparse
import math
import signal
import sys
from collections.abc import Sequence
from typing import Any

from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from gnc_replay.errors import BagError, ConfigError
from gnc_replay.io.bag import is_damage
from gnc_replay.nodes.common import events_executor
from gnc_replay.nodes.player.clock import NS_PER_S
from gnc_replay.nodes.player.keyboard import KeyboardControls
from gnc_replay.nodes.player.node import PlayerNode


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gnc-replay play`` (rosbag2 names where they exist)."""
    a = parser.add_argument
    a("bags", nargs="*", help="bag directories or bare .mcap/.db3 files")
    a("-i", "--input", action="append", default=[], help="another bag (repeatable)")
    a("-r", "--rate", type=float, help="playback rate (default 1)")
    clock = parser.add_mutually_exclusive_group()
    clock.add_argument(
        "--clock",
        nargs="?",
        type=float,
        const=40.0,
        help="publish /clock at HZ (> 0; default 40); the bag's own /clock is not played",
    )
    clock.add_argument(
        "--clock-topics",
        nargs="+",
        metavar="TOPIC",
        help="publish /clock with each message of these topics, at its time",
    )
    clock.add_argument(
        "--clock-topics-all",
        action="store_true",
        default=None,
        help="publish /clock with every message, at its time",
    )
    a("-l", "--loop", action="store_true", default=None, help="loop playback")
    a("--start-offset", type=float, help="start this many s into the bag (>= 0)")
    a("--playback-duration", type=float, help="play this many s of bag time (< 0: all)")
    until = parser.add_mutually_exclusive_group()
    until.add_argument(
        "--playback-until-sec", type=float, help="stop after this bag time (POSIX s; < 0: off)"
    )
    until.add_argument(
        "--playback-until-nsec", type=int, help="stop after this bag time (POSIX ns; < 0: off)"
    )
    a("-d", "--delay", type=float, help="wait this many s before playing")
    a("--topics", nargs="+", help="play only these topics")
    a("--exclude-topics", nargs="+", help="skip these topics")
    a("--services", nargs="+", help="play only these services' recorded events")
    a("--exclude-services", nargs="+", help="skip these services' recorded events")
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
    # controls and storage, as ros2 bag play
    a("-p", "--start-paused", action="store_true", default=None, help="start paused")
    a(
        "--disable-keyboard-controls",
        action="store_true",
        help="no keyboard controls (otherwise on when stdin is a terminal)",
    )
    a(
        "-s",
        "--storage",
        choices=("sqlite3", "mcap"),
        help="storage of bare files whose name does not tell it (default: by extension)",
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
        "clock_topics_all": "clock_topics_all",
        "loop": "loop",
        "start_offset": "start_offset",
        "start_paused": "start_paused",
        "storage": "storage",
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
    for arg in (
        "topics",
        "exclude_topics",
        "services",
        "exclude_services",
        "remap",
        "clock_topics",
    ):
        if getattr(args, arg):
            values[arg] = list(getattr(args, arg))
    # As ros2 bag play: a negative duration or end time means "no limit".
    if args.playback_duration is not None and args.playback_duration >= 0:
        values["playback_duration"] = args.playback_duration
    if args.playback_until_nsec is not None and args.playback_until_nsec >= 0:
        values["playback_until_ns"] = int(args.playback_until_nsec)
    elif args.playback_until_sec is not None and args.playback_until_sec >= 0:
        values["playback_until_ns"] = round(args.playback_until_sec * NS_PER_S)
    if args.no_progress:
        values["progress"] = False
    return [Parameter(k, value=v) for k, v in values.items()]


#: Options checked before anything starts (as ``ros2 bag play`` does): name, bound, strict.
_NUMBER_CHECKS: tuple[tuple[str, str, float, bool], ...] = (
    ("rate", "-r/--rate", 0.0, True),
    ("clock", "--clock", 0.0, True),
    ("delay", "-d/--delay", 0.0, False),
    ("start_offset", "--start-offset", 0.0, False),
    ("max_in_flight", "--max-in-flight", 0.0, True),
    ("ackers", "--ackers", 0.0, False),
    ("ack_stall_timeout", "--ack-stall-timeout", 0.0, False),
    ("wait_for_subscribers", "--wait-for-subscribers", 0.0, False),
    ("read_ahead_queue_size", "--read-ahead-queue-size", 0.0, True),
)


def check_arguments(args: argparse.Namespace) -> None:
    """Range checks of the numeric options (one line each, before ROS starts).

    Raises:
        ConfigError: a number that is not finite, or out of its range.
    """
    for dest, flag, bound, strict in _NUMBER_CHECKS:
        value = getattr(args, dest, None)
        if value is None:
            continue
        if not math.isfinite(value):
            raise ConfigError(f"{flag} must be a finite number, not {value}")
        if value < bound or (strict and value == bound):
            raise ConfigError(f"{flag} must be {'>' if strict else '>='} {bound:g}, not {value:g}")
    for dest, flag in (("playback_duration", "--playback-duration"),):
        value = getattr(args, dest, None)
        if value is not None and math.isnan(value):
            raise ConfigError(f"{flag} must be a number, not {value}")
    sec = getattr(args, "playback_until_sec", None)
    if sec is not None and not math.isfinite(sec):
        raise ConfigError(f"--playback-until-sec must be a finite number, not {sec}")


class _Interrupt:
    """SIGINT/SIGTERM during playback: ask the player to stop; a second one kills."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.player: PlayerNode | None = None
        self._previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        for s in self._previous:
            signal.signal(s, self._handle)

    def _handle(self, signum: int, _frame: object) -> None:
        self.signum = signum
        for s in self._previous:
            signal.signal(s, signal.SIG_DFL)  # a second Ctrl-C ends the process at once
        if self.player is not None:
            self.player.stop()

    def restore(self) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)


def exit_code(player: PlayerNode) -> int:
    """0 clean, 3 damaged or partial input, 1 nothing played."""
    if player.messages_sent == 0:
        return 1
    return 3 if player.damaged else 0


def run(args: argparse.Namespace) -> int:
    """``gnc-replay play``: play until finished or stopped; return the exit code."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import ok

    from gnc_replay import rosenv

    try:
        check_arguments(args)
    except ConfigError as exc:
        print(f"gnc-replay play: {exc}", file=sys.stderr)
        return 2
    env = rosenv.configure(network=True if args.network else None, private=False)
    print(f"gnc-replay play: {env.describe()}", file=sys.stderr)
    ros_args = list(getattr(args, "ros_args", None) or [])
    tail = getattr(args, "ros_args_tail", None)
    if tail is not None:
        ros_args = ["--ros-args", *tail, *ros_args]
    elif ros_args and "--ros-args" not in ros_args:
        print(f"gnc-replay play: unrecognized arguments: {' '.join(ros_args)}", file=sys.stderr)
        return 2
    # Our own handler: Ctrl-C (the only way to end --loop) stops the player, which drains
    # and reports; rclpy's would shut the context down under the spinning executor.
    rclpy.init(args=["gnc-replay", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    interrupt = _Interrupt()
    player: PlayerNode | None = None
    executor: Any = None
    keys: KeyboardControls | None = None
    try:
        try:
            player = PlayerNode(parameter_overrides=_overrides(args))
            interrupt.player = player
            if interrupt.signum is not None:
                player.stop()
        except ConfigError as exc:
            print(f"gnc-replay play: {exc}", file=sys.stderr)
            return 2
        except BagError as exc:
            print(f"gnc-replay play: {exc}", file=sys.stderr)
            return 1
        events = args.executor == "events"
        executor = events_executor(None) if events else SingleThreadedExecutor()
        executor.add_node(player)
        if not args.disable_keyboard_controls:
            keys = KeyboardControls(player, log=player.get_logger().info)
            keys.start()
        while not player.done.is_set():
            executor.spin_once(timeout_sec=0.1)
        if interrupt.signum is not None:
            name = signal.Signals(interrupt.signum).name
            print(
                f"gnc-replay play: interrupted ({name}) after {player.messages_sent} message(s)",
                file=sys.stderr,
            )
            return 128 + interrupt.signum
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
        if keys is not None:
            keys.close()
        if executor is not None and player is not None:
            executor.remove_node(player)
        if player is not None:
            player.destroy_node()
        if executor is not None:
            executor.shutdown()
        if ok():
            rclpy.shutdown()
        interrupt.restore()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gnc_replay.nodes.player BAG ...`` (same as ``gnc-replay play``)."""
    from gnc_replay.cli import main as cli_main

    return cli_main(["play", *(sys.argv[1:] if argv is None else argv)])
