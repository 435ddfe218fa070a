"""Back-correction of a SID-suspend attitude history from the reacquisition error.

Burk (2017, "High Fidelity Reconstructed Attitude Estimation Using Cassini Flight
Telemetry", §IV eq. 3–8) corrected Cassini's gyro-only attitude through each star-ID
(SID) suspend by hand: per-sample body error increments from scale-factor errors times
the body rotation (eq. 4) are rotated into J2000 (eq. 5), accumulated together with an
inertially fixed "random walk" drift rate (eq. 6–7), rotated back into the body frame at
reacquisition (eq. 8) and compared with the reacquisition error θ_reacq; the parameters
were iterated until both matched, and the correction quaternion grown from identity at
the start to θ_reacq at the end was applied to the telemetry (eq. 3).

This module does the same automatically, as a linear-Gaussian MAP problem.

Model (all rad; body frame at sample k is ``R_k = R(q_k)``, J2000 → body):

    θ_J2000(t_k) = c + A(t_k) p + τ_k w + M(t_k) d + β(t_k) + X(t_k)   (eq. 5–7 and more)
    θ_body(t_k) = R_k θ_J2000(t_k)                                      (eq. 8)
    θ_reacq     = θ_body(T) + v                                          (the measurement)

* ``p`` are the gyro error parameters: the three scale-factor errors ε (fractions,
  measured = (1 + ε) · true, Burk eq. 2) and optionally the six misalignments
  θ_xy … θ_zy (Burk eq. 2; off by default, as in Burk eq. 6). ``A(t_k) = Σ_{j<k}
  R_j+½ᵀ E(Δφ_j)`` with Δφ_j the body rotation vector between samples j and j+1 and
  ``E(Δφ) = diag(Δφ)`` for ε (Burk eq. 4: Δθ = Ω · ε · Δt).
* ``w`` is Burk's inertially fixed drift rate (J2000, rad/s), τ the time since the start.
* β is the gyro angle random walk (σ_arw² per second per axis); its value at the end,
  ``b = β(T)``, is carried as a state so the residual the parameters do not explain is
  split between random walk and measurement noise by their variances. Given b, β(t) is a
  Brownian bridge: mean (τ/T) b, variance σ_arw² τ (T − τ)/T per axis.
* Beyond Burk's model, the error sources his fit leaves out, each with a prior from the
  sensor specification (``config/reacquisition.yaml``):

  - ``c``: the gyro-only history's own error at the suspend start (J2000 rad), prior
    from the onboard filter's attitude accuracy (roll about the SRU boresight larger);
  - ``d``: the error of the rate-bias estimate frozen at the start (body rad/s), with
    ``M(t_k) = Σ_{j<k} R_j+½ᵀ Δt_j``;
  - ``X``: the rate random walk of the bias after the start (σ_rrw, body),
    ``X(τ) = ∫₀^τ R(s)ᵀ r(s) ds`` with r a Brownian motion; like β it is carried by its
    end value ``ρ = X(T)`` (prior covariance σ_rrw² V(T), full 3 × 3 in J2000), and given
    ρ the path has mean ``C(τ) V(T)⁻¹ ρ`` and covariance ``σ_rrw² (V(τ) − C V(T)⁻¹ Cᵀ)``
    with ``V(τ) = ∫₀^τ (Rᵀ Kᵀ + K R) ds``, ``K(τ) = ∫₀^τ s R(s)ᵀ ds`` and
    ``C(τ) = V(τ) + K(τ) (M(T) − M(τ))ᵀ`` (all per unit σ_rrw²);
  - the six misalignments as gyro parameters (``misalignment_sigma`` > 0).
* ``v`` is the reacquisition measurement's own noise (covariance from the SRU fixes).

Sign convention (the project's, see ``msg/ReacquisitionEvent.msg``): θ is the small body
rotation with ``q_fix = q(θ) ⊗ q_gyro`` (:func:`gnc_replay.core.frames.attitude_error`);
it equals the accumulated gyro error measured − true, so it is compared with Burk's
θ_accum_end directly, and the corrected history is ``q(θ_body(t)) ⊗ q_gyro(t)`` (eq. 3).

Quiescent suspends (total rotation below a threshold) are interpolated linearly in time,
as Burk did for his Group C; :class:`Method` says which method ran.

Everything is vectorized over samples; a 5-hour 8 Hz suspend (144k samples) is a few
passes of numpy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gnc_replay.core import frames
from gnc_replay.errors import ConfigError, EstimationError, InputError, SampleRejected

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

NS_PER_S = 1_000_000_000

#: Order of the misalignment parameters (Burk eq. 2, row i column j: δω_i = θ_ij ω_j),
#: as in ``gnc_msgs/AttitudeEstimate.misalignment``.
MISALIGNMENT_AXES: tuple[tuple[int, int], ...] = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))
#: Entry 3 i + j of the flattened error matrix (i, j) for each of the 9 gyro parameters
#: (ε_x, ε_y, ε_z, then :data:`MISALIGNMENT_AXES`).
_GYRO_COLUMNS = np.array([0, 4, 8] + [3 * i + j for i, j in MISALIGNMENT_AXES])


class Method(IntEnum):
    """Which correction ran (values as ``gnc_msgs/ReacquisitionFit.METHOD_*``)."""

    SCALE_FACTOR_DRIFT = 0
    """MAP fit of the scale factors (and misalignments) plus a J2000 drift rate."""
    LINEAR_INTERPOLATION = 1
    """Quiescent suspend: correction linear in time (Burk §V, Group C)."""
    JOINT = 2
    """MAP fit over several suspends sharing one set of gyro parameters."""


# --------------------------------------------------------------------------- inputs


@dataclass(frozen=True)
class ReacqConfig:
    """Priors and settings of the fit (defaults are ``config/reacquisition.yaml``'s).

    Attributes:
        scale_factor_mean: (3,) prior mean of ε, fractions, body X Y Z. Burk Tables 2, 4,
            5: Y 0.026 %, Z −0.03 % in nearly every fit; X −0.003 % in 7 of 10 fits.
        scale_factor_sigma: (3,) prior 1σ of ε, fractions. X covers Burk's spread
            −0.0356 … −0.003 % (0.02 %: −0.0356 % is 1.6σ from the mean).
        drift_sigma: (3,) prior 1σ of each J2000 drift-rate component, rad/s, mean 0.
            §V: quiescent drift magnitudes 4.7e-8–6.9e-8 rad/s; 4e-8 = 6.9e-8/√3 puts the
            top of that range at the prior's RMS magnitude (Tables 2, 4, 5: components
            RMS 3.9e-8, up to 1.0e-7 = 2.5σ).
        misalignment_sigma: prior 1σ of each misalignment (rad); 0 leaves them out of the
            model, as Burk eq. 6 does. Default 1.3e-5: the RMS of a magnitude uniform in the
            5–20 µrad left by the yearly calibrations (``config/cassini_sensors.yaml``).
        angle_random_walk: gyro angle random walk σ_arw, rad/√s (HRG class, 2.4e-7).
        rate_random_walk: gyro rate random walk σ_rrw, rad/s^1.5 (HRG class, 1e-11): the
            bias wanders from the estimate frozen at the suspend start.
        bias_error_sigma: prior 1σ per body axis of the frozen rate-bias estimate's error,
            rad/s.
        start_attitude_sigma: (3,) prior 1σ per body axis (X Y Z) of the history's own
            attitude error at the suspend start, rad; 0 pins the correction to identity
            there (Burk eq. 3).
        quiescent_threshold: total rotation ∫|ω|dt (rad) below which the suspend is
            interpolated linearly in time.
        reacq_window: s of fixes after reacquisition used to estimate θ_reacq.
        reacq_max_fixes: at most this many fixes (the earliest) enter the estimate.
        field_magnitude_nt: background field for the magnetometer-equivalent error, nT
            (§II: ~20,000 nT at Saturn; 0.5 mrad then gives 10 nT).
        joint_scale_factor_spread: (3,) 1σ of each suspend's scale factors about the
            shared ones in :func:`fit_joint` (fractions); 0 = one shared set (Burk §III:
            stable for years), > 0 = hierarchical: ε_m = ε̄ + δ_m, δ_m ~ N(0, spread²).
    """

    scale_factor_mean: Array = field(
        default_factory=lambda: np.array([-0.003e-2, 0.026e-2, -0.03e-2])
    )
    scale_factor_sigma: Array = field(
        default_factory=lambda: np.array([0.02e-2, 0.005e-2, 0.005e-2])
    )
    drift_sigma: Array = field(default_factory=lambda: np.full(3, 4.0e-8))
    misalignment_sigma: float = 1.3e-5
    angle_random_walk: float = 2.4e-7
    rate_random_walk: float = 1.0e-11
    bias_error_sigma: float = 5.0e-10
    start_attitude_sigma: Array = field(default_factory=lambda: np.array([6.7e-6, 2.1e-6, 2.1e-6]))
    quiescent_threshold: float = 0.05
    reacq_window: float = 300.0
    reacq_max_fixes: int = 600
    field_magnitude_nt: float = 20_000.0
    joint_scale_factor_spread: Array = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in (
            "scale_factor_mean",
            "scale_factor_sigma",
            "drift_sigma",
            "joint_scale_factor_spread",
            "start_attitude_sigma",
        ):
            value = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ConfigError(f"reacquisition: {name} must be 3 finite numbers")
            object.__setattr__(self, name, value)
        if (
            np.any(self.scale_factor_sigma < 0)
            or np.any(self.drift_sigma < 0)
            or np.any(self.joint_scale_factor_spread < 0)
            or np.any(self.start_attitude_sigma < 0)
        ):
            raise ConfigError("reacquisition: prior sigmas must be >= 0")
        if not (
            self.misalignment_sigma >= 0
            and self.angle_random_walk >= 0
            and self.rate_random_walk >= 0
            and self.bias_error_sigma >= 0
            and self.quiescent_threshold >= 0
            and self.reacq_window > 0
            and self.reacq_max_fixes >= 1
            and self.field_magnitude_nt > 0
        ):
            raise ConfigError("reacquisition: a setting is out of range (see ReacqConfig)")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> ReacqConfig:
        """Build from a parameter mapping (``config/reacquisition.yaml`` names).

        Unknown keys are ignored (the node has more parameters than the core).
        """
        names = {f for f in cls.__dataclass_fields__}
        kwargs: dict[str, Any] = {k: v for k, v in values.items() if k in names}
        for key in (
            "scale_factor_mean",
            "scale_factor_sigma",
            "drift_sigma",
            "joint_scale_factor_spread",
            "start_attitude_sigma",
        ):
            if key in kwargs:
                kwargs[key] = np.asarray(kwargs[key], dtype=np.float64)
        for key in (
            "misalignment_sigma",
            "angle_random_walk",
            "rate_random_walk",
            "bias_error_sigma",
            "quiescent_threshold",
        ):
            if key in kwargs:
                kwargs[key] = float(kwargs[key])
        return cls(**kwargs)

    @property
    def n_gyro(self) -> int:
        """Number of gyro error parameters p: 3 scale factors (+ 6 misalignments)."""
        return 9 if self.misalignment_sigma > 0 else 3


@dataclass(frozen=True)
class SuspendHistory:
    """The gyro-only attitude history of one SID suspend.

    Attributes:
        suspend_id: e.g. "rev273".
        stamp_ns: (N,) sample times, UTC POSIX ns, strictly increasing; the first is the
            suspend start, the last the reacquisition time when ``ended``.
        attitude: (N, 4) gyro-only attitude (x, y, z, w), J2000 → body.
        ended: False when the history was flushed before stars returned.
    """

    suspend_id: str
    stamp_ns: IntArray
    attitude: Array
    ended: bool = True

    def __post_init__(self) -> None:
        t = np.asarray(self.stamp_ns, dtype=np.int64).reshape(-1)
        q = frames.as_quat(self.attitude).reshape(-1, 4)
        if t.shape[0] != q.shape[0]:
            raise InputError(f"{t.shape[0]} stamps but {q.shape[0]} attitudes", self.suspend_id)
        if t.shape[0] < 2:
            raise InputError("a suspend history needs at least 2 samples", self.suspend_id)
        if np.any(np.diff(t) <= 0):
            raise InputError("stamps must be strictly increasing", self.suspend_id)
        if not np.all(np.isfinite(q)):
            raise InputError("non-finite attitude", self.suspend_id)
        object.__setattr__(self, "stamp_ns", t)
        object.__setattr__(self, "attitude", frames.normalize(q))

    @property
    def duration(self) -> float:
        """s, last − first stamp."""
        return float(self.stamp_ns[-1] - self.stamp_ns[0]) / NS_PER_S

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


@dataclass(frozen=True)
class ReacqMeasurement:
    """The reacquisition error θ_reacq at the end of a suspend history.

    Attributes:
        stamp_ns: time θ refers to (the history's last sample), UTC POSIX ns.
        theta: (3,) body rad, ``q_fix = q(θ) ⊗ q_gyro``.
        covariance: (3, 3) body rad², the measurement's own noise (fix noise and the gyro
            noise of the back-propagation), not the gyro-only covariance.
        n_fixes: fixes that went into θ (1: the first fix alone).
        window: s between the first and last fix used.
    """

    stamp_ns: int
    theta: Array
    covariance: Array
    n_fixes: int = 1
    window: float = 0.0

    def __post_init__(self) -> None:
        theta = np.asarray(self.theta, dtype=np.float64).reshape(3)
        cov = np.asarray(self.covariance, dtype=np.float64).reshape(3, 3)
        if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(cov))):
            raise InputError("non-finite reacquisition error or covariance")
        cov = 0.5 * (cov + cov.T)
        if np.min(np.linalg.eigvalsh(cov)) < 0:
            raise InputError("reacquisition covariance is not positive semi-definite")
        object.__setattr__(self, "theta", theta)
        object.__setattr__(self, "covariance", cov)


# -------------------------------------------------------------------------- results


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


@dataclass(frozen=True)
class SuspendReport:
    """Burk Tables 3–5 for one suspend, plus what Burk could not give (all SI).

    Attributes:
        suspend_id, method, suspend_ended, duration (s), total_rotation (rad).
        reacq_error_body: (3,) θ_reacq, rad (NaN when not ended).
        reacq_sigma_body: (3,) its 1σ, rad.
        reacq_n_fixes: fixes used for θ_reacq.
        reacq_magnitude, fit_residual, random_walk_contribution: rad (Tables 3–5).
        accum_error_end_body: (3,) rad.
        scale_factors, scale_factor_sigma: (3,) fractions.
        drift_rate_j2000, drift_rate_sigma: (3,) rad/s.
        misalignments: (6,) rad (zeros when not modelled).
        covariance: (6, 6) over [ε, w].
        max_correction: max over the suspend of |θ_corr|, rad.
        max_sigma: max over the suspend of the 1σ error magnitude √(σx²+σy²+σz²), rad.
        rms_sigma: RMS over the suspend of the same, rad.
        field_magnitude_nt: field used for the equivalent errors, nT.
        mag_uncorrected_nt: |B| · max|θ_corr|: what the uncorrected history costs, nT.
        mag_corrected_1sigma_nt: |B| · max_sigma: the corrected history's 1σ, nT.
    """

    suspend_id: str
    method: Method
    suspend_ended: bool
    duration: float
    total_rotation: float
    reacq_error_body: Array
    reacq_sigma_body: Array
    reacq_n_fixes: int
    reacq_magnitude: float
    fit_residual: float
    random_walk_contribution: float
    accum_error_end_body: Array
    scale_factors: Array
    scale_factor_sigma: Array
    drift_rate_j2000: Array
    drift_rate_sigma: Array
    misalignments: Array
    covariance: Array
    max_correction: float
    max_sigma: float
    rms_sigma: float
    field_magnitude_nt: float
    mag_uncorrected_nt: float
    mag_corrected_1sigma_nt: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping (arrays as lists, NaN as None, method by name)."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, Method):
                out[name] = value.name.lower()
            elif isinstance(value, np.ndarray):
                out[name] = [None if not np.isfinite(v) else float(v) for v in value.ravel()]
                if value.ndim == 2:
                    n = value.shape[1]
                    flat = out[name]
                    out[name] = [flat[i : i + n] for i in range(0, len(flat), n)]
            elif isinstance(value, float):
                out[name] = value if np.isfinite(value) else None
            else:
                out[name] = value
        return out


# ---------------------------------------------------------------------- sensitivity


@dataclass(frozen=True)
class SuspendModel:
    """Per-sample sensitivities of the accumulated error to the parameters.

    Attributes:
        history: the history this was built from.
        tau: (N,) s since the first sample.
        matrix: (N, 3, 3) attitude matrices R_k (J2000 → body).
        grid: (G,) sample indices of the band grid: every ``grid_s`` seconds and the last
            sample. The band's J2000 covariance and the rate-random-walk moments are
            evaluated there and interpolated linearly in time between (they vary on the
            scale of minutes; the body-frame rotation is applied at every sample).
        axes_mid: (N − 1, 3, 3) Rᵀ at each interval's midpoint (columns: the body axes
            in J2000).
        rotation: (N − 1, 3) body rotation vector of each interval, rad (divided by
            1 + ε_ref).
        sensitivity: (G, 3, n_gyro) A(t_k) on the grid: J2000 accumulated error per unit
            gyro parameter.
        total_rotation: ∫|ω|dt, rad.
        n_gyro: 3 or 9.
        bias_sensitivity: (G, 3, 3) M(t_k) = ∫ Rᵀ dt on the grid: J2000 error per unit
            body rate, s.
        walk_cov: (G, 3, 3) V(t_k) on the grid: covariance of the rate-random-walk angle
            X(t_k) per unit σ_rrw², J2000, s³.
        walk_cross: (G, 3, 3) C(t_k) = Cov(X(t_k), X(T)) per unit σ_rrw², s³.
    """

    history: SuspendHistory
    tau: Array
    matrix: Array
    grid: IntArray
    axes_mid: Array
    rotation: Array
    sensitivity: Array
    total_rotation: float
    n_gyro: int
    bias_sensitivity: Array
    walk_cov: Array
    walk_cross: Array

    @property
    def duration(self) -> float:
        """s."""
        return float(self.tau[-1])

    def end_design(self) -> Array:
        """(3, n_gyro + 15) body-frame map from z = [p, w, b, d, c, ρ] to θ_body(T)."""
        r_end = self.matrix[-1]
        eye = np.eye(3)
        cols = np.concatenate(
            (
                self.sensitivity[-1],
                self.duration * eye,
                eye,
                self.bias_sensitivity[-1],
                eye,
                eye,
            ),
            axis=1,
        )
        return np.asarray(r_end @ cols, dtype=np.float64)

    def walk_gain(self) -> Array:
        """(G, 3, 3) G(t_k) = C(t_k) V(T)⁻¹ on the grid: mean of X(t_k) per unit ρ = X(T)."""
        cross = self.walk_cross
        out: Array = (cross.reshape(-1, 3) @ self.walk_inverse()).reshape(cross.shape)
        return out

    def accumulated(self, gyro: Array, bias: Array) -> Array:
        """(N, 3) J2000 accumulated error A(t_k) p + M(t_k) d at every sample, rad."""
        body = self.rotation @ error_matrix(gyro).T + np.diff(self.tau)[:, None] * bias
        return _accumulate(np.einsum("nij,nj->ni", self.axes_mid, body))

    def to_samples(self, on_grid: Array) -> Array:
        """Interpolate rows given on the grid, (G, ...), linearly in time to every sample."""
        n = self.tau.shape[0]
        if self.grid.size == n:
            return on_grid
        tg = self.tau[self.grid]
        flat = on_grid.reshape(self.grid.size, -1)
        out = np.empty((n, flat.shape[1]))
        for col in range(flat.shape[1]):
            out[:, col] = np.interp(self.tau, tg, flat[:, col])
        return out.reshape((n, *on_grid.shape[1:]))

    def walk_inverse(self) -> Array:
        """(3, 3) V(T)⁺ (pseudo-inverse; zero when the suspend has no duration)."""
        v_end = self.walk_cov[-1]
        if not np.any(v_end):
            return np.zeros((3, 3))
        out: Array = np.linalg.pinv(v_end, hermitian=True)
        return out


def error_matrix(gyro: ArrayLike) -> Array:
    """(3, 3) E + Θ of Burk eq. 2 (measured − true = (E + Θ) · true) from 3 or 9 gyro
    parameters (ε, then :data:`MISALIGNMENT_AXES`)."""
    p = np.asarray(gyro, dtype=np.float64).reshape(-1)
    out = np.diag(p[:3])
    if p.size == 9:
        for value, (i, j) in zip(p[3:], MISALIGNMENT_AXES, strict=True):
            out[i, j] = value
    return out


def _accumulate(inc: Array) -> Array:
    """Cumulative sums over the first axis with a leading zero: out[k] = Σ_{j<k} inc[j].

    Blocks of rows keep the running sums in cache (numpy's cumsum over the first axis of
    a wide array is several times slower).
    """
    n = inc.shape[0]
    flat = inc.reshape(n, -1)
    out = np.empty((n + 1, flat.shape[1]))
    out[0] = 0.0
    block = 2048
    for start in range(0, n, block):
        stop = min(n, start + block)
        np.cumsum(flat[start:stop], axis=0, out=out[start + 1 : stop + 1])
        out[start + 1 : stop + 1] += out[start]
    return out.reshape((n + 1, *inc.shape[1:]))


def body_increments(attitude: ArrayLike) -> Array:
    """Body rotation vectors Δφ_k between consecutive attitudes, rad, (N−1, 3).

    Inverse of :func:`gnc_replay.core.frames.integrate`: ``q_{k+1} = q(−Δφ_k) ⊗ q_k``.
    """
    q = frames.as_quat(attitude)
    return -frames.to_rotvec(frames.multiply(q[1:], frames.conjugate(q[:-1])))


#: Spacing (s) of the band grid of :class:`SuspendModel`.
GRID_S = 1.0


def build_model(
    history: SuspendHistory,
    n_gyro: int = 3,
    eps_ref: ArrayLike | None = None,
    *,
    grid_s: float = GRID_S,
) -> SuspendModel:
    """Sensitivities of Burk eq. 4–8 for one history (vectorized, O(N)).

    Burk eq. 4 multiplies ε by the *true* rotation; the history holds the measured one,
    (1 + ε) times larger. Dividing by (1 + ε_ref) with ε_ref the prior mean leaves an
    error of (ε − ε_ref) ε θ_slew (~1 µrad for a 5-hour roll) instead of ε² θ_slew.

    Args:
        history: the gyro-only history.
        n_gyro: 3 (scale factors) or 9 (scale factors and misalignments).
        eps_ref: (3,) scale factors assumed to turn measured into true rotation
            (:func:`reconstruct` passes the prior mean); zeros when None.
        grid_s: spacing of the band grid, s (0: every sample). On it, the rate random
            walk's moments take the attitude as constant within each grid step (at the
            step's mean Rᵀ, exact for M).

    Returns:
        The :class:`SuspendModel`.
    """
    if n_gyro not in (3, 9):
        raise ValueError("n_gyro must be 3 or 9")
    q = history.attitude
    n = q.shape[0]
    tau = (history.stamp_ns - history.stamp_ns[0]).astype(np.float64) / NS_PER_S
    r = frames.to_matrix(q)
    dphi = body_increments(q)
    total = float(np.sum(np.linalg.norm(dphi, axis=1)))
    if eps_ref is not None:
        dphi = dphi / (1.0 + np.asarray(eps_ref, dtype=np.float64).reshape(1, 3))
    # Rows of R at the interval midpoint (trapezoid): row i of R is R^T's column i, the
    # body axis i expressed in J2000.
    r_mid = 0.5 * (r[1:] + r[:-1])
    rt_mid = np.ascontiguousarray(r_mid.transpose(0, 2, 1))
    step = float(np.median(np.diff(tau)))
    stride = max(1, int(grid_s / step)) if grid_s > 0 and step > 0 else 1
    grid = np.unique(np.r_[np.arange(0, n, stride), n - 1]).astype(np.int64)
    # Entry (i, j) of the error matrix gives the body error θ_ij Δφ_j along axis i, in
    # J2000 R[i, :] θ_ij Δφ_j: summed over each grid step, Σ Rᵀ[:, i] Δφ_j (a matmul).
    outer = _accumulate_on(rt_mid.reshape(n - 1, 9), dphi, grid, stride)  # (G, 9, 3)
    outer = outer.reshape(grid.size, 3, 3, 3).reshape(grid.size, 3, 9)  # [a, 3 i + j]
    gyro_cols = _GYRO_COLUMNS if n_gyro == 9 else np.array([0, 4, 8])
    sens = np.ascontiguousarray(outer[:, :, gyro_cols])
    # Rate bias (body-fixed): R[i, :] Δt.
    dt = np.diff(tau)[:, None]
    bias_sens = _accumulate_on(rt_mid.reshape(n - 1, 9), dt, grid, stride).reshape(-1, 3, 3)
    tg = tau[grid]
    rt_mean = np.diff(bias_sens, axis=0) / np.diff(tg)[:, None, None]
    walk_cov, walk_cross = _walk_moments(tg, rt_mean, bias_sens)
    return SuspendModel(
        history=history,
        tau=tau,
        matrix=r,
        grid=grid,
        axes_mid=rt_mid,
        rotation=dphi,
        sensitivity=sens,
        total_rotation=total,
        n_gyro=n_gyro,
        bias_sensitivity=bias_sens,
        walk_cov=walk_cov,
        walk_cross=walk_cross,
    )


def _accumulate_on(left: Array, right: Array, grid: IntArray, stride: int) -> Array:
    """Σ_{j<k} left[j] ⊗ right[j] at the grid's samples k (grid = 0, s, 2s, …, and the
    last): (G, a, b) from (N − 1, a) and (N − 1, b)."""
    g = grid.size
    a, b = left.shape[1], right.shape[1]
    blocks = np.empty((g - 1, a, b))
    whole = (g - 2) * stride
    lw = left[:whole].reshape(g - 2, stride, a).transpose(0, 2, 1)
    np.matmul(lw, right[:whole].reshape(g - 2, stride, b), out=blocks[:-1])
    blocks[-1] = left[whole:].T @ right[whole:]
    out = np.zeros((g, a, b))
    np.cumsum(blocks, axis=0, out=out[1:])
    return out


def _walk_moments(tau: Array, rt_mid: Array, m: Array) -> tuple[Array, Array]:
    """V(τ) and C(τ) = Cov(X(τ), X(T)) of the rate random walk (module doc).

    Exact when the attitude is constant within each interval (at the given value).

    Args:
        tau: (N,) s since the start.
        rt_mid: (N − 1, 3, 3) Rᵀ (body → J2000) within each interval.
        m: (N, 3, 3) M(τ) = ∫ Rᵀ ds, s.

    Returns:
        (N, 3, 3) each, per unit σ_rrw² (s³).
    """
    s0 = tau[:-1, None, None]
    s1 = tau[1:, None, None]
    dt = s1 - s0
    # K(τ) = ∫₀^τ s Rᵀ ds; within an interval K(s) = K_j + Rᵀ (s² − s_j²)/2.
    k = _accumulate(rt_mid * (0.5 * (s1**2 - s0**2)))
    k_int = k[:-1] * dt + rt_mid * ((s1**3 - s0**3) / 6.0 - 0.5 * s0**2 * dt)
    dv = k_int @ rt_mid.transpose(0, 2, 1)
    dv += dv.transpose(0, 2, 1)
    v = _accumulate(dv)
    c = v + k @ (m[-1][None] - m).transpose(0, 2, 1)
    return v, c


# ---------------------------------------------------------------------------- prior


#: Per-suspend states after the gyro parameters: w, b, d, c, ρ (3 each).
N_OWN = 15


def _sqrt_psd(cov: Array) -> Array:
    """Symmetric square root of a PSD matrix (negative rounding clipped)."""
    val, vec = np.linalg.eigh(0.5 * (cov + cov.T))
    out: Array = (vec * np.sqrt(np.clip(val, 0.0, None))) @ vec.T
    return out


def _prior(config: ReacqConfig, model: SuspendModel) -> tuple[Array, Array]:
    """Prior mean and square-root factor S (P₀ = S Sᵀ) of z = [p, w, b, d, c, ρ]."""
    n_g = model.n_gyro
    mean = np.zeros(n_g + N_OWN)
    mean[:3] = config.scale_factor_mean
    sig = np.empty(n_g + 9)
    sig[:3] = config.scale_factor_sigma
    sig[3:n_g] = config.misalignment_sigma
    sig[n_g : n_g + 3] = config.drift_sigma
    sig[n_g + 3 : n_g + 6] = config.angle_random_walk * np.sqrt(max(model.duration, 0.0))
    sig[n_g + 6 : n_g + 9] = config.bias_error_sigma
    root = np.zeros((n_g + N_OWN, n_g + N_OWN))
    root[: n_g + 9, : n_g + 9] = np.diag(sig)
    # Start error: body 1σ at the first sample, carried into J2000 (c = R₀ᵀ e₀).
    root[n_g + 9 : n_g + 12, n_g + 9 : n_g + 12] = model.matrix[0].T * config.start_attitude_sigma
    root[n_g + 12 :, n_g + 12 :] = config.rate_random_walk * _sqrt_psd(model.walk_cov[-1])
    return mean, root


def _gaussian_update(
    mean: Array, root: Array, design: Array, y: Array, noise: Array
) -> tuple[Array, Array]:
    """Posterior of z ~ N(mean, S Sᵀ) given y = design @ z + v, v ~ N(0, noise).

    Solved in prior-whitened coordinates (z = mean + S u, u ~ N(0, I)) so parameters
    of very different scales (1e-4, 1e-8 rad/s, 1e-5 rad) stay well conditioned.
    """
    hs = design @ root
    s = hs @ hs.T + noise
    s = 0.5 * (s + s.T)
    try:
        chol = np.linalg.cholesky(s)
    except np.linalg.LinAlgError as exc:
        raise EstimationError("innovation covariance is singular (no noise, no prior)") from exc
    # K_u = hsᵀ S⁻¹
    k_u = np.linalg.solve(chol.T, np.linalg.solve(chol, hs)).T
    innov = y - design @ mean
    u = k_u @ innov
    # Joseph form in whitened coordinates: (I − K H) (I − K H)ᵀ + K N Kᵀ
    i_kh = np.eye(root.shape[1]) - k_u @ hs
    p_u = i_kh @ i_kh.T + k_u @ noise @ k_u.T
    p_u = 0.5 * (p_u + p_u.T)
    post_mean = mean + root @ u
    post_cov = root @ p_u @ root.T
    post_cov = 0.5 * (post_cov + post_cov.T)
    return post_mean, post_cov


def _accum_end(model: SuspendModel, state: Array) -> tuple[Array, Array]:
    """Burk eq. 8 at the end: R_T (A_T p + T w), and the same with w = 0."""
    p = state[: model.n_gyro]
    w = state[model.n_gyro : model.n_gyro + 3]
    r_end = model.matrix[-1]
    no_drift = r_end @ (model.sensitivity[-1] @ p)
    with_drift = no_drift + r_end @ (model.duration * w)
    return np.asarray(with_drift), np.asarray(no_drift)


# ----------------------------------------------------------------------------- fits


def _check_reacq(model: SuspendModel, reacq: ReacqMeasurement) -> None:
    end = int(model.history.stamp_ns[-1])
    if abs(int(reacq.stamp_ns) - end) > NS_PER_S:
        raise InputError(
            f"reacquisition at {reacq.stamp_ns} ns is more than 1 s from the history's "
            f"end {end} ns",
            model.history.suspend_id,
        )


def _linear_fit(model: SuspendModel, reacq: ReacqMeasurement) -> tuple[Array, Array]:
    """Quiescent suspend: state and covariance of the linear-in-time interpolation.

    θ_J2000(τ) = (τ/T) R_Tᵀ θ_reacq, i.e. a drift w = R_Tᵀ θ_reacq / T that absorbs the
    random walk; no gyro parameters (ε is reported as 0 with zero covariance: unused).
    Its error is then the Brownian bridge plus (τ/T)² times the measurement noise.
    """
    n_g = model.n_gyro
    t_end = model.duration
    r_end = model.matrix[-1]
    state = np.zeros(n_g + N_OWN)
    state[n_g : n_g + 3] = r_end.T @ reacq.theta / t_end
    cov = np.zeros((n_g + N_OWN, n_g + N_OWN))
    cov[n_g : n_g + 3, n_g : n_g + 3] = r_end.T @ reacq.covariance @ r_end / t_end**2
    return state, cov


def fit_suspend(
    model: SuspendModel,
    reacq: ReacqMeasurement | None,
    config: ReacqConfig,
    *,
    force_method: Method | None = None,
) -> SuspendFit:
    """Fit one suspend (Burk eq. 4–8 as MAP, or linear interpolation when quiescent).

    Args:
        model: from :func:`build_model`.
        reacq: the reacquisition error at the history's end; None when the suspend did
            not end (the result is then the prior, and the report says so).
        config: priors and settings.
        force_method: run this method regardless of the total rotation (tests, studies).

    Returns:
        The :class:`SuspendFit`.

    Raises:
        InputError: when the reacquisition time is not the history's end.
        EstimationError: when the problem is degenerate (zero noise and zero prior).
    """
    hist = model.history
    n_g = model.n_gyro
    mean, root = _prior(config, model)
    if reacq is None:
        state, cov = mean, root @ root.T
        method = Method.SCALE_FACTOR_DRIFT
    else:
        _check_reacq(model, reacq)
        method = force_method or (
            Method.LINEAR_INTERPOLATION
            if model.total_rotation < config.quiescent_threshold
            else Method.SCALE_FACTOR_DRIFT
        )
        if method is Method.LINEAR_INTERPOLATION:
            state, cov = _linear_fit(model, reacq)
        else:
            state, cov = _gaussian_update(
                mean, root, model.end_design(), reacq.theta, reacq.covariance
            )
    if method is Method.LINEAR_INTERPOLATION and reacq is not None:
        with_drift = reacq.theta.copy()
        no_drift = np.zeros(3)
    else:
        with_drift, no_drift = _accum_end(model, state)
    return SuspendFit(
        suspend_id=hist.suspend_id,
        method=method,
        suspend_ended=reacq is not None and hist.ended,
        start_ns=int(hist.stamp_ns[0]),
        end_ns=int(hist.stamp_ns[-1]),
        duration=model.duration,
        total_rotation=model.total_rotation,
        n_gyro=n_g,
        state=state,
        state_covariance=cov,
        reacq=reacq,
        accum_error_end_body=with_drift,
        accum_error_end_no_drift_body=no_drift,
    )


def fit_joint(
    models: Sequence[SuspendModel],
    reacqs: Sequence[ReacqMeasurement],
    config: ReacqConfig,
) -> tuple[SuspendFit, ...]:
    """Joint MAP fit of several suspends sharing one set of gyro parameters.

    Burk §III: the scale factors were stable for years, so one set serves every suspend,
    with a drift rate and a random-walk angle per suspend. Quiescent suspends carry no
    scale-factor information and are interpolated linearly instead (their fits say so).
    With ``config.joint_scale_factor_spread`` > 0 each suspend's scale factors may differ
    from the shared ones by δ_m ~ N(0, spread²) (hierarchical); spread → ∞ gives back
    the per-suspend fits, 0 one shared set.

    Args:
        models: one per suspend (same ``n_gyro``).
        reacqs: the reacquisition error of each.
        config: priors and settings.

    Returns:
        One :class:`SuspendFit` per suspend, in order; slewing ones have method JOINT and
        the marginal posterior of [p, w_m, b_m, d_m, c_m, ρ_m].
    """
    if len(models) != len(reacqs):
        raise ValueError("one reacquisition per model")
    if not models:
        return ()
    n_g = models[0].n_gyro
    if any(m.n_gyro != n_g for m in models):
        raise ValueError("all models need the same n_gyro")
    slewing = [i for i, m in enumerate(models) if m.total_rotation >= config.quiescent_threshold]
    out: list[SuspendFit | None] = [None] * len(models)
    for i, (m, r) in enumerate(zip(models, reacqs, strict=True)):
        if i not in slewing:
            out[i] = fit_suspend(m, r, config)
    if slewing:
        k = len(slewing)
        spread = config.joint_scale_factor_spread
        n_d = 3 if np.any(spread > 0) else 0  # per-suspend deviations δ_m of ε
        blk = N_OWN + n_d
        dim = n_g + blk * k
        mean = np.zeros(dim)
        root = np.zeros((dim, dim))
        design = np.zeros((3 * k, dim))
        y = np.zeros(3 * k)
        noise = np.zeros((3 * k, 3 * k))
        for slot, i in enumerate(slewing):
            m, r = models[i], reacqs[i]
            _check_reacq(m, r)
            mu_i, root_i = _prior(config, m)
            mean[:n_g] = mu_i[:n_g]
            root[:n_g, :n_g] = root_i[:n_g, :n_g]
            own = slice(n_g + blk * slot, n_g + blk * slot + N_OWN)
            mean[own] = mu_i[n_g:]
            root[own, own] = root_i[n_g:, n_g:]
            dev = slice(own.stop, own.stop + n_d)
            root[dev, dev] = np.diag(spread[:n_d])
            h = m.end_design()
            rows = slice(3 * slot, 3 * slot + 3)
            design[rows, :n_g] = h[:, :n_g]
            design[rows, own] = h[:, n_g:]
            design[rows, dev] = h[:, :n_d]
            y[rows] = r.theta
            noise[rows, rows] = r.covariance
        post, cov = _gaussian_update(mean, root, design, y, noise)
        for slot, i in enumerate(slewing):
            # z_m = L_m z: p = ε̄ (+ δ_m on the scale factors), then the suspend's own states.
            lmap = np.zeros((n_g + N_OWN, dim))
            lmap[:n_g, :n_g] = np.eye(n_g)
            first = n_g + blk * slot
            lmap[n_g:, first : first + N_OWN] = np.eye(N_OWN)
            lmap[:n_d, first + N_OWN : first + N_OWN + n_d] = np.eye(n_d)
            state = lmap @ post
            sub = lmap @ cov @ lmap.T
            sub = 0.5 * (sub + sub.T)
            m = models[i]
            with_drift, no_drift = _accum_end(m, state)
            out[i] = SuspendFit(
                suspend_id=m.history.suspend_id,
                method=Method.JOINT,
                suspend_ended=True,
                start_ns=int(m.history.stamp_ns[0]),
                end_ns=int(m.history.stamp_ns[-1]),
                duration=m.duration,
                total_rotation=m.total_rotation,
                n_gyro=n_g,
                state=state,
                state_covariance=sub,
                reacq=reacqs[i],
                accum_error_end_body=with_drift,
                accum_error_end_no_drift_body=no_drift,
            )
    return tuple(f for f in out if f is not None)


# ------------------------------------------------------------------------ correction


def correct(model: SuspendModel, fit: SuspendFit, config: ReacqConfig) -> CorrectedHistory:
    """Corrected history (Burk eq. 3) and its 1σ band.

    θ_J2000(τ) = c + A(τ) p + τ (w + b/T) + M(τ) d + G(τ) ρ is the conditional mean of the
    accumulated error given the fit; its covariance is ``H P Hᵀ`` with
    ``H = [A, τ I, (τ/T) I, M, I, G]`` plus what the two random walks leave given their end
    values: the Brownian bridge σ_arw² τ (T − τ)/T per axis and σ_rrw² (V − G Cᵀ). When the
    suspend did not end, b and ρ keep their prior and the same formulas give the plain
    random walks σ_arw² τ and σ_rrw² V(τ).

    Linear interpolation (quiescent) is θ_J2000(τ) = (τ/T) R_Tᵀ θ_reacq; its band is what
    that leaves of every term: (τ/T)² times the measurement noise, both random walks about
    their straight lines (σ_rrw² (V − (τ/T)(C + Cᵀ) + (τ/T)² V(T)) for the rate walk), and
    the prior of ε, the misalignments, d and c mapped through the deviation of their
    design from a straight line (e.g. (1 − τ/T) c).

    Args:
        model: from :func:`build_model`, the history the fit used.
        fit: from :func:`fit_suspend` or :func:`fit_joint`.
        config: settings (σ_arw, σ_rrw and, for linear interpolation, the priors).

    Returns:
        The :class:`CorrectedHistory`.
    """
    n_g = model.n_gyro
    t_end = model.duration
    tau = model.tau
    n = tau.shape[0]
    inv_t = 1.0 / t_end if t_end > 0 else 0.0
    eye3 = np.eye(3)
    # Collapse w and b into one rate u = w + b/T: x = L z = [p, u, d, c, ρ].
    nx = n_g + 12
    lmap = np.zeros((nx, n_g + N_OWN))
    lmap[:n_g, :n_g] = np.eye(n_g)
    lmap[n_g : n_g + 3, n_g : n_g + 3] = eye3
    lmap[n_g : n_g + 3, n_g + 3 : n_g + 6] = eye3 * inv_t
    lmap[n_g + 3 :, n_g + 6 :] = np.eye(9)
    x = lmap @ fit.state
    p = lmap @ fit.state_covariance @ lmap.T
    # Mean at every sample (J2000), then into the body frame.
    x_p, x_u, x_d, x_c, x_r = x[:n_g], x[n_g : n_g + 3], x[n_g + 3 : n_g + 6], x[-6:-3], x[-3:]
    theta_j = model.accumulated(x_p, x_d)
    theta_j += model.to_samples(model.walk_cross @ (model.walk_inverse() @ x_r))
    theta_j += tau[:, None] * x_u + x_c
    theta = np.einsum("nij,nj->ni", model.matrix, theta_j)
    # J2000 covariance on the grid (it is smooth), interpolated to every sample.
    grid = model.grid
    tg = tau[grid]
    gain = model.walk_gain()
    g = np.empty((grid.size, 3, nx))
    g[:, :, :n_g] = model.sensitivity
    g[:, :, n_g : n_g + 3] = tg[:, None, None] * eye3
    g[:, :, n_g + 3 : n_g + 6] = model.bias_sensitivity
    g[:, :, n_g + 6 : n_g + 9] = eye3
    g[:, :, n_g + 9 :] = gain
    gp = (g.reshape(-1, nx) @ p).reshape(g.shape)
    cov_j = gp @ g.transpose(0, 2, 1)
    v, c = model.walk_cov, model.walk_cross
    if fit.method is Method.LINEAR_INTERPOLATION:
        f3 = (tg * inv_t)[:, None, None]
        cov_j += config.rate_random_walk**2 * (
            v - f3 * (c + c.transpose(0, 2, 1)) + f3**2 * model.walk_cov[-1][None]
        )
        _mean, root = _prior(config, model)
        # Deviation from a straight line of the designs of p, d and c (prior, unused by
        # the interpolation): columns of z.
        idx = np.r_[0:n_g, n_g + 6 : n_g + 12]
        dev = np.empty((grid.size, 3, idx.size))
        dev[:, :, :n_g] = model.sensitivity - f3 * model.sensitivity[-1][None]
        dev[:, :, n_g : n_g + 3] = model.bias_sensitivity - f3 * model.bias_sensitivity[-1][None]
        dev[:, :, n_g + 3 :] = (1.0 - f3) * eye3
        dev_root = (dev.reshape(-1, idx.size) @ root[np.ix_(idx, idx)]).reshape(dev.shape)
        cov_j += dev_root @ dev_root.transpose(0, 2, 1)
    else:
        cov_j += config.rate_random_walk**2 * (v - gain @ c.transpose(0, 2, 1))
    # The six distinct components xx yy zz xy xz yz, interpolated in τ between grid points
    # (grid = 0, s, 2s, …, and the last sample).
    pairs = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    cov6 = model.to_samples(
        np.stack([0.5 * (cov_j[:, i, j] + cov_j[:, j, i]) for i, j in pairs], axis=1)
    )
    # Body variance per axis: Σ_jk R_ij R_ik C_jk.
    r = model.matrix
    var = np.zeros((n, 3))
    for col, (j, k) in enumerate(pairs):
        weight = 1.0 if j == k else 2.0
        var += (weight * cov6[:, col])[:, None] * r[:, :, j] * r[:, :, k]
    var += (config.angle_random_walk**2 * tau * (t_end - tau) * inv_t)[:, None]
    sigma = np.sqrt(np.clip(var, 0.0, None))
    q_corr = frames.from_rotvec(theta)
    attitude = frames.normalize(frames.multiply(q_corr, model.history.attitude))
    return CorrectedHistory(
        suspend_id=model.history.suspend_id,
        stamp_ns=model.history.stamp_ns,
        attitude=attitude,
        correction=theta,
        sigma=sigma,
        method=fit.method,
    )


def reconstruct(
    history: SuspendHistory,
    reacq: ReacqMeasurement | None,
    config: ReacqConfig,
) -> tuple[SuspendFit, CorrectedHistory]:
    """Fit and correct one suspend: :func:`build_model`, :func:`fit_suspend`, :func:`correct`."""
    model = build_model(history, config.n_gyro, config.scale_factor_mean)
    fit = fit_suspend(model, reacq, config)
    return fit, correct(model, fit, config)


def summarize(fit: SuspendFit, corrected: CorrectedHistory, config: ReacqConfig) -> SuspendReport:
    """Burk's Table 3–5 quantities plus posterior uncertainty and magnetometer nT.

    The magnetometer-equivalent error of an attitude error δθ in a field of magnitude |B|
    is at most |B| · |δθ| (§II: 0.5 mrad at 20,000 nT ≈ 10 nT).
    """
    sig_mag = np.sqrt(np.sum(corrected.sigma**2, axis=1))
    max_corr = float(np.max(np.linalg.norm(corrected.correction, axis=1)))
    std = np.sqrt(np.clip(np.diag(fit.covariance), 0.0, None))
    nan3 = np.full(3, np.nan)
    reacq = fit.reacq
    return SuspendReport(
        suspend_id=fit.suspend_id,
        method=fit.method,
        suspend_ended=fit.suspend_ended,
        duration=fit.duration,
        total_rotation=fit.total_rotation,
        reacq_error_body=reacq.theta.copy() if reacq is not None else nan3,
        reacq_sigma_body=np.sqrt(np.diag(reacq.covariance)) if reacq is not None else nan3,
        reacq_n_fixes=reacq.n_fixes if reacq is not None else 0,
        reacq_magnitude=fit.reacq_magnitude,
        fit_residual=fit.fit_residual,
        random_walk_contribution=fit.random_walk_contribution,
        accum_error_end_body=fit.accum_error_end_body.copy(),
        scale_factors=fit.scale_factors,
        scale_factor_sigma=std[:3],
        drift_rate_j2000=fit.drift_rate_j2000,
        drift_rate_sigma=std[3:],
        misalignments=fit.misalignments,
        covariance=fit.covariance,
        max_correction=max_corr,
        max_sigma=float(np.max(sig_mag)),
        rms_sigma=float(np.sqrt(np.mean(sig_mag**2))),
        field_magnitude_nt=config.field_magnitude_nt,
        mag_uncorrected_nt=config.field_magnitude_nt * max_corr,
        mag_corrected_1sigma_nt=config.field_magnitude_nt * float(np.max(sig_mag)),
    )


def magnetometer_equivalent_nt(angle_rad: ArrayLike, field_nt: float = 20_000.0) -> Array:
    """Vector-field error (nT) of an attitude error (rad) in a field |B| (nT): |B|·θ.

    Burk §II: 0.5 mrad at 20,000 nT contributes up to 10 nT.
    """
    return np.asarray(angle_rad, dtype=np.float64) * float(field_nt)


# ------------------------------------------------------- θ_reacq from several fixes


def estimate_reacquisition(
    ref_stamp_ns: int,
    ref_attitude: ArrayLike,
    fix_stamp_ns: ArrayLike,
    fix_attitude: ArrayLike,
    fix_covariance: ArrayLike,
    iru_stamp_ns: ArrayLike,
    iru_delta_angle: ArrayLike,
    config: ReacqConfig,
    *,
    bias: ArrayLike | None = None,
) -> ReacqMeasurement:
    """θ_reacq at ``ref_stamp_ns`` from the fixes of the first minutes after reacquisition.

    Each fix k is propagated back to the reference time with the gyro
    (``R_k→ref = D_kᵀ R_fix,k``, D_k the gyro rotation from ref to t_k) and compared
    with the gyro-only attitude at the reference; the per-fix errors are combined by a
    backward information filter that treats the gyro noise between fixes as a random
    walk (σ_arw² Δt, plus the prior scale-factor uncertainty times the rotation in
    between), so near fixes weigh more than far ones. With one fix this is
    ``attitude_error(q_fix, q_gyro)`` with the fix's covariance.

    Args:
        ref_stamp_ns: UTC POSIX ns of the gyro-only reference (the history's end).
        ref_attitude: (4,) gyro-only attitude at the reference, J2000 → body.
        fix_stamp_ns: (M,) fix times, UTC POSIX ns, ≥ the reference, increasing.
        fix_attitude: (M, 4) fixes, J2000 → body.
        fix_covariance: (M, 3, 3) or (M, 3) (1σ per body axis) fix noise, body rad.
        iru_stamp_ns: (K,) end of each IRU interval, UTC POSIX ns, increasing; must span
            the reference to the last fix used when more than one fix is used.
        iru_delta_angle: (K, 3) body delta angle over each interval, rad.
        config: settings (window, max fixes, σ_arw, scale-factor prior).
        bias: (3,) body rate bias to remove from the delta angles, rad/s.

    Returns:
        The :class:`ReacqMeasurement` at the reference time.

    Raises:
        InputError: when there is no fix at or after the reference.
    """
    t_fix = np.asarray(fix_stamp_ns, dtype=np.int64).reshape(-1)
    q_fix = frames.normalize(np.asarray(fix_attitude, dtype=np.float64).reshape(-1, 4))
    c_fix = np.asarray(fix_covariance, dtype=np.float64)
    if c_fix.ndim == 2:
        c_fix = np.einsum("ni,ij->nij", c_fix**2, np.eye(3))
    c_fix = c_fix.reshape(-1, 3, 3)
    keep = (t_fix >= ref_stamp_ns) & (t_fix <= ref_stamp_ns + int(config.reacq_window * NS_PER_S))
    idx = np.flatnonzero(keep)[: config.reacq_max_fixes]
    if idx.size == 0:
        raise InputError("no reacquisition fix at or after the end of the suspend")
    t_fix, q_fix, c_fix = t_fix[idx], q_fix[idx], c_fix[idx]
    q_ref = frames.normalize(ref_attitude)
    # Gyro rotation from the reference to each fix time: D_k = Q(t_k) Q(t_ref)ᵀ.
    t_iru = np.asarray(iru_stamp_ns, dtype=np.int64).reshape(-1)
    dphi = np.asarray(iru_delta_angle, dtype=np.float64).reshape(-1, 3)
    # Fixes after the reference need gyro coverage from the reference to the fix.
    covered = t_iru.size >= 2 and t_iru[0] <= ref_stamp_ns
    usable = (t_fix == t_fix[0]) | (covered & (t_fix <= (t_iru[-1] if t_iru.size else 0)))
    t_fix, q_fix, c_fix = t_fix[usable], q_fix[usable], c_fix[usable]
    need = bool(covered and t_fix[-1] > ref_stamp_ns)
    if need:
        if bias is not None:
            interval = np.diff(t_iru, prepend=t_iru[0]).astype(np.float64) / NS_PER_S
            dphi = dphi - np.asarray(bias, dtype=np.float64)[None, :] * interval[:, None]
        # Attitude of a frame carried by the gyro from identity at the first IRU stamp.
        cum = frames.integrate(frames.identity(), dphi[1:])
        abs_rot = np.vstack((np.zeros(3), np.cumsum(np.abs(dphi[1:]), axis=0)))
        q_at_fix = _interp_quat(t_iru, cum, t_fix)
        q_at_ref = _interp_quat(t_iru, cum, np.array([ref_stamp_ns]))[0]
        rot_fix = _interp_rows(t_iru, abs_rot, t_fix)
        rot_ref = _interp_rows(t_iru, abs_rot, np.array([ref_stamp_ns]))[0]
        d = frames.multiply(q_at_fix, frames.conjugate(q_at_ref))  # ref → t_k
        back = frames.multiply(frames.conjugate(d), q_fix)  # fix propagated to ref
        dmat = frames.to_matrix(d)
        # Fix noise mapped to the reference body frame: Dᵀ C D.
        c_ref = np.einsum("nji,njk,nkl->nil", dmat, c_fix, dmat)
        swept = np.abs(rot_fix - rot_ref)
    else:
        back = q_fix
        c_ref = c_fix
        swept = np.zeros((t_fix.size, 3))
    z = frames.attitude_error(back, np.broadcast_to(q_ref, back.shape))
    dt = (t_fix - ref_stamp_ns).astype(np.float64) / NS_PER_S
    theta, cov = _backward_smooth(z, c_ref, dt, swept, config)
    return ReacqMeasurement(
        stamp_ns=int(ref_stamp_ns),
        theta=theta,
        covariance=cov,
        n_fixes=int(t_fix.size),
        window=float(dt[-1] - dt[0]),
    )


def _interp_quat(t: IntArray, q: Array, at: IntArray) -> Array:
    """Slerp the attitude history (t, q) at times ``at`` (clamped to the ends)."""
    at = np.clip(at, t[0], t[-1])
    hi = np.clip(np.searchsorted(t, at, side="left"), 1, t.size - 1)
    lo = hi - 1
    frac = (at - t[lo]).astype(np.float64) / (t[hi] - t[lo]).astype(np.float64)
    return frames.slerp(q[lo], q[hi], frac)


def _interp_rows(t: IntArray, v: Array, at: IntArray) -> Array:
    """Linear interpolation of rows of v (K, 3) at times ``at``."""
    tf = (t - t[0]).astype(np.float64)
    af = (np.clip(at, t[0], t[-1]) - t[0]).astype(np.float64)
    return np.stack([np.interp(af, tf, v[:, i]) for i in range(v.shape[1])], axis=1)


def _backward_smooth(
    z: Array, c: Array, dt: Array, swept: Array, config: ReacqConfig
) -> tuple[Array, Array]:
    """Estimate s(0) from z_k = s(dt_k) + v_k, s a random walk (backward Kalman filter)."""
    n = z.shape[0]
    mean = z[-1].copy()
    cov = c[-1].copy()
    for k in range(n - 2, -1, -1):
        step_t = dt[k + 1] - dt[k]
        q = config.angle_random_walk**2 * step_t * np.eye(3) + np.diag(
            (config.scale_factor_sigma * (swept[k + 1] - swept[k])) ** 2
        )
        cov = cov + q
        s = cov + c[k]
        gain = np.linalg.solve(s.T, cov.T).T
        mean = mean + gain @ (z[k] - mean)
        cov = cov - gain @ cov
        cov = 0.5 * (cov + cov.T)
    # From the earliest fix back to the reference time itself.
    lead = dt[0]
    if lead > 0:
        cov = (
            cov
            + config.angle_random_walk**2 * lead * np.eye(3)
            + np.diag((config.scale_factor_sigma * swept[0]) ** 2)
        )
    return mean, cov


# ------------------------------------------------------------------ streaming pipeline


def propagation_bias(
    stamp_ns: ArrayLike,
    attitude: ArrayLike,
    iru_stamp_ns: ArrayLike,
    iru_delta_angle: ArrayLike,
) -> Array:
    """Rate bias (body, rad/s) the gyro-only history removed from the IRU delta angles.

    The onboard estimator propagates ``Δφ_IRU − b̂ Δt`` with its bias estimate b̂ frozen
    through the suspend; the IRU packets carry the raw Δφ_IRU. Comparing the history's
    body increments between consecutive samples with the IRU's over the same intervals
    gives b̂ = Σ(φ_IRU − φ_hist) / ΣΔt, over the intervals the IRU covers without a hole.
    The quantization remainder is carried by the IRU,
    so over a suspend of hours b̂ is known to ~1e-11 rad/s. The first interval is left
    out: it may start at the star-aided sample anchoring the suspend. (For an EKF
    history that also removes estimated scale factors this is the mean of both.)

    Args:
        stamp_ns: (N,) history stamps, UTC POSIX ns, increasing.
        attitude: (N, 4) history, J2000 → body.
        iru_stamp_ns: (K,) end of each IRU interval, ns, increasing.
        iru_delta_angle: (K, 3) body delta angles, rad.

    Returns:
        (3,) rad/s; zeros when fewer than two intervals lie inside the IRU span.
    """
    t = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    q = frames.as_quat(attitude).reshape(-1, 4)
    it = np.asarray(iru_stamp_ns, dtype=np.int64).reshape(-1)
    dphi = np.asarray(iru_delta_angle, dtype=np.float64).reshape(-1, 3)
    if it.size < 2:
        return np.zeros(3)
    inside = (t >= it[0]) & (t <= it[-1])
    t, q = t[inside], q[inside]
    if t.size < 3:
        return np.zeros(3)
    t, q = t[1:], q[1:]
    cum = frames.integrate(frames.identity(), dphi[1:])
    q_iru = _interp_quat(it, cum, t)
    phi_iru = body_increments(q_iru)
    phi_hist = body_increments(q)
    # History intervals over a hole in the IRU stream (samples lost, e.g. while the node
    # was down) compare the history's rotation with a part of it: they are left out.
    d_it = np.diff(it)
    good = np.ones(t.size - 1, dtype=bool)
    for g in np.flatnonzero(d_it > 1.5 * np.median(d_it)):
        good &= ~((t[1:] > it[g]) & (t[:-1] < it[g + 1]))
    span = float(np.sum(np.diff(t)[good])) / NS_PER_S
    if span <= 0.0:
        return np.zeros(3)
    out: Array = np.sum((phi_iru - phi_hist)[good], axis=0) / span
    return out


def gyro_rotation(
    iru_stamp_ns: ArrayLike, iru_delta_angle: ArrayLike, from_ns: int, to_ns: ArrayLike
) -> Array:
    """Gyro rotation D from ``from_ns`` to each of ``to_ns``: ``R(t) = R(D) R(from)``.

    The IRU delta angle of sample k covers (t_{k−1}, t_k]; partial intervals at either end
    are taken in proportion (slerp of the cumulative attitude), so the result is exact for
    constant rate within a sample. Times outside the IRU span are clamped to it.

    Returns:
        (M, 4) quaternions.
    """
    t = np.asarray(iru_stamp_ns, dtype=np.int64).reshape(-1)
    dphi = np.asarray(iru_delta_angle, dtype=np.float64).reshape(-1, 3)
    at = np.asarray(to_ns, dtype=np.int64).reshape(-1)
    if t.size < 2:
        return frames.identity((at.size,))
    cum = frames.integrate(frames.identity(), dphi[1:])
    q_to = _interp_quat(t, cum, at)
    q_from = _interp_quat(t, cum, np.array([from_ns], dtype=np.int64))[0]
    return frames.multiply(q_to, frames.conjugate(np.broadcast_to(q_from, q_to.shape)))


#: Data time between two prunes of the held data, ns (a prune is a walk of the front).
_PRUNE_EVERY_NS = 10 * NS_PER_S


@dataclass(frozen=True)
class SuspendProduct:
    """What the pipeline hands out for one suspend: fit, corrected history and report."""

    fit: SuspendFit
    corrected: CorrectedHistory
    report: SuspendReport
    model: SuspendModel


@dataclass
class _Pending:
    suspend_id: str
    start_ns: int
    end_ns: int
    fix_attitude: Array


class _Series:
    """Samples in stamp order, held in growable numpy buffers (no object per sample).

    Stamps are int64 (UTC POSIX ns, strictly rising); each column has a fixed width (0: a
    scalar per sample) and dtype. Rows are only ever appended after the last one or dropped
    from the front, and a full buffer is replaced by a new one, so the arrays :attr:`t` and
    :meth:`col` return never change under their holder.
    """

    def __init__(self, *columns: tuple[int, type]) -> None:
        self._widths = tuple(w for w, _ in columns)
        self._t: IntArray = np.empty(0, dtype=np.int64)
        self._cols: list[NDArray[Any]] = [np.empty((0, w) if w else 0, dtype=d) for w, d in columns]
        self._lo = self._n = 0

    def __len__(self) -> int:
        return self._n - self._lo

    @property
    def t(self) -> IntArray:
        """Stamps held, ns."""
        return self._t[self._lo : self._n]

    def col(self, k: int) -> NDArray[Any]:
        """Column ``k`` of the samples held."""
        return self._cols[k][self._lo : self._n]

    @property
    def first_ns(self) -> int | None:
        return int(self._t[self._lo]) if self._n > self._lo else None

    @property
    def last_ns(self) -> int | None:
        return int(self._t[self._n - 1]) if self._n > self._lo else None

    def search(self, stamp_ns: int, side: str = "left") -> int:
        """Index among the samples held where ``stamp_ns`` would go (as :mod:`bisect`)."""
        return int(np.searchsorted(self.t, stamp_ns, side=side))  # type: ignore[call-overload]

    def extend(self, t: IntArray, *values: ArrayLike) -> None:
        """Append rows (stamps after :attr:`last_ns`, in rising order)."""
        rows = int(t.shape[0])
        if self._n + rows > self._t.shape[0]:
            self._grow(rows)
        end = self._n + rows
        self._t[self._n : end] = t
        for buf, v in zip(self._cols, values, strict=True):
            buf[self._n : end] = v
        self._n = end

    def append(self, stamp_ns: int, *values: ArrayLike) -> None:
        """Append one row."""
        if self._n == self._t.shape[0]:
            self._grow(1)
        self._t[self._n] = stamp_ns
        for buf, v in zip(self._cols, values, strict=True):
            buf[self._n] = v
        self._n += 1

    def drop_before(self, stamp_ns: int) -> None:
        """Forget the samples stamped before ``stamp_ns``."""
        self._lo += self.search(stamp_ns)

    def replace(self, t: IntArray, *values: NDArray[Any]) -> None:
        """Hold exactly these samples (a restored checkpoint).

        Raises:
            ValueError: when a column does not fit the stamps.
        """
        n = int(t.shape[0])
        self._t = np.array(t, dtype=np.int64).reshape(n)
        self._cols = [
            np.array(v, dtype=buf.dtype).reshape((n, w) if w else n)
            for buf, v, w in zip(self._cols, values, self._widths, strict=True)
        ]
        self._lo, self._n = 0, n

    def _grow(self, rows: int) -> None:
        held = self._n - self._lo
        cap = max(64, 2 * (held + rows))
        t = np.empty(cap, dtype=np.int64)
        t[:held] = self.t
        cols = []
        for buf, w in zip(self._cols, self._widths, strict=True):
            new = np.empty((cap, w) if w else cap, dtype=buf.dtype)
            new[:held] = buf[self._lo : self._n]
            cols.append(new)
        self._t, self._cols, self._lo, self._n = t, cols, 0, held


class ReacqPipeline:
    """Streaming back-correction of every suspend: the reacquisition node's whole logic.

    Feed it the gyro-only history being corrected (:meth:`add_history`), IRU delta angles
    (:meth:`add_iru`), SRU fixes (:meth:`add_fix`) and reacquisition events
    (:meth:`add_event`); :meth:`advance` finishes the suspends whose post-reacquisition
    window of fixes has passed, :meth:`flush` finishes everything (a suspend still in
    progress is corrected from the prior and marked as not ended). Message-free.

    Args:
        config: priors and settings. :meth:`joint_products` fits the finished suspends
            jointly on request.
    """

    def __init__(self, config: ReacqConfig) -> None:
        self.config = config
        #: the history being corrected: q J2000 → body, gyro-only flag
        self._hist = _Series((4, np.float64), (0, np.bool_))
        # The last gyro-only run of the history, kept as it grows so that _prune needs no
        # walk over it: stamps of its first and last samples (None: no gyro-only sample yet).
        self._run_first_ns: int | None = None
        self._run_last_ns: int | None = None
        #: IRU delta angles, rad body
        self._deltas = _Series((3, np.float64))
        #: valid SRU fixes: q J2000 → body, 1σ rad body
        self._fixes = _Series((4, np.float64), (3, np.float64))
        self._pending: list[_Pending] = []
        self._last_end_ns = -(2**62)
        self._unended_count = 0
        self.finished: list[SuspendProduct] = []
        self.latest_ns = -(2**62)
        self._pruned_ns = -(2**62)  # latest_ns at the last prune
        #: newest stamp seen per input stream: history, IRU, SRU
        self._stream_ns = [-(2**62)] * 3
        #: IRU samples left out as damaged (NaN, inf, more than 1 rad in one sample).
        self.dropped_iru = 0

    # ------------------------------------------------------------------ inputs
    def add_history(self, stamp_ns: int, attitude: ArrayLike, gyro_only: bool) -> None:
        """One sample of the history being corrected (onboard or EKF), in stamp order."""
        stamp_ns = int(stamp_ns)
        last = self._hist.last_ns
        if last is not None and stamp_ns <= last:
            return
        gyro = bool(gyro_only)
        if gyro:
            if not (last is not None and self._hist.col(1)[-1]):
                self._run_first_ns = stamp_ns  # a new gyro-only run starts here
            self._run_last_ns = stamp_ns
        self._hist.append(stamp_ns, frames.normalize(attitude), gyro)
        self.latest_ns = max(self.latest_ns, stamp_ns)
        self._stream_ns[0] = max(self._stream_ns[0], stamp_ns)

    def add_iru(self, stamp_ns: ArrayLike, delta_angle: ArrayLike) -> None:
        """IRU samples (end of interval stamps, body delta angles), in stamp order."""
        t = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        d = np.asarray(delta_angle, dtype=np.float64).reshape(-1, 3)
        if d.shape[0] != t.shape[0]:
            raise SampleRejected(f"{t.shape[0]} IRU stamps but {d.shape[0]} delta angles")
        if not t.size:
            return
        last = self._deltas.last_ns
        after = last is None or int(t[0]) > last
        rising = t.size < 2 or bool((t[1:] > t[:-1]).all())
        if after and rising and bool(np.abs(d).max() <= 1.0):
            self._deltas.extend(t, d)  # the usual packet: in order and sound
            newest = int(t[-1])
            self.latest_ns = max(self.latest_ns, newest)
            self._stream_ns[1] = max(self._stream_ns[1], newest)
            return
        sound: NDArray[np.bool_] = np.asarray((np.abs(d) <= 1.0).all(axis=1))  # NaN/inf/huge
        if rising and after:
            self.dropped_iru += int(t.size - sound.sum())  # in order: only damage drops
            self._deltas.extend(t[sound], d[sound])
        else:
            for ti, di, ok in zip(t.tolist(), d, sound, strict=True):
                last = self._deltas.last_ns
                if last is not None and ti <= last:
                    continue
                if not ok:
                    self.dropped_iru += 1
                    continue
                self._deltas.append(int(ti), di)
        if t.size:
            self.latest_ns = max(self.latest_ns, int(t[-1]))
            self._stream_ns[1] = max(self._stream_ns[1], int(t[-1]))

    def add_fix(self, stamp_ns: int, valid: bool, attitude: ArrayLike, sigma: ArrayLike) -> None:
        """An SRU output; only valid fixes are kept (sigma: (3,) 1σ body, rad)."""
        self.latest_ns = max(self.latest_ns, int(stamp_ns))
        self._stream_ns[2] = max(self._stream_ns[2], int(stamp_ns))
        s = np.asarray(sigma, dtype=np.float64).reshape(-1)
        if not valid or not (s.shape == (3,) and (s > 0.0).all() and (s <= 1.0).all()):
            return  # a status message, or a fix whose sigma is damaged (0, NaN, huge)
        self._fixes.append(int(stamp_ns), frames.normalize(attitude), s)

    def add_event(
        self, suspend_id: str, start_ns: int, end_ns: int, fix_attitude: ArrayLike
    ) -> None:
        """A reacquisition: the suspend [start, end] ended with the fix at ``end``."""
        if any(p.suspend_id == suspend_id and p.end_ns == end_ns for p in self._pending):
            return
        self._pending.append(
            _Pending(str(suspend_id), int(start_ns), int(end_ns), frames.normalize(fix_attitude))
        )

    # ------------------------------------------------------------------ outputs
    def advance(self, now_ns: int | None = None) -> list[SuspendProduct]:
        """Finish suspends whose fix window has passed.

        Args:
            now_ns: data time; by default the time every input stream (history, IRU, SRU)
                has reached, so the result never depends on which stream arrived first.
        """
        if not self._pending and self.latest_ns - self._pruned_ns < _PRUNE_EVERY_NS:
            return []  # nothing to finish, and the data held grew by less than a prune step
        now = min(self._stream_ns) if now_ns is None else int(now_ns)
        window = int(self.config.reacq_window * NS_PER_S)
        done = [p for p in self._pending if now >= p.end_ns + window]
        out = [self._finish(p) for p in sorted(done, key=lambda p: p.end_ns)]
        self._pending = [p for p in self._pending if p not in done]
        if done or self.latest_ns - self._pruned_ns >= _PRUNE_EVERY_NS:
            self._prune()
            self._pruned_ns = self.latest_ns
        return [o for o in out if o is not None]

    def flush(self) -> list[SuspendProduct]:
        """Finish everything: pending suspends with the fixes so far, and an unended one."""
        out = [self._finish(p) for p in sorted(self._pending, key=lambda p: p.end_ns)]
        self._pending = []
        products = [o for o in out if o is not None]
        unended = self._unended()
        if unended is not None:
            products.append(unended)
        return products

    def joint_products(self) -> list[SuspendProduct]:
        """Joint fit of every finished, ended suspend (shared gyro parameters)."""
        ended = [p for p in self.finished if p.fit.reacq is not None and p.fit.suspend_ended]
        if len(ended) < 2:
            return []
        reacqs = [p.fit.reacq for p in ended if p.fit.reacq is not None]
        fits = fit_joint([p.model for p in ended], reacqs, self.config)
        out = []
        for p, f in zip(ended, fits, strict=True):
            cor = correct(p.model, f, self.config)
            out.append(SuspendProduct(f, cor, summarize(f, cor, self.config), p.model))
        return out

    # ------------------------------------------------------------------ checkpoint
    def export_state(
        self, after_ns: Sequence[int] | None = None
    ) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        """The pipeline's state for a checkpoint (finished products are not part of it).

        Args:
            after_ns: newest stamps (history, IRU, SRU) of a previous export: only samples
                stamped after them are returned (an increment to append to it).

        Returns:
            JSON-able scalars (pending suspends, the held span's first stamps, counters;
            stamps UTC POSIX ns) and arrays (history q J2000→body, IRU delta angles rad
            body, fixes with 1σ rad).
        """
        lo = [-(2**63)] * 3 if after_ns is None else [int(v) for v in after_ns]
        arrays: dict[str, NDArray[Any]] = {}
        for (name, series, keys), low in zip(self._streams(), lo, strict=True):
            k = series.search(low, "right") if after_ns is not None else 0
            arrays[name] = series.t[k:].copy()
            for c, key in enumerate(keys):
                arrays[key] = series.col(c)[k:].astype(np.float64)
        meta: dict[str, Any] = {
            "pending": [
                [p.suspend_id, p.start_ns, p.end_ns, [float(x) for x in p.fix_attitude]]
                for p in self._pending
            ],
            "front_ns": [series.first_ns for _, series, _ in self._streams()],
            "newest_ns": [
                low if series.last_ns is None else series.last_ns
                for (_, series, _), low in zip(self._streams(), lo, strict=True)
            ],
            "run_first_ns": self._run_first_ns,
            "run_last_ns": self._run_last_ns,
            "last_end_ns": self._last_end_ns,
            "unended_count": self._unended_count,
            "latest_ns": self.latest_ns,
            "stream_ns": list(self._stream_ns),
            "dropped_iru": self.dropped_iru,
        }
        return meta, arrays

    def import_state(self, meta: dict[str, Any], arrays: dict[str, NDArray[Any]]) -> None:
        """Restore from :meth:`export_state` output (a full export, or a full one followed
        by increments, concatenated); samples older than the held span are dropped.

        Raises:
            ConfigError: when the state is incomplete or its arrays disagree in length.
        """
        try:
            front = meta["front_ns"]
            for (tname, series, keys), first in zip(self._streams(), front, strict=True):
                t = np.asarray(arrays[tname], dtype=np.int64).reshape(-1)
                sel = t >= (first if first is not None else np.iinfo(np.int64).max)
                cols = []
                for key in keys:
                    v = np.asarray(arrays[key])
                    if v.shape[0] != t.shape[0]:
                        raise ConfigError(f"reacquisition state: {key} has {v.shape[0]} rows")
                    cols.append(v[sel])
                series.replace(t[sel], *cols)
            self._pending = [
                _Pending(str(i), int(a), int(b), np.asarray(q, dtype=np.float64))
                for i, a, b, q in meta["pending"]
            ]
            self._run_first_ns = meta["run_first_ns"]
            self._run_last_ns = meta["run_last_ns"]
            self._last_end_ns = int(meta["last_end_ns"])
            self._unended_count = int(meta["unended_count"])
            self.latest_ns = int(meta["latest_ns"])
            self._stream_ns = [int(v) for v in meta["stream_ns"]]
            self.dropped_iru = int(meta["dropped_iru"])
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ConfigError(f"reacquisition state does not fit: {exc!r}") from exc

    # ------------------------------------------------------------------ internals
    def _streams(self) -> tuple[tuple[str, _Series, tuple[str, ...]], ...]:
        """Each input held, with the checkpoint's names of its stamps and columns."""
        return (
            ("hist_t", self._hist, ("hist_q", "hist_gyro")),
            ("iru_t", self._deltas, ("iru_d",)),
            ("fix_t", self._fixes, ("fix_q", "fix_s")),
        )

    def _history(self, start_ns: int, end_ns: int) -> tuple[IntArray, Array]:
        t = self._hist.t
        if t.size == 0:
            return t.copy(), np.zeros((0, 4))
        q = self._hist.col(0)
        g = self._hist.col(1)
        sel = (t >= start_ns) & (t <= end_ns) & g
        # The last sample at or before the start anchors the correction's identity.
        before = np.flatnonzero(t <= start_ns)
        if before.size and not sel[before[-1]]:
            sel[before[-1]] = True
        return t[sel], q[sel]

    def _iru(self) -> tuple[IntArray, Array]:
        return self._deltas.t.copy(), self._deltas.col(0).copy()

    def _extend_to(self, t: IntArray, q: Array, end_ns: int) -> tuple[IntArray, Array]:
        """Propagate the history's last sample to ``end_ns`` with the gyro if it stops short."""
        if t.size == 0 or t[-1] >= end_ns:
            return t, q
        it, idl = self._iru()
        if it.size < 2 or it[0] > t[-1] or it[-1] < end_ns:
            return t, q
        d = gyro_rotation(it, idl, int(t[-1]), np.array([end_ns]))[0]
        q_end = frames.normalize(frames.multiply(d, q[-1]))
        return np.append(t, end_ns), np.vstack((q, q_end))

    def _finish(self, p: _Pending) -> SuspendProduct | None:
        t, q = self._history(p.start_ns, p.end_ns)
        t, q = self._extend_to(t, q, p.end_ns)
        if t.size < 2:
            return None
        hist = SuspendHistory(p.suspend_id, t, q, ended=True)
        ft = self._fixes.t
        window = int(self.config.reacq_window * NS_PER_S)
        sel = (ft >= p.end_ns) & (ft <= p.end_ns + window)
        it, idl = self._iru()
        ref = int(t[-1])
        if np.any(sel):
            meas = estimate_reacquisition(
                ref,
                q[-1],
                ft[sel],
                self._fixes.col(0)[sel],
                self._fixes.col(1)[sel],
                it,
                idl,
                self.config,
                bias=propagation_bias(t, q, it, idl),
            )
        else:  # no fix kept: the event's own fix, with a nominal SRU-class noise
            theta = frames.attitude_error(p.fix_attitude, q[-1])
            meas = ReacqMeasurement(ref, theta, np.diag([72e-6, 18e-6, 18e-6]) ** 2)
        model = build_model(hist, self.config.n_gyro, self.config.scale_factor_mean)
        fit = fit_suspend(model, meas, self.config)
        cor = correct(model, fit, self.config)
        product = SuspendProduct(fit, cor, summarize(fit, cor, self.config), model)
        self.finished.append(product)
        self._last_end_ns = max(self._last_end_ns, p.end_ns)
        return product

    def _unended(self) -> SuspendProduct | None:
        """The gyro-only run after the last reacquisition, if any: prior-only correction."""
        t = self._hist.t
        if t.size == 0:
            return None
        g = self._hist.col(1)
        after = t > self._last_end_ns
        if not (g[-1] and after[-1]):
            return None
        # Start of the last contiguous gyro-only run.
        star = np.flatnonzero(~g)
        first = int(star[-1]) if star.size else 0
        q = self._hist.col(0)[first:].copy()
        t = t[first:].copy()
        if t.size < 2:
            return None
        self._unended_count += 1
        hist = SuspendHistory(f"unended-{self._unended_count}", t, q, ended=False)
        model = build_model(hist, self.config.n_gyro, self.config.scale_factor_mean)
        fit = fit_suspend(model, None, self.config)
        cor = correct(model, fit, self.config)
        return SuspendProduct(fit, cor, summarize(fit, cor, self.config), model)

    def _prune(self) -> None:
        """Forget data no pending or future suspend needs (keeps memory bounded)."""
        if self._pending:
            keep_from = min(p.start_ns for p in self._pending)
        else:
            h = self._hist
            retain = int(3600 * NS_PER_S)
            # Keep the last gyro-only run (and the sample before it) while it is running or
            # ended less than an hour of data ago: its reacquisition event comes from
            # another node and may arrive after later history samples. Pruning drops from
            # the front, so the run's last sample is still held iff t[0] <= its stamp, and
            # the run's first held sample is the first stamp >= the run's first stamp.
            last = self._run_last_ns
            first = h.first_ns
            recent = (
                last is not None
                and first is not None
                and first <= last
                and self.latest_ns - last < retain
            )
            if recent:
                assert self._run_first_ns is not None and first is not None
                k = h.search(self._run_first_ns)
                keep_from = int(h.t[k - 1]) if k > 0 else first
            else:
                keep_from = self.latest_ns
            keep_from = min(keep_from, self.latest_ns - retain)
        margin = int(10 * NS_PER_S)
        cut = keep_from - margin
        for _, series, _ in self._streams():
            series.drop_before(cut)
