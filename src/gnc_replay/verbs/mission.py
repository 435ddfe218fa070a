"""``gnc-replay mission OUTDIR``: the mission step of a finished batch, serially, in this
process (the same step ``gnc-replay batch`` runs on Dask after its replays)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gnc_replay.verbs import run as run_verb
from gnc_replay.verbs.batch import add_lock_wait


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay mission``."""
    parser.add_argument(
        "output",
        type=Path,
        help="a finished batch's OUTDIR (its batch.json gives the runs and their order), or "
        "a directory of runs (every */manifest.json, by name)",
    )
    parser.add_argument(
        "--iru-store",
        type=Path,
        default=None,
        metavar="PATH",
        help="the IRU store to update (default OUTDIR/iru_store.json)",
    )
    add_lock_wait(parser)
    run_verb.add_node_parameters(
        parser, " (the iru_calibration node's: the knowledge's prior and walk)"
    )


def main(args: argparse.Namespace) -> int:
    """Update the store from every run, refit each suspend whose prior changed, republish.

    Exit codes: 0 done; 1 the store or a run's products do not read or write (the lines
    say which); 2 no such directory, no finished run in it, or a bad iru_calibration
    parameter.
    """
    from gnc_replay import mission
    from gnc_replay.errors import GncReplayError, InputError

    try:
        config = mission.iru_config_of(args.params_file, args.param)
    except GncReplayError as exc:
        print(f"gnc-replay mission: {exc}", file=sys.stderr)
        return 2
    out = Path(args.output).absolute()
    if not out.is_dir():
        print(f"gnc-replay mission: no such directory: {out}", file=sys.stderr)
        return 2
    try:
        units = mission.units_of(out)
    except InputError as exc:
        print(f"gnc-replay mission: {exc}", file=sys.stderr)
        return 2
    store = Path(args.iru_store or out / "iru_store.json").absolute()
    plan = mission.MissionPlan(tuple(units), store, args.lock_wait, config)
    try:
        result = mission.run_mission(plan)
    except GncReplayError as exc:
        print(f"gnc-replay mission: {exc}", file=sys.stderr)
        return 1
    print("\n".join(mission.summary_lines(result)))
    return 0
