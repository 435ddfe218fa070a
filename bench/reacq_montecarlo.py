"""Monte Carlo of the reacquisition back-correction with the truth drawn from the priors.

Issue 23 item 6 (honest evaluation): reseeding one fixed truth samples only the noise,
not the error that dominates A and D (the split of θ_reacq between the scale factors and
the drift). Here each draw of the Grand Finale campaign (``config/scenarios/campaigns/
grand_finale_iru.yaml``) takes a new IRU truth from the priors the fit uses
(:func:`draw_truth`: one shared ε ~ N(scale_factor_mean, scale_factor_sigma²) at the
campaign epoch, aged at the campaign's rate; six shared misalignments ~ N(0,
misalignment_sigma²); each suspend's drift ~ N(0, drift_sigma²) per J2000 component) and a
new noise seed (so the onboard filter leaves a new start-attitude and bias-estimate error
at each suspend start), simulates every scenario and grades three estimators:

* ``per-suspend``: each suspend fitted alone with the configured priors (the default);
* ``joint``: :func:`~gnc_replay.core.reacq.fit_joint` over the draw's suspends;
* ``calibration``: each suspend fitted against the prior an IRU calibration of a stated
  age serves (:class:`Calibration`): the information of the EKF's calibration segment
  (computed once by running the EKF on the ``gyro_calibration`` macro of
  ``config/scenarios/gyro_calibration_rev282.yaml``), centred on a draw from its own error
  distribution about the truth at the calibration's epoch, fused and aged to the suspend's
  start by :class:`~gnc_replay.core.iru.IruKnowledge` (``config/iru_calibration.yaml``);
* ``mission``: the campaign replayed with one IRU store, as the shipped graph does it
  (``gnc-replay run --iru-store`` over the campaign's bags): each suspend fitted against
  what the store serves at its start, its own item left out — the campaign's one
  calibration at its stated epoch (:data:`CALIBRATION_EPOCH_S` into
  ``gyro_calibration_rev282.yaml``, 2017-07-06: before some suspends, after others) and
  every other slewing suspend's information (:func:`gnc_replay.core.reacq.products.information`).

Reported per suspend and per group: the noise floor (ARW bridge + θ_reacq error), the
information floor (RMS magnitude of the fit's 1σ band, labelled with the information it
used), the realised RMS, and the per-axis 1σ coverage, each over the draws.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import reacq_accuracy as ra
from gnc_replay.core import frames, iru, mekf
from gnc_replay.core import reacq as rq
from gnc_replay.core import telemetry as tm
from gnc_replay.core.reacq.fit import prior as fit_prior
from gnc_replay.params import node_defaults
from gnc_replay.sim import campaign, scenario, simulate

ESTIMATORS = ("per-suspend", "joint", "calibration", "mission")
CAMPAIGN = "grand_finale_iru"
CALIBRATION_SCENARIO = ra.SCENARIOS / "gyro_calibration_rev282.yaml"
#: Seed of the truth draws (draw d uses ``default_rng([MC_SEED, d])``).
MC_SEED = 23
#: Start of the gyro_calibration macro in ``gyro_calibration_rev282.yaml``, s after its epoch.
CALIBRATION_EPOCH_S = 300.0
NS_PER_DAY = 86_400 * 1_000_000_000
#: A fitted value whose posterior σ is at least this fraction of its prior σ is "(prior)".
PRIOR_LEFT = 0.95
#: One month, days (the calibration goals hold for a calibration at most this old).
MONTH_DAYS = 365.25 / 12.0


def load(path: Path, iru_rate_hz: float | None = None) -> scenario.Scenario:
    """A scenario, optionally at a lower IRU rate (the tests' 2 Hz; the bench uses 8 Hz)."""
    text = path.read_text()
    if iru_rate_hz is None:
        return scenario.parse(yaml.safe_load(text), text, path.stem, str(path))
    data: dict[str, Any] = yaml.safe_load(text)
    data["timing"] = {"iru_rate_hz": float(iru_rate_hz), "samples_per_packet": 2}
    return scenario.parse(data, text, path.stem, str(path))


def draw_truth(
    base: campaign.IruTruth, config: rq.ReacqConfig, rng: np.random.Generator
) -> campaign.IruTruth:
    """A campaign truth drawn from the fit's own priors (module doc); aging kept."""
    return campaign.draw(
        base,
        rng,
        scale_factor_sigma_pct=config.scale_factor_sigma * 100.0,
        misalignment_sigma_rad=config.misalignment_sigma,
        drift_sigma_rad_s=config.drift_sigma,
        scale_factor_mean_pct=config.scale_factor_mean * 100.0,
    )


def truth_state(truth: campaign.IruTruth, epoch_ns: int) -> np.ndarray:
    """(9,) the true gyro parameters at ``epoch_ns``: ε (fractions), misalignments (rad)."""
    return np.concatenate((truth.scale_factor_at(epoch_ns) / 100.0, truth.misalignment_rad))


def calibration_information(iru_rate_hz: float = 1.0) -> np.ndarray:
    """(9, 9) information the EKF's calibration segment carries on [ε, misalignments].

    The shipped calibration macro (``gyro_calibration_rev282.yaml``: ±180° about X, Y, Z,
    star-aided) alone, between holds, simulated and run through the EKF with the
    calibration flag set over it; the segment's posterior with the EKF's own prior taken
    out (:meth:`~gnc_replay.core.iru.CalibrationSegment.evidence`). ARW and fix noise are
    per √s and per fix, so 1 Hz gives the 8 Hz figure (checked: within 0.05 %).
    """
    data: dict[str, Any] = yaml.safe_load(CALIBRATION_SCENARIO.read_text())
    macro = next(s for s in data["segments"] if s["kind"] == "gyro_calibration")
    data["segments"] = [{"kind": "hold", "duration_s": 300.0}, macro]
    data["segments"].append({"kind": "hold", "duration_s": 60.0})
    data["suspends"] = []
    data["timing"] = {"iru_rate_hz": iru_rate_hz, "samples_per_packet": 1}
    res = simulate.run(scenario.parse(data, "", "calibration", "calibration"))
    n, dt = res.delta_meas.shape[0], res.timeline.dt
    stamps = res.stamp_ns(np.arange(1, n + 1))
    samples = tm.IruSamples(stamps, res.delta_meas / dt, res.delta_meas, dt)
    fx = res.fixes
    fixes = [
        tm.SruFix(int(res.stamp_ns(int(k))), tm.SidState(int(s)), bool(v), q, fx.sigma, int(c))
        for k, s, v, q, c in zip(fx.k, fx.state, fx.valid, fx.q, fx.stars, strict=True)
    ]
    cfg = mekf.MekfConfig(output_interval_s=60.0)  # the core defaults are config/ekf.yaml's
    ekf = mekf.Mekf(cfg)
    on = np.flatnonzero(res.timeline.calibration)
    ekf.set_calibration(True, int(res.stamp_ns(int(on[0]))))
    out = ekf.run(samples, fixes)
    (segment,) = iru.CalibrationSegments(cfg).segments_of([out])
    return np.asarray(segment.evidence().matrix)


@dataclass(frozen=True)
class Calibration:
    """The gyro prior a calibration of a stated age serves a suspend.

    Attributes:
        information: (9, 9) the calibration segment's information (:func:`calibration_information`).
        age_days: days from the calibration to the suspend's start.
        knowledge: prior and random walk of the mission-level knowledge.
    """

    information: np.ndarray
    age_days: float
    knowledge: iru.IruConfig

    @property
    def label(self) -> str:
        """The information the fits used, for the tables."""
        return f"calibration, age {self.age_days:g} days"

    def evidence(
        self, truth: campaign.IruTruth, epoch_ns: int, rng: np.random.Generator
    ) -> iru.Evidence:
        """The calibration at ``epoch_ns``: its estimate the truth there plus a draw of its
        own error."""
        lam = self.information
        error = np.linalg.cholesky(np.linalg.inv(lam)) @ rng.standard_normal(iru.N_STATES)
        estimate = truth_state(truth, epoch_ns) + error
        return iru.Evidence("calibration", int(epoch_ns), lam, lam @ estimate, iru.KIND_EKF)

    def prior(
        self, truth: campaign.IruTruth, start_ns: int, rng: np.random.Generator
    ) -> rq.GyroPrior:
        """The prior served at ``start_ns``: the calibration at ``start_ns − age``, aged by
        the walk."""
        item = self.evidence(truth, int(start_ns - round(self.age_days * NS_PER_DAY)), rng)
        mean, cov = iru.IruKnowledge(self.knowledge, [item]).prior_for(int(start_ns))
        return rq.GyroPrior(mean, cov, source=self.label, epoch_ns=int(start_ns))


@dataclass(frozen=True)
class Graded:
    """One suspend of one draw, graded, with its fitted parameters.

    Attributes:
        draw: draw index.
        estimator: one of :data:`ESTIMATORS`.
        label: the information the floor used ("per-suspend", "joint over N",
            "calibration, age X days", "interpolation" for a quiescent suspend).
        row: the accuracy against truth (:class:`reacq_accuracy.Row`).
        fitted, sigma, prior_sigma: (12,) ε (fractions), misalignments (rad), J2000 drift
            (rad/s): posterior mean, posterior 1σ and prior 1σ.
        truth: (12,) the same parameters' truth (drift as drawn).
        bridge: (2,) the gyro's own ARW bridge over the suspend, rad²: the mean over the
            history's samples of its squared magnitude as simulated
            (:func:`arw_bridge`), and its expectation 3 σ_arw² τ (T − τ)/T.
    """

    draw: int
    estimator: str
    label: str
    row: ra.Row
    fitted: np.ndarray
    sigma: np.ndarray
    prior_sigma: np.ndarray
    truth: np.ndarray
    bridge: np.ndarray


def arw_bridge(res: simulate.SimResult, product: rq.SuspendProduct) -> np.ndarray:
    """(2,) rad²: the simulated ARW bridge's mean squared magnitude over the suspend's
    history samples, and its expectation (``Graded.bridge``).

    The IRU noise is the first of the six streams of ``SeedSequence(res.seed)``
    (:func:`gnc_replay.sim.simulate.run`); its body ARW, accumulated in J2000 along the
    true attitude from the suspend start, less the straight line to the reacquisition, is
    the error the band's σ_arw² τ (T − τ)/T stands for.
    """
    from gnc_replay.sim import sensors

    stream = np.random.SeedSequence(res.seed).spawn(6)[0]
    tl = res.timeline
    noise = sensors.draw_noise(res.iru, tl.n, tl.dt, np.random.default_rng(stream))
    stamps = res.stamp_ns(np.arange(tl.n + 1))
    k = np.searchsorted(stamps, product.corrected.stamp_ns)
    ka, kb = int(k[0]), int(k[-1])
    arw = frames.rotate_to_j2000(res.q_true[ka + 1 : kb + 1], noise.arw[ka:kb])
    cum = np.vstack((np.zeros(3), np.cumsum(arw, axis=0)))[k - ka]
    tau = (k - ka) * tl.dt
    bridge = cum - (tau / tau[-1])[:, None] * cum[-1]
    expected = 3.0 * res.iru.angle_random_walk**2 * tau * (tau[-1] - tau) / tau[-1]
    return np.array([np.mean(np.sum(bridge**2, axis=1)), np.mean(expected)])


def _graded(
    draw: int,
    estimator: str,
    label: str,
    res: simulate.SimResult,
    product: rq.SuspendProduct,
    config: rq.ReacqConfig,
    priors: rq.Priors | None,
    truth: campaign.IruTruth,
) -> Graded:
    fit = product.fit
    n_g = fit.n_gyro
    keep = np.r_[0:n_g, n_g : n_g + 3]
    _mean, root = fit_prior(config, product.model, priors)
    start = int(product.model.history.stamp_ns[0])
    drift = truth.drift_j2000_rad_s.get(fit.suspend_id, (np.nan,) * 3)
    interp = fit.method is rq.Method.LINEAR_INTERPOLATION
    return Graded(
        draw=draw,
        estimator=estimator,
        label="interpolation" if interp else label,
        row=ra.grade(res, product, config),
        fitted=fit.state[keep],
        sigma=fit.sigma[keep],
        prior_sigma=np.sqrt(np.sum(root**2, axis=1))[keep],
        truth=np.concatenate((truth_state(truth, start)[:n_g], drift)),
        bridge=arw_bridge(res, product),
    )


def run_draw(
    draw: int,
    paths: Sequence[Path],
    config: rq.ReacqConfig,
    calibration: Calibration,
    base: campaign.IruTruth,
    iru_rate_hz: float | None = None,
) -> list[Graded]:
    """Simulate one draw of the campaign and grade the three estimators on it."""
    truth = draw_truth(base, config, np.random.default_rng([MC_SEED, draw]))
    sims, products = [], []
    for path in paths:
        scn = campaign.apply(load(path, iru_rate_hz), truth)
        res = simulate.run(scn, seed=scn.seed + 1000 * (draw + 1))
        for product in ra.run_pipeline(res, config):
            if product.fit.suspend_ended:
                sims.append(res)
                products.append(product)
    out = [
        _graded(draw, "per-suspend", "per-suspend", r, p, config, None, truth)
        for r, p in zip(sims, products, strict=True)
    ]
    reacqs = [p.fit.reacq for p in products if p.fit.reacq is not None]
    joint = rq.fit_joint([p.model for p in products], reacqs, config)
    n_joint = sum(f.method is rq.Method.JOINT for f in joint)
    for res, p, fit in zip(sims, products, joint, strict=True):
        cor = rq.correct(p.model, fit, config)
        jp = rq.SuspendProduct(fit, cor, rq.summarize(fit, cor, config), p.model)
        out.append(_graded(draw, "joint", f"joint over {n_joint}", res, jp, config, None, truth))
    for k, (res, p) in enumerate(zip(sims, products, strict=True)):
        start = int(p.model.history.stamp_ns[0])
        rng = np.random.default_rng([MC_SEED, draw, k, 1])
        priors = rq.Priors(gyro=calibration.prior(truth, start, rng))
        fit = rq.fit_suspend(p.model, p.fit.reacq, config, priors=priors)
        cor = rq.correct(p.model, fit, config, priors)
        cp = rq.SuspendProduct(fit, cor, rq.summarize(fit, cor, config), p.model)
        out.append(_graded(draw, "calibration", calibration.label, res, cp, config, priors, truth))
    out += _mission(draw, sims, products, config, calibration, truth)
    return out


def calibration_epoch_ns() -> int:
    """UTC POSIX ns of the campaign's calibration (:data:`CALIBRATION_EPOCH_S`)."""
    data = yaml.safe_load(CALIBRATION_SCENARIO.read_text())
    epoch = scenario.parse_epoch(data["epoch_utc"], str(CALIBRATION_SCENARIO))
    return int(epoch + round(CALIBRATION_EPOCH_S * 1e9))


def _mission(
    draw: int,
    sims: Sequence[simulate.SimResult],
    products: Sequence[rq.SuspendProduct],
    config: rq.ReacqConfig,
    calibration: Calibration,
    truth: campaign.IruTruth,
) -> list[Graded]:
    """The ``mission`` estimator (module doc): one store over the draw's campaign."""
    from gnc_replay.core.reacq import products as rp

    rng = np.random.default_rng([MC_SEED, draw, 2])
    items = [calibration.evidence(truth, calibration_epoch_ns(), rng)]
    ids = [rp.information_id(int(p.model.history.stamp_ns[0])) for p in products]
    for p, name in zip(products, ids, strict=True):
        info = rp.information(dataclasses.replace(p, information_id=name), config)
        if info is not None:
            items.append(info)
    knowledge = iru.IruKnowledge(calibration.knowledge, items)
    n_items = len(items) - 1
    day = np.datetime64(calibration_epoch_ns(), "ns").astype("datetime64[D]")
    label = f"mission: calibration {day} + {n_items} suspends"
    out = []
    for res, p, name in zip(sims, products, ids, strict=True):
        start = int(p.model.history.stamp_ns[0])
        mean, cov = knowledge.prior_for(start, exclude=name)
        priors = rq.Priors(gyro=rq.GyroPrior(mean, cov, source="mission", epoch_ns=start))
        fit = rq.fit_suspend(p.model, p.fit.reacq, config, priors=priors)
        cor = rq.correct(p.model, fit, config, priors)
        mp = rq.SuspendProduct(fit, cor, rq.summarize(fit, cor, config), p.model)
        out.append(_graded(draw, "mission", label, res, mp, config, priors, truth))
    return out


def calibration(age_days: float, information: np.ndarray | None = None) -> Calibration:
    """The calibration estimator's prior source (``information`` None: the EKF's, computed)."""
    knowledge = iru.IruConfig.from_mapping(node_defaults("iru_calibration"))
    lam = calibration_information() if information is None else information
    return Calibration(np.asarray(lam, dtype=float), float(age_days), knowledge)


def monte_carlo(
    n_draws: int,
    paths: Sequence[Path],
    config: rq.ReacqConfig,
    age_days: float = 30.0,
    iru_rate_hz: float | None = None,
    calibration_matrix: np.ndarray | None = None,
    progress: bool = False,
) -> list[Graded]:
    """``n_draws`` draws of the campaign over ``paths`` (module doc)."""
    cal = calibration(age_days, calibration_matrix)
    base = campaign.load(CAMPAIGN)
    out: list[Graded] = []
    for d in range(n_draws):
        out += run_draw(d, paths, config, cal, base, iru_rate_hz)
        if progress:
            print(f"  draw {d + 1}/{n_draws} done", flush=True)
    return out


# --------------------------------------------------------------------------- statistics
def _rms(values: Sequence[float]) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


@dataclass(frozen=True)
class Stats:
    """One suspend's (or group's) figures over the draws (rad; RMS over the suspends)."""

    n: int
    label: str
    uncorrected: float
    noise_floor: float
    information_floor: float
    realised: float
    coverage: np.ndarray
    coverage_se: np.ndarray
    ratio2: float
    ratio2_se: float
    bridge: float
    bridge_expected: float
    ratio2_bridge: float
    ratio2_bridge_se: float

    @property
    def ratio_goal(self) -> float:
        """max(0.05 × uncorrected, 1.5 × noise floor): the per-suspend goal, rad."""
        return max(0.05 * self.uncorrected, 1.5 * self.noise_floor)


def stats(items: Sequence[Graded]) -> Stats:
    """RMS of each figure over ``items``, pooled coverage, realised²/floor² (mean ± s.e.)."""
    rows = [g.row for g in items]
    r2 = np.array([r.corrected_rms**2 / r.model_floor**2 for r in rows])
    # the same with each suspend's simulated ARW bridge replaced by its expectation
    br = np.array([g.bridge for g in items])
    r2b = np.array(
        [
            (r.corrected_rms**2 - b[0] + b[1]) / r.model_floor**2
            for r, b in zip(rows, br, strict=True)
        ]
    )
    labels = sorted({g.label for g in items})
    return Stats(
        n=len(rows),
        label=" / ".join(labels),
        uncorrected=_rms([r.uncorrected_rms for r in rows]),
        noise_floor=_rms([r.noise_floor for r in rows]),
        information_floor=_rms([r.model_floor for r in rows]),
        realised=_rms([r.corrected_rms for r in rows]),
        coverage=ra.coverage(rows),
        coverage_se=np.std([r.within for r in rows], axis=0) / np.sqrt(len(rows)),
        ratio2=float(np.mean(r2)),
        ratio2_se=float(np.std(r2) / np.sqrt(len(r2))),
        bridge=float(np.sqrt(np.mean(br[:, 0]))),
        bridge_expected=float(np.sqrt(np.mean(br[:, 1]))),
        ratio2_bridge=float(np.mean(r2b)),
        ratio2_bridge_se=float(np.std(r2b) / np.sqrt(len(r2b))),
    )


def select(items: Sequence[Graded], estimator: str, groups: str = "ABCD") -> list[Graded]:
    """The items of ``estimator`` in ``groups``."""
    return [g for g in items if g.estimator == estimator and g.row.group in groups]


def by_rev(items: Sequence[Graded]) -> dict[str, list[Graded]]:
    """Items per rev, in Burk's group order."""
    out: dict[str, list[Graded]] = {}
    for rev in ra.ORDER:
        sel = [g for g in items if g.row.rev == f"rev{rev}"]
        if sel:
            out[rev] = sel
    return out


# --------------------------------------------------------------------------- printing
def _u(x: float) -> str:
    return f"{x * 1e6:.1f}"


def _cov(c: np.ndarray, se: np.ndarray | None = None) -> str:
    """Coverage per axis; with ``se``, each ± its standard error over the suspends."""
    if se is None:
        return " ".join(f"{v:.2f}" for v in c)
    return " ".join(f"{v:.2f} ± {e:.2f}" for v, e in zip(c, se, strict=True))


def print_suspends(items: Sequence[Graded]) -> None:
    """Per suspend and estimator: the three numbers and coverage over the draws."""
    print("\n#### Per suspend (RMS over the draws, µrad)\n")
    print(
        "| rev | grp | estimator | information floor uses | draws | uncorr. | noise floor "
        "| information floor | realised | realised²/floor² | 1σ coverage x y z "
        "| ≤ max(5 % uncorr., 1.5 noise) |"
    )
    print("|" + "---|" * 12)
    for rev, sel in by_rev(items).items():
        for est in ESTIMATORS:
            s = stats([g for g in sel if g.estimator == est])
            met = "met" if s.realised <= s.ratio_goal else "not met"
            print(
                f"| {rev} | {sel[0].row.group} | {est} | {s.label} | {s.n} | {_u(s.uncorrected)} "
                f"| {_u(s.noise_floor)} | {_u(s.information_floor)} | {_u(s.realised)} "
                f"| {s.ratio2:.2f} ± {s.ratio2_se:.2f} | {_cov(s.coverage)} "
                f"| {met} ({_u(s.ratio_goal)}) |"
            )


def print_groups(items: Sequence[Graded]) -> None:
    """Per group and estimator: the three numbers and coverage; then pooled coverage."""
    print("\n#### Per group (RMS over the group's suspends and draws, µrad)\n")
    print(
        "| group | estimator | information floor uses | suspends | noise floor "
        "| information floor | realised | realised²/floor² | ARW bridge simulated / expected "
        "| realised²/floor², bridge at its expectation | 1σ coverage x y z |"
    )
    print("|" + "---|" * 11)
    for grp in ("A", "B", "C", "D", "AD"):
        for est in ESTIMATORS:
            sel = select(items, est, grp)
            if not sel:
                continue
            s = stats(sel)
            print(
                f"| {'A+D' if grp == 'AD' else grp} | {est} | {s.label} | {s.n} "
                f"| {_u(s.noise_floor)} | {_u(s.information_floor)} | {_u(s.realised)} "
                f"| {s.ratio2:.2f} ± {s.ratio2_se:.2f} | {_u(s.bridge)} / {_u(s.bridge_expected)} "
                f"| {s.ratio2_bridge:.2f} ± {s.ratio2_bridge_se:.2f} "
                f"| {_cov(s.coverage, s.coverage_se)} |"
            )
    for est in ESTIMATORS:
        s = stats(select(items, est))
        print(f"\nPooled 1σ coverage, {est}: {_cov(s.coverage, s.coverage_se)} over {s.n} suspends")


def goals(items: Sequence[Graded], age_days: float) -> list[tuple[str, str, bool | None]]:
    """Issue 23's goals: (goal, measured, met; None when not applicable)."""
    out: list[tuple[str, str, bool | None]] = []
    cal_ok = age_days <= MONTH_DAYS

    def group(est: str, grp: str, limit: float) -> None:
        sel = select(items, est, grp)
        if sel:
            rms = stats(sel).realised
            met = (rms <= limit) if (est != "calibration" or cal_ok) else None
            name = "A+D" if grp == "AD" else grp
            out.append((f"{name}, {est}: group RMS ≤ {limit * 1e6:.0f} µrad", _u(rms), met))

    def each(est: str, grp: str, limit: float) -> None:
        revs = by_rev(select(items, est, grp))
        if revs:
            worst = max(revs, key=lambda r: stats(revs[r]).realised)
            rms = stats(revs[worst]).realised
            met = (rms <= limit) if cal_ok else None
            out.append(
                (
                    f"{grp} suspends, {est}: each ≤ {limit * 1e6:.0f} µrad",
                    f"{_u(rms)} (rev{worst})",
                    met,
                )
            )

    # "A/D group RMS": over A and D together (issue 23's 37 µrad, floor 45); each alone too.
    for grp in ("AD", "A", "D"):
        group("calibration", grp, 30e-6)
    each("calibration", "D", 25e-6)
    each("calibration", "A", 45e-6)
    for grp in ("AD", "A", "D"):
        group("joint", grp, 45e-6)
    group("mission", "B", 35e-6)
    group("per-suspend", "B", 35e-6)
    group("per-suspend", "C", 30e-6)
    for est in ESTIMATORS:
        revs = by_rev(select(items, est))
        if not revs:
            continue
        bad = [r for r, sel in revs.items() if stats(sel).realised > stats(sel).ratio_goal]
        out.append(
            (
                f"per suspend, {est}: RMS ≤ max(0.05 × uncorr., 1.5 × noise floor)",
                f"{len(revs) - len(bad)}/{len(revs)} met"
                + (f" (not: {', '.join(bad)})" if bad else ""),
                not bad,
            )
        )
    for est in ESTIMATORS:
        sel = select(items, est)
        if sel:
            st = stats(sel)
            ok = bool(np.all(np.abs(st.coverage - 0.68) <= 0.05))
            out.append(
                (
                    f"1σ coverage 0.68 ± 0.05 per axis, {est}",
                    _cov(st.coverage, st.coverage_se),
                    ok,
                )
            )
    return out


def print_goals(items: Sequence[Graded], age_days: float) -> None:
    """The goals, met / not met, with the measured numbers (µrad)."""
    print("\n#### Goals (issue 23)\n")
    print("| goal | measured (µrad) | |")
    print("|---|---|---|")
    for goal, measured, met in goals(items, age_days):
        verdict = (
            "n/a (calibration older than a month)"
            if met is None
            else ("met" if met else "**not met**")
        )
        print(f"| {goal} | {measured} | {verdict} |")


def _value(value: float, sigma: float, prior_sigma: float, scale: float, fmt: str) -> str:
    mark = " (prior)" if sigma >= PRIOR_LEFT * prior_sigma else ""
    return f"{value * scale:{fmt}}{mark} | {sigma * scale:{fmt}}"


def print_fitted(items: Sequence[Graded], draw: int = 0) -> None:
    """Fitted ε and drift of one draw with their σ; a value whose posterior σ is still
    ≥ 95 % of its prior σ is marked "(prior)" (the suspend did not inform it)."""
    print(f'\n#### Fitted values of draw {draw} ("(prior)": posterior σ ≥ 95 % of prior σ)\n')
    names = ("ε_x (%)", "ε_y (%)", "ε_z (%)")
    drift = ("w_x (nrad/s)", "w_y", "w_z")
    head = " | ".join(f"{n} | σ" for n in (*names, *drift))
    print(f"| rev | estimator | {head} | misalignments at prior | ε true (%) |")
    print("|" + "---|" * 16)
    for rev, sel in by_rev([g for g in items if g.draw == draw]).items():
        for g in sel:
            if g.label == "interpolation":
                continue
            n_g = g.fitted.size - 3
            cells = [
                _value(g.fitted[i], g.sigma[i], g.prior_sigma[i], 100.0, ".4f") for i in range(3)
            ]
            cells += [
                _value(g.fitted[n_g + i], g.sigma[n_g + i], g.prior_sigma[n_g + i], 1e9, ".1f")
                for i in range(3)
            ]
            at_prior = int(np.sum(g.sigma[3:n_g] >= PRIOR_LEFT * g.prior_sigma[3:n_g]))
            true = " ".join(f"{v * 100:.4f}" for v in g.truth[:3])
            print(
                f"| {rev} | {g.estimator} | {' | '.join(cells)} | {at_prior}/{n_g - 3} | {true} |"
            )


def report(items: Sequence[Graded], age_days: float) -> None:
    """Every table of the Monte Carlo."""
    draws = len({g.draw for g in items})
    n = len(select(items, "per-suspend"))
    print(f"\n### Monte Carlo: {draws} draws, {n} suspends, truth drawn from the fit's priors")
    print_groups(items)
    print_goals(items, age_days)
    print_suspends(items)
    print_fitted(items)
