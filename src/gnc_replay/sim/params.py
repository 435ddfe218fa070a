"""Configuration files of the simulator: ``config/cassini_sensors.yaml`` (ours) and
``config/cassini_propulsion.yaml`` (the ΔV engineer's), read without rclpy through
:mod:`gnc_replay.config`."""

from __future__ import annotations

import copy
from typing import Any

from gnc_replay import config
from gnc_replay.errors import ConfigError

SENSORS_FILE = "cassini_sensors.yaml"
PROPULSION_FILE = "cassini_propulsion.yaml"


def sensors_config() -> dict[str, Any]:
    """The IRU/SRU/timing/dynamics configuration (a fresh copy)."""
    return config.load_yaml(SENSORS_FILE)


def propulsion_config() -> dict[str, Any]:
    """The RCS / main-engine / accelerometer configuration (a fresh copy)."""
    return config.load_yaml(PROPULSION_FILE)


def merge(base: dict[str, Any], override: dict[str, Any] | None, where: str) -> dict[str, Any]:
    """``base`` updated by ``override`` one level deep per section; unknown keys are errors.

    Raises:
        ConfigError: when ``override`` names a key ``base`` does not have.
    """
    out = copy.deepcopy(base)
    for section, values in (override or {}).items():
        if section not in out or not isinstance(out[section], dict):
            raise ConfigError(f"{where}: unknown section '{section}'")
        if not isinstance(values, dict):
            raise ConfigError(f"{where}: section '{section}' must be a mapping")
        for key, value in values.items():
            if key not in out[section]:
                raise ConfigError(f"{where}: unknown key '{section}.{key}'")
            out[section][key] = value
    return out
