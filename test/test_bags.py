"""Every gnc_msgs type round-trips through rosbag2 bags written with rosbags."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader

from gnc_replay.io.bags import open_writer, typestore
from gnc_replay.testing import message_types, sample_message

TYPES = message_types()


def ros_name(t: type) -> str:
    return f"gnc_msgs/msg/{t.__name__}"


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_roundtrip_every_type(tmp_path: Path, storage: str) -> None:
    path = tmp_path / f"all_{storage}"
    sent = {t: [sample_message(t, s) for s in range(3)] for t in TYPES}
    with open_writer(path, storage) as bag:
        for t in TYPES:
            bag.add_topic(f"/t/{t.__name__}", ros_name(t))
        stamp = 1_500_000_000_000_000_000
        for t in TYPES:
            for msg in sent[t]:
                stamp += 1000
                bag.write_raw(f"/t/{t.__name__}", stamp, serialize_message(msg))
    store = typestore()
    got: dict[str, list] = {}
    with Reader(path) as reader:
        for conn, _, raw in reader.messages():
            # rosbags decodes it (definitions embedded), and the bytes give back the message.
            store.deserialize_cdr(raw, conn.msgtype)
            t = next(t for t in TYPES if ros_name(t) == conn.msgtype)
            got.setdefault(conn.msgtype, []).append(deserialize_message(bytes(raw), t))
    for t in TYPES:
        assert got[ros_name(t)] == sent[t], t.__name__

    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == storage
    assert meta["message_count"] == 3 * len(TYPES)
    topics = {
        m["topic_metadata"]["name"]: m["topic_metadata"] for m in meta["topics_with_message_count"]
    }
    for t in TYPES:
        entry = topics[f"/t/{t.__name__}"]
        assert entry["type"] == ros_name(t)
        assert entry["serialization_format"] == "cdr"
        assert entry["type_description_hash"].startswith("RIHS01_")


def test_rosbags_serialization_matches_rclpy() -> None:
    """What rosbags writes, rclpy reads, and back: bags can be replayed as raw CDR.

    (Padding bytes may differ, so the check is on the decoded values, both ways.)
    """
    store = typestore()
    for t in TYPES:
        msg = sample_message(t, 7)
        decoded = store.deserialize_cdr(serialize_message(msg), ros_name(t))
        again = bytes(store.serialize_cdr(decoded, ros_name(t)))
        assert deserialize_message(again, t) == msg, t.__name__
