"""The player's options: one frozen dataclass whose fields are the player's parameters.

Every field is a parameter of the ``player`` node (defaults in ``config/player.yaml``),
declared from its metadata by :func:`declare_options`; ``gnc-replay play`` turns its
command line into parameter overrides (see :mod:`gnc_replay.nodes.player.verb`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.node import Node

from gnc_replay import params
from gnc_replay.core.spec import setting
from gnc_replay.errors import ConfigError
from gnc_replay.nodes.player.controls import RATE_RANGE, rate_refusal

#: The clock topic; a recorded one is dropped when the player publishes its own.
CLOCK_TOPIC = "/clock"


@dataclass(frozen=True)
class PlayerOptions:
    """Everything the player was asked to do (from its parameters).

    Attributes mirror the parameters in ``config/player.yaml``; times in seconds unless
    named ``_ns``.
    """

    bags: tuple[str, ...] = setting((), "bag paths to play")
    rate: float = setting(
        1.0, "playback rate (1 = real time; 0 = as fast as possible)", low=0.0, high=RATE_RANGE[1]
    )
    clock_hz: float = setting(
        0.0, "publish /clock at this wall rate (0 = off)", unit="Hz", low=0.0, high=1e4
    )
    clock_topics: tuple[str, ...] = setting(
        (), "publish /clock at the time of each message of these topics, before it"
    )
    clock_topics_all: bool = setting(
        False, "publish /clock at the time of every message, before it"
    )
    loop: bool = setting(False, "play again from the start when the end is reached")
    start_offset: float = setting(
        0.0, "start this far after the bag start", unit="s", low=0.0, high=1e12
    )
    playback_duration: float = setting(
        0.0, "play this much bag time (0 = all)", unit="s", low=0.0, high=1e12
    )
    playback_until_ns: int = setting(
        0, "stop after this bag time, POSIX (0 = no limit)", unit="ns", low=0, high=2**62
    )
    start_paused: bool = setting(False, "start paused (resume with ~/resume)")
    storage: str = setting(
        "", "storage of bare files whose name does not tell it: sqlite3 or mcap ('' = by name)"
    )
    delay: float = setting(0.0, "wait this long before playing", unit="s", low=0.0, high=1e6)
    topics: tuple[str, ...] = setting((), "topics to play")
    exclude_topics: tuple[str, ...] = setting((), "topics to skip")
    services: tuple[str, ...] = setting((), "services whose recorded events to play")
    exclude_services: tuple[str, ...] = setting((), "services whose recorded events to skip")
    regex: str = setting("", "play only topics matching this regular expression")
    exclude_regex: str = setting("", "skip topics matching this regular expression")
    remap: tuple[str, ...] = setting((), "topic remaps 'from:=to'")
    qos_overrides_path: str = setting("", "YAML file of per-topic QoS overrides")
    qos_depth: int = setting(100, "publisher history depth (keep last)", low=1, high=1_000_000)
    merge: bool = setting(False, "merge several bags in time order (default: one after another)")
    max: bool = setting(False, "as fast as downstream acks allow, losslessly (flow control)")
    max_in_flight: int = setting(
        64, "--max: unacknowledged messages per topic and acker", low=1, high=100_000
    )
    ackers: int = setting(1, "--max: ackers to wait for before playing", low=0, high=1000)
    wait_for_ackers: bool = setting(False, "wait for the ackers before playing without --max too")
    ack_topic: str = setting("~/ack", "topic of gnc_msgs/Ack flow-control acks")
    ack_wait_timeout: float = setting(10.0, "--max: how long to wait for ackers", unit="s", low=0.0)
    ack_stall_timeout: float = setting(
        30.0,
        "--max: an acker that holds the window closed this long (wall time) is left out of "
        "flow control and its losses reported; 0: wait for it forever",
        unit="s",
        low=0.0,
    )
    wait_for_subscribers: int = setting(
        0, "wait until each topic has this many subscribers", low=0, high=1000
    )
    subscriber_wait_timeout: float = setting(
        10.0, "how long to wait for subscribers", unit="s", low=0.0
    )
    read_ahead_batches: int = setting(64, "read-ahead queue, batches", low=1, high=100_000)
    read_ahead_batch: int = setting(256, "messages per read-ahead batch", low=1, high=100_000)
    read_ahead_thread: str = setting(
        "auto",
        "read the bag in a thread ahead of playback ('on'), or in the playing thread when "
        "the batch in hand is used up ('off'); 'auto': off under max (see ReadAhead)",
        choices=("auto", "on", "off"),
    )
    progress: bool = setting(True, "print a progress line on stderr")
    progress_period: float = setting(1.0, "progress line period", unit="s", low=0.05, high=3600.0)
    state_period: float = setting(
        1.0, "republish ~/state this often", unit="s", low=0.05, high=3600.0
    )
    control_timeout: float = setting(
        5.0, "how long a control service waits for playback", unit="s", low=0.0
    )
    drain_timeout: float = setting(
        5.0, "at the end, wait this long for delivery", unit="s", low=0.0
    )
    check_header_stamps: bool = setting(True, "report header stamps running backwards per topic")

    @property
    def clock_on_publish(self) -> bool:
        """True when /clock goes out with (some) messages (``--clock-topics[-all]``)."""
        return self.clock_topics_all or bool(self.clock_topics)

    @property
    def publishes_clock(self) -> bool:
        """True when the player publishes /clock itself (the bag's own is then not played)."""
        return self.clock_hz > 0 or self.clock_on_publish


def declare_options(
    node: Node, d: dict[str, Any], bags: Sequence[str | Path] | None = None
) -> PlayerOptions:
    """Declare the player's parameters on ``node`` and read them into options.

    Args:
        node: the player node.
        d: defaults (``config/player.yaml``); a parameter override given to the node wins.
        bags: bag paths that replace the ``bags`` parameter when given.

    Raises:
        ConfigError: a missing default, a value out of range, a bad regular expression, a
            rate ≤ 0 (or out of ``RATE_RANGE``) without ``max``.
    """
    given = {"bags": [str(b) for b in bags]} if bags is not None else None
    opts = params.declare_settings(node, PlayerOptions, d, source="config/player.yaml", given=given)
    check_options(opts)
    return opts


def check_options(opts: PlayerOptions) -> None:
    """Checks the parameter ranges cannot express.

    Raises:
        ConfigError: a bad regular expression, a rate ≤ 0 without ``max``, or ``/clock``
            among the clock topics.
    """
    for pattern in (opts.regex, opts.exclude_regex):
        try:
            re.compile(pattern)
        except re.error as exc:
            raise ConfigError(f"bad regular expression {pattern!r}: {exc}") from exc
    if opts.storage not in ("", "sqlite3", "mcap"):
        raise ConfigError(f"storage must be sqlite3 or mcap, not {opts.storage!r}")
    if opts.rate <= 0 and not opts.max:
        raise ConfigError("rate must be > 0 (use max for as fast as possible)")
    if not opts.max and (refusal := rate_refusal(opts.rate)) is not None:
        raise ConfigError(refusal)
    if CLOCK_TOPIC in opts.clock_topics:
        raise ConfigError(
            f"clock_topics: {CLOCK_TOPIC} is not played while the player publishes its own"
        )
