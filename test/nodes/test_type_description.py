"""Nodes a long-lived process makes again and again go without ``~/get_type_description``.

rclpy (Jazzy wheels) never finalizes that service's rcl/rmw state when a node is destroyed
(~1.1 KiB per node: ``bench/bench_leaks.py``), so the in-process graph, which makes its
nodes anew for every bag, and the player's hidden flow node turn it off. A node made the
plain way keeps it, and a caller who sets the parameter decides.
"""

from __future__ import annotations

from pathlib import Path

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from gnc_replay.graph import in_process as graph
from gnc_replay.io.bags import open_writer
from gnc_replay.nodes.common import TYPE_DESCRIPTION_SERVICE, without_type_description
from gnc_replay.nodes.ekf import EkfNode
from gnc_replay.nodes.player import PlayerNode
from gnc_replay.testing import RosHarness


def services_of(ros: RosHarness, node: Node) -> set[str]:
    """The service names ``node`` offers, as the ROS graph sees them (own participant)."""
    names: set[str] = set()

    def offered() -> bool:
        found = ros.probe.get_service_names_and_types_by_node(node.get_name(), node.get_namespace())
        names.update(name for name, _ in found)
        return f"{node.get_fully_qualified_name()}/get_parameters" in names

    ros.spin_until(offered, timeout=10.0)
    return names


def test_graph_nodes_go_without_it(ros: RosHarness) -> None:
    ekf = ros.add(graph.graph_node("ekf", ros.context, []))
    assert ekf.get_parameter(TYPE_DESCRIPTION_SERVICE).value is False
    assert "/ekf/get_type_description" not in services_of(ros, ekf)


def test_a_plain_node_and_an_explicit_setting_keep_it(ros: RosHarness) -> None:
    plain = ros.add(EkfNode(node_name="ekf_plain", context=ros.context))
    assert "/ekf_plain/get_type_description" in services_of(ros, plain)
    kept = ros.add(
        graph.graph_node("ekf", ros.context, [Parameter(TYPE_DESCRIPTION_SERVICE, value=True)])
    )
    assert kept.get_parameter(TYPE_DESCRIPTION_SERVICE).value is True
    assert "/ekf/get_type_description" in services_of(ros, kept)


def test_the_players_flow_node_goes_without_it(ros: RosHarness, tmp_path: Path) -> None:
    with open_writer(tmp_path / "bag", "mcap") as bag:
        bag.add_topic("/a", "std_msgs/msg/String")
        bag.write_raw("/a", 1_700_000_000_000_000_000, serialize_message(String(data="x")))
    node = ros.add(
        PlayerNode(
            bags=[str(tmp_path / "bag")],
            context=ros.context,
            parameter_overrides=[Parameter("progress", value=False)],
        )
    )
    flow = node._flow
    assert flow.get_parameter(TYPE_DESCRIPTION_SERVICE).value is False
    assert f"{flow.get_fully_qualified_name()}/get_type_description" not in services_of(ros, flow)
    assert "/player/get_type_description" in services_of(ros, node)


def test_without_type_description_keeps_the_callers_overrides() -> None:
    given = [Parameter("max", value=True)]
    out = without_type_description(given)
    assert [(p.name, p.value) for p in out] == [("max", True), (TYPE_DESCRIPTION_SERVICE, False)]
    assert given == [given[0]]  # not modified
    explicit = [Parameter(TYPE_DESCRIPTION_SERVICE, value=True)]
    assert without_type_description(explicit) == explicit
    assert [(p.name, p.value) for p in without_type_description()] == [
        (TYPE_DESCRIPTION_SERVICE, False)
    ]
