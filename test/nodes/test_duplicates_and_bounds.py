"""The nodes' input paths drop duplicates by (seq, stamp) and refuse giant IRU packets
(issue 21 items 2 and 4), called as their subscriptions call them."""

from __future__ import annotations

import numpy as np
import pytest
from gnc_msgs.msg import SruFix, ThrusterPulses
from rclpy.serialization import serialize_message

from gnc_replay.core import telemetry as tm
from gnc_replay.errors import SampleRejected
from gnc_replay.nodes import cdr
from gnc_replay.nodes import msgs as cv
from gnc_replay.nodes.delta_v import DeltaVNode
from gnc_replay.nodes.ekf import EkfNode
from gnc_replay.nodes.reacquisition import ReacquisitionNode
from gnc_replay.testing import RosHarness

pytestmark = pytest.mark.ros

T0 = 1_494_874_800_000_000_000
DT_NS = 125_000_000


def _iru_cdr(seq: int, n: int = 8, spacing_ns: int = DT_NS, end_ns: int = T0) -> bytes:
    stamps = end_ns - spacing_ns * np.arange(n - 1, -1, -1, dtype=np.int64)
    rate = np.tile([1e-4, -2e-4, 3e-4], (n, 1))
    samples = tm.IruSamples(stamps, rate, rate * 0.125, 0.125, 1, seq)
    return bytes(serialize_message(cv.iru_to_msg(samples)))


def _fix_cdr(seq: int, stamp_ns: int) -> bytes:
    msg = SruFix()
    msg.header.stamp = cv.ns_to_time(stamp_ns)
    msg.seq = seq
    msg.unit_id = 1
    msg.valid = True
    msg.attitude.w = 1.0
    msg.sigma = [7.2e-5, 1.8e-5, 1.8e-5]
    msg.stars_identified = 5
    return bytes(serialize_message(msg))


def test_a_two_million_sample_packet_is_refused_at_the_cdr_reader() -> None:
    data = _iru_cdr(7, n=2_000_000, spacing_ns=1)
    bounds = tm.IruBounds(max_samples=4096, min_spacing_s=1e-3)
    with pytest.raises(SampleRejected, match=r"/iru/rates seq 7.*2000000 samples"):
        cdr.iru_from_cdr(data, bounds=bounds)
    dense = _iru_cdr(8, n=100, spacing_ns=1)
    with pytest.raises(SampleRejected, match=r"1 ns apart"):
        cdr.iru_from_cdr(dense, bounds=bounds)
    assert len(cdr.iru_from_cdr(_iru_cdr(9), bounds=bounds)) == 8


def test_the_ekf_drops_a_repeat_and_rejects_a_giant_packet(ros: RosHarness) -> None:
    node = ros.add(EkfNode(context=ros.context))
    assert node.iru_bounds == tm.IruBounds(4096, 1e-3)  # config/ekf.yaml
    first = _iru_cdr(0, end_ns=T0)
    node._on_iru(first)
    node._on_iru(_iru_cdr(1, end_ns=T0 + 10**9))
    node._on_iru(first)  # the same packet again (a merged copy)
    assert node._iru_samples == 16
    assert node.rejections() == {"duplicate /iru/rates": 1}
    assert "/iru/rates seq 0" in node.last_rejection()
    node._on_iru(_iru_cdr(2, n=20_000, spacing_ns=1, end_ns=T0 + 2 * 10**9))
    assert node.rejections()["iru_malformed"] == 1
    assert "iru_max_samples_per_packet" in node.last_rejection()
    assert node._iru_samples == 16  # the good data kept, the giant packet never counted
    fix = _fix_cdr(0, T0 + 10**9)
    node._on_sru(fix)
    node._on_sru(fix)
    assert node._fixes == 1 and node.rejections()["duplicate /sru/attitude"] == 1


def test_the_reacquisition_node_drops_repeats(ros: RosHarness) -> None:
    node = ros.add(ReacquisitionNode(context=ros.context))
    for _ in range(3):
        node._on_iru(_iru_cdr(0))
        node._on_sru(_fix_cdr(0, T0))
    assert node.rejections() == {"duplicate /iru/rates": 2, "duplicate /sru/attitude": 2}
    node._on_iru(_iru_cdr(1, n=5000, end_ns=T0 + 10**9 * 700))
    assert node.rejections()["rejected"] == 1  # more than iru_max_samples_per_packet


def test_the_delta_v_node_counts_a_pulse_once(ros: RosHarness) -> None:
    node = ros.add(DeltaVNode(context=ros.context))
    msg = ThrusterPulses()
    msg.header.stamp = cv.ns_to_time(T0)
    msg.seq = 4
    msg.interval = 0.125
    msg.thruster_ids = [1, 3]
    msg.on_time = [0.05, 0.05]
    node._on_pulses(msg)
    node._on_pulses(msg)
    assert node.pipeline.buffered() + node.input.held == 1  # held in its reorder window
    assert node.rejections() == {"duplicate /thrusters/pulses": 1}
    assert "/thrusters/pulses seq 4" in node.last_rejection()


def test_the_spacing_rule_looks_at_rising_steps_only() -> None:
    """Equal or falling stamps are the filters' to drop, not the spacing rule's; a close
    rising step is refused beside them (the packet's least step alone is not the rule)."""
    bounds = tm.IruBounds(max_samples=4096, min_spacing_s=1e-3)
    bounds.check_spacing(np.array([T0, T0, T0 + DT_NS, T0 - DT_NS], dtype=np.int64))
    bounds.check_spacing(np.array([T0], dtype=np.int64))
    close = np.array([T0, T0 - DT_NS, T0 - DT_NS + 10, T0 + DT_NS], dtype=np.int64)
    with pytest.raises(SampleRejected, match=r"10 ns apart"):
        bounds.check_spacing(close)


def test_the_spacing_rule_is_the_same_on_short_and_long_packets() -> None:
    """Packets of up to 64 stamps are first checked on exact Python integers, longer ones on
    int64 steps only: either way a packet gets the same verdict, also where an int64 step
    overflows (the jump from the least to the greatest stamp)."""
    bounds = tm.IruBounds(max_samples=4096, min_spacing_s=1e-3)
    big, small = int(np.iinfo(np.int64).max), int(np.iinfo(np.int64).min)
    for n in (1, 40):  # 2 and 80 stamps
        low = [small + k * DT_NS for k in range(n)]
        high = [big - k * DT_NS for k in range(n)][::-1]
        bounds.check_spacing(np.array(low + high, dtype=np.int64))
        bounds.check_spacing(np.array([T0 + k * DT_NS for k in range(2 * n)], dtype=np.int64))
        close = [T0 + k * DT_NS for k in range(2 * n)]
        close[-1] = close[-2] + 999_999
        with pytest.raises(SampleRejected, match=r"999999 ns apart"):
            bounds.check_spacing(np.array(close, dtype=np.int64))
