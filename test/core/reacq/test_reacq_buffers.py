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
        handed.append((series.t, series.col(0), [m[0] for m in model]))
    for t, col, stamps in handed:
        assert t.tolist() == stamps
        assert col[:, 0].tolist() == [float(s) for s in stamps]
