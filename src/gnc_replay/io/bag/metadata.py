"""What a bag holds: its topics and times, from ``metadata.yaml`` and the storage files.

:func:`read_metadata` loads a bag directory's ``metadata.yaml``; :func:`merge_info` combines
it with what the storage files say (:class:`StorageFile`) into one :class:`BagInfo`, and
reports where the two disagree.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from enum import Enum
from pathlib import Path
from typing import Any, Protocol

import yaml

from gnc_replay.io.bag.problems import EMPTY_TOPIC, Report

#: (timestamp, sequence within the file, topic, data)
FileRecord = tuple[int, int, str, bytes]


class Storage(Enum):
    """Storage formats."""

    SQLITE3 = "sqlite3"
    MCAP = "mcap"


@dataclass(frozen=True)
class QosInfo:
    """The parts of a recorded (offered) QoS profile the player adapts to.

    Attributes:
        reliability: ``"reliable"``, ``"best_effort"`` or ``""`` (unknown).
        durability: ``"volatile"``, ``"transient_local"`` or ``""``.
        history: ``"keep_last"``, ``"keep_all"`` or ``""``.
        depth: history depth (0 when unknown).
    """

    reliability: str = ""
    durability: str = ""
    history: str = ""
    depth: int = 0


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag.

    Attributes:
        name: topic name.
        msgtype: ``pkg/msg/Name``.
        count: messages recorded on the topic (from the metadata or the storage).
        definition: embedded message definition ("" when the bag has none).
        definition_format: ``"ros2msg"``, ``"ros2idl"`` or ``""``.
        offered_qos: QoS profiles the recorded publishers offered.
        serialization_format: ``"cdr"`` for every bag the player can replay.
    """

    name: str
    msgtype: str
    count: int = 0
    definition: str = ""
    definition_format: str = ""
    offered_qos: tuple[QosInfo, ...] = ()
    serialization_format: str = "cdr"


@dataclass(frozen=True)
class BagInfo:
    """What a bag holds.

    Attributes:
        path: the bag (directory or file) as given.
        storage: storage format.
        files: storage files, in bag order.
        topics: topics, in bag order.
        start_ns: timestamp of the first message (0 if empty).
        end_ns: timestamp of the last message (0 if empty).
        message_count: messages in the bag.
        has_metadata: True when a ``metadata.yaml`` was read.
    """

    path: Path
    storage: Storage
    files: tuple[Path, ...]
    topics: tuple[TopicInfo, ...]
    start_ns: int
    end_ns: int
    message_count: int
    has_metadata: bool

    def topic(self, name: str) -> TopicInfo | None:
        """The topic called ``name``, or None."""
        return next((t for t in self.topics if t.name == name), None)


class StorageFile(Protocol):
    """One open storage file (``.db3`` or ``.mcap``), as the bag sees it.

    Attributes:
        topics: its topics, in file order.
        start_ns: first message time (UTC POSIX ns; 0 when empty).
        end_ns: last message time.
        count: messages it holds.
    """

    topics: list[TopicInfo]
    start_ns: int
    end_ns: int
    count: int

    def stream(
        self, topics: set[str] | None, start: int | None, stop: int | None
    ) -> Iterator[FileRecord]:
        """Its messages of ``topics`` (None = all), ``start <= t < stop``, in play order."""
        ...


def qos_from_yaml(text: Any) -> tuple[QosInfo, ...]:
    """Offered QoS profiles from rosbag2's YAML (string or list; v9 names or old ints)."""
    if not text:
        return ()
    try:
        items = yaml.safe_load(text) if isinstance(text, str) else text
    except yaml.YAMLError:
        return ()
    if not isinstance(items, list):
        return ()
    names = {
        "reliability": {1: "reliable", 2: "best_effort"},
        "durability": {1: "transient_local", 2: "volatile"},
        "history": {1: "keep_last", 2: "keep_all"},
    }
    out = []
    for item in items:
        if not isinstance(item, dict):
            continue
        values: dict[str, str] = {}
        for key, table in names.items():
            raw = item.get(key, "")
            values[key] = table.get(raw, "") if isinstance(raw, int) else str(raw).lower()
        depth = item.get("depth", 0)
        out.append(QosInfo(depth=int(depth) if isinstance(depth, int) else 0, **values))
    return tuple(out)


