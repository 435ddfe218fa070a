"""Benchmark: what the ops dashboard costs the whole-graph replay (goal: ≤ 10 %).

``gnc-replay run BAG --no-plots`` (the composed graph, all nodes on one executor, the
player under ``--max``) with and without ``--dashboard``, interleaved, medians of
``--repeats`` rounds; each run is a fresh process on its own private domain. In the
dashboard case a client is connected to the page's event stream for the whole replay (an
ops engineer watching), so the batching and JSON encoding are paid too.

The figure is the graph's own replay time from the run's last progress line
(``N messages in T s``), which excludes start-up, the summary and the products; beside it
the run's CPU time (the process and its children: start-up and summary included), which a
loaded machine disturbs less. ``--split`` adds the dashboard with its raw pages taken from
the topics (``raw_source: topic``) rather than from the bag.

Run: ``.venv/bin/python bench/bench_dashboard.py [--bag bags/rev273_group_b] [--repeats 5]
[--split]``.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import interleaved, report_ratio

REPO = Path(__file__).resolve().parents[1]
DONE = re.compile(r"(\d+) messages in ([0-9.]+) s")
PAGE = "http://127.0.0.1:8780/"  # config/dashboard.yaml port
TOPICS = "dashboard, raw via topics"


class Watcher(threading.Thread):
    """An SSE client on the dashboard's /events for as long as the page is served."""

    def __init__(self, stop: threading.Event) -> None:
        super().__init__(daemon=True)
        self.stop, self.events, self.bytes = stop, 0, 0

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                with urllib.request.urlopen(PAGE + "events", timeout=2.0) as resp:
                    for line in resp:
                        self.bytes += len(line)
                        self.events += line.startswith(b"event: ")
                        if self.stop.is_set():
                            return
            except OSError:
                time.sleep(0.05)  # the page is not up yet (or gone): try again


def replay(
    bag: Path, dashboard: bool, watched: list[int], cpu: list[float], extra: tuple[str, ...] = ()
) -> float:
    """One ``gnc-replay run`` (``extra``: more of its options); the graph's replay time, s.

    Appends the run's CPU time (user + system of the process and the children it waited
    for, s: start-up and summary included) to ``cpu``.
    """
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "gnc_replay.cli", "run", str(bag), "-o", out, "--no-plots"]
        stop = threading.Event()
        watcher = Watcher(stop)
        if dashboard:
            cmd += ["--dashboard", *extra]
            watcher.start()
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, check=False)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
        stop.set()
        if dashboard:
            watcher.join(5.0)
            watched.append(watcher.events)
    found = DONE.findall(proc.stderr + proc.stdout)
    if proc.returncode != 0 or not found:
        raise SystemExit(f"run failed ({proc.returncode}): {proc.stderr[-800:]}")
    return float(found[-1][1])


def _logged(name: str, case: Callable[[], float], cpu: list[float]) -> Callable[[], float]:
    """``case``, printing each run's figures with the machine's load as it ends."""

    def run() -> float:
        t = case()
        load = os.getloadavg()[0]
        print(f"    {name:24s} {t:7.2f} s  cpu {cpu[-1]:6.2f} s  (load {load:.2f})", flush=True)
        return t

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--bag", type=Path, default=REPO / "bags" / "rev273_group_b")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--split",
        action="store_true",
        help="a third case: the dashboard with its raw pages from the topics (raw_source "
        "topic, the subscriptions of session 10) instead of the bag",
    )
    args = parser.parse_args()
    watched: list[int] = []
    cpu: dict[str, list[float]] = {"graph": [], "graph + dashboard": []}
    cases = {
        "graph": lambda: replay(args.bag, False, watched, cpu["graph"]),
        "graph + dashboard": lambda: replay(args.bag, True, watched, cpu["graph + dashboard"]),
    }
    if args.split:
        topics = ("-p", "dashboard:raw_source:=topic")
        cpu[TOPICS] = []
        cases[TOPICS] = lambda: replay(args.bag, True, [], cpu[TOPICS], topics)
    logged = {name: _logged(name, case, cpu[name]) for name, case in cases.items()}
    med = interleaved(logged, args.repeats)
    print(f"bag: {args.bag.name}, medians of {args.repeats} interleaved runs (replay; CPU)")
    for name, t in med.items():
        print(f"  {name:24s} {t:7.2f} s  cpu {statistics.median(cpu[name]):6.2f} s")
    print(f"  page events read by the connected client per run: {watched}")
    report_ratio("graph + dashboard / graph", med["graph + dashboard"], med["graph"], "<= 1.10")
    cpu_med = {name: statistics.median(v) for name, v in cpu.items()}
    report_ratio("  CPU", cpu_med["graph + dashboard"], cpu_med["graph"], "-")
    if args.split:
        report_ratio(f"{TOPICS} / graph", med[TOPICS], med["graph"], "-")
        report_ratio("  CPU", cpu_med[TOPICS], cpu_med["graph"], "-")


if __name__ == "__main__":
    main()
