"""Truth read back in bulk: the numpy CDR decoder agrees with the type store."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

from gnc_replay.io.bags import typestore
from gnc_replay.io.truth import quaternion_stamped_bulk

QS = "geometry_msgs/msg/QuaternionStamped"


def _serialize(sec: int, nsec: int, frame: str, q: tuple[float, ...], big: bool = False) -> bytes:
    store = typestore()
    t = store.types
    msg = t[QS](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame
        ),
        quaternion=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )
    data = bytes(store.serialize_cdr(msg, QS))
    if big:  # re-encode big-endian: the bulk decoder must hand it back
        data = b"\x00\x00" + data[2:4] + _swap(data[4:], len(frame))
    return data


def _swap(body: bytes, name_len: int) -> bytes:
    out = bytearray(body)
    for start, size in ((0, 4), (4, 4), (8, 4)):
        out[start : start + size] = out[start : start + size][::-1]
    off = (12 + name_len + 7) // 8 * 8
    for k in range(4):
        a = off + 8 * k
        out[a : a + 8] = out[a : a + 8][::-1]
    return bytes(out)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 2**31 - 1),
            st.integers(0, 999_999_999),
            st.text(alphabet="abcxyz_/", max_size=13),
            st.tuples(*[st.floats(-1.0, 1.0)] * 4),
        ),
        min_size=1,
        max_size=12,
    )
)
def test_bulk_decode_matches_the_type_store(
    rows: list[tuple[int, int, str, tuple[float, ...]]],
) -> None:
    datas = [_serialize(*r) for r in rows]
    stamps, quats, others = quaternion_stamped_bulk(datas)
    assert others == {}
    assert_array_equal(stamps, [s * 1_000_000_000 + n for s, n, _, _ in rows])
    assert_array_equal(quats, np.array([q for *_, q in rows]))


def test_foreign_buffers_are_handed_back() -> None:
    good = _serialize(5, 7, "truth", (0.0, 0.0, 0.6, 0.8))
    big = _serialize(5, 7, "truth", (0.0, 0.0, 0.6, 0.8), big=True)
    stamps, quats, others = quaternion_stamped_bulk([good, b"\x00\x01\x00\x00short", big])
    assert others == {1: b"\x00\x01\x00\x00short", 2: big}
    assert stamps[0] == 5_000_000_007
    assert_array_equal(quats[0], [0.0, 0.0, 0.6, 0.8])
    assert np.isnan(quats[1:]).all()
