"""Accuracy statistics of ΔV: Roth's telemetry-accuracy MLE and Goodson's Gates-model fit.

Roth et al. 2008, eq. 4–5: for one maneuver parameter (magnitude, normalized right
ascension, declination) the differences x = navigation − telemetry are Gaussian with mean
μ (the bias) and variance σ_ODP² + σ_tel², σ_ODP known per sample and σ_tel the constant
telemetry sigma sought. As the paper applies it: RA differences are wrapped to ±180° and,
with their sigmas, multiplied by cos(navigation Dec); μ is the plain mean of x; σ_tel
maximizes eq. 5 given μ; a sample is "within 1σ" when |x − μ| ≤ √(σ_ODP² + σ_tel²).

Goodson et al. 2000: weighted maximum-likelihood Gates model. Magnitude error x of a
maneuver of magnitude y: x ~ N(μ, σ1² + y²σ2²). Pointing error: a 2-D pointing-plane
vector whose components are independent with variance σ3² + y²σ4², so its length is
Rayleigh-distributed. Each sample's log-likelihood is weighted by 1/(its 1σ uncertainty),
the ellipse semimajor axis for pointing.

Units are whatever the caller passes, consistently (the CLI uses mm/s and degrees).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize, minimize_scalar

from gnc_replay.errors import EstimationError, InputError

Array = NDArray[np.float64]


class Parameter(Enum):
    """A maneuver parameter of Roth's accuracy analysis (value: its JSON key)."""

    MAGNITUDE = "magnitude"
    RA_NORMALIZED = "ra_normalized"
    DECLINATION = "declination"


@dataclass(frozen=True)
class ParameterAccuracy:
    """Roth eq. 4–5 result for one parameter.

    Attributes:
        bias: μ, the mean of navigation − telemetry (input units).
        sigma_tel: maximum-likelihood telemetry sigma (input units).
        fraction_within_1sigma: fraction of samples with |x − μ| ≤ √(σ_ODP² + σ_tel²).
        n: number of samples.
    """

    bias: float
    sigma_tel: float
    fraction_within_1sigma: float
    n: int


@dataclass(frozen=True)
class ComparisonSample:
    """One row of a Roth Table 1 / Table 3 style comparison (mm/s, deg).

    Attributes:
        maneuver: name.
        tel_mag, tel_ra, tel_dec: ΔV from telemetry (mm/s, deg, deg; ICRF).
        nav_mag, nav_ra, nav_dec: navigation reconstruction mean.
        nav_sigma_mag, nav_sigma_ra, nav_sigma_dec: its 1σ (RA sigma not normalized).
    """

    maneuver: str
    tel_mag: float
    tel_ra: float
    tel_dec: float
    nav_mag: float
    nav_ra: float
    nav_dec: float
    nav_sigma_mag: float
    nav_sigma_ra: float
    nav_sigma_dec: float


def wrap_deg(angle: ArrayLike) -> Array:
    """Angle(s) wrapped to [−180, 180) deg."""
    a = np.asarray(angle, dtype=np.float64)
    return np.asarray((a + 180.0) % 360.0 - 180.0, dtype=np.float64)


def differences(
    samples: Sequence[ComparisonSample],
) -> dict[Parameter, tuple[Array, Array]]:
    """Navigation − telemetry differences and their ODP sigmas, as Roth applies eq. 4.

    Returns:
        Per parameter ``(x, sigma_odp)``; RA wrapped to ±180° and normalized by
        cos(navigation Dec), sigma likewise.
    """
    if not samples:
        raise InputError("no samples")
    nav_dec = np.array([s.nav_dec for s in samples])
    cos_dec = np.cos(np.radians(nav_dec))
    mag = np.array([s.nav_mag - s.tel_mag for s in samples])
    ra = wrap_deg([s.nav_ra - s.tel_ra for s in samples]) * cos_dec
    dec = nav_dec - np.array([s.tel_dec for s in samples])
    return {
        Parameter.MAGNITUDE: (mag, np.array([s.nav_sigma_mag for s in samples])),
        Parameter.RA_NORMALIZED: (ra, np.array([s.nav_sigma_ra for s in samples]) * cos_dec),
        Parameter.DECLINATION: (dec, np.array([s.nav_sigma_dec for s in samples])),
    }


