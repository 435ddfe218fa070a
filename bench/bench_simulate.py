"""Benchmark: simulate a 5-hour SID suspend (Rev 273, Group B, 8 Hz IRU) and write its bag.

Prints the median wall time of the simulation alone, of bag writing (mcap and sqlite3),
and the bag sizes. Goal: simulating a 5-hour suspend takes seconds.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from gnc_replay.sim import bagout, scenario, simulate
from timing import interleaved, report_ratio, wall

SCENARIO = Path(__file__).resolve().parents[1] / "config" / "scenarios" / "rev273_group_b.yaml"


def main() -> int:
    """Run the benchmark."""
    scn = scenario.load(SCENARIO)
    res = simulate.run(scn)
    tmp = Path(tempfile.mkdtemp(prefix="bench_sim_"))
    sizes: dict[str, int] = {}

    def write(storage: str) -> float:
        path = tmp / storage
        if path.exists():
            shutil.rmtree(path)
        t = wall(lambda: bagout.write(res, path, storage))
        sizes[storage] = sum(p.stat().st_size for p in path.iterdir())
        return t

    try:
        med = interleaved(
            {
                "simulate": lambda: wall(lambda: simulate.run(scn)),
                "write_mcap": lambda: write("mcap"),
                "write_sqlite3": lambda: write("sqlite3"),
            },
            repeats=3,
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    hours = scn.duration_s / 3600.0
    print(
        f"scenario {scn.name}: {hours:.2f} h, {scn.n_samples} IRU samples at 8 Hz, "
        f"suspend {scn.suspends[0].duration_s:.0f} s"
    )
    for name, value in med.items():
        print(f"  {name:14s} median {value:6.2f} s")
    for storage, size in sizes.items():
        print(f"  bag size {storage:8s} {size / 2**20:6.1f} MiB")
    total = med["simulate"] + med["write_mcap"]
    report_ratio("simulate + write mcap, s", total, 10.0, "< 1: 'takes seconds'")
    return 0


if __name__ == "__main__":
    sys.exit(main())
