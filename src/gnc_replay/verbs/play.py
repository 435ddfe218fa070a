"""``gnc-replay play``: replay bags like ros2 bag play.

The verb's code is in :mod:`gnc_replay.nodes.player`.
"""

from __future__ import annotations

import argparse

from gnc_replay.nodes import player


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay play``."""
    player.add_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``gnc-replay play``; returns the exit code."""
    return player.run(args)