def _neg_loglik_tel(variance_tel: float, r2: Array, var_odp: Array) -> float:
    v = var_odp + variance_tel
    return float(0.5 * np.sum(np.log(v) + r2 / v))


def ml_telemetry_sigma(x: ArrayLike, sigma_odp: ArrayLike, mu: float | None = None) -> float:
    """σ_tel maximizing Roth eq. 5 for fixed μ (default: the plain mean of x).

    Args:
        x: (N,) differences.
        sigma_odp: (N,) reconstruction 1σ of each sample (≥ 0).
        mu: the bias; ``None`` for ``mean(x)``.

    Returns:
        σ_tel ≥ 0 (0 when the scatter is already explained by σ_ODP).

    Raises:
        InputError: on mismatched, empty or non-finite input, or a negative sigma.
    """
    xs = np.asarray(x, dtype=np.float64).ravel()
    so = np.asarray(sigma_odp, dtype=np.float64).ravel()
    if xs.size == 0 or xs.shape != so.shape:
        raise InputError(f"need equal, non-empty x and sigma (got {xs.size} and {so.size})")
    if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(so))) or np.any(so < 0.0):
        raise InputError("differences and sigmas must be finite, sigmas non-negative")
    m = float(np.mean(xs)) if mu is None else float(mu)
    r2 = (xs - m) ** 2
    var_odp = so**2
    # d/ds of the log-likelihood at s = 0 is Σ (r² − σ²)/σ⁴ / 2; if it is ≤ 0 and σ_ODP > 0
    # everywhere, the maximum is at σ_tel = 0. Otherwise scan s on a log grid and refine.
    hi = float(max(np.max(r2), np.max(var_odp), 1e-300)) * 4.0
    grid = np.concatenate(([0.0], np.geomspace(hi * 1e-12, hi, 400)))
    if np.any(var_odp == 0.0):
        grid = grid[1:]
    values = np.array([_neg_loglik_tel(s, r2, var_odp) for s in grid])
    k = int(np.argmin(values))
    lo_s = grid[max(k - 1, 0)]
    hi_s = grid[min(k + 1, grid.size - 1)]
    if hi_s <= lo_s:
        return math.sqrt(float(grid[k]))
    res = minimize_scalar(
        _neg_loglik_tel,
        bounds=(lo_s, hi_s),
        args=(r2, var_odp),
        method="bounded",
        options={"xatol": hi_s * 1e-14 + 1e-300},
    )
    best = float(res.x) if res.fun <= values[k] else float(grid[k])
    return math.sqrt(max(best, 0.0))


def parameter_accuracy(x: ArrayLike, sigma_odp: ArrayLike) -> ParameterAccuracy:
    """Roth eq. 4–5 for one parameter: bias, σ_tel and the fraction within 1σ."""
    xs = np.asarray(x, dtype=np.float64).ravel()
    so = np.asarray(sigma_odp, dtype=np.float64).ravel()
    sigma_tel = ml_telemetry_sigma(xs, so)
    mu = float(np.mean(xs))
    within = np.abs(xs - mu) <= np.sqrt(so**2 + sigma_tel**2)
    return ParameterAccuracy(mu, sigma_tel, float(np.mean(within)), int(xs.size))


def telemetry_accuracy(
    samples: Sequence[ComparisonSample],
) -> dict[Parameter, ParameterAccuracy]:
    """Roth's telemetry-accuracy analysis (Tables 2 and 4) of a comparison table."""
    return {p: parameter_accuracy(x, s) for p, (x, s) in differences(samples).items()}


# --- Gates model fit (Goodson) -------------------------------------------------------


