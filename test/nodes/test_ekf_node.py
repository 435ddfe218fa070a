"""The ``ekf`` node in-process: topics, parameters, reacquisition, diagnostics, time jumps."""

from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from gnc_msgs.msg import (
    AacsMode,
    AttitudeEstimate,
    AttitudeHistory,
    IruPacket,
    ReacquisitionEvent,
    SruFix,
)
from rcl_interfaces.srv import DescribeParameters
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from test_params import assert_declared_as_in_yaml

from gnc_replay.core import frames
from gnc_replay.core import telemetry as tm
from gnc_replay.errors import ConfigError
from gnc_replay.nodes import cdr
from gnc_replay.nodes import msgs as cv
from gnc_replay.nodes.ekf import EkfNode
from gnc_replay.testing import PROBE_QOS, RosHarness

T0 = 1_493_000_000 * tm.NS_PER_S
DT = 0.125
SIGMA = np.array([7.2e-5, 1.8e-5, 1.8e-5])
EPS_Z = 2.15e-4


class Scenario:
    """Z roll at 3.9 mrad/s with a Z scale-factor error; SRU at 1 Hz; optional suspend."""

    def __init__(self, seconds: int, suspend: tuple[int, int] | None = None, seed: int = 0):
        rng = np.random.default_rng(seed)
        n = seconds * 8
        w = np.zeros((n, 3))
        w[:, 2] = 3.9e-3
        self.q = frames.integrate(frames.normalize([0.1, -0.2, 0.3, 0.9]), w * DT)[1:]
        phi = w * DT * np.array([1.0, 1.0, 1.0 + EPS_Z]) + 1e-7 * DT
        phi += 2.4e-7 * np.sqrt(DT) * rng.standard_normal((n, 3))
        self.stamps = T0 + np.arange(1, n + 1, dtype=np.int64) * 125_000_000
        self.phi = phi
        self.suspend = suspend
        self.rng = rng

    def packet(self, k: int, seq: int) -> IruPacket:
        sl = slice(8 * k, 8 * k + 8)
        s = tm.IruSamples(self.stamps[sl], self.phi[sl] / DT, self.phi[sl], DT, seq=seq)
        return cv.iru_to_msg(s)

    def fix(self, k: int, seq: int) -> SruFix:
        i = 8 * k + 7
        if self.suspend and self.suspend[0] <= k < self.suspend[1]:
            f = tm.SruFix(
                int(self.stamps[i]),
                tm.SidState.SUSPENDED,
                False,
                np.array([0, 0, 0, 1.0]),
                np.zeros(3),
                seq=seq,
            )
        else:
            v = SIGMA * self.rng.standard_normal(3)
            q = frames.normalize(frames.multiply(frames.from_rotvec(v), self.q[i]))
            f = tm.SruFix(int(self.stamps[i]), tm.SidState.TRACKING, True, q, SIGMA, 6, seq=seq)
        return cv.sru_to_msg(f)


class Rig:
    """The node under test with probe publishers; steps the stream one second at a time."""

    def __init__(self, ros: RosHarness, **overrides: object) -> None:
        params = [Parameter(k, value=v) for k, v in overrides.items()]
        self.ros = ros
        self.node: EkfNode = ros.add(  # type: ignore[assignment]
            EkfNode(context=ros.context, parameter_overrides=params)
        )
        self.pub_iru = ros.probe.create_publisher(IruPacket, "/iru/rates", PROBE_QOS)
        self.pub_sru = ros.probe.create_publisher(SruFix, "/sru/attitude", PROBE_QOS)
        self.pub_mode = ros.probe.create_publisher(AacsMode, "/aacs/mode", PROBE_QOS)
        self.pub_clock = ros.probe.create_publisher(Clock, "/clock", PROBE_QOS)
        for p in (self.pub_iru, self.pub_sru, self.pub_mode):
            ros.wait_for_subscribers(p)
        self.estimates = ros.subscribe("/attitude/estimate", AttitudeEstimate)
        self.reacq = ros.subscribe("/attitude/reacquisition", ReacquisitionEvent)
        self.diag = ros.subscribe("/diagnostics", DiagnosticArray)
        ros.wait_for_publishers("/attitude/estimate")
        self.seq = 0

    def step(self, sc: Scenario, k: int) -> None:
        """Publish second k: its IRU packet and its SRU message, wait until both are in."""
        self.seq += 1
        samples, fixes = self.node._iru_samples, self.node._fixes
        self.pub_iru.publish(sc.packet(k, self.seq))
        self.pub_sru.publish(sc.fix(k, self.seq))
        self.ros.spin_until(
            lambda: self.node._iru_samples > samples and self.node._fixes > fixes,
            what=f"second {k} processed",
        )

    def values(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.node.diagnostics().values}


