"""The pipeline's growable sample buffers."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gnc_replay.core import reacq as rq


@settings(max_examples=60, deadline=None)
@given(
    steps=st.lists(
        st.tuples(st.sampled_from(["one", "many", "drop"]), st.integers(0, 70)),
        min_size=1,
        max_size=40,
    )
)
def test_series_holds_what_a_list_model_holds(steps: list[tuple[str, int]]) -> None:
    """The pipeline's sample buffer against lists: appends, bulk appends past a grow, front
    drops; arrays handed out earlier never change under their holder."""
    series = rq.buffers.Series((3, np.float64), (0, np.bool_))
    model: list[tuple[int, tuple[float, float, float], bool]] = []
    handed: list[tuple[np.ndarray, np.ndarray, list[int]]] = []
    stamp = 0
    for op, n in steps:
        if op == "one":
            stamp += 1
            row = (float(stamp), -float(stamp), 0.5), stamp % 2 == 0
            series.append(stamp, row[0], row[1])
            model.append((stamp, *row))
        elif op == "many":
            t = stamp + 1 + np.arange(n, dtype=np.int64)
            stamp += n
            d = np.stack([t * 1.0, -t * 1.0, np.full(n, 0.5)], axis=1)
            series.extend(t, d, t % 2 == 0)
            model += [
                (int(s), tuple(r), int(s) % 2 == 0) for s, r in zip(t, d.tolist(), strict=True)
            ]
        else:
            cut = stamp - n
            series.drop_before(cut)
            model = [m for m in model if m[0] >= cut]
        assert len(series) == len(model)
        assert series.t.tolist() == [m[0] for m in model]
        assert_allclose(
            series.col(0).reshape(-1, 3), np.array([m[1] for m in model]).reshape(-1, 3)
        )
        assert series.col(1).tolist() == [m[2] for m in model]
        assert series.first_ns == (model[0][0] if model else None)
        assert series.last_ns == (model[-1][0] if model else None)
        assert series.last(1) == (model[-1][2] if model else None)
        handed.append((series.t, series.col(0), [m[0] for m in model]))
    for t, col, stamps in handed:
        assert t.tolist() == stamps
        assert col[:, 0].tolist() == [float(s) for s in stamps]


def test_a_replaced_series_ends_at_its_last_stamp() -> None:
    """A restored checkpoint's samples: the last stamp is theirs, none when empty."""
    series = rq.buffers.Series((3, np.float64))
    series.append(99, np.zeros(3))
    series.replace(np.array([5, 7], dtype=np.int64), np.ones((2, 3)))
    assert (series.last_ns, series.first_ns, len(series)) == (7, 5, 2)
    series.replace(np.zeros(0, dtype=np.int64), np.zeros((0, 3)))
    assert series.last_ns is None and series.last(0) is None


def test_a_long_packet_is_held_when_rising_and_sorted_out_when_not() -> None:
    """Packets longer than the few compared in Python: the same verdicts (all held when
    the stamps rise; a repeated stamp left out)."""
    pipe = rq.ReacqPipeline(rq.ReacqConfig())
    t = 10**18 + np.arange(100, dtype=np.int64) * 10**8
    pipe.add_iru(t, np.full((100, 3), 1e-6))
    assert pipe.late[1] == 0
    back = t + 100 * 10**8
    back[50] = back[49]
    pipe.add_iru(back, np.full((100, 3), 1e-6))
    _, arrays = pipe.export_state(None)
    assert arrays["iru_t"].tolist() == sorted(set(t.tolist()) | set(back.tolist()))
    assert arrays["iru_t"].shape == (199,)
