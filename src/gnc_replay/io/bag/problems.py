"""How the bag reader reports damage: a callback per problem, and which problems are damage.

Every reader in this package takes a :data:`Report` callback and calls it with a message
and a locator (file, topic, byte or message id); :class:`~gnc_replay.io.bag.reader.Bag`
turns each call into one :class:`~gnc_replay.errors.BagError` in its ``problems``.
"""

from __future__ import annotations

from collections.abc import Callable

from gnc_replay.errors import BagError

#: ``report(message, where)``: record one problem (``where`` names the file, topic, position).
Report = Callable[[str, str], None]

#: The start of the problem reported for a topic without messages (not damage).
EMPTY_TOPIC = "topic has no messages"

#: In the warning for metadata.yaml's time window or total count disagreeing with the
#: storage (not damage: the storage wins and everything is read).
METADATA_WINDOW = "metadata.yaml's bag window"

#: In the problem for a type neither embedded nor known to the type store: the bag is
#: intact (``info`` does not need the type), a player cannot replay that topic.
UNKNOWN_TYPE = "unknown and no definition embedded"


def is_damage(problem: BagError) -> bool:
    """True for problems that mean damaged or partial input (exit code 3).

    An empty topic is reported but is not damage: rosbag2 records topics nobody published.
    Nor is a metadata.yaml window that the storage contradicts (the storage wins).
    """
    text = str(problem)
    return EMPTY_TOPIC not in text and METADATA_WINDOW not in text


def is_storage_damage(problem: BagError) -> bool:
    """True for damage of the bag itself (``info``): :func:`is_damage` without the
    types this installation cannot replay."""
    return is_damage(problem) and UNKNOWN_TYPE not in str(problem)
