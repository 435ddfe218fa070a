"""``gnc-replay gates-fit``: Goodson's weighted maximum-likelihood Gates-model fit.

The verb's code is in :mod:`gnc_replay.dv_cli`.
"""

from __future__ import annotations

import argparse

from gnc_replay import dv_cli


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay gates-fit``."""
    dv_cli.gates_fit_add_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Run ``gnc-replay gates-fit``; returns the exit code."""
    return dv_cli.gates_fit_run(args)
