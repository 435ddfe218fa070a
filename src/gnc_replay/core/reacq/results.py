"""The fit of one suspend and its corrected history (Burk Tables 2–5, eq. 3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnc_replay.core.reacq.config import Method
from gnc_replay.core.reacq.history import ReacqMeasurement

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class SuspendFit:
    """Result of the fit of one suspend (Burk Tables 2–5, plus the posterior).

    The state is ``z = [p (n_gyro), w (3), b (3), d (3), c (3), ρ (3)]``: gyro parameters
    (ε first, then the misalignments if modelled), the J2000 drift rate (rad/s), the
    angle-random-walk angle at the end (J2000 rad), the rate-bias estimate's error (body
    rad/s), the history's attitude error at the start (J2000 rad) and the rate random
    walk's accumulated angle at the end (J2000 rad); see the module doc.

    Attributes:
        suspend_id: as the history.
        method: which correction ran.
        suspend_ended: False when no reacquisition was available (prior only).
        start_ns, end_ns: first and last sample, UTC POSIX ns.
        duration: s.
        total_rotation: ∫|ω|dt over the suspend, rad.
        n_gyro: number of gyro parameters (3 or 9).
        state: (n_gyro + 15,) posterior mean of z.
        state_covariance: (n_gyro + 15, n_gyro + 15) posterior covariance of z.
        reacq: the measurement used (None when the suspend did not end).
        accum_error_end_body: (3,) rad, model at the end without the random-walk angle:
            ``R_T (A_T p + T w)`` (Burk eq. 8, θ_accum_error_end).
        accum_error_end_no_drift_body: (3,) rad, the same with w = 0.
    """

    suspend_id: str
    method: Method
    suspend_ended: bool
    start_ns: int
    end_ns: int
    duration: float
    total_rotation: float
    n_gyro: int
    state: Array
    state_covariance: Array
    reacq: ReacqMeasurement | None
    accum_error_end_body: Array
    accum_error_end_no_drift_body: Array

    @property
    def scale_factors(self) -> Array:
        """(3,) fitted ε, fractions, body X Y Z."""
        return self.state[:3].copy()

    @property
    def misalignments(self) -> Array:
        """(6,) fitted misalignments (rad), zeros when not modelled."""
        if self.n_gyro == 9:
            return self.state[3:9].copy()
        return np.zeros(6)

    @property
    def drift_rate_j2000(self) -> Array:
        """(3,) fitted drift rate, rad/s, J2000."""
        return self.state[self.n_gyro : self.n_gyro + 3].copy()

    @property
    def random_walk_end_j2000(self) -> Array:
        """(3,) estimated angle-random-walk angle at the end, rad, J2000."""
        return self.state[self.n_gyro + 3 : self.n_gyro + 6].copy()

    @property
    def bias_error_body(self) -> Array:
        """(3,) estimated error of the frozen rate-bias estimate, rad/s, body."""
        return self.state[self.n_gyro + 6 : self.n_gyro + 9].copy()

    @property
    def start_error_j2000(self) -> Array:
        """(3,) estimated attitude error of the history at the start, rad, J2000."""
        return self.state[self.n_gyro + 9 : self.n_gyro + 12].copy()

    @property
    def rate_walk_end_j2000(self) -> Array:
        """(3,) estimated rate-random-walk angle at the end, rad, J2000."""
        return self.state[self.n_gyro + 12 : self.n_gyro + 15].copy()

    @property
    def covariance(self) -> Array:
        """(6, 6) posterior covariance over [ε_x ε_y ε_z w_x w_y w_z] (message layout)."""
        idx = np.r_[0:3, self.n_gyro : self.n_gyro + 3]
        out: Array = self.state_covariance[np.ix_(idx, idx)].copy()
        return out

    @property
    def reacq_magnitude(self) -> float:
        """|θ_reacq|, rad (Burk Tables 3–5), NaN when the suspend did not end."""
        return float(np.linalg.norm(self.reacq.theta)) if self.reacq is not None else np.nan

    @property
    def fit_residual(self) -> float:
        """Burk's fit accuracy |θ_accum_end − θ_reacq|, rad (NaN when not ended)."""
        if self.reacq is None:
            return np.nan
        return float(np.linalg.norm(self.accum_error_end_body - self.reacq.theta))

    @property
    def random_walk_contribution(self) -> float:
        """Burk's |accumulated error without the drift| − |with it|, rad (Table 3)."""
        return float(
            np.linalg.norm(self.accum_error_end_no_drift_body)
            - np.linalg.norm(self.accum_error_end_body)
        )

    @property
    def sigma(self) -> Array:
        """(n_gyro + 15,) posterior 1σ of the state."""
        return np.sqrt(np.clip(np.diag(self.state_covariance), 0.0, None))


@dataclass(frozen=True)
class CorrectedHistory:
    """Back-corrected attitude of one suspend (Burk eq. 3) with its 1σ band.

    Attributes:
        suspend_id: as the history.
        stamp_ns: (N,) UTC POSIX ns.
        attitude: (N, 4) corrected attitude (x, y, z, w), J2000 → body.
        correction: (N, 3) body rad, θ_corr with ``q_corrected = q(θ_corr) ⊗ q_gyro``.
        sigma: (N, 3) body rad, 1σ of the corrected attitude's error per body axis.
        method: which correction ran.
    """

    suspend_id: str
    stamp_ns: IntArray
    attitude: Array
    correction: Array
    sigma: Array
    method: Method