@dataclass(frozen=True)
class MagnitudeErrorSample:
    """A maneuver's magnitude error (Goodson Table VIII), consistent speed units.

    Attributes:
        maneuver: name.
        magnitude: maneuver magnitude y.
        error: achieved − expected magnitude x (overburn positive).
        sigma: its 1σ uncertainty (the ML weight is 1/sigma).
    """

    maneuver: str
    magnitude: float
    error: float
    sigma: float


@dataclass(frozen=True)
class PointingErrorSample:
    """A maneuver's pointing-plane error (Goodson Table X), consistent speed units.

    Attributes:
        maneuver: name.
        magnitude: maneuver magnitude y.
        x, y: pointing-plane error components (speed).
        sigma_major: semimajor axis of the 1σ ellipse (the ML weight is 1/sigma_major).
    """

    maneuver: str
    magnitude: float
    x: float
    y: float
    sigma_major: float


@dataclass(frozen=True)
class GatesModel:
    """Gates execution-error model, 1σ, SI.

    Attributes:
        fixed_magnitude: σ1, m/s.
        proportional_magnitude: σ2, fraction (0.0003 = 0.03 %).
        fixed_pointing: σ3, m/s per pointing-plane axis.
        proportional_pointing: σ4, rad per pointing-plane axis.
    """

    fixed_magnitude: float
    proportional_magnitude: float
    fixed_pointing: float
    proportional_pointing: float

    def magnitude_sigma(self, magnitude: ArrayLike) -> Array:
        """1σ magnitude error (m/s) of maneuver(s) of the given magnitude (m/s)."""
        y = np.asarray(magnitude, dtype=np.float64)
        return np.sqrt(self.fixed_magnitude**2 + (y * self.proportional_magnitude) ** 2)

    def pointing_sigma(self, magnitude: ArrayLike) -> Array:
        """1σ pointing error per pointing-plane axis (m/s) at the given magnitude (m/s)."""
        y = np.asarray(magnitude, dtype=np.float64)
        return np.sqrt(self.fixed_pointing**2 + (y * self.proportional_pointing) ** 2)


@dataclass(frozen=True)
class GatesFit:
    """Result of :func:`fit_gates` (units of the input samples; fractions and rad).

    Attributes:
        sigma1: fixed magnitude σ (speed), NaN without magnitude samples.
        sigma2: proportional magnitude σ (fraction).
        sigma3: fixed pointing σ (speed), NaN without pointing samples.
        sigma4: proportional pointing σ (rad).
        mu: magnitude-error mean used (fixed or fitted).
        n_magnitude: magnitude samples used.
        n_pointing: pointing samples used.
        loglik_magnitude: weighted log-likelihood at the optimum.
        loglik_pointing: weighted log-likelihood at the optimum.
    """

    sigma1: float
    sigma2: float
    sigma3: float
    sigma4: float
    mu: float
    n_magnitude: int
    n_pointing: int
    loglik_magnitude: float
    loglik_pointing: float


_LOG_FLOOR = math.log(1e-12)


def _weights(sigmas: Array, what: str) -> Array:
    if np.any(~np.isfinite(sigmas)) or np.any(sigmas <= 0.0):
        raise InputError(f"{what} uncertainties must be finite and positive")
    return 1.0 / sigmas


def _best_of_starts(
    fun: object, starts: Sequence[Sequence[float]], bounds: Sequence[tuple[float, float]]
) -> tuple[Array, float]:
    best_x: Array | None = None
    best_f = math.inf
    for x0 in starts:
        res = minimize(fun, np.asarray(x0, dtype=np.float64), method="L-BFGS-B", bounds=bounds)
        res2 = minimize(
            fun,
            res.x,
            method="Nelder-Mead",
            bounds=bounds,
            options={"xatol": 1e-10, "fatol": 1e-13, "maxiter": 20000},
        )
        for r in (res, res2):
            if np.isfinite(r.fun) and r.fun < best_f:
                best_f = float(r.fun)
                best_x = np.asarray(r.x, dtype=np.float64)
    if best_x is None:
        raise EstimationError("Gates fit did not converge")
    return best_x, best_f


