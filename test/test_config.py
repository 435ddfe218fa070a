"""Finding configuration files: packaged defaults overlaid by ``$GNC_REPLAY_CONFIG``."""

from __future__ import annotations

from pathlib import Path

import pytest

from gnc_replay import config
from gnc_replay.errors import ConfigError
from gnc_replay.sim import cli as sim_cli

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def overrides(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(config.ENV, str(tmp_path))
    return tmp_path


def test_defaults_are_the_top_level_config_directory(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(config.ENV, raising=False)
    assert config.defaults_directory().resolve() == (REPO / "config").resolve()
    names = [p.name for p in config.config_files()]
    assert names == sorted(p.name for p in (REPO / "config").glob("*.yaml"))
    assert [p.name for p in config.scenario_files()] == sorted(
        p.name for p in (REPO / "config" / "scenarios").glob("*.yaml")
    )
    assert config.load_yaml("ekf.yaml")["ekf"]["ros__parameters"]
    assert config.source_tree() == REPO


def test_a_users_file_wins_and_the_rest_come_from_the_defaults(overrides: Path) -> None:
    (overrides / "ekf.yaml").write_text("ekf: {ros__parameters: {}}\n")
    (overrides / "scenarios").mkdir()
    (overrides / "scenarios" / "mine.yaml").write_text("name: mine\n")
    assert config.config_file("ekf.yaml") == overrides / "ekf.yaml"
    assert config.load_yaml("ekf.yaml") == {"ekf": {"ros__parameters": {}}}
    assert config.config_file("player.yaml").parent == config.defaults_directory()
    files = config.config_files()
    assert overrides / "ekf.yaml" in files and len(files) == len(set(p.name for p in files))
    assert config.scenario_file("mine") == overrides / "scenarios" / "mine.yaml"
    assert overrides / "scenarios" / "mine.yaml" in config.scenario_files()
    assert config.scenario_file("wheel_bias").parent == config.defaults_directory() / "scenarios"


def test_missing_and_malformed_files_are_config_errors(overrides: Path) -> None:
    with pytest.raises(ConfigError, match=r"no configuration file nope\.yaml in \$GNC_REPLAY"):
        config.config_file("nope.yaml")
    (overrides / "ekf.yaml").write_text("- a list\n")
    with pytest.raises(ConfigError, match="not a YAML mapping"):
        config.load_yaml("ekf.yaml")
    (overrides / "player.yaml").write_text("a: [\n")
    with pytest.raises(ConfigError, match="cannot read"):
        config.load_yaml("player.yaml")


def test_simulate_takes_a_path_or_a_packaged_scenarios_name(tmp_path: Path) -> None:
    assert sim_cli.resolve_scenario(Path("wheel_bias")) == config.scenario_file("wheel_bias")
    given = tmp_path / "s.yaml"
    assert sim_cli.resolve_scenario(given) == given
    with pytest.raises(ConfigError, match=r"scenarios/nosuch\.yaml"):
        sim_cli.resolve_scenario(Path("nosuch"))


def test_a_restarts_hole_is_shorter_than_what_both_nodes_bridge() -> None:
    """A node restarted from its checkpoint misses: the bag time since the checkpoint (one
    period), the input it held for ordering (not in the saved state) and what was in flight
    to the dead process (at most MAX_IN_FLIGHT + 1 packets a topic). The EKF bridges such an
    IRU gap below max_bridge_s, the reacquisition node a history hole below
    max_bridge_gap_s (one /aacs/attitude period more): a kill must not split a suspend."""
    from gnc_replay.graph import settings

    timing = config.load_yaml("cassini_sensors.yaml")["timing"]
    packet_s = timing["samples_per_packet"] / timing["iru_rate_hz"]
    in_flight_s = (settings.MAX_IN_FLIGHT + 1) * packet_s
    ekf = config.load_yaml("ekf.yaml")["ekf"]["ros__parameters"]
    reacq = config.load_yaml("reacquisition.yaml")["reacquisition"]["ros__parameters"]
    for node, bridged, extra in (
        (ekf, ekf["max_bridge_s"], 0.0),
        (reacq, reacq["max_bridge_gap_s"], timing["attitude_period_s"]),
    ):
        hole = node["checkpoint_period_s"] + node["reorder_window_s"] + in_flight_s + extra
        assert hole < bridged, (node["checkpoint_period_s"], hole, bridged)
