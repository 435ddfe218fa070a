"""The ``delta_v`` node in-process: parameters, events equal to the core's, bad input flagged
and on /diagnostics, products in the output directory."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from gnc_msgs.msg import AacsMode, AccelCounts, DeltaVEvent, ThrusterPulses
from numpy.testing import assert_allclose
from rclpy.parameter import Parameter

from gnc_replay.core import dv
from gnc_replay.core import telemetry as tm
from gnc_replay.nodes import conversions as cv
from gnc_replay.nodes.delta_v import EVENT_QOS, DeltaVNode
from gnc_replay.testing import PROBE_QOS, RosHarness

_spec = importlib.util.spec_from_file_location(
    "dv_scenarios", Path(__file__).resolve().parents[1] / "core" / "test_dv.py"
)
assert _spec is not None and _spec.loader is not None
scen = importlib.util.module_from_spec(_spec)
sys.modules["dv_scenarios"] = scen
_spec.loader.exec_module(scen)

CFG = dv.load_propulsion_config()


def make_node(ros: RosHarness, **overrides: Any) -> DeltaVNode:
    ps = [
        Parameter("use_sim_time", value=False),
        Parameter("attitude_topic", value="/truth/attitude"),
        Parameter("settle_s", value=1.0),
    ] + [Parameter(k, value=v) for k, v in overrides.items()]
    node = DeltaVNode(context=ros.context, parameter_overrides=ps)
    ros.add(node)
    return node


def pulse_msgs(p: dv.PulseTable) -> list[ThrusterPulses]:
    out = []
    for k, t in enumerate(np.unique(p.t)):
        rows = p.t == t
        out.append(
            cv.pulses_to_msg(
                tm.ThrusterPulses(
                    round(t * tm.NS_PER_S), 0.125, p.thruster_id[rows], p.on_time[rows], seq=k
                )
            )
        )
    return out


def accel_msgs(a: dv.AccelTable) -> list[AccelCounts]:
    return [
        cv.accel_to_msg(
            tm.AccelCounts(
                round(a.t_end[j] * tm.NS_PER_S),
                float(a.interval[j]),
                int(a.dn[j]),
                np.zeros(2),
                a.thrust_direction[j],
                float(a.z_pre_aim[j]),
                float(a.delta_z[j]),
                bool(a.engine_on[j]),
                seq=j,
            )
        )
        for j in range(len(a))
    ]


def attitude_msgs(att: dv.AttitudeHistory, step: int) -> list[QuaternionStamped]:
    out = []
    for j in range(0, len(att), step):
        m = QuaternionStamped()
        m.header.stamp = cv.ns_to_time(round(att.t[j] * tm.NS_PER_S))
        m.quaternion = cv.array_to_quaternion(att.q[j])
        out.append(m)
    return out


def replay(
    ros: RosHarness,
    node: DeltaVNode,
    modes: list[tm.AacsModeState],
    pulses: dv.PulseTable,
    accel: dv.AccelTable,
    att_msgs: list[QuaternionStamped],
    n_events: int,
) -> tuple[list[DeltaVEvent], list[Vector3Stamped], list[DiagnosticArray]]:
    events = ros.subscribe("/dv/event", DeltaVEvent, EVENT_QOS)
    incs = ros.subscribe("/dv/increment", Vector3Stamped)
    diags = ros.subscribe("/diagnostics", DiagnosticArray)
    pubs = {
        "p": ros.probe.create_publisher(ThrusterPulses, "/thrusters/pulses", PROBE_QOS),
        "a": ros.probe.create_publisher(AccelCounts, "/accel/counts", PROBE_QOS),
        "m": ros.probe.create_publisher(AacsMode, "/aacs/mode", PROBE_QOS),
        "q": ros.probe.create_publisher(QuaternionStamped, "/truth/attitude", PROBE_QOS),
    }
    for pub in pubs.values():
        ros.wait_for_subscribers(pub)
    batches = [(pubs["p"], pulse_msgs(pulses)), (pubs["a"], accel_msgs(accel))]
    batches.append((pubs["q"], att_msgs))
    for pub, msgs in batches:
        for k in range(0, len(msgs), 200):  # the player's bursts: let the node keep up
            for m in msgs[k : k + 200]:
                pub.publish(m)
            ros.spin_for(0.05)
    ros.spin_for(0.3)
    for m in modes:
        pubs["m"].publish(cv.mode_to_msg(m))
    ros.spin_for(0.5)
    node.flush()  # end of the replay: the last event has no attitude past its end
    ros.spin_until(lambda: len(events) >= n_events, 20.0, f"{n_events} event(s)")
    ros.spin_for(0.2)
    return events, incs, diags


def test_parameters_have_descriptors(ros: RosHarness) -> None:
    node = make_node(ros)
    d = node.describe_parameter("settle_s")
    assert d.description and d.floating_point_range
    assert node.get_parameter("history_s").value == pytest.approx(21600.0)
    assert node.describe_parameter("attitude_topic").description


def test_me_maneuver_event_matches_the_core(ros: RosHarness, tmp_path: Path) -> None:
    mv = scen.build_me_maneuver()
    step = 8  # attitude at 1 Hz (slews at constant rate: slerp is exact between samples)
    att = dv.AttitudeHistory.from_arrays(mv.attitude.t[::step], mv.attitude.q[::step])
    node = make_node(ros, output_dir=str(tmp_path / "out"))
    events, incs, _ = replay(
        ros, node, mv.modes, mv.pulses, mv.accel, attitude_msgs(mv.attitude, step), 1
    )
    core = dv.compute_events(mv.modes, mv.pulses, mv.accel, att, CFG)
    want = next(e for e in core.events if e.event_id == "OTM-042")
    got = cv.dv_event_from_msg(next(e for e in events if e.event_id == "OTM-042"))
    assert got["kind"] == int(dv.EventKind.MAIN_ENGINE_MANEUVER)
    assert_allclose(got["dv_icrf"], want.dv_icrf, rtol=1e-9, atol=1e-12)
    assert_allclose(got["covariance"], want.covariance_icrf, rtol=1e-9, atol=1e-18)
    assert {c[0] for c in got["components"]} == {c.name for c in want.components}
    assert not got["flagged"] and got["source"] == "apriori"
    total = np.sum([cv.vector3_to_array(m.vector) for m in incs], axis=0)
    assert_allclose(total, want.dv_telemetry_icrf, atol=1e-12)
    records = json.loads((tmp_path / "out" / "dv_events.json").read_text())
    assert [r["event_id"] for r in records] == ["OTM-042"]
    assert (tmp_path / "out" / "small_forces.csv").read_text().startswith("# gnc_replay")
    assert node.counts.get("rejected", 0) == 0


def test_bad_input_flags_the_event_and_reports(ros: RosHarness) -> None:
    modes, pulses, att, _ = scen.build_rcs_maneuver()
    bad = dv.PulseTable.from_arrays(
        np.append(pulses.t, pulses.t[10]),
        np.append(pulses.thruster_id, 77),
        np.append(pulses.on_time, 0.05),
        0.125,
    )
    att_dense = dv.AttitudeHistory.from_arrays(
        np.arange(att.t[0], att.t[-1], 1.0),
        np.repeat(att.q[:1], np.arange(att.t[0], att.t[-1], 1.0).size, axis=0),
    )
    node = make_node(ros)
    events, _, diags = replay(
        ros, node, modes, bad, dv.AccelTable.from_messages([]), attitude_msgs(att_dense, 1), 3
    )
    by_id = {e.event_id: cv.dv_event_from_msg(e) for e in events}
    assert by_id["OTM-100"]["flagged"] and "unknown_thruster" in by_id["OTM-100"]["flag_reason"]
    assert not by_id["RWA-BIAS-1"]["flagged"]
    clean = dv.compute_events(modes, pulses, dv.AccelTable.from_messages([]), att_dense, CFG)
    want = next(e for e in clean.events if e.event_id == "OTM-100")
    assert_allclose(by_id["OTM-100"]["dv_icrf"], want.dv_icrf, rtol=1e-9)  # nothing else lost
    node.publish_diagnostics()
    ros.spin_until(
        lambda: any(
            kv.key == "rejected.unknown_thruster" and kv.value == "1"
            for d in diags
            for s in d.status
            for kv in s.values
        ),
        5.0,
        "diagnostics with the rejection",
    )
    assert node.counts["unknown_thruster"] == 1