def fit_gates_magnitude(
    samples: Sequence[MagnitudeErrorSample], *, fit_mean: bool = False
) -> tuple[float, float, float, float]:
    """Weighted ML σ1, σ2 of the magnitude errors.

    Args:
        samples: at least two (magnitude, error, sigma) samples, consistent units.
        fit_mean: estimate μ jointly; otherwise μ = 0 (biases already removed).

    Returns:
        ``(sigma1, sigma2, mu, weighted log-likelihood)``.

    Raises:
        InputError: with fewer than two samples or bad uncertainties.
    """
    if len(samples) < 2:
        raise InputError(f"a Gates magnitude fit needs at least 2 samples, got {len(samples)}")
    y = np.array([s.magnitude for s in samples])
    x = np.array([s.error for s in samples])
    w = _weights(np.array([s.sigma for s in samples]), "magnitude")
    scale = float(max(np.max(np.abs(x)), 1e-300))

    def nll(p: Array) -> float:
        s1, s2 = math.exp(p[0]) * scale, math.exp(p[1])
        mu = p[2] * scale if fit_mean else 0.0
        v = s1**2 + (y * s2) ** 2
        return float(np.sum(w * (0.5 * np.log(2.0 * math.pi * v) + 0.5 * (x - mu) ** 2 / v)))

    rel = float(np.max(np.abs(x) / np.maximum(y, 1e-300)))
    extra = [0.0] if fit_mean else []
    starts = [
        [a, math.log(max(rel * f, 1e-12)), *extra]
        for a in (-6.0, -3.0, -1.0, 0.0)
        for f in (0.1, 1.0)
    ]
    bounds = [(_LOG_FLOOR, 5.0), (_LOG_FLOOR, 5.0)] + ([(-10.0, 10.0)] if fit_mean else [])
    p, f = _best_of_starts(nll, starts, bounds)
    mu = float(p[2] * scale) if fit_mean else 0.0
    return math.exp(p[0]) * scale, math.exp(p[1]), mu, -f


def fit_gates_pointing(samples: Sequence[PointingErrorSample]) -> tuple[float, float, float]:
    """Weighted ML σ3, σ4 of the pointing errors (Rayleigh-distributed lengths).

    Returns:
        ``(sigma3, sigma4, weighted log-likelihood)``.

    Raises:
        InputError: with fewer than two samples, a zero-length error or bad uncertainties.
    """
    if len(samples) < 2:
        raise InputError(f"a Gates pointing fit needs at least 2 samples, got {len(samples)}")
    y = np.array([s.magnitude for s in samples])
    r = np.hypot([s.x for s in samples], [s.y for s in samples])
    if np.any(r <= 0.0):
        raise InputError("a pointing error of zero length has no Rayleigh likelihood")
    w = _weights(np.array([s.sigma_major for s in samples]), "pointing")
    scale = float(np.max(r))

    def nll(p: Array) -> float:
        s3, s4 = math.exp(p[0]) * scale, math.exp(p[1])
        v = s3**2 + (y * s4) ** 2
        return float(-np.sum(w * (np.log(r / v) - r**2 / (2.0 * v))))

    rel = float(np.max(r / np.maximum(y, 1e-300)))
    starts = [
        [a, math.log(max(rel * f, 1e-12))] for a in (-20.0, -6.0, -2.0, 0.0) for f in (0.1, 1.0)
    ]
    p, f = _best_of_starts(nll, starts, [(_LOG_FLOOR * 2.0, 5.0), (_LOG_FLOOR, 5.0)])
    return math.exp(p[0]) * scale, math.exp(p[1]), -f


