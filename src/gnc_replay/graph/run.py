"""``gnc-replay run``: replay each bag through the graph, write its products and summary.

Each unit (a bag, or with ``--merge`` all bags in one) is replayed in process or in
processes (``--processes``), summarised (:mod:`gnc_replay.report`) and described in
``OUTDIR/<unit>/manifest.json``; the tables go to stdout and the exit code says whether
the input was clean (0), damaged or partial (3), or useless (1).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from gnc_replay import config, heap, report, rosenv
from gnc_replay.errors import ConfigError, GncReplayError
from gnc_replay.graph.in_process import replay_in_process
from gnc_replay.graph.outcome import ReplayOutcome, ReplayUnit
from gnc_replay.graph.processes import replay_processes
from gnc_replay.io import products

#: Per-unit subdirectories of a previous run's products, emptied first (no resume).
_PRODUCT_DIRS = ("attitude", "dv", "plots", "checkpoints")


def default_bags() -> list[Path]:
    """The bags shipped in the checkout's ``bags/`` (the embedded default of ``run``).

    Raises:
        ConfigError: from an installed wheel (it ships no bags), or when ``bags/`` is empty.
    """
    tree = config.source_tree()
    if tree is None:
        raise ConfigError(
            "no BAG given, and an installed gnc_replay ships no bags: name one "
            "(gnc-replay run BAG) or write one (gnc-replay simulate wheel_bias -o BAG)"
        )
    root = tree / "bags"
    found = (
        sorted(p for p in root.iterdir() if (p / "metadata.yaml").exists()) if root.is_dir() else []
    )
    if not found:
        raise ConfigError(f"no bags in {root}; run 'make bags' or name a bag")
    return found


def units(bags: list[Path], out_root: Path, merge: bool) -> list[ReplayUnit]:
    """The replay units: one per bag (named after it), or all bags ``merged``."""
    if merge:
        return [ReplayUnit("merged", tuple(bags), out_root / "merged")]
    named = [(b.stem if b.is_file() else b.name, b) for b in bags]
    return [ReplayUnit(name, (b,), out_root / name) for name, b in named]


def run(args: argparse.Namespace) -> int:
    """``gnc-replay run``: replay each bag through the graph, write products and summary."""
    env = rosenv.configure(network=args.network or None, domain_id=getattr(args, "domain_id", None))
    bags = [Path(b) for b in args.bags] or default_bags()
    missing = [b for b in bags if not b.exists()]
    if missing:
        raise ConfigError(f"no such bag: {', '.join(map(str, missing))}")
    qos_path = getattr(args, "qos_profile_overrides_path", None)
    if qos_path is not None and not Path(qos_path).is_file():
        raise ConfigError(f"no such QoS overrides file: {qos_path}")
    out_root = Path(args.output)
    products.check_writable(out_root)
    print(f"gnc-replay run: {env.describe()}", file=sys.stderr)  # so that others can watch
    done: list[tuple[ReplayUnit, ReplayOutcome, report.BagSummary]] = []
    exit_code = 0
    for unit in units(bags, out_root, args.merge):
        products.check_writable(unit.out)
        _clear_previous(unit)
        print(f"== {unit.name}: {', '.join(map(str, unit.bags))} -> {unit.out}", file=sys.stderr)
        result = _replay(unit, args, env.domain_id)
        summary = _summarize(unit, result, args, env.domain_id)
        done.append((unit, result, summary))
        heap.release()  # this bag's DDS threads and arrays are gone: give their pages back
        speed = result.bag_span_s / result.wall_s if result.wall_s > 0 else float("nan")
        print(
            f"   {result.sent} messages in {result.wall_s:.1f} s ({speed:.0f}x real time)"
            + (
                f" after {result.wait_s:.1f} s waiting for the nodes"
                if result.wait_s >= 0.05
                else ""
            ),
            file=sys.stderr,
        )
        if not result.sent and not summary.suspends and not summary.dv_events:
            exit_code = max(exit_code, 1)
        elif result.damaged or result.problems or result.rejected:
            exit_code = 3 if exit_code != 1 else 1
    summaries = [s for _, _, s in done]
    products.write_json(out_root / "summary.json", {"bags": [s.as_dict() for s in summaries]})
    print(report.format_tables(summaries))
    print(f"\nproducts: {out_root}/ (summary.json, manifest.json, attitude/, dv/, plots/)")
    if exit_code == 3:
        _say_partial(done)
    elif exit_code == 1:
        _say_useless(done)
    return exit_code


def _clear_previous(unit: ReplayUnit) -> None:
    """Remove an earlier run's products of ``unit``: this run's only (no resume)."""
    for sub in _PRODUCT_DIRS:
        old = unit.out / sub
        if old.is_dir():
            for f in old.iterdir():
                if f.is_file():
                    f.unlink()


def _replay(unit: ReplayUnit, args: argparse.Namespace, domain_id: int) -> ReplayOutcome:
    """Replay ``unit`` in the mode asked for; a project error becomes its one problem."""
    try:
        return (replay_processes if args.processes else replay_in_process)(unit, args, domain_id)
    except GncReplayError as exc:
        return ReplayOutcome(problems=(str(exc),))
    finally:
        # The replay's nodes are cyclic garbage now (callbacks hold their node), with all
        # they held: collected here, the summary reuses their memory instead of adding its
        # own on top (one pass's peak, and the allocator arenas it leaves, stay lower).
        heap.release()


def _summarize(
    unit: ReplayUnit, result: ReplayOutcome, args: argparse.Namespace, domain_id: int
) -> report.BagSummary:
    """Summarise ``unit``'s products; write its ``manifest.json`` and ``summary.json``."""
    t0 = time.monotonic()
    try:
        summary = report.summarize(unit.name, unit.bags[0], unit.out, plots=not args.no_plots)
    except GncReplayError as exc:
        summary = report.BagSummary(unit.name, str(unit.bags[0]), problems=[str(exc)])
    # The input's own damage first (it is what the last stderr line names), then what
    # the nodes rejected, then what the summary could not do.
    summary.problems = (
        list(result.problems)
        + [f"{k}: {v}" for k, v in sorted(result.rejected.items())]
        + list(result.details)
        + summary.problems
    )
    qos_path = getattr(args, "qos_profile_overrides_path", None)
    manifest = products.Manifest(
        config={
            "mode": "processes" if args.processes else "in-process",
            "executor": args.executor,
            "rate": args.rate or "max",
            "domain_id": domain_id,
            "merge": bool(args.merge),
            "qos_overrides": None if qos_path is None else str(qos_path),
        },
        products=summary.products,
        skipped=summary.problems,
        interruptions=[dict(i) for i in result.interruptions],
        timings={
            "replay_wall": result.wall_s,
            "ackers_wait": result.wait_s,
            "bag_span": result.bag_span_s,
            "summary": time.monotonic() - t0,
        },
    )
    for b in unit.bags:
        manifest.add_input(b)
    if qos_path is not None:
        manifest.add_input(Path(qos_path))
    for cfg in config.config_files():
        manifest.add_input(cfg)
    manifest.write(unit.out / "manifest.json")
    products.write_json(
        unit.out / "summary.json",
        {"summary": summary.as_dict(), "manifest": str(unit.out / "manifest.json")},
    )
    return summary


def _say_partial(done: list[tuple[ReplayUnit, ReplayOutcome, report.BagSummary]]) -> None:
    """The last stderr line of a run that exits 3: the first problem, where, and its detail."""
    unit, result, first = next((u, r, p) for u, r, s in done for p in s.problems)
    where = "" if str(unit.bags[0]) in first else f"{unit.bags[0]}: "
    node = first.split(".", 1)[0]
    more = next((d for d in result.details if d.startswith(node + " ")), "")
    print(
        f"gnc-replay run: input damaged or partial: {where}{first}"
        + (f" ({more})" if more else ""),
        file=sys.stderr,
    )


def _say_useless(done: list[tuple[ReplayUnit, ReplayOutcome, report.BagSummary]]) -> None:
    """The last stderr line of a run that exits 1: which input gave nothing, and why."""
    empty = [str(u.bags[0]) for u, r, _ in done if not r.sent]
    why = next(
        (p for _, r, _ in done for p in r.problems),
        "no message could be replayed (the bag is empty or unreadable)",
    )
    print(
        "gnc-replay run: nothing useful could be produced from "
        f"{', '.join(empty) or 'the input'}: {why}",
        file=sys.stderr,
    )
