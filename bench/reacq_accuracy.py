"""Accuracy of the reacquisition back-correction against simulator truth.

Every Grand Finale scenario (``config/scenarios/rev2*.yaml``, Burk Table 1) is simulated
in-process, its telemetry fed to :class:`gnc_replay.core.reacq.ReacqPipeline` as the
``reacquisition`` node would (``/aacs/attitude`` every 2 s, IRU delta angles, SRU fixes,
one reacquisition event per suspend), and the uncorrected (onboard gyro-only) and
corrected histories are compared with ``/truth/attitude`` over the suspend. Both the
per-suspend fits and the joint fit over all suspends of the suite (:func:`fit_joint`,
shared scale factors) are graded.

Printed per suspend: group, duration, |θ_reacq| (simulated fix-based vs Burk Table 1),
uncorrected and corrected RMS of the error angle's magnitude, their ratio, corrected max,
per-axis RMS, fraction of samples inside the 1σ band per axis, and two floors:

* noise floor: what the gyro noise alone leaves — the angle-random-walk bridge
  σ_arw·√(T/6) per axis plus the reacquisition measurement's error (RMS over the suspend
  of (τ/T)·v: √(C_ii/3) per axis), as the RMS magnitude √Σ_i (σ²T/6 + C_ii/3);
* model floor: the RMS magnitude of the fit's own 1σ band — what the priors and the one
  3-vector θ_reacq leave; the two coincide when the parameters are observable. For a
  linear-Gaussian model the posterior mean is the minimum-mean-square-error estimator,
  so this is also the lowest RMS any estimator using the same data and priors can
  expect (a Bayesian Cramér–Rao bound).

Usage::

    .venv/bin/python bench/reacq_accuracy.py [--seeds N] [--revs 272 283] [--priors] [--floors]
    .venv/bin/python bench/reacq_accuracy.py --monte-carlo 15 [--calibration-age 30]

``--seeds N`` adds N more seeds per scenario for the coverage statistic (the table shows
the default seeds). Takes ~2 s per scenario and seed on one core. ``--priors`` prints the
derivation of the onboard-filter priors (start attitude error, bias-estimate error) from
``config/cassini_sensors.yaml``; ``--floors`` the model floor of groups A and D under
other priors (what the goal of 40 µrad would take), and each estimator's floor with one
prior term known. ``--monte-carlo N`` (``reacq_montecarlo.py``, issue 23 item 6): N draws
of the campaign with the truth drawn from the fit's priors, three estimators (per-suspend,
joint, a calibration ``--calibration-age`` days old, the mission's one store), the goals
met or not; ~40 s per draw. ``--arw-bridges N --revs 273 284``: the gyro's own ARW bridge
over each suspend for the noise seeds of the Monte Carlo's first N draws and of 285 more
(no simulation), its mean square against the band's and its ±σ coverage.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from gnc_replay.core import evaluation, frames
from gnc_replay.core import reacq as rq
from gnc_replay.params import node_defaults
from gnc_replay.sim import params as sim_params
from gnc_replay.sim import scenario, simulate

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"
GOAL_RATIO = {"A": 0.05, "B": 0.05, "C": 0.15, "D": 0.05}
GOAL_ABS_RAD = 40e-6
ORDER = ("272", "285", "273", "284", "274", "275", "278", "280", "276", "277", "279", "281")
ORDER += ("282", "283")


def scenario_paths(revs: list[str] | None = None) -> list[Path]:
    """The Grand Finale scenarios in Burk's group order (A, B, C, D)."""
    paths = {p.name[3:6]: p for p in SCENARIOS.glob("rev2*_group_*.yaml")}
    return [paths[r] for r in (revs or list(ORDER)) if r in paths]


def node_config() -> rq.ReacqConfig:
    """The node's configuration (``config/reacquisition.yaml``)."""
    return rq.ReacqConfig.from_mapping(node_defaults("reacquisition"))


def run_pipeline(res: simulate.SimResult, config: rq.ReacqConfig) -> list[rq.SuspendProduct]:
    """Feed a simulation to the pipeline as the node would, and flush it."""
    dt = res.timeline.dt
    n = res.timeline.n
    stamps = res.stamp_ns(np.arange(n + 1))
    pipe = rq.ReacqPipeline(config)
    every = max(1, round(float(res.scenario.config["timing"]["attitude_period_s"]) / dt))
    onboard = res.onboard
    for k in range(every, n + 1, every):
        pipe.add_history(int(stamps[k]), onboard.q[k], bool(onboard.gyro_only[k]))
    pipe.add_iru(stamps[1:], res.delta_meas)
    fx = res.fixes
    for i in range(fx.k.size):
        pipe.add_fix(int(stamps[fx.k[i]]), bool(fx.valid[i]), fx.q[i], fx.sigma)
    for s in res.suspends:
        i = int(np.flatnonzero(fx.k == s.k_reacq)[0])
        pipe.add_event(s.suspend_id, int(stamps[s.k_start]), int(stamps[s.k_reacq]), fx.q[i])
    return pipe.flush()


