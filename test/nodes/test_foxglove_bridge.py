"""The Foxglove bridge: a minimal stdlib WebSocket client sees channels and messages.

The client speaks just enough of RFC 6455 (client handshake, masked frames out, unmasked
frames in) and of the Foxglove WebSocket protocol (serverInfo, advertise, subscribe,
binary message data, playback control request) to check what the Foxglove app relies on.
"""

from __future__ import annotations

import base64
import json
import os
import queue
import socket
import struct
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from gnc_msgs.msg import AttitudeEstimate
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

from gnc_replay.nodes.foxglove_bridge import FoxgloveBridgeNode, ros2msg_schema
from gnc_replay.testing import RosHarness, StandInPlayer

T0 = 1_500_000_000 * 1_000_000_000
NS = 1_000_000_000


class WsClient:
    """Blocking RFC 6455 client; a reader thread puts (opcode, payload) on ``frames``."""

    def __init__(self, port: int, subprotocol: str = "foxglove.sdk.v1") -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=10)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                f"Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {subprotocol}\r\n\r\n"
            ).encode()
        )
        self.file = self.sock.makefile("rb")
        status = self.file.readline()
        assert b" 101 " in status, status
        while self.file.readline() not in (b"\r\n", b""):
            pass
        self.frames: queue.Queue[tuple[int, bytes]] = queue.Queue()
        self.sock.settimeout(None)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        try:
            while True:
                head = self.file.read(2)
                if len(head) < 2:
                    return
                n = head[1] & 0x7F
                if n == 126:
                    n = struct.unpack(">H", self.file.read(2))[0]
                elif n == 127:
                    n = struct.unpack(">Q", self.file.read(8))[0]
                self.frames.put((head[0] & 0x0F, self.file.read(n)))
        except (OSError, ValueError):
            return

    def send(self, opcode: int, payload: bytes) -> None:
        mask = os.urandom(4)
        n = len(payload)
        if n < 126:
            length = bytes([0x80 | n])
        elif n < 65536:
            length = bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            length = bytes([0x80 | 127]) + struct.pack(">Q", n)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(bytes([0x80 | opcode]) + length + mask + masked)

    def send_json(self, obj: Any) -> None:
        self.send(0x1, json.dumps(obj).encode())

    def close(self) -> None:
        try:
            self.send(0x8, b"")
        finally:
            self.sock.close()


class Frames:
    """What a client has received so far, drained from its queue while ROS spins."""

    def __init__(self, client: WsClient) -> None:
        self.client = client
        self.json: list[dict[str, Any]] = []
        self.binary: list[bytes] = []

    def drain(self) -> None:
        while True:
            try:
                opcode, payload = self.client.frames.get_nowait()
            except queue.Empty:
                return
            if opcode == 0x1:
                self.json.append(json.loads(payload))
            elif opcode == 0x2:
                self.binary.append(payload)

    def ops(self, op: str) -> list[dict[str, Any]]:
        self.drain()
        return [m for m in self.json if m.get("op") == op]

    def channels(self) -> dict[str, dict[str, Any]]:
        return {c["topic"]: c for m in self.ops("advertise") for c in m["channels"]}


@pytest.fixture
def bridge(ros: RosHarness) -> Iterator[FoxgloveBridgeNode]:
    node = FoxgloveBridgeNode(
        context=ros.context,
        parameter_overrides=[
            Parameter("port", value=0),
            Parameter("discover_period_s", value=0.1),
        ],
    )
    ros.add(node)
    yield node


def test_schema_is_the_full_ros2msg_definition() -> None:
    schema = ros2msg_schema("gnc_msgs/msg/AttitudeEstimate")
    text = schema.data.decode()
    assert schema.encoding == "ros2msg"
    assert "float64 time_since_fix" in text
    assert "MSG: std_msgs/Header" in text and "MSG: geometry_msgs/Quaternion" in text


