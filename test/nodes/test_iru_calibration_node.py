"""The ``iru_calibration`` node in-process, and the EKF's /attitude/calibration."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from gnc_msgs.msg import EkfCalibration, GyroInformation, IruCalibration
from rclpy.parameter import Parameter
from test_ekf_node import Rig, Scenario
from test_params import assert_declared_as_in_yaml

from gnc_replay.core import iru
from gnc_replay.errors import StoreError
from gnc_replay.nodes import common
from gnc_replay.nodes import msgs as cv
from gnc_replay.nodes.iru_calibration import IruCalibrationNode
from gnc_replay.testing import RosHarness

DAY_NS = 86_400 * 1_000_000_000
LATCHED = common.event_qos(10)


def suspend_item(name: str, days: float, seed: int) -> iru.Evidence:
    """A suspend's information from y = H x + v on a few directions of the state."""
    rng = np.random.default_rng(seed)
    h = rng.normal(size=(4, 9))
    y = h @ iru.IruConfig().prior_mean + rng.normal(size=4) * 1e-6
    epoch = iru.IruConfig().prior_epoch_ns + int(days * DAY_NS)
    return iru.Evidence(name, epoch, h.T @ h * 1e12, h.T @ y * 1e12)


def ekf_segment() -> iru.CalibrationSegment:
    """A calibration's posterior: prior N(0, P0) updated by a full-rank y = H x + v."""
    rng = np.random.default_rng(9)
    p0 = np.diag(np.full(9, 1e-6))
    h = rng.normal(size=(12, 9))
    lam = np.linalg.inv(p0) + h.T @ h * 1e12
    cov = np.linalg.inv(lam)
    mean = cov @ (h.T @ (h @ np.full(9, 1e-5)) * 1e12)
    t = iru.IruConfig().prior_epoch_ns - 30 * DAY_NS
    return iru.CalibrationSegment(t, t + 3600 * 10**9, mean, cov, np.zeros(9), p0)


def test_node_fuses_stores_and_serves_leave_one_out_priors(ros: RosHarness, tmp_path: Path) -> None:
    store = tmp_path / "iru.json"
    overrides = [Parameter("store_path", value=str(store))]
    node = ros.add(IruCalibrationNode(context=ros.context, parameter_overrides=overrides))
    assert_declared_as_in_yaml(ros, node, "iru_calibration")
    out = ros.subscribe("/iru/calibration", IruCalibration, common.event_qos(1))
    ros.spin_until(lambda: len(out) >= 1, what="the latched first /iru/calibration")
    assert not out[0].valid and len(out[0].evidence) == 0
    pub_s = ros.probe.create_publisher(GyroInformation, "/reacquisition/gyro_information", LATCHED)
    pub_e = ros.probe.create_publisher(EkfCalibration, "/attitude/calibration", LATCHED)
    ros.wait_for_subscribers(pub_s)
    ros.wait_for_subscribers(pub_e)
    items = [suspend_item("rev272", 90, 1), suspend_item("rev285", 100, 2)]
    for item in items:
        pub_s.publish(cv.gyro_information_to_msg(item))
    pub_e.publish(cv.ekf_calibration_to_msg(ekf_segment()))
    ros.spin_until(lambda: len(out[-1].evidence) == 3, what="three items of evidence")
    last = out[-1]
    assert last.valid and last.revision == 4  # the new store, then one write per item
    # a subscriber rebuilds the node's knowledge and takes a suspend's prior without it
    seen = cv.iru_knowledge_from_msg(last)
    np.testing.assert_array_equal(seen.config.walk_variance, node.config.walk_variance)
    direct = iru.IruKnowledge(node.config, [*items, ekf_segment().evidence()])
    for item in items:
        got = seen.prior_for(item.epoch_ns, exclude=item.source_id)
        want = direct.prior_for(item.epoch_ns, exclude=item.source_id)
        np.testing.assert_allclose(got[0], want[0], rtol=1e-12, atol=0)
        np.testing.assert_allclose(got[1], want[1], rtol=1e-12, atol=1e-30)
        assert np.trace(got[1]) > 2 * np.trace(seen.posterior(item.epoch_ns).covariance)
    # damaged evidence is counted, not used
    bad = cv.gyro_information_to_msg(items[0])
    bad.source_id = "rev999"
    bad.information_vector[0] = float("nan")
    pub_s.publish(bad)
    ros.spin_until(lambda: bool(node.rejections()), what="the damaged item rejected")
    assert node.rejections() == {"gyro_information_rejected": 1} and len(node.knowledge) == 3
    # the store holds every item; a node started later begins from it
    assert len(json.loads(store.read_text())["evidence"]) == 3
    later = ros.add(
        IruCalibrationNode("iru_later", context=ros.context, parameter_overrides=overrides)
    )
    assert len(later.knowledge) == 3 and later.revision == 4
    store.write_text("{damaged")
    with pytest.raises(StoreError, match="left as it is"):
        IruCalibrationNode("iru_damaged", context=ros.context, parameter_overrides=overrides)
    assert store.read_text() == "{damaged"


def test_ekf_publishes_its_calibration_segment_with_its_prior(ros: RosHarness) -> None:
    sc = Scenario(12)
    rig = Rig(ros, use_sim_time=False, calibration="on")
    got = ros.subscribe("/attitude/calibration", EkfCalibration, common.event_qos(1))
    knowledge = ros.add(IruCalibrationNode(context=ros.context))
    for k in range(12):
        rig.step(sc, k)
    rig.node.flush()
    ros.spin_until(lambda: len(got) == 1, what="the calibration segment at the end of data")
    seg = cv.ekf_calibration_from_msg(got[0])
    assert seg.source_id == f"ekf-calibration-{seg.start_ns}" and seg.end_ns > seg.start_ns
    assert seg.prior_covariance[0, 0] == pytest.approx(1e-3**2)  # config/ekf.yaml
    assert not seg.prior_mean.any()
    assert seg.covariance[2, 2] < seg.prior_covariance[2, 2]  # the Z roll informed eps_z
    ev = seg.evidence()
    assert ev.kind == iru.KIND_EKF and ev.matrix[2, 2] > 0.0
    ros.spin_until(lambda: len(knowledge.knowledge) == 1, what="the segment in the knowledge")
    assert knowledge.knowledge.evidence[0].same(ev)


def test_run_starts_the_node_only_with_an_iru_store(tmp_path: Path) -> None:
    from gnc_replay.cli import build_parser
    from gnc_replay.errors import ConfigError
    from gnc_replay.graph import settings

    parser = build_parser("run")
    assert "iru_calibration" not in settings.extras(parser.parse_args(["run"]))
    store = tmp_path / "iru.json"
    args = parser.parse_args(
        ["run", "--iru-store", str(store), "-p", "iru_calibration:misalignment_walk:=1e-10"]
    )
    args.node_params = settings.node_parameters(args)
    given = {p.name: p.value for p in settings.extras(args)["iru_calibration"]}
    assert given == {"store_path": str(store), "misalignment_walk": 1e-10}
    args = parser.parse_args(["run", "--iru-store", "s", "-p", "iru_calibration:store_path:=x"])
    with pytest.raises(ConfigError, match="store_path"):
        settings.node_parameters(args)