@dataclass(frozen=True)
class Row:
    """Accuracy of one corrected suspend against truth (rad unless stated)."""

    rev: str
    group: str
    method: str
    duration: float
    reacq_magnitude: float
    table1_magnitude: float
    uncorrected_rms: float
    corrected_rms: float
    corrected_max: float
    rms_axis: np.ndarray
    within: np.ndarray
    noise_floor: float
    model_floor: float
    error: np.ndarray
    sigma: np.ndarray

    @property
    def ratio(self) -> float:
        """Corrected / uncorrected RMS."""
        return self.corrected_rms / self.uncorrected_rms

    @property
    def meets(self) -> bool:
        """Both goals for this suspend: the RMS ratio of its group and 40 µrad corrected RMS."""
        return self.ratio <= GOAL_RATIO[self.group] and self.corrected_rms <= GOAL_ABS_RAD


def noise_floor(product: rq.SuspendProduct, config: rq.ReacqConfig) -> float:
    """RMS magnitude left by the ARW bridge and the reacquisition measurement error."""
    t_end = product.fit.duration
    per_axis = config.angle_random_walk**2 * t_end / 6.0
    meas = np.diag(product.fit.reacq.covariance) / 3.0 if product.fit.reacq else np.zeros(3)
    return float(np.sqrt(np.sum(per_axis + meas)))


def grade(res: simulate.SimResult, product: rq.SuspendProduct, config: rq.ReacqConfig) -> Row:
    """Uncorrected and corrected error over the suspend against truth."""
    stamps = res.stamp_ns(np.arange(res.timeline.n + 1))
    cor = product.corrected
    q_true, _ = evaluation.interpolate_attitude(stamps, res.q_true, cor.stamp_ns)
    err = frames.attitude_error(q_true, cor.attitude)
    corrected = evaluation.attitude_error_stats(
        cor.stamp_ns, cor.attitude, stamps, res.q_true, cor.sigma
    )
    # The onboard history over the same span (its samples are the corrected ones' inputs).
    uncorrected = evaluation.attitude_error_stats(
        cor.stamp_ns, product.model.history.attitude, stamps, res.q_true
    )
    scn = res.scenario
    table1 = float(np.linalg.norm(scn.table1_mrad)) * 1e-3 if scn.table1_mrad else np.nan
    band = np.sqrt(np.mean(np.sum(cor.sigma**2, axis=1)))
    return Row(
        rev=product.fit.suspend_id,
        group=str(scn.group),
        method=product.fit.method.name.lower(),
        duration=product.fit.duration,
        reacq_magnitude=product.fit.reacq_magnitude,
        table1_magnitude=table1,
        uncorrected_rms=uncorrected.rms_rad,
        corrected_rms=corrected.rms_rad,
        corrected_max=corrected.max_rad,
        rms_axis=corrected.rms_axis_rad,
        within=corrected.within_1sigma,
        noise_floor=noise_floor(product, config),
        model_floor=float(band),
        error=err,
        sigma=cor.sigma,
    )


def evaluate(
    paths: list[Path], config: rq.ReacqConfig, seed_offset: int = 0
) -> tuple[list[Row], list[Row]]:
    """Per-suspend and joint-fit rows for the scenarios (seed = default + offset)."""
    sims: list[simulate.SimResult] = []
    products: list[rq.SuspendProduct] = []
    for path in paths:
        scn = scenario.load(path)
        res = simulate.run(scn, seed=scn.seed + seed_offset)
        for product in run_pipeline(res, config):
            if product.fit.suspend_ended:
                sims.append(res)
                products.append(product)
    single = [grade(r, p, config) for r, p in zip(sims, products, strict=True)]
    reacqs = [p.fit.reacq for p in products if p.fit.reacq is not None]
    fits = rq.fit_joint([p.model for p in products], reacqs, config)
    joint = []
    for res, p, fit in zip(sims, products, fits, strict=True):
        cor = rq.correct(p.model, fit, config)
        jp = rq.SuspendProduct(fit, cor, rq.summarize(fit, cor, config), p.model)
        joint.append(grade(res, jp, config))
    return single, joint


def coverage(rows: list[Row]) -> np.ndarray:
    """Pooled fraction of samples inside the 1σ band per axis (each suspend weighs alike)."""
    return np.mean([r.within for r in rows], axis=0)


def _u(x: float) -> str:
    return f"{x * 1e6:.1f}"