def test_channels_are_advertised_and_messages_flow(
    ros: RosHarness, bridge: FoxgloveBridgeNode
) -> None:
    est_pub = ros.probe.create_publisher(AttitudeEstimate, "/attitude/estimate", 10)
    diag_pub = ros.probe.create_publisher(DiagnosticArray, "/diagnostics", 10)
    client = WsClient(bridge.port)
    got = Frames(client)
    try:
        ros.spin_until(lambda: bool(got.ops("serverInfo")), 10.0, "serverInfo")
        assert got.ops("serverInfo")[0]["name"] == "gnc_replay"
        ros.spin_until(
            lambda: {"/attitude/estimate", "/diagnostics"} <= set(got.channels()),
            10.0,
            "channels advertised",
        )
        channels = got.channels()
        est = channels["/attitude/estimate"]
        assert est["encoding"] == "cdr" and est["schemaEncoding"] == "ros2msg"
        assert est["schemaName"] == "gnc_msgs/msg/AttitudeEstimate"
        assert "float64[] covariance" in est["schema"]
        client.send_json(
            {
                "op": "subscribe",
                "subscriptions": [
                    {"id": 7, "channelId": est["id"]},
                    {"id": 8, "channelId": channels["/diagnostics"]["id"]},
                ],
            }
        )
        ros.wait_for_subscribers(est_pub)
        ros.wait_for_subscribers(diag_pub)
        sent = AttitudeEstimate(seq=42, time_since_fix=12.5, n_states=6)
        sent.covariance = np.arange(36, dtype=float)
        diag = DiagnosticArray(status=[DiagnosticStatus(name="ekf", message="fine")])

        def delivered() -> bool:
            est_pub.publish(sent)
            diag_pub.publish(diag)
            ros.spin_for(0.05)
            got.drain()
            ids = {struct.unpack("<I", b[1:5])[0] for b in got.binary if b[0] == 0x01}
            return {7, 8} <= ids

        ros.spin_until(delivered, 10.0, "messages on both channels")
        payloads = {
            struct.unpack("<I", b[1:5])[0]: b[13:] for b in got.binary if b[0] == 0x01
        }  # opcode, subscription id (u32), log time (u64), CDR
        back = deserialize_message(payloads[7], AttitudeEstimate)
        assert back.seq == 42 and back.time_since_fix == 12.5
        assert list(back.covariance) == list(range(36))
        assert deserialize_message(payloads[8], DiagnosticArray).status[0].name == "ekf"
    finally:
        client.close()


def test_playback_controls_drive_the_player(ros: RosHarness, bridge: FoxgloveBridgeNode) -> None:
    player = StandInPlayer(start_ns=T0, context=ros.context)
    ros.add(player)
    ros.spin_until(lambda: bridge._range is not None, 10.0, "player state seen")
    ros.spin_until(
        lambda: all(c.service_is_ready() for c in bridge._player_clients.values()),
        10.0,
        "player services",
    )
    client = WsClient(bridge.port)
    got = Frames(client)
    try:
        ros.spin_until(lambda: bool(got.ops("serverInfo")), 10.0, "serverInfo")
        info = got.ops("serverInfo")[0]
        assert "playbackControl" in info["capabilities"]
        assert info["dataStartTime"] == {"sec": T0 // NS, "nsec": 0}
        seek_to = T0 + 600 * NS
        request_id = b"req-1"
        # PlaybackControlRequest: opcode 3, command (0 play, 1 pause), speed f32,
        # seek flag u8, seek time u64 ns, request id (u32 length + bytes)
        client.send(
            0x2,
            bytes([3, 1])
            + struct.pack("<f", 4.0)
            + bytes([1])
            + struct.pack("<Q", seek_to)
            + struct.pack("<I", len(request_id))
            + request_id,
        )
        ros.spin_until(lambda: len(player.calls) >= 3, 10.0, "service calls")
        assert sorted(player.calls, key=str) == sorted(
            [("seek", seek_to), ("rate", 4.0), ("pause", None)], key=str
        )
        client.send(
            0x2,
            bytes([3, 0]) + struct.pack("<f", 4.0) + bytes([0]) + struct.pack("<Q", 0)
            + struct.pack("<I", 0),
        )  # fmt: skip
        ros.spin_until(lambda: ("resume", None) in player.calls, 10.0, "resume")
        # the answer to the request carries its id (playback state, binary opcode 5)
        got.drain()
        states = [b for b in got.binary if b[0] == 0x05]
        assert any(request_id in b for b in states)
    finally:
        client.close()


def test_layout_names_only_bridged_topics() -> None:
    import re

    from gnc_replay.params import config_directory, node_defaults

    layout = json.loads((config_directory() / "foxglove_layout.json").read_text())
    text = json.dumps(layout["configById"])
    topics = set(re.findall(r'"(/[a-z_/]+)[.\"]', text))
    bridged = set(node_defaults("foxglove_bridge", "dashboard.yaml")["topics"])
    assert topics and topics <= bridged, topics - bridged
