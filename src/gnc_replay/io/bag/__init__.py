"""Read rosbag2 bags for playback: raw CDR in time order, robust to damaged input.

What :class:`Bag` opens:

* a rosbag2 directory (``metadata.yaml`` + one or more ``.db3`` / ``.mcap`` files; split
  bags are merged in time order across their files);
* a directory whose ``metadata.yaml`` is missing (its storage files are read directly, and
  the missing file is reported);
* a bare ``.mcap`` or ``.db3`` file;
* zstd compression in file mode (``x_0.db3.zstd``) or message mode, undone with bounded
  memory (:mod:`.compression`).

metadata.yaml and the storage disagreeing: the storage wins (one warning for the window).
Topics whose serialization is not CDR are reported and never yielded.

Messages come out as :class:`BagMessage` tuples ``(timestamp, bag, position, topic, data)``
with the serialized CDR bytes untouched (the player publishes them as they are). Order is
deterministic: by timestamp, ties by file order within a split bag, then by the order the
messages were written (sqlite3 row id; MCAP chunk then record order). :func:`merge` merges
several bags by ``(timestamp, bag index, position)``.

Damage never stops the stream: a truncated or corrupt file, a missing split file, a type
with no embedded definition that the type store does not know either, all become
:class:`~gnc_replay.errors.BagError` entries in :attr:`Bag.problems` (each naming the bag,
the topic when known, and the position), and everything still readable is yielded.

Modules: :mod:`.metadata` (what a bag holds; ``metadata.yaml``), :mod:`.sqlite3` and
:mod:`.mcap` (one reader per storage), :mod:`.compression`, :mod:`.reader` (the bag: files merged),
:mod:`.problems` (reporting; which problems are damage).
"""

from __future__ import annotations

from gnc_replay.io.bag.mcap import MCAP_MAGIC
from gnc_replay.io.bag.metadata import BagInfo, QosInfo, Storage, TopicInfo
from gnc_replay.io.bag.problems import is_damage, is_storage_damage
from gnc_replay.io.bag.reader import Bag, BagMessage, merge

__all__ = [
    "MCAP_MAGIC",
    "Bag",
    "BagInfo",
    "BagMessage",
    "QosInfo",
    "Storage",
    "TopicInfo",
    "is_damage",
    "is_storage_damage",
    "merge",
]
