"""``gnc-replay batch``: replay many bags in parallel on Dask, one ``run`` per bag."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from gnc_replay.verbs import run as run_verb


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gnc-replay batch``."""
    parser.add_argument("bags", nargs="+", type=Path, help="bags, one Dask task each")
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        default=Path("out"),
        help="output directory; bag B's run writes into OUTDIR/<B>/ (as `run B -o OUTDIR/<B>`)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=2,
        metavar="N",
        help="worker processes of the embedded LocalCluster, one task each at a time "
        "(default 2; ignored with --scheduler)",
    )
    parser.add_argument(
        "--scheduler",
        default="",
        metavar="ADDRESS",
        help="an existing Dask scheduler (e.g. tcp://10.0.0.5:8786) instead of the embedded "
        "cluster: its workers must have this package and the bags at the same paths",
    )
    parser.add_argument(
        "--retries",
        type=int,
        default=2,
        metavar="K",
        help="retries of a bag whose worker failed (killed, lost; default 2); a bag that "
        "fails by itself (exit 1, 3) is never retried",
    )
    parser.add_argument(
        "--iru-store",
        type=Path,
        default=None,
        metavar="PATH",
        help="the IRU store the mission step updates from every run, then refits each "
        "suspend whose prior changed against (default OUTDIR/iru_store.json)",
    )
    parser.add_argument(
        "--no-mission",
        action="store_true",
        help="phase one only: no mission step (run it later with `gnc-replay mission OUTDIR`)",
    )
    add_lock_wait(parser)
    parser.add_argument("--no-plots", action="store_true", help="runs skip the PNG plots")
    parser.add_argument(
        "--processes", action="store_true", help="each run starts each node in its own process"
    )
    run_verb.add_node_parameters(parser, " for every run")


def add_lock_wait(parser: argparse.ArgumentParser) -> None:
    """``--lock-wait S`` (batch and mission)."""
    parser.add_argument(
        "--lock-wait",
        type=float,
        default=600.0,
        metavar="S",
        help="seconds the mission step waits for another writer of the IRU store before it "
        "gives up (default 600; 0: refuse at once)",
    )


def run_args(args: argparse.Namespace) -> tuple[str, ...]:
    """The options every ``gnc-replay run`` of the batch gets."""
    out: list[str] = []
    if args.no_plots:
        out.append("--no-plots")
    if args.processes:
        out.append("--processes")
    for f in args.params_file:
        out += ["--params-file", str(Path(f).absolute())]
    for p in args.param:
        if not _is_iru(p):  # the runs do not start iru_calibration: the mission step's
            out += ["-p", p]
    return tuple(out)


def _is_iru(text: str) -> bool:
    from gnc_replay.mission import is_iru_override

    return is_iru_override(text)


def main(args: argparse.Namespace) -> int:
    """Replay every bag as a Dask task; print a summary table; ``run``'s exit codes."""
    from gnc_replay import batch
    from gnc_replay.errors import ConfigError
    from gnc_replay.mission import iru_config_of

    output = Path(args.output).absolute()
    store = "" if args.no_mission else str(Path(args.iru_store or output / "iru_store.json"))
    try:
        iru_config = iru_config_of(args.params_file, args.param)
        arguments = run_args(args)
    except ConfigError as exc:
        print(f"gnc-replay batch: {exc}", file=sys.stderr)
        return 2
    plan = batch.BatchPlan(
        bags=tuple(str(Path(b).absolute()) for b in args.bags),
        output=output,
        run_args=arguments,
        workers=args.workers,
        scheduler=args.scheduler,
        retries=args.retries,
        iru_store=str(Path(store).absolute()) if store else "",
        lock_wait_s=args.lock_wait,
        iru_config=iru_config,
        iru_overrides=tuple(p for p in args.param if _is_iru(p)),
    )
    try:
        batch.check_plan(plan)
    except ConfigError as exc:
        print(f"gnc-replay batch: {exc}", file=sys.stderr)
        return 2
    started = time.monotonic()
    result = batch.run_all(plan)
    outcomes = result.outcomes
    wall = time.monotonic() - started
    summary = batch.write_summary(plan, outcomes, wall, result)
    print(batch.summary_table(outcomes, result.mission))
    for o in outcomes:
        if o.code != 0:
            print(
                f"gnc-replay batch: {o.unit}: {o.status} (exit {o.code}): {o.reason}",
                file=sys.stderr,
            )
    if result.mission_error:
        print(f"gnc-replay batch: mission step: {result.mission_error}", file=sys.stderr)
    print(f"{len(outcomes)} bag(s) in {wall:.1f} s; summary: {summary}")
    return batch.exit_code(outcomes, result.mission_error)
