"""Telemetry samples as plain arrays: what every node turns its input messages into.

Times are UTC POSIX integer nanoseconds (``stamp_ns``), as in ROS header stamps. Vectors
are body frame unless the name says J2000/ICRF. Quaternions follow
:mod:`gnc_replay.core.frames` (x, y, z, w; v_body = R(q) @ v_J2000).
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from gnc_replay.errors import SampleRejected

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: A quaternion's norm may differ from 1 by this much and still be accepted (then
#: renormalized); larger deviations mean a damaged sample. The strict rule, for what this
#: project computes itself; telemetered quaternions are quantised and get a consumer's own
#: tolerance (:class:`UnitNorm`, the nodes' ``quaternion_norm_tolerance``).
UNIT_NORM_TOLERANCE = 1e-6
#: Largest tolerance a consumer may set: beyond it a "quaternion" is not one.
MAX_UNIT_NORM_TOLERANCE = 1e-2
#: An accepted quaternion farther than this from unit norm counts as renormalised: far above
#: the rounding of a normalised float64 quaternion (~1e-16), far below any quantisation.
RENORMALISED_ABOVE = 1e-12

NS_PER_S = 1_000_000_000
#: Longest IRU sample interval accepted (s): Cassini's IRU runs at 8 Hz (0.125 s); anything
#: beyond this is damage, not a slow gyro (and would overflow nanosecond arithmetic).
MAX_SAMPLE_INTERVAL_S = 10.0


class SidState(IntEnum):
    """Star-identification state of the SRU (values as gnc_msgs/SruFix)."""

    TRACKING = 0
    SUSPENDED = 1
    REACQUIRED = 2


class OnboardMode(IntEnum):
    """Mode of the onboard attitude estimator (gnc_msgs/OnboardAttitude)."""

    STAR_AIDED = 0
    GYRO_ONLY = 1
    #: not telemetered (an attitude history without modes, e.g. imported from a C-kernel)
    UNKNOWN = 2


class ControlMode(IntEnum):
    """AACS control mode (gnc_msgs/AacsMode)."""

    RWA = 0
    RCS = 1
    MAIN_ENGINE = 2


class Phase(IntEnum):
    """Maneuver or event phase (gnc_msgs/AacsMode PHASE_*)."""

    NONE = 0
    DEADBAND_TIGHTENING = 1
    ROLL_TURN = 2
    YAW_TURN = 3
    OFFSET_TURN = 4
    BURN = 5
    OFFSET_UNWIND = 6
    YAW_UNWIND = 7
    ROLL_UNWIND = 8
    POST_BURN = 9
    WHEEL_SPIN_DOWN = 10
    WHEEL_BIAS = 11
    SID_SUSPEND = 12


def seconds(stamp_ns: int | IntArray) -> float | Array:
    """UTC POSIX nanoseconds → seconds (float)."""
    if isinstance(stamp_ns, int | np.integer):
        return int(stamp_ns) / NS_PER_S
    return np.asarray(stamp_ns, dtype=np.int64) / NS_PER_S


def _finite_norm(q: Array, where: str) -> tuple[Array, float]:
    """``q`` as a (4,) float array and its norm.

    Raises:
        SampleRejected: when it is not 4 finite numbers.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (4,):
        raise SampleRejected(f"quaternion {q.tolist()} is not 4 finite numbers", where)
    x, y, z, w = q.tolist()  # scalar maths: this runs once per star fix and attitude sample
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(w)):
        raise SampleRejected(f"quaternion {q.tolist()} is not 4 finite numbers", where)
    return q, math.sqrt(x * x + y * y + z * z + w * w)


def check_unit_quaternion(
    q: Array, where: str = "", tolerance: float = UNIT_NORM_TOLERANCE
) -> Array:
    """Validate a quaternion and return it renormalized.

    Args:
        q: (4,) quaternion, x y z w.
        where: what it is, for the error.
        tolerance: largest accepted | |q| − 1 |.

    Raises:
        SampleRejected: when it is non-finite or its norm differs from 1 by more than
            ``tolerance``.
    """
    q, norm = _finite_norm(q, where)
    if abs(norm - 1.0) > tolerance:
        raise SampleRejected(f"quaternion norm {norm:.9g} is not 1 within {tolerance:.3g}", where)
    return q / norm


