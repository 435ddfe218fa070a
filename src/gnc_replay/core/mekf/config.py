"""Settings of the multiplicative EKF and Burk's calibration matrix (eq. 2).

All SI: rad, rad/s, s; body frame as in :mod:`gnc_replay.core.frames`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from gnc_replay.core import telemetry as tm
from gnc_replay.errors import ConfigError

Array = NDArray[np.float64]

NS = tm.NS_PER_S

#: Order of the misalignment states (Burk eq. 2 off-diagonal terms, row then column).
MISALIGNMENT_ORDER = ("th_xy", "th_xz", "th_yx", "th_yz", "th_zx", "th_zy")
#: (row, column) of each misalignment in the calibration matrix, as MISALIGNMENT_ORDER.
MIS_INDEX = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))


class FilterMode(IntEnum):
    """Estimator mode (values as gnc_msgs/AttitudeEstimate MODE_*)."""

    STAR_AIDED = 0
    GYRO_ONLY = 1


@dataclass(frozen=True)
class MekfConfig:
    """Filter settings (SI units). The node fills it from ``config/ekf.yaml``.

    Attributes:
        arw: angle random walk, rad/√s (gyro white rate noise density).
        rrw: rate random walk, rad/s^1.5 (bias drift density).
        scale_factor_sigma: 1σ unmodelled scale-factor error in the 6-state filter.
        misalignment_sigma: 1σ unmodelled misalignment in the 6-state filter, rad.
        drift_sigma: 1σ unmodelled constant rate error (Burk eq. 6–7 "random walk" term),
            rad/s: attitude variance grows as (σ t)² with t since the last fix.
        calibration: start in calibration (15-state) mode.
        calibration_process_noise: random walk of the calibration states, 1/√s.
        gate_probability: chi-square gate; fixes beyond this quantile (3 dof) are rejected.
        initial_bias: (3,) initial rate-bias estimate, rad/s, body.
        initial_bias_sigma: 1σ initial bias uncertainty, rad/s.
        initial_scale_factor_sigma: 1σ prior of the scale-factor states.
        initial_misalignment_sigma: 1σ prior of the misalignment states, rad.
        output_interval_s: estimates are emitted on this data-time grid; ≤ 0 every sample.
        fix_timeout_s: with no accepted fix for this long the mode is gyro-only.
        suspend_gap_s: a gap in valid fixes this long is treated as a suspend.
        merge_latency_s: how long IRU samples wait for fixes stamped before them.
        batch_s: without a fix to apply, samples are propagated once this much data time
            is pending (a suspend's hours go through in vectorized batches); 0 = at once.
        max_fix_lead_s: a fix stamped this far beyond the newest IRU sample is "future".
        max_rate: rates (or delta angle / interval) above this, rad/s, are implausible:
            the sample is dropped and bridged.
        max_gap_samples: IRU gaps longer than this many samples are reported.
        max_bridge_s: IRU gaps longer than this are not bridged: attitude is lost.
        time_jump_s: stamps this far behind the newest are a time jump: reset.
        max_consecutive_rejections: after this many gated fixes in a row, re-initialize.
    """

    arw: float = 2.4e-7
    rrw: float = 1.0e-10
    scale_factor_sigma: float = 6.0e-4
    misalignment_sigma: float = 5.0e-5
    drift_sigma: float = 7.0e-8
    calibration: bool = False
    calibration_process_noise: float = 0.0
    gate_probability: float = 0.99999
    initial_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_bias_sigma: float = 1.0e-6
    initial_scale_factor_sigma: float = 1.0e-3
    initial_misalignment_sigma: float = 1.0e-3
    output_interval_s: float = 1.0
    fix_timeout_s: float = 10.0
    suspend_gap_s: float = 300.0
    merge_latency_s: float = 2.0
    batch_s: float = 0.0
    max_fix_lead_s: float = 2.0
    max_rate: float = 0.5
    max_gap_samples: int = 8
    max_bridge_s: float = 60.0
    time_jump_s: float = 1.0
    max_consecutive_rejections: int = 20

    def validate(self) -> None:
        """Check ranges.

        Raises:
            ConfigError: on a negative noise, a gate outside (0, 1) or similar.
        """
        positive = ("initial_bias_sigma", "initial_scale_factor_sigma")
        non_negative = (
            "arw",
            "rrw",
            "scale_factor_sigma",
            "misalignment_sigma",
            "drift_sigma",
            "calibration_process_noise",
            "merge_latency_s",
            "batch_s",
            "max_fix_lead_s",
            "time_jump_s",
            "initial_misalignment_sigma",
        )
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"mekf: {name} must be > 0, got {getattr(self, name)}")
        for name in non_negative:
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"mekf: {name} must be finite and >= 0, got {value}")
        if not self.max_rate > 0.0:
            raise ConfigError(f"mekf: max_rate must be > 0, got {self.max_rate}")
        if not 0.0 < self.gate_probability < 1.0:
            raise ConfigError(f"mekf: gate_probability {self.gate_probability} not in (0, 1)")
        if self.max_gap_samples < 1 or self.max_consecutive_rejections < 1:
            raise ConfigError("mekf: max_gap_samples and max_consecutive_rejections must be >= 1")


def calibration_matrix(scale_factor: Array, misalignment: Array) -> Array:
    """``I + diag(ε) + M(θ)`` of Burk eq. 2 (true body rate → measured)."""
    m = np.eye(3) + np.diag(scale_factor)
    for k, (i, j) in enumerate(MIS_INDEX):
        m[i, j] += misalignment[k]
    return m


def correct_delta_angles(
    delta_angle: Array,
    dt: Array,
    bias: Array,
    scale_factor: Array | None = None,
    misalignment: Array | None = None,
) -> Array:
    """Bias- and calibration-corrected body delta angles, rad.

    ``φ̂ = (I + diag(ε) + M)⁻¹ (φ − b Δt)``: what the filter integrates between fixes, so
    an independent integration with :func:`frames.integrate` reproduces its gyro-only
    attitude.

    Args:
        delta_angle: (N, 3) measured delta angles, rad, body.
        dt: (N,) sample intervals, s.
        bias: (3,) rate bias, rad/s.
        scale_factor: (3,) scale-factor errors (zero if None).
        misalignment: (6,) misalignments, rad (zero if None).
    """
    raw = np.asarray(delta_angle, dtype=np.float64) - np.outer(dt, bias)
    if scale_factor is None and misalignment is None:
        return raw
    c = calibration_matrix(
        np.zeros(3) if scale_factor is None else scale_factor,
        np.zeros(6) if misalignment is None else misalignment,
    )
    out: Array = raw @ np.linalg.inv(c).T
    return out