def print_table(rows: list[Row], title: str) -> None:
    """Markdown table (µrad, %)."""
    print(f"\n#### {title}\n")
    print(
        "| rev | grp | T (h) | \\|θ_reacq\\| sim / Table 1 (mrad) | uncorr. RMS (µrad) "
        "| corr. RMS (µrad) | ratio | corr. max (µrad) | per-axis RMS x y z (µrad) "
        "| 1σ coverage x y z | noise floor (µrad) | model floor (µrad) | method | goals |"
    )
    print("|" + "---|" * 15)
    for r in rows:
        axis = " ".join(_u(v) for v in r.rms_axis)
        cov = " ".join(f"{v:.2f}" for v in r.within)
        print(
            f"| {r.rev[3:]} | {r.group} | {r.duration / 3600:.2f} "
            f"| {r.reacq_magnitude * 1e3:.2f} / {r.table1_magnitude * 1e3:.2f} "
            f"| {_u(r.uncorrected_rms)} | {_u(r.corrected_rms)} | {r.ratio * 100:.1f} % "
            f"| {_u(r.corrected_max)} | {axis} | {cov} | {_u(r.noise_floor)} "
            f"| {_u(r.model_floor)} | {r.method} | {'met' if r.meets else 'not met'} |"
        )
    cov = coverage(rows)
    print(f"\nPooled 1σ coverage per axis: {' '.join(f'{v:.2f}' for v in cov)} (goal ≈ 0.68)")
    print(group_summary(rows))


def group_summary(rows: list[Row]) -> str:
    """Goals met, RMS over the group and coverage, per group."""
    parts = []
    for grp in "ABCD":
        sel = [r for r in rows if r.group == grp]
        if not sel:
            continue
        met = sum(r.meets for r in sel)
        rms = np.sqrt(np.mean([r.corrected_rms**2 for r in sel]))
        floor = np.sqrt(np.mean([r.model_floor**2 for r in sel]))
        cov = " ".join(f"{v:.2f}" for v in coverage(sel))
        parts.append(
            f"{grp}: goals met {met}/{len(sel)}, RMS {_u(rms)} µrad (model floor {_u(floor)}), "
            f"coverage {cov}"
        )
    return "Per group — " + "; ".join(parts)


def onboard_loop_priors(fixed_s: tuple[float, ...] = (300.0, 420.0)) -> None:
    """The onboard filter's attitude and bias-estimate error (1σ per axis) from its design.

    The simulator's onboard estimator (``config/cassini_sensors.yaml`` ``onboard``) is a
    constant-gain loop on 1 Hz fixes: attitude gain T/τ_a, bias gain T²/(τ_a τ_b). Its error
    covariance, propagated with the IRU's angle and rate random walk and updated with the
    fixes' noise (roll about +X and cross-boresight), from the configured initial 1σ, is
    what an analyst knows of the estimate frozen at a suspend start.
    """
    cfg = sim_params.sensors_config()
    ob, iru, sru, tm = cfg["onboard"], cfg["iru"], cfg["sru"], cfg["timing"]
    period = 1.0 / float(tm["sru_rate_hz"])
    k1 = period / float(ob["attitude_time_constant_s"])
    k2 = period**2 / (float(ob["attitude_time_constant_s"]) * float(ob["bias_time_constant_s"]))
    f = np.array([[1.0, period], [0.0, 1.0]])
    q = np.diag(
        [
            float(iru["angle_random_walk_rad_rts"]) ** 2 * period,
            float(iru["rate_random_walk_rad_s15"]) ** 2 * period,
        ]
    )
    gain = np.array([[k1], [k2 / period]])
    update = np.eye(2) - gain @ np.array([[1.0, 0.0]])
    print("Onboard-loop priors (config/cassini_sensors.yaml onboard, iru, sru):")
    for name, fix in (
        ("roll (+X)", float(sru["roll_sigma_rad"])),
        ("cross-boresight", float(sru["cross_boresight_sigma_rad"])),
    ):
        p = np.diag(
            [
                float(ob["initial_attitude_sigma_rad"]) ** 2,
                float(ob["initial_bias_sigma_rad_s"]) ** 2,
            ]
        )
        marks = {}
        for k in range(1, 200_001):
            p = f @ p @ f.T + q
            p = update @ p @ update.T + gain @ gain.T * fix**2
            if k * period in fixed_s:
                marks[k * period] = np.sqrt(np.diag(p))
        after = ", ".join(
            f"{t:.0f} s: {v[0] * 1e6:.2f} µrad, {v[1] * 1e9:.3f} nrad/s" for t, v in marks.items()
        )
        steady = np.sqrt(np.diag(p))
        print(
            f"  {name:16s} fix {fix * 1e6:.0f} µrad — after {after}; steady state "
            f"{steady[0] * 1e6:.2f} µrad, {steady[1] * 1e9:.3f} nrad/s"
        )


