"""``gnc-replay simulate``: write a bag with simulated telemetry and truth from a scenario.

The verb's code is in :mod:`gnc_replay.sim.cli`.
"""

from __future__ import annotations

import argparse

from gnc_replay.sim import cli as sim_cli


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay simulate``."""
    sim_cli.simulate_add_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``gnc-replay simulate``; returns the exit code."""
    return sim_cli.simulate_run(args)
