"""Configuration files of the simulator: ``config/cassini_sensors.yaml`` (ours) and
``config/cassini_propulsion.yaml`` (the ΔV engineer's), read without rclpy."""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import yaml

from gnc_replay.errors import ConfigError

_REPO_CONFIG = Path(__file__).resolve().parents[3] / "config"

SENSORS_FILE = "cassini_sensors.yaml"
PROPULSION_FILE = "cassini_propulsion.yaml"


def config_directory() -> Path:
    """``$GNC_REPLAY_CONFIG`` or the repository's ``config/``."""
    return Path(os.environ.get("GNC_REPLAY_CONFIG", _REPO_CONFIG))


def load_yaml_file(path: Path) -> dict[str, Any]:
    """Load a YAML mapping.

    Raises:
        ConfigError: when the file is missing, malformed or not a mapping.
    """
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path} is not a YAML mapping")
    return data


def sensors_config() -> dict[str, Any]:
    """The IRU/SRU/timing/dynamics configuration (a fresh copy)."""
    return copy.deepcopy(load_yaml_file(config_directory() / SENSORS_FILE))


def propulsion_config() -> dict[str, Any]:
    """The RCS / main-engine / accelerometer configuration (a fresh copy)."""
    return copy.deepcopy(load_yaml_file(config_directory() / PROPULSION_FILE))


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
