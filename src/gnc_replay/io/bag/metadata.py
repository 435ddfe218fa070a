"""What a bag holds: its topics and times, from ``metadata.yaml`` and the storage files.

:func:`read_metadata` loads a bag directory's ``metadata.yaml``; :func:`merge_info` combines
it with what the storage files say (:class:`StorageFile`) into one :class:`BagInfo`, and
reports where the two disagree.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from enum import Enum
from itertools import islice
from pathlib import Path
from typing import Any, Protocol, TypeVar

import yaml

from gnc_replay.io.bag.problems import EMPTY_TOPIC, METADATA_WINDOW, UNKNOWN_TYPE, Report

#: (timestamp, sequence within the file, topic, data)
FileRecord = tuple[int, int, str, bytes]
T = TypeVar("T")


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
        compression: ``"mode/format"`` (``"file/zstd"``, ``"message/zstd"``) or ``""``.
        custom_data: metadata.yaml's ``custom_data`` (text keys and values), in file order.
    """

    path: Path
    storage: Storage
    files: tuple[Path, ...]
    topics: tuple[TopicInfo, ...]
    start_ns: int
    end_ns: int
    message_count: int
    has_metadata: bool
    compression: str = ""
    custom_data: tuple[tuple[str, str], ...] = ()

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

    def batches(
        self, topics: set[str] | None, start: int | None, stop: int | None, size: int = 256
    ) -> Iterator[list[FileRecord]]:
        """:meth:`stream` in lists of up to ``size`` records."""
        ...


def chunked(items: Iterable[T], size: int) -> Iterator[list[T]]:
    """``items`` in lists of ``size`` (the last one shorter)."""
    it = iter(items)
    while chunk := list(islice(it, size)):
        yield chunk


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
        The mapping, or None (reported) when the file is missing, not a regular file, or
        unreadable (not UTF-8, not YAML, nested too deeply, not a mapping).
    """
    meta_path = directory / "metadata.yaml"
    if not meta_path.exists() and not meta_path.is_symlink():
        report("metadata.yaml missing; reading the storage files directly", "")
        return None
    try:
        if not meta_path.is_file():
            raise OSError("not a regular file")
        loaded = yaml.safe_load(meta_path.read_bytes().decode("utf-8"))
        meta = loaded["rosbag2_bagfile_information"]
        if not isinstance(meta, dict):
            raise TypeError("not a mapping")
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError, RecursionError) as exc:
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        report(f"metadata.yaml unreadable ({why}); reading the storage files directly", "")
        return None
    return meta


def listed_files(meta: dict[str, Any], report: Report) -> list[str] | None:
    """metadata.yaml's ``relative_file_paths`` (None, reported, when not a list of names)."""
    paths = meta.get("relative_file_paths")
    if isinstance(paths, list) and paths and all(isinstance(p, str) and p for p in paths):
        return paths
    report(
        f"metadata.yaml: relative_file_paths is {_short(paths)}, not a list of file names; "
        "reading the directory's storage files",
        "",
    )
    return None


def compression(meta: dict[str, Any] | None) -> tuple[str, str]:
    """``(mode, format)`` of a bag's compression: mode ``""``, ``"file"`` or ``"message"``."""
    if meta is None:
        return "", ""
    mode = meta.get("compression_mode") or ""
    fmt = meta.get("compression_format") or ""
    mode = str(mode).lower() if isinstance(mode, str) else "?"
    return ("" if mode == "none" else mode), (fmt if isinstance(fmt, str) else "?")


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def merge_info(
    path: Path,
    storage: Storage,
    files: list[Path],
    opened: list[StorageFile],
    meta: dict[str, Any] | None,
    report: Report,
    intact: bool = True,
) -> BagInfo:
    """Combine metadata.yaml with what the storage files hold: the storage wins.

    When the storage files were read without damage (``intact``), metadata.yaml must agree
    with them: a per-topic count or a type that differs is reported (the storage wins for
    types; the larger count is kept for progress estimates). A time window or total count
    that differs is one warning (:data:`METADATA_WINDOW`); the storage's is used. When damaged
    storage could not be counted at all, metadata.yaml's window is kept.
    """
    topics = _topics_of_files(opened, report)
    live = [f for f in opened if f.count]
    start_ns = min((f.start_ns for f in live), default=0)
    end_ns = max((f.end_ns for f in live), default=0)
    count = sum(f.count for f in opened)
    if meta is not None:
        _apply_metadata_topics(meta, topics, report, intact)
        if intact:
            _check_window(meta, count, start_ns, end_ns, report)
        elif not count:  # damaged storage that could not be counted: metadata.yaml's
            count, start_ns, end_ns = _damaged_window(meta, count, start_ns, end_ns)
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
        custom_data=_custom_data(meta),
    )


