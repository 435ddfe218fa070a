"""``gnc-replay dv-export``: export dV events as a small-forces file for orbit determination.

The verb's code is in :mod:`gnc_replay.dv_cli`.
"""

from __future__ import annotations

import argparse

from gnc_replay import dv_cli


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay dv-export``."""
    dv_cli.small_forces_add_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``gnc-replay dv-export``; returns the exit code."""
    return dv_cli.small_forces_run(args)
