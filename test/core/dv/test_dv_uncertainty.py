"""Event uncertainty and pointing-plane errors (gnc_replay.core.dv.uncertainty)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from dv_scenarios import CFG, T0
from numpy.testing import assert_allclose

from gnc_replay.core import dv, frames
from gnc_replay.core.accuracy import GatesModel, Parameter
from gnc_replay.io.propulsion_config import load_propulsion_config


def test_event_uncertainty_choices_goodson_ml_vs_conservative() -> None:
    d = frames.unit_from_ra_dec(200.0, 30.0)
    cmd = 5.0 * d
    tel = 5.003 * frames.unit_from_ra_dec(200.05, 30.02)
    kind = dv.EventKind.MAIN_ENGINE_MANEUVER
    ml = dv.event_uncertainty(tel, kind, CFG, cmd)
    sig = {c.parameter: c for c in ml.choices}
    assert sig[Parameter.MAGNITUDE].sigma_telemetry == pytest.approx(6.47e-3)
    assert sig[Parameter.MAGNITUDE].sigma_apriori == pytest.approx(math.hypot(1.8e-3, 5 * 3e-4))
    assert sig[Parameter.RA_NORMALIZED].sigma_telemetry == pytest.approx(5 * math.radians(0.056))
    assert ml.source == "apriori"
    assert_allclose(ml.dv_icrf, cmd, atol=1e-12)
    cons = load_propulsion_config(gates_main_engine="goodson_conservative")
    c = dv.event_uncertainty(tel, kind, cons, cmd)
    assert c.source == "telemetry"
    assert_allclose(c.dv_icrf, tel, atol=1e-12)
    u, east, north = dv.local_frame(tel)
    assert_allclose(c.covariance_icrf @ u, 6.47e-3**2 * u, atol=1e-15)
    assert_allclose(east @ c.covariance_icrf @ east, (5 * math.radians(0.056)) ** 2)
    assert_allclose(north @ c.covariance_icrf @ north, (5 * math.radians(0.046)) ** 2)
    # no commanded dV: telemetry only
    assert dv.event_uncertainty(tel, kind, CFG, None).source == "telemetry"


def test_hybrid_estimate_mixes_parameters() -> None:
    cfg = replace(
        CFG,
        gates={
            **CFG.gates,
            dv.EventKind.MAIN_ENGINE_MANEUVER: GatesModel(1.8e-3, 3e-4, 0.0, 2e-3),
        },
    )
    cmd = 5.0 * frames.unit_from_ra_dec(10.0, -20.0)
    tel = 5.01 * frames.unit_from_ra_dec(10.1, -20.05)
    u = dv.event_uncertainty(tel, dv.EventKind.MAIN_ENGINE_MANEUVER, cfg, cmd)
    assert u.source == "telemetry+apriori"
    ra, dec = frames.ra_dec_deg(u.dv_icrf)
    assert float(np.linalg.norm(u.dv_icrf)) == pytest.approx(5.0)  # a-priori magnitude
    assert float(ra) == pytest.approx(10.1) and float(dec) == pytest.approx(-20.05)


def test_maneuver_uncertainty_adds_the_telemetered_small_forces() -> None:
    kind = dv.EventKind.MAIN_ENGINE_MANEUVER
    cmd = 5.0 * frames.unit_from_ra_dec(40.0, 10.0)
    burn = 5.002 * frames.unit_from_ra_dec(40.01, 10.0)
    other = np.array([0.003, -0.004, 0.001])
    m = dv.maneuver_uncertainty(burn, other, kind, CFG, cmd)
    b = dv.event_uncertainty(burn, kind, CFG, cmd)
    o = dv.event_uncertainty(other, dv.EventKind.OTHER_RCS, CFG)
    assert_allclose(m.dv_icrf, b.dv_icrf + other)
    assert_allclose(m.covariance_icrf, b.covariance_icrf + o.covariance_icrf)
    assert m.choices == b.choices


def test_configured_crossovers() -> None:
    x = dv.configured_crossovers(CFG)[dv.EventKind.MAIN_ENGINE_MANEUVER]
    mag = x[0]
    assert mag.magnitude == pytest.approx(math.sqrt(6.47**2 - 1.8**2) / 0.0003 / 1000, rel=1e-9)
    assert not mag.telemetry_better_below  # the a priori wins for small maneuvers
    assert 20.0 < mag.magnitude < 21.0  # near Roth's 20.5 m/s
    # Goodson ML pointing (fixed ~0) beats the 0.056/0.046 deg telemetry at any magnitude
    for c in x[1:]:
        assert c.magnitude < 1e-4 and c.telemetry_better_below
    cons = dv.configured_crossovers(
        load_propulsion_config(gates_main_engine="goodson_conservative")
    )
    c = cons[dv.EventKind.MAIN_ENGINE_MANEUVER]
    assert c[0].magnitude == pytest.approx(math.sqrt(6.47**2 - 1.8**2) / 0.002 / 1000, rel=1e-9)
    assert "crossover" in c[0].describe()


def test_pointing_plane_error_analytic() -> None:
    cmd = np.array([2.0, 0.0, 0.0])
    sc_x = np.array([0.3, 1.0, 0.0])  # projects onto ICRF +Y in the pointing plane
    ach = np.array([2.001, 0.002, -0.001])
    pp = dv.pointing_plane_error(ach, cmd, sc_x, np.diag([1e-6, 4e-6, 9e-6]))
    # pointing plane: X = +Y_icrf (projected s/c X), Y = Z × X = +Z_icrf
    assert pp.x == pytest.approx(0.002) and pp.y == pytest.approx(-0.001)
    assert pp.magnitude_error == pytest.approx(float(np.linalg.norm(ach)) - 2.0)
    assert pp.angle_rad == pytest.approx(math.atan2(math.hypot(0.002, 0.001), 2.001))
    assert_allclose(pp.covariance_xy, np.diag([4e-6, 9e-6]))
    f = dv.pointing_plane_frame(cmd, sc_x)
    assert_allclose(f @ f.T, np.eye(3), atol=1e-12)
    assert_allclose(np.cross(f[0], f[1]), f[2], atol=1e-12)


def test_ra_wraps_to_0_360() -> None:
    att = dv.AttitudeHistory.from_arrays([T0 - 1, T0 + 1], [frames.identity()] * 2)
    ev = dv.event_uncertainty([1.0, -1e-6, 0.0], dv.EventKind.OTHER_RCS, CFG)
    ra, _ = frames.ra_dec_deg(ev.dv_icrf)
    assert 359.0 < float(ra) < 360.0
    del att
