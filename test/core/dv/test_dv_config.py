"""The propulsion configuration (gnc_replay.core.dv.config, read by
gnc_replay.io.propulsion_config): values, validation, named telemetry-accuracy models."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dv_scenarios import CFG
from numpy.testing import assert_allclose

from gnc_replay.core import dv
from gnc_replay.errors import ConfigError
from gnc_replay.io.propulsion_config import default_config_path, load_propulsion_config


def test_config_values_and_geometry() -> None:
    assert CFG.mass_kg > 0
    assert CFG.main_engine.thrust_n == 445.0
    assert CFG.accelerometer.k_sf == pytest.approx(4e-5)
    assert CFG.accelerometer.z_pre_aim == pytest.approx(math.cos(math.radians(6.0)))
    assert math.degrees(CFG.main_engine.misalignment_rad) == pytest.approx(0.9)
    assert len(CFG.rcs.thrusters) == 8
    unc = [t for t in CFG.rcs.thrusters if not t.coupled]
    assert len(unc) == 4
    for t in unc:
        assert_allclose(t.direction, [0.0, 0.0, -1.0])
    # each coupled pair: zero net force, non-zero torque about Z only
    for t in CFG.rcs.thrusters:
        if t.coupled:
            p = CFG.rcs.thruster(t.pair or -1)
            assert p is not None
            assert_allclose(t.direction + p.direction, 0.0, atol=1e-12)
            torque = np.cross(t.position_m, t.direction) + np.cross(p.position_m, p.direction)
            assert_allclose(torque[:2], 0.0, atol=1e-12)
            assert abs(torque[2]) > 0.1
    g = CFG.gates[dv.EventKind.MAIN_ENGINE_MANEUVER]
    assert g.fixed_magnitude == pytest.approx(1.8e-3)
    assert g.proportional_magnitude == pytest.approx(3e-4)
    assert g.proportional_pointing == pytest.approx(0.55e-3)


def test_config_rejects_bad_values(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import yaml

    data = yaml.safe_load(default_config_path().read_text())
    data["telemetry_accuracy"]["rcs_thrust_calibration_fraction"] = 0.01
    with pytest.raises(ConfigError, match="2 %"):
        dv.parse_propulsion_config(data)
    data = yaml.safe_load(default_config_path().read_text())
    data["rcs"]["thrusters"][4]["direction"] = [0.0, 1.0, 0.0]
    with pytest.raises(ConfigError, match="cancel"):
        dv.parse_propulsion_config(data)
    with pytest.raises(ConfigError, match="Gates model"):
        load_propulsion_config(gates_main_engine="nope")
    with pytest.raises(ConfigError, match="cannot read"):
        load_propulsion_config(tmp_path / "missing.yaml")


def test_named_telemetry_accuracy_models() -> None:
    """Roth's model is the default ("roth08"); "simulator" overrides per kind and key; its
    proportional ME magnitude bias is applied to the telemetry estimate."""
    assert CFG.telemetry.name == "roth08"
    assert set(CFG.telemetry.names) >= {"roth08", "simulator"}
    me = CFG.telemetry.by_kind[dv.EventKind.MAIN_ENGINE_MANEUVER]
    assert me.magnitude_fixed == pytest.approx(6.47e-3) and me.magnitude_fraction == 0.0
    assert not CFG.telemetry.apply_biases
    sim = load_propulsion_config(telemetry_model="simulator")
    assert sim.telemetry.name == "simulator" and sim.telemetry.apply_biases
    sme = sim.telemetry.by_kind[dv.EventKind.MAIN_ENGINE_MANEUVER]
    assert sme.magnitude_fraction == pytest.approx(0.044e-2)
    assert sme.magnitude_bias_fraction == pytest.approx(0.136e-2)
    assert math.degrees(sme.ra) == pytest.approx(0.021)
    # keys the alternative does not name are the default's
    assert (
        sim.telemetry.propulsion_model_sigma_fraction
        == CFG.telemetry.propulsion_model_sigma_fraction
    )
    rcs = sim.telemetry.by_kind[dv.EventKind.RCS_MANEUVER]
    assert (
        rcs.magnitude_fraction
        == CFG.telemetry.by_kind[dv.EventKind.RCS_MANEUVER].magnitude_fraction
    )
    assert load_propulsion_config(telemetry_model="roth08").telemetry == CFG.telemetry
    with pytest.raises(ConfigError, match="telemetry accuracy model 'nope'"):
        load_propulsion_config(telemetry_model="nope")
    tel = np.array([0.0, 0.0, 2.5])
    u_roth = dv.event_uncertainty(tel, dv.EventKind.MAIN_ENGINE_MANEUVER, CFG)
    u_sim = dv.event_uncertainty(tel, dv.EventKind.MAIN_ENGINE_MANEUVER, sim)
    assert np.linalg.norm(u_roth.dv_icrf) == pytest.approx(2.5)
    assert np.linalg.norm(u_sim.dv_icrf) == pytest.approx(2.5 * 1.00136)
    assert math.sqrt(u_sim.covariance_icrf[2, 2]) == pytest.approx(
        math.hypot(0.2e-3, 2.5 * 1.00136 * 0.044e-2)
    )
