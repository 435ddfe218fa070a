"""The EKF's settings are validated."""

from __future__ import annotations

import pytest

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
