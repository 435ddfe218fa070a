"""``gnc-replay info``: print what ros2 bag info would (duration, topics, types, counts).

The verb's code is in :mod:`gnc_replay.sim.cli`.
"""

from __future__ import annotations

import argparse

from gnc_replay.sim import cli as sim_cli


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay info``."""
    sim_cli.info_add_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``gnc-replay info``; returns the exit code."""
    return sim_cli.info_run(args)
