"""Attitude-error grading against truth."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from gnc_replay.core import evaluation, frames


def test_constant_offset_is_measured_per_axis() -> None:
    t = np.arange(0, 100, dtype=np.int64) * 125_000_000
    truth = frames.integrate(frames.identity(), np.tile([0, 0, 1e-3], (99, 1)))
    theta = np.array([1e-4, -2e-4, 3e-5])
    est = frames.multiply(frames.from_rotvec(-theta), truth)  # truth = q(θ) ⊗ est
    sigma = np.tile([2e-4, 1e-4, 1e-4], (100, 1))
    stats = evaluation.attitude_error_stats(t, est, t, truth, sigma)
    assert stats.n == 100
    assert_allclose(stats.rms_axis_rad, np.abs(theta), rtol=1e-6)
    assert_allclose(stats.rms_rad, np.linalg.norm(theta), rtol=1e-6)
    assert_allclose(stats.within_1sigma, [1.0, 0.0, 1.0])


def test_truth_is_interpolated_between_samples() -> None:
    t = np.array([0, 1_000_000_000], dtype=np.int64)
    q = np.stack([frames.identity(), frames.frame_rotation([0, 0, 1], 0.01)])
    mid, inside = evaluation.interpolate_attitude(t, q, np.array([500_000_000, 2_000_000_000]))
    assert inside.tolist() == [True, False]
    assert_allclose(mid[0], frames.frame_rotation([0, 0, 1], 0.005), atol=1e-15)
