"""Simulated truth read back from a bag (``/truth/*`` topics), for grading products."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader

from gnc_replay.errors import BagError
from gnc_replay.io.bags import typestore

TRUTH_ATTITUDE = "/truth/attitude"
TRUTH_DV = "/truth/dv"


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


def read_truth(bag: Path) -> Truth:
    """Read ``/truth/attitude`` and ``/truth/dv`` (frame_id = event id) from a bag.

    Raises:
        BagError: when the bag cannot be opened.
    """
    try:
        reader = AnyReader([Path(bag)], default_typestore=typestore())
        reader.open()
    except Exception as exc:
        raise BagError(f"cannot open bag for truth: {exc}", str(bag)) from exc
    stamps: list[int] = []
    quats: list[tuple[float, float, float, float]] = []
    dv: dict[str, np.ndarray] = {}
    try:
        conns = [c for c in reader.connections if c.topic in (TRUTH_ATTITUDE, TRUTH_DV)]
        for conn, _, raw in reader.messages(connections=conns) if conns else ():
            msg: Any = reader.deserialize(raw, conn.msgtype)
            if conn.topic == TRUTH_ATTITUDE:
                stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
                q = msg.quaternion
                quats.append((q.x, q.y, q.z, q.w))
            else:
                v = msg.vector
                dv[msg.header.frame_id] = np.array((v.x, v.y, v.z))
    finally:
        reader.close()
    order = np.argsort(np.asarray(stamps, dtype=np.int64), kind="stable")
    return Truth(
        stamp_ns=np.asarray(stamps, dtype=np.int64)[order],
        attitude=np.asarray(quats, dtype=np.float64).reshape(-1, 4)[order],
        dv_icrf=dv,
    )
