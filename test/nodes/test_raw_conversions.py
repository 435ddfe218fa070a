"""The raw CDR readers (dashboard, ΔV node) agree with rclpy's own deserialization."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from gnc_msgs.msg import AttitudeEstimate, SruFix
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from gnc_replay.core import telemetry as tm
from gnc_replay.errors import SampleRejected
from gnc_replay.nodes import cdr
from gnc_replay.nodes import msgs as conv
from gnc_replay.nodes.dashboard import conversions as dash_conv

finite = st.floats(-1e3, 1e3, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    sec=st.integers(0, 2**31 - 1),
    frame=st.text(alphabet="abz_/", max_size=11),
    q=st.tuples(finite, finite, finite, finite),
    n=st.sampled_from([0, 6, 15]),
    mode=st.sampled_from([0, 1]),
    tsf=finite,
)
def test_estimate_raw_matches_rclpy(
    sec: int, frame: str, q: tuple[float, ...], n: int, mode: int, tsf: float
) -> None:
    msg = AttitudeEstimate()
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = 17
    msg.header.frame_id = frame
    msg.attitude.x, msg.attitude.y, msg.attitude.z, msg.attitude.w = q
    msg.n_states = n
    msg.covariance = np.diag(np.arange(1.0, n + 1.0) * 1e-8).ravel() if n else []
    msg.mode = mode
    msg.time_since_fix = tsf
    data = serialize_message(msg)
    assert dash_conv.dashboard_estimate_raw(data) == dash_conv.dashboard_estimate(msg)
    assert dash_conv.dashboard_estimate_mode_raw(data) == (sec * 1_000_000_000 + 17, mode)


@settings(max_examples=40, deadline=None)
@given(
    frame=st.text(alphabet="abz_/", max_size=11),
    state=st.sampled_from([0, 1, 2]),
    valid=st.booleans(),
)
def test_sru_state_raw_matches_rclpy(frame: str, state: int, valid: bool) -> None:
    msg = SruFix()
    msg.header.stamp.sec = 5
    msg.header.frame_id = frame
    msg.seq = 2**40 + 3
    msg.sid_state = state
    msg.valid = valid
    assert dash_conv.dashboard_sru_state_raw(serialize_message(msg)) == dash_conv.dashboard_sru(msg)


def test_truncated_buffers_are_rejected() -> None:
    data = serialize_message(AttitudeEstimate(n_states=6, covariance=[0.0] * 36))
    with pytest.raises(SampleRejected):
        dash_conv.dashboard_estimate_raw(data[:-9])
    with pytest.raises(SampleRejected):
        dash_conv.dashboard_sru_state_raw(serialize_message(SruFix())[:20])
    with pytest.raises(SampleRejected):
        dash_conv.dashboard_estimate_mode_raw(b"\x00\x00\x00\x00" + data[4:])  # big-endian mark


@settings(max_examples=40, deadline=None)
@given(
    frame=st.text(alphabet="abz_/", max_size=11),
    q=st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda v: sum(x * x for x in v) > 0.1),
    n=st.sampled_from([6, 15]),
)
def test_estimate_attitude_raw_matches_rclpy(frame: str, q: tuple[float, ...], n: int) -> None:
    unit = np.asarray(q) / np.linalg.norm(q)
    msg = AttitudeEstimate(n_states=n, covariance=[1e-9] * (n * n), seq=77)
    msg.header.stamp.sec = 1_500_000_000
    msg.header.frame_id = frame
    msg.attitude.x, msg.attitude.y, msg.attitude.z, msg.attitude.w = unit.tolist()
    stamp, got = cdr.estimate_attitude_raw(serialize_message(msg))
    ref = conv.estimate_from_msg(msg)
    assert stamp == ref.stamp_ns
    np.testing.assert_array_equal(got, ref.quaternion)


def test_estimate_attitude_raw_rejects_a_non_unit_quaternion_by_seq() -> None:
    msg = AttitudeEstimate(n_states=6, covariance=[0.0] * 36, seq=41)
    msg.attitude.w = 0.5
    with pytest.raises(SampleRejected, match="seq 41"):
        cdr.estimate_attitude_raw(serialize_message(msg))


@settings(max_examples=60, deadline=None)
@given(
    t=st.integers(0, 2**31 * 1_000_000_000 - 1),  # builtin_interfaces/Time: int32 seconds
    seq=st.integers(0, 2**64 - 1),
    n=st.sampled_from([0, 6, 15]),
    mode=st.sampled_from([0, 1]),
    since=st.one_of(st.floats(0.0, 1e7), st.just(float("inf"))),
    frame=st.text(alphabet="abyz_", min_size=1, max_size=9),
    seed=st.integers(0, 2**16),
)
def test_estimate_cdr_is_what_rclpy_reads_back(
    t: int, seq: int, n: int, mode: int, since: float, frame: str, seed: int
) -> None:
    from gnc_replay.core import mekf

    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    est = mekf.Estimate(
        stamp_ns=t,
        quaternion=q / np.linalg.norm(q),
        rate=rng.normal(size=3),
        bias=rng.normal(size=3),
        scale_factor=rng.normal(size=3),
        misalignment=rng.normal(size=6),
        n_states=n,
        covariance=rng.normal(size=(n, n)),
        mode=mekf.FilterMode(mode),
        time_since_fix=since,
    )
    expected = conv.estimate_to_msg(est, seq=seq, frame_id=frame)
    data = cdr.estimate_to_cdr(est, seq=seq, frame_id=frame)
    assert len(data) == len(serialize_message(expected))
    assert deserialize_message(data, AttitudeEstimate) == expected  # padding bytes aside


def _outcome(fn: Any, arg: Any) -> tuple[str, str]:
    try:
        return "ok", repr(fn(arg))
    except SampleRejected as exc:
        return "rejected", str(exc)


def _sensor_messages(seed: int) -> list[tuple[Any, Any, Any]]:
    """Random and valid IRU, SRU and onboard messages with their two converters."""
    from gnc_msgs.msg import IruPacket, OnboardAttitude

    from gnc_replay.testing import sample_message

    rng = np.random.default_rng(seed)
    iru = sample_message(IruPacket, seed)
    n = int(rng.integers(0, 9))
    iru.stamp_ns = (1_500_000_000 * 10**9 + np.cumsum(rng.integers(1, 10**9, n))).tolist()
    iru.rate = rng.normal(0, 1e-3, 3 * n + int(rng.integers(0, 2))).tolist()  # sometimes bad
    iru.delta_angle = rng.normal(0, 1e-4, 3 * n).tolist()
    iru.sample_interval = float(rng.choice([0.125, 0.0, 11.0]))
    sru = sample_message(SruFix, seed)
    sru.sid_state = int(rng.integers(0, 4))
    q = rng.normal(size=4)
    q /= np.linalg.norm(q) * float(rng.choice([1.0, 1.0, 0.5]))
    sru.attitude.x, sru.attitude.y, sru.attitude.z, sru.attitude.w = q.tolist()
    sru.sigma = rng.choice([1e-5, -1.0, 2.0], 3).tolist()
    onboard = sample_message(OnboardAttitude, seed)
    onboard.attitude.x, onboard.attitude.y, onboard.attitude.z, onboard.attitude.w = q.tolist()
    onboard.mode = int(rng.integers(0, 3))
    return [
        (iru, conv.iru_from_msg, cdr.iru_from_cdr),
        (sru, conv.sru_from_msg, cdr.sru_from_cdr),
        (onboard, conv.onboard_from_msg, cdr.onboard_from_cdr),
    ]


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_sensor_cdr_readers_agree_with_the_message_path(seed: int) -> None:
    """The raw readers the EKF and reacquisition nodes use: same result, or the same
    rejection, as rclpy's deserialization followed by the *_from_msg converter."""
    for msg, from_msg, from_cdr in _sensor_messages(seed):
        data = serialize_message(msg)
        assert _outcome(from_cdr, data) == _outcome(from_msg, msg)
        for cut in (3, 20, len(data) // 2):  # truncated: rejected, never raised
            with pytest.raises(SampleRejected):
                from_cdr(data[:cut])


@settings(max_examples=60, deadline=None)
@given(
    life=st.integers(0, 2**31 * 1_000_000_000 - 1),
    node=st.text(alphabet="abc_/xyz", max_size=17),
    topic=st.text(alphabet="abc_/xyz", max_size=23),
    count=st.integers(0, 2**64 - 1),
)
def test_ack_cdr_is_what_rclpy_reads_back(life: int, node: str, topic: str, count: int) -> None:
    from gnc_msgs.msg import Ack

    back = deserialize_message(cdr.ack_to_cdr(life, node, topic, count), Ack)
    assert (back.node, back.topic, back.count) == (node, topic, count)
    assert back.header.stamp.sec * 1_000_000_000 + back.header.stamp.nanosec == life
    assert back.header.frame_id == ""


@settings(max_examples=60, deadline=None)
@given(
    life=st.integers(0, 2**31 * 1_000_000_000 - 1),
    frame=st.text(alphabet="abc_/xyz", max_size=9),
    node=st.text(alphabet="abc_/xyzé", max_size=17),
    topic=st.text(alphabet="abc_/xyz", max_size=23),
    count=st.integers(0, 2**64 - 1),
)
def test_ack_from_cdr_reads_what_rclpy_writes(
    life: int, frame: str, node: str, topic: str, count: int
) -> None:
    from gnc_msgs.msg import Ack

    msg = Ack(node=node, topic=topic, count=count)
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(life, 1_000_000_000)
    assert cdr.ack_from_cdr(serialize_message(msg)) == (life, node, topic, count)
    assert cdr.ack_from_cdr(cdr.ack_to_cdr(life, node, topic, count)) == (life, node, topic, count)


def test_ack_from_cdr_refuses_a_truncated_buffer() -> None:
    data = cdr.ack_to_cdr(1, "/ekf", "/iru/rates", 3)
    for cut in (0, 10, 20, len(data) - 1):
        with pytest.raises(ValueError):
            cdr.ack_from_cdr(data[:cut])


def test_a_consumers_norm_rule_counts_quantised_quaternions_on_either_path() -> None:
    """With a node's UnitNorm, 2e-5 off unit is renormalised and counted by the CDR and
    the message readers alike; 1e-3 off is rejected as with the strict rule."""
    from gnc_msgs.msg import OnboardAttitude

    norm = tm.UnitNorm(3.2e-5)
    for off in (2e-5, 1e-3):
        msg = OnboardAttitude()
        msg.seq = 7
        msg.attitude.x, msg.attitude.w = 0.6 * (1 + off), 0.8 * (1 + off)
        fix = SruFix()
        fix.valid, fix.sigma = True, np.array([1e-5, 1e-5, 1e-5])
        fix.attitude = msg.attitude
        readers = (
            lambda m=msg: conv.onboard_from_msg(m, norm=norm).quaternion,
            lambda m=msg: cdr.onboard_from_cdr(serialize_message(m), norm=norm).quaternion,
            lambda f=fix: conv.sru_from_msg(f, norm=norm).quaternion,
            lambda f=fix: cdr.sru_from_cdr(serialize_message(f), norm=norm).quaternion,
        )
        for read in readers:
            if off < 1e-4:
                assert np.linalg.norm(read()) == pytest.approx(1.0, abs=1e-15)
            else:
                with pytest.raises(SampleRejected, match=r"within 3\.2e-05"):
                    read()
        with pytest.raises(SampleRejected, match="is not 1 within 1e-06"):
            conv.onboard_from_msg(msg)  # without a rule: the strict one
    assert norm.renormalised == 4 and norm.largest_offset == pytest.approx(2e-5, rel=1e-6)


@settings(max_examples=60, deadline=None)
@given(
    frame=st.text(alphabet="abz_/", max_size=11),
    q=st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda v: sum(x * x for x in v) > 0.1),
    n=st.sampled_from([0, 6, 15]),
    mode=st.sampled_from([0, 1]),
    since=st.one_of(st.floats(0.0, 1e7), st.just(-1.0)),
    seed=st.integers(0, 2**16),
)
def test_estimate_from_cdr_is_estimate_from_msg(
    frame: str, q: tuple[float, ...], n: int, mode: int, since: float, seed: int
) -> None:
    """Every field of the reacquisition node's raw reader equals the message path's."""
    rng = np.random.default_rng(seed)
    unit = np.asarray(q) / np.linalg.norm(q)
    msg = AttitudeEstimate(n_states=n, covariance=rng.normal(size=n * n).tolist(), seq=9)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_500_000_000, 123
    msg.header.frame_id = frame
    msg.attitude.x, msg.attitude.y, msg.attitude.z, msg.attitude.w = unit.tolist()
    msg.rate.x, msg.rate.y, msg.rate.z = rng.normal(size=3).tolist()
    msg.gyro_bias.x, msg.gyro_bias.y, msg.gyro_bias.z = rng.normal(size=3).tolist()
    msg.scale_factor = rng.normal(size=3).tolist()
    msg.misalignment = rng.normal(size=6).tolist()
    msg.mode, msg.time_since_fix = mode, since
    got = cdr.estimate_from_cdr(serialize_message(msg))
    ref = conv.estimate_from_msg(msg)
    for field in ref.__dataclass_fields__:
        a, b = getattr(got, field), getattr(ref, field)
        if isinstance(b, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape, field
            np.testing.assert_array_equal(a, b, err_msg=field)
        else:
            assert a == b and type(a) is type(b), field


@pytest.mark.parametrize("read", [cdr.estimate_from_cdr, cdr.estimate_history_from_cdr])
def test_the_estimate_readers_reject_what_the_message_path_rejects(
    read: Callable[[bytes], Any],
) -> None:
    """The full reader and the onboard mode's light one (stamp, attitude, mode, covariance)."""
    bad_cov = AttitudeEstimate(n_states=6, covariance=[0.0] * 35, seq=3)
    bad_cov.attitude.w = 1.0
    with pytest.raises(SampleRejected, match="35 values for 6 states"):
        read(serialize_message(bad_cov))
    bad_mode = AttitudeEstimate(n_states=0, mode=7, seq=4)
    bad_mode.attitude.w = 1.0
    with pytest.raises(SampleRejected, match="unknown estimator mode 7"):
        read(serialize_message(bad_mode))
    with pytest.raises(SampleRejected):
        read(serialize_message(bad_mode)[:-9])
    not_unit = AttitudeEstimate(n_states=0, seq=6)
    not_unit.attitude.w = 2.0
    with pytest.raises(SampleRejected, match="seq 6"):
        read(serialize_message(not_unit))


@settings(max_examples=30, deadline=None)
@given(
    q=st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda v: sum(x * x for x in v) > 0.1),
    n=st.sampled_from([0, 6, 15]),
    mode=st.sampled_from([0, 1]),
    seed=st.integers(0, 2**16),
)
def test_estimate_history_from_cdr_is_estimate_from_cdr(
    q: tuple[float, ...], n: int, mode: int, seed: int
) -> None:
    """The onboard-mode reader's stamp, attitude, mode and covariance are the full reader's."""
    rng = np.random.default_rng(seed)
    unit = np.asarray(q) / np.linalg.norm(q) * (1.0 + 1e-6)
    msg = AttitudeEstimate(n_states=n, covariance=rng.normal(size=n * n).tolist(), seq=5)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_500_000_000, 77
    msg.attitude.x, msg.attitude.y, msg.attitude.z, msg.attitude.w = unit.tolist()
    msg.mode = mode
    data = serialize_message(msg)
    full = cdr.estimate_from_cdr(data, norm=tm.UnitNorm(1e-4))
    stamp, got_q, got_mode, cov = cdr.estimate_history_from_cdr(data, norm=tm.UnitNorm(1e-4))
    assert stamp == full.stamp_ns and got_mode == int(full.mode)
    np.testing.assert_array_equal(got_q, full.quaternion)
    np.testing.assert_array_equal(cov, full.covariance)
