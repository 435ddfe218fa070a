"""Launch-free, in-process ROS harness for tests and benchmarks.

A :class:`RosHarness` owns a fresh rclpy ``Context`` initialized on loopback in a domain id
nobody else holds, one executor and a probe node. Everything waits on the executor with a
deadline: nothing here sleeps blindly.

Example::

    with RosHarness.open() as ros:
        node = ros.add(MyNode(context=ros.context))
        pub = ros.probe.create_publisher(Foo, "/foo", 10)
        got = ros.collect("/bar", Bar, n=3, publish=lambda: pub.publish(Foo()))
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import queue
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from gnc_replay import rosenv
from gnc_replay.rosenv import release_domain_id, reserve_domain_id

T = TypeVar("T")

#: Reliable, keep-all QoS for probes: a probe must not be the one losing messages.
PROBE_QOS = QoSProfile(
    depth=1000,
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


class DeadlineExceeded(AssertionError):
    """A condition did not hold before its deadline."""


@dataclass
class RosHarness:
    """A private ROS world: context, executor, probe node and the nodes under test."""

    context: Context
    executor: Executor
    probe: Node
    domain_id: int
    nodes: list[Node] = field(default_factory=list)

    @classmethod
    @contextlib.contextmanager
    def open(
        cls, executor_factory: Callable[[Context], Executor] | None = None
    ) -> Iterator[RosHarness]:
        """Start a harness on loopback in a free domain; tear it down in order on exit."""
        rosenv.loopback()
        domain_id = reserve_domain_id()
        previous = os.environ.get("ROS_DOMAIN_ID")
        os.environ["ROS_DOMAIN_ID"] = str(domain_id)
        context = Context()
        rclpy.init(context=context, domain_id=domain_id)
        executor = (
            executor_factory(context)
            if executor_factory
            else SingleThreadedExecutor(context=context)
        )
        probe = Node("probe", context=context)
        executor.add_node(probe)
        harness = cls(context=context, executor=executor, probe=probe, domain_id=domain_id)
        try:
            yield harness
        finally:
            harness.close()
            # A released id must not stay in the environment (later CLI runs use it).
            if previous is None:
                os.environ.pop("ROS_DOMAIN_ID", None)
            else:
                os.environ["ROS_DOMAIN_ID"] = previous

    def add(self, node: Node) -> Node:
        """Put a node under test on the harness executor (destroyed at teardown)."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def close(self) -> None:
        """Destroy nodes, then the executor, then the context."""
        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            node.destroy_node()
        self.nodes.clear()
        self.executor.remove_node(self.probe)
        self.probe.destroy_node()
        self.executor.shutdown()
        if self.context.ok():
            rclpy.shutdown(context=self.context)
        release_domain_id(self.domain_id)

    def spin_until(
        self, condition: Callable[[], bool], timeout: float = 10.0, what: str = "condition"
    ) -> None:
        """Spin the executor until ``condition()`` holds.

        Raises:
            DeadlineExceeded: when it does not hold within ``timeout`` seconds.
        """
        deadline = time.monotonic() + timeout
        while not condition():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise DeadlineExceeded(f"{what} not met within {timeout:.1f} s")
            self.executor.spin_once(timeout_sec=min(0.05, remaining))

    def spin_for(self, duration: float) -> None:
        """Spin (handling callbacks) for ``duration`` seconds of wall time."""
        deadline = time.monotonic() + duration
        while (remaining := deadline - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(0.05, remaining))

    def subscribe(self, topic: str, msg_type: type[T], qos: QoSProfile = PROBE_QOS) -> list[T]:
        """Subscribe the probe to ``topic``; return the list that fills as messages arrive."""
        received: list[T] = []
        self.probe.create_subscription(msg_type, topic, received.append, qos)
        return received

    def wait_for_subscribers(self, publisher: Any, count: int = 1, timeout: float = 10.0) -> None:
        """Spin until ``publisher`` has matched ``count`` subscriptions."""
        self.spin_until(
            lambda: publisher.get_subscription_count() >= count,
            timeout,
            f"{count} subscriber(s) on {publisher.topic_name}",
        )

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = 10.0) -> None:
        """Spin until ``topic`` has ``count`` publishers in the graph."""
        self.spin_until(
            lambda: self.probe.count_publishers(topic) >= count,
            timeout,
            f"{count} publisher(s) on {topic}",
        )

    def collect(
        self,
        topic: str,
        msg_type: type[T],
        n: int,
        publish: Callable[[], None] | None = None,
        timeout: float = 10.0,
        qos: QoSProfile = PROBE_QOS,
    ) -> list[T]:
        """Subscribe, wait until a publisher is matched, run ``publish`` and collect ``n``."""
        received = self.subscribe(topic, msg_type, qos)
        if publish is not None:
            self.wait_for_publishers(topic, 1, timeout)
            publish()
        self.spin_until(lambda: len(received) >= n, timeout, f"{n} message(s) on {topic}")
        return received

    def call(self, client: Any, request: Any, timeout: float = 10.0) -> Any:
        """Call a service from the probe and spin until the response arrives."""
        if not client.wait_for_service(timeout_sec=0.0):
            self.spin_until(client.service_is_ready, timeout, f"service {client.srv_name}")
        future = client.call_async(request)
        self.spin_until(future.done, timeout, f"response of {client.srv_name}")
        return future.result()