def test_parameters_come_from_config_with_descriptors(ros: RosHarness) -> None:
    node = ros.add(EkfNode(context=ros.context))
    assert node.get_parameter("arw").value == pytest.approx(2.4e-7)
    assert node.get_parameter("calibration").value == "auto"
    assert node.get_parameter("use_sim_time").value is True
    client = ros.probe.create_client(DescribeParameters, "/ekf/describe_parameters")
    names = ["arw", "gate_probability", "publish_rate_hz", "max_gap_samples"]
    reply = ros.call(client, DescribeParameters.Request(names=names))
    for d in reply.descriptors:
        assert d.description
    assert reply.descriptors[1].floating_point_range[0].to_value < 1.0
    assert reply.descriptors[3].integer_range[0].from_value == 1


def test_every_parameter_is_a_described_setting_with_a_value_in_the_yaml(
    ros: RosHarness,
) -> None:
    node = ros.add(EkfNode(context=ros.context))
    assert_declared_as_in_yaml(ros, node, "ekf")
    assert node.describe_parameter("arw").description == "angle random walk, rad/sqrt(s)"
    assert node.settings.calibration == "auto" and node.config.calibration is False
    assert node.config.output_interval_s == 1.0


def test_node_settings_decide_the_derived_filter_settings(ros: RosHarness) -> None:
    overrides = [Parameter("calibration", value="ON"), Parameter("publish_rate_hz", value=4.0)]
    node = ros.add(EkfNode(context=ros.context, parameter_overrides=overrides))
    assert node.settings.calibration == "on" and node.config.calibration is True
    assert node.config.output_interval_s == 0.25 and node.filter.n_states == 15
    every_sample = [Parameter("publish_rate_hz", value=0.0)]
    every = ros.add(EkfNode("ekf_every", context=ros.context, parameter_overrides=every_sample))
    assert every.config.output_interval_s == 0.0


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("gate_probability", 1.0),
        ("max_gap_samples", 0),
        ("initial_bias_sigma", 0.0),
        ("publish_rate_hz", 2e3),
        ("calibration", "sometimes"),
    ],
)
def test_an_out_of_range_value_names_the_parameter(
    ros: RosHarness, name: str, value: object
) -> None:
    with pytest.raises(ConfigError, match=name):
        EkfNode(context=ros.context, parameter_overrides=[Parameter(name, value=value)])


def test_estimates_track_truth_and_reacquisition_is_published(ros: RosHarness) -> None:
    sc = Scenario(150, suspend=(60, 120))
    # live, in order: without the reorder window's hold (its own tests: test_ordered_input)
    rig = Rig(ros, use_sim_time=False, reorder_window_s=0.0)
    for k in range(150):
        rig.step(sc, k)
    ros.spin_until(lambda: len(rig.reacq) == 1, what="reacquisition event")
    ros.spin_until(lambda: len(rig.estimates) >= 145, what="estimates")
    # estimates at 1 Hz bag time, consecutive sequence numbers
    stamps = [cv.time_to_ns(m.header.stamp) for m in rig.estimates]
    assert np.all(np.diff(stamps) == tm.NS_PER_S)
    assert [m.seq for m in rig.estimates] == list(range(1, len(rig.estimates) + 1))
    last = cv.estimate_from_msg(rig.estimates[-1])
    i = int(np.searchsorted(sc.stamps, last.stamp_ns))
    assert np.all(np.abs(frames.attitude_error(sc.q[i], last.quaternion)) < 3 * SIGMA)
    modes = {
        m.mode
        for m in rig.estimates
        if 61 * 8 < np.searchsorted(sc.stamps, cv.time_to_ns(m.header.stamp)) < 119 * 8
    }
    assert modes == {AttitudeEstimate.MODE_GYRO_ONLY}
    assert rig.estimates[-1].mode == AttitudeEstimate.MODE_STAR_AIDED
    assert rig.estimates[-1].n_states == 6 and len(rig.estimates[-1].covariance) == 36

    r = cv.reacquisition_from_msg(rig.reacq[0])
    assert r.suspend_id == "suspend-1"
    assert r.duration_s == pytest.approx(60.0)
    assert r.suspend_start_ns == sc.stamps[60 * 8 + 7]
    i = int(np.searchsorted(sc.stamps, r.suspend_end_ns))
    truth = frames.attitude_error(sc.q[i], r.gyro_only_quaternion)
    assert np.all(np.abs(r.error_body - truth) < 3 * SIGMA)
    # ε_z Θ_z over the suspend: 2.15e-4 * 3.9e-3 * 60 s ≈ 50 µrad about Z
    assert r.error_body[2] == pytest.approx(EPS_Z * 3.9e-3 * 60.0, abs=3 * SIGMA[2])
    assert np.all(np.linalg.eigvalsh(r.covariance) > 0)
    v = rig.values()
    assert v["mode"] == "star_aided" and v["reacquisitions"] == "1"
    assert v["gate_rejections"] == "0"
    assert float(v["covariance_trace"]) > 0


