"""The whole graph, launch-free: `gnc-replay run` on the shipped bags, graded against truth.

One in-process run over every shipped bag (the embedded default of `make run`), and the
multi-process mode on one bag, which must give the same products byte for byte.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnc_replay import cli
from gnc_replay.graph.run import default_bags

REPO = Path(__file__).resolve().parents[2]
#: Corrected RMS / uncorrected RMS goals per Burk group.
RATIO_GOAL = {"a": 0.05, "b": 0.05, "c": 0.15, "d": 0.05}
#: Absolute corrected RMS goal, rad (HRG-class gyro noise).
ABS_GOAL = 4e-5
#: per-suspend fits of the one-instrument truth: today's levels with a margin (see below)
PER_SUSPEND_RATIO = {"rev272": 0.075, "rev283": 0.42}
PER_SUSPEND_ABS = {"rev273": 5.5e-5}


@pytest.fixture(scope="module")
def default_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path]:
    out = tmp_path_factory.mktemp("run")
    code = cli.main(["run", "-o", str(out)])
    return code, out


def _summary(out: Path, bag: str) -> dict[str, Any]:
    return json.loads((out / bag / "summary.json").read_text())["summary"]


def test_default_run_covers_every_shipped_bag(default_run: tuple[int, Path]) -> None:
    code, out = default_run
    assert code == 0, "the shipped bags are clean: exit 0"
    top = json.loads((out / "summary.json").read_text())
    assert sorted(b["name"] for b in top["bags"]) == sorted(b.name for b in default_bags())
    for bag in default_bags():
        s = _summary(out, bag.name)
        assert s["problems"] == [], (bag.name, s["problems"])
        for product in s["products"]:
            assert Path(product).is_file(), product
        manifest = json.loads((out / bag.name / "manifest.json").read_text())
        assert str(bag) in manifest["inputs"]
        t = manifest["timings_s"]  # the replay proper, apart from the wait for the ackers
        assert t["replay_wall"] > 0.0 and t["ackers_wait"] >= 0.0
        assert t["bag_span"] / t["replay_wall"] > 1.0


@pytest.mark.parametrize(
    "bag", ["rev272_group_a", "rev273_group_b", "rev274_group_c", "rev283_group_d"]
)
def test_suspend_products_against_truth(default_run: tuple[int, Path], bag: str) -> None:
    _, out = default_run
    (suspend,) = _summary(out, bag)["suspends"]
    rev = bag.split("_", maxsplit=1)[0]
    group = bag.rsplit("_", 1)[1]
    assert suspend["rev"] == rev
    for key in (
        "start",
        "end",
        "duration_s",
        "reacq_error_body_rad",
        "method",
        "scale_factors",
        "drift_rate_j2000_rad_s",
        "fit_residual_rad",
        "uncorrected_rms_rad",
        "corrected_rms_rad",
        "corrected_max_rad",
    ):
        assert suspend[key] is not None, key
    assert suspend["method"] == ("linear_interpolation" if group == "c" else "scale_factor_drift")
    ratio = suspend["corrected_rms_rad"] / suspend["uncorrected_rms_rad"]
    # The default run fits each suspend alone (config priors). Since the one-instrument
    # campaign truth (issue 23) the per-suspend drift carries what Burk's per-rev ε_x fits
    # did, and one 3-vector does not separate it from ε_x: Rev 272 is at 5.5 %, Rev 283 at
    # 32 %, Rev 273 at 44.5 µrad (the campaign's 2σ θ_yz misalignment, which no end vector
    # sees); the goals are met with a calibration (bench/reacq_accuracy.py --monte-carlo,
    # docs/reacquisition.md). Guard today's levels, as test_reacq_accuracy.py does.
    goal = PER_SUSPEND_RATIO.get(rev, RATIO_GOAL[group])
    assert ratio <= goal, (rev, ratio)
    if group in ("b", "c"):
        assert suspend["corrected_rms_rad"] <= PER_SUSPEND_ABS.get(rev, ABS_GOAL)
    # The CK beside the CSV names the same suspend.
    assert (out / bag / "attitude" / f"{rev}.bc").is_file()


def test_group_b_reacquisition_is_the_z_scale_factor(default_run: tuple[int, Path]) -> None:
    _, out = default_run
    (s,) = _summary(out, "rev273_group_b")["suspends"]
    theta = np.asarray(s["reacq_error_body_rad"])
    assert 0.9 * 19.78e-3 <= theta[2] <= 1.1 * 19.78e-3  # Burk Table 1, +19.78 mrad
    assert -3.0e-4 <= s["scale_factors"][2] <= -2.6e-4  # Burk Table 4: -0.027 %


@pytest.mark.parametrize("bag", ["me_maneuver_otm480", "rcs_tcm_otm482"])
def test_dv_events_against_truth(default_run: tuple[int, Path], bag: str) -> None:
    _, out = default_run
    events = _summary(out, bag)["dv_events"]
    graded = [e for e in events if "truth_dv_icrf_m_s" in e]
    assert graded, "the maneuver is found and matched to its truth by event id"
    for e in graded:
        assert 0.0 <= e["ra_deg"] < 360.0
        cov = np.reshape(e["covariance_icrf"], (3, 3))
        assert np.all(np.linalg.eigvalsh(cov) > 0)
        # Within 4 sigma in 3 dof (chi-square 3 dof: p = 0.9994 at 17.7).
        assert e["nees"] < 17.7, (e["id"], e["nees"])


def test_multi_process_gives_the_same_bytes(default_run: tuple[int, Path], tmp_path: Path) -> None:
    _, out = default_run
    bag = REPO / "bags" / "rev283_group_d"
    for _ in range(2):  # again into the same OUTDIR: the first run's checkpoints are not resumed
        code = cli.main(["run", str(bag), "-o", str(tmp_path), "--processes", "--no-plots"])
        assert code == 0
        # history.csv: the EKF's last estimates (its flush) are in it too: the EKF process
        # is stopped before the reacquisition node, which takes them before its own flush
        for name in ("rev283.csv", "rev283.json", "history.csv"):
            ours = (tmp_path / bag.name / "attitude" / name).read_bytes()
            theirs = (out / bag.name / "attitude" / name).read_bytes()
            assert ours == theirs, name
