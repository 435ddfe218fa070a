"""Multiplicative EKF: IRU propagation, SRU updates, gyro bias and calibration states.

Cassini's onboard estimator rebuilt on the ground (Burk 2017 §II–III, eq. 1–2).

Convention (see :mod:`gnc_replay.core.frames`): the reference attitude ``q`` (x, y, z, w)
maps J2000 to body; the true attitude is ``q_true = q(δθ) ⊗ q``, so the attitude error
state δθ (body, rad) is :func:`frames.attitude_error` ``(q_true, q)``. The error state is

* 6 states: ``[δθ_x, δθ_y, δθ_z, δb_x, δb_y, δb_z]`` (rad, rad/s), δb = b_true − b_est;
* 15 states (calibration): then ``δε_x, δε_y, δε_z`` and ``δθ_xy, δθ_xz, δθ_yx, δθ_yz,
  δθ_zx, δθ_zy`` (dimensionless) of Burk eq. 2:
  ``ω_meas = (I + diag(ε) + M(θ)) ω_true + b + noise``.

Propagation uses the IRU delta angles φ (body, rad) corrected as
``φ̂ = (I + diag(ε) + M)⁻¹ (φ − b Δt)`` and the exact rotation-vector exponential
``q ← q(−φ̂) ⊗ q`` per sample (vectorized with :func:`frames.integrate`). The error
dynamics ``δθ̇ = −[ω×] δθ + δb + J(ω) δc + n`` are discretized per sample and composed over
each run of samples in closed form (the per-sample transition is the attitude step itself,
so the composite is built from the attitude history with a handful of vectorized passes);
filterpy's Joseph-form ``update`` and the products of its ``predict`` (ΦPΦᵀ + Q, written out
without its state and control terms) do the covariance algebra, the quaternion reset after
each update is ours.

In the 6-state filter the scale-factor and misalignment errors are not states, so their
effect is added as process noise that grows with the rotation since the last fix: per body
axis ``V_i = σ_ε² A_i² + σ_m² Σ_{j≠i} A_j²`` where ``A`` is the accumulated ``|φ|`` per axis
— the increment per sample is ∝ |ω| Δt, and the total is the honest variance of
``ε Θ`` after a rotation Θ.

IRU samples and SRU fixes are merged in stamp order through a buffer with a watermark
``max(last fix stamp, last IRU stamp − merge_latency)``, so the result does not depend on
arrival order within the latency. The first valid fix after a SID suspend is the
reacquisition measurement: it is reported (θ_reacq with covariance, suspend start, end,
duration) and the attitude is re-initialized from it; it is never gated and never updates
the bias.
"""

from __future__ import annotations

import bisect
import itertools
import math
import operator
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from enum import IntEnum
from typing import Any

import numpy as np
from filterpy.kalman import update as kf_update
from numpy.typing import NDArray
from scipy.stats import chi2

from gnc_replay.core import frames
from gnc_replay.core import telemetry as tm
from gnc_replay.errors import ConfigError, SampleRejected

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

NS = tm.NS_PER_S

#: Order of the misalignment states (Burk eq. 2 off-diagonal terms, row then column).
MISALIGNMENT_ORDER = ("th_xy", "th_xz", "th_yx", "th_yz", "th_zx", "th_zy")
_MIS_INDEX = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))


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


@dataclass(frozen=True)
class Estimate:
    """Filter output at one IRU sample time.

    Attributes:
        stamp_ns: sample time, UTC POSIX ns.
        quaternion: (4,) J2000 → body.
        rate: (3,) corrected body rate, rad/s.
        bias: (3,) rate-bias estimate, rad/s, body.
        scale_factor: (3,) scale-factor errors applied (estimated in calibration mode).
        misalignment: (6,) misalignments applied, rad, order :data:`MISALIGNMENT_ORDER`.
        n_states: 6 or 15.
        covariance: (n, n) error-state covariance (rad², (rad/s)², ...).
        mode: star-aided or gyro-only.
        time_since_fix: s since the last accepted fix (inf before any).
    """

    stamp_ns: int
    quaternion: Array
    rate: Array
    bias: Array
    scale_factor: Array
    misalignment: Array
    n_states: int
    covariance: Array
    mode: FilterMode
    time_since_fix: float


@dataclass(frozen=True)
class Reacquisition:
    """The first valid fix after a SID suspend (Burk Table 1 "correction").

    Attributes:
        suspend_id: "suspend-<k>" counted from the filter's start.
        suspend_start_ns: first suspended SRU status (or the last fix before a long gap).
        suspend_end_ns: the reacquisition fix time.
        duration_s: end − start, s.
        error_body: (3,) θ_reacq, body, rad: ``q_fix = q(θ) ⊗ q_gyro``.
        covariance: (3, 3) gyro-only attitude covariance plus fix covariance, rad².
        gyro_covariance: (3, 3) the gyro-only part alone, rad².
        gyro_only_quaternion: (4,) propagated attitude at the fix time, before the reset.
        fix_quaternion: (4,) the fix.
        bias: (3,) bias estimate used through the suspend, rad/s (unchanged by the reset).
    """

    suspend_id: str
    suspend_start_ns: int
    suspend_end_ns: int
    duration_s: float
    error_body: Array
    covariance: Array
    gyro_covariance: Array
    gyro_only_quaternion: Array
    fix_quaternion: Array
    bias: Array


@dataclass(frozen=True)
class BadInput:
    """A rejected or bridged input.

    Attributes:
        stamp_ns: stamp of the offending sample (or when it was seen), UTC POSIX ns.
        kind: short key, e.g. "iru_nonfinite", "iru_gap", "fix_future".
        detail: what was wrong and what was done.
        count: samples concerned.
    """

    stamp_ns: int
    kind: str
    detail: str
    count: int = 1


@dataclass(frozen=True)
class FixUpdate:
    """Outcome of one valid fix.

    Attributes:
        stamp_ns: fix time.
        residual: (3,) attitude residual before the update, body, rad.
        mahalanobis2: squared Mahalanobis distance of the residual (3 dof).
        accepted: used in an update (False: gated out).
        kind: "update", "gated", "initialize", "reacquisition" or "reinitialize".
    """

    stamp_ns: int
    residual: Array
    mahalanobis2: float
    accepted: bool
    kind: str


@dataclass(frozen=True)
class Reset:
    """The filter was reset (state cleared or re-initialized).

    Attributes:
        stamp_ns: stamp that caused it.
        reason: human-readable cause.
    """

    stamp_ns: int
    reason: str


