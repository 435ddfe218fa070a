"""Monte-Carlo NEES of the ΔV events against simulator truth.

The simulator (``gnc_replay.sim``) runs in-process and feeds the core
(:func:`gnc_replay.core.dv.compute_events`) directly, no ROS: ``/aacs/mode``,
``/thrusters/pulses``, ``/accel/counts`` as the bag writer would encode them and the onboard
attitude (``/aacs/attitude``, every 2 s) for the rotation to ICRF.

The simulator's true propulsion values are *fixed* per scenario (``TrueProp`` defaults:
RCS thrust × 1.012, mass × 0.997, accelerometer scale −0.095 %, ...); a Monte Carlo over
seeds alone would only resample the gimbal motion and sensor noise, and the NEES of a
fixed error is not a test of a covariance. So each run draws them, in the scenario's
``truth:`` section, from the uncertainties the propulsion config states:

* RCS thrust: onboard × (1 + N(0, 1.7 %)) (``telemetry_accuracy.propulsion_model_sigma_fraction``,
  Roth §III-C);
* mass: onboard × (1 + N(0, 0.5 %)) (``spacecraft.mass_sigma_fraction``, Roth §II);
* accelerometer scale error: N(−0.095 %, 0.03 %) (Goodson's magnitude bias and his ML
  proportional-magnitude sigma, ``gates_model.models.goodson_ml``);
* accelerometer bias, ME thrust, misalignment: the simulator defaults (the bias is
  estimated from the quiescent samples; the ME thrust only times the burn; 0.9° is what
  eq. 3 removes).

Which telemetry-accuracy model: the ``simulator`` model of ``cassini_propulsion.yaml``
(``telemetry_accuracy_models.simulator``), calibrated with Roth eq. 4–5 (σ_ODP = 0, truth as
the "navigation" solution) on seeds 1000–1015 — disjoint from the seeds tested here —
by ``python test/e2e/test_dv_montecarlo.py --calibrate``. Roth's Cassini model (the
default) describes error sources the simulator does not have (the 6.47 mm/s ME magnitude
scatter of a flawed record, thruster misalignments); against simulator truth it is
inflated, which a test below shows.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.stats import chi2

from gnc_replay.core import accuracy as acc
from gnc_replay.core import dv, frames
from gnc_replay.core.telemetry import NS_PER_S, AacsModeState, ControlMode, Phase
from gnc_replay.dv_cli import ROTH_COLUMNS
from gnc_replay.io.propulsion_config import load_propulsion_config
from gnc_replay.sim import scenario, simulate

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ("me_maneuver_otm480", "rcs_tcm_otm482", "wheel_bias")
N_SEEDS = int(os.environ.get("GNC_DV_MC_SEEDS", "5"))
TEST_SEEDS = tuple(range(N_SEEDS))
CALIBRATION_SEEDS = tuple(range(1000, 1016))
ATTITUDE_PERIOD_S = 2.0


@dataclasses.dataclass(frozen=True)
class Sample:
    """One event of one run against its truth."""

    scenario: str
    seed: int
    event: dv.DvEvent
    truth: simulate.DvTruth
    inputs: tuple[Any, ...]


def draw_truth(scn: scenario.Scenario, seed: int) -> scenario.Scenario:
    """The scenario with true propulsion values drawn for ``seed`` (module docstring)."""
    rng = np.random.default_rng([seed, 70007])
    p = scn.propulsion
    truth = dict(scn.truth)
    truth["rcs_thrust_n"] = float(p["rcs"]["thrust_n"]) * (1.0 + 0.017 * rng.standard_normal())
    truth["mass_kg"] = float(p["spacecraft"]["mass_kg"]) * (1.0 + 0.005 * rng.standard_normal())
    truth["accel_scale_error"] = -0.00095 + 0.0003 * rng.standard_normal()
    return dataclasses.replace(scn, truth=truth)


def core_inputs(
    res: simulate.SimResult,
) -> tuple[list[AacsModeState], dv.PulseTable, dv.AccelTable, dv.AttitudeHistory]:
    """What the bag carries (sim/bagout.py), as core inputs."""
    tl = res.timeline
    dt = tl.dt
    stamps = res.stamp_ns(np.arange(tl.n + 1))
    commanded = {d.event_id: d.commanded_icrf for d in res.dv}
    key = np.stack((tl.control, tl.phase, tl.event_of), axis=1)
    change = np.concatenate(([0], np.flatnonzero(np.any(np.diff(key, axis=0) != 0, axis=1)) + 1))
    modes = []
    for seq, k in enumerate(change.tolist()):
        ev = int(tl.event_of[k])
        eid = tl.event_ids[ev] if ev >= 0 else ""
        cmd = commanded.get(eid)
        modes.append(
            AacsModeState(
                int(stamps[k]),
                ControlMode(int(tl.control[k])),
                Phase(int(tl.phase[k])),
                eid,
                cmd if cmd is not None and np.any(cmd) else None,
                False,
                seq,
            )
        )
    on = res.propulsion.pulses
    ids = np.array([t["id"] for t in res.scenario.propulsion["rcs"]["thrusters"]])
    kk, jj = np.nonzero(on > 0.0)
    pulses = dv.PulseTable.from_arrays(stamps[kk] / NS_PER_S, ids[jj], on[kk, jj], dt, kk)
    a = res.propulsion.accel
    accel = dv.AccelTable.from_arrays(
        [stamps[s.k + 1] / NS_PER_S for s in a],
        [s.interval for s in a],
        [s.dn for s in a],
        np.array([s.u_body for s in a], dtype=np.float64).reshape(-1, 3),
        [s.z_pre_aim for s in a],
        [s.delta_z for s in a],
        [s.engine_on for s in a],
    )
    every = round(ATTITUDE_PERIOD_S / dt)
    ks = np.arange(every, tl.n + 1, every)
    att = dv.AttitudeHistory.from_arrays(stamps[ks] / NS_PER_S, res.onboard.q[ks])
    return modes, pulses, accel, att


def run_set(seeds: tuple[int, ...], config: dv.PropulsionConfig) -> Iterator[Sample]:
    """Simulate every scenario for every seed and compute its events."""
    for name in SCENARIOS:
        base = scenario.load(ROOT / "config" / "scenarios" / f"{name}.yaml")
        for seed in seeds:
            res = simulate.run(draw_truth(base, seed), seed=seed)
            inputs = core_inputs(res)
            truth = {d.event_id: d for d in res.dv}
            for e in dv.compute_events(*inputs, config).events:
                yield Sample(name, seed, e, truth[e.event_id], inputs)


def nees(e: dv.DvEvent, truth: np.ndarray) -> float:
    """(x̂ − x)ᵀ P⁻¹ (x̂ − x), 3 dof."""
    err = e.dv_icrf - truth
    return float(err @ np.linalg.solve(e.covariance_icrf, err))


def chi2_band(n: int, dof: int = 3, level: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the mean NEES of ``n`` independent events."""
    a = (1.0 - level) / 2.0
    return float(chi2.ppf(a, dof * n) / n), float(chi2.ppf(1.0 - a, dof * n) / n)


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b) / float(np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


# --- the tests -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sim_config() -> dv.PropulsionConfig:
    return load_propulsion_config(telemetry_model="simulator")


@pytest.fixture(scope="module")
def samples(sim_config: dv.PropulsionConfig) -> list[Sample]:
    out = list(run_set(TEST_SEEDS, sim_config))
    assert {s.event.event_id for s in out} == {"OTM-480", "OTM-482", "RWA-BIAS-482", "RWA-BIAS-490"}
    assert len(out) == 4 * N_SEEDS
    return out


def _report(title: str, by_kind: dict[str, list[float]]) -> None:
    allv = [v for vs in by_kind.values() for v in vs]
    lo, hi = chi2_band(len(allv))
    print(f"\n{title}: mean NEES {np.mean(allv):.2f} (n={len(allv)}, band [{lo:.2f}, {hi:.2f}])")
    for k, vs in by_kind.items():
        klo, khi = chi2_band(len(vs))
        print(f"  {k:<22} {np.mean(vs):6.2f} (n={len(vs)}, band [{klo:.2f}, {khi:.2f}])")


def _by_kind(values: list[tuple[str, float]]) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for k, v in values:
        out.setdefault(k, []).append(v)
    return out


def test_nees_mean_inside_chi2_band(samples: list[Sample]) -> None:
    """Pooled and per kind: neither optimistic nor inflated."""
    assert all(not s.event.flagged for s in samples), [s.event.flag_reason for s in samples]
    by_kind = _by_kind([(s.event.kind.name, nees(s.event, s.truth.dv_icrf)) for s in samples])
    _report("simulator telemetry model", by_kind)
    allv = [v for vs in by_kind.values() for v in vs]
    lo, hi = chi2_band(len(allv))
    assert lo <= float(np.mean(allv)) <= hi
    for kind, vs in by_kind.items():
        klo, khi = chi2_band(len(vs))
        assert klo <= float(np.mean(vs)) <= khi, (kind, np.mean(vs), klo, khi)


def test_roth_cassini_model_fails_against_the_simulator(samples: list[Sample]) -> None:
    """Same runs, Roth's Cassini model (the default): RCS maneuvers and wheel biases
    inflated (Table 4's 0.17° and §III-C's 1° pointing, error sources the simulator does
    not have); ME maneuvers optimistic (Roth's 6.47 mm/s / 0.05° lose to Goodson's Gates
    model, so the estimate is the commanded burn, and the simulator's execution errors —
    the unremoved +0.14 % accelerometer bias, ~1 mrad pointing — exceed Goodson's fit).
    Why the NEES test uses the simulator model."""
    roth = load_propulsion_config()
    values = []
    exec_mag, exec_ang = [], []
    for s in samples:
        for e in dv.compute_events(*s.inputs, roth).events:
            if e.event_id == s.event.event_id:
                values.append((e.kind.name, nees(e, s.truth.dv_icrf)))
        if s.event.kind == dv.EventKind.MAIN_ENGINE_MANEUVER:
            burn, cmd = s.truth.components["burn"], s.truth.commanded_icrf
            exec_mag.append(float(np.linalg.norm(burn) - np.linalg.norm(cmd)) * 1e3)
            exec_ang.append(math.radians(angle_deg(burn, cmd)) * 1e3)
    by_kind = _by_kind(values)
    _report("Roth 2008 (Cassini) telemetry model", by_kind)
    print(
        f"simulated ME burn execution error: magnitude {np.mean(exec_mag):+.2f} ± "
        f"{np.std(exec_mag, ddof=1):.2f} mm/s, pointing {np.mean(exec_ang):.2f} mrad mean"
    )
    for kind, vs in by_kind.items():
        lo, hi = chi2_band(len(vs))
        if kind == dv.EventKind.MAIN_ENGINE_MANEUVER.name:
            assert float(np.mean(vs)) > hi, (kind, np.mean(vs))
        else:
            assert float(np.mean(vs)) < lo, (kind, np.mean(vs))


def test_misalignment_correction_removes_the_pointing_bias(
    samples: list[Sample], sim_config: dv.PropulsionConfig
) -> None:
    """The ME part before eq. 3 is ~0.9° off the true burn ΔV, after it ≲ 0.05°; without
    the correction the ME events' NEES leaves the band by orders of magnitude."""
    me = [s for s in samples if s.event.kind == dv.EventKind.MAIN_ENGINE_MANEUVER]
    assert len(me) == N_SEEDS
    before, after = [], []
    for s in me:
        m = s.event.misalignment
        assert m is not None and m.applied and m.axis_source == "attitude"
        burn = s.truth.components["burn"]
        before.append(angle_deg(m.dv_biased_icrf, burn))
        after.append(angle_deg(m.dv_corrected_icrf, burn))
    print(
        f"\nME burn direction vs truth: uncorrected {np.mean(before):.4f} ± "
        f"{np.std(before, ddof=1):.4f} deg, corrected {np.mean(after):.4f} ± "
        f"{np.std(after, ddof=1):.4f} deg (n={len(me)})"
    )
    assert abs(float(np.mean(before)) - 0.9) < 0.05
    assert float(np.mean(after)) < 0.05
    assert all(a < 0.2 * b for a, b in zip(after, before, strict=True))
    off = dataclasses.replace(
        sim_config, main_engine=dataclasses.replace(sim_config.main_engine, misalignment_rad=0.0)
    )
    raw = [nees(dv.compute_events(*s.inputs, off).events[0], s.truth.dv_icrf) for s in me]
    _, hi = chi2_band(len(raw))
    print(f"ME NEES without eq. 3: {np.mean(raw):.1f} (band upper {hi:.2f})")
    assert float(np.mean(raw)) > 10.0 * hi


# --- calibration of the simulator telemetry model --------------------------------------------


def calibrate(out_dir: Path) -> None:
    """Roth eq. 4–5 per event kind over the calibration seeds (σ_ODP = 0): one
    ``dv-accuracy`` CSV per kind in ``out_dir`` and the fitted numbers on stdout."""
    out_dir.mkdir(parents=True, exist_ok=True)
    config = load_propulsion_config()
    rows: dict[str, list[list[Any]]] = {}
    frac: dict[str, list[float]] = {}
    for s in run_set(CALIBRATION_SEEDS, config):
        k = s.event.kind.name.lower()
        t = s.event.dv_telemetry_icrf
        if s.event.kind == dv.EventKind.MAIN_ENGINE_MANEUVER:
            # the ME telemetry model applies to the burn; the other phases carry the RCS one
            t = sum((c.dv_icrf for c in s.event.components if c.phase == Phase.BURN), np.zeros(3))
            nav = s.truth.components["burn"]
        else:
            nav = s.truth.dv_icrf
        tm, (tra, tdec) = float(np.linalg.norm(t)), frames.ra_dec_deg(t)
        nm, (nra, ndec) = float(np.linalg.norm(nav)), frames.ra_dec_deg(nav)
        name = f"{s.scenario}/{s.seed}/{s.event.event_id}"
        rows.setdefault(k, []).append(
            [name, tm * 1e3, tra, tdec, nm * 1e3, nra, ndec, 0.0, 0.0, 0.0]
        )
        frac.setdefault(k, []).append((nm - tm) / nm)
    header = list(ROTH_COLUMNS)
    for k, rs in rows.items():
        path = out_dir / f"sim_{k}.csv"
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rs)
        samples = [acc.ComparisonSample(r[0], *map(float, r[1:])) for r in rs]
        res = acc.telemetry_accuracy(samples)
        f = np.array(frac[k])
        print(f"{k} (n={len(rs)}, {path}): navigation - telemetry")
        for p, a in res.items():
            rms = math.hypot(a.bias, a.sigma_tel)
            print(f"  {p.value:<14} bias {a.bias:+.5f} sigma {a.sigma_tel:.5f} rms {rms:.5f}")
        print(f"  magnitude fraction: mean {f.mean() * 100:+.4f} % sd {f.std(ddof=1) * 100:.4f} %")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calibrate", type=Path, metavar="DIR", required=True)
    calibrate(ap.parse_args().calibrate)
    sys.exit(0)
