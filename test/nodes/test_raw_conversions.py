"""The raw CDR readers (dashboard, ΔV node) agree with rclpy's own deserialization."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from gnc_msgs.msg import AttitudeEstimate, AttitudeHistory, SruFix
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


@settings(max_examples=40, deadline=None)
@given(n=st.integers(0, 20), frame=st.text(alphabet="abz_/", max_size=11), seed=st.integers(0, 99))
def test_history_chunk_writer_and_reader_agree_with_rclpy(n: int, frame: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    stamps = [1_490_000_000 * tm.NS_PER_S + k * tm.NS_PER_S + seed for k in range(n)]
    q = [rng.normal(size=4) for _ in range(n)]
    modes = [int(m) for m in rng.integers(0, 2, n)]
    blocks = [rng.normal(size=(6, 6)) for _ in range(n)]
    data = cdr.history_to_cdr(7 + seed, stamps, q, modes, blocks, frame_id=frame)
    msg = deserialize_message(data, AttitudeHistory)
    assert (msg.seq, list(msg.stamp_ns), list(msg.mode)) == (7 + seed, stamps, modes)
    assert msg.header.frame_id == frame
    assert conv.time_to_ns(msg.header.stamp) == (stamps[-1] if n else 0)
    np.testing.assert_array_equal(np.asarray(msg.attitude), np.ravel(q))
    np.testing.assert_array_equal(np.asarray(msg.covariance), np.ravel(blocks))
    chunk = cdr.history_from_cdr(serialize_message(msg))  # rclpy's bytes, padding and all
    assert (chunk.seq, len(chunk), chunk.stamp_ns.tolist()) == (7 + seed, n, stamps)
    np.testing.assert_array_equal(chunk.attitude, np.reshape(q, (n, 4)))
    np.testing.assert_array_equal(chunk.covariance, np.reshape(blocks, (n, 6, 6)))


def test_a_damaged_history_chunk_is_rejected_and_a_bad_estimate_only_itself() -> None:
    q = [np.array([0.0, 0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.5, 1.0]), np.array([0, 0, 1.0, 0])]
    data = cdr.history_to_cdr(40, [1, 2, 3], q, [0, 1, 0], [np.eye(6)] * 3)
    chunk = cdr.history_from_cdr(data)
    assert chunk.sample(0)[2] is False and chunk.sample(2)[1].tolist() == [0, 0, 1.0, 0]
    with pytest.raises(SampleRejected, match="/attitude/estimate seq 41"):
        chunk.sample(1)  # |q| = 1.118: that estimate only
    with pytest.raises(SampleRejected, match="/attitude/estimate seq 41"):
        chunk.attitude_at(1)
    bad_mode = cdr.history_to_cdr(40, [1], q[:1], [7], [np.eye(6)])
    with pytest.raises(SampleRejected, match="unknown estimator mode 7"):
        cdr.history_from_cdr(bad_mode).sample(0)
    msg = deserialize_message(data, AttitudeHistory)
    msg.mode = [0, 1]  # 3 stamps, 2 modes
    with pytest.raises(SampleRejected, match="mode has 2 values, 3 expected"):
        cdr.history_from_cdr(serialize_message(msg))
    for cut in (3, 20, 40, len(data) - 8):
        with pytest.raises(SampleRejected):
            cdr.history_from_cdr(data[:cut])


def test_the_history_buffer_sends_full_chunks_and_says_when_it_stalled() -> None:
    buf = cdr.HistoryBuffer(3)
    assert buf.take() is None and not buf.stalled()

    class Est:
        def __init__(self, k: int) -> None:
            self.stamp_ns, self.mode = k * tm.NS_PER_S, k % 2
            self.quaternion = np.array([0.0, 0.0, 0.0, 1.0])
            self.covariance = np.diag(np.arange(1.0, 16.0)) * k  # 15 states: the 6 x 6 block

    assert [buf.add(10 + k, Est(k)) for k in (1, 2, 3)] == [False, False, True]
    data = buf.take()
    assert data is not None and len(buf) == 0
    chunk = cdr.history_from_cdr(data)
    assert chunk.seq == 11 and chunk.mode.tolist() == [1, 0, 1]
    np.testing.assert_array_equal(chunk.covariance[2], np.diag(np.arange(1.0, 7.0)) * 3)
    buf.add(14, Est(4))
    assert not buf.stalled()  # it grew since the last look
    assert buf.stalled()  # and not since
