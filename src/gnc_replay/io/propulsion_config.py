"""Reading the propulsion configuration (``config/cassini_propulsion.yaml``) of the ΔV
computation; the values are parsed by :func:`gnc_replay.core.dv.parse_propulsion_config`."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from gnc_replay.core.dv import PropulsionConfig, parse_propulsion_config
from gnc_replay.errors import ConfigError

CONFIG_FILE = "cassini_propulsion.yaml"


def default_config_path() -> Path:
    """``cassini_propulsion.yaml`` in the configuration directory
    (:func:`gnc_replay.params.config_directory`)."""
    from gnc_replay import params  # it loads rclpy, which the dv verbs otherwise do without

    return params.config_directory() / CONFIG_FILE


def load_propulsion_config(
    path: str | Path | None = None,
    *,
    gates_main_engine: str | None = None,
    gates_rcs: str | None = None,
    telemetry_model: str | None = None,
) -> PropulsionConfig:
    """Read ``config/cassini_propulsion.yaml`` (or ``path``) and parse it (see
    :func:`~gnc_replay.core.dv.parse_propulsion_config` for the overrides).

    Raises:
        ConfigError: when the file is missing, unreadable or invalid.
    """
    data: Mapping[str, Any]
    if path is None:
        from gnc_replay import params  # see default_config_path

        source, data = default_config_path(), params.load_yaml(CONFIG_FILE)
    else:
        source, data = Path(path), _read_mapping(Path(path))
    return parse_propulsion_config(
        data,
        source=str(source),
        gates_main_engine=gates_main_engine,
        gates_rcs=gates_rcs,
        telemetry_model=telemetry_model,
    )


def _read_mapping(p: Path) -> Mapping[str, Any]:
    try:
        data = yaml.safe_load(p.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read {p}: {exc}") from exc
    if not isinstance(data, Mapping):
        raise ConfigError(f"{p} is not a YAML mapping")
    return data