def _custom_data(meta: dict[str, Any] | None) -> tuple[tuple[str, str], ...]:
    custom = (meta or {}).get("custom_data")
    if not isinstance(custom, dict):
        return ()
    return tuple((str(k), str(v)) for k, v in custom.items())


def _damaged_window(meta: dict[str, Any], count: int, start: int, end: int) -> tuple[int, int, int]:
    """metadata.yaml's (count, start, end) where it lists more than damaged storage shows."""
    try:
        m_count = int(meta["message_count"])
        m_start = int(meta["starting_time"]["nanoseconds_since_epoch"])
        m_end = m_start + int(meta["duration"]["nanoseconds"])
    except (KeyError, TypeError, ValueError):
        return count, start, end
    return (m_count, m_start, m_end) if m_count >= count and m_count else (count, start, end)


def _check_window(meta: dict[str, Any], count: int, start: int, end: int, report: Report) -> None:
    """One warning when metadata.yaml's start, duration or message count is not the storage's."""
    try:
        m_count = int(meta["message_count"])
        m_start = int(meta["starting_time"]["nanoseconds_since_epoch"])
        m_duration = int(meta["duration"]["nanoseconds"])
    except (KeyError, TypeError, ValueError):
        report(
            f"{METADATA_WINDOW} (message_count, starting_time, duration) is malformed; "
            "using the storage's",
            "metadata.yaml",
        )
        return
    if not count:
        start = end = 0
    if (m_count, m_start, m_duration) == (count, start, end - start) or (not count and not m_count):
        return
    report(
        f"{METADATA_WINDOW} (start {m_start} ns, {m_duration} ns long, {m_count} message(s)) "
        f"is not the storage's (start {start} ns, {end - start} ns long, {count} message(s)); "
        "using the storage's",
        "metadata.yaml",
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
    entries = meta.get("topics_with_message_count") or []
    if not isinstance(entries, list):
        report(f"metadata.yaml: topics_with_message_count is {_short(entries)}", "")
        entries = []
    for entry in entries:
        try:
            tm = entry["topic_metadata"]
            name, msgtype = tm["name"], tm["type"]
            n = int(entry.get("message_count", 0))
            fmt = tm.get("serialization_format") or "cdr"
            if not (isinstance(name, str) and isinstance(msgtype, str) and isinstance(fmt, str)):
                raise TypeError("not text")
        except (KeyError, TypeError, ValueError, AttributeError):
            report(f"metadata.yaml: malformed topic entry {_short(entry)}", "")
            continue
        qos = qos_from_yaml(tm.get("offered_qos_profiles", ""))
        old = topics.get(name)
        if old is None:
            topics[name] = TopicInfo(
                name=name, msgtype=msgtype, count=n, offered_qos=qos, serialization_format=fmt
            )
            continue
        if fmt != "cdr" and old.serialization_format == "cdr":
            old = replace(old, serialization_format=fmt)  # either side not CDR: not played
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
            report(f"type {t.msgtype} {UNKNOWN_TYPE}", t.name)
        if t.count == 0:
            report(f"{EMPTY_TOPIC} ({t.msgtype})", t.name)


def _known_type(msgtype: str) -> bool:
    """True when the project's type store (Jazzy + gnc_msgs) knows ``msgtype``."""
    from gnc_replay.io.bags import typestore

    return msgtype in typestore().fielddefs