def test_the_history_chunks_hold_every_estimate_once_in_order(ros: RosHarness) -> None:
    sc = Scenario(150, suspend=(60, 120))
    rig = Rig(ros, use_sim_time=False, reorder_window_s=0.0, history_chunk=16)
    chunks = ros.subscribe(cdr.HISTORY_TOPIC, AttitudeHistory)
    ros.wait_for_publishers(cdr.HISTORY_TOPIC)
    for k in range(150):
        rig.step(sc, k)
    ros.spin_until(lambda: len(rig.reacq) == 1, what="reacquisition event")
    ros.spin_until(lambda: len(rig.estimates) >= 145, what="estimates")
    # the last, partial chunk goes out once no estimate came for IDLE_FLUSH_S
    ros.spin_until(
        lambda: sum(len(c.stamp_ns) for c in chunks) == len(rig.estimates),
        what="every estimate in a chunk",
    )
    decoded = [cdr.history_from_cdr(serialize_message(c)) for c in chunks]
    assert all(0 < len(c) <= 16 for c in decoded)
    assert [c.seq for c in decoded] == list(np.cumsum([1] + [len(c) for c in decoded[:-1]]))
    assert [cv.time_to_ns(c.header.stamp) for c in chunks] == [int(c.stamp_ns[-1]) for c in decoded]
    for i, m in enumerate(rig.estimates):
        chunk = decoded[int(np.searchsorted([c.seq for c in decoded], m.seq, "right")) - 1]
        stamp, q, gyro, block = chunk.sample(m.seq - chunk.seq)
        est = cv.estimate_from_msg(m)
        assert stamp == est.stamp_ns and m.seq == i + 1
        np.testing.assert_array_equal(q, est.quaternion)
        assert gyro == (m.mode == AttitudeEstimate.MODE_GYRO_ONLY)
        np.testing.assert_array_equal(block, est.covariance[:6, :6])
    # the history up to the reacquisition was sent before the event: a chunk ends there
    end = cv.reacquisition_from_msg(rig.reacq[0]).suspend_end_ns
    early = [int(c.stamp_ns[-1]) - end for c in decoded[:-1] if len(c) < 16]
    assert len(early) == 1 and 0 <= early[0] < 10 * tm.NS_PER_S, early  # the confirmation


