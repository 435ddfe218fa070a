"""``gnc-replay run --dashboard --foxglove``: the displays ride on the real graph.

The composed graph replays the corpus' clean bag (7.5 min of telemetry with a suspend, a
maneuver and a main-engine burn) at 40 × real time, in one process and with
``--processes``; while it runs, the dashboard's state moves on and a WebSocket client on
the Foxglove bridge sees the channels advertised and messages flowing. The ports are
free ones picked by the system (``--dashboard-port 0 --foxglove-port 0``) and read from
the run's log.
"""

from __future__ import annotations

import json
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gnc_replay.testing import CliRun, Frames, WsClient

REPO = Path(__file__).resolve().parents[2]
BAG = REPO / "test" / "data" / "bad" / "clean"


def page_state(port: int) -> dict[str, Any] | None:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=5) as resp:
            data: dict[str, Any] = json.loads(resp.read())
            return data
    except OSError:
        return None


@pytest.fixture(params=["in-process", "processes"])
def mode(request: pytest.FixtureRequest) -> Iterator[list[str]]:
    yield ["--processes"] if request.param == "processes" else []


def test_dashboard_and_bridge_follow_the_replay(tmp_path: Path, mode: list[str]) -> None:
    run = CliRun(
        [str(BAG), "-o", str(tmp_path / "out"), "--no-plots", "-r", "40"],
        "--dashboard",
        "--dashboard-port",
        "0",
        "--foxglove",
        "--foxglove-port",
        "0",
        *mode,
    )
    try:
        page = run.port(r"dashboard on http://127\.0\.0\.1:(\d+)/")
        bridge = run.port(r"Foxglove bridge on ws://127\.0\.0\.1:(\d+)")

        def sim_time() -> float:
            s = page_state(page)
            return float((s and s["state"].get("sim_time_s")) or 0.0)

        first = run.wait_for("sim time on the page", sim_time)
        run.wait_for("the page's sim time moving on", lambda: sim_time() > first + 10.0)
        run.wait_for(
            "estimates counted",
            lambda: (page_state(page) or {"state": {"counts": {}}})["state"]["counts"].get(
                "/attitude/estimate"
            ),
        )
        run.wait_for("estimates plotted", lambda: (page_state(page) or {}).get("est"))

        client = WsClient(bridge)
        got = Frames(client)
        try:
            run.wait_for("serverInfo", lambda: got.ops("serverInfo"))
            channels = run.wait_for(
                "estimate channel advertised",
                lambda: got.channels().get("/attitude/estimate"),
            )
            assert channels["schemaName"] == "gnc_msgs/msg/AttitudeEstimate"
            client.send_json(
                {"op": "subscribe", "subscriptions": [{"id": 3, "channelId": channels["id"]}]}
            )

            def flowing() -> bool:
                got.drain()
                return any(b[0] == 0x01 and b[1:5] == (3).to_bytes(4, "little") for b in got.binary)

            run.wait_for("estimates through the bridge", flowing)
        finally:
            client.close()
        code = run.finish()
    finally:
        run.kill()
    assert code == 0, run.log()[-2000:]
    summary = json.loads((tmp_path / "out" / "clean" / "summary.json").read_text())
    assert summary["summary"]["suspends"], (summary, run.log()[-3000:])
