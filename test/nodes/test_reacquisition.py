"""The reacquisition node in-process: telemetry in through the probe, fit + chunks + CK out."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from gnc_msgs.msg import (
    CorrectedAttitude,
    IruPacket,
    OnboardAttitude,
    ReacquisitionEvent,
    ReacquisitionFit,
    SruFix,
)
from numpy.testing import assert_allclose
from rclpy.parameter import Parameter
from test_params import assert_declared_as_in_yaml

from gnc_replay.core import frames
from gnc_replay.core import telemetry as tm
from gnc_replay.core.reacq import GyroPrior
from gnc_replay.core.reacq import refit as rq_refit
from gnc_replay.errors import ConfigError
from gnc_replay.io import ck, refit_input
from gnc_replay.nodes import msgs as cv
from gnc_replay.nodes.reacquisition import EVENT_QOS, ReacquisitionNode
from gnc_replay.testing import RosHarness

pytestmark = pytest.mark.ros

T0 = 1_500_000_000 * 1_000_000_000
DT = 0.125
SRU_SIGMA = np.array([72e-6, 18e-6, 18e-6])


def _telemetry(seed: int = 0):
    """60 s star-aided, a 40-min suspend (Z turn then X spin at 4.5 mrad/s), 60 s after."""
    rng = np.random.default_rng(seed)
    pre, turn, spin, post = 60.0, 120.0, 2280.0, 60.0
    rates = np.vstack(
        [
            np.zeros((round(pre / DT), 3)),
            np.tile([0.0, 0.0, 2e-3], (round(turn / DT), 1)),
            np.tile([4.5e-3, 0.0, 0.0], (round(spin / DT), 1)),
            np.zeros((round(post / DT), 3)),
        ]
    )
    n = rates.shape[0]
    eps = np.array([-7.6e-5, 2.6e-4, -2.9e-4])
    dphi = rates * DT
    q_true = frames.integrate(frames.normalize([0.2, -0.3, 0.1, 0.9]), dphi)
    meas = dphi * (1 + eps) + rng.normal(0, 2.4e-7 * np.sqrt(DT), (n, 3))
    meas += frames.rotate_to_body(q_true[:-1], np.array([-6e-8, 0.0, -4e-8])) * DT
    stamp = T0 + np.arange(n + 1, dtype=np.int64) * 125_000_000
    k0, k1 = round(pre / DT), round((pre + turn + spin) / DT)
    q_gyro = q_true.copy()
    q_gyro[k0:] = frames.integrate(q_true[k0], meas[k0:])
    return stamp, q_true, q_gyro, meas, k0, k1, rng


def _node(ros: RosHarness, out: Path, **overrides: object) -> ReacquisitionNode:
    values = {
        "output_dir": str(out),
        "reacq_window": 30.0,
        "use_sim_time": False,
        "chunk_size": 100,
    }
    values.update(overrides)
    node = ReacquisitionNode(
        context=ros.context,
        parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
    )
    return ros.add(node)  # type: ignore[return-value]


def _play(ros: RosHarness, stop: int | None = None, event: bool = True):
    stamp, q_true, q_gyro, meas, k0, k1, rng = _telemetry()
    pubs = {
        "iru": ros.probe.create_publisher(IruPacket, "/iru/rates", 500),
        "sru": ros.probe.create_publisher(SruFix, "/sru/attitude", 500),
        "aacs": ros.probe.create_publisher(OnboardAttitude, "/aacs/attitude", 500),
        "event": ros.probe.create_publisher(
            ReacquisitionEvent, "/attitude/reacquisition", EVENT_QOS
        ),
    }
    for pub in pubs.values():
        ros.wait_for_subscribers(pub)
    end = stamp.size if stop is None else stop
    for k in range(8, end, 8):
        pubs["iru"].publish(
            cv.iru_to_msg(
                tm.IruSamples(
                    stamp_ns=stamp[k - 7 : k + 1],
                    rate=meas[k - 8 : k] / DT,
                    delta_angle=meas[k - 8 : k],
                    sample_interval=DT,
                    seq=k // 8,
                )
            )
        )
        suspended = k0 < k < k1
        q_fix = frames.multiply(frames.from_rotvec(rng.normal(0, SRU_SIGMA)), q_true[k])
        state = (
            tm.SidState.SUSPENDED
            if suspended
            else (tm.SidState.REACQUIRED if k == k1 else tm.SidState.TRACKING)
        )
        pubs["sru"].publish(
            cv.sru_to_msg(
                tm.SruFix(
                    stamp_ns=int(stamp[k]),
                    state=state,
                    valid=not suspended,
                    quaternion=q_fix,
                    sigma=SRU_SIGMA,
                    stars=0 if suspended else 6,
                    seq=k // 8,
                )
            )
        )
        if k % 16 == 0:
            gyro = k0 <= k <= k1
            pubs["aacs"].publish(
                cv.onboard_to_msg(
                    tm.OnboardAttitude(
                        stamp_ns=int(stamp[k]),
                        quaternion=q_gyro[k] if gyro else q_true[k],
                        rate=meas[k - 1] / DT,
                        mode=tm.OnboardMode.GYRO_ONLY if gyro else tm.OnboardMode.STAR_AIDED,
                        seq=k // 16,
                    )
                )
            )
        if k == k1 and event:
            msg = ReacquisitionEvent()
            msg.header.stamp = cv.ns_to_time(int(stamp[k1]))
            msg.suspend_id = "rev272"
            msg.suspend_start = cv.ns_to_time(int(stamp[k0]))
            msg.suspend_end = cv.ns_to_time(int(stamp[k1]))
            msg.duration = float((stamp[k1] - stamp[k0]) / 1e9)
            msg.error_body = cv.array_to_vector3(frames.attitude_error(q_fix, q_gyro[k1]))
            msg.covariance = np.diag(SRU_SIGMA**2).reshape(9)
            msg.gyro_only_attitude = cv.array_to_quaternion(q_gyro[k1])
            msg.fix_attitude = cv.array_to_quaternion(q_fix)
            pubs["event"].publish(msg)
        if k % 80 == 0:
            ros.spin_for(0.01)
    return stamp, q_true, q_gyro, k0, k1


def test_every_parameter_is_a_described_setting_with_a_value_in_the_yaml(
    ros: RosHarness,
) -> None:
    node = ros.add(ReacquisitionNode(context=ros.context))
    assert_declared_as_in_yaml(ros, node, "reacquisition")
    assert node.source == "onboard" and node.output_dir is None and node.gap_threshold is None
    assert_allclose(node.config.drift_sigma, [4.0e-8] * 3)
    assert node.config.reacq_max_fixes == 600 and not node.joint


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("reacq_window", 0.0),
        ("drift_sigma", [-1e-8, 0.0, 0.0]),
        ("scale_factor_mean", [0.0, 0.0]),
        ("chunk_size", 0),
        ("source", "telemetry"),
    ],
)
def test_an_out_of_range_value_names_the_parameter(
    ros: RosHarness, tmp_path: Path, name: str, value: object
) -> None:
    with pytest.raises(ConfigError, match=name):
        _node(ros, tmp_path, **{name: value})


def test_source_is_case_insensitive(ros: RosHarness, tmp_path: Path) -> None:
    assert _node(ros, tmp_path, source="EKF").source == "ekf"


def test_node_corrects_a_suspend_and_writes_the_ck(ros: RosHarness, tmp_path: Path) -> None:
    fits = ros.subscribe("/attitude/reacquisition/fit", ReacquisitionFit, EVENT_QOS)
    chunks = ros.subscribe("/attitude/corrected", CorrectedAttitude)
    node = _node(ros, tmp_path)
    _stamp, q_true, q_gyro, _k0, _k1 = _play(ros)
    ros.spin_until(lambda: len(fits) >= 1, 20.0, "a fit")
    fit = fits[0]
    assert fit.suspend_id == "rev272" and fit.suspend_ended
    assert fit.method == ReacquisitionFit.METHOD_SCALE_FACTOR_DRIFT
    assert fit.source == "onboard"
    ros.spin_until(lambda: any(c.final_chunk for c in chunks), 10.0, "the final chunk")
    t, q, sigma = cv.reacq_corrected_from_msgs([c for c in chunks if c.suspend_id == "rev272"])
    idx = ((t - T0) // 125_000_000).astype(int)
    before = frames.attitude_error(q_true[idx], q_gyro[idx])
    after = frames.attitude_error(q_true[idx], q)
    rms_b = np.sqrt(np.mean(np.sum(before**2, axis=1)))
    rms_a = np.sqrt(np.mean(np.sum(after**2, axis=1)))
    assert rms_a < 0.05 * rms_b, (rms_a, rms_b)
    assert np.all(sigma[1:] > 0)
    # Products: CK + CSV + JSON, the run's kernels once (issue 22 items 6, 7), and the CK
    # reads back as the CSV.
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [
        "gnc_replay.tm",
        "gnc_replay_sim.tf",
        "gnc_replay_sim.tsc",
        "naif0012.tls",
        "rev272.bc",
        "rev272.csv",
        "rev272.json",
        "rev272.refit.bin",  # what the mission step needs to refit it without a replay
    ]
    written = node.written[0]
    t_csv, q_csv, _ = ck.read_csv(tmp_path / "rev272.csv")
    assert_allclose(t_csv, t, atol=0)
    cmat, _, found = ck.read_ck(written, t_csv[::25])
    assert np.all(found)
    assert_allclose(cmat, frames.to_matrix(q_csv[::25]), atol=1e-12)
    # the mission step's refit from the refit input is the node's own refit, to the bit
    inp = refit_input.read(tmp_path / "rev272.refit.bin")
    gyro = GyroPrior(
        np.r_[node.config.scale_factor_mean, np.zeros(6)], np.diag(np.full(9, 1e-10)), "t", 1
    )
    ours = rq_refit(inp.product(), gyro, inp.config)
    theirs = node.pipeline.refit("rev272", gyro)
    assert ours.corrected.attitude.tobytes() == theirs.corrected.attitude.tobytes()
    assert ours.corrected.sigma.tobytes() == theirs.corrected.sigma.tobytes()
    assert (ours.changes, ours.version) == (theirs.changes, 2)


def test_node_flushes_a_suspend_that_never_ended(ros: RosHarness, tmp_path: Path) -> None:
    fits = ros.subscribe("/attitude/reacquisition/fit", ReacquisitionFit, EVENT_QOS)
    node = _node(ros, tmp_path)
    k0, k1 = _telemetry()[4:6]
    _play(ros, stop=(k0 + k1) // 2, event=False)
    ros.spin_for(0.5)
    assert fits == []
    node.flush()
    ros.spin_until(lambda: len(fits) >= 1, 10.0, "the flushed fit")
    assert not fits[0].suspend_ended
    assert fits[0].suspend_id.startswith("unended")
    report = (tmp_path / f"{fits[0].suspend_id}.json").read_text()
    assert '"suspend_ended": false' in report
