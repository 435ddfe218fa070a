"""``gnc-replay dv-accuracy``: telemetry dV accuracy, Roth eq. 4-5.

The verb's code is in :mod:`gnc_replay.dv_cli`.
"""

from __future__ import annotations

import argparse

from gnc_replay import dv_cli


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay dv-accuracy``."""
    dv_cli.dv_accuracy_add_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``gnc-replay dv-accuracy``; returns the exit code."""
    return dv_cli.dv_accuracy_run(args)
