"""Grading estimates against simulated truth: attitude error statistics.

Errors are small rotations θ (rad, body frame) with ``q_true = q(θ) ⊗ q_est`` (see
:func:`gnc_replay.core.frames.attitude_error`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnc_replay.core import frames
from gnc_replay.core.frames import Array
from gnc_replay.core.telemetry import IntArray
from gnc_replay.errors import InputError


@dataclass(frozen=True)
class AttitudeErrorStats:
    """Attitude error of an estimate history against truth.

    Attributes:
        n: samples compared.
        rms_rad: RMS of the error angle's magnitude, rad.
        max_rad: maximum error magnitude, rad.
        rms_axis_rad: (3,) RMS per body axis, rad.
        max_axis_rad: (3,) maximum |error| per body axis, rad.
        within_1sigma: (3,) fraction of samples with |error| ≤ 1σ per axis (NaN without σ).
    """

    n: int
    rms_rad: float
    max_rad: float
    rms_axis_rad: Array
    max_axis_rad: Array
    within_1sigma: Array

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly dictionary."""
        return {
            "n": self.n,
            "rms_rad": self.rms_rad,
            "max_rad": self.max_rad,
            "rms_axis_rad": self.rms_axis_rad.tolist(),
            "max_axis_rad": self.max_axis_rad.tolist(),
            "within_1sigma": [None if np.isnan(v) else float(v) for v in self.within_1sigma],
        }


def interpolate_attitude(
    stamp_ns: IntArray, q: Array, at_ns: IntArray
) -> tuple[Array, NDArray[np.bool_]]:
    """Attitude at times ``at_ns`` by slerp between the bracketing samples.

    Args:
        stamp_ns: (N,) increasing sample times, ns.
        q: (N, 4) attitudes J2000 → body.
        at_ns: (M,) query times, ns.

    Returns:
        (M, 4) attitudes and an (M,) mask of queries inside the sampled span.
    """
    t = np.asarray(stamp_ns, dtype=np.int64)
    at = np.asarray(at_ns, dtype=np.int64)
    if t.shape[0] < 2:
        raise InputError("at least two samples are needed to interpolate an attitude")
    inside = (at >= t[0]) & (at <= t[-1])
    idx = np.clip(np.searchsorted(t, at, side="right") - 1, 0, t.shape[0] - 2)
    span = (t[idx + 1] - t[idx]).astype(np.float64)
    offset = (at - t[idx]).astype(np.float64)
    frac = np.where(span > 0, offset / np.where(span > 0, span, 1.0), 0.0)
    return frames.slerp(q[idx], q[idx + 1], frac), inside


def attitude_error_stats(
    est_ns: IntArray,
    q_est: Array,
    truth_ns: IntArray,
    q_truth: Array,
    sigma: Array | None = None,
) -> AttitudeErrorStats:
    """Compare an estimate history with truth interpolated at the estimate's stamps.

    Args:
        est_ns: (N,) estimate stamps, ns.
        q_est: (N, 4) estimated attitudes J2000 → body.
        truth_ns: (M,) truth stamps, ns (increasing).
        q_truth: (M, 4) true attitudes J2000 → body.
        sigma: optional (N, 3) 1σ per body axis, rad.

    Raises:
        InputError: when no estimate sample lies inside the truth's span.
    """
    q_true, inside = interpolate_attitude(truth_ns, q_truth, est_ns)
    if not np.any(inside):
        raise InputError("estimate and truth do not overlap in time")
    err = frames.attitude_error(q_true[inside], np.asarray(q_est)[inside])
    mag = np.linalg.norm(err, axis=1)
    within = np.full(3, np.nan)
    if sigma is not None:
        s = np.asarray(sigma, dtype=np.float64)[inside]
        within = np.mean(np.abs(err) <= s, axis=0)
    return AttitudeErrorStats(
        n=int(mag.shape[0]),
        rms_rad=float(np.sqrt(np.mean(mag**2))),
        max_rad=float(np.max(mag)),
        rms_axis_rad=np.sqrt(np.mean(err**2, axis=0)),
        max_axis_rad=np.max(np.abs(err), axis=0),
        within_1sigma=within,
    )
