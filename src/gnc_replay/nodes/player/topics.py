"""Which topics the player publishes, under which name and QoS (like rosbag2's TopicFilter).

A bag topic is played when it passes the :class:`TopicFilter` (``topics``,
``exclude_topics``, ``regex``, ``exclude_regex``) and its type is installed for rclpy. Its
QoS follows what was recorded (:func:`adapt_qos`), then a rosbag2-style override file
(:func:`qos_from_override`); ``remap`` renames it.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from gnc_replay.errors import ConfigError
from gnc_replay.io.bag import Bag, TopicInfo
from gnc_replay.nodes.player.options import PlayerOptions

#: ``problem(message, where)``: records a problem that does not stop playback.
Problem = Callable[[str, str], None]


@dataclass(frozen=True)
class OutputTopic:
    """A topic the player publishes.

    Attributes:
        name: name in the bag.
        output: name published on (after ``remap``; ROS remapping applies on top).
        info: the bag's topic description.
        msg_class: the rclpy message class.
        qos: the publisher's QoS.
        has_header: True when the message starts with a ``std_msgs/Header``.
    """

    name: str
    output: str
    info: TopicInfo
    msg_class: Any
    qos: QoSProfile
    has_header: bool


@dataclass(frozen=True)
class TopicFilter:
    """Topic selection by name: a topic plays when every rule lets it through.

    Attributes:
        include: names to play (empty: every name).
        exclude: names to skip.
        regex: play only names this matches (searched, not anchored).
        exclude_regex: skip names this matches.
    """

    include: frozenset[str] = frozenset()
    exclude: frozenset[str] = frozenset()
    regex: re.Pattern[str] | None = None
    exclude_regex: re.Pattern[str] | None = None

    @classmethod
    def from_options(cls, opts: PlayerOptions) -> TopicFilter:
        """The filter the options ask for (regular expressions already checked)."""
        return cls(
            frozenset(opts.topics),
            frozenset(opts.exclude_topics),
            re.compile(opts.regex) if opts.regex else None,
            re.compile(opts.exclude_regex) if opts.exclude_regex else None,
        )

    def accepts(self, name: str) -> bool:
        """True when topic ``name`` is to be played."""
        if self.include and name not in self.include:
            return False
        if self.regex is not None and not self.regex.search(name):
            return False
        return not (
            name in self.exclude
            or (self.exclude_regex is not None and self.exclude_regex.search(name))
        )


def select_topics(
    bags: Sequence[Bag], opts: PlayerOptions, problem: Problem
) -> dict[str, OutputTopic]:
    """The topics to publish, by bag name, in the order the bags list them.

    A name in several bags plays with the first bag's type; a later bag's topic of another
    type, a type not installed and a requested topic in no bag are reported to ``problem``.

    Raises:
        ConfigError: a bad remap rule or QoS override file.
    """
    remaps = parse_remaps(opts.remap)
    overrides = load_qos_overrides(opts.qos_overrides_path)
    selected = TopicFilter.from_options(opts)
    outputs: dict[str, OutputTopic] = {}
    for bag in bags:
        for info in bag.info.topics:
            name = info.name
            if not selected.accepts(name):
                continue
            if name in outputs:
                if outputs[name].info.msgtype != info.msgtype:
                    problem(
                        f"type {info.msgtype} differs from {outputs[name].info.msgtype} "
                        "of an earlier bag; topic skipped in this bag",
                        f"{bag.info.path}: {name}",
                    )
                continue
            try:
                cls = import_type(info.msgtype)
            except (ImportError, AttributeError, ValueError):
                how = "definition embedded" if info.definition else "no definition embedded"
                problem(
                    f"type {info.msgtype} not installed for rclpy ({how}); topic skipped",
                    f"{bag.info.path}: {name}",
                )
                continue
            qos = adapt_qos(info, opts)
            entry = overrides.get(name, overrides.get(remaps.get(name, name)))
            if entry is not None:
                if not isinstance(entry, dict):
                    raise ConfigError(f"QoS override for {name}: not a mapping")
                qos = qos_from_override(entry, qos)
            fields = list(cls.get_fields_and_field_types().items())
            has_header = bool(fields) and fields[0][1] == "std_msgs/Header"
            outputs[name] = OutputTopic(name, remaps.get(name, name), info, cls, qos, has_header)
    for name in set(opts.topics) - set(outputs):
        if not any(b.info.topic(name) for b in bags):
            problem("requested topic is in no bag", name)
    return outputs


def parse_remaps(rules: Sequence[str]) -> dict[str, str]:
    """``from:=to`` rules as a mapping.

    Raises:
        ConfigError: a rule without ``:=`` or with an empty side.
    """
    remaps: dict[str, str] = {}
    for rule in rules:
        src, sep, dst = rule.partition(":=")
        if not sep or not src or not dst:
            raise ConfigError(f"bad remap {rule!r}: use from:=to")
        remaps[src] = dst
    return remaps


def load_qos_overrides(path: str) -> dict[str, Any]:
    """A rosbag2-style QoS override file as topic -> entry (empty for no path).

    Raises:
        ConfigError: the file cannot be read or is not a mapping.
    """
    if not path:
        return {}
    try:
        loaded = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read QoS overrides: {exc}") from exc
    if not isinstance(loaded, dict):
        raise ConfigError(f"{path}: not a mapping of topic -> QoS")
    return loaded


def import_type(msgtype: str) -> Any:
    """The rclpy message class of ``pkg/msg/Name`` (or ``pkg/Name``).

    Raises:
        ImportError: the package is not installed.
        AttributeError: it has no such message.
        ValueError: ``msgtype`` is empty or malformed.
    """
    pkg, _, name = msgtype.replace("/msg/", "/").partition("/")
    module = importlib.import_module(f"{pkg}.msg")
    return getattr(module, name)


def adapt_qos(info: TopicInfo, opts: PlayerOptions) -> QoSProfile:
    """Reliable unless every recorded publisher was best effort; latched if all were.

    Under ``max`` a reliable topic keeps all history: a publish blocks while a reliable
    subscriber has not taken what was sent (DDS back-pressure, for subscribers that do not
    ack); the depth then only sizes the initial allocation.
    """
    offered = info.offered_qos
    reliable = not offered or any(q.reliability != "best_effort" for q in offered)
    latched = bool(offered) and all(q.durability == "transient_local" for q in offered)
    depth = opts.qos_depth
    if opts.max:
        depth = max(depth, opts.max_in_flight + 1)
    keep_all = opts.max and reliable
    return QoSProfile(
        depth=depth,
        history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def qos_from_override(entry: dict[str, Any], base: QoSProfile) -> QoSProfile:
    """A rosbag2-style QoS override entry applied on ``base``.

    Raises:
        ConfigError: an unknown key or policy value.
    """

    def duration(value: Any) -> Duration:
        if isinstance(value, dict):
            return Duration(seconds=int(value.get("sec", 0)), nanoseconds=int(value.get("nsec", 0)))
        return Duration(seconds=float(value))

    kwargs: dict[str, Any] = {
        "history": base.history,
        "depth": base.depth,
        "reliability": base.reliability,
        "durability": base.durability,
    }
    enums = {
        "history": HistoryPolicy,
        "reliability": ReliabilityPolicy,
        "durability": DurabilityPolicy,
        "liveliness": LivelinessPolicy,
    }
    for key, value in entry.items():
        if key in enums:
            try:
                kwargs[key] = enums[key][str(value).upper()]
            except KeyError as exc:
                raise ConfigError(f"QoS override {key}: unknown value {value!r}") from exc
        elif key == "depth":
            kwargs["depth"] = int(value)
        elif key in ("deadline", "lifespan", "liveliness_lease_duration"):
            kwargs[key] = duration(value)
        elif key == "avoid_ros_namespace_conventions":
            kwargs[key] = bool(value)
        else:
            raise ConfigError(f"QoS override: unknown key {key!r}")
    return QoSProfile(**kwargs)
