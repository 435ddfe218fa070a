"""The EKF's settings are validated."""

from __future__ import annotations

import math

import pytest

from gnc_replay.core import spec
from gnc_replay.core.mekf import (
    Mekf,
    MekfConfig,
)
from gnc_replay.errors import ConfigError


def test_config_is_validated() -> None:
    with pytest.raises(ConfigError):
        Mekf(MekfConfig(arw=-1.0))
    with pytest.raises(ConfigError):
        Mekf(MekfConfig(gate_probability=1.0))


def test_validation_names_the_setting_and_its_range() -> None:
    MekfConfig().validate()
    with pytest.raises(ConfigError, match=r"mekf: initial_bias_sigma must be >= 1e-15"):
        MekfConfig(initial_bias_sigma=0.0).validate()
    with pytest.raises(ConfigError, match="mekf: max_rate must be finite"):
        MekfConfig(max_rate=math.nan).validate()
    with pytest.raises(ConfigError, match="mekf: max_consecutive_rejections must be >= 1"):
        Mekf(MekfConfig(max_consecutive_rejections=0))
    derived = {"calibration", "output_interval_s", "initial_bias"}
    assert spec.parameters(MekfConfig).keys() == spec.specs(MekfConfig).keys() - derived
