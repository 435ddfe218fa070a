"""The player: the project's ``ros2 bag play``, with lossless ``--max`` and a progress line.

Modules: :mod:`~.options` (parameters), :mod:`~.topics` (which topics, names, QoS),
:mod:`~.read_ahead` (segments and the reader thread), :mod:`~.clock` (pacing, no ROS),
:mod:`~.controls` (service requests to the playback thread), :mod:`~.acks` (the player's
side of ``--max`` flow control), :mod:`~.progress`, :mod:`~.node` (the node) and
:mod:`~.verb` (``gnc-replay play``).

The names below load their module on first use, so ``gnc_replay.nodes.player.clock``
and the other ROS-free modules import without rclpy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gnc_replay.nodes.player.clock import PlaybackClock
    from gnc_replay.nodes.player.node import CLOCK_QOS, STATE_QOS, PlayerNode, PlayState
    from gnc_replay.nodes.player.options import PlayerOptions
    from gnc_replay.nodes.player.verb import add_arguments, exit_code, main, run

_WHERE = {
    "PlaybackClock": "clock",
    "CLOCK_QOS": "node",
    "STATE_QOS": "node",
    "PlayerNode": "node",
    "PlayState": "node",
    "PlayerOptions": "options",
    "add_arguments": "verb",
    "exit_code": "verb",
    "main": "verb",
    "run": "verb",
}

__all__ = [
    "CLOCK_QOS",
    "STATE_QOS",
    "PlayState",
    "PlaybackClock",
    "PlayerNode",
    "PlayerOptions",
    "add_arguments",
    "exit_code",
    "main",
    "run",
]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)
