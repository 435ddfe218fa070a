"""Benchmark: what the ops dashboard costs the whole-graph replay (goal: ≤ 10 %).

``gnc-replay run BAG --no-plots`` (the composed graph, all nodes on one executor, the
player under ``--max``) with and without ``--dashboard``, interleaved, medians of
``--repeats`` rounds; each run is a fresh process on its own private domain. In the
dashboard case a client is connected to the page's event stream for the whole replay (an
ops engineer watching), so the batching and JSON encoding are paid too.

The figure is the graph's own replay time from the run's last progress line
(``N messages in T s``), which excludes start-up, the summary and the products.

Run: ``.venv/bin/python bench/bench_dashboard.py [--bag bags/rev273_group_b] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import os
import re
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


def replay(bag: Path, dashboard: bool, watched: list[int], extra: tuple[str, ...] = ()) -> float:
    """One ``gnc-replay run`` (``extra``: more of its options); the graph's replay time, s."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "gnc_replay.cli", "run", str(bag), "-o", out, "--no-plots"]
        stop = threading.Event()
        watcher = Watcher(stop)
        if dashboard:
            cmd += ["--dashboard", *extra]
            watcher.start()
        proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, check=False)
        stop.set()
        if dashboard:
            watcher.join(5.0)
            watched.append(watcher.events)
    found = DONE.findall(proc.stderr + proc.stdout)
    if proc.returncode != 0 or not found:
        raise SystemExit(f"run failed ({proc.returncode}): {proc.stderr[-800:]}")
    return float(found[-1][1])


def _logged(name: str, case: Callable[[], float]) -> Callable[[], float]:
    """``case``, printing each run's figure with the machine's load as it ends."""

    def run() -> float:
        t = case()
        print(f"    {name:18s} {t:7.2f} s  (load {os.getloadavg()[0]:.2f})", flush=True)
        return t

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--bag", type=Path, default=REPO / "bags" / "rev273_group_b")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--split",
        action="store_true",
        help="a third case: the dashboard without its raw pages (raw_pages false)",
    )
    args = parser.parse_args()
    watched: list[int] = []
    cases = {
        "graph": lambda: replay(args.bag, False, watched),
        "graph + dashboard": lambda: replay(args.bag, True, watched),
    }
    if args.split:
        no_raw = ("-p", "dashboard:raw_pages:=false")
        cases["dashboard, no raw"] = lambda: replay(args.bag, True, [], no_raw)
    med = interleaved({name: _logged(name, case) for name, case in cases.items()}, args.repeats)
    print(f"bag: {args.bag.name}, medians of {args.repeats} interleaved runs")
    for name, t in med.items():
        print(f"  {name:18s} {t:7.2f} s")
    print(f"  page events read by the connected client per run: {watched}")
    report_ratio("graph + dashboard / graph", med["graph + dashboard"], med["graph"], "<= 1.10")
    if args.split:
        report_ratio(
            "dashboard without raw pages / graph", med["dashboard, no raw"], med["graph"], "-"
        )


if __name__ == "__main__":
    main()
