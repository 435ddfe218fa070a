"""Issue 24 item 8: the CLI the way people type it, every verb alike (parse-level where the
exit path allows; no replay runs here)."""

from __future__ import annotations

import argparse
import json
import socket
from pathlib import Path

import pytest

from gnc_replay import cli
from gnc_replay.io import outdir

#: Arguments each verb accepts up to its parsing (files: ``FILE``, made by the test).
MINIMAL: dict[str, list[str]] = {
    "play": ["BAG"],
    "batch": ["BAG"],
    "mission": ["OUTDIR"],
    "dashboard": ["OUTDIR"],
    "node": ["ekf"],
    "simulate": ["wheel_bias", "-o", "OUT"],
    "make-bags": ["DIR"],
    "info": ["BAG"],
    "import": ["FILE", "-o", "OUT"],
    "import-ck": ["FILE", "--kernels", "FILE", "-o", "OUT"],
    "export": ["BAG", "-o", "OUT"],
    "dv-accuracy": ["FILE"],
    "dv-calibrate-thrust": ["FILE"],
    "dv-export": ["FILE", "-o", "OUT"],
}


def _verb_parser(name: str) -> argparse.ArgumentParser:
    parser = cli.build_parser(name)
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]  # type: ignore[no-any-return]


@pytest.mark.parametrize("verb", [v.name for v in cli.VERBS])
def test_a_typo_d_option_is_a_usage_error(
    verb: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    afile = tmp_path / "f.csv"
    afile.write_text("x\n")
    args = [str(afile) if a == "FILE" else a for a in MINIMAL.get(verb, [])]
    assert cli.main([verb, *args, "--dashbaord"]) == cli.EXIT_USAGE
    assert "unrecognized arguments: --dashbaord" in capsys.readouterr().err


def _longest_option(verb: str) -> str | None:
    actions = _verb_parser(verb)._actions
    longs = [o for a in actions for o in a.option_strings if o.startswith("--") and o != "--help"]
    return max(longs, key=len, default=None)


@pytest.mark.parametrize("verb", [v.name for v in cli.VERBS if _longest_option(v.name)])
def test_an_abbreviated_option_is_a_usage_error(
    verb: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    longest = _longest_option(verb)
    assert longest is not None
    afile = tmp_path / "f.csv"
    afile.write_text("x\n")
    args = [str(afile) if a == "FILE" else a for a in MINIMAL.get(verb, [])]
    prefix = longest[: max(3, len(longest) - 2)]
    assert cli.main([verb, *args, prefix]) == cli.EXIT_USAGE
    assert f"unrecognized arguments: {prefix}" in capsys.readouterr().err


@pytest.mark.parametrize("verb", [v.name for v in cli.VERBS])
def test_every_option_has_help(verb: str) -> None:
    parser = _verb_parser(verb)
    bare = [a.dest for a in parser._actions if not a.help]
    assert not bare, f"{verb}: options without help text: {bare}"


def test_ros_arguments_go_to_ros_only_after_ros_args() -> None:
    assert cli.split_ros_args("node", ["ekf", "--ros-args", "-p", "a:=1"]) == (
        ["ekf"],
        ["--ros-args", "-p", "a:=1"],
    )
    assert cli.split_ros_args("run", ["B", "--ros-args", "-p", "ekf:a:=1"]) == (
        ["B", "-p", "ekf:a:=1"],
        [],
    )
    assert cli.split_ros_args("info", ["B", "--ros-args"]) == (["B", "--ros-args"], [])


def test_a_typo_d_verb_names_the_verb_meant(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["rnu", "bags"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did you mean 'run'" in err


def test_rate_zero_is_a_usage_error_naming_max(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["run", "-r", "0"]) == cli.EXIT_USAGE
    assert "--max" in capsys.readouterr().err


def test_a_missing_table_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["dv-accuracy", str(tmp_path / "nope.csv")]) == cli.EXIT_USAGE
    assert "no such file" in capsys.readouterr().err


@pytest.mark.parametrize("verb", ["simulate", "import"])
def test_an_existing_output_names_force(
    verb: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bag"
    out.mkdir()
    table = tmp_path / "t.csv"
    table.write_text("stream,t\n")
    first = "wheel_bias" if verb == "simulate" else str(table)
    assert cli.main([verb, first, "-o", str(out)]) == cli.EXIT_FAILED
    err = capsys.readouterr().err
    assert "exists already" in err and "--force" in err


def test_a_busy_display_port_is_one_line_naming_port_zero() -> None:
    from gnc_replay.verbs.run import busy_port

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        args = argparse.Namespace(dashboard=True, dashboard_port=port, foxglove=False)
        line = busy_port(args)
    assert line is not None and "\n" not in line
    assert f"port {port}" in line and "--dashboard-port 0" in line
    free = argparse.Namespace(dashboard=True, dashboard_port=0, foxglove=True, foxglove_port=0)
    assert busy_port(free) is None


def test_a_port_a_run_just_closed_is_not_busy() -> None:
    """The connections of a dashboard that just ended linger in TIME_WAIT; the servers bind
    with SO_REUSEADDR, so the check must not call the port busy (it did: the dashboard
    bench's second run was refused)."""
    from gnc_replay.verbs.run import busy_port

    with socket.socket() as server:
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", 0))
        server.listen()
        port = server.getsockname()[1]
        with socket.create_connection(("127.0.0.1", port)) as client:
            conn, _ = server.accept()
            conn.close()  # the server's side closes first: its end waits in TIME_WAIT
            client.recv(1)
    args = argparse.Namespace(dashboard=True, dashboard_port=port, foxglove=False)
    assert busy_port(args) is None


def test_the_display_defaults_leave_foxglove_bridge_its_port() -> None:
    from gnc_replay import config

    cfg = config.load_yaml("dashboard.yaml")
    ports = {cfg[n]["ros__parameters"]["port"] for n in ("dashboard", "foxglove_bridge")}
    assert 8765 not in ports and len(ports) == 2


def test_node_help_lists_the_node_parameters(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["node", "ekf", "--help"]) == cli.EXIT_OK
    out = capsys.readouterr().out
    assert "parameters of ekf" in out and "publish_rate_hz (float" in out


def test_a_used_outdir_is_cleared_of_the_earlier_run_only(tmp_path: Path) -> None:
    unit = tmp_path / "old_bag"
    (unit / "dv").mkdir(parents=True)
    (unit / "dv" / "dv_events.json").write_text("[]")
    (unit / "mine.txt").write_text("the user's")
    (unit / "manifest.json").write_text(
        json.dumps({"run_id": "r1", "created": ["dv/dv_events.json", "manifest.json"]})
    )
    (tmp_path / "summary.json").write_text("{}")
    removed, runs = outdir.clear_earlier(tmp_path)
    assert (removed, runs) == (3, ["r1"])
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["mine.txt", "old_bag"]
