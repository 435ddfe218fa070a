"""What :func:`gnc_replay.core.dv.events.compute_events` returns: events, their components
and checks, and the per-row increments. Times: UTC POSIX ns (events), POSIX s (rows);
ΔV m/s ICRF.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from gnc_replay.core import frames
from gnc_replay.core.dv.config import Array, EventKind, IntArray, Source
from gnc_replay.core.dv.inputs import Rejection
from gnc_replay.core.dv.main_engine import BiasEstimate, MisalignmentCorrection
from gnc_replay.core.dv.uncertainty import EventUncertainty, PointingPlaneError
from gnc_replay.core.telemetry import Phase


@dataclass(frozen=True)
class DvComponent:
    """One component of an event: a phase's ΔV from one equation.

    Attributes:
        name: phase name (e.g. "burn", "yaw_turn", "post_burn", "deadband_tightening").
        phase: the AACS phase.
        source: eq. 1 (RCS) or eq. 2 (main engine).
        start_ns, end_ns: span of its samples (or of the phase when it has none).
        dv_icrf: (3,) ΔV, m/s ICRF (ME parts misalignment-corrected).
        n_samples: accepted pulses (RCS) or accelerometer intervals (ME).
    """

    name: str
    phase: Phase
    source: Source
    start_ns: int
    end_ns: int
    dv_icrf: Array
    n_samples: int

    @property
    def magnitude(self) -> float:
        """|ΔV|, m/s."""
        return float(np.linalg.norm(self.dv_icrf))


@dataclass(frozen=True)
class VirtualAccelerometerCheck:
    """RCS burn against its commanded magnitude (Roth §III-B).

    Attributes:
        commanded: commanded magnitude, m/s.
        burn: eq. 1 magnitude of the burn component, m/s.
        difference: burn − commanded, m/s.
        tolerance: one burn interval's ΔV (largest) plus 0.1 % of the commanded, m/s.
        terminated: |difference| ≤ tolerance (the burn ended at its commanded magnitude).
    """

    commanded: float
    burn: float
    difference: float
    tolerance: float
    terminated: bool


@dataclass(frozen=True)
class DvEvent:
    """A ΔV event with its components and uncertainty.

    Attributes:
        event_id: id from /aacs/mode (or synthesized for unnamed RCS activity).
        kind: event kind.
        start_ns, end_ns: event span (UTC POSIX ns).
        epoch_ns: ΔV-weighted mean time of its increments (an impulsive epoch).
        dv_icrf: (3,) estimate, m/s ICRF (see ``uncertainty.source``).
        dv_telemetry_icrf: (3,) telemetry sum (misalignment-corrected), m/s ICRF.
        covariance_icrf: (3, 3), (m/s)².
        components: per phase and source.
        uncertainty: per-parameter choices.
        commanded_dv_icrf: (3,) commanded ΔV, or None.
        pointing_plane: Goodson pointing-plane error of the estimate, or None.
        misalignment: eq. 3 record (ME maneuvers), or None.
        k_bias: eq. 2 bias used (ME maneuvers), or None.
        virtual_accelerometer: RCS-maneuver termination check, or None.
        flag_reasons: why the event's input was damaged ("" none).
        n_rejected: input samples rejected inside the event.
    """

    event_id: str
    kind: EventKind
    start_ns: int
    end_ns: int
    epoch_ns: int
    dv_icrf: Array
    dv_telemetry_icrf: Array
    covariance_icrf: Array
    components: tuple[DvComponent, ...]
    uncertainty: EventUncertainty
    commanded_dv_icrf: Array | None = None
    pointing_plane: PointingPlaneError | None = None
    misalignment: MisalignmentCorrection | None = None
    k_bias: BiasEstimate | None = None
    virtual_accelerometer: VirtualAccelerometerCheck | None = None
    flag_reasons: tuple[str, ...] = ()
    n_rejected: int = 0

    @property
    def magnitude(self) -> float:
        """|ΔV|, m/s."""
        return float(np.linalg.norm(self.dv_icrf))

    @property
    def ra_dec_deg(self) -> tuple[float, float]:
        """Right ascension in [0, 360) and declination, deg."""
        ra, dec = frames.ra_dec_deg(self.dv_icrf)
        return float(ra), float(dec)

    @property
    def flagged(self) -> bool:
        """Input to this event was damaged or rejected."""
        return bool(self.flag_reasons)

    @property
    def flag_reason(self) -> str:
        """All reasons, one string."""
        return "; ".join(self.flag_reasons)

    @property
    def source(self) -> str:
        """ "telemetry", "apriori" or "telemetry+apriori"."""
        return self.uncertainty.source


@dataclass(frozen=True)
class IncrementTable:
    """ΔV per input row (a pulse row or an accelerometer interval), ICRF.

    Attributes:
        t_start, t_end: (N,) span, POSIX s.
        dv_icrf: (N, 3) m/s (ME rows misalignment-corrected).
        source: (N,) :class:`Source` values.
        event: (N,) index into ``DvResult.events`` (−1: none).
    """

    t_start: Array
    t_end: Array
    dv_icrf: Array
    source: IntArray
    event: IntArray

    def __len__(self) -> int:
        return int(self.t_start.shape[0])


@dataclass(frozen=True)
class DvResult:
    """Everything :func:`compute_events` produced.

    Attributes:
        events: ΔV events in time order (segments without any ΔV are left out).
        increments: per-row ΔV of accepted input.
        rejections: every rejected sample.
        counts: counters (accepted/rejected per kind, coupled pulses, quiescent samples…).
    """

    events: tuple[DvEvent, ...]
    increments: IncrementTable
    rejections: tuple[Rejection, ...]
    counts: Mapping[str, int] = field(default_factory=dict)