def test_bad_input_counted_and_reported_with_what_and_when(ros: RosHarness) -> None:
    sc = Scenario(30)
    # counted as it comes: without the reorder window's hold (its own tests: test_ordered_input)
    rig = Rig(ros, use_sim_time=False, reorder_window_s=0.0)
    for k in range(20):
        rig.step(sc, k)
    # NaN rates in one packet
    bad = sc.packet(20, 99)
    rate = np.array(bad.rate)
    rate[4] = np.nan
    bad.rate = rate
    rig.pub_iru.publish(bad)
    # a zero quaternion and a non-unit one
    for scale in (0.0, 1.1):
        fx = sc.fix(20, 100)
        fx.attitude.x, fx.attitude.y = fx.attitude.x * scale, fx.attitude.y * scale
        fx.attitude.z, fx.attitude.w = fx.attitude.z * scale, fx.attitude.w * scale
        rig.pub_sru.publish(fx)
    ros.spin_until(lambda: rig.node.bad_counts.get("fix_rejected", 0) == 2, what="rejections")
    ros.spin_until(lambda: rig.node.bad_counts.get("iru_nonfinite", 0) == 1, what="NaN count")
    ros.spin_until(lambda: len(rig.diag) >= 3, what="diagnostics")
    status = rig.diag[-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert values["bad.fix_rejected"] == "2"
    assert values["bad.iru_nonfinite"] == "1"
    assert "bad input" in status.message
    assert "at 1493000" in values["last_bad_input"]
    # a fix an hour in the future
    late = sc.fix(21, 101)
    late.header.stamp.sec += 3600
    rig.pub_sru.publish(late)
    ros.spin_until(lambda: rig.node.bad_counts.get("fix_future", 0) == 1, what="future fix")
    for k in range(22, 30):
        rig.step(sc, k)
    est = cv.estimate_from_msg(rig.estimates[-1])
    assert np.isfinite(est.covariance).all()
    i = int(np.searchsorted(sc.stamps, est.stamp_ns))
    assert np.all(np.abs(frames.attitude_error(sc.q[i], est.quaternion)) < 3 * SIGMA)


def test_a_quantised_fix_is_renormalised_and_counted_a_damaged_one_rejected(
    ros: RosHarness,
) -> None:
    """Telemetry quantises quaternions (Cassini: | |q| - 1 | up to 2.8e-5): 2e-5 off unit is
    accepted and counted, 1e-3 off is damage, as before."""
    sc = Scenario(30)
    rig = Rig(ros, use_sim_time=False)
    assert rig.node.get_parameter("quaternion_norm_tolerance").value == pytest.approx(3.2e-5)
    for k in range(20):
        rig.step(sc, k)
    assert rig.values()["quaternions_renormalised"] == "0"
    for k, off in ((20, 2e-5), (21, 1e-3)):
        rig.seq += 1
        fx = sc.fix(k, rig.seq)
        a = fx.attitude
        a.x, a.y, a.z, a.w = (v * (1.0 + off) for v in (a.x, a.y, a.z, a.w))
        rig.pub_iru.publish(sc.packet(k, rig.seq))
        rig.pub_sru.publish(fx)
    ros.spin_until(lambda: rig.node.bad_counts.get("fix_rejected", 0) == 1, what="rejection")
    ros.spin_until(lambda: rig.node.norm.renormalised == 1, what="renormalised count")
    v = rig.values()
    assert v["quaternions_renormalised"] == "1"
    assert float(v["quaternion_norm_offset_max"]) == pytest.approx(2e-5, rel=1e-3)
    assert v["bad.fix_rejected"] == "1" and "within 3.2e-05" in v["last_bad_input"]
    assert rig.node._fixes == 21  # the 2e-5 one went to the filter


def test_clock_jump_backwards_resets_and_says_so(ros: RosHarness) -> None:
    sc = Scenario(40)
    rig = Rig(ros)  # use_sim_time from config: true
    ros.wait_for_subscribers(rig.pub_clock)

    def tick(k: int) -> None:
        rig.pub_clock.publish(Clock(clock=cv.ns_to_time(int(sc.stamps[8 * k + 7]))))

    for k in range(20):
        tick(k)
        rig.step(sc, k)
    assert rig.node.filter.initialized
    ros.spin_until(lambda: len(rig.diag) >= 1, what="timer diagnostics on /clock")
    tick(2)  # bag loop: back to second 2
    ros.spin_until(lambda: rig.node.filter.reset_count == 1, what="reset")
    assert not rig.node.filter.initialized
    ros.spin_until(
        lambda: any("last_reset" in {kv.key for kv in d.status[0].values} for d in rig.diag),
        what="reset reported",
    )
    assert "clock jumped backwards" in rig.values()["last_reset"]
    # data replayed from the start: the filter comes back
    for k in range(2, 12):
        tick(k)
        rig.step(sc, k)
    assert rig.node.filter.initialized
    assert rig.node.filter.reset_count == 1  # data stamps continue after the reset


def test_calibration_follows_aacs_mode(ros: RosHarness) -> None:
    sc = Scenario(20)
    rig = Rig(ros, use_sim_time=False)
    for k in range(5):
        rig.step(sc, k)
    mode = AacsMode(gyro_calibration=True)
    mode.header.stamp = cv.ns_to_time(int(sc.stamps[5 * 8 + 7]))
    rig.pub_mode.publish(mode)
    for k in range(5, 20):
        rig.step(sc, k)
    ros.spin_until(lambda: rig.estimates[-1].n_states == 15, what="15 states")
    assert len(rig.estimates[-1].covariance) == 225
    assert rig.values()["n_states"] == "15"