def fit_gates(
    magnitude: Sequence[MagnitudeErrorSample],
    pointing: Sequence[PointingErrorSample],
    *,
    fit_mean: bool = False,
) -> GatesFit:
    """Goodson's weighted maximum-likelihood Gates-model fit (either part may be empty)."""
    s1 = s2 = mu = ll_m = math.nan
    s3 = s4 = ll_p = math.nan
    if magnitude:
        s1, s2, mu, ll_m = fit_gates_magnitude(magnitude, fit_mean=fit_mean)
    if pointing:
        s3, s4, ll_p = fit_gates_pointing(pointing)
    if not magnitude and not pointing:
        raise InputError("no magnitude and no pointing samples to fit")
    return GatesFit(s1, s2, s3, s4, mu, len(magnitude), len(pointing), ll_m, ll_p)


def remove_biases(
    magnitude: Sequence[MagnitudeErrorSample],
    pointing: Sequence[PointingErrorSample],
    *,
    magnitude_bias_fraction: float = 0.0,
    pointing_bias_x_rad: float = 0.0,
    pointing_bias_y_rad: float = 0.0,
) -> tuple[list[MagnitudeErrorSample], list[PointingErrorSample]]:
    """Subtract proportional biases as Goodson does (−0.095 %, 1.7 mrad along +Y).

    A proportional magnitude bias b removes b·y from each error; a pointing bias
    (bx, by) rad removes (bx·y, by·y) from each pointing-plane error.
    """
    mags = [
        MagnitudeErrorSample(
            s.maneuver, s.magnitude, s.error - magnitude_bias_fraction * s.magnitude, s.sigma
        )
        for s in magnitude
    ]
    pts = [
        PointingErrorSample(
            s.maneuver,
            s.magnitude,
            s.x - pointing_bias_x_rad * s.magnitude,
            s.y - pointing_bias_y_rad * s.magnitude,
            s.sigma_major,
        )
        for s in pointing
    ]
    return mags, pts


# --- crossovers -----------------------------------------------------------------------


@dataclass(frozen=True)
class Crossover:
    """Where a telemetry sigma and an a-priori (Gates) sigma of one parameter cross.

    Both sigmas have the form √(fixed² + (y·proportional)²) in speed units for a maneuver
    of magnitude y. ``magnitude`` is the y at which they are equal (NaN when they never
    cross for y > 0); ``telemetry_better_below`` says on which side the telemetry wins.

    Attributes:
        parameter: which parameter.
        magnitude: crossover magnitude, m/s, or NaN.
        telemetry_better_below: True when telemetry is the smaller sigma for y below the
            crossover (or everywhere, with no crossover, when ``telemetry_always``).
        telemetry_always: telemetry smaller at every y > 0 (no crossover).
        apriori_always: a priori smaller at every y > 0 (no crossover).
    """

    parameter: Parameter
    magnitude: float
    telemetry_better_below: bool
    telemetry_always: bool
    apriori_always: bool

    def describe(self) -> str:
        """One line for humans."""
        name = self.parameter.value
        if self.telemetry_always:
            return f"{name}: telemetry more accurate at every magnitude (no crossover)"
        if self.apriori_always:
            return f"{name}: a-priori model more accurate at every magnitude (no crossover)"
        side = "below" if self.telemetry_better_below else "above"
        return f"{name}: crossover at {self.magnitude:.4g} m/s (telemetry more accurate {side})"


def crossover(
    parameter: Parameter,
    tel_fixed: float,
    tel_proportional: float,
    apriori_fixed: float,
    apriori_proportional: float,
) -> Crossover:
    """Crossover of two sigmas √(f² + y²p²) (speed units; p per unit magnitude)."""
    d_fixed = tel_fixed**2 - apriori_fixed**2
    d_prop = tel_proportional**2 - apriori_proportional**2
    # telemetry variance − a-priori variance = d_fixed + y² d_prop
    if d_prop != 0.0 and -d_fixed / d_prop > 0.0:
        y = math.sqrt(-d_fixed / d_prop)
        return Crossover(parameter, y, d_fixed < 0.0, False, False)
    at_large = d_prop if d_prop != 0.0 else d_fixed
    tel_wins = d_fixed < 0.0 or (d_fixed == 0.0 and at_large < 0.0)
    return Crossover(parameter, math.nan, False, tel_wins, not tel_wins)
