"""The player on every bag recorded by the real rosbag2, and on compressed copies of one.

One module-scoped harness; one ``--max`` play per bag, into a raw (bytes) subscriber per
topic on a node of its own. Per topic the payloads received must be those the independent
raw reader (:mod:`rawbag`) finds, in time order; the exit code must be the documented one:
0 when everything with messages played, 3 when a topic with messages was refused (a type
not installed here, a serialization other than CDR) or the bag is damaged, 1 when nothing
played. Every topic is remapped (``/played/t<k>``) so the nodes' own ``/rosout`` and
``/parameter_events`` do not mix with the bag's.
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from gnc_replay.io.bag import Bag
from gnc_replay.nodes.player import PlayerNode, exit_code
from gnc_replay.nodes.player.topics import import_type
from gnc_replay.testing import RosHarness

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "io"))
import rawbag  # the raw reader beside the reader's own tests

pytestmark = pytest.mark.skipif(
    not rawbag.REAL.is_dir(), reason=f"no real rosbag2 bags at {rawbag.REAL} (a fresh clone)"
)

#: Bags damaged on purpose, with their exit code: serialization ``wrong_format`` on every
#: topic (nothing played), a split bag with no metadata.yaml (played, reported).
BROKEN = {"wrong_rmw_test": 1, "multiple_files": 3}

KEEP_ALL = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

TALKER = rawbag.REAL / "rosbag2_py/test/resources/sqlite3/talker"

#: Compressed copies of the real talker bag, written with rosbags' writer in the test.
COMPRESSED = [(storage, mode) for storage in ("sqlite3", "mcap") for mode in ("file", "message")]


@dataclass
class Played:
    """One play: the exit code, the payloads per bag topic, the player's problems."""

    code: int
    got: dict[str, list[bytes]]
    problems: list[str]
    outputs: set[str]


def _importable(msgtype: str) -> bool:
    try:
        import_type(msgtype)
    except (ImportError, AttributeError, ValueError):
        return False
    return True


def _play(ros: RosHarness, bag: Path) -> Played:
    """Play ``bag`` under ``--max`` into raw subscribers; wait for every message."""
    info = Bag.open(bag).info
    topics = [t for t in info.topics if _importable(t.msgtype)]
    remap = [f"{t.name}:=/played/t{k}" for k, t in enumerate(topics)]
    sub = Node("raw_listener", context=ros.context)
    ros.executor.add_node(sub)
    got: dict[str, list[bytes]] = {t.name: [] for t in topics}
    for k, t in enumerate(topics):
        sub.create_subscription(
            import_type(t.msgtype),
            f"/played/t{k}",
            lambda data, name=t.name: got[name].append(bytes(data)),
            KEEP_ALL,
            raw=True,
        )
    params = {"max": True, "ackers": 0, "progress": False, "wait_for_subscribers": 1}
    if remap:
        params["remap"] = remap
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    player = PlayerNode(bags=[str(bag)], context=ros.context, parameter_overrides=overrides)
    ros.executor.add_node(player)
    try:
        ros.spin_until(player.done.is_set, timeout=30.0, what=f"{bag} played")
        sent = player.messages_sent
        ros.spin_until(lambda: sum(map(len, got.values())) >= sent, timeout=10.0, what="delivery")
        return Played(
            exit_code(player),
            {n: v for n, v in got.items() if n in player.outputs},
            [str(p) for p in player.problems],
            set(player.outputs),
        )
    finally:
        for node in (player, sub):
            ros.executor.remove_node(node)
            node.destroy_node()


def _expected(bag: Path) -> tuple[dict[str, list[bytes]], int]:
    """Per playable topic the raw reader's payloads in time order; the exit code."""
    info = Bag.open(bag).info
    raw = sorted(rawbag.read_bag(bag), key=lambda m: m.timestamp)  # stable: file order
    playable = {
        t.name for t in info.topics if t.serialization_format == "cdr" and _importable(t.msgtype)
    }
    refused = any(t.count and t.name not in playable for t in info.topics)
    expected = {n: [m.data for m in raw if m.topic == n] for n in playable}
    broken = next((c for name, c in BROKEN.items() if name in bag.parts), None)
    if broken is not None:
        return expected, broken
    if not any(expected.values()):
        return expected, 1
    return expected, 3 if refused else 0


def _compressed_copy(root: Path, storage: str, mode: str) -> Path:
    """The real talker bag rewritten by rosbags with zstd in ``mode``."""
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
    from rosbags.typesys import Stores, get_typestore

    src = TALKER
    store = get_typestore(Stores.ROS2_JAZZY)
    out = root / f"talker_{storage}_{mode}"
    writer = Writer(out, version=9, storage_plugin=StoragePlugin[storage.upper()])
    writer.set_compression(CompressionMode[mode.upper()], CompressionFormat.ZSTD)
    with writer:
        conns = {
            t.name: writer.add_connection(t.name, t.msgtype, typestore=store)
            for t in Bag.open(src).info.topics
        }
        for m in rawbag.read_bag(src):
            writer.write(conns[m.topic], m.timestamp, m.data)
    return out


@pytest.fixture(scope="module")
def ros_module() -> Iterator[RosHarness]:
    with RosHarness.open() as harness:
        yield harness


@pytest.fixture(scope="module")
def compressed(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Path]:
    root = tmp_path_factory.mktemp("compressed")
    try:
        return {(s, m): _compressed_copy(root, s, m) for s, m in COMPRESSED}
    except Exception:
        shutil.rmtree(root, ignore_errors=True)
        raise


BAGS = rawbag.real_bags()
IDS = [str(b.relative_to(rawbag.REAL)) for b in BAGS] or ["none"]


def _check(played: Played, bag: Path) -> None:
    """``bag`` is the uncompressed original: the raw reader reads only that."""
    expected, code = _expected(bag)
    assert {n: v for n, v in played.got.items() if v} == {n: v for n, v in expected.items() if v}
    assert played.code == code, (bag, played.problems)
    if code == 3 and bag.name not in BROKEN:
        assert any("topic skipped" in p for p in played.problems), played.problems
    assert not any("not cdr" in p and "topic skipped" not in p for p in played.problems)


@pytest.mark.parametrize("bag", BAGS or [None], ids=IDS)
def test_real_bag_plays_every_message_byte_exact(bag: Path, ros_module: RosHarness) -> None:
    _check(_play(ros_module, bag), bag)


@pytest.mark.parametrize(("storage", "mode"), COMPRESSED, ids=[f"{s}-{m}" for s, m in COMPRESSED])
def test_compressed_copy_plays_byte_exact(
    storage: str, mode: str, compressed: dict[tuple[str, str], Path], ros_module: RosHarness
) -> None:
    played = _play(ros_module, compressed[(storage, mode)])
    _check(played, TALKER)
    assert played.code == 0 and sum(map(len, played.got.values())) == 20


def test_refusals_are_one_line_per_topic(ros_module: RosHarness) -> None:
    """A topic the player cannot publish is named once (the reader's note on it is not
    repeated), and an empty one is not damage."""
    bag = rawbag.REAL / "rosbag2_cpp/test/rosbag2_cpp/bags/topics_and_services.mcap"
    played = _play(ros_module, bag)
    for name in ("/events/write_split", "/add_two_ints/_service_event"):
        lines = [p for p in played.problems if f": {name}:" in p]
        assert len(lines) <= 1, lines
    assert not any("unknown and no definition embedded" in p for p in played.problems)
