"""Throughput of the ΔV core: RCS pulses (Roth eq. 1) and whole-event computation.

Prints pulses/s through ``rcs_pulse_dv`` and through ``compute_events`` (segmentation,
eq. 1–3, uncertainty) on a synthetic day of RCS limit cycling plus a main-engine burn,
with an 8 Hz attitude history. Figures only; no pass/fail.
"""

from __future__ import annotations

import functools
import time

import numpy as np

from gnc_replay.core import dv, frames
from gnc_replay.core.telemetry import NS_PER_S, AacsModeState, ControlMode, Phase

T0 = 1.5e9
DT = 0.125


def synthetic(
    n_pulses: int, seed: int = 0
) -> tuple[list[AacsModeState], dv.PulseTable, dv.AccelTable, dv.AttitudeHistory]:
    rng = np.random.default_rng(seed)
    span = n_pulses * 0.5
    n_att = int(span / DT) + 2
    phi = rng.normal(0.0, 1e-5, (n_att - 1, 3))
    q = frames.integrate(frames.from_rotvec([0.1, 0.2, 0.3]), phi)
    att = dv.AttitudeHistory.from_arrays(T0 + DT * np.arange(n_att), q)
    slots = np.sort(rng.choice(int(span / DT) - 1, n_pulses, replace=False))
    pulses = dv.PulseTable.from_arrays(
        T0 + DT * slots, rng.integers(1, 9, n_pulses), rng.uniform(0.005, 0.1, n_pulses), DT
    )
    b0 = T0 + span / 2
    n_acc = 240
    accel = dv.AccelTable.from_arrays(
        b0 + DT * (1 + np.arange(n_acc)),
        DT,
        np.full(n_acc, 515),
        dv.load_propulsion_config().main_engine.thrust_direction_body,
        0.9945,
        0.0,
        True,
    )
    modes = []
    for k in range(0, int(span), 3600):
        modes.append(AacsModeState(round((T0 + k) * NS_PER_S), ControlMode.RCS, Phase.NONE, ""))
    modes += [
        AacsModeState(round((b0 - 60) * NS_PER_S), ControlMode.RCS, Phase.OFFSET_TURN, "OTM-1"),
        AacsModeState(round(b0 * NS_PER_S), ControlMode.MAIN_ENGINE, Phase.BURN, "OTM-1"),
        AacsModeState(round((b0 + 30) * NS_PER_S), ControlMode.RCS, Phase.POST_BURN, "OTM-1"),
        AacsModeState(round((b0 + 90) * NS_PER_S), ControlMode.RCS, Phase.NONE, ""),
    ]
    modes.sort(key=lambda m: m.stamp_ns)
    return modes, pulses, accel, att


def best_of(fn: object, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()  # type: ignore[operator]
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    cfg = dv.load_propulsion_config()
    print("bench_dv: ΔV core throughput (best of 3)")
    for n in (10_000, 100_000, 1_000_000):
        modes, pulses, accel, att = synthetic(n)
        t1 = best_of(functools.partial(dv.rcs_pulse_dv, pulses, cfg, att))
        t2 = best_of(functools.partial(dv.compute_events, modes, pulses, accel, att, cfg))
        res = dv.compute_events(modes, pulses, accel, att, cfg)
        print(
            f"  {n:>9} pulses: eq. 1 {n / t1:>12,.0f} pulses/s ({t1 * 1e3:7.1f} ms); "
            f"compute_events {n / t2:>12,.0f} pulses/s ({t2 * 1e3:7.1f} ms, "
            f"{len(res.events)} events)"
        )


if __name__ == "__main__":
    main()
