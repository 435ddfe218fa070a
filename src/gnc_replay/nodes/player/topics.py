"""Which topics the player publishes, under which name and QoS (like rosbag2's TopicFilter).

A bag topic is played when it passes the :class:`TopicFilter` (``topics``,
``exclude_topics``, ``services``, ``exclude_services``, ``regex``, ``exclude_regex``), its
serialization is CDR and its type (a message, a service event ``pkg/srv/X_Event``, an action
part ``pkg/action/X_FeedbackMessage``...) imports for rclpy. Its QoS follows what was
recorded (:func:`adapt_qos`), then a rosbag2-style override file (:func:`qos_from_override`);
``remap`` renames it. A topic refused here is one problem line; the reader's own notes on that
topic are then left out (:func:`player_problem`), so nothing is said twice.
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
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import NameValidationException
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from gnc_replay.errors import BagError, ConfigError
from gnc_replay.io.bag import Bag, TopicInfo
from gnc_replay.io.bag.problems import EMPTY_TOPIC, UNKNOWN_TYPE
from gnc_replay.nodes.player.options import CLOCK_TOPIC, PlayerOptions

#: The hidden topic a ROS 2 service publishes its events on, under the service's name.
SERVICE_EVENT_SUFFIX = "/_service_event"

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

    Service-event topics (:func:`service_of`) play by default, as with Jazzy's
    ``ros2 bag play``; naming topics but no service plays no service, naming services but no
    topic plays no plain topic.

    Attributes:
        include: names to play (empty: every name).
        exclude: names to skip.
        regex: play only names this matches (searched, not anchored).
        exclude_regex: skip names this matches.
        services: services whose events to play, by service name (empty: every one).
        exclude_services: services whose events to skip.
    """

    include: frozenset[str] = frozenset()
    exclude: frozenset[str] = frozenset()
    regex: re.Pattern[str] | None = None
    exclude_regex: re.Pattern[str] | None = None
    services: frozenset[str] = frozenset()
    exclude_services: frozenset[str] = frozenset()

    @classmethod
    def from_options(cls, opts: PlayerOptions) -> TopicFilter:
        """The filter the options ask for (regular expressions already checked)."""
        clock = {CLOCK_TOPIC} if opts.publishes_clock else set()  # as ros2 bag play --clock
        return cls(
            frozenset(opts.topics),
            frozenset(opts.exclude_topics) | clock,
            re.compile(opts.regex) if opts.regex else None,
            re.compile(opts.exclude_regex) if opts.exclude_regex else None,
            frozenset(_service_name(s) for s in opts.services),
            frozenset(_service_name(s) for s in opts.exclude_services),
        )

    def accepts(self, name: str, msgtype: str = "") -> bool:
        """True when topic ``name`` (of type ``msgtype``) is to be played."""
        service = service_of(name, msgtype)
        if service is not None:
            if service in self.exclude_services:
                return False
            if (self.services or self.include) and not (
                service in self.services or name in self.include
            ):
                return False
        elif (self.include or self.services) and name not in self.include:
            return False
        if self.regex is not None and not self.regex.search(name):
            return False
        return not (
            name in self.exclude
            or (self.exclude_regex is not None and self.exclude_regex.search(name))
        )


def service_of(name: str, msgtype: str) -> str | None:
    """The service whose events topic ``name`` carries, or None for a plain topic.

    A service-event topic is ``<service>/_service_event`` of a type ``pkg/srv/X_Event``
    (rosbag2's rule); a type not given (``""``) is not checked.
    """
    if not name.endswith(SERVICE_EVENT_SUFFIX):
        return None
    if msgtype and not ("/srv/" in msgtype and msgtype.endswith("_Event")):
        return None
    return name[: -len(SERVICE_EVENT_SUFFIX)] or "/"


def _service_name(name: str) -> str:
    """A service named on the command line (its event topic's name accepted too)."""
    return name[: -len(SERVICE_EVENT_SUFFIX)] if name.endswith(SERVICE_EVENT_SUFFIX) else name


def _refuse(info: TopicInfo, why: str) -> str:
    """The one line for a topic the player cannot publish: damage only when it has
    messages (an empty one loses nothing)."""
    if info.count == 0:
        return f"{why}; {EMPTY_TOPIC}, skipped"
    return f"{why}; topic skipped ({info.count} message(s) not played)"


