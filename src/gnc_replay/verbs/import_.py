"""``gnc-replay import``: turn a telemetry CSV table into a bag.

The verb's code is in :mod:`gnc_replay.sim.cli`.
"""

from __future__ import annotations

import argparse

from gnc_replay.sim import cli as sim_cli


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay import``."""
    sim_cli.import_add_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``gnc-replay import``; returns the exit code."""
    return sim_cli.import_run(args)