class UnitNorm:
    """One consumer's unit-norm rule for telemetered quaternions, and what it renormalised.

    Telemetry quantises quaternion components (Cassini's: steps of ~3e-5, |q| − 1 up to
    2.8e-5): a quaternion within ``tolerance`` of unit norm is accepted and renormalised,
    and counted when it was more than :data:`RENORMALISED_ABOVE` off; beyond ``tolerance``
    it is damage (:class:`~gnc_replay.errors.SampleRejected`). Mutable: it counts.

    Attributes:
        tolerance: largest accepted | |q| − 1 |.
        renormalised: quaternions accepted more than :data:`RENORMALISED_ABOVE` off unit.
        largest_offset: largest | |q| − 1 | accepted so far.
    """

    __slots__ = ("largest_offset", "renormalised", "tolerance")

    def __init__(self, tolerance: float = UNIT_NORM_TOLERANCE) -> None:
        """Raises ValueError when ``tolerance`` is not in [0, :data:`MAX_UNIT_NORM_TOLERANCE`]."""
        if not 0.0 <= tolerance <= MAX_UNIT_NORM_TOLERANCE:
            raise ValueError(
                f"quaternion norm tolerance {tolerance} is not in [0, {MAX_UNIT_NORM_TOLERANCE:g}]"
            )
        self.tolerance = float(tolerance)
        self.renormalised = 0
        self.largest_offset = 0.0

    def __call__(self, q: Array, where: str = "") -> Array:
        """``q`` renormalised (and counted), as :func:`check_unit_quaternion` with
        :attr:`tolerance`."""
        q, norm = _finite_norm(q, where)
        offset = abs(norm - 1.0)
        if offset > self.tolerance:
            raise SampleRejected(
                f"quaternion norm {norm:.9g} is not 1 within {self.tolerance:.3g}", where
            )
        if offset > RENORMALISED_ABOVE:
            self.renormalised += 1
            self.largest_offset = max(self.largest_offset, offset)
        return q / norm


@dataclass(frozen=True)
class IruBounds:
    """How large and how dense one IRU packet may be (the nodes' ``iru_*`` settings).

    Attributes:
        max_samples: most samples in one packet.
        min_spacing_s: least time between consecutive sample stamps of a packet, s.
    """

    max_samples: int
    min_spacing_s: float

    def check_count(self, n: int, where: str = "") -> None:
        """Raises :class:`SampleRejected` when ``n`` samples are more than a packet holds."""
        if n > self.max_samples:
            raise SampleRejected(
                f"IRU packet of {n} samples: more than iru_max_samples_per_packet = "
                f"{self.max_samples}; packet left out",
                where,
            )

    def check_spacing(self, stamp_ns: IntArray, where: str = "") -> None:
        """Raises :class:`SampleRejected` when two consecutive rising stamps are closer than
        :attr:`min_spacing_s` (equal or falling ones are the filters' to drop)."""
        if stamp_ns.shape[0] < 2:
            return
        if stamp_ns.shape[0] <= 64:  # a usual packet: Python ints beat array calls
            stamps = stamp_ns.tolist()
            if min(map(operator.sub, stamps[1:], stamps[:-1])) >= self.min_spacing_s * NS_PER_S:
                return  # wide enough (exact steps: the int64 ones below accept it too)
        step = stamp_ns[1:] - stamp_ns[:-1]
        if step.min() >= self.min_spacing_s * NS_PER_S:
            return  # the usual packet: every step rising and wide enough
        rising = step[step > 0]
        least = int(rising.min()) if rising.size else 0
        if rising.size and least < self.min_spacing_s * NS_PER_S:
            raise SampleRejected(
                f"IRU packet of {stamp_ns.shape[0]} samples with stamps {least} ns apart: "
                f"closer than iru_min_sample_spacing_s = {self.min_spacing_s:g} s; "
                "packet left out",
                where,
            )


