"""Shared fixtures: scenarios simulated once per session (decimated IRU rate for speed)."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import yaml

from gnc_replay.sim import scenario, simulate

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"


def load_scenario(name: str, iru_rate_hz: float | None = None) -> scenario.Scenario:
    """A shipped scenario, optionally with a lower IRU rate (2 Hz keeps tests fast)."""
    path = SCENARIOS / f"{name}.yaml"
    text = path.read_text()
    data: dict[str, Any] = yaml.safe_load(text)
    if iru_rate_hz is not None:
        data["timing"] = {"iru_rate_hz": iru_rate_hz, "samples_per_packet": 2}
    return scenario.parse(data, text, name, str(path))


@functools.cache
def run_decimated(name: str) -> simulate.SimResult:
    """Simulate a scenario at a 2 Hz IRU rate (cached)."""
    return simulate.run(load_scenario(name, 2.0))
