"""What the multiplicative EKF hands out: estimates, reacquisitions, fix outcomes, bad
inputs and resets (SI units; quaternions x, y, z, w, J2000 → body)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gnc_replay.core.mekf.config import FilterMode

Array = NDArray[np.float64]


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
        accepted: used in an update (False: gated out, or a reacquisition not confirmed).
        kind: "update", "gated", "unconfirmed", "initialize", "reacquisition" or
            "reinitialize".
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


#: The result of a call that produced nothing (most calls: a packet buffered, a status).
NOTHING = StepResult()


@dataclass
class Collector:
    """The outputs of one call as they are produced; :meth:`freeze` hands them out."""

    estimates: list[Estimate] = field(default_factory=list)
    reacquisitions: list[Reacquisition] = field(default_factory=list)
    updates: list[FixUpdate] = field(default_factory=list)
    bad_inputs: list[BadInput] = field(default_factory=list)
    resets: list[Reset] = field(default_factory=list)

    def freeze(self) -> StepResult:
        """The outputs so far, as one :class:`StepResult`."""
        if not (
            self.estimates or self.reacquisitions or self.updates or self.bad_inputs or self.resets
        ):
            return NOTHING
        return StepResult(
            tuple(self.estimates),
            tuple(self.reacquisitions),
            tuple(self.updates),
            tuple(self.bad_inputs),
            tuple(self.resets),
        )