@dataclass(frozen=True)
class StepResult:
    """Everything one call produced, in stamp order within each kind."""

    estimates: tuple[Estimate, ...] = ()
    reacquisitions: tuple[Reacquisition, ...] = ()
    updates: tuple[FixUpdate, ...] = ()
    bad_inputs: tuple[BadInput, ...] = ()
    resets: tuple[Reset, ...] = ()

    def __add__(self, other: StepResult) -> StepResult:
        return StepResult(
            self.estimates + other.estimates,
            self.reacquisitions + other.reacquisitions,
            self.updates + other.updates,
            self.bad_inputs + other.bad_inputs,
            self.resets + other.resets,
        )


@dataclass
class _Out:
    estimates: list[Estimate] = field(default_factory=list)
    reacquisitions: list[Reacquisition] = field(default_factory=list)
    updates: list[FixUpdate] = field(default_factory=list)
    bad_inputs: list[BadInput] = field(default_factory=list)
    resets: list[Reset] = field(default_factory=list)

    def freeze(self) -> StepResult:
        return StepResult(
            tuple(self.estimates),
            tuple(self.reacquisitions),
            tuple(self.updates),
            tuple(self.bad_inputs),
            tuple(self.resets),
        )


_I3 = np.eye(3)
_I3.setflags(write=False)
_EV_MODE = 0
_EV_FIX = 1


def calibration_matrix(scale_factor: Array, misalignment: Array) -> Array:
    """``I + diag(ε) + M(θ)`` of Burk eq. 2 (true body rate → measured)."""
    m = np.eye(3) + np.diag(scale_factor)
    for k, (i, j) in enumerate(_MIS_INDEX):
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