def select_topics(
    bags: Sequence[Bag], opts: PlayerOptions, problem: Problem
) -> dict[str, OutputTopic]:
    """The topics to publish, by bag name, in the order the bags list them.

    A name in several bags plays with the first bag's type; a later bag's topic of another
    type, a serialization other than CDR, a type that does not import for rclpy and a
    requested topic in no bag are reported to ``problem`` (one line each).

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
            if not selected.accepts(name, info.msgtype):
                continue
            if name in outputs:
                if outputs[name].info.msgtype != info.msgtype:
                    problem(
                        f"type {info.msgtype} differs from {outputs[name].info.msgtype} "
                        "of an earlier bag; topic skipped in this bag",
                        f"{bag.info.path}: {name}",
                    )
                continue
            where = f"{bag.info.path}: {name}"
            if info.serialization_format != "cdr":
                fmt = info.serialization_format
                problem(_refuse(info, f"serialization format {fmt!r} is not cdr"), where)
                continue
            try:
                cls = import_type(info.msgtype)
            except (ImportError, AttributeError, ValueError):
                how = "definition embedded" if info.definition else "no definition embedded"
                problem(
                    _refuse(info, f"type {info.msgtype} not installed for rclpy ({how})"), where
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


def create_publishers(
    node: Node,
    outputs: dict[str, OutputTopic],
    problem: Problem,
    events: Callable[[str], PublisherEventCallbacks],
) -> dict[str, Any]:
    """A publisher per output topic, by bag name; a topic ROS refuses is one problem line
    and leaves ``outputs`` (an invalid name, or a name this process already uses with
    another type: rmw then raises ``RCLError``).

    Args:
        node: the player node.
        outputs: from :func:`select_topics` (refused topics are removed from it).
        problem: where refusals go.
        events: the publisher event callbacks of a topic, by bag name.
    """
    pubs: dict[str, Any] = {}
    for name, out in list(outputs.items()):
        try:
            pubs[name] = node.create_publisher(
                out.msg_class, out.output, out.qos, event_callbacks=events(name)
            )
        except (NameValidationException, RuntimeError) as exc:
            first = (str(exc).splitlines() or [type(exc).__name__])[0]
            cause = first.partition(", at ")[0].rstrip(": ")  # rcl appends its source location
            del outputs[name]
            problem(
                _refuse(out.info, f"cannot publish {out.output!r} as {out.info.msgtype} ({cause})"),
                name,
            )
    return pubs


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
    """The rclpy class of ``pkg/msg/Name`` (or ``pkg/Name``), ``pkg/srv/Name_Event`` (and
    ``_Request``, ``_Response``) or ``pkg/action/Name_FeedbackMessage`` (every part of an
    action: ``_Goal``, ``_SendGoal_Event``...), as ``rosidl_generator_py`` names them.

    Raises:
        ImportError: the package is not installed.
        AttributeError: it has no such type.
        ValueError: ``msgtype`` is empty or malformed.
    """
    parts = msgtype.split("/")
    if len(parts) == 2:
        parts.insert(1, "msg")
    if len(parts) != 3 or not all(parts) or parts[1] not in ("msg", "srv", "action"):
        raise ValueError(f"malformed type name {msgtype!r}")
    pkg, kind, name = parts
    module = importlib.import_module(f"{pkg}.{kind}")
    found = getattr(module, name, None)
    if found is None and "_" in name:
        # The package's __init__ lists only some parts of an action: the rest live in the
        # module of the interface itself (``pkg.action._fibonacci``).
        owner = getattr(module, name.partition("_")[0])
        found = getattr(importlib.import_module(owner.__module__), name)
    if found is None:
        raise AttributeError(f"{pkg}.{kind} has no {name}")
    return found


def player_problem(problem: BagError, bag: Bag, outputs: dict[str, OutputTopic]) -> bool:
    """True when a problem the reader found in ``bag`` is the player's to report.

    Left out: the reader's notes on a topic the player does not play (the user's filter
    removed it, or :func:`select_topics` refused it in a line of its own), and its type-store
    verdict on a topic that plays (rclpy imported the type: the type store does not matter).
    """
    prefix = f"{bag.info.path}: "
    if not problem.where.startswith(prefix):
        return True
    name = problem.where[len(prefix) :]
    if bag.info.topic(name) is None:
        return True
    return name in outputs and UNKNOWN_TYPE not in str(problem)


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
