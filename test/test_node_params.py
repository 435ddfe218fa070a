"""``run``'s node parameters without ROS: params files, ``-p`` overrides, precedence, checks."""

from __future__ import annotations

from pathlib import Path

import pytest

from gnc_replay.errors import ConfigError
from gnc_replay.graph import node_params

STARTED = ("player", "ekf", "reacquisition", "delta_v")
RUN_SETS = {"reacquisition": ["output_dir"], "player": ["bags"]}


def _load(files: list[Path], overrides: list[str]) -> node_params.NodeParams:
    return node_params.load(files, overrides, STARTED, RUN_SETS)


def test_later_wins_a_node_over_the_wildcard_and_p_over_files(tmp_path: Path) -> None:
    a = tmp_path / "a.yaml"
    a.write_text(
        "ekf:\n  ros__parameters:\n    publish_rate_hz: 2.0\n"
        "/**:\n  ros__parameters:\n    reorder_window_s: 5\n    use_sim_time: true\n"
    )
    b = tmp_path / "b.yaml"
    b.write_text("/reacquisition:\n  ros__parameters:\n    source: EKF\n    chunk_size: 10\n")
    got = _load([a, b], ["reorder_window_s:=7.5", "ekf:publish_rate_hz:=1e-3"])
    assert got.of("ekf") == {"publish_rate_hz": 1e-3, "reorder_window_s": 7.5, "use_sim_time": True}
    assert got.of("reacquisition") == {
        "reorder_window_s": 7.5,
        "use_sim_time": True,
        "source": "EKF",  # the node takes it in any case
        "chunk_size": 10,
    }
    assert got.of("player") == {"use_sim_time": True}  # the player has no reorder window
    ran = node_params.load([a], [], STARTED, {**RUN_SETS, "player": ["use_sim_time"]})
    assert ran.of("player") == {}  # the wildcard skips what the run sets
    assert got.as_dict()["given"] == [
        f"--params-file {a}",
        f"--params-file {b}",
        "-p reorder_window_s:=7.5",
        "-p ekf:publish_rate_hz:=1e-3",
    ]


def test_values_take_their_settings_types() -> None:
    got = _load([], ["ekf:calibration:=on", "reacquisition:scale_factor_mean:=[0, 1e-4, 0]"])
    assert got.of("ekf") == {"calibration": "on"}  # YAML would make 'on' a boolean
    assert got.of("reacquisition") == {"scale_factor_mean": [0.0, 1e-4, 0.0]}


def test_a_display_section_of_a_file_is_ignored_when_the_display_is_not_started(
    tmp_path: Path,
) -> None:
    f = tmp_path / "p.yaml"
    f.write_text("dashboard:\n  ros__parameters:\n    port: 8080\n")
    assert _load([f], []).as_dict()["values"] == {}
    with pytest.raises(
        ConfigError, match=r"dashboard is not started in this run \(add --dashboard\)"
    ):
        _load([], ["dashboard:port:=8080"])
    with pytest.raises(ConfigError, match=r"not started in this run \(add --iru-store PATH\)"):
        _load([], ["iru_calibration:prior_misalignment_sigma:=2e-5"])


@pytest.mark.parametrize(
    ("overrides", "says"),
    [
        (["ekf:nope:=1"], "ekf has no parameter nope"),
        (["nope:=1"], "no node of this run has a parameter nope"),
        (["ekf:use_sim_time:=1"], "use_sim_time must be true or false"),
        (["ekf:publish_rate_hz:=true"], "publish_rate_hz must be a number"),
        (["reacquisition:chunk_size:=0"], "chunk_size must be >= 1"),
        (["reacquisition:output_dir:=x"], "output_dir is set by gnc-replay run itself"),
        (["player:bags:=[a]"], "player parameter bags is set by gnc-replay run"),
        (["ekf=1"], "expected NODE:NAME:=VALUE"),
    ],
)
def test_bad_overrides_name_what_is_wrong(overrides: list[str], says: str) -> None:
    with pytest.raises(ConfigError, match=says):
        _load([], overrides)


def test_a_file_not_in_the_ros_layout_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "p.yaml"
    f.write_text("ekf:\n  publish_rate_hz: 2.0\n")
    with pytest.raises(ConfigError, match="no 'ros__parameters:' mapping"):
        _load([f], [])
    with pytest.raises(ConfigError, match="cannot be read"):
        _load([tmp_path / "missing.yaml"], [])
