"""Diagnostics beside the Monte Carlo (``bench/reacq_montecarlo.py``): which prior term
dominates each estimator's information floor, and the gyro's own ARW bridge over each
suspend for the Monte Carlo's noise seeds (``bench/reacq_accuracy.py --floors`` and
``--arw-bridges``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import reacq_accuracy as ra
from gnc_replay.core import reacq as rq
from gnc_replay.sim import campaign, scenario, simulate
from reacq_montecarlo import CAMPAIGN, ESTIMATORS, Calibration, _cov, _rms


# --------------------------------------------------------------------------- floor split
def _floor(
    product: rq.SuspendProduct, fit: rq.SuspendFit, config: rq.ReacqConfig, priors: Any
) -> float:
    cor = rq.correct(product.model, fit, config, priors)
    return float(np.sqrt(np.mean(np.sum(cor.sigma**2, axis=1))))


def floor_split(
    paths: Sequence[Path], config: rq.ReacqConfig, calibration: Calibration
) -> dict[str, dict[str, dict[str, float]]]:
    """Information floor (µrad, RMS over each group's suspends) of each estimator with one
    prior term made known (its σ / 1000): which term dominates the floor.

    One simulation per scenario (default truth and seed: the floor depends on the motion
    and the priors, hardly on the truth). Returns estimator → case → group → floor.
    """
    truth = campaign.load(CAMPAIGN)
    products = []
    for path in paths:
        res = simulate.run(scenario.load(path))
        products += [
            (res.scenario.group, p) for p in ra.run_pipeline(res, config) if p.fit.suspend_ended
        ]
    small = 1e-3
    cases = {
        "as configured": (config, 1.0),
        "drift known": (dataclasses.replace(config, drift_sigma=config.drift_sigma * small), 1.0),
        "ε, misalignments known": (
            dataclasses.replace(
                config,
                scale_factor_sigma=config.scale_factor_sigma * small,
                misalignment_sigma=config.misalignment_sigma * small,
            ),
            small**2,
        ),
        "start and bias error known": (
            dataclasses.replace(
                config,
                start_attitude_sigma=config.start_attitude_sigma * small,
                bias_error_sigma=config.bias_error_sigma * small,
            ),
            1.0,
        ),
    }
    split_of = ESTIMATORS[:3]  # the mission estimator needs a whole campaign
    out: dict[str, dict[str, dict[str, float]]] = {e: {} for e in split_of}
    for name, (cfg, gyro_scale) in cases.items():
        floors: dict[str, list[tuple[str, float]]] = {e: [] for e in split_of}
        models = [
            rq.build_model(p.model.history, cfg.n_gyro, cfg.scale_factor_mean) for _, p in products
        ]
        reacqs = [p.fit.reacq for _, p in products]
        joint = rq.fit_joint(models, reacqs, cfg)
        for (grp, p), model, jfit in zip(products, models, joint, strict=True):
            single = rq.fit_suspend(model, p.fit.reacq, cfg)
            g = calibration.prior(truth, int(model.history.stamp_ns[0]), np.random.default_rng(0))
            pri = rq.Priors(
                gyro=rq.GyroPrior(g.mean, g.covariance * gyro_scale, g.source, g.epoch_ns)
            )
            cal = rq.fit_suspend(model, p.fit.reacq, cfg, priors=pri)
            prod = dataclasses.replace(p, model=model)
            floors["per-suspend"].append((grp, _floor(prod, single, cfg, None)))
            floors["joint"].append((grp, _floor(prod, jfit, cfg, None)))
            floors["calibration"].append((grp, _floor(prod, cal, cfg, pri)))
        for est, vals in floors.items():
            out[est][name] = {
                grp: _rms([v for g_, v in vals if g_ in grp]) * 1e6
                for grp in ("A", "B", "D", "AD")
                if any(g_ in grp for g_, _ in vals)
            }
    return out


def print_floor_split(split: dict[str, dict[str, dict[str, float]]]) -> None:
    """The floor split as a table (µrad)."""
    print("\n#### Information floor with one prior term known (µrad, default truth and seeds)\n")
    groups = next(iter(next(iter(split.values())).values())).keys()
    print("| estimator | case | " + " | ".join("A+D" if g == "AD" else g for g in groups) + " |")
    print("|---|---|" + "---|" * len(groups))
    for est, cases in split.items():
        for name, vals in cases.items():
            print(f"| {est} | {name} | " + " | ".join(f"{vals[g]:.1f}" for g in groups) + " |")


# --------------------------------------------------------------------------- ARW bridges
def arw_bridges(
    paths: Sequence[Path], draws: Sequence[int], period_s: float = 2.0
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The gyro's own angle-random-walk bridge over each suspend of the draws' noise seeds.

    The IRU noise of draw d is the first stream of ``SeedSequence(scenario seed + 1000 (d +
    1))`` (:func:`gnc_replay.sim.simulate.run`); over a suspend of T s, its accumulated body
    ARW minus the straight line to its end, sampled every ``period_s`` (the history's
    period), is the term the band's σ_arw² τ (T − τ)/T stands for. No simulation is run: the
    noise alone is drawn. On a roll about body Z (Group B) the Z bridge stays on one inertial
    axis, so it is the whole roll-axis error left after the correction.

    Returns:
        suspend id → ((3,) mean over the draws of the bridge's mean square / the band's,
        (3,) pooled fraction of samples inside the band's ±σ), per body axis.
    """
    from gnc_replay.sim import sensors

    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for path in paths:
        scn = scenario.load(path)
        model = sensors.IruModel.from_config(scn.config["iru"])
        dt = scn.dt
        for sus in scn.suspends:
            ka, kb = round(sus.start_s / dt), round(sus.end_s / dt)
            every = max(1, round(period_s / dt))
            ms, within = [], []
            for d in draws:
                stream = np.random.SeedSequence(scn.seed + 1000 * (d + 1)).spawn(6)[0]
                noise = sensors.draw_noise(model, kb + 1, dt, np.random.default_rng(stream))
                cum = np.vstack((np.zeros(3), np.cumsum(noise.arw[ka:kb], axis=0)))[::every]
                tau = np.arange(cum.shape[0]) * every * dt
                bridge = cum - (tau / tau[-1])[:, None] * cum[-1]
                var = model.angle_random_walk**2 * tau * (tau[-1] - tau) / tau[-1]
                ms.append(np.mean(bridge**2, axis=0) / np.mean(var))
                within.append(np.mean(np.abs(bridge) <= np.sqrt(var)[:, None], axis=0))
            out[sus.suspend_id] = (np.mean(ms, axis=0), np.mean(within, axis=0))
    return out


def print_arw_bridges(paths: Sequence[Path], n_draws: int, more: int) -> None:
    """The ARW bridges of the Monte Carlo's draws beside those of ``more`` further draws."""
    print("\n#### The gyro's ARW bridge over each suspend (no simulation: the noise alone)\n")
    print("| suspend | draws | bridge mean square / σ_arw²T/6, x y z | inside ±σ, x y z |")
    print("|---|---|---|---|")
    for lo, hi in ((0, n_draws), (n_draws, n_draws + more)):
        for sid, (ms, within) in arw_bridges(paths, range(lo, hi)).items():
            print(f"| {sid} | {lo}–{hi - 1} | {_cov(ms)} | {_cov(within)} |")
