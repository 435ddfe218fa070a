"""rosbag2 bags through rosbags: the type store with gnc_msgs, and a writer.

Bags are version-9 rosbag2 bags (metadata.yaml + sqlite3 ``.db3`` or ``.mcap`` files), with
every message definition embedded, so ``ros2 bag info/play`` on a full ROS install accepts
them and :mod:`rosbags` reads them without our interface package.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg
from rosbags.typesys.store import Typestore

from gnc_replay.errors import ConfigError

PACKAGE = "gnc_msgs"
#: The repository's interface sources (used when the installed copy is absent).
_REPO_MSG = Path(__file__).resolve().parents[3] / "msg" / "msg"

STORAGES = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}


def msg_directory() -> Path:
    """Directory holding the gnc_msgs ``.msg`` files (installed copy first)."""
    installed = Path(sys.prefix) / "share" / PACKAGE / "msg"
    if any(installed.glob("*.msg")):
        return installed
    if any(_REPO_MSG.glob("*.msg")):
        return _REPO_MSG
    raise ConfigError(f"no {PACKAGE} .msg files in {installed} or {_REPO_MSG}")


def gnc_message_definitions() -> dict[str, str]:
    """``{"gnc_msgs/msg/Name": msg text}`` for every gnc_msgs message."""
    return {
        f"{PACKAGE}/msg/{path.stem}": path.read_text()
        for path in sorted(msg_directory().glob("*.msg"))
    }


@functools.cache
def typestore() -> Typestore:
    """Jazzy type store with the gnc_msgs messages registered (cached)."""
    from rosbags.typesys import get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for name, text in gnc_message_definitions().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


class BagWriter:
    """Write a rosbag2 bag topic by topic, serializing with the project's type store.

    Example::

        with open_writer(path, "mcap") as bag:
            bag.add_topic("/iru/rates", "gnc_msgs/msg/IruPacket")
            bag.write("/iru/rates", stamp_ns, msg)
    """

    def __init__(self, writer: Writer, store: Typestore) -> None:
        self._writer = writer
        self._store = store
        self._connections: dict[str, Any] = {}

    @property
    def store(self) -> Typestore:
        """The type store (use ``store.types[name]`` to build messages)."""
        return self._store

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Any] = ()) -> None:
        """Declare a topic of a registered type (message definition embedded)."""
        if topic in self._connections:
            raise ConfigError(f"topic {topic} declared twice")
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self._store, offered_qos_profiles=qos
        )

    def write(self, topic: str, stamp_ns: int, msg: Any) -> None:
        """Serialize ``msg`` (a rosbags message object) as CDR and append it."""
        conn = self._connections[topic]
        self._writer.write(conn, int(stamp_ns), self._store.serialize_cdr(msg, conn.msgtype))

    def write_raw(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Append already serialized CDR bytes."""
        self._writer.write(self._connections[topic], int(stamp_ns), data)

    def set_metadata(self, metadata: dict[str, str]) -> None:
        """Custom data stored in metadata.yaml (``custom_data``)."""
        for key, value in metadata.items():
            self._writer.set_custom_data(key, value)


@contextmanager
def open_writer(path: Path | str, storage: str = "sqlite3") -> Iterator[BagWriter]:
    """Open a new version-9 bag at ``path`` (a directory that must not exist yet).

    Raises:
        ConfigError: on an unknown storage name.
    """
    try:
        plugin = STORAGES[storage]
    except KeyError as exc:
        raise ConfigError(f"unknown storage {storage!r}; use one of {sorted(STORAGES)}") from exc
    writer = Writer(Path(path), version=9, storage_plugin=plugin)
    writer.open()
    try:
        yield BagWriter(writer, typestore())
    finally:
        writer.close()
