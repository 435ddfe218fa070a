"""Accuracy of the reacquisition back-correction against simulator truth (issue 6).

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
  3-vector θ_reacq leave; the two coincide when the parameters are observable.

Usage::

    .venv/bin/python bench/reacq_accuracy.py [--seeds N] [--markdown] [--revs 272 283]

``--seeds N`` adds N more seeds per scenario for the coverage statistic (the table shows
the default seeds). Takes ~2 s per scenario and seed on one core.
"""

from __future__ import annotations

import argparse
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
        """Both goals of issue 6 for this suspend."""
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=0, help="extra seeds for coverage")
    parser.add_argument("--revs", nargs="*", help="revs to run (default all 14)")
    args = parser.parse_args(argv)
    config = node_config()
    paths = scenario_paths(args.revs)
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