def read_metadata(directory: Path, report: Report) -> dict[str, Any] | None:
    """The ``rosbag2_bagfile_information`` mapping of a bag directory's ``metadata.yaml``.

    Returns:
        The mapping, or None (reported) when the file is missing or unreadable.
    """
    meta_path = directory / "metadata.yaml"
    if not meta_path.exists():
        report("metadata.yaml missing; reading the storage files directly", "")
        return None
    try:
        loaded = yaml.safe_load(meta_path.read_text())
        meta = loaded["rosbag2_bagfile_information"]
        if not isinstance(meta, dict):
            raise TypeError("not a mapping")
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        report(f"metadata.yaml unreadable ({exc}); reading storage files", "")
        return None
    return meta


def merge_info(
    path: Path,
    storage: Storage,
    files: list[Path],
    opened: list[StorageFile],
    meta: dict[str, Any] | None,
    report: Report,
    intact: bool = True,
) -> BagInfo:
    """Combine metadata.yaml (when present: its counts and times win) with the files.

    When the storage files were read without damage (``intact``), metadata.yaml must agree
    with them: a per-topic count or a type that differs is reported (the storage wins for
    types; the larger count is kept for progress estimates).
    """
    topics = _topics_of_files(opened, report)
    live = [f for f in opened if f.count]
    start_ns = min((f.start_ns for f in live), default=0)
    end_ns = max((f.end_ns for f in live), default=0)
    count = sum(f.count for f in opened)
    if meta is not None:
        _apply_metadata_topics(meta, topics, report, intact)
        try:
            m_count = int(meta["message_count"])
            m_start = int(meta["starting_time"]["nanoseconds_since_epoch"])
            m_end = m_start + int(meta["duration"]["nanoseconds"])
            if m_count >= count and m_count:
                count, start_ns, end_ns = m_count, m_start, m_end
        except (KeyError, TypeError, ValueError):
            pass
    _check_topics(topics.values(), report)
    return BagInfo(
        path=path,
        storage=storage,
        files=tuple(files),
        topics=tuple(topics.values()),
        start_ns=start_ns,
        end_ns=end_ns,
        message_count=count,
        has_metadata=meta is not None,
    )


def _topics_of_files(opened: list[StorageFile], report: Report) -> dict[str, TopicInfo]:
    """The files' topics merged by name (counts summed; the first type wins, reported)."""
    topics: dict[str, TopicInfo] = {}
    for f in opened:
        for t in f.topics:
            old = topics.get(t.name)
            if old is None:
                topics[t.name] = t
            elif old.msgtype != t.msgtype:
                report(f"type {t.msgtype} differs from {old.msgtype} in an earlier file", t.name)
            else:
                topics[t.name] = replace(
                    old,
                    count=old.count + t.count,
                    definition=old.definition or t.definition,
                    definition_format=old.definition_format or t.definition_format,
                )
    return topics


def _apply_metadata_topics(
    meta: dict[str, Any], topics: dict[str, TopicInfo], report: Report, intact: bool
) -> None:
    """Add metadata.yaml's topics to ``topics`` (in place); report where it disagrees."""
    for entry in meta.get("topics_with_message_count", []) or []:
        try:
            tm = entry["topic_metadata"]
            name, msgtype = tm["name"], tm["type"]
            n = int(entry.get("message_count", 0))
        except (KeyError, TypeError, ValueError):
            continue
        qos = qos_from_yaml(tm.get("offered_qos_profiles", ""))
        old = topics.get(name)
        if old is None:
            topics[name] = TopicInfo(
                name=name,
                msgtype=msgtype,
                count=n,
                offered_qos=qos,
                serialization_format=tm.get("serialization_format", "cdr"),
            )
            continue
        if msgtype != old.msgtype:
            report(
                f"metadata.yaml says type {msgtype}, the storage {old.msgtype}; "
                "playing it as the storage's type",
                f"metadata.yaml: {name}",
            )
        if intact and n != old.count:
            report(
                f"metadata.yaml says {n} message(s), the storage holds {old.count}",
                f"metadata.yaml: {name}",
            )
        topics[name] = replace(old, count=max(n, old.count), offered_qos=qos or old.offered_qos)


def _check_topics(topics: Iterable[TopicInfo], report: Report) -> None:
    """Report topics the player cannot replay as recorded, and empty ones."""
    for t in topics:
        if t.serialization_format != "cdr":
            report(f"serialization format {t.serialization_format!r} is not cdr", t.name)
        if not t.definition and not _known_type(t.msgtype):
            report(f"type {t.msgtype} unknown and no definition embedded", t.name)
        if t.count == 0:
            report(f"{EMPTY_TOPIC} ({t.msgtype})", t.name)


def _known_type(msgtype: str) -> bool:
    """True when the project's type store (Jazzy + gnc_msgs) knows ``msgtype``."""
    from gnc_replay.io.bags import typestore

    return msgtype in typestore().fielddefs
