"""``gnc-replay dv-calibrate-thrust``: solve Roth eq. 1 for thrust from known dV events.

The verb's code is in :mod:`gnc_replay.dv_cli`.
"""

from __future__ import annotations

import argparse

from gnc_replay import dv_cli


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay dv-calibrate-thrust``."""
    dv_cli.dv_calibrate_thrust_add_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``gnc-replay dv-calibrate-thrust``; returns the exit code."""
    return dv_cli.dv_calibrate_thrust_run(args)
