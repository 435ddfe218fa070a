"""The reacquisition node hands the EKF's covariance to the pipeline with its history (the
start priors of a suspend of the EKF's own history, issue 23 item 5)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from rclpy.parameter import Parameter

from gnc_replay.core import frames, mekf
from gnc_replay.nodes import cdr
from gnc_replay.nodes.reacquisition import ReacquisitionNode
from gnc_replay.testing import RosHarness

pytestmark = pytest.mark.ros

T0 = 1_500_000_000 * 1_000_000_000


def _estimate(k: int, n: int) -> mekf.Estimate:
    cov = np.diag(np.arange(1.0, n + 1.0)) * 1e-12 * (k + 1)
    est = mekf.Estimate(
        stamp_ns=T0 + k * 10**9,
        quaternion=frames.normalize([0.2, -0.3, 0.1, 0.9]),
        rate=np.zeros(3),
        bias=np.zeros(3),
        scale_factor=np.zeros(3),
        misalignment=np.zeros(6),
        n_states=n,
        covariance=cov,
        mode=mekf.FilterMode.GYRO_ONLY if k else mekf.FilterMode.STAR_AIDED,
        time_since_fix=float(k),
    )
    return est


@pytest.mark.parametrize(("source", "n"), [("ekf", 6), ("onboard", 15)])
def test_the_estimates_covariance_reaches_the_pipeline(
    ros: RosHarness, tmp_path: Path, source: str, n: int
) -> None:
    node = ReacquisitionNode(
        context=ros.context,
        parameter_overrides=[
            Parameter("source", value=source),
            Parameter("use_sim_time", value=False),
            Parameter("output_dir", value=str(tmp_path)),
        ],
    )
    ros.add(node)
    callback = node._on_history if source == "ekf" else node._on_fallback
    chunk = cdr.HistoryBuffer(16)  # the node takes the EKF's chunks as bytes
    for k in range(3):
        chunk.add(k + 1, _estimate(k, n))
    data = chunk.take()
    assert data is not None
    callback(data)
    node.input.drain()
    held = node.pipeline._hist_cov if source == "ekf" else node.pipeline._alt_cov
    assert held.t.tolist() == [T0 + k * 10**9 for k in range(3)]
    for k in range(3):
        expected = np.diag(np.arange(1.0, 7.0)) * 1e-12 * (k + 1)
        assert_allclose(held.col(0)[k].reshape(6, 6), expected, rtol=0, atol=0)
