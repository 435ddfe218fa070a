"""Shared helpers for the benchmarks: interleaved repeats, medians, a ratio line."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def interleaved(cases: dict[str, Callable[[], float]], repeats: int = 5) -> dict[str, float]:
    """Run each case once per round, ``repeats`` rounds; return the median per case.

    Each case returns its own figure (seconds, or a rate); interleaving spreads the
    machine's noise over all cases alike.
    """
    results: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(repeats):
        for name, case in cases.items():
            results[name].append(case())
    return {name: statistics.median(values) for name, values in results.items()}


def wall(fn: Callable[[], object]) -> float:
    """Wall time of one call, s."""
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def report_ratio(label: str, value: float, limit: float, goal: str) -> None:
    """Print ``label: value vs limit = ratio (goal)``."""
    print(f"{label}: {value:.4g} vs limit {limit:.4g} -> ratio {value / limit:.2f} (goal {goal})")


def least_squares_slope(xs: list[float], ys: list[float]) -> float:
    """Slope of the least-squares line through (xs, ys), in y units per x unit."""
    n = len(xs)
    if n < 2:
        raise ValueError("a slope needs at least two points")
    mx = sum(xs) / n
    my = sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    if sxx == 0:
        raise ValueError("a slope needs two distinct x values")
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sxx


def rss_bytes() -> int:
    """Resident set size of this process, bytes (psutil when installed, else /proc)."""
    try:
        import psutil
    except ImportError:
        import os

        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    return int(psutil.Process().memory_info().rss)


def percentile(values: list[float], q: float) -> float:
    """The ``q``-th percentile (0-100) of ``values``, linear interpolation between ranks."""
    if not values:
        return float("nan")
    s = sorted(values)
    k = (len(s) - 1) * q / 100.0
    lo = int(k)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)
