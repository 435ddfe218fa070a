"""The player's options declared from their fields (gnc_replay.nodes.player.options)."""

from __future__ import annotations

from typing import Any

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from gnc_replay.core import spec
from gnc_replay.errors import ConfigError
from gnc_replay.nodes.player.options import PlayerOptions, declare_options
from gnc_replay.params import node_defaults
from gnc_replay.testing import RosHarness, undescribed_parameters


def node(ros: RosHarness, name: str, **overrides: Any) -> Node:
    ps = [Parameter(k, value=v) for k, v in overrides.items()]
    return ros.add(Node(name, context=ros.context, parameter_overrides=ps))


def test_every_parameter_is_described_and_has_its_yaml_value(ros: RosHarness) -> None:
    n = node(ros, "options_a", topics=["/a", "/b"], rate=2.0)
    opts = declare_options(n, node_defaults("player"), bags=["x.mcap"])
    assert undescribed_parameters(n, PlayerOptions) == {}
    assert set(spec.parameters(PlayerOptions)) == set(node_defaults("player"))
    assert opts.bags == ("x.mcap",) and opts.topics == ("/a", "/b") and opts.rate == 2.0
    assert opts.exclude_topics == () and opts.qos_depth == 100
    assert n.describe_parameter("exclude_topics").type == Parameter.Type.STRING_ARRAY.value
    assert n.describe_parameter("clock_hz").description.endswith(", Hz")
    assert n.describe_parameter("ack_wait_timeout").additional_constraints == ">= 0"


def test_a_time_in_ns_is_exact(ros: RosHarness) -> None:
    until = 1_700_000_000_030_000_001  # above 2**53: a float would round it
    n = node(ros, "options_c", playback_until_ns=until)
    assert declare_options(n, node_defaults("player")).playback_until_ns == until
    assert n.describe_parameter("playback_until_ns").integer_range[0].to_value == 2**62


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("rate", -1.0),
        ("qos_depth", 0),
        ("ack_stall_timeout", -0.5),
        ("playback_until_ns", -1),
        ("topics", [1, 2]),
    ],
)
def test_a_bad_value_names_its_parameter(ros: RosHarness, name: str, value: Any) -> None:
    n = node(ros, f"options_{name}", **{name: value})
    with pytest.raises(ConfigError, match=name):
        declare_options(n, node_defaults("player"))


def test_a_missing_default_names_the_file(ros: RosHarness) -> None:
    d = node_defaults("player")
    del d["remap"]
    with pytest.raises(ConfigError, match=r"config/player\.yaml has no value for remap"):
        declare_options(node(ros, "options_b"), d)