def poll_until(
    what: str,
    cond: Callable[[], Any],
    timeout: float,
    proc: subprocess.Popen[Any] | None = None,
    detail: Callable[[], str] = str,
    interval: float = 0.05,
) -> Any:
    """``cond()``'s first truthy value, polled until a deadline: for what another process
    writes (a file, a log line, a page), which has no event to spin on.

    Raises:
        AssertionError: at the deadline, or when ``proc`` ended first (``detail()`` is
            appended to the message).
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = cond()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the run ended ({proc.returncode}) before: {what}{detail()}")
        time.sleep(interval)
    raise AssertionError(f"timed out waiting for: {what}{detail()}")


def message_types() -> list[type]:
    """Every gnc_msgs message class."""
    import gnc_msgs.msg

    from gnc_replay.io.bags import gnc_message_definitions

    return [getattr(gnc_msgs.msg, name.rsplit("/", 1)[1]) for name in gnc_message_definitions()]


def sample_message(msg_type: type[T], seed: int = 0) -> T:
    """A message of ``msg_type`` with every field set to a non-default value.

    Sequences get 1-3 elements; nested messages are filled recursively. Deterministic in
    ``seed``, so two calls give equal messages.
    """
    import random

    rng = random.Random(seed)
    msg = msg_type()
    for name, typ in msg.get_fields_and_field_types().items():  # type: ignore[attr-defined]
        setattr(msg, name, _sample_value(typ, rng, seed))
    return msg


def _scalar(typ: str, rng: Any) -> Any:
    if typ == "boolean":
        return True
    if typ in ("double", "float"):
        return rng.uniform(-10, 10) if typ == "double" else float(rng.randint(-100, 100)) / 4
    if typ == "string":
        return f"s{rng.randint(0, 99)}"
    if typ.startswith("uint") or typ in ("octet", "char"):
        bits = {"uint8": 8, "octet": 8, "char": 8, "uint16": 16, "uint32": 32}.get(typ, 62)
        return rng.randint(1, 2 ** min(bits, 62) - 1)
    if typ.startswith("int"):
        return rng.randint(-(2**30), 2**30)
    return None


def _sample_value(typ: str, rng: Any, seed: int) -> Any:
    import importlib

    import numpy as np

    if typ.startswith("sequence<"):
        inner = typ[len("sequence<") : -1].split(",", maxsplit=1)[0]
        items = [_sample_value(inner, rng, seed) for _ in range(rng.randint(1, 3))]
        if inner == "double":
            return np.array(items, dtype=np.float64)
        return items
    if typ.endswith("]"):
        inner, size = typ[:-1].split("[")
        items = [_sample_value(inner, rng, seed) for _ in range(int(size))]
        return np.array(items) if _scalar(inner, rng) is not None else items
    scalar = _scalar(typ, rng)
    if scalar is not None:
        return scalar
    pkg, name = typ.split("/")
    cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
    return sample_message(cls, rng.randint(0, 2**31))


class StandInPlayer(Node):
    """A node named ``player`` with the player's control services and latched state.

    It records every call in :attr:`calls` (``("pause", None)``, ``("rate", 2.0)``,
    ``("seek", stamp_ns)``, ...) and tracks :attr:`paused`, so tests of what drives the
    player (dashboard, Foxglove bridge) need no bag.

    Args:
        start_ns: bag start, UTC POSIX ns; the selection spans ``span_s`` seconds from it.
        rate: playback rate reported in the state.
        messages_total: message count reported in the state.
        **kwargs: passed to :class:`rclpy.node.Node` (``context``...).
    """

    def __init__(
        self,
        start_ns: int,
        span_s: float = 3600.0,
        rate: float = 1.0,
        messages_total: int = 0,
        **kwargs: Any,
    ) -> None:
        from gnc_msgs.msg import PlaybackState
        from rosbag2_interfaces.srv import Pause, Resume, Seek, SetRate

        from gnc_replay.nodes import msgs as conv

        super().__init__("player", **kwargs)
        self._conv = conv
        self._state_type = PlaybackState
        self.calls: list[tuple[str, Any]] = []
        self.paused = False
        self.start_ns = int(start_ns)
        self.end_ns = self.start_ns + round(span_s * 1e9)
        self.rate = rate
        self.messages_total = messages_total
        latched = QoSProfile(
            depth=1,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self.state_pub = self.create_publisher(PlaybackState, "/player/state", latched)
        self.create_service(Pause, "~/pause", self._trigger("pause", paused=True))
        self.create_service(Resume, "~/resume", self._trigger("resume", paused=False))
        self.create_service(SetRate, "~/set_rate", self._rate)
        self.create_service(Seek, "~/seek", self._seek)
        self.publish_state(self.start_ns)

    def publish_state(self, position_ns: int) -> None:
        """Publish the latched state at bag time ``position_ns``."""
        state = self._state_type
        msg = state()
        msg.state = state.STATE_PAUSED if self.paused else state.STATE_PLAYING
        msg.rate = float(self.rate)
        msg.position = self._conv.ns_to_time(position_ns)
        msg.start = self._conv.ns_to_time(self.start_ns)
        msg.end = self._conv.ns_to_time(self.end_ns)
        msg.messages_total = int(self.messages_total)
        self.state_pub.publish(msg)

    def _trigger(self, name: str, paused: bool) -> Callable[[Any, Any], Any]:
        def handle(_req: Any, res: Any) -> Any:
            self.calls.append((name, None))
            self.paused = paused
            return res

        return handle

    def _rate(self, req: Any, res: Any) -> Any:
        self.calls.append(("rate", req.rate))
        res.success = True
        return res

    def _seek(self, req: Any, res: Any) -> Any:
        self.calls.append(("seek", self._conv.time_to_ns(req.time)))
        res.success = True
        return res


class SlowSubscriber(Node):
    """A downstream node that takes ``delay_s`` over every message, then acknowledges it.

    A stand-in for a slow consumer (the load tests): each callback blocks for ``delay_s``
    of wall time (the artificial delay under test), records the message's ``seq`` and
    acks through the ``--max`` protocol (:class:`gnc_replay.nodes.flow.Acknowledger`).

    Args:
        topics: topic -> message class to subscribe to.
        delay_s: wall time each callback takes, s.
        qos: QoS of every subscription.
        ack_every: ack every N messages per topic (0: no acks).
        on_message: called with the topic at the start of every callback (e.g. to look at
            the player's count then).
        name: node name.
        **kwargs: passed to :class:`rclpy.node.Node` (``context``...).
    """

    def __init__(
        self,
        topics: dict[str, type],
        delay_s: float,
        qos: QoSProfile,
        ack_every: int = 8,
        on_message: Callable[[str], None] | None = None,
        name: str = "slow",
        **kwargs: Any,
    ) -> None:
        from gnc_replay.nodes import flow

        super().__init__(name, **kwargs)
        self.delay_s = delay_s
        self.received: dict[str, list[int]] = {t: [] for t in topics}
        #: ``time.perf_counter()`` at the first callback's start and the last one's end, s.
        self.first_at: float | None = None
        self.last_at: float | None = None
        self._on_message = on_message
        self.ack = flow.acknowledger(self, list(topics), ack_every)
        for topic, msg_type in topics.items():
            self.create_subscription(
                msg_type, topic, flow.acking(self.ack, topic, self._callback(topic)), qos
            )

    def _callback(self, topic: str) -> Callable[[Any], None]:
        seen = self.received[topic]

        def on_msg(msg: Any) -> None:
            if self.first_at is None:
                self.first_at = time.perf_counter()
            if self._on_message is not None:
                self._on_message(topic)
            if self.delay_s > 0:
                time.sleep(self.delay_s)
            seen.append(int(getattr(msg, "seq", len(seen))))
            self.last_at = time.perf_counter()

        return on_msg


# --------------------------------------------------------------------------- WebSocket
# Just enough of RFC 6455 (client handshake, masked frames out, unmasked frames in) to
# check what the Foxglove app relies on from the bridge: stdlib only.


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
        #: the answer's header fields (names lower case)
        self.headers: dict[str, str] = {}
        while (line := self.file.readline()) not in (b"\r\n", b""):
            name, _, value = line.decode("latin-1").partition(":")
            self.headers[name.strip().lower()] = value.strip()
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


# --------------------------------------------------------------------------- CLI runs


class CliRun:
    """``gnc-replay run ARGS`` in a process (and session) of its own, its stderr collected
    by a thread; every wait polls with a deadline."""

    def __init__(self, args: list[str], *extra: str, cwd: str | None = None) -> None:
        cmd = [sys.executable, "-m", "gnc_replay.cli", "run", *args]
        self.proc = subprocess.Popen(
            [*cmd, *extra],
            cwd=cwd,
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
        return poll_until(
            what, cond, timeout, self.proc, lambda: f"; log tail: {self.log()[-1500:]}"
        )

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

    def kill(self) -> None:
        """Kill the run's whole process group if it is still running (test cleanup)."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def undescribed_parameters(node: Node, cls: type[Any]) -> dict[str, str]:
    """The parameters of the settings class ``cls`` on ``node`` whose descriptor lacks
    something, and what (empty when all are complete).

    Every parameter needs a description; a number also a range (a descriptor range, or
    the bound in ``additional_constraints`` when only one side is bounded).
    """
    from rclpy.parameter import Parameter

    from gnc_replay.core import spec

    missing: dict[str, str] = {}
    numbers = (Parameter.Type.DOUBLE.value, Parameter.Type.INTEGER.value)
    for name in spec.parameters(cls):
        if not node.has_parameter(name):
            missing[name] = "not declared"
            continue
        d = node.describe_parameter(name)
        if not d.description:
            missing[name] = "no description"
        elif d.type in numbers and not (
            d.floating_point_range or d.integer_range or d.additional_constraints
        ):
            missing[name] = "no range"
    return missing
