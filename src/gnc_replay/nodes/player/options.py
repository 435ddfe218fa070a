"""The player's options: one frozen dataclass, declared as ROS parameters and checked.

Every field is a parameter of the ``player`` node (defaults in ``config/player.yaml``);
``gnc-replay play`` turns its command line into parameter overrides (see
:mod:`gnc_replay.nodes.player.verb`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from gnc_replay.errors import ConfigError
from gnc_replay.params import declare


@dataclass(frozen=True)
class PlayerOptions:
    """Everything the player was asked to do (from its parameters).

    Attributes mirror the parameters in ``config/player.yaml``; times in seconds unless
    named ``_ns``.
    """

    bags: tuple[str, ...]
    rate: float = 1.0
    clock_hz: float = 0.0
    loop: bool = False
    start_offset: float = 0.0
    playback_duration: float = 0.0
    playback_until_ns: int = 0
    start_paused: bool = False
    delay: float = 0.0
    topics: tuple[str, ...] = ()
    exclude_topics: tuple[str, ...] = ()
    regex: str = ""
    exclude_regex: str = ""
    remap: tuple[str, ...] = ()
    qos_overrides_path: str = ""
    qos_depth: int = 100
    merge: bool = False
    max: bool = False
    max_in_flight: int = 64
    ackers: int = 1
    wait_for_ackers: bool = False
    ack_topic: str = "~/ack"
    ack_wait_timeout: float = 10.0
    ack_stall_timeout: float = 30.0
    wait_for_subscribers: int = 0
    subscriber_wait_timeout: float = 10.0
    read_ahead_batches: int = 64
    read_ahead_batch: int = 256
    progress: bool = True
    progress_period: float = 1.0
    state_period: float = 1.0
    control_timeout: float = 5.0
    drain_timeout: float = 5.0
    check_header_stamps: bool = True


def declare_options(
    node: Node, d: dict[str, Any], bags: Sequence[str | Path] | None = None
) -> PlayerOptions:
    """Declare the player's parameters on ``node`` and read them into options.

    One entry per field, in the dataclass's order: a table that reads best whole, hence
    longer than a screen.

    Args:
        node: the player node.
        d: defaults (``config/player.yaml``); a parameter override given to the node wins.
        bags: bag paths that replace the ``bags`` parameter when given.

    Raises:
        ConfigError: a value out of range, a bad regular expression, a rate ≤ 0 without
            ``max``.
    """
    f = PlayerOptions.__dataclass_fields__

    def num(name: str, desc: str, low: float | None = None, high: float | None = None) -> Any:
        return declare(node, name, d.get(name, f[name].default), desc, low=low, high=high)

    bag_list = _string_array(node, "bags", d.get("bags", []), "bag paths to play")
    if bags is not None:
        bag_list = [str(b) for b in bags]
    opts = PlayerOptions(
        bags=tuple(bag_list),
        rate=num("rate", "playback rate (1 = real time; 0 = as fast as possible)", 0.0, 1e6),
        clock_hz=num("clock_hz", "publish /clock at this wall rate, Hz (0 = off)", 0.0, 1e4),
        loop=num("loop", "play again from the start when the end is reached"),
        start_offset=num("start_offset", "start this many s after the bag start", 0.0, 1e12),
        playback_duration=num(
            "playback_duration", "play this many s of bag time (0 = all)", 0.0, 1e12
        ),
        playback_until_ns=num(
            "playback_until_ns", "stop after this bag time, POSIX ns (0 = no limit)", 0, 2**62
        ),
        start_paused=num("start_paused", "start paused (resume with ~/resume)"),
        delay=num("delay", "wait this many s before playing", 0.0, 1e6),
        topics=tuple(_string_array(node, "topics", d.get("topics", []), "topics to play")),
        exclude_topics=tuple(
            _string_array(node, "exclude_topics", d.get("exclude_topics", []), "topics to skip")
        ),
        regex=num("regex", "play only topics matching this regular expression"),
        exclude_regex=num("exclude_regex", "skip topics matching this regular expression"),
        remap=tuple(_string_array(node, "remap", d.get("remap", []), "topic remaps 'from:=to'")),
        qos_overrides_path=num("qos_overrides_path", "YAML file of per-topic QoS overrides"),
        qos_depth=num("qos_depth", "publisher history depth (keep last)", 1, 1_000_000),
        merge=num("merge", "merge several bags in time order (default: one after another)"),
        max=num("max", "as fast as downstream acks allow, losslessly (flow control)"),
        max_in_flight=num(
            "max_in_flight", "--max: unacknowledged messages per topic and acker", 1, 100_000
        ),
        ackers=num("ackers", "--max: ackers to wait for before playing", 0, 1000),
        wait_for_ackers=num(
            "wait_for_ackers", "wait for the ackers before playing without --max too"
        ),
        ack_topic=num("ack_topic", "topic of gnc_msgs/Ack flow-control acks"),
        ack_wait_timeout=num("ack_wait_timeout", "--max: how long to wait for ackers, s", 0.0),
        ack_stall_timeout=num(
            "ack_stall_timeout",
            "--max: an acker that holds the window closed this long (s of wall time) is "
            "left out of flow control and its losses reported; 0: wait for it forever",
            0.0,
        ),
        wait_for_subscribers=num(
            "wait_for_subscribers", "wait until each topic has this many subscribers", 0, 1000
        ),
        subscriber_wait_timeout=num(
            "subscriber_wait_timeout", "how long to wait for subscribers, s", 0.0
        ),
        read_ahead_batches=num("read_ahead_batches", "read-ahead queue, batches", 1, 100_000),
        read_ahead_batch=num("read_ahead_batch", "messages per read-ahead batch", 1, 100_000),
        progress=num("progress", "print a progress line on stderr"),
        progress_period=num("progress_period", "progress line period, s", 0.05, 3600.0),
        state_period=num("state_period", "republish ~/state every this many s", 0.05, 3600.0),
        control_timeout=num(
            "control_timeout", "how long a control service waits for playback, s", 0.0
        ),
        drain_timeout=num("drain_timeout", "at the end, wait this long for delivery, s", 0.0),
        check_header_stamps=num(
            "check_header_stamps", "report header stamps running backwards per topic"
        ),
    )
    check_options(opts)
    return opts


def check_options(opts: PlayerOptions) -> None:
    """Checks the parameter ranges cannot express.

    Raises:
        ConfigError: a bad regular expression, or a rate ≤ 0 without ``max``.
    """
    for pattern in (opts.regex, opts.exclude_regex):
        try:
            re.compile(pattern)
        except re.error as exc:
            raise ConfigError(f"bad regular expression {pattern!r}: {exc}") from exc
    if opts.rate <= 0 and not opts.max:
        raise ConfigError("rate must be > 0 (use max for as fast as possible)")


def _string_array(node: Node, name: str, default: Sequence[str], description: str) -> list[str]:
    descriptor = ParameterDescriptor(description=description)
    if default:
        value = node.declare_parameter(name, list(default), descriptor).value
    else:
        value = node.declare_parameter(name, Parameter.Type.STRING_ARRAY, descriptor).value
    return [str(v) for v in (value or [])]
