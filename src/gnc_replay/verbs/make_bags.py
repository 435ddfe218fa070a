"""``gnc-replay make-bags``: regenerate the shipped bags bit for bit.

The verb's code is in :mod:`gnc_replay.sim.cli`.
"""

from __future__ import annotations

import argparse

from gnc_replay.sim import cli as sim_cli


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay make-bags``."""
    sim_cli.make_bags_add_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``gnc-replay make-bags``; returns the exit code."""
    return sim_cli.make_bags_run(args)
