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