def floor_study(paths: list[Path], config: rq.ReacqConfig) -> None:
    """Model floor (the expected RMS under the priors) of groups A and D under other priors."""
    products = []
    for path in paths:
        scn = scenario.load(path)
        if scn.group not in ("A", "D"):
            continue
        res = simulate.run(scn)
        products += [(path.name[3:6], p) for p in run_pipeline(res, config) if p.fit.suspend_ended]
    if not products:
        return
    sf, dr = config.scale_factor_sigma, config.drift_sigma
    cases = {
        "as configured": config,
        "drift σ / 2": dataclasses.replace(config, drift_sigma=dr / 2),
        "drift σ / 4": dataclasses.replace(config, drift_sigma=dr / 4),
        "ε σ / 2": dataclasses.replace(config, scale_factor_sigma=sf / 2),
        "ε_x σ / 4 (0.005 %)": dataclasses.replace(config, scale_factor_sigma=sf * [0.25, 1, 1]),
        "drift and ε σ / 2": dataclasses.replace(
            config, drift_sigma=dr / 2, scale_factor_sigma=sf / 2
        ),
        "drift known": dataclasses.replace(config, drift_sigma=np.full(3, 1e-13)),
        "ε known": dataclasses.replace(config, scale_factor_sigma=np.full(3, 1e-10)),
        "ε, misalignments known": dataclasses.replace(
            config, scale_factor_sigma=np.full(3, 1e-10), misalignment_sigma=1e-13
        ),
    }
    print("\nModel floor of A and D (µrad; RMS magnitude of the 1σ band = expected RMS):\n")
    print("| priors | " + " | ".join(r for r, _ in products) + " | RMS over A, D |")
    print("|---|" + "---|" * (len(products) + 1))
    for name, cfg in cases.items():
        floors = []
        for _rev, prod in products:
            model = rq.build_model(prod.model.history, cfg.n_gyro, cfg.scale_factor_mean)
            cor = rq.correct(model, rq.fit_suspend(model, prod.fit.reacq, cfg), cfg)
            floors.append(float(np.sqrt(np.mean(np.sum(cor.sigma**2, axis=1)))))
        total = float(np.sqrt(np.mean(np.square(floors))))
        print(f"| {name} | " + " | ".join(_u(f) for f in floors) + f" | {_u(total)} |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=0, help="extra seeds for coverage")
    parser.add_argument("--revs", nargs="*", help="revs to run (default all 14)")
    parser.add_argument("--priors", action="store_true", help="onboard-loop prior derivation")
    parser.add_argument("--floors", action="store_true", help="A/D model floor under other priors")
    parser.add_argument(
        "--monte-carlo",
        type=int,
        default=0,
        metavar="N",
        help="N draws of the campaign with the truth drawn from the priors (15: 210 suspends)",
    )
    parser.add_argument(
        "--arw-bridges",
        type=int,
        default=0,
        metavar="N",
        help="ARW bridges (reacq_floors.py) of the first N draws' noise seeds and 285 more",
    )
    parser.add_argument(
        "--calibration-age",
        type=float,
        default=30.0,
        metavar="DAYS",
        help="age of the calibration the Monte Carlo's calibration estimator uses",
    )
    args = parser.parse_args(argv)
    config = node_config()
    paths = scenario_paths(args.revs)
    if args.priors:
        onboard_loop_priors()
        return 0
    if args.floors:
        import reacq_floors as rf
        import reacq_montecarlo as mc

        floor_study(paths, config)
        rf.print_floor_split(rf.floor_split(paths, config, mc.calibration(args.calibration_age)))
        return 0
    if args.arw_bridges:
        import reacq_floors as rf

        rf.print_arw_bridges(paths, args.arw_bridges, 285)
        return 0
    if args.monte_carlo:
        import reacq_montecarlo as mc

        items = mc.monte_carlo(args.monte_carlo, paths, config, args.calibration_age, progress=True)
        mc.report(items, args.calibration_age)
        return 0
    single, joint = evaluate(paths, config)
    print_table(single, "Per-suspend fits (default seeds)")
    print_table(joint, "Joint fit over the suite (shared scale factors, drift per suspend)")
    if args.seeds:
        more_single, more_joint = list(single), list(joint)
        for k in range(1, args.seeds + 1):
            s, j = evaluate(paths, config, seed_offset=1000 * k)
            more_single += s
            more_joint += j
        for name, rows in (("per-suspend", more_single), ("joint", more_joint)):
            cov = coverage(rows)
            met = sum(r.meets for r in rows)
            ratio = np.median([r.corrected_rms / r.noise_floor for r in rows])
            print(
                f"{args.seeds + 1} seeds, {name}: 1σ coverage {' '.join(f'{v:.2f}' for v in cov)};"
                f" goals met {met}/{len(rows)}; median corrected/noise floor {ratio:.2f}"
            )
            print("  " + group_summary(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