class Mekf:
    """The filter. Feed IRU packets and SRU fixes in any order (within the merge latency).

    Example::

        f = Mekf(MekfConfig())
        out = f.add_iru(samples) + f.add_fix(fix) + f.flush()
    """

    def __init__(self, config: MekfConfig | None = None) -> None:
        self.config = config or MekfConfig()
        self.config.validate()
        self._gate2 = float(chi2.ppf(self.config.gate_probability, 3))
        self.counters: dict[str, int] = {}
        self._suspend_count = 0
        self.reset_count = 0
        self._clear()
        self.calibration = bool(self.config.calibration)

    # ------------------------------------------------------------------ state
    def _clear(self) -> None:
        cfg = self.config
        self.initialized = False
        self.q = frames.identity()
        self.bias = np.array(cfg.initial_bias, dtype=np.float64)
        self.scale_factor = np.zeros(3)
        self.misalignment = np.zeros(6)
        self._cinv = np.eye(3)
        self._cal_applied = False
        self.P = np.zeros((6, 6))
        self._p_bias = np.eye(3) * cfg.initial_bias_sigma**2
        self._accum = np.zeros(3)  # |φ| per axis since the last fix (6-state SF noise)
        self._since = 0.0  # s of propagation since the last fix (drift noise)
        self._t_proc: int | None = None  # last processed IRU stamp
        self._last_iru: int | None = None  # newest accepted IRU stamp
        self._last_sru: int | None = None  # newest SRU message stamp
        self._last_fix: int | None = None  # last accepted (or init) fix
        self._last_valid_seen: int | None = None
        self._prev_rate = np.zeros(3)
        self._rate = np.zeros(3)
        self._interval = 0.125
        self._pend_t: IntArray = np.zeros(0, dtype=np.int64)
        self._pend_phi: Array = np.zeros((0, 3))
        self._pend_rate: Array = np.zeros((0, 3))
        self._chunks: list[tuple[IntArray, Array, Array]] = []  # not yet in _pend_*
        self._events: list[tuple[int, int, int, Any]] = []
        self._ev_order = 0
        self._in_suspend = False
        self._suspend_start: int | None = None
        self._lost = False
        self._consecutive_rejections = 0
        self._held = False

    @property
    def calibration(self) -> bool:
        """Calibration (15-state) mode."""
        return self._calibration

    @calibration.setter
    def calibration(self, on: bool) -> None:
        self._calibration = bool(on)
        if self.initialized:
            self._resize()
        else:
            self.P = np.zeros((self.n_states, self.n_states))

    @property
    def n_states(self) -> int:
        """6, or 15 in calibration mode."""
        return 15 if self._calibration else 6

    def _resize(self) -> None:
        n = self.n_states
        if self.P.shape[0] == n:
            return
        cfg = self.config
        new = np.zeros((n, n))
        k = min(n, self.P.shape[0])
        new[:k, :k] = self.P[:k, :k]
        if n == 15:
            new[6:9, 6:9] = np.eye(3) * cfg.initial_scale_factor_sigma**2
            new[9:, 9:] = np.eye(6) * cfg.initial_misalignment_sigma**2
        self.P = new

    @property
    def mode(self) -> FilterMode:
        """Star-aided while fixes arrive, gyro-only through suspends and timeouts."""
        if self._in_suspend or self._last_fix is None or self._t_proc is None:
            return FilterMode.GYRO_ONLY
        if (self._t_proc - self._last_fix) / NS > self.config.fix_timeout_s:
            return FilterMode.GYRO_ONLY
        return FilterMode.STAR_AIDED

    @property
    def time_ns(self) -> int | None:
        """Stamp of the last processed IRU sample."""
        return self._t_proc

    @property
    def last_fix_ns(self) -> int | None:
        """Stamp of the last accepted fix."""
        return self._last_fix

    @property
    def pending(self) -> int:
        """IRU samples and fix/mode events waiting in the merge buffer."""
        self._gather()
        return int(self._pend_t.shape[0]) + len(self._events)

    def _gather(self) -> None:
        """Append the packets buffered since the last call to the merge buffer arrays."""
        if not self._chunks:
            return
        ts, phis, rates = zip(*self._chunks, strict=True)
        self._chunks = []
        self._pend_t = np.concatenate((self._pend_t, *ts))
        self._pend_phi = np.concatenate((self._pend_phi, *phis))
        self._pend_rate = np.concatenate((self._pend_rate, *rates))

    def _count(self, out: _Out, kind: str, stamp: int, detail: str, n: int = 1) -> None:
        self.counters[kind] = self.counters.get(kind, 0) + n
        out.bad_inputs.append(BadInput(int(stamp), kind, detail, n))

    def reset(self, stamp_ns: int, reason: str) -> StepResult:
        """Clear the whole state (attitude, bias, buffers); the next fix initializes.

        Calibration mode and counters survive.
        """
        out = _Out()
        self._reset(out, stamp_ns, reason)
        return out.freeze()

    def _reset(self, out: _Out, stamp_ns: int, reason: str) -> None:
        cal = self._calibration
        self._clear()
        self._calibration = cal
        self.P = np.zeros((self.n_states, self.n_states))
        self.reset_count += 1
        out.resets.append(Reset(int(stamp_ns), reason))

    # ------------------------------------------------------------------ inputs
    def add_iru(self, samples: tm.IruSamples) -> StepResult:
        """Buffer one packet of IRU samples and process what the watermark allows."""
        out = _Out()
        self._add_iru(out, samples)
        self._advance(out, final=False)
        return out.freeze()

    def _add_iru(self, out: _Out, s: tm.IruSamples) -> None:
        t = np.asarray(s.stamp_ns, dtype=np.int64)
        if t.shape[0] == 0:
            return
        rate = np.asarray(s.rate, dtype=np.float64).reshape(-1, 3)
        phi = np.asarray(s.delta_angle, dtype=np.float64).reshape(-1, 3)
        if rate.shape[0] != t.shape[0] or phi.shape[0] != t.shape[0]:
            self._count(out, "iru_malformed", int(t[-1]), "rate/delta-angle lengths", len(t))
            return
        if math.isfinite(s.sample_interval) and s.sample_interval > 0.0:
            self._interval = float(s.sample_interval)
        jump = self.config.time_jump_s * NS
        if self._last_iru is not None and int(t[0]) < self._last_iru - jump:
            self._reset(
                out,
                int(t[0]),
                f"IRU time jumped backwards by {(self._last_iru - int(t[0])) / NS:.3f} s",
            )
        limit = self.config.max_rate
        # abs, max and a comparison raise no floating-point warning on NaN or inf
        clean = bool(np.abs(rate).max() <= limit) and bool(
            np.abs(phi).max() <= limit * 2.0 * self._interval
        )  # False for NaN too
        floor = self._last_iru if self._last_iru is not None else np.iinfo(np.int64).min
        stamps = t.tolist()
        if clean and stamps[0] > floor and all(map(operator.lt, stamps, stamps[1:])):
            # the usual packet: plausible, finite and after the previous one (the masks
            # below would keep every sample)
            self._last_iru = stamps[-1]
            self._chunks.append((t, phi, rate))
            return
        good = (
            np.ones(len(t), dtype=bool)
            if clean
            else (np.isfinite(rate).all(axis=1) & np.isfinite(phi).all(axis=1))
        )
        if not good.all():
            bad = int((~good).sum())
            self._count(
                out,
                "iru_nonfinite",
                int(t[~good][0]),
                f"{bad} IRU sample(s) with NaN/inf rate or delta angle dropped (gap bridged)",
                bad,
            )
            t, rate, phi = t[good], rate[good], phi[good]
        fast: NDArray[np.bool_] = np.zeros(len(t), dtype=bool)
        if not clean:
            with np.errstate(over="ignore", invalid="ignore"):
                fast = np.asarray(
                    (np.abs(rate) > limit).any(axis=1)
                    | (np.abs(phi) > limit * 2.0 * self._interval).any(axis=1),
                    dtype=bool,
                )
        if fast.any():
            bad = int(fast.sum())
            self._count(
                out,
                "iru_implausible",
                int(t[fast][0]),
                f"{bad} IRU sample(s) beyond {limit} rad/s dropped (gap bridged)",
                bad,
            )
            t, rate, phi = t[~fast], rate[~fast], phi[~fast]
        floor = self._last_iru if self._last_iru is not None else np.iinfo(np.int64).min
        running = np.maximum.accumulate(np.concatenate(([floor], t[:-1]))) if len(t) else t
        order_ok = t > running
        if not order_ok.all():
            bad = int((~order_ok).sum())
            self._count(
                out,
                "iru_out_of_order",
                int(t[~order_ok][0]),
                f"{bad} IRU sample(s) not after the previous one dropped",
                bad,
            )
            t, rate, phi = t[order_ok], rate[order_ok], phi[order_ok]
        if not len(t):
            return
        self._last_iru = int(t[-1])
        self._chunks.append((t, phi, rate))

    def add_fix(self, fix: tm.SruFix) -> StepResult:
        """Buffer one SRU output (fix or suspend status) and process what is ready."""
        out = _Out()
        self._add_fix(out, fix)
        self._advance(out, final=False)
        return out.freeze()

    def _add_fix(self, out: _Out, fix: tm.SruFix) -> None:
        stamp = int(fix.stamp_ns)
        cfg = self.config
        if self._last_sru is not None and stamp < self._last_sru - cfg.time_jump_s * NS:
            self._reset(
                out, stamp, f"SRU time jumped backwards by {(self._last_sru - stamp) / NS:.3f} s"
            )
        if self._last_sru is not None and stamp <= self._last_sru:
            self._count(out, "fix_out_of_order", stamp, "SRU stamp not after the previous one")
            return
        if self._t_proc is not None and stamp < self._t_proc:
            self._count(
                out,
                "fix_late",
                stamp,
                f"fix {(self._t_proc - stamp) / NS:.3f} s behind the processed IRU time",
            )
            return
        if self._last_iru is not None and stamp > self._last_iru + cfg.max_fix_lead_s * NS:
            self._count(
                out,
                "fix_future",
                stamp,
                f"fix {(stamp - self._last_iru) / NS:.3f} s ahead of the newest IRU sample",
            )
            return
        q = np.asarray(fix.quaternion, dtype=np.float64)
        sigma = np.asarray(fix.sigma, dtype=np.float64)
        if fix.valid:
            try:
                with np.errstate(over="ignore", invalid="ignore"):
                    q = tm.check_unit_quaternion(q, f"fix at {stamp}")
            except SampleRejected as exc:
                self._count(out, "fix_quaternion", stamp, str(exc))
                return
            if sigma.shape != (3,) or not (np.isfinite(sigma).all() and (sigma > 0).all()):
                self._count(out, "fix_sigma", stamp, f"fix sigma {sigma.tolist()} rejected")
                return
        self._last_sru = stamp
        if fix.valid:  # a status message's attitude and sigma are never used
            fix = replace(fix, quaternion=q, sigma=sigma)
        self._push_event(stamp, _EV_FIX, fix)

    def set_calibration(self, on: bool, stamp_ns: int | None = None) -> StepResult:
        """Switch calibration (15-state) mode at ``stamp_ns`` (now when None)."""
        out = _Out()
        if stamp_ns is None or (self._t_proc is not None and stamp_ns <= self._t_proc):
            self.calibration = on
        else:
            self._push_event(int(stamp_ns), _EV_MODE, bool(on))
            self._advance(out, final=False)
        return out.freeze()

    def _push_event(self, stamp: int, kind: int, payload: Any) -> None:
        self._ev_order += 1
        bisect.insort(self._events, (stamp, kind, self._ev_order, payload))

    def flush(self) -> StepResult:
        """Process everything buffered (end of data)."""
        out = _Out()
        self._advance(out, final=True)
        return out.freeze()

    def run(self, iru: tm.IruSamples, fixes: list[tm.SruFix]) -> StepResult:
        """Offline: feed a whole IRU history and its fixes in stamp order, then flush."""
        out = _Out()
        stamps = np.asarray(iru.stamp_ns, dtype=np.int64)
        start = 0
        for fix in sorted(fixes, key=lambda f: f.stamp_ns):
            stop = int(np.searchsorted(stamps, fix.stamp_ns, side="right")) + 1
            if stop > start:
                self._add_iru(out, _slice(iru, start, stop))
                start = stop
            self._add_fix(out, fix)
            self._advance(out, final=False)
        if start < len(stamps):
            self._add_iru(out, _slice(iru, start, len(stamps)))
        self._advance(out, final=True)
        return out.freeze()

    # ------------------------------------------------------------------ merge
    def _advance(self, out: _Out, final: bool) -> None:
        cfg = self.config
        while self._events:
            stamp = self._events[0][0]
            if not final and (self._last_iru is None or self._last_iru < stamp):
                break  # wait for the IRU sample at or after the event
            payload = self._events[0][3]
            if (
                self._events[0][1] == _EV_FIX
                and not payload.valid
                and (self._in_suspend or payload.state != tm.SidState.SUSPENDED)
            ):
                self._events.pop(0)  # a status that changes nothing: no need to split here
                continue
            self._process_until(out, stamp, hold=True)
            _, kind, _, payload = self._events.pop(0)
            if kind == _EV_MODE:
                self.calibration = bool(payload)
            else:
                self._apply_fix(out, payload)
            if self._held and not (self._events and self._events[0][0] == stamp):
                # the estimate at the event's own sample includes the event
                self._held = False
                if self.initialized:
                    out.estimates.append(self._estimate())
        if final:
            limit = np.iinfo(np.int64).max
        else:
            if self._last_iru is None:
                return
            limit = self._last_iru - int(cfg.merge_latency_s * NS)
            if self._last_sru is not None:
                limit = max(limit, self._last_sru)
            if self._events:
                limit = min(limit, self._events[0][0])
            done = self._t_proc if self._t_proc is not None else limit
            if limit - done < cfg.batch_s * NS:
                return  # too little pending for a batch: wait for more
        self._process_until(out, limit)

    def _process_until(self, out: _Out, limit: int, hold: bool = False) -> None:
        """Propagate through every pending sample stamped ≤ ``limit``.

        With ``hold``, an estimate due at a sample stamped exactly ``limit`` is held back
        (``self._held``) for the caller to emit after the event at that stamp.
        """
        self._gather()
        n = int(np.searchsorted(self._pend_t, limit, side="right"))
        if n == 0:
            return
        t, phi, rate = self._pend_t[:n], self._pend_phi[:n], self._pend_rate[:n]
        self._pend_t, self._pend_phi, self._pend_rate = (
            self._pend_t[n:],
            self._pend_phi[n:],
            self._pend_rate[n:],
        )
        prev = self._t_proc if self._t_proc is not None else int(t[0]) - int(self._interval * NS)
        dt_ns = np.diff(np.concatenate(([prev], t)))
        nominal_ns = round(self._interval * NS)
        cuts = set()
        # gaps: bridge with the mean rate of the samples on either side
        gap_idx = np.flatnonzero(dt_ns > 1.5 * nominal_ns)
        extra: Array | None = np.zeros((n, 3)) if gap_idx.size else None
        bridge_var: Array | None = np.zeros(n) if gap_idx.size else None
        lost_at: list[int] = []
        for i in gap_idx:
            assert extra is not None and bridge_var is not None
            missing_s = (int(dt_ns[i]) - nominal_ns) / NS
            before = rate[i - 1] if i > 0 else self._prev_rate
            mean_rate = 0.5 * (before + rate[i])
            missing_n = round(missing_s / self._interval)
            if missing_s > self.config.max_bridge_s:
                lost_at.append(int(i))
                self._count(
                    out,
                    "iru_gap",
                    int(t[i]),
                    f"IRU gap of {missing_s:.3f} s ({missing_n} samples) too long to bridge: "
                    "attitude lost until the next fix",
                    missing_n,
                )
                continue
            extra[i] = mean_rate * missing_s
            bridge_var[i] = (0.5 * float(np.linalg.norm(rate[i] - before)) * missing_s) ** 2
            self.counters["iru_gap_samples"] = self.counters.get("iru_gap_samples", 0) + missing_n
            if missing_n > self.config.max_gap_samples:
                self._count(
                    out,
                    "iru_gap",
                    int(t[i]),
                    f"IRU gap of {missing_s:.3f} s ({missing_n} samples) bridged at mean rate",
                    missing_n,
                )
        cuts.update(lost_at)
        # output grid
        out_ns = round(self.config.output_interval_s * NS)
        emit = np.zeros(n, dtype=bool)
        if out_ns <= 0:
            emit[:] = True
        else:
            grid = t // out_ns
            prev_grid = np.concatenate(([prev // out_ns], grid[:-1]))
            emit = grid != prev_grid
        ends = sorted({int(i) + 1 for i in np.flatnonzero(emit)} | {n})
        starts = sorted(cuts)
        bounds = sorted(set(ends) | set(starts) | {0})
        segments = list(itertools.pairwise(bounds))
        phi_all = phi if extra is None else phi + extra
        dt_all = dt_ns / NS
        g = 0
        while g < len(segments):
            if segments[g][0] in lost_at:
                self._lost = True
                self.initialized = False
            j = g + 1  # a group: segments up to the next cut, propagated in one pass
            while j < len(segments) and segments[j][0] not in lost_at:
                j += 1
            group = segments[g:j]
            g = j
            if self.initialized and self.n_states == 6 and len(group) > 1:
                done: Iterator[int] = self._propagate_segments(
                    t, phi_all, rate, dt_all, bridge_var, group
                )
            else:
                done = self._propagate_each(t, phi_all, rate, dt_all, bridge_var, group)
            for b in done:
                if emit[b - 1] and self.initialized:
                    if hold and b == n and int(t[b - 1]) == limit:
                        self._held = True
                    else:
                        out.estimates.append(self._estimate())

    def _propagate_each(
        self,
        t: IntArray,
        phi: Array,
        rate: Array,
        dt: Array,
        bvar: Array | None,
        group: list[tuple[int, int]],
    ) -> Iterator[int]:
        """Propagate segment by segment; yield each segment's end index."""
        for a, b in group:
            self._propagate(
                t[a:b], phi[a:b], rate[a:b], dt[a:b], None if bvar is None else bvar[a:b]
            )
            yield b

    def _propagate_segments(
        self,
        t: IntArray,
        phi_m: Array,
        rate: Array,
        dt: Array,
        bvar: Array | None,
        group: list[tuple[int, int]],
    ) -> Iterator[int]:
        """:meth:`_propagate` over consecutive segments in one vectorized pass (6 states).

        The attitude chain and every per-sample term are computed once for the whole
        group; per segment only the sums are taken (``np.add.reduceat``) and the
        covariance stepped, so the state after each segment (yielded as its end index) is
        what :meth:`_propagate` would leave, to rounding.
        """
        lo, hi = group[0][0], group[-1][1]
        starts = np.array([a - lo for a, _ in group])
        stops = np.array([b - lo for _, b in group])
        t, phi_m, rate, dt = t[lo:hi], phi_m[lo:hi], rate[lo:hi], dt[lo:hi]
        cfg = self.config
        bias = self.bias
        raw = phi_m - np.outer(dt, bias)
        phi = raw @ self._cinv.T if self._cal_applied else raw
        qs = _chain(self.q, phi)
        rot = _to_matrix(qs)  # (K+1, 3, 3); rot[k + 1] after sample k
        after_t = rot[1:].transpose(0, 2, 1)  # R_{k+1}^T
        bias_sums = np.add.reduceat(after_t * dt[:, None, None], starts, axis=0)
        totals = np.add.reduceat(dt, starts)
        sf2, mis2 = cfg.scale_factor_sigma**2, cfg.misalignment_sigma**2
        var_sums: Array | None = None
        if sf2 > 0.0 or mis2 > 0.0:
            acc = self._accum + np.cumsum(np.abs(phi), axis=0)
            acc_prev = np.concatenate((self._accum[None, :], acc[:-1]), axis=0)
            d = acc**2 - acc_prev**2
            var = sf2 * d + mis2 * (d.sum(axis=1, keepdims=True) - d)
            # Σ_k M_k diag(var_k) M_kᵀ = R_end (Σ_k R_{k+1}ᵀ diag(var_k) R_{k+1}) R_endᵀ
            var_sums = np.add.reduceat(
                np.einsum("kij,kj,kjl->kil", after_t, var, rot[1:]), starts, axis=0
            )
        d2 = cfg.drift_sigma**2
        tk = self._since + np.cumsum(dt)
        drift_sums = np.add.reduceat(
            d2 * (tk**2 - np.concatenate(([self._since], tk[:-1])) ** 2), starts
        )
        bridge_sums = np.add.reduceat(bvar[lo:hi], starts) if bvar is not None else None
        v2, u2 = cfg.arw**2, cfg.rrw**2
        # The covariance in J2000 attitude coordinates (y = R_endᵀ δθ, bias unchanged):
        # there Φ = [[I, G], [0, I]] with G the bias sums, so the recursion
        # P ← Φ P Φᵀ + Q is three cumulative sums; rotated back per segment.
        r_ends = rot[stops]
        r_ends_t = r_ends.transpose(0, 2, 1)
        iso = v2 * totals + u2 * totals**3 / 3.0 + (drift_sums if d2 > 0.0 else 0.0)
        if bridge_sums is not None:
            iso = iso + bridge_sums
        q_yy = iso[:, None, None] * _I3
        if var_sums is not None:
            q_yy = q_yy + var_sums
        q_yb = (u2 * totals**2 / 2.0)[:, None, None] * r_ends_t
        q_bb = (u2 * totals)[:, None, None] * _I3
        r0 = rot[0]
        p_bb0 = self.P[3:6, 3:6]
        c0 = r0.T @ self.P[0:3, 3:6]
        y0 = r0.T @ self.P[0:3, 0:3] @ r0
        p_bb = p_bb0 + np.cumsum(q_bb, axis=0)
        bb_prev = p_bb - q_bb
        gb = bias_sums @ bb_prev
        dc = gb + q_yb
        c = c0 + np.cumsum(dc, axis=0)
        c_prev = c - dc
        gc = bias_sums @ c_prev.transpose(0, 2, 1)
        y = y0 + np.cumsum(
            gc + gc.transpose(0, 2, 1) + gb @ bias_sums.transpose(0, 2, 1) + q_yy, axis=0
        )
        p_all = np.empty((len(group), 6, 6))
        p_aa = r_ends @ y @ r_ends_t
        p_all[:, 0:3, 0:3] = 0.5 * (p_aa + p_aa.transpose(0, 2, 1))
        p_all[:, 0:3, 3:6] = r_ends @ c
        p_all[:, 3:6, 0:3] = p_all[:, 0:3, 3:6].transpose(0, 2, 1)
        p_all[:, 3:6, 3:6] = 0.5 * (p_bb + p_bb.transpose(0, 2, 1))
        for j, (_, b) in enumerate(group):
            end = int(stops[j])
            if var_sums is not None:
                self._accum = acc[end - 1]
            if d2 > 0.0:
                self._since = float(tk[end - 1])
            self.P = p_all[j]
            self.q = qs[end]
            self._t_proc = int(t[end - 1])
            self._prev_rate = rate[end - 1].copy()
            last = rate[end - 1] - bias
            self._rate = (self._cinv @ last if self._cal_applied else last).astype(np.float64)
            yield b

    def _propagate(
        self, t: IntArray, phi_m: Array, rate: Array, dt: Array, bvar: Array | None
    ) -> None:
        """Propagate attitude and covariance through one run of samples."""
        self._t_proc = int(t[-1])
        self._prev_rate = rate[-1].copy()
        if not self.initialized:
            return
        cfg = self.config
        bias = self.bias
        raw = phi_m - np.outer(dt, bias)
        phi = raw @ self._cinv.T if self._cal_applied else raw
        self._rate = (
            self._cinv @ (rate[-1] - bias) if self._cal_applied else rate[-1] - bias
        ).astype(np.float64)
        qs = _chain(self.q, phi)
        self.q = qs[-1]
        rot = _to_matrix(qs)  # (K+1, 3, 3)
        m = rot[-1] @ rot[1:].transpose(0, 2, 1)  # M_k = R_K R_{k+1}^T
        k = len(t)
        ns = self.n_states
        total = float(dt.sum())
        md = m * dt[:, None, None]
        phi_full = np.eye(ns)
        phi_full[0:3, 0:3] = rot[-1] @ rot[0].T
        phi_full[0:3, 3:6] = md.sum(axis=0)  # Σ M_k Δt_k: bias → attitude
        q_mat = np.zeros((ns, ns))
        v2, u2 = cfg.arw**2, cfg.rrw**2
        # angle and rate random walk: the classical discrete form (Farrenkopf); the rate
        # random walk part is ~1e-20 rad² per packet, so the rotation within it is ignored
        qtt = _I3 * (v2 * total + u2 * total**3 / 3.0)
        if u2 > 0.0:
            q_mat[0:3, 3:6] = _I3 * (u2 * total**2 / 2.0)
            q_mat[3:6, 0:3] = q_mat[0:3, 3:6]
            q_mat[3:6, 3:6] = _I3 * (u2 * total)
        if ns == 15:
            w = phi / dt[:, None]  # corrected rate ≈ true rate
            g = np.zeros((k, 3, 9))
            g[:, 0, 0], g[:, 1, 1], g[:, 2, 2] = w[:, 0], w[:, 1], w[:, 2]
            for col, (i, j) in enumerate(_MIS_INDEX):
                g[:, i, 3 + col] = w[:, j]
            mg = md @ g  # M_k G_k dt_k
            phi_full[0:3, 6:15] = mg.sum(axis=0)
            c2 = cfg.calibration_process_noise**2
            if c2 > 0.0:
                tsum = np.cumsum(mg[::-1], axis=0)[::-1]
                t_after = np.concatenate((tsum[1:], np.zeros((1, 3, 9))), axis=0)
                qtt += c2 * _sum_outer(t_after * np.sqrt(dt)[:, None, None])
                q_mat[0:3, 6:15] = c2 * np.tensordot(dt, t_after, axes=1)
                q_mat[6:15, 0:3] = q_mat[0:3, 6:15].T
                q_mat[6:15, 6:15] = np.eye(9) * (c2 * total)
        else:
            # unmodelled scale factor / misalignment: variance grows with the rotation
            sf2, mis2 = cfg.scale_factor_sigma**2, cfg.misalignment_sigma**2
            if sf2 > 0.0 or mis2 > 0.0:
                acc = self._accum + np.cumsum(np.abs(phi), axis=0)
                acc_prev = np.concatenate((self._accum[None, :], acc[:-1]), axis=0)
                a2, p2 = acc**2, acc_prev**2
                var = sf2 * (a2 - p2) + mis2 * ((a2 - p2).sum(axis=1, keepdims=True) - (a2 - p2))
                qtt += _sum_outer(m * np.sqrt(var)[:, None, :])
                self._accum = acc[-1]
        d2 = cfg.drift_sigma**2
        if d2 > 0.0:
            tk = self._since + np.cumsum(dt)
            inc = d2 * (tk**2 - np.concatenate(([self._since], tk[:-1])) ** 2)
            qtt += _I3 * float(inc.sum())
            self._since = float(tk[-1])
        if bvar is not None and bvar.any():
            qtt += _sum_outer(m * np.sqrt(bvar)[:, None, None])
        q_mat[0:3, 0:3] = qtt
        # filterpy.kalman.predict without its state and control terms: the same
        # products in the same order, ΦPΦᵀ + Q
        p = np.dot(np.dot(phi_full, self.P), phi_full.T) + q_mat
        self.P = 0.5 * (p + p.T)

    # ------------------------------------------------------------------ fixes
    def _predict_at(self, stamp: int) -> Array:
        """Attitude at a fix time between the last processed sample and the next."""
        self._gather()
        if self._t_proc is None or stamp <= self._t_proc or not len(self._pend_t):
            return self.q
        t_next = int(self._pend_t[0])
        frac = (stamp - self._t_proc) / (t_next - self._t_proc)
        dt = (t_next - self._t_proc) / NS
        raw = self._pend_phi[0] - self.bias * dt
        phi = self._cinv @ raw if self._cal_applied else raw
        return _qunit(_qmul(_qrotvec(-frac * phi), self.q))

    def _apply_fix(self, out: _Out, fix: tm.SruFix) -> None:
        stamp = int(fix.stamp_ns)
        if not fix.valid:
            if fix.state == tm.SidState.SUSPENDED and not self._in_suspend:
                self._in_suspend = True
                self._suspend_start = stamp
            return
        r = np.diag(np.asarray(fix.sigma) ** 2)
        if not self.initialized:
            self._initialize(fix, r)
            kind = "reinitialize" if self._lost else "initialize"
            self._lost = False
            self._in_suspend = False
            out.updates.append(FixUpdate(stamp, np.zeros(3), 0.0, True, kind))
            self._last_valid_seen = stamp
            return
        q_pred = self._predict_at(stamp)
        z = _qerror(np.asarray(fix.quaternion, dtype=np.float64), q_pred)
        gap = None if self._last_valid_seen is None else (stamp - self._last_valid_seen) / NS
        self._last_valid_seen = stamp
        long_gap = gap is not None and gap > self.config.suspend_gap_s
        if self._in_suspend or fix.state == tm.SidState.REACQUIRED or long_gap:
            self._reacquire(out, fix, q_pred, z, r)
            return
        p_tt = self.P[0:3, 0:3]
        s = p_tt + r
        d2 = float(z @ np.linalg.solve(s, z))
        if not math.isfinite(d2) or d2 > self._gate2:
            self._consecutive_rejections += 1
            self.counters["gate_rejections"] = self.counters.get("gate_rejections", 0) + 1
            out.updates.append(FixUpdate(stamp, z, d2, False, "gated"))
            if self._consecutive_rejections >= self.config.max_consecutive_rejections:
                self._initialize(fix, r, keep_bias=True)
                out.resets.append(
                    Reset(
                        stamp,
                        f"{self._consecutive_rejections} fixes gated in a row: "
                        "attitude re-initialized from the fix",
                    )
                )
                self.reset_count += 1
                self._consecutive_rejections = 0
            return
        ns = self.n_states
        h = np.zeros((3, ns))
        h[:, 0:3] = np.eye(3)
        x, p = kf_update(np.zeros(ns), self.P, z, r, h)
        p = 0.5 * (p + p.T)
        if not (np.isfinite(x).all() and np.isfinite(p).all()):
            self._count(out, "numerical", stamp, "update produced non-finite state: skipped")
            return
        self._consecutive_rejections = 0
        self.P = p
        self.q = _qunit(_qmul(_qrotvec(x[0:3]), self.q))
        self.bias = self.bias + x[3:6]
        if ns == 15:
            self.scale_factor = self.scale_factor + x[6:9]
            self.misalignment = self.misalignment + x[9:15]
            self._update_cal()
        self._accum = np.zeros(3)
        self._since = 0.0
        self._last_fix = stamp
        self.counters["updates"] = self.counters.get("updates", 0) + 1
        out.updates.append(FixUpdate(stamp, z, d2, True, "update"))

    def _update_cal(self) -> None:
        self._cal_applied = bool(self.scale_factor.any() or self.misalignment.any())
        c = calibration_matrix(self.scale_factor, self.misalignment)
        self._cinv = np.asarray(np.linalg.inv(c), dtype=np.float64)

    def _initialize(self, fix: tm.SruFix, r: Array, keep_bias: bool = False) -> None:
        """Attitude from the fix with the fix's covariance; bias (and its P) kept."""
        cfg = self.config
        ns = self.n_states
        new = np.zeros((ns, ns))
        new[0:3, 0:3] = r
        if self.initialized or keep_bias:
            new[3:, 3:] = self.P[3:, 3:]
        else:
            new[3:6, 3:6] = self._p_bias
            if ns == 15:
                new[6:9, 6:9] = np.eye(3) * cfg.initial_scale_factor_sigma**2
                new[9:, 9:] = np.eye(6) * cfg.initial_misalignment_sigma**2
        self.P = new
        self.q = np.asarray(fix.quaternion, dtype=np.float64).copy()
        self._gather()
        if self._t_proc is not None and fix.stamp_ns > self._t_proc and len(self._pend_t):
            # the fix lies inside the next sample: move it back to the processed time
            t_next = int(self._pend_t[0])
            frac = (fix.stamp_ns - self._t_proc) / (t_next - self._t_proc)
            raw = self._pend_phi[0] - self.bias * (t_next - self._t_proc) / NS
            phi = self._cinv @ raw if self._cal_applied else raw
            self.q = _qunit(_qmul(_qrotvec(frac * phi), self.q))
        self.initialized = True
        self._accum = np.zeros(3)
        self._since = 0.0
        self._last_fix = int(fix.stamp_ns)
        if self._t_proc is None:
            self._t_proc = int(fix.stamp_ns)

    def _reacquire(self, out: _Out, fix: tm.SruFix, q_pred: Array, z: Array, r: Array) -> None:
        stamp = int(fix.stamp_ns)
        self._suspend_count += 1
        start = self._suspend_start
        if start is None:
            start = self._last_fix if self._last_fix is not None else stamp
        p_tt = self.P[0:3, 0:3].copy()
        event = Reacquisition(
            suspend_id=f"suspend-{self._suspend_count}",
            suspend_start_ns=int(start),
            suspend_end_ns=stamp,
            duration_s=(stamp - start) / NS,
            error_body=z,
            covariance=p_tt + r,
            gyro_covariance=p_tt,
            gyro_only_quaternion=q_pred,
            fix_quaternion=np.asarray(fix.quaternion, dtype=np.float64).copy(),
            bias=self.bias.copy(),
        )
        out.reacquisitions.append(event)
        d2 = float(z @ np.linalg.solve(p_tt + r, z))
        out.updates.append(FixUpdate(stamp, z, d2, True, "reacquisition"))
        self._initialize(fix, r)
        self._in_suspend = False
        self._suspend_start = None
        self._consecutive_rejections = 0

    # ------------------------------------------------------------------ output
    def _estimate(self) -> Estimate:
        assert self._t_proc is not None
        since = math.inf if self._last_fix is None else (self._t_proc - self._last_fix) / NS
        return Estimate(
            stamp_ns=self._t_proc,
            quaternion=self.q.copy(),
            rate=self._rate.copy(),
            bias=self.bias.copy(),
            scale_factor=self.scale_factor.copy(),
            misalignment=self.misalignment.copy(),
            n_states=self.n_states,
            covariance=self.P.copy(),
            mode=self.mode,
            time_since_fix=since,
        )

    def estimate(self) -> Estimate | None:
        """Current estimate at the last processed sample (None before the first fix)."""
        if not self.initialized or self._t_proc is None:
            return None
        return self._estimate()

    # ------------------------------------------------------------------ checkpoint
    _STATE_SCALARS = (
        "initialized",
        "_cal_applied",
        "_since",
        "_t_proc",
        "_last_iru",
        "_last_sru",
        "_last_fix",
        "_last_valid_seen",
        "_interval",
        "_ev_order",
        "_in_suspend",
        "_suspend_start",
        "_lost",
        "_consecutive_rejections",
        "_held",
        "_calibration",
        "_suspend_count",
        "reset_count",
    )
    _STATE_ARRAYS = (
        "q",
        "bias",
        "scale_factor",
        "misalignment",
        "_cinv",
        "P",
        "_p_bias",
        "_accum",
        "_prev_rate",
        "_rate",
        "_pend_t",
        "_pend_phi",
        "_pend_rate",
    )

    @property
    def newest_iru_ns(self) -> int | None:
        """Stamp of the newest accepted IRU sample (buffered or processed), UTC POSIX ns."""
        return self._last_iru

    def export_state(self) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        """The whole filter state (not the config), for a checkpoint.

        Returns:
            JSON-able scalars (stamps UTC POSIX ns, None where unset, counters) and numeric
            arrays (attitude, bias rad/s, covariance, merge buffer, queued fixes/modes).
        """
        self._gather()
        meta: dict[str, Any] = {k: _plain(getattr(self, k)) for k in self._STATE_SCALARS}
        meta["counters"] = dict(self.counters)
        arrays: dict[str, NDArray[Any]] = {
            k: np.asarray(getattr(self, k)) for k in self._STATE_ARRAYS
        }
        ev_i = np.zeros((len(self._events), 8), dtype=np.int64)
        ev_f = np.zeros((len(self._events), 7))
        for n, (stamp, kind, order, payload) in enumerate(self._events):
            if kind == _EV_FIX:
                fix = (payload.valid, payload.state, payload.stars, payload.unit_id, payload.seq)
                ev_i[n] = (stamp, kind, order, *fix)
                ev_f[n, :4] = payload.quaternion
                ev_f[n, 4:] = payload.sigma
            else:
                ev_i[n, :4] = (stamp, kind, order, bool(payload))
        arrays["events_int"] = ev_i
        arrays["events_float"] = ev_f
        return meta, arrays

    def import_state(self, meta: dict[str, Any], arrays: dict[str, NDArray[Any]]) -> None:
        """Restore a state from :meth:`export_state` (same config assumed).

        Raises:
            ConfigError: when the state does not fit this filter (missing keys, shapes).
        """
        try:
            for k in self._STATE_SCALARS:
                setattr(self, k, meta[k])
            self.counters = {str(k): int(v) for k, v in meta["counters"].items()}
            for k in self._STATE_ARRAYS:
                ref = getattr(self, k)
                value = np.array(arrays[k], dtype=ref.dtype)
                if k != "P" and ref.ndim != value.ndim:
                    raise ConfigError(f"filter state {k}: shape {value.shape}")
                setattr(self, k, value)
            self._chunks = []
            if self.P.shape != (self.n_states, self.n_states):
                raise ConfigError(f"filter state P: shape {self.P.shape}, {self.n_states} states")
            events: list[tuple[int, int, int, Any]] = []
            for row, f in zip(arrays["events_int"].tolist(), arrays["events_float"], strict=True):
                stamp, kind, order = int(row[0]), int(row[1]), int(row[2])
                if kind == _EV_FIX:
                    payload: Any = tm.SruFix(
                        stamp,
                        tm.SidState(int(row[4])),
                        bool(row[3]),
                        np.array(f[:4]),
                        np.array(f[4:]),
                        int(row[5]),
                        int(row[6]),
                        int(row[7]),
                    )
                else:
                    payload = bool(row[3])
                events.append((stamp, kind, order, payload))
            self._events = events
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"filter state does not fit this filter: {exc!r}") from exc


def _plain(v: Any) -> Any:
    """A numpy scalar as the Python one (JSON-able); anything else unchanged."""
    return v.item() if isinstance(v, np.generic) else v


def _slice(s: tm.IruSamples, a: int, b: int) -> tm.IruSamples:
    return tm.IruSamples(
        stamp_ns=s.stamp_ns[a:b],
        rate=s.rate[a:b],
        delta_angle=s.delta_angle[a:b],
        sample_interval=s.sample_interval,
        unit_id=s.unit_id,
        seq=s.seq,
    )


# --------------------------------------------------------------------------- fast paths
# Specialized forms of frames.* for the filter's hot loop: the same maths (and the same
# convention), without the generality that costs tens of µs per call on tiny arrays.


def _sum_outer(a: Array) -> Array:
    """``Σ_k a_k a_kᵀ`` of a stack (K, 3, n) of 3 × n matrices, as one (3, K n) product."""
    b = a.transpose(1, 0, 2).reshape(3, -1)
    out: Array = b @ b.T
    return out


def _qmul(a: Array, b: Array) -> Array:
    """Hamilton product of two single quaternions (x, y, z, w)."""
    ax, ay, az, aw = float(a[0]), float(a[1]), float(a[2]), float(a[3])
    bx, by, bz, bw = float(b[0]), float(b[1]), float(b[2]), float(b[3])
    return np.array(
        (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        )
    )


def _qunit(q: Array) -> Array:
    """Normalized single quaternion with w ≥ 0."""
    n = math.sqrt(float(q @ q))
    if q[3] < 0.0:
        n = -n
    out: Array = q / n
    return out


def _qrotvec(v: Array) -> Array:
    """q(θ) of one rotation vector (rad)."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    angle = math.sqrt(x * x + y * y + z * z)
    s = 0.5 - angle * angle / 48.0 if angle < 1e-8 else math.sin(0.5 * angle) / angle
    return np.array((x * s, y * s, z * s, math.cos(0.5 * angle)))


def _qerror(q_ref: Array, q_est: Array) -> Array:
    """θ with ``q_ref = q(θ) ⊗ q_est`` (as :func:`frames.attitude_error`), single pair."""
    conj = np.array((-q_est[0], -q_est[1], -q_est[2], q_est[3]))
    d = _qmul(q_ref, conj)
    if d[3] < 0.0:
        d = -d
    s = math.sqrt(float(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]))
    w = float(d[3])
    scale = 2.0 / w * (1.0 - s * s / (3.0 * w * w)) if s < 1e-8 else 2.0 * math.atan2(s, w) / s
    out: Array = d[:3] * scale
    return out


def _to_matrix(q: Array) -> Array:
    """:func:`frames.to_matrix` of a short (K, 4) stack: the same expressions on floats."""
    if q.shape[0] > 64:
        return frames.to_matrix(q)
    rows = []
    for x, y, z, w in q.tolist():
        xx, yy, zz = x * x, y * y, z * z
        xy, xz, yz = x * y, x * z, y * z
        wx, wy, wz = w * x, w * y, w * z
        rows.append(
            (
                1 - 2 * (yy + zz),
                2 * (xy - wz),
                2 * (xz + wy),
                2 * (xy + wz),
                1 - 2 * (xx + zz),
                2 * (yz - wx),
                2 * (xz - wy),
                2 * (yz + wx),
                1 - 2 * (xx + yy),
            )
        )
    out: Array = np.array(rows).reshape(-1, 3, 3)
    return out


def _chain(q0: Array, phi: Array) -> Array:
    """Attitudes ``q_k = q(−φ_k) ⊗ … ⊗ q(−φ_1) ⊗ q0`` for k = 0..K, as frames.integrate.

    Short runs use a sequential product on floats (cheaper below ~64 samples), long runs
    the doubling prefix product on column arrays.
    """
    k = phi.shape[0]
    if k <= 64:
        return _chain_short(q0, phi)
    angle = np.sqrt(np.einsum("ij,ij->i", phi, phi))
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    scale = np.where(small, 0.5 - angle * angle / 48.0, np.sin(0.5 * angle) / safe)
    x = -phi[:, 0] * scale
    y = -phi[:, 1] * scale
    z = -phi[:, 2] * scale
    w = np.cos(0.5 * angle)
    shift = 1
    while shift < k:
        ax, ay, az, aw = x[shift:], y[shift:], z[shift:], w[shift:]
        bx, by, bz, bw = x[:-shift], y[:-shift], z[:-shift], w[:-shift]
        nx = aw * bx + ax * bw + ay * bz - az * by
        ny = aw * by - ax * bz + ay * bw + az * bx
        nz = aw * bz + ax * by - ay * bx + az * bw
        nw = aw * bw - ax * bx - ay * by - az * bz
        x = np.concatenate((x[:shift], nx))
        y = np.concatenate((y[:shift], ny))
        z = np.concatenate((z[:shift], nz))
        w = np.concatenate((w[:shift], nw))
        shift *= 2
    bx, by, bz, bw = float(q0[0]), float(q0[1]), float(q0[2]), float(q0[3])
    out = np.empty((k + 1, 4))
    out[0] = q0
    out[1:, 0] = w * bx + x * bw + y * bz - z * by
    out[1:, 1] = w * by - x * bz + y * bw + z * bx
    out[1:, 2] = w * bz + x * by - y * bx + z * bw
    out[1:, 3] = w * bw - x * bx - y * by - z * bz
    norm = np.sqrt(np.einsum("ij,ij->i", out[1:], out[1:]))
    out[1:] /= np.where(out[1:, 3] < 0.0, -norm, norm)[:, None]
    return out


def _chain_short(q0: Array, phi: Array) -> Array:
    """Sequential form of :func:`_chain` for short runs."""
    bx, by, bz, bw = float(q0[0]), float(q0[1]), float(q0[2]), float(q0[3])
    rows = [(bx, by, bz, bw)]
    sqrt, sin, cos = math.sqrt, math.sin, math.cos
    for px, py, pz in phi.tolist():
        a = sqrt(px * px + py * py + pz * pz)
        s = (0.5 - a * a / 48.0) if a < 1e-8 else sin(0.5 * a) / a
        ax, ay, az, aw = -px * s, -py * s, -pz * s, cos(0.5 * a)
        bx, by, bz, bw = (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        )
        rows.append((bx, by, bz, bw))
    out = np.array(rows)
    out[0] = q0
    norm = np.sqrt(np.einsum("ij,ij->i", out[1:], out[1:]))
    out[1:] /= np.where(out[1:, 3] < 0.0, -norm, norm)[:, None]
    return out
