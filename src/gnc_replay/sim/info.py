"""``gnc-replay info BAG``: what ``ros2 bag info`` prints (duration, topics, types, counts)."""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

import yaml
from rosbags.rosbag2 import Reader

from gnc_replay.errors import BagError


def _fmt_time(ns: int) -> str:
    stamp = dt.datetime.fromtimestamp(ns // 1_000_000_000, tz=dt.UTC)
    return (
        f"{stamp.strftime('%b %e %Y %H:%M:%S')}.{ns % 1_000_000_000:09d} "
        f"({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})"
    )


def _size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def describe(path: Path | str) -> str:
    """The ``ros2 bag info`` text of a bag.

    Raises:
        BagError: when the bag cannot be opened.
    """
    path = Path(path)
    try:
        meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        with Reader(path) as reader:
            files = sorted(p.name for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
            size = _size(path)
            start, end = reader.start_time, reader.end_time - 1  # rosbags: end exclusive
            if reader.message_count == 0:
                start = end = 0
            duration = max(0, end - start)
            counts: dict[str, int] = {}
            for conn in reader.connections:
                counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
            lines = [
                f"Files:             {files[0] if files else ''}",
                *[f"                   {f}" for f in files[1:]],
                f"Bag size:          {size / 2**20:.1f} MiB",
                f"Storage id:        {meta['storage_identifier']}",
                f"Duration:          {duration // 1_000_000_000}.{duration % 1_000_000_000:09d}s",
                f"Start:             {_fmt_time(start)}",
                f"End:               {_fmt_time(end)}",
                f"Messages:          {reader.message_count}",
            ]
            width = max((len(c.topic) for c in reader.connections), default=0)
            twidth = max((len(c.msgtype) for c in reader.connections), default=0)
            for i, conn in enumerate(sorted(reader.connections, key=lambda c: c.topic)):
                label = "Topic information: " if i == 0 else " " * 19
                lines.append(
                    f"{label}Topic: {conn.topic:<{width}} | Type: {conn.msgtype:<{twidth}} | "
                    f"Count: {conn.msgcount} | Serialization Format: cdr"
                )
            custom = meta.get("custom_data") or {}
            if "gnc_replay.scenario_name" in custom:
                lines.append(
                    f"Scenario:          {custom['gnc_replay.scenario_name']} "
                    f"(seed {custom.get('gnc_replay.seed', '?')})"
                )
    except BagError:
        raise
    except Exception as exc:
        raise BagError(f"cannot read bag: {exc}", str(path)) from exc
    return "\n".join(lines)


def describe_salvaged(bag: Any) -> str:
    """What a damaged bag still holds (a :class:`gnc_replay.io.bag.Bag`): files,
    storage, time span and per-topic counts as far as they could be read."""
    info = bag.info
    duration = max(0, info.end_ns - info.start_ns)
    lines = [
        f"Files:             {', '.join(f.name for f in info.files)}",
        f"Storage id:        {info.storage.value} (damaged: read by salvage)",
        f"Duration:          {duration // 1_000_000_000}.{duration % 1_000_000_000:09d}s",
        f"Start:             {_fmt_time(info.start_ns)}",
        f"End:               {_fmt_time(info.end_ns)}",
        f"Messages:          {info.message_count} (as far as readable)",
    ]
    for i, t in enumerate(sorted(info.topics, key=lambda t: t.name)):
        label = "Topic information: " if i == 0 else " " * 19
        lines.append(f"{label}Topic: {t.name} | Type: {t.msgtype} | Count: {t.count}")
    return "\n".join(lines)