@dataclass(frozen=True)
class IruSamples:
    """A run of consecutive IRU samples (one packet, or many concatenated).

    Attributes:
        stamp_ns: (N,) end of each sample interval, UTC POSIX ns.
        rate: (N, 3) measured body rate, rad/s.
        delta_angle: (N, 3) quantized integrated body angle over each interval, rad.
        sample_interval: nominal interval, s.
        unit_id: IRU unit (1 prime, 2 backup).
        seq: packet sequence number (of the first packet when concatenated).
    """

    stamp_ns: IntArray
    rate: Array
    delta_angle: Array
    sample_interval: float
    unit_id: int = 1
    seq: int = 0

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

    def validate(self, where: str = "") -> None:
        """Check shapes and consistency.

        Raises:
            SampleRejected: on mismatched lengths or an interval that is not in
                (0, :data:`MAX_SAMPLE_INTERVAL_S`] s (NaN, inf, huge, zero, negative).
        """
        n = len(self)
        if self.rate.shape != (n, 3) or self.delta_angle.shape != (n, 3):
            raise SampleRejected(
                f"IRU packet with {n} stamps has rate {self.rate.shape} and delta angle "
                f"{self.delta_angle.shape}",
                where,
            )
        if not 0.0 < self.sample_interval <= MAX_SAMPLE_INTERVAL_S:
            raise SampleRejected(
                f"IRU sample interval {self.sample_interval} s is not in "
                f"(0, {MAX_SAMPLE_INTERVAL_S:g}] s",
                where,
            )


@dataclass(frozen=True)
class SruFix:
    """One SRU output.

    Attributes:
        stamp_ns: fix time, UTC POSIX ns.
        state: star-ID state.
        valid: False during a suspend (quaternion and sigma are then meaningless).
        quaternion: (4,) J2000 → body.
        sigma: (3,) 1σ per body axis, rad ([0] roll about the +X boresight).
        stars: stars identified.
        unit_id: SRU unit.
        seq: sequence number.
    """

    stamp_ns: int
    state: SidState
    valid: bool
    quaternion: Array
    sigma: Array
    stars: int = 0
    unit_id: int = 1
    seq: int = 0


@dataclass(frozen=True)
class OnboardAttitude:
    """The spacecraft's telemetered attitude estimate.

    Attributes:
        stamp_ns: UTC POSIX ns.
        quaternion: (4,) J2000 → body.
        rate: (3,) filtered body rate, rad/s.
        mode: star-aided or gyro-only.
        seq: sequence number.
    """

    stamp_ns: int
    quaternion: Array
    rate: Array
    mode: OnboardMode
    seq: int = 0


@dataclass(frozen=True)
class ThrusterPulses:
    """Thrusters fired in one control interval.

    Attributes:
        stamp_ns: start of the interval, UTC POSIX ns.
        interval: control interval, s.
        thruster_ids: (K,) ids fired.
        on_time: (K,) pulse widths, s.
        seq: sequence number.
    """

    stamp_ns: int
    interval: float
    thruster_ids: IntArray
    on_time: Array
    seq: int = 0


@dataclass(frozen=True)
class AccelCounts:
    """Main-engine accelerometer output of one control interval (Roth eq. 2 inputs).

    Attributes:
        stamp_ns: end of the interval, UTC POSIX ns.
        interval: time since the last reading Δt, s.
        delta_v_dn: accelerometer data numbers.
        gimbal_angle: (2,) ME gimbal angles about body X and Y, rad.
        thrust_direction: (3,) unit thrust direction, body.
        z_pre_aim: projection of the pre-aim thrust vector on the sensing axis.
        delta_z: gimbal projection term Δz.
        engine_on: main engine firing.
        seq: sequence number.
    """

    stamp_ns: int
    interval: float
    delta_v_dn: int
    gimbal_angle: Array
    thrust_direction: Array
    z_pre_aim: float
    delta_z: float
    engine_on: bool
    seq: int = 0


@dataclass(frozen=True)
class AacsModeState:
    """AACS control mode and maneuver phase.

    Attributes:
        stamp_ns: time the mode took effect, UTC POSIX ns.
        control: control mode.
        phase: event phase.
        event_id: maneuver/event id ("" when none).
        commanded_dv_icrf: (3,) commanded ΔV, m/s ICRF, or None.
        gyro_calibration: onboard gyro calibration commanded.
        seq: sequence number.
    """

    stamp_ns: int
    control: ControlMode
    phase: Phase
    event_id: str = ""
    commanded_dv_icrf: Array | None = field(default=None)
    gyro_calibration: bool = False
    seq: int = 0
