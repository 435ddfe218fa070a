"""What the IRU tells about a history: gyro rotation, the bias it removed."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose
from reacq_cases import DT, T0_NS

from gnc_replay.core import frames
from gnc_replay.core import reacq as rq


def test_gyro_rotation_handles_partial_intervals() -> None:
    """Constant rate: the rotation between arbitrary instants is rate × elapsed, exactly."""
    w = np.array([1e-3, -2e-3, 4.5e-3])
    t = T0_NS + np.arange(0, 81, dtype=np.int64) * 125_000_000
    d = rq.gyro_rotation(
        t, np.tile(w * DT, (t.size, 1)), int(t[3] + 40_000_000), np.array([t[50] + 10_000_000])
    )
    elapsed = (t[50] + 10_000_000 - t[3] - 40_000_000) / 1e9
    assert_allclose(d[0], frames.from_rotvec(-w * elapsed), atol=1e-15)


def test_propagation_bias_skips_holes_in_the_iru_stream() -> None:
    """The history removed b from the IRU delta angles; b comes back whole, also when a
    stretch of IRU samples is missing (a node that was down): those intervals are left
    out instead of being read as bias."""
    dt_ns = 125_000_000
    n = 8 * 3600
    it = 10**18 + dt_ns * np.arange(1, n + 1)
    rate = np.array([1e-3, -2e-3, 3.9e-3])
    bias = np.array([2e-7, -1e-7, 5e-8])
    dphi = np.tile(rate * 0.125, (n, 1))
    q_hist_all = frames.integrate(frames.identity(), dphi - bias * 0.125)
    every = 16  # a history sample every 2 s
    t_hist = np.concatenate(([it[0] - dt_ns], it))[::every]
    q_hist = q_hist_all[::every]
    assert_allclose(rq.propagation_bias(t_hist, q_hist, it, dphi), bias, rtol=0, atol=1e-12)
    hole = slice(n // 3, n // 3 + 8 * 60)  # one minute of IRU samples lost
    keep = np.ones(n, dtype=bool)
    keep[hole] = False
    got = rq.propagation_bias(t_hist, q_hist, it[keep], dphi[keep])
    assert_allclose(got, bias, rtol=0, atol=1e-12)
