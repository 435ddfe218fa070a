"""Reading the propulsion configuration (``config/cassini_propulsion.yaml``) of the ΔV
computation; the values are parsed by :func:`gnc_replay.core.dv.parse_propulsion_config`."""

from __future__ import annotations

from pathlib import Path

from gnc_replay import config
from gnc_replay.core.dv import PropulsionConfig, parse_propulsion_config

CONFIG_FILE = "cassini_propulsion.yaml"


def default_config_path() -> Path:
    """The effective ``cassini_propulsion.yaml`` (:func:`gnc_replay.config.config_file`)."""
    return config.config_file(CONFIG_FILE)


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
    source = Path(path) if path is not None else default_config_path()
    return parse_propulsion_config(
        config.read_yaml(source),
        source=str(source),
        gates_main_engine=gates_main_engine,
        gates_rcs=gates_rcs,
        telemetry_model=telemetry_model,
    )
