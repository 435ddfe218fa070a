"""Roth eq. 4–5 and Goodson's Gates fit (gnc_replay.core.accuracy): golden values from the
seed papers, analytic cases and properties."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gnc_replay.core import accuracy as acc
from gnc_replay.errors import InputError

DATA = Path(__file__).resolve().parents[1] / "data"


def roth_table3() -> list[acc.ComparisonSample]:
    with (DATA / "roth_table3_rcs.csv").open() as f:
        return [
            acc.ComparisonSample(r["maneuver"], *(float(r[k]) for k in list(r)[1:]))
            for r in csv.DictReader(f)
        ]


def goodson_tables() -> tuple[list[acc.MagnitudeErrorSample], list[acc.PointingErrorSample]]:
    with (DATA / "goodson_table8_magnitude.csv").open() as f:
        mag = [
            acc.MagnitudeErrorSample(
                r["maneuver"],
                float(r["magnitude_m_s"]) * 1e3,
                float(r["error_mm_s"]),
                float(r["sigma_mm_s"]),
            )
            for r in csv.DictReader(f)
        ]
    y = {m.maneuver: m.magnitude for m in mag}
    with (DATA / "goodson_table10_pointing.csv").open() as f:
        pts = [
            acc.PointingErrorSample(
                r["maneuver"],
                y[r["maneuver"]],
                float(r["x_m_s"]) * 1e3,
                float(r["y_m_s"]) * 1e3,
                float(r["sigma_major_mm_s"]),
            )
            for r in csv.DictReader(f)
        ]
    return mag, pts


def test_roth_table3_gives_table4() -> None:
    rows = roth_table3()
    assert len(rows) == 35
    res = acc.telemetry_accuracy(rows)
    ra, dec = res[acc.Parameter.RA_NORMALIZED], res[acc.Parameter.DECLINATION]
    assert ra.bias == pytest.approx(0.028, abs=0.001)
    assert dec.bias == pytest.approx(-0.005, abs=0.001)
    assert ra.sigma_tel == pytest.approx(0.171, abs=0.001)
    assert dec.sigma_tel == pytest.approx(0.137, abs=0.001)
    assert round(ra.fraction_within_1sigma * 100) == 74
    assert round(dec.fraction_within_1sigma * 100) == 74
    assert ra.n == dec.n == 35


def test_sigma_tel_maximizes_eq5() -> None:
    """The returned σ_tel is a maximum of L (eq. 5) in σ_tel given μ = mean(x)."""
    x, s = acc.differences(roth_table3())[acc.Parameter.DECLINATION]
    st_ = acc.ml_telemetry_sigma(x, s)
    mu = float(np.mean(x))

    def loglik(sig: float) -> float:
        v = s**2 + sig**2
        return float(np.sum(-0.5 * np.log(2 * np.pi * v) - 0.5 * (x - mu) ** 2 / v))

    for d in (-1e-3, 1e-3, -1e-2, 1e-2):
        assert loglik(st_) >= loglik(st_ + d)
    v = s**2 + st_**2
    assert abs(np.sum(((x - mu) ** 2 - v) / v**2)) < 1e-6 * np.sum(1 / v)  # stationary


def test_equal_odp_sigmas_have_closed_form() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(0.3, 2.0, 200)
    s = np.full(200, 0.5)
    expect = math.sqrt(max(float(np.mean((x - x.mean()) ** 2)) - 0.25, 0.0))
    assert_allclose(acc.ml_telemetry_sigma(x, s), expect, rtol=1e-7)


def test_scatter_explained_by_odp_gives_zero() -> None:
    assert acc.ml_telemetry_sigma([0.1, -0.1, 0.05, -0.05], [1.0, 1.0, 1.0, 1.0]) == 0.0


@settings(max_examples=30, deadline=None)
@given(
    sigma_tel=st.floats(0.5, 3.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_recovers_simulated_sigma_tel(sigma_tel: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 4000
    s = rng.uniform(0.1, 1.0, n)
    x = 0.2 + rng.normal(0.0, np.sqrt(s**2 + sigma_tel**2))
    est = acc.parameter_accuracy(x, s)
    assert est.sigma_tel == pytest.approx(sigma_tel, rel=0.08)
    assert 0.60 < est.fraction_within_1sigma < 0.76


def test_ra_differences_wrap_and_normalize() -> None:
    row = acc.ComparisonSample("X", 1.0, 359.9, 10.0, 1.0, 0.1, 60.0, 0.1, 0.2, 0.1)
    d = acc.differences([row])
    x, s = d[acc.Parameter.RA_NORMALIZED]
    assert_allclose(x, [0.2 * 0.5], rtol=1e-9)
    assert_allclose(s, [0.1], rtol=1e-9)
    assert_allclose(d[acc.Parameter.DECLINATION][0], [50.0])


def test_bad_input() -> None:
    with pytest.raises(InputError):
        acc.ml_telemetry_sigma([], [])
    with pytest.raises(InputError):
        acc.ml_telemetry_sigma([1.0, 2.0], [0.1])
    with pytest.raises(InputError):
        acc.ml_telemetry_sigma([1.0, math.nan], [0.1, 0.1])
    with pytest.raises(InputError):
        acc.differences([])


def test_goodson_gates_fit() -> None:
    mag, pts = goodson_tables()
    mag = [m for m in mag if m.maneuver != "DSM"]
    pts = [p for p in pts if p.maneuver not in ("DSM", "TCM-6", "TCM-13")]
    mag, pts = acc.remove_biases(
        mag, pts, magnitude_bias_fraction=-0.00095, pointing_bias_y_rad=0.0017
    )
    fit = acc.fit_gates(mag, pts)
    assert fit.n_magnitude == 6 and fit.n_pointing == 4
    assert fit.sigma1 == pytest.approx(1.8, abs=0.1)  # mm/s
    assert fit.sigma2 * 100 == pytest.approx(0.03, abs=0.1)  # %
    assert fit.sigma4 * 1e3 == pytest.approx(0.55, abs=0.1)  # mrad
    assert fit.sigma3 < 1e-3  # ≈ 0 (Goodson: 2e-6 mm/s)
    # tighter than the golden tolerance, to catch regressions of the method itself
    assert fit.sigma1 == pytest.approx(1.774, abs=0.002)
    assert fit.sigma2 * 100 == pytest.approx(0.0297, abs=0.0002)
    assert fit.sigma4 * 1e3 == pytest.approx(0.4619, abs=0.0005)


def test_gates_pointing_beats_the_closed_form_of_sigma3_zero() -> None:
    """With σ3 = 0 the weighted Rayleigh MLE is σ4² = Σw r²/y² / (2 Σw); the full fit is
    at least as likely, and equal to it when the data have no fixed part."""
    rng = np.random.default_rng(3)
    y = rng.uniform(1e3, 5e4, 12)
    w = rng.uniform(0.5, 2.0, 12)
    r = np.hypot(*rng.normal(0.0, 1e-3 * y, (2, 12)))
    pts = [acc.PointingErrorSample(str(k), y[k], r[k], 0.0, 1 / w[k]) for k in range(12)]
    s3, s4, ll = acc.fit_gates_pointing(pts)
    s4_0 = math.sqrt(float(np.sum(w * r**2 / y**2) / (2 * np.sum(w))))

    def loglik(a: float, b: float) -> float:
        v = a**2 + (y * b) ** 2
        return float(np.sum(w * (np.log(r / v) - r**2 / (2 * v))))

    assert ll == pytest.approx(loglik(s3, s4), rel=1e-9)
    assert ll >= loglik(0.0, s4_0) - 1e-9
    if s3 < 1e-3 * float(np.min(r)):
        assert_allclose(s4, s4_0, rtol=1e-4)


def test_gates_magnitude_recovers_simulated_model() -> None:
    rng = np.random.default_rng(5)
    y = rng.uniform(100.0, 40000.0, 3000)
    x = rng.normal(0.0, np.sqrt(2.0**2 + (y * 5e-4) ** 2))
    mag = [acc.MagnitudeErrorSample(str(k), y[k], x[k], 1.0) for k in range(y.size)]
    s1, s2, mu, _ = acc.fit_gates_magnitude(mag)
    assert s1 == pytest.approx(2.0, rel=0.15)
    assert s2 == pytest.approx(5e-4, rel=0.05)
    assert mu == 0.0
    _, _, mu_f, _ = acc.fit_gates_magnitude(mag, fit_mean=True)
    assert abs(mu_f) < 0.5


def test_gates_fit_needs_two_samples() -> None:
    with pytest.raises(InputError, match="at least 2"):
        acc.fit_gates_magnitude([acc.MagnitudeErrorSample("a", 1.0, 0.1, 0.1)])
    with pytest.raises(InputError):
        acc.fit_gates([], [])


def test_crossover_cases() -> None:
    c = acc.crossover(acc.Parameter.MAGNITUDE, 6.47, 0.0, 1.8, 3e-4)
    assert c.magnitude == pytest.approx(math.sqrt(6.47**2 - 1.8**2) / 3e-4)
    assert not c.telemetry_better_below
    c = acc.crossover(acc.Parameter.DECLINATION, 0.0, 0.8e-3, 3.0, 0.5e-3)
    assert c.magnitude == pytest.approx(3.0 / math.sqrt(0.8e-3**2 - 0.5e-3**2))
    assert c.telemetry_better_below
    c = acc.crossover(acc.Parameter.DECLINATION, 0.0, 0.8e-3, 0.0, 2e-3)
    assert c.telemetry_always and math.isnan(c.magnitude)
    c = acc.crossover(acc.Parameter.DECLINATION, 0.0, 0.8e-3, 0.0, 0.5e-3)
    assert c.apriori_always
