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
import os
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from gnc_replay.testing import Frames, WsClient

REPO = Path(__file__).resolve().parents[2]
BAG = REPO / "test" / "data" / "bad" / "clean"


class Run:
    """``gnc-replay run`` in a process of its own, its stderr collected by a thread."""

    def __init__(self, out: Path, *extra: str) -> None:
        cmd = [sys.executable, "-m", "gnc_replay.cli", "run", str(BAG), "-o", str(out)]
        self.proc = subprocess.Popen(
            [*cmd, "--no-plots", "-r", "40", *extra],
            cwd=REPO,
            stderr=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            text=True,
            start_new_session=True,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line)

    def wait_for(self, what: str, cond: Callable[[], Any], timeout: float = 60.0) -> Any:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = cond()
            if value:
                return value
            assert self.proc.poll() is None, f"run ended ({self.proc.returncode}) before {what}"
            time.sleep(0.05)  # polling the run's log / page with a deadline
        raise AssertionError(f"timed out waiting for {what}; log tail: {self.log()[-1500:]}")

    def port(self, pattern: str) -> int:
        def found() -> int | None:
            m = re.search(pattern, self.log())
            return int(m.group(1)) if m else None

        port: int = self.wait_for(pattern, found)
        return port

    def log(self) -> str:
        return "".join(self.lines)

    def finish(self, timeout: float = 120.0) -> int:
        try:
            self.proc.wait(timeout=timeout)
        finally:
            if self.proc.poll() is None:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._reader.join(5.0)
        return self.proc.returncode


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
    run = Run(
        tmp_path / "out",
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
        if run.proc.poll() is None:
            os.killpg(run.proc.pid, signal.SIGKILL)
    assert code == 0, run.log()[-2000:]
    summary = json.loads((tmp_path / "out" / "clean" / "summary.json").read_text())
    assert summary["summary"]["suspends"], (summary, run.log()[-3000:])
