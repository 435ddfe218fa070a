"""Topic selection, remaps and QoS choice, without a node (the node's own tests play bags)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from gnc_replay.errors import ConfigError
from gnc_replay.io.bag import QosInfo, TopicInfo
from gnc_replay.nodes.player.options import PlayerOptions, check_options
from gnc_replay.nodes.player.topics import (
    TopicFilter,
    adapt_qos,
    import_type,
    load_qos_overrides,
    parse_remaps,
    qos_from_override,
    service_of,
)


def test_filter_include_exclude_and_regexes() -> None:
    names = ["/a", "/b", "/c", "/iru/rates", "/sru/fix"]
    everything = TopicFilter()
    assert [n for n in names if everything.accepts(n)] == names
    opts = PlayerOptions(bags=(), topics=("/a", "/b", "/iru/rates"), exclude_topics=("/b",))
    assert [n for n in names if TopicFilter.from_options(opts).accepts(n)] == ["/a", "/iru/rates"]
    opts = PlayerOptions(bags=(), regex="ru/", exclude_regex="^/sru")
    assert [n for n in names if TopicFilter.from_options(opts).accepts(n)] == ["/iru/rates"]


def test_bad_regular_expression_and_rate_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="regular expression"):
        check_options(PlayerOptions(bags=(), exclude_regex="("))
    with pytest.raises(ConfigError, match="rate must be > 0"):
        check_options(PlayerOptions(bags=(), rate=0.0))
    check_options(PlayerOptions(bags=(), rate=0.0, max=True))  # --max needs no rate


def test_remaps() -> None:
    assert parse_remaps(["/a:=/x", "/b:=/y"]) == {"/a": "/x", "/b": "/y"}
    for bad in ("/a", ":=/x", "/a:="):
        with pytest.raises(ConfigError, match="bad remap"):
            parse_remaps([bad])


def test_qos_overrides_file(tmp_path: Path) -> None:
    assert load_qos_overrides("") == {}
    good = tmp_path / "qos.yaml"
    good.write_text("/a:\n  depth: 7\n")
    assert load_qos_overrides(str(good)) == {"/a": {"depth": 7}}
    listed = tmp_path / "list.yaml"
    listed.write_text("- 1\n")
    with pytest.raises(ConfigError, match="not a mapping"):
        load_qos_overrides(str(listed))
    with pytest.raises(ConfigError, match="cannot read"):
        load_qos_overrides(str(tmp_path / "missing.yaml"))


def test_qos_from_override() -> None:
    base = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST)
    qos = qos_from_override(
        {"reliability": "best_effort", "depth": 3, "deadline": {"sec": 1, "nsec": 5}}, base
    )
    assert qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.depth == 3
    assert qos.deadline == Duration(seconds=1, nanoseconds=5)
    with pytest.raises(ConfigError, match="unknown value"):
        qos_from_override({"durability": "forever"}, base)
    with pytest.raises(ConfigError, match="unknown key"):
        qos_from_override({"colour": "red"}, base)


def test_adapt_qos_follows_the_recording() -> None:
    opts = PlayerOptions(bags=(), qos_depth=5)
    none = adapt_qos(TopicInfo("/a", "std_msgs/msg/String"), opts)
    assert none.reliability == ReliabilityPolicy.RELIABLE
    assert none.durability == DurabilityPolicy.VOLATILE
    assert none.depth == 5
    lossy = TopicInfo("/a", "std_msgs/msg/String", offered_qos=(QosInfo("best_effort"),))
    assert adapt_qos(lossy, opts).reliability == ReliabilityPolicy.BEST_EFFORT
    mixed = (QosInfo("best_effort"), QosInfo("reliable", "transient_local"))
    latched = TopicInfo("/a", "std_msgs/msg/String", offered_qos=mixed)
    assert adapt_qos(latched, opts).reliability == ReliabilityPolicy.RELIABLE
    assert adapt_qos(latched, opts).durability == DurabilityPolicy.VOLATILE  # not all latched
    window = PlayerOptions(bags=(), qos_depth=5, max=True, max_in_flight=64)
    assert adapt_qos(latched, window).depth == 65


def test_import_type() -> None:
    assert import_type("std_msgs/msg/String") is String
    assert import_type("std_msgs/String") is String
    with pytest.raises(ImportError):
        import_type("alien_msgs/msg/Probe")


def test_import_type_of_service_events_and_action_parts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from rcl_interfaces.srv import GetParameters_Event

    assert import_type("rcl_interfaces/srv/GetParameters_Event") is GetParameters_Event
    assert import_type("std_msgs/String") is String
    # an action package as rosidl_generator_py lays it out: __init__ lists only some parts
    pkg = tmp_path / "fake_actions" / "action"
    pkg.mkdir(parents=True)
    (pkg.parent / "__init__.py").write_text("")
    (pkg / "_fibonacci.py").write_text(
        "class Fibonacci: pass\nclass Fibonacci_FeedbackMessage: pass\n"
        "class Fibonacci_SendGoal_Event: pass\n"
    )
    (pkg / "__init__.py").write_text(
        "from fake_actions.action._fibonacci import Fibonacci\n"
        "from fake_actions.action._fibonacci import Fibonacci_SendGoal_Event\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    assert import_type("fake_actions/action/Fibonacci_FeedbackMessage").__name__ == (
        "Fibonacci_FeedbackMessage"
    )
    assert import_type("fake_actions/action/Fibonacci_SendGoal_Event").__name__ == (
        "Fibonacci_SendGoal_Event"
    )
    for bad in ("", "std_msgs", "std_msgs/idl/String", "a/b/c/d"):
        with pytest.raises(ValueError):
            import_type(bad)
    with pytest.raises(AttributeError):
        import_type("fake_actions/action/Fibonacci_Nothing")


def test_filter_of_service_events_like_jazzy() -> None:
    ev, typ = "/add/_service_event", "example_interfaces/srv/AddTwoInts_Event"
    assert service_of(ev, typ) == "/add"
    assert service_of(ev, "std_msgs/msg/String") is None  # a hidden topic, not events
    assert service_of("/add", typ) is None

    def plays(**kw: Any) -> set[str]:
        f = TopicFilter.from_options(PlayerOptions(bags=(), **kw))
        return {n for n, t in ((ev, typ), ("/a", "std_msgs/msg/String")) if f.accepts(n, t)}

    assert plays() == {ev, "/a"}
    assert plays(services=("/add",)) == {ev}
    assert plays(topics=("/a",)) == {"/a"}
    assert plays(topics=("/a",), services=("/add",)) == {ev, "/a"}
    assert plays(exclude_services=(ev,)) == {"/a"}
    assert plays(regex="add") == {ev}
