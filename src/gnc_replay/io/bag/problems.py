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


def is_damage(problem: BagError) -> bool:
    """True for problems that mean damaged or partial input (exit code 3).

    An empty topic is reported but is not damage: rosbag2 records topics nobody published.
    """
    return EMPTY_TOPIC not in str(problem)
