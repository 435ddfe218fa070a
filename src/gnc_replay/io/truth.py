"""Simulated truth read back from a bag (``/truth/*`` topics), for grading products.

``/truth/attitude`` comes at every IRU sample (8 Hz: ~150 k messages in a 5-hour bag), so
its CDR is decoded in bulk with numpy (little-endian ``geometry_msgs/QuaternionStamped``:
stamp, frame id, four float64 at the next 8-byte boundary) from the raw bytes of the
project's bag reader; anything else (big-endian CDR, ``/truth/dv``) goes through the
type store.
"""

from __future__ import annotations

from array import array
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gnc_replay.errors import BagError
from gnc_replay.io.bag import Bag
from gnc_replay.io.bags import typestore

TRUTH_ATTITUDE = "/truth/attitude"
TRUTH_DV = "/truth/dv"
_QUATERNION_STAMPED = "geometry_msgs/msg/QuaternionStamped"
_VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
_CDR_LE = 1  # second byte of the encapsulation header


@dataclass(frozen=True)
class Truth:
    """Truth of one bag.

    Attributes:
        stamp_ns: (N,) truth attitude stamps, UTC POSIX ns.
        attitude: (N, 4) true attitude J2000 → body.
        dv_icrf: event id → true ΔV (3,), m/s ICRF.
    """

    stamp_ns: np.ndarray
    attitude: np.ndarray
    dv_icrf: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def has_attitude(self) -> bool:
        """True when the bag carried attitude truth."""
        return bool(self.stamp_ns.shape[0] >= 2)


def _field(rows: np.ndarray, start: int, dtype: str) -> np.ndarray:
    size = np.dtype(dtype).itemsize
    return np.ascontiguousarray(rows[:, start : start + size]).view(dtype)[:, 0]


def quaternion_stamped_bulk(
    datas: Iterable[bytes],
) -> tuple[np.ndarray, np.ndarray, dict[int, bytes]]:
    """Stamps and quaternions of many little-endian CDR ``QuaternionStamped`` buffers.

    The buffers are copied, grouped by length, into one byte array per length as they
    come, so a long stream is held as a few arrays, not as an object per message.

    Args:
        datas: serialized messages.

    Returns:
        ``(stamp_ns (N,), q (N, 4) x y z w, others)``: rows of buffers that are not
        little-endian CDR of that layout are left as NaN / 0 and handed back in
        ``others`` (position in ``datas`` → the buffer, in position order) for the caller
        to decode another way.
    """
    groups: dict[int, tuple[bytearray, array[int]]] = {}
    n = 0
    for i, d in enumerate(datas):
        group = groups.get(len(d))
        if group is None:
            group = groups[len(d)] = (bytearray(), array("q"))
        group[0].extend(d)
        group[1].append(i)
        n = i + 1
    stamps = np.zeros(n, dtype=np.int64)
    quats = np.full((n, 4), np.nan)
    others: dict[int, bytes] = {}
    for length, (buf, positions) in groups.items():
        index = np.frombuffer(positions, dtype=np.int64)
        if length < 16:
            for k, i in enumerate(positions):
                others[i] = bytes(buf[k * length : (k + 1) * length])
            continue
        rows = np.frombuffer(buf, dtype=np.uint8).reshape(-1, length)
        name_len = _field(rows, 12, "<u4").astype(np.int64)
        offset = 4 + (12 + name_len + 7) // 8 * 8
        good = (rows[:, 1] == _CDR_LE) & (rows[:, 0] == 0) & (offset + 32 <= length)
        for k in np.flatnonzero(~good).tolist():
            others[positions[k]] = rows[k].tobytes()
        for off in np.unique(offset[good]):
            sel = good & (offset == off)
            sub = rows[sel]
            k = index[sel]
            stamps[k] = _field(sub, 4, "<i4").astype(np.int64) * 1_000_000_000 + _field(
                sub, 8, "<u4"
            ).astype(np.int64)
            quats[k] = np.ascontiguousarray(sub[:, off : off + 32]).view("<f8")
    return stamps, quats, dict(sorted(others.items()))


def read_truth(bag: Path) -> Truth:
    """Read ``/truth/attitude`` and ``/truth/dv`` (frame_id = event id) from a bag.

    Damaged storage is read as far as the project's reader salvages it.

    Raises:
        BagError: when the bag cannot be opened.
    """
    opened = Bag.open(Path(bag))
    store = typestore()
    dv: dict[str, np.ndarray] = {}

    def attitudes() -> Iterator[bytes]:
        for m in opened.messages(topics=(TRUTH_ATTITUDE, TRUTH_DV)):
            if m.topic == TRUTH_ATTITUDE:
                yield m.data
                continue
            try:
                rec: Any = store.deserialize_cdr(m.data, _VECTOR3_STAMPED)
            except Exception:  # a damaged record: the truth of one event is not known
                continue
            v = rec.vector
            dv[rec.header.frame_id] = np.array((v.x, v.y, v.z))

    stamps, quats, others = quaternion_stamped_bulk(attitudes())
    keep = np.ones(stamps.shape[0], dtype=bool)
    for i, data in others.items():
        try:
            msg: Any = store.deserialize_cdr(data, _QUATERNION_STAMPED)
        except Exception:
            keep[i] = False
            continue
        stamps[i] = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        q = msg.quaternion
        quats[i] = (q.x, q.y, q.z, q.w)
    stamps, quats = stamps[keep], quats[keep]
    order = np.argsort(stamps, kind="stable")
    return Truth(stamp_ns=stamps[order], attitude=quats[order], dv_icrf=dv)


__all__ = [
    "TRUTH_ATTITUDE",
    "TRUTH_DV",
    "BagError",
    "Truth",
    "quaternion_stamped_bulk",
    "read_truth",
]
