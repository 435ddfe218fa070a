"""Products: deterministic JSON, manifests with hashes, truth read back from bags."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gnc_replay.errors import OutputError
from gnc_replay.io import products
from gnc_replay.io.bags import open_writer
from gnc_replay.io.truth import read_truth


def test_json_is_deterministic_and_finite(tmp_path: Path) -> None:
    obj = {"b": np.float64(1.0) / 3, "a": [np.int64(2), float("nan")], "c": np.eye(2)}
    a = products.write_json(tmp_path / "a.json", obj).read_bytes()
    b = products.write_json(tmp_path / "b.json", dict(reversed(list(obj.items())))).read_bytes()
    assert a == b
    assert json.loads(a) == {"a": [2, None], "b": 0.333333333333, "c": [[1, 0], [0, 1]]}


def test_unwritable_directory_is_reported(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="not writable"):
        products.check_writable(blocker / "out")


def test_manifest_hashes_inputs(tmp_path: Path) -> None:
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "x").write_text("1")
    m = products.Manifest()
    m.add_input(tmp_path / "in")
    before = m.inputs[str(tmp_path / "in")]
    (tmp_path / "in" / "x").write_text("2")
    assert products.sha256_of(tmp_path / "in") != before
    data = json.loads(m.write(tmp_path / "manifest.json").read_text())
    assert data["versions"]["numpy"] == np.__version__


def test_truth_roundtrip(tmp_path: Path) -> None:
    bag = tmp_path / "truth"
    with open_writer(bag, "mcap") as w:
        w.add_topic("/truth/attitude", "geometry_msgs/msg/QuaternionStamped")
        w.add_topic("/truth/dv", "geometry_msgs/msg/Vector3Stamped")
        t = w.store.types
        for k in range(3):
            stamp = t["builtin_interfaces/msg/Time"](sec=100 + k, nanosec=5)
            hdr = t["std_msgs/msg/Header"](stamp=stamp, frame_id="body")
            q = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.1 * k, w=1.0)
            w.write(
                "/truth/attitude",
                (100 + k) * 10**9 + 5,
                t["geometry_msgs/msg/QuaternionStamped"](header=hdr, quaternion=q),
            )
        hdr = t["std_msgs/msg/Header"](stamp=stamp, frame_id="OTM-1")
        v = t["geometry_msgs/msg/Vector3"](x=1.0, y=2.0, z=3.0)
        w.write(
            "/truth/dv", 103 * 10**9, t["geometry_msgs/msg/Vector3Stamped"](header=hdr, vector=v)
        )
    truth = read_truth(bag)
    assert truth.stamp_ns.tolist() == [100 * 10**9 + 5, 101 * 10**9 + 5, 102 * 10**9 + 5]
    assert truth.attitude[2].tolist() == [0.0, 0.0, 0.2, 1.0]
    assert truth.dv_icrf["OTM-1"].tolist() == [1.0, 2.0, 3.0]
