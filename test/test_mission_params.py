"""The mission step's IRU knowledge takes the user's ``iru_calibration`` parameters.

``batch -p iru_calibration:NAME:=VALUE`` (or a params file's ``iru_calibration`` section)
set the knowledge's prior and walk as ``run --iru-store`` gives them to the node: before,
the step read ``config/iru_calibration.yaml`` whatever was given, and every run of the batch
refused the ``-p`` (its graph does not start that node), so each bag ended with exit 2.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from gnc_replay import batch, cli, mission
from gnc_replay.errors import ConfigError
from gnc_replay.verbs import batch as batch_verb

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "rev283_group_d"
SIGMA = "iru_calibration:prior_misalignment_sigma:=2.5e-5"
EKF = "ekf:quaternion_norm_tolerance:=4e-5"


def _args(verb: str, *argv: str) -> argparse.Namespace:
    parser = cli.build_parser(verb)
    return parser.parse_args([verb, *argv])


def test_overrides_and_params_files_reach_the_knowledge(tmp_path: Path) -> None:
    default = mission.iru_config_of([], [])
    assert mission.iru_config_of([], [SIGMA, EKF]).prior_misalignment_sigma == 2.5e-5
    assert default.prior_misalignment_sigma != 2.5e-5
    params = tmp_path / "p.yaml"
    params.write_text(
        "iru_calibration:\n  ros__parameters:\n    scale_factor_walk_xy: 1.0e-7\n"
        "ekf:\n  ros__parameters:\n    quaternion_norm_tolerance: 4.0e-5\n"
    )
    got = mission.iru_config_of([params], [SIGMA])
    assert got.scale_factor_walk_xy == 1.0e-7 and got.prior_misalignment_sigma == 2.5e-5
    with pytest.raises(ConfigError, match="store_path"):
        mission.iru_config_of([], ["iru_calibration:store_path:=/tmp/x.json"])
    with pytest.raises(ConfigError, match="has no parameter nope"):
        mission.iru_config_of([], ["iru_calibration:nope:=1"])


def test_batch_gives_them_to_the_mission_step_not_to_the_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: list[batch.BatchPlan] = []

    class Planned(Exception):
        pass

    def planned(plan: batch.BatchPlan) -> None:
        seen.append(plan)
        raise Planned

    monkeypatch.setattr(batch, "run_all", planned)
    args = _args("batch", str(BAG), "-o", str(tmp_path / "out"), "-p", SIGMA, "-p", EKF)
    with pytest.raises(Planned):
        batch_verb.main(args)
    (plan,) = seen
    assert plan.iru_config is not None and plan.iru_config.prior_misalignment_sigma == 2.5e-5
    assert plan.iru_overrides == (SIGMA,)
    assert EKF in plan.run_args and SIGMA not in plan.run_args


def test_a_bad_iru_parameter_stops_batch_and_mission_before_anything_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = "iru_calibration:prior_misalignment_sigma:=-1"
    assert cli.main(["batch", str(BAG), "-o", str(tmp_path / "out"), "-p", bad]) == 2
    assert "prior_misalignment_sigma" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert cli.main(["mission", str(tmp_path), "-p", bad]) == 2
    assert "prior_misalignment_sigma" in capsys.readouterr().err
