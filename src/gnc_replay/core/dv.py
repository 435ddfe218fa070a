"""ΔV from thruster pulses and accelerometer counts, as Cassini's flight software and
navigation team computed it (Roth et al. 2008, eq. 1–3), with honest uncertainty.

- RCS (Roth eq. 1): each uncoupled pulse of width w adds
  ``[w + (1 − e^(−w/τR))(τF − τR)]·T/m`` along its thrust direction, rotated to ICRF with
  the attitude at the pulse. Coupled roll pairs impart no net ΔV and are not summed. A
  thruster held open across consecutive control intervals is one pulse (one rise, one
  tail-off); its ΔV is shared among the intervals exactly (the sum telescopes to eq. 1).
- Main engine (Roth eq. 2): per control interval ``(k_sf·ΔV_DN − k_bias·Δt)/(z_pre-aim +
  Δz)`` along the flight software's thrust direction u_i; k_bias from the quiescent
  (engine-off, thruster-free) accelerometer samples of the maneuver before the burn.
- Misalignment (Roth eq. 3): the ME part of a maneuver is rotated into the body frame of
  just before ignition, turned by 0.9° about the *anti*-offset-turn axis, and rotated
  back; then re-summed with the RCS part.
- Events come from the AACS mode timeline: a maneuver with its phases (wind turns, offset
  turn, burn, deadband tightening, unwinds, post-burn) as components, reaction-wheel
  biases, and other RCS activity.
- Uncertainty: per parameter (magnitude, normalized RA, Dec) the telemetry-accuracy sigma
  (Roth Tables 2, 4, §III-C) against the a-priori Gates sigma, the smaller one chosen
  (Roth §III-A); where the a priori wins, the estimate of that parameter is the commanded
  one. Covariance in ICRF.

Frames: body = Cassini spacecraft coordinates; ICRF == J2000; attitude quaternions as in
:mod:`gnc_replay.core.frames` (v_body = R(q)·v_ICRF). Times: float POSIX seconds (UTC)
for samples, integer nanoseconds for event boundaries. SI units throughout.
"""

from __future__ import annotations

import bisect
import datetime
import math
import os
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum, IntEnum
from pathlib import Path
from typing import Any, Generic, TypeVar

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from gnc_replay.core import frames
from gnc_replay.core.accuracy import Crossover, GatesModel, Parameter, crossover
from gnc_replay.core.telemetry import (
    MAX_SAMPLE_INTERVAL_S,
    NS_PER_S,
    AacsModeState,
    AccelCounts,
    ControlMode,
    Phase,
    ThrusterPulses,
)
from gnc_replay.errors import ConfigError, InputError

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

CONFIG_FILE = "cassini_propulsion.yaml"
DEFAULT_TELEMETRY_MODEL = "roth08"


# --- configuration -------------------------------------------------------------------


@dataclass(frozen=True)
class Thruster:
    """One RCS thruster.

    Attributes:
        id: thruster id (as in gnc_msgs/ThrusterPulses).
        position_m: (3,) body position relative to the centre of mass, m.
        direction: (3,) unit thrust (ΔV) direction on the spacecraft, body (opposite the
            plume).
        coupled: member of a balanced roll pair (no net ΔV, not summed by eq. 1).
        pair: id of its partner, or None.
    """

    id: int
    position_m: Array
    direction: Array
    coupled: bool
    pair: int | None


@dataclass(frozen=True)
class RcsConfig:
    """RCS parameters of Roth eq. 1 and input limits (SI)."""

    thrust_n: float
    tau_rise_s: float
    tau_fall_s: float
    thrusters: tuple[Thruster, ...]
    merge_contiguous_pulses: bool = True
    contiguity_tolerance_s: float = 1e-4
    on_time_tolerance_s: float = 1e-6
    max_on_time_s: float = 1.0

    def thruster(self, thruster_id: int) -> Thruster | None:
        """The thruster of this id, or None."""
        return next((t for t in self.thrusters if t.id == thruster_id), None)


@dataclass(frozen=True)
class MainEngineConfig:
    """Main-engine parameters (SI; angles rad).

    Attributes:
        thrust_n: thrust, N.
        thrust_direction_body: (3,) nominal thrust direction (flight software's), body.
        misalignment_rad: Roth eq. 3 TURN angle (0.9°).
        offset_turn_axis_body: (3,) unit axis of the offset turn, body (fallback when the
            attitude does not show the turn).
        offset_turn_angle_tolerance_rad: a measured offset turn farther than this from
            ``misalignment_rad`` is not used as the axis source.
    """

    thrust_n: float
    thrust_direction_body: Array
    misalignment_rad: float
    offset_turn_axis_body: Array
    offset_turn_angle_tolerance_rad: float


@dataclass(frozen=True)
class AccelerometerConfig:
    """Accelerometer parameters of Roth eq. 2 (SI)."""

    k_sf: float
    z_pre_aim: float
    min_quiescent_s: float
    k_bias_default: float
    min_projection: float


@dataclass(frozen=True)
class AxisSigmas:
    """A telemetry-accuracy model of one event kind, 1σ (SI; angles rad).

    Magnitude sigma is ``√(fixed² + (y·fraction)²)``; pointing sigmas are angles (RA
    normalized, i.e. arc length). Biases are navigation − telemetry; the magnitude bias is
    ``magnitude_bias + magnitude_bias_fraction·|ΔV_tel|``.
    """

    magnitude_fixed: float
    magnitude_fraction: float
    ra: float
    dec: float
    magnitude_bias: float = 0.0
    ra_bias: float = 0.0
    dec_bias: float = 0.0
    magnitude_bias_fraction: float = 0.0


class EventKind(IntEnum):
    """Kind of ΔV event (values as gnc_msgs/DeltaVEvent KIND_*)."""

    MAIN_ENGINE_MANEUVER = 0
    RCS_MANEUVER = 1
    WHEEL_BIAS = 2
    OTHER_RCS = 3


class Source(IntEnum):
    """Equation a component comes from (values as gnc_msgs/DeltaVComponent SOURCE_*)."""

    RCS = 0
    MAIN_ENGINE = 1


@dataclass(frozen=True)
class TelemetryAccuracyConfig:
    """Telemetry accuracy per event kind (Roth Tables 2, 4 and §III-C).

    Attributes:
        by_kind: sigmas and biases per event kind.
        apply_biases: add the biases to the telemetry estimate.
        propulsion_model_sigma_fraction: Roth §III-C propulsion-model 1σ (thrust).
        name: the model's name (``telemetry_accuracy.name`` or a key of
            ``telemetry_accuracy_models``).
        names: every model name the file offers.
    """

    by_kind: Mapping[EventKind, AxisSigmas]
    apply_biases: bool = False
    propulsion_model_sigma_fraction: float = 0.017
    name: str = DEFAULT_TELEMETRY_MODEL
    names: tuple[str, ...] = (DEFAULT_TELEMETRY_MODEL,)


@dataclass(frozen=True)
class PropulsionConfig:
    """Everything the ΔV computation reads from ``config/cassini_propulsion.yaml``.

    Attributes:
        mass_kg: spacecraft mass m of eq. 1, kg.
        rcs: eq. 1 parameters and geometry.
        main_engine: engine parameters and the eq. 3 misalignment.
        accelerometer: eq. 2 parameters.
        gates: a-priori Gates model per maneuver kind (ME, RCS).
        gates_names: configured model name per kind.
        gates_models: every named model of the file.
        telemetry: telemetry-accuracy models.
        source: file the values came from ("" when built in code).
    """

    mass_kg: float
    rcs: RcsConfig
    main_engine: MainEngineConfig
    accelerometer: AccelerometerConfig
    gates: Mapping[EventKind, GatesModel]
    gates_names: Mapping[EventKind, str]
    gates_models: Mapping[str, GatesModel]
    telemetry: TelemetryAccuracyConfig
    source: str = ""


def default_config_path() -> Path:
    """``$GNC_REPLAY_CONFIG/cassini_propulsion.yaml`` or the repository's ``config/``."""
    base = os.environ.get("GNC_REPLAY_CONFIG")
    root = Path(base) if base else Path(__file__).resolve().parents[3] / "config"
    return root / CONFIG_FILE


def _get(d: Mapping[str, Any], key: str, where: str) -> Any:
    if not isinstance(d, Mapping) or key not in d:
        raise ConfigError(f"{where}: missing key '{key}'")
    return d[key]


def _num(d: Mapping[str, Any], key: str, where: str, *, positive: bool = False) -> float:
    v = _get(d, key, where)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
        raise ConfigError(f"{where}.{key}: {v!r} is not a finite number")
    if positive and float(v) <= 0.0:
        raise ConfigError(f"{where}.{key}: {v!r} must be positive")
    return float(v)


def _unit(v: Any, where: str) -> Array:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{where}: {v!r} is not a 3-vector")
    n = float(np.linalg.norm(a))
    if abs(n - 1.0) > 1e-6:
        raise ConfigError(f"{where}: {v!r} is not a unit vector (norm {n:.9g})")
    return a / n


def _gates(d: Mapping[str, Any], where: str) -> GatesModel:
    return GatesModel(
        fixed_magnitude=_num(d, "fixed_magnitude_mm_s", where) * 1e-3,
        proportional_magnitude=_num(d, "proportional_magnitude_pct", where) * 1e-2,
        fixed_pointing=_num(d, "fixed_pointing_mm_s", where) * 1e-3,
        proportional_pointing=_num(d, "proportional_pointing_mrad", where) * 1e-3,
    )


def parse_propulsion_config(
    data: Mapping[str, Any],
    *,
    source: str = "",
    gates_main_engine: str | None = None,
    gates_rcs: str | None = None,
    telemetry_model: str | None = None,
) -> PropulsionConfig:
    """Build a :class:`PropulsionConfig` from the YAML mapping (see the file for units).

    Args:
        data: the parsed YAML.
        source: file name for messages.
        gates_main_engine: override of ``gates_model.main_engine`` (a model name).
        gates_rcs: override of ``gates_model.rcs``.
        telemetry_model: telemetry-accuracy model: ``None``/"" or the name of
            ``telemetry_accuracy`` (Roth's, "roth08") for that section, else a key of
            ``telemetry_accuracy_models`` whose values override it (per kind, per key).

    Raises:
        ConfigError: on a missing or out-of-range value, a bad thruster table, or an
            unknown Gates or telemetry model name.
    """
    w = source or "propulsion config"
    sc = _get(data, "spacecraft", w)
    rcs_d = _get(data, "rcs", w)
    thrusters: list[Thruster] = []
    ids: set[int] = set()
    for k, t in enumerate(_get(rcs_d, "thrusters", f"{w}.rcs")):
        tw = f"{w}.rcs.thrusters[{k}]"
        tid = _get(t, "id", tw)
        if not isinstance(tid, int) or tid in ids or tid < 0:
            raise ConfigError(f"{tw}: id {tid!r} is not a new non-negative integer")
        ids.add(tid)
        pos = np.asarray(_get(t, "position_m", tw), dtype=np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ConfigError(f"{tw}: position_m is not a 3-vector")
        pair = t.get("pair")
        thrusters.append(
            Thruster(
                tid,
                pos,
                _unit(_get(t, "direction", tw), f"{tw}.direction"),
                bool(t["coupled"]),
                pair,
            )
        )
    for t in thrusters:
        if t.coupled:
            partner = next((p for p in thrusters if p.id == t.pair), None)
            if partner is None or partner.pair != t.id or not partner.coupled:
                raise ConfigError(f"{w}: coupled thruster {t.id} has no mutual partner")
            if np.linalg.norm(t.direction + partner.direction) > 1e-6:
                raise ConfigError(f"{w}: coupled pair {t.id}/{t.pair} does not cancel")
    rcs = RcsConfig(
        thrust_n=_num(rcs_d, "thrust_n", f"{w}.rcs", positive=True),
        tau_rise_s=_num(rcs_d, "tau_rise_s", f"{w}.rcs", positive=True),
        tau_fall_s=_num(rcs_d, "tau_fall_s", f"{w}.rcs", positive=True),
        thrusters=tuple(thrusters),
        merge_contiguous_pulses=bool(rcs_d.get("merge_contiguous_pulses", True)),
        contiguity_tolerance_s=float(rcs_d.get("contiguity_tolerance_s", 1e-4)),
        on_time_tolerance_s=float(rcs_d.get("on_time_tolerance_s", 1e-6)),
        max_on_time_s=_num(rcs_d, "max_on_time_s", f"{w}.rcs", positive=True),
    )
    me_d = _get(data, "main_engine", w)
    me = MainEngineConfig(
        thrust_n=_num(me_d, "thrust_n", f"{w}.main_engine", positive=True),
        thrust_direction_body=_unit(_get(me_d, "thrust_direction_body", w), f"{w}.main_engine"),
        misalignment_rad=math.radians(_num(me_d, "misalignment_deg", f"{w}.main_engine")),
        offset_turn_axis_body=_unit(_get(me_d, "offset_turn_axis_body", w), f"{w}.main_engine"),
        offset_turn_angle_tolerance_rad=math.radians(
            _num(me_d, "offset_turn_angle_tolerance_deg", f"{w}.main_engine", positive=True)
        ),
    )
    ac_d = _get(data, "accelerometer", w)
    acc = AccelerometerConfig(
        k_sf=_num(ac_d, "k_sf_m_s_per_dn", f"{w}.accelerometer", positive=True),
        z_pre_aim=_num(ac_d, "z_pre_aim", f"{w}.accelerometer", positive=True),
        min_quiescent_s=_num(ac_d, "min_quiescent_s", f"{w}.accelerometer"),
        k_bias_default=_num(ac_d, "k_bias_default_m_s2", f"{w}.accelerometer"),
        min_projection=_num(ac_d, "min_projection", f"{w}.accelerometer", positive=True),
    )
    g_d = _get(data, "gates_model", w)
    models = {
        str(name): _gates(m, f"{w}.gates_model.models.{name}")
        for name, m in _get(g_d, "models", f"{w}.gates_model").items()
    }
    names = {
        EventKind.MAIN_ENGINE_MANEUVER: gates_main_engine or str(_get(g_d, "main_engine", w)),
        EventKind.RCS_MANEUVER: gates_rcs or str(_get(g_d, "rcs", w)),
    }
    for kind, name in names.items():
        if name not in models:
            raise ConfigError(
                f"{w}: Gates model '{name}' for {kind.name} is not one of {sorted(models)}"
            )
    ta, tw, tname, tnames = _telemetry_section(data, w, telemetry_model)
    me_t = _get(ta, "main_engine", tw)
    rm_t = _get(ta, "rcs_maneuver", tw)
    ro_t = _get(ta, "rcs_other", tw)
    frac = _num(ta, "rcs_thrust_calibration_fraction", tw, positive=True)
    if frac < 0.02:
        raise ConfigError(
            f"{tw}.rcs_thrust_calibration_fraction={frac}: Roth §III-C requires at least 2 %"
        )
    rad = math.radians
    rcs_other = AxisSigmas(
        0.0,
        frac,
        rad(_num(ro_t, "ra_normalized_sigma_deg", tw)),
        rad(_num(ro_t, "dec_sigma_deg", tw)),
    )
    by_kind = {
        EventKind.MAIN_ENGINE_MANEUVER: AxisSigmas(
            magnitude_fixed=_num(me_t, "magnitude_sigma_mm_s", tw, positive=True) * 1e-3,
            magnitude_fraction=_opt(me_t, "magnitude_sigma_pct", tw) * 1e-2,
            ra=rad(_num(me_t, "ra_normalized_sigma_deg", tw, positive=True)),
            dec=rad(_num(me_t, "dec_sigma_deg", tw, positive=True)),
            magnitude_bias=_num(me_t, "magnitude_bias_mm_s", tw) * 1e-3,
            ra_bias=rad(_num(me_t, "ra_normalized_bias_deg", tw)),
            dec_bias=rad(_num(me_t, "dec_bias_deg", tw)),
            magnitude_bias_fraction=_opt(me_t, "magnitude_bias_pct", tw) * 1e-2,
        ),
        EventKind.RCS_MANEUVER: AxisSigmas(
            magnitude_fixed=0.0,
            magnitude_fraction=frac,
            ra=rad(_num(rm_t, "ra_normalized_sigma_deg", tw, positive=True)),
            dec=rad(_num(rm_t, "dec_sigma_deg", tw, positive=True)),
            ra_bias=rad(_num(rm_t, "ra_normalized_bias_deg", tw)),
            dec_bias=rad(_num(rm_t, "dec_bias_deg", tw)),
        ),
        EventKind.WHEEL_BIAS: rcs_other,
        EventKind.OTHER_RCS: rcs_other,
    }
    return PropulsionConfig(
        mass_kg=_num(sc, "mass_kg", f"{w}.spacecraft", positive=True),
        rcs=rcs,
        main_engine=me,
        accelerometer=acc,
        gates={k: models[n] for k, n in names.items()},
        gates_names=names,
        gates_models=models,
        telemetry=TelemetryAccuracyConfig(
            by_kind,
            bool(ta.get("apply_biases", False)),
            _num(ta, "propulsion_model_sigma_fraction", tw, positive=True),
            tname,
            tnames,
        ),
        source=source,
    )


def _opt(d: Mapping[str, Any], key: str, where: str) -> float:
    return _num(d, key, where) if isinstance(d, Mapping) and key in d else 0.0


def _telemetry_section(
    data: Mapping[str, Any], w: str, name: str | None
) -> tuple[Mapping[str, Any], str, str, tuple[str, ...]]:
    """The telemetry-accuracy section of model ``name`` (see parse_propulsion_config)."""
    base = _get(data, "telemetry_accuracy", w)
    default = str(base.get("name", DEFAULT_TELEMETRY_MODEL))
    alts = data.get("telemetry_accuracy_models") or {}
    if not isinstance(alts, Mapping):
        raise ConfigError(f"{w}.telemetry_accuracy_models is not a mapping")
    names = (default, *(str(k) for k in alts))
    if not name or name == default:
        return base, f"{w}.telemetry_accuracy", default, names
    if name not in alts:
        raise ConfigError(f"{w}: telemetry accuracy model '{name}' is not one of {list(names)}")
    merged: dict[str, Any] = dict(base)
    for key, value in (alts[name] or {}).items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged, f"{w}.telemetry_accuracy_models.{name}", name, names


def load_propulsion_config(
    path: str | Path | None = None,
    *,
    gates_main_engine: str | None = None,
    gates_rcs: str | None = None,
    telemetry_model: str | None = None,
) -> PropulsionConfig:
    """Read ``config/cassini_propulsion.yaml`` (or ``path``).

    Raises:
        ConfigError: when the file is missing, unreadable or invalid.
    """
    p = Path(path) if path is not None else default_config_path()
    try:
        data = yaml.safe_load(p.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read {p}: {exc}") from exc
    if not isinstance(data, Mapping):
        raise ConfigError(f"{p} is not a YAML mapping")
    return parse_propulsion_config(
        data,
        source=str(p),
        gates_main_engine=gates_main_engine,
        gates_rcs=gates_rcs,
        telemetry_model=telemetry_model,
    )


# --- inputs ----------------------------------------------------------------------------


@dataclass(frozen=True)
class PulseTable:
    """RCS pulses, one row per thruster firing in a control interval.

    Attributes:
        t: (N,) pulse start (= start of its control interval), POSIX s.
        thruster_id: (N,) thruster ids.
        on_time: (N,) pulse widths w, s.
        interval: (N,) length of the control interval, s (NaN when unknown).
        seq: (N,) sequence number of the message the row came from.
    """

    t: Array
    thruster_id: IntArray
    on_time: Array
    interval: Array
    seq: IntArray

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def from_arrays(
        cls,
        t: ArrayLike,
        thruster_id: ArrayLike,
        on_time: ArrayLike,
        interval: ArrayLike | float = math.nan,
        seq: ArrayLike | None = None,
    ) -> PulseTable:
        """Build from arrays (``interval`` may be a scalar)."""
        ta = np.asarray(t, dtype=np.float64).ravel()
        n = ta.shape[0]
        ids = np.asarray(thruster_id, dtype=np.int64).ravel()
        on = np.asarray(on_time, dtype=np.float64).ravel()
        iv = np.broadcast_to(np.asarray(interval, dtype=np.float64), (n,)).copy()
        sq = np.arange(n, dtype=np.int64) if seq is None else np.asarray(seq, dtype=np.int64)
        if not (ids.shape == on.shape == sq.shape == (n,)):
            raise InputError(
                f"pulse table columns differ in length: t {n}, ids {ids.shape}, "
                f"on_time {on.shape}, seq {sq.shape}"
            )
        return cls(ta, ids, on, iv, sq)

    @classmethod
    def from_messages(cls, messages: Sequence[ThrusterPulses]) -> PulseTable:
        """Flatten :class:`~gnc_replay.core.telemetry.ThrusterPulses` records."""
        counts = [len(m.thruster_ids) for m in messages]
        if not messages or sum(counts) == 0:
            return cls.from_arrays([], [], [])
        t = np.repeat([m.stamp_ns / NS_PER_S for m in messages], counts)
        iv = np.repeat([m.interval for m in messages], counts)
        sq = np.repeat([m.seq for m in messages], counts)
        ids = np.concatenate([np.asarray(m.thruster_ids, dtype=np.int64) for m in messages])
        on = np.concatenate([np.asarray(m.on_time, dtype=np.float64) for m in messages])
        return cls.from_arrays(t, ids, on, iv, sq)


@dataclass(frozen=True)
class AccelTable:
    """Accelerometer readings, one row per control interval (Roth eq. 2 inputs).

    Attributes:
        t_end: (N,) end of the interval, POSIX s.
        interval: (N,) Δt since the previous reading, s.
        dn: (N,) data numbers ΔV_DN.
        thrust_direction: (N, 3) flight software's unit thrust direction u_i, body.
        z_pre_aim: (N,) pre-aim projection (NaN or ≤ 0 → configured value).
        delta_z: (N,) gimbal projection term Δz.
        engine_on: (N,) engine firing.
        seq: (N,) message sequence numbers.
    """

    t_end: Array
    interval: Array
    dn: IntArray
    thrust_direction: Array
    z_pre_aim: Array
    delta_z: Array
    engine_on: BoolArray
    seq: IntArray

    def __len__(self) -> int:
        return int(self.t_end.shape[0])

    @classmethod
    def from_arrays(
        cls,
        t_end: ArrayLike,
        interval: ArrayLike,
        dn: ArrayLike,
        thrust_direction: ArrayLike,
        z_pre_aim: ArrayLike,
        delta_z: ArrayLike,
        engine_on: ArrayLike,
        seq: ArrayLike | None = None,
    ) -> AccelTable:
        """Build from arrays (scalars broadcast)."""
        t = np.asarray(t_end, dtype=np.float64).ravel()
        n = t.shape[0]

        def col(a: ArrayLike) -> Array:
            return np.broadcast_to(np.asarray(a, dtype=np.float64), (n,)).copy()

        u = np.broadcast_to(np.asarray(thrust_direction, dtype=np.float64), (n, 3)).copy()
        sq = np.arange(n, dtype=np.int64) if seq is None else np.asarray(seq, dtype=np.int64)
        return cls(
            t,
            col(interval),
            np.broadcast_to(np.asarray(dn, dtype=np.int64), (n,)).copy(),
            u,
            col(z_pre_aim),
            col(delta_z),
            np.broadcast_to(np.asarray(engine_on, dtype=np.bool_), (n,)).copy(),
            sq,
        )

    @classmethod
    def from_messages(cls, messages: Sequence[AccelCounts]) -> AccelTable:
        """Stack :class:`~gnc_replay.core.telemetry.AccelCounts` records."""
        if not messages:
            return cls.from_arrays([], [], [], np.zeros((0, 3)), [], [], [])
        return cls.from_arrays(
            [m.stamp_ns / NS_PER_S for m in messages],
            [m.interval for m in messages],
            [m.delta_v_dn for m in messages],
            np.array([m.thrust_direction for m in messages], dtype=np.float64),
            [m.z_pre_aim for m in messages],
            [m.delta_z for m in messages],
            [m.engine_on for m in messages],
            [m.seq for m in messages],
        )


@dataclass(frozen=True)
class AttitudeHistory:
    """Attitude samples interpolated by slerp.

    Attributes:
        t: (N,) increasing sample times, POSIX s.
        q: (N, 4) attitudes J2000 → body.
        max_gap_s: two samples farther apart than this do not bracket a query; a query
            farther than half of it from the first/last sample has no attitude.
    """

    t: Array
    q: Array
    max_gap_s: float = 5.0

    @classmethod
    def from_arrays(cls, t: ArrayLike, q: ArrayLike, max_gap_s: float = 5.0) -> AttitudeHistory:
        """Validate, sort and normalize.

        Raises:
            InputError: on mismatched shapes or non-finite values.
        """
        ta = np.asarray(t, dtype=np.float64).ravel()
        qa = np.asarray(q, dtype=np.float64).reshape(-1, 4)
        if ta.shape[0] != qa.shape[0]:
            raise InputError(f"{ta.shape[0]} attitude times but {qa.shape[0]} quaternions")
        if not (np.all(np.isfinite(ta)) and np.all(np.isfinite(qa))):
            raise InputError("attitude history has non-finite values")
        order = np.argsort(ta, kind="stable")
        ta, qa = ta[order], qa[order]
        if qa.shape[0]:
            qa = frames.normalize(qa)
        return cls(ta, qa, float(max_gap_s))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def at(self, tq: ArrayLike) -> tuple[Array, BoolArray]:
        """Attitude at query times.

        Returns:
            ``(q, ok)``: (M, 4) quaternions (identity where not ok) and (M,) availability.
        """
        tq_a = np.asarray(tq, dtype=np.float64).ravel()
        m = tq_a.shape[0]
        out = frames.identity((m,))
        n = len(self)
        if n == 0 or m == 0:
            return out, np.zeros(m, dtype=np.bool_)
        half = 0.5 * self.max_gap_s
        ok = (tq_a >= self.t[0] - half) & (tq_a <= self.t[-1] + half)
        if n == 1:
            out[ok] = self.q[0]
            return out, ok
        i = np.clip(np.searchsorted(self.t, tq_a, side="right") - 1, 0, n - 2)
        t0, t1 = self.t[i], self.t[i + 1]
        inside = (tq_a >= t0) & (tq_a <= t1)
        ok &= ~inside | (t1 - t0 <= self.max_gap_s)
        span = np.where(t1 > t0, t1 - t0, 1.0)
        frac = np.clip((tq_a - t0) / span, 0.0, 1.0)
        out[:] = frames.slerp(self.q[i], self.q[i + 1], frac)
        out[~ok] = frames.identity()
        return out, ok


# --- diagnostics -------------------------------------------------------------------------


class RejectionKind(Enum):
    """Why an input sample was rejected (value: a short code for counters)."""

    UNKNOWN_THRUSTER = "unknown_thruster"
    BAD_ON_TIME = "bad_on_time"
    ACCEL_WITHOUT_BURN = "accel_without_burn"
    BAD_ACCEL = "bad_accel"
    NO_ATTITUDE = "no_attitude"
    BAD_INTERVAL = "bad_interval"
    BAD_TIME = "bad_time"


@dataclass(frozen=True)
class Rejection:
    """One rejected input sample.

    Attributes:
        kind: reason class.
        where: topic and sequence number (and thruster) of the sample.
        time_s: sample time, POSIX s.
        message: human-readable diagnostic.
        event_id: event the sample fell in ("" if none).
    """

    kind: RejectionKind
    where: str
    time_s: float
    message: str
    event_id: str = ""


# --- eq. 1: RCS pulses -----------------------------------------------------------------


def effective_pulse_width(on_time: ArrayLike, tau_rise_s: float, tau_fall_s: float) -> Array:
    """Roth eq. 1 bracket: ``w + (1 − e^(−w/τR))(τF − τR)`` (s) of isolated pulses."""
    w = np.asarray(on_time, dtype=np.float64)
    return np.asarray(w + (-np.expm1(-w / tau_rise_s)) * (tau_fall_s - tau_rise_s))


@dataclass(frozen=True)
class RcsPulseResult:
    """Per-row ΔV of a :class:`PulseTable` (rows align with the input).

    Attributes:
        dv_icrf: (N, 3) ΔV of each row, m/s ICRF (zero for coupled or rejected rows).
        dv_body: (N, 3) the same in body coordinates at the pulse.
        effective_width: (N,) eq. 1 effective width attributed to the row, s.
        accepted: (N,) row contributes (uncoupled, valid, attitude known).
        coupled: (N,) row is a coupled (roll-pair) thruster.
        rejections: rejected rows.
        valid: (N,) known thruster and a possible on-time (:func:`validate_pulses`).
    """

    dv_icrf: Array
    dv_body: Array
    effective_width: Array
    accepted: BoolArray
    coupled: BoolArray
    rejections: tuple[Rejection, ...]
    valid: BoolArray


def uncoupled_spans(pulses: PulseTable, res: RcsPulseResult) -> tuple[Array, Array]:
    """Start and end (POSIX s) of the valid uncoupled firings: they disturb the accelerometer,
    so a quiescent sample of eq. 2's k_bias must not overlap one."""
    mask = res.valid & ~res.coupled & (pulses.on_time > 0.0)
    p0 = pulses.t[mask]
    return p0, p0 + pulses.on_time[mask]


def _thruster_lookup(rcs: RcsConfig) -> tuple[IntArray, Array, BoolArray]:
    size = max(t.id for t in rcs.thrusters) + 1
    index = np.full(size, -1, dtype=np.int64)
    dirs = np.zeros((len(rcs.thrusters), 3))
    coupled = np.zeros(len(rcs.thrusters), dtype=np.bool_)
    for k, t in enumerate(rcs.thrusters):
        index[t.id] = k
        dirs[k] = t.direction
        coupled[k] = t.coupled
    return index, dirs, coupled


def validate_pulses(
    pulses: PulseTable,
    rcs: RcsConfig,
    topic: str = "/thrusters/pulses",
    lookup: IntArray | None = None,
) -> tuple[IntArray, BoolArray, list[Rejection]]:
    """Check thruster ids and on-times (``lookup``: id → table index, when precomputed).

    Returns:
        ``(k, valid, rejections)``: thruster table index per row (−1 if unknown), the
        rows that passed, and one :class:`Rejection` per failed row.
    """
    index = _thruster_lookup(rcs)[0] if lookup is None else lookup
    ids = pulses.thruster_id
    known = (ids >= 0) & (ids < index.shape[0])
    k = np.where(known, index[np.clip(ids, 0, index.shape[0] - 1)], -1)
    known &= k >= 0
    w = pulses.on_time
    limit = np.where(
        np.isfinite(pulses.interval) & (pulses.interval > 0.0),
        np.minimum(pulses.interval + rcs.on_time_tolerance_s, rcs.max_on_time_s),
        rcs.max_on_time_s,
    )
    good_w = np.isfinite(w) & (w >= 0.0) & (w <= limit)
    rej: list[Rejection] = []
    for r in np.flatnonzero(~known):
        rej.append(
            Rejection(
                RejectionKind.UNKNOWN_THRUSTER,
                f"{topic} seq {int(pulses.seq[r])}",
                float(pulses.t[r]),
                f"unknown thruster id {int(ids[r])} (configured: "
                f"{sorted(t.id for t in rcs.thrusters)})",
            )
        )
    for r in np.flatnonzero(known & ~good_w):
        rej.append(
            Rejection(
                RejectionKind.BAD_ON_TIME,
                f"{topic} seq {int(pulses.seq[r])} thruster {int(ids[r])}",
                float(pulses.t[r]),
                f"on-time {float(w[r])!r} s outside [0, {float(limit[r]):.6g}] s "
                "(negative, non-finite, or longer than its control interval)",
            )
        )
    return k, known & good_w, rej


def rcs_pulse_dv(
    pulses: PulseTable,
    config: PropulsionConfig,
    attitude: AttitudeHistory,
    topic: str = "/thrusters/pulses",
) -> RcsPulseResult:
    """Roth eq. 1 for every row of a pulse table, vectorized.

    Rows of one thruster that follow each other without a gap (start = previous start +
    on-time, within ``contiguity_tolerance_s``) form one pulse when
    ``merge_contiguous_pulses`` is set: the rise loss is spread over the pieces as the
    exponential dictates and the tail-off term goes to the last piece, so the sum is
    exactly eq. 1 of the whole pulse. The attitude is taken at the middle of each piece.
    """
    rcs = config.rcs
    n = len(pulses)
    k, valid, rej = validate_pulses(pulses, rcs, topic)
    _, dirs, coupled_tab = _thruster_lookup(rcs)
    coupled = np.zeros(n, dtype=np.bool_)
    coupled[valid] = coupled_tab[k[valid]]
    use = valid & ~coupled
    rows = np.flatnonzero(use)
    w_eff = np.zeros(n)
    if rows.size:
        order = np.lexsort((pulses.t[rows], pulses.thruster_id[rows]))
        srt = rows[order]
        w_s = pulses.on_time[srt]
        new, last = _chains(pulses.thruster_id[srt], pulses.t[srt], w_s, rcs)
        e = _chain_offsets(w_s, new, np.zeros(int(np.sum(new))))
        w_eff[srt] = _chain_widths(w_s, e, last, rcs)
    dv_body = np.zeros((n, 3))
    scale = rcs.thrust_n / config.mass_kg
    dv_body[rows] = (w_eff[rows] * scale)[:, None] * dirs[k[rows]]
    q, ok = attitude.at(pulses.t + 0.5 * np.where(np.isfinite(pulses.on_time), pulses.on_time, 0.0))
    missing = use & ~ok
    for r in np.flatnonzero(missing):
        rej.append(
            Rejection(
                RejectionKind.NO_ATTITUDE,
                f"{topic} seq {int(pulses.seq[r])} thruster {int(pulses.thruster_id[r])}",
                float(pulses.t[r]),
                "no attitude at the pulse (outside the attitude history or in a gap)",
            )
        )
    accepted = use & ok
    dv_body[~accepted] = 0.0
    dv_icrf = np.zeros((n, 3))
    if np.any(accepted):
        dv_icrf[accepted] = frames.rotate_to_j2000(q[accepted], dv_body[accepted])
    w_eff[~accepted] = 0.0
    return RcsPulseResult(dv_icrf, dv_body, w_eff, accepted, coupled, tuple(rej), valid)


def _chains(tid_s: IntArray, t_s: Array, w_s: Array, rcs: RcsConfig) -> tuple[BoolArray, BoolArray]:
    """First and last rows of the pulses (contiguous pieces of one thruster) in rows sorted by
    thruster and time."""
    new = np.ones(t_s.size, dtype=np.bool_)
    if rcs.merge_contiguous_pulses:
        new[1:] = (tid_s[1:] != tid_s[:-1]) | (
            np.abs(t_s[1:] - (t_s[:-1] + w_s[:-1])) > rcs.contiguity_tolerance_s
        )
    last = np.ones(t_s.size, dtype=np.bool_)
    last[:-1] = new[1:]
    return new, last


def _chain_offsets(w_s: Array, new: BoolArray, base: Array) -> Array:
    """End offset e of each piece from the start of its pulse (s), from the widths (stamps
    would cost ~0.2 µs of resolution); ``base`` (one per pulse) is the offset of its first
    row here (0, or where an earlier chunk of a stream left it)."""
    chain = np.cumsum(new) - 1
    cs = np.cumsum(w_s)
    first = np.flatnonzero(new)
    return np.asarray(cs - (cs[first] - w_s[first])[chain] + base[chain])


def _chain_widths(w_s: Array, e: Array, last: BoolArray, rcs: RcsConfig) -> Array:
    """Roth eq. 1 effective width of each piece [s, e] of a pulse (s): ``w − τR(e^(−s/τR) −
    e^(−e/τR))``, the last piece also the tail-off ``τF(1 − e^(−e/τR))``; the pieces sum to
    eq. 1 of the whole pulse."""
    s = e - w_s
    tr, tf = rcs.tau_rise_s, rcs.tau_fall_s
    piece = w_s - tr * (np.exp(-s / tr) - np.exp(-e / tr))
    return np.asarray(piece + np.where(last, tf * (-np.expm1(-e / tr)), 0.0))


def virtual_accelerometer_cutoff(
    increments_icrf: ArrayLike, commanded_magnitude: float
) -> int | None:
    """Index of the increment at which an RCS burn's running |ΣΔV| first reaches the
    commanded magnitude (Roth §III-B "virtual accelerometer"), or None if never."""
    inc = np.asarray(increments_icrf, dtype=np.float64).reshape(-1, 3)
    if inc.shape[0] == 0:
        return None
    mags = np.linalg.norm(np.cumsum(inc, axis=0), axis=1)
    hit = np.flatnonzero(mags >= commanded_magnitude)
    return int(hit[0]) if hit.size else None


# --- eq. 2: main-engine accelerometer ------------------------------------------------------


@dataclass(frozen=True)
class BiasEstimate:
    """Accelerometer bias k_bias of eq. 2.

    Attributes:
        k_bias: m/s².
        quiescent_s: quiescent time it was estimated from (0 when defaulted).
        n_samples: samples used.
        estimated: True when from data, False when the configured default.
        sigma: 1σ from DN quantization of the accumulated count (k_sf/quiescent_s), m/s².
    """

    k_bias: float
    quiescent_s: float
    n_samples: int
    estimated: bool
    sigma: float


def estimate_k_bias(dn: ArrayLike, interval: ArrayLike, accel: AccelerometerConfig) -> BiasEstimate:
    """k_bias = k_sf·ΣDN / ΣΔt over quiescent samples, if they span ``min_quiescent_s``."""
    d = np.asarray(dn, dtype=np.float64).ravel()
    dt = np.asarray(interval, dtype=np.float64).ravel()
    total = float(np.sum(dt)) if dt.size else 0.0
    if d.size == 0 or total < accel.min_quiescent_s or total <= 0.0:
        return BiasEstimate(accel.k_bias_default, 0.0, 0, False, math.nan)
    return BiasEstimate(
        accel.k_sf * float(np.sum(d)) / total, total, int(d.size), True, accel.k_sf / total
    )


def me_increment_dv(
    accel: AccelTable,
    rows: IntArray,
    k_bias: float,
    config: PropulsionConfig,
    attitude: AttitudeHistory,
    topic: str = "/accel/counts",
) -> tuple[Array, Array, BoolArray, list[Rejection]]:
    """Roth eq. 2 for the given rows of an accelerometer table.

    Returns:
        ``(dv_icrf, dv_body, ok, rejections)`` for ``rows`` (in that order); rows without
        attitude or with a damaged projection are not ok and are zero.
    """
    ac = config.accelerometer
    z = accel.z_pre_aim[rows]
    z = np.where(np.isfinite(z) & (z > 0.0), z, ac.z_pre_aim)
    proj = z + accel.delta_z[rows]
    u = accel.thrust_direction[rows]
    un = np.linalg.norm(u, axis=1)
    dt = accel.interval[rows]
    good = (
        np.isfinite(proj)
        & (proj >= ac.min_projection)
        & np.isfinite(un)
        & (np.abs(un - 1.0) < 1e-3)
        & np.isfinite(dt)
        & (dt > 0.0)
    )
    rej: list[Rejection] = []
    for j in np.flatnonzero(~good):
        r = int(rows[j])
        rej.append(
            Rejection(
                RejectionKind.BAD_ACCEL,
                f"{topic} seq {int(accel.seq[r])}",
                float(accel.t_end[r]),
                f"damaged accelerometer sample: z_pre_aim + delta_z = {float(proj[j])!r}, "
                f"|u| = {float(un[j])!r}, interval = {float(dt[j])!r} s",
            )
        )
    mag = (ac.k_sf * accel.dn[rows].astype(np.float64) - k_bias * dt) / np.where(good, proj, 1.0)
    u_unit = u / np.where(un > 0.0, un, 1.0)[:, None]
    dv_body = mag[:, None] * u_unit
    q, att_ok = attitude.at(accel.t_end[rows] - 0.5 * np.where(good, dt, 0.0))
    for j in np.flatnonzero(good & ~att_ok):
        r = int(rows[j])
        rej.append(
            Rejection(
                RejectionKind.NO_ATTITUDE,
                f"{topic} seq {int(accel.seq[r])}",
                float(accel.t_end[r]),
                "burn without attitude: no attitude for this accelerometer interval",
            )
        )
    ok = good & att_ok
    dv_body[~ok] = 0.0
    dv_icrf = np.zeros_like(dv_body)
    if np.any(ok):
        dv_icrf[ok] = frames.rotate_to_j2000(q[ok], dv_body[ok])
    return dv_icrf, dv_body, ok, rej


# --- eq. 3: main-engine misalignment -------------------------------------------------------


def misalignment_rotation(
    q_pre_ignition: ArrayLike, anti_offset_axis_body: ArrayLike, angle_rad: float
) -> Array:
    """The matrix of Roth eq. 3 acting on ICRF vectors.

    ``ETOXᵀ Rᵀ Yᵀ STOIᵀ TURN STOI Y R ETOX`` with ``Y R ETOX = R(q_pre_ignition)`` (ICRF →
    body just before ignition), STOI the body → intermediate frame whose z axis is the
    anti-offset-turn axis, and TURN a rotation of the vector by ``angle_rad`` about that z.
    Equals a right-handed rotation by ``angle_rad`` about the anti-offset axis in ICRF.
    """
    z = np.asarray(anti_offset_axis_body, dtype=np.float64)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(z, helper)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    stoi = np.vstack((x, y, z))
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    m = frames.to_matrix(q_pre_ignition)
    return np.asarray(m.T @ stoi.T @ turn @ stoi @ m)


def correct_misalignment(
    dv_biased_icrf: ArrayLike,
    q_pre_ignition: ArrayLike,
    offset_turn_axis_body: ArrayLike,
    angle_rad: float,
) -> Array:
    """Roth eq. 3: remove the main-engine pointing bias from the ME part of a ΔV.

    Args:
        dv_biased_icrf: (..., 3) ME ΔV as the flight software summed it, ICRF.
        q_pre_ignition: attitude just before ignition (J2000 → body).
        offset_turn_axis_body: axis (body) of the offset turn; TURN acts about its
            opposite, the anti-offset-turn axis, which undoes the bias (turning about the
            offset axis itself would double it).
        angle_rad: the misalignment (0.9°).
    """
    axis = -np.asarray(offset_turn_axis_body, dtype=np.float64)
    m = misalignment_rotation(q_pre_ignition, axis, angle_rad)
    v = np.asarray(dv_biased_icrf, dtype=np.float64)
    return np.asarray(np.einsum("ij,...j->...i", m, v))


def offset_turn_from_attitude(q_before: ArrayLike, q_after: ArrayLike) -> tuple[Array, float]:
    """Body axis and angle (rad) of the rotation that took the body from q_before to q_after.

    With ``q_after = q(−φ) ⊗ q_before`` (the body turned by φ, body frame; see
    :func:`gnc_replay.core.frames.step`), returns ``(φ/|φ|, |φ|)``.
    """
    phi = -frames.attitude_error(q_after, q_before)
    angle = float(np.linalg.norm(phi))
    if angle == 0.0:
        return np.zeros(3), 0.0
    return phi / angle, angle


@dataclass(frozen=True)
class MisalignmentCorrection:
    """What eq. 3 did to an event.

    Attributes:
        applied: the correction was applied.
        angle_rad: TURN angle.
        offset_axis_body: offset-turn axis used (TURN acts about its opposite).
        axis_source: "attitude" (measured offset turn) or "config".
        measured_turn_rad: measured offset-turn angle (NaN if not measured).
        dv_biased_icrf: ME part before correction.
        dv_corrected_icrf: ME part after correction.
        rotation_icrf: (3, 3) the eq. 3 matrix acting on ICRF vectors (identity when not
            applied).
        note: why it was not applied, or the fallback taken.
    """

    applied: bool
    angle_rad: float
    offset_axis_body: Array
    axis_source: str
    measured_turn_rad: float
    dv_biased_icrf: Array
    dv_corrected_icrf: Array
    rotation_icrf: Array
    note: str = ""


# --- segmentation ----------------------------------------------------------------------------

PHASE_NAMES: Mapping[Phase, str] = {p: p.name.lower() for p in Phase}
PHASE_NAMES = {**PHASE_NAMES, Phase.NONE: "other"}


@dataclass(frozen=True)
class PhaseRun:
    """A run of one AACS phase inside a segment (ns, end exclusive)."""

    phase: Phase
    control: ControlMode
    start_ns: int
    end_ns: int


@dataclass(frozen=True)
class Segment:
    """A span of the AACS mode timeline that forms one ΔV event.

    Attributes:
        event_id: id from /aacs/mode (synthesized "RCS@<start>" for unnamed activity).
        kind: event kind.
        start_ns, end_ns: span (end exclusive; the end of data for the last one).
        runs: its phase runs.
        commanded_dv_icrf: last valid commanded ΔV in the span, or None.
        named: the id came from the mode topic.
    """

    event_id: str
    kind: EventKind
    start_ns: int
    end_ns: int
    runs: tuple[PhaseRun, ...]
    commanded_dv_icrf: Array | None
    named: bool


def _iso(ns: int) -> str:
    sec, rem = divmod(int(ns), NS_PER_S)
    d = datetime.datetime.fromtimestamp(sec, tz=datetime.UTC)
    return d.strftime("%Y-%m-%dT%H:%M:%S") + f".{rem // 1_000_000:03d}Z"


def _kind_of(runs: Sequence[PhaseRun]) -> EventKind:
    phases = {r.phase for r in runs}
    if any(r.control == ControlMode.MAIN_ENGINE for r in runs) or Phase.OFFSET_TURN in phases:
        return EventKind.MAIN_ENGINE_MANEUVER
    if Phase.BURN in phases:
        return EventKind.RCS_MANEUVER
    if Phase.WHEEL_BIAS in phases:
        return EventKind.WHEEL_BIAS
    return EventKind.OTHER_RCS


def segment(
    modes: Sequence[AacsModeState],
    *,
    start_ns: int | None = None,
    end_ns: int | None = None,
    max_unnamed_span_ns: int | None = None,
) -> list[Segment]:
    """Split the AACS mode timeline into event segments.

    Consecutive records with the same non-empty event id form one event. Records without an
    id, whatever their control mode, form one "other RCS" arc from the first of them to the
    next named record: Roth §III-C treats non-maneuver activity as small forces over arcs,
    not as one event per RWA/RCS switch. An arc longer than ``max_unnamed_span_ns`` is cut
    every ``max_unnamed_span_ns`` from its start. Time before the first record (from
    ``start_ns``) opens the arc of a first unnamed record, or is an arc of its own.

    Args:
        modes: mode records (any order; sorted by stamp here).
        start_ns: beginning of the data (default: first record).
        end_ns: end of the data (default: last record; the last segment ends there).
        max_unnamed_span_ns: longest "other RCS" arc, ns (None: until the next named record).
    """
    recs = sorted(modes, key=lambda m: m.stamp_ns)
    big = np.iinfo(np.int64).max
    t_end = end_ns if end_ns is not None else big
    span = max_unnamed_span_ns if max_unnamed_span_ns and max_unnamed_span_ns > 0 else None
    out: list[Segment] = []
    first = recs[0].stamp_ns if recs else t_end
    lead: list[PhaseRun] = []
    if start_ns is not None and start_ns < first:
        lead = [PhaseRun(Phase.NONE, ControlMode.RWA, start_ns, first)]
        if not recs or recs[0].event_id:
            out += _unnamed_arc(start_ns, first, lead, span, first if first != big else start_ns)
            lead = []
    groups: list[list[AacsModeState]] = []
    for m in recs:
        if groups and groups[-1][0].event_id == m.event_id:
            groups[-1].append(m)
        else:
            groups.append([m])
    for gi, g in enumerate(groups):
        g_end = groups[gi + 1][0].stamp_ns if gi + 1 < len(groups) else max(t_end, g[-1].stamp_ns)
        runs: list[PhaseRun] = []
        for j, m in enumerate(g):
            r_end = g[j + 1].stamp_ns if j + 1 < len(g) else g_end
            if runs and runs[-1].phase == m.phase and runs[-1].control == m.control:
                runs[-1] = PhaseRun(m.phase, m.control, runs[-1].start_ns, r_end)
            else:
                runs.append(PhaseRun(m.phase, m.control, m.stamp_ns, r_end))
        if not g[0].event_id:
            a0 = lead[0].start_ns if gi == 0 and lead else g[0].stamp_ns
            arc = (lead if gi == 0 else []) + runs
            limit = g_end if g_end != big else g[-1].stamp_ns
            out += _unnamed_arc(a0, g_end, arc, span, limit)
            continue
        cmd = next(
            (
                np.asarray(m.commanded_dv_icrf, dtype=np.float64)
                for m in reversed(g)
                if m.commanded_dv_icrf is not None
            ),
            None,
        )
        out.append(
            Segment(g[0].event_id, _kind_of(runs), g[0].stamp_ns, g_end, tuple(runs), cmd, True)
        )
    return out


def _unnamed_arc(
    a0: int, a1: int, runs: Sequence[PhaseRun], span: int | None, limit: int
) -> list[Segment]:
    """An "other RCS" arc [a0, a1) as segments of at most ``span`` ns (cuts before ``limit``)."""
    cuts = [a0]
    if span is not None:
        cuts += range(a0 + span, max(limit, a0), span)
    out = []
    for k, c in enumerate(cuts):
        d = cuts[k + 1] if k + 1 < len(cuts) else a1
        piece = tuple(
            PhaseRun(r.phase, r.control, max(r.start_ns, c), min(r.end_ns, d))
            for r in runs
            if r.start_ns < d and r.end_ns > c
        )
        if not piece:  # a zero-length arc (records sharing a stamp)
            piece = (PhaseRun(Phase.NONE, ControlMode.RWA, c, d),)
        out.append(Segment(f"RCS@{_iso(c)}", EventKind.OTHER_RCS, c, d, piece, None, False))
    return out


# --- uncertainty -----------------------------------------------------------------------------


@dataclass(frozen=True)
class ParameterChoice:
    """Telemetry vs a-priori sigma for one parameter of one event (speed units, m/s).

    Attributes:
        parameter: magnitude, normalized RA or Dec.
        sigma_telemetry: 1σ of the telemetry estimate, m/s (pointing: arc length × |ΔV|).
        sigma_apriori: 1σ of the a-priori (Gates) estimate, m/s; NaN when none.
        chosen: "telemetry" or "apriori".
    """

    parameter: Parameter
    sigma_telemetry: float
    sigma_apriori: float
    chosen: str

    @property
    def sigma(self) -> float:
        """The sigma of the chosen source."""
        return self.sigma_apriori if self.chosen == "apriori" else self.sigma_telemetry


@dataclass(frozen=True)
class EventUncertainty:
    """Estimate and covariance of one event.

    Attributes:
        dv_icrf: (3,) estimate (hybrid of telemetry and a priori per parameter), m/s ICRF.
        covariance_icrf: (3, 3) covariance, (m/s)², ICRF.
        choices: per-parameter choice.
        source: "telemetry", "apriori" or "telemetry+apriori".
    """

    dv_icrf: Array
    covariance_icrf: Array
    choices: tuple[ParameterChoice, ...]
    source: str


def local_frame(v_icrf: ArrayLike) -> tuple[Array, Array, Array]:
    """Unit radial, east (increasing RA) and north (increasing Dec) vectors at a direction."""
    v = np.asarray(v_icrf, dtype=np.float64)
    n = float(np.linalg.norm(v))
    u = v / n if n > 0.0 else np.array([0.0, 0.0, 1.0])
    east = np.array([-u[1], u[0], 0.0])
    en = float(np.linalg.norm(east))
    east = east / en if en > 1e-12 else np.array([0.0, 1.0, 0.0])
    north = np.cross(u, east)
    return u, east, north


def _mag_ra_dec(v: Array) -> tuple[float, float, float]:
    ra, dec = frames.ra_dec_deg(v)
    return float(np.linalg.norm(v)), math.radians(float(ra)), math.radians(float(dec))


def event_uncertainty(
    dv_telemetry_icrf: ArrayLike,
    kind: EventKind,
    config: PropulsionConfig,
    commanded_icrf: ArrayLike | None = None,
) -> EventUncertainty:
    """Per-parameter telemetry-vs-a-priori choice and the ICRF covariance of an event.

    The telemetry model is Roth Table 2 (ME maneuvers), Table 4 with the ≥ 2 % thrust
    calibration on the magnitude (RCS maneuvers), or §III-C (other RCS activity: ≥ 2 %
    magnitude, ~1° pointing). The a priori is the commanded ΔV with the configured Gates
    model of the maneuver kind; it exists only for maneuvers with a commanded ΔV. Where
    its sigma is smaller, that parameter of the estimate is the commanded one.
    """
    tel = np.asarray(dv_telemetry_icrf, dtype=np.float64)
    model = config.telemetry.by_kind[kind]
    t_mag, t_ra, t_dec = _mag_ra_dec(tel)
    if config.telemetry.apply_biases:
        t_mag += model.magnitude_bias + model.magnitude_bias_fraction * t_mag
        t_dec += model.dec_bias
        t_ra += model.ra_bias / max(math.cos(t_dec), 1e-9)
    gates = config.gates.get(kind)
    cmd = None if commanded_icrf is None else np.asarray(commanded_icrf, dtype=np.float64)
    has_apriori = gates is not None and cmd is not None and float(np.linalg.norm(cmd)) > 0.0
    y = float(np.linalg.norm(cmd)) if has_apriori and cmd is not None else t_mag
    sig_tel = {
        Parameter.MAGNITUDE: math.hypot(model.magnitude_fixed, y * model.magnitude_fraction),
        Parameter.RA_NORMALIZED: y * model.ra,
        Parameter.DECLINATION: y * model.dec,
    }
    if has_apriori and gates is not None and cmd is not None:
        c_mag, c_ra, c_dec = _mag_ra_dec(cmd)
        sig_ap = {
            Parameter.MAGNITUDE: float(gates.magnitude_sigma(y)),
            Parameter.RA_NORMALIZED: float(gates.pointing_sigma(y)),
            Parameter.DECLINATION: float(gates.pointing_sigma(y)),
        }
    else:
        c_mag = c_ra = c_dec = math.nan
        sig_ap = dict.fromkeys(Parameter, math.nan)
    choices = tuple(
        ParameterChoice(
            p, sig_tel[p], sig_ap[p], "apriori" if sig_ap[p] < sig_tel[p] else "telemetry"
        )
        for p in Parameter
    )
    pick = {c.parameter: c.chosen == "apriori" for c in choices}
    mag = c_mag if pick[Parameter.MAGNITUDE] else t_mag
    ra = c_ra if pick[Parameter.RA_NORMALIZED] else t_ra
    dec = c_dec if pick[Parameter.DECLINATION] else t_dec
    est = mag * frames.unit_from_ra_dec(math.degrees(ra), math.degrees(dec))
    u, east, north = local_frame(est if mag > 0.0 else tel)
    sig = {c.parameter: c.sigma for c in choices}
    cov = (
        sig[Parameter.MAGNITUDE] ** 2 * np.outer(u, u)
        + sig[Parameter.RA_NORMALIZED] ** 2 * np.outer(east, east)
        + sig[Parameter.DECLINATION] ** 2 * np.outer(north, north)
    )
    used = {c.chosen for c in choices}
    source = "telemetry+apriori" if len(used) == 2 else used.pop()
    return EventUncertainty(np.asarray(est), cov, choices, source)


def maneuver_uncertainty(
    burn_telemetry_icrf: ArrayLike,
    other_telemetry_icrf: ArrayLike,
    kind: EventKind,
    config: PropulsionConfig,
    commanded_icrf: ArrayLike,
) -> EventUncertainty:
    """A maneuver's estimate: its burn chosen per parameter against the commanded burn,
    plus its other components (turns, deadband, post-burn…) from telemetry.

    The Gates model describes the execution error of the commanded burn; the small ΔV of
    the other phases is not commanded (Goodson models it separately), so it is taken from
    telemetry with the ≥ 2 % / ~1° model of non-maneuver RCS activity (Roth §III-C) and
    added, with its covariance, to the burn's.
    """
    burn = event_uncertainty(burn_telemetry_icrf, kind, config, commanded_icrf)
    other = np.asarray(other_telemetry_icrf, dtype=np.float64)
    if float(np.linalg.norm(other)) == 0.0:
        return burn
    extra = event_uncertainty(other, EventKind.OTHER_RCS, config, None)
    return EventUncertainty(
        burn.dv_icrf + other,
        burn.covariance_icrf + extra.covariance_icrf,
        burn.choices,
        burn.source,
    )


def configured_crossovers(config: PropulsionConfig) -> dict[EventKind, tuple[Crossover, ...]]:
    """Magnitudes where the configured telemetry and Gates sigmas cross, per maneuver kind.

    Roth's crossovers (3.9 and 5.6 m/s pointing, 20.5 m/s magnitude) came from the 2007-02
    model; these are the ones of the configured models.
    """
    out: dict[EventKind, tuple[Crossover, ...]] = {}
    for kind, g in config.gates.items():
        t = config.telemetry.by_kind[kind]
        out[kind] = (
            crossover(
                Parameter.MAGNITUDE,
                t.magnitude_fixed,
                t.magnitude_fraction,
                g.fixed_magnitude,
                g.proportional_magnitude,
            ),
            crossover(
                Parameter.RA_NORMALIZED, 0.0, t.ra, g.fixed_pointing, g.proportional_pointing
            ),
            crossover(Parameter.DECLINATION, 0.0, t.dec, g.fixed_pointing, g.proportional_pointing),
        )
    return out


# --- pointing-plane errors (Goodson) -------------------------------------------------------------


@dataclass(frozen=True)
class PointingPlaneError:
    """Execution error of an achieved ΔV in Goodson's pointing-plane frame.

    Frame: Z along the commanded ΔV, X the projection of the spacecraft X axis on the
    plane normal to Z, Y = Z × X.

    Attributes:
        magnitude_error: |achieved| − |commanded|, m/s (overburn positive).
        magnitude_error_fraction: the same over |commanded|.
        x, y: pointing-plane components of the achieved ΔV, m/s.
        angle_rad: angle between achieved and commanded.
        covariance_xy: (2, 2) covariance of (x, y) from the event covariance, (m/s)².
    """

    magnitude_error: float
    magnitude_error_fraction: float
    x: float
    y: float
    angle_rad: float
    covariance_xy: Array


def pointing_plane_frame(commanded_icrf: ArrayLike, sc_x_icrf: ArrayLike) -> Array:
    """Rows X, Y, Z (ICRF) of Goodson's pointing-plane frame."""
    z = np.asarray(commanded_icrf, dtype=np.float64)
    z = z / np.linalg.norm(z)
    xs = np.asarray(sc_x_icrf, dtype=np.float64)
    x = xs - np.dot(xs, z) * z
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x = x / np.linalg.norm(x)
    return np.vstack((x, np.cross(z, x), z))


def pointing_plane_error(
    achieved_icrf: ArrayLike,
    commanded_icrf: ArrayLike,
    sc_x_icrf: ArrayLike,
    covariance_icrf: ArrayLike | None = None,
) -> PointingPlaneError:
    """Goodson's magnitude and pointing-plane error of an achieved ΔV.

    Args:
        achieved_icrf: (3,) achieved (estimated) ΔV, m/s.
        commanded_icrf: (3,) commanded ΔV, m/s (non-zero).
        sc_x_icrf: (3,) spacecraft +X axis in ICRF at the burn attitude.
        covariance_icrf: (3, 3) covariance of the achieved ΔV (optional).

    Raises:
        InputError: when the commanded ΔV is zero.
    """
    a = np.asarray(achieved_icrf, dtype=np.float64)
    c = np.asarray(commanded_icrf, dtype=np.float64)
    cn = float(np.linalg.norm(c))
    if cn == 0.0:
        raise InputError("pointing-plane error needs a non-zero commanded dV")
    f = pointing_plane_frame(c, sc_x_icrf)
    p = f @ a
    cov = np.zeros((3, 3)) if covariance_icrf is None else np.asarray(covariance_icrf)
    cxy = (f @ cov @ f.T)[:2, :2]
    an = float(np.linalg.norm(a))
    angle = math.atan2(math.hypot(p[0], p[1]), p[2])
    return PointingPlaneError(an - cn, (an - cn) / cn, float(p[0]), float(p[1]), angle, cxy)


# --- events -------------------------------------------------------------------------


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


def _phase_index(segments: Sequence[Segment]) -> tuple[IntArray, IntArray, IntArray]:
    starts: list[int] = []
    seg_of: list[int] = []
    run_of: list[int] = []
    for si, s in enumerate(segments):
        for ri, r in enumerate(s.runs):
            starts.append(r.start_ns)
            seg_of.append(si)
            run_of.append(ri)
    return (
        np.asarray(starts, dtype=np.int64),
        np.asarray(seg_of, dtype=np.int64),
        np.asarray(run_of, dtype=np.int64),
    )


def _flat_index(t_s: Array, starts_ns: IntArray) -> IntArray:
    """Index of the phase run containing each time; −1 (the last slot) before the first."""
    t_ns = np.round(t_s * NS_PER_S).astype(np.int64)
    return np.asarray(np.searchsorted(starts_ns, t_ns, side="right") - 1, dtype=np.int64)


def _overlaps(t0: Array, t1: Array, p0: Array, p1: Array) -> BoolArray:
    if p0.size == 0:
        return np.zeros(t0.shape, dtype=np.bool_)
    order = np.argsort(p0)
    p0s, p1s = p0[order], np.maximum.accumulate(p1[order])
    idx = np.searchsorted(p0s, t1, side="left")
    prev_end = np.where(idx > 0, p1s[np.clip(idx - 1, 0, None)], -np.inf)
    return np.asarray(prev_end > t0)


#: Largest |time| a sample may carry, s: int64 nanoseconds end in 2262 (and overflow beyond).
MAX_ABS_TIME_S = 9.2e9


def _take_pulses(p: PulseTable, keep: BoolArray) -> PulseTable:
    return PulseTable(
        p.t[keep], p.thruster_id[keep], p.on_time[keep], p.interval[keep], p.seq[keep]
    )


def _take_accel(a: AccelTable, keep: BoolArray) -> AccelTable:
    return AccelTable(
        a.t_end[keep],
        a.interval[keep],
        a.dn[keep],
        a.thrust_direction[keep],
        a.z_pre_aim[keep],
        a.delta_z[keep],
        a.engine_on[keep],
        a.seq[keep],
    )


def guard_inputs(
    pulses: PulseTable,
    accel: AccelTable,
    pulse_topic: str = "/thrusters/pulses",
    accel_topic: str = "/accel/counts",
) -> tuple[PulseTable, AccelTable, list[Rejection]]:
    """Drop the rows whose times cannot be computed with, before anything sums them.

    A sample time must be finite with \\|t\\| < :data:`MAX_ABS_TIME_S`; a pulse's control
    interval NaN (unknown) or in (0, :data:`~gnc_replay.core.telemetry.MAX_SAMPLE_INTERVAL_S`]
    s; an accelerometer Δt in that range. Anything else (inf, 1e308, zero, negative) is
    damage: the row is rejected (``bad_time``, ``bad_interval``, ``bad_accel``), the rest
    kept. On-times are checked per row by :func:`validate_pulses`.

    Returns:
        ``(pulses, accel, rejections)``: the tables without the rejected rows.
    """
    rej: list[Rejection] = []
    lim = MAX_SAMPLE_INTERVAL_S
    with np.errstate(invalid="ignore"):
        p_time = np.isfinite(pulses.t) & (np.abs(pulses.t) < MAX_ABS_TIME_S)
        iv = pulses.interval
        p_iv = np.isnan(iv) | ((iv > 0.0) & (iv <= lim))
        a_time = np.isfinite(accel.t_end) & (np.abs(accel.t_end) < MAX_ABS_TIME_S)
        a_iv = np.isfinite(accel.interval) & (accel.interval > 0.0) & (accel.interval <= lim)
    for r in np.flatnonzero(~p_time):
        rej.append(
            Rejection(
                RejectionKind.BAD_TIME,
                f"{pulse_topic} seq {int(pulses.seq[r])}",
                math.nan,
                f"pulse time {float(pulses.t[r])!r} s is not a time",
            )
        )
    for r in np.flatnonzero(p_time & ~p_iv):
        rej.append(
            Rejection(
                RejectionKind.BAD_INTERVAL,
                f"{pulse_topic} seq {int(pulses.seq[r])} thruster {int(pulses.thruster_id[r])}",
                float(pulses.t[r]),
                f"control interval {float(iv[r])!r} s is not in (0, {lim:g}] s",
            )
        )
    for r in np.flatnonzero(~a_time):
        rej.append(
            Rejection(
                RejectionKind.BAD_TIME,
                f"{accel_topic} seq {int(accel.seq[r])}",
                math.nan,
                f"accelerometer time {float(accel.t_end[r])!r} s is not a time",
            )
        )
    for r in np.flatnonzero(a_time & ~a_iv):
        rej.append(
            Rejection(
                RejectionKind.BAD_ACCEL,
                f"{accel_topic} seq {int(accel.seq[r])}",
                float(accel.t_end[r]),
                f"damaged accelerometer sample: interval {float(accel.interval[r])!r} s "
                f"is not in (0, {lim:g}] s",
            )
        )
    keep_p, keep_a = p_time & p_iv, a_time & a_iv
    if not np.all(keep_p):
        pulses = _take_pulses(pulses, keep_p)
    if not np.all(keep_a):
        accel = _take_accel(accel, keep_a)
    return pulses, accel, rej


def compute_events(
    modes: Sequence[AacsModeState],
    pulses: PulseTable,
    accel: AccelTable,
    attitude: AttitudeHistory,
    config: PropulsionConfig,
    *,
    start_ns: int | None = None,
    end_ns: int | None = None,
    pulse_topic: str = "/thrusters/pulses",
    accel_topic: str = "/accel/counts",
    other_rcs_max_span_s: float | None = None,
) -> DvResult:
    """ΔV events of a stretch of telemetry (Roth eq. 1–3, segmentation, uncertainty).

    Args:
        modes: AACS mode records covering the stretch.
        pulses: RCS pulses.
        accel: accelerometer readings.
        attitude: attitude history (J2000 → body) covering the samples.
        config: propulsion configuration.
        start_ns, end_ns: span of the data (defaults: from the samples and modes).
        pulse_topic, accel_topic: names used in diagnostics.
        other_rcs_max_span_s: longest "other RCS" arc, s (see :func:`segment`; None: up
            to the next named event).

    Returns:
        Events (segments with ΔV input, and every named maneuver), per-row increments,
        rejections and counters. Bad samples (:func:`guard_inputs`, :func:`validate_pulses`,
        eq. 2 checks) are rejected and counted and their event flagged; nothing else is
        lost.

    Raises:
        InputError: when a mode record or ``start_ns``/``end_ns`` is not a time
            (\\|t\\| ≥ :data:`MAX_ABS_TIME_S`).
    """
    limit_ns = round(MAX_ABS_TIME_S * NS_PER_S)
    for m in modes:
        if not -limit_ns < m.stamp_ns < limit_ns:
            raise InputError(f"/aacs/mode seq {m.seq}: stamp {m.stamp_ns} ns is not a time")
    for name, v in (("start_ns", start_ns), ("end_ns", end_ns)):
        if v is not None and not -limit_ns < v < limit_ns:
            raise InputError(f"compute_events: {name}={v} is not a time")
    n_pulses_in, n_accel_in = len(pulses), len(accel)
    pulses, accel, entry_rej = guard_inputs(pulses, accel, pulse_topic, accel_topic)
    t_all = np.concatenate((pulses.t, accel.t_end - accel.interval))
    if start_ns is None and t_all.size:
        start_ns = math.floor(float(np.min(t_all)) * NS_PER_S)
    if end_ns is None:
        with np.errstate(invalid="ignore"):
            on_ok = (pulses.on_time >= 0.0) & (pulses.on_time <= config.rcs.max_on_time_s)
        ends = np.concatenate((pulses.t + np.where(on_ok, pulses.on_time, 0.0), accel.t_end))
        cands = [math.ceil(float(np.max(ends)) * NS_PER_S) + 1] if ends.size else []
        cands += [m.stamp_ns + 1 for m in modes]
        end_ns = max(cands) if cands else 0
    span_ns = (
        round(other_rcs_max_span_s * NS_PER_S)
        if other_rcs_max_span_s is not None and math.isfinite(other_rcs_max_span_s)
        else None
    )
    segs = segment(modes, start_ns=start_ns, end_ns=end_ns, max_unnamed_span_ns=span_ns)
    starts_ns, seg_of, run_of = _phase_index(segs)
    n_flat = int(starts_ns.size)
    seg_of_x = np.append(seg_of, -1)
    run_of_x = np.append(run_of, -1)
    counts: Counter[str] = Counter()
    rejections: list[Rejection] = []
    seg_rej: dict[int, Counter[str]] = {}
    seg_first: dict[tuple[int, str], str] = {}
    seg_flags: dict[int, list[str]] = {}

    def flag(si: int, reason: str) -> None:
        if si >= 0 and reason not in seg_flags.setdefault(si, []):
            seg_flags[si].append(reason)

    def reject(r: Rejection, si: int) -> None:
        rejections.append(
            Rejection(r.kind, r.where, r.time_s, r.message, segs[si].event_id if si >= 0 else "")
        )
        counts[r.kind.value] += 1
        if si >= 0:
            seg_rej.setdefault(si, Counter())[r.kind.value] += 1
            seg_first.setdefault((si, r.kind.value), f"{r.where}: {r.message}")

    def reject_all(rs: Sequence[Rejection]) -> None:
        times = np.array([r.time_s for r in rs], dtype=np.float64)
        known = np.isfinite(times)
        r_flat = np.full(times.shape, -1, dtype=np.int64)
        r_flat[known] = _flat_index(times[known], starts_ns)
        for r, fi in zip(rs, r_flat, strict=True):
            reject(r, int(seg_of_x[fi]))

    reject_all(entry_rej)
    # eq. 1 for every pulse row
    rcs_res = rcs_pulse_dv(pulses, config, attitude, pulse_topic)
    p_flat = _flat_index(pulses.t, starts_ns)
    reject_all(rcs_res.rejections)
    acc = rcs_res.accepted
    counts["pulses"] = n_pulses_in
    counts["pulses_accepted"] = int(np.sum(acc))
    counts["pulses_coupled"] = int(np.sum(rcs_res.coupled))

    # accelerometer rows: burn, quiescent, idle, or rejected
    a_mid = accel.t_end - 0.5 * accel.interval
    a_flat = _flat_index(a_mid, starts_ns)
    burn_flat = np.array(
        [
            segs[int(si)].kind == EventKind.MAIN_ENGINE_MANEUVER
            and (
                segs[int(si)].runs[int(ri)].phase == Phase.BURN
                or segs[int(si)].runs[int(ri)].control == ControlMode.MAIN_ENGINE
            )
            for si, ri in zip(seg_of, run_of, strict=True)
        ]
        + [False],
        dtype=np.bool_,
    )
    in_burn = burn_flat[a_flat]
    a_seg = seg_of_x[a_flat]
    for j in np.flatnonzero(accel.engine_on & ~in_burn):
        reject(
            Rejection(
                RejectionKind.ACCEL_WITHOUT_BURN,
                f"{accel_topic} seq {int(accel.seq[j])}",
                float(accel.t_end[j]),
                f"accelerometer counts ({int(accel.dn[j])} DN, engine on) outside any "
                "main-engine burn phase",
            ),
            int(a_seg[j]),
        )
    counts["accel_samples"] = n_accel_in
    counts["accel_idle"] = int(np.sum(~accel.engine_on & ~in_burn))

    # increments: RCS rows now, ME rows per maneuver below
    inc_t0 = [pulses.t[acc]]
    inc_t1 = [
        pulses.t[acc] + np.where(np.isfinite(pulses.interval), pulses.interval, pulses.on_time)[acc]
    ]
    inc_dv = [rcs_res.dv_icrf[acc]]
    inc_src = [np.full(int(np.sum(acc)), int(Source.RCS), dtype=np.int64)]
    inc_flat = [p_flat[acc]]

    # per phase run: RCS sums (vectorized group-by on the flat run index)
    slot = np.where(p_flat >= 0, p_flat, n_flat)[acc]
    rcs_sum = np.zeros((n_flat + 1, 3))
    np.add.at(rcs_sum, slot, rcs_res.dv_icrf[acc])
    rcs_n = np.bincount(slot, minlength=n_flat + 1)
    rcs_t0 = np.full(n_flat + 1, np.inf)
    rcs_t1 = np.full(n_flat + 1, -np.inf)
    np.minimum.at(rcs_t0, slot, pulses.t[acc])
    np.maximum.at(rcs_t1, slot, (pulses.t + np.nan_to_num(pulses.on_time))[acc])

    p0, p1 = uncoupled_spans(pulses, rcs_res)

    flat_first = np.searchsorted(seg_of, np.arange(len(segs)), side="left")
    me_parts: dict[int, tuple[dict[tuple[Phase, Source], list[Any]], Any, Any]] = {}
    for si, sg in enumerate(segs):
        if sg.kind != EventKind.MAIN_ENGINE_MANEUVER:
            continue
        comps: dict[tuple[Phase, Source], list[Any]] = {}
        burn_runs = [
            r for r in sg.runs if r.phase == Phase.BURN or r.control == ControlMode.MAIN_ENGINE
        ]
        if not burn_runs:
            flag(si, "main-engine maneuver without a burn phase")
        mine = a_seg == si
        fired = np.flatnonzero(mine & in_burn & accel.engine_on)
        # ignition: start of the first engine-on interval (else the burn phase start)
        if fired.size:
            t_ign = float(np.min(accel.t_end[fired] - accel.interval[fired]))
            ignition_ns = round(t_ign * NS_PER_S)
        else:
            ignition_ns = burn_runs[0].start_ns if burn_runs else sg.start_ns
            t_ign = ignition_ns / NS_PER_S
        # quiescent: engine-off samples of this maneuver before ignition (also those of
        # the burn phase's pre-aim lead), with no uncoupled RCS pulse during them
        quiet = np.flatnonzero(mine & ~accel.engine_on & (accel.t_end <= t_ign + 1e-6))
        quiet = quiet[np.isfinite(accel.interval[quiet]) & (accel.interval[quiet] > 0.0)]
        if quiet.size:
            q_t1 = accel.t_end[quiet]
            quiet = quiet[~_overlaps(q_t1 - accel.interval[quiet], q_t1, p0, p1)]
        bias = estimate_k_bias(accel.dn[quiet], accel.interval[quiet], config.accelerometer)
        counts["accel_quiescent"] += bias.n_samples
        if not bias.estimated:
            flag(si, "no quiescent accelerometer period before the burn: configured k_bias used")
        burn_rows = np.flatnonzero(mine & in_burn & (accel.t_end > t_ign + 1e-6))
        correction: MisalignmentCorrection | None = None
        if burn_rows.size == 0 and burn_runs:
            flag(si, "burn phase without accelerometer counts")
        if burn_rows.size:
            dv_i, _, ok, rej = me_increment_dv(
                accel, burn_rows, bias.k_bias, config, attitude, accel_topic
            )
            for r in rej:
                reject(r, si)
            counts["accel_burn_accepted"] += int(np.sum(ok))
            correction = _misalignment(sg, dv_i[ok].sum(axis=0), ignition_ns, attitude, config)
            if not correction.applied:
                flag(si, f"misalignment correction not applied: {correction.note}")
            dv_corr = dv_i @ correction.rotation_icrf.T
            okr = burn_rows[ok]
            inc_t0.append(accel.t_end[okr] - accel.interval[okr])
            inc_t1.append(accel.t_end[okr])
            inc_dv.append(dv_corr[ok])
            inc_src.append(np.full(okr.size, int(Source.MAIN_ENGINE), dtype=np.int64))
            inc_flat.append(a_flat[okr])
            for fi in np.unique(a_flat[okr]):
                sel = ok & (a_flat[burn_rows] == fi)
                rws = burn_rows[sel]
                _merge_component(
                    comps,
                    (sg.runs[int(run_of_x[fi])].phase, Source.MAIN_ENGINE),
                    [
                        dv_corr[sel].sum(axis=0),
                        int(rws.size),
                        float(np.min(accel.t_end[rws] - accel.interval[rws])),
                        float(np.max(accel.t_end[rws])),
                    ],
                )
        me_parts[si] = (comps, correction, bias)

    # impulsive epoch per segment: |ΔV|-weighted mean increment time
    all_flat = np.concatenate(inc_flat)
    all_slot = np.where(all_flat >= 0, all_flat, n_flat)
    all_w = np.linalg.norm(np.concatenate(inc_dv).reshape(-1, 3), axis=1)
    all_mid = 0.5 * (np.concatenate(inc_t0) + np.concatenate(inc_t1))
    ep_w = np.bincount(all_slot, weights=all_w, minlength=n_flat + 1)
    ep_wt = np.bincount(all_slot, weights=all_w * all_mid, minlength=n_flat + 1)

    events: list[DvEvent] = []
    seg_event = np.full(len(segs) + 1, -1, dtype=np.int64)
    for si, sg in enumerate(segs):
        first = int(flat_first[si])
        flats = range(first, first + len(sg.runs))
        comps, correction, bias = me_parts.get(si, ({}, None, None))
        comps = dict(comps)
        for fi in flats:
            if rcs_n[fi]:
                _merge_component(
                    comps,
                    (sg.runs[fi - first].phase, Source.RCS),
                    [rcs_sum[fi].copy(), int(rcs_n[fi]), float(rcs_t0[fi]), float(rcs_t1[fi])],
                )
        maneuver = sg.kind in (EventKind.MAIN_ENGINE_MANEUVER, EventKind.RCS_MANEUVER)
        if not comps and not (sg.named and maneuver):
            continue
        if not comps:
            flag(si, "maneuver without any dV input")
        for kind_code, n in sorted(seg_rej.get(si, Counter()).items()):
            flag(si, f"{n} sample(s) rejected, {kind_code} (first: {seg_first[(si, kind_code)]})")
        components = tuple(
            DvComponent(
                PHASE_NAMES[ph],
                ph,
                src,
                round(v[2] * NS_PER_S),
                round(v[3] * NS_PER_S),
                np.asarray(v[0], dtype=np.float64),
                int(v[1]),
            )
            for (ph, src), v in sorted(comps.items(), key=lambda kv: (kv[1][2], kv[0][1]))
        )
        tel = np.sum([c.dv_icrf for c in components], axis=0) if components else np.zeros(3)
        cmd = sg.commanded_dv_icrf if maneuver else None
        burn_tel = np.zeros(3)
        for c in components:
            if c.phase == Phase.BURN:
                burn_tel = burn_tel + c.dv_icrf
        if cmd is not None and maneuver:
            unc = maneuver_uncertainty(burn_tel, tel - burn_tel, sg.kind, config, cmd)
        else:
            unc = event_uncertainty(tel, sg.kind, config, None)
        va = None
        if sg.kind == EventKind.RCS_MANEUVER and cmd is not None:
            burn_flats = [fi for fi in flats if sg.runs[fi - first].phase == Phase.BURN]
            rows = np.flatnonzero(acc & np.isin(p_flat, burn_flats))
            if rows.size:
                per_interval = _per_interval_magnitudes(pulses.t[rows], rcs_res.dv_icrf[rows])
                cm = float(np.linalg.norm(cmd))
                bm = float(np.linalg.norm(rcs_res.dv_icrf[rows].sum(axis=0)))
                tol = float(np.max(per_interval)) + 1e-3 * cm
                va = VirtualAccelerometerCheck(cm, bm, bm - cm, tol, abs(bm - cm) <= tol)
        pp = None
        if cmd is not None and float(np.linalg.norm(cmd)) > 0.0:
            qb, okb = attitude.at([_burn_time_ns(sg) / NS_PER_S])
            if okb[0]:
                sc_x = frames.rotate_to_j2000(qb[0], [1.0, 0.0, 0.0])
                pp = pointing_plane_error(unc.dv_icrf, cmd, sc_x, unc.covariance_icrf)
        w_sum = float(np.sum(ep_w[first : first + len(sg.runs)]))
        epoch = (
            round(float(np.sum(ep_wt[first : first + len(sg.runs)])) / w_sum * NS_PER_S)
            if w_sum > 0.0
            else (sg.start_ns + sg.end_ns) // 2
        )
        seg_event[si] = len(events)
        events.append(
            DvEvent(
                event_id=sg.event_id,
                kind=sg.kind,
                start_ns=sg.start_ns,
                end_ns=sg.end_ns,
                epoch_ns=epoch,
                dv_icrf=unc.dv_icrf,
                dv_telemetry_icrf=np.asarray(tel, dtype=np.float64),
                covariance_icrf=unc.covariance_icrf,
                components=components,
                uncertainty=unc,
                commanded_dv_icrf=cmd,
                pointing_plane=pp,
                misalignment=correction,
                k_bias=bias,
                virtual_accelerometer=va,
                flag_reasons=tuple(seg_flags.get(si, ())),
                n_rejected=sum(seg_rej.get(si, Counter()).values()),
            )
        )
    t0a = np.concatenate(inc_t0)
    order = np.argsort(t0a, kind="stable")
    increments = IncrementTable(
        t0a[order],
        np.concatenate(inc_t1)[order],
        np.concatenate(inc_dv).reshape(-1, 3)[order],
        np.concatenate(inc_src)[order],
        seg_event[seg_of_x[all_flat]][order],
    )
    counts["events"] = len(events)
    counts["events_flagged"] = sum(1 for e in events if e.flagged)
    counts["rejected"] = len(rejections)
    return DvResult(tuple(events), increments, tuple(rejections), dict(counts))


def _merge_component(
    comps: dict[tuple[Phase, Source], list[Any]], key: tuple[Phase, Source], add: list[Any]
) -> None:
    if key in comps:
        c = comps[key]
        comps[key] = [c[0] + add[0], c[1] + add[1], min(c[2], add[2]), max(c[3], add[3])]
    else:
        comps[key] = add


def _misalignment(
    sg: Segment,
    me_biased: Array,
    ignition_ns: int,
    attitude: AttitudeHistory,
    config: PropulsionConfig,
) -> MisalignmentCorrection:
    me = config.main_engine
    axis = me.offset_turn_axis_body
    source = "config"
    measured = math.nan
    note = ""
    offset = [r for r in sg.runs if r.phase == Phase.OFFSET_TURN]
    if offset:
        q, ok = attitude.at([offset[0].start_ns / NS_PER_S, offset[0].end_ns / NS_PER_S])
        if ok[0] and ok[1]:
            ax, measured = offset_turn_from_attitude(q[0], q[1])
            if abs(measured - me.misalignment_rad) <= me.offset_turn_angle_tolerance_rad:
                axis, source = ax, "attitude"
            else:
                note = (
                    f"measured offset turn {math.degrees(measured):.3f} deg differs from "
                    f"{math.degrees(me.misalignment_rad):.3f} deg; configured axis used"
                )
        else:
            note = "no attitude across the offset turn; configured axis used"
    qi, oki = attitude.at([ignition_ns / NS_PER_S])
    if not oki[0]:
        return MisalignmentCorrection(
            False,
            me.misalignment_rad,
            axis,
            source,
            measured,
            me_biased,
            me_biased,
            np.eye(3),
            "no attitude just before ignition",
        )
    m = misalignment_rotation(qi[0], -axis, me.misalignment_rad)
    return MisalignmentCorrection(
        True, me.misalignment_rad, axis, source, measured, me_biased, m @ me_biased, m, note
    )


def _burn_time_ns(sg: Segment) -> int:
    burn = [r for r in sg.runs if r.phase == Phase.BURN]
    return burn[0].start_ns if burn else sg.start_ns


def _per_interval_magnitudes(t: Array, dv: Array) -> Array:
    keys, inv = np.unique(np.round(t * NS_PER_S).astype(np.int64), return_inverse=True)
    sums = np.zeros((keys.size, 3))
    np.add.at(sums, inv, dv)
    return np.asarray(np.linalg.norm(sums, axis=1))


# --- streaming ---------------------------------------------------------------------------

_T = TypeVar("_T")


class TimeBuffer(Generic[_T]):
    """Items in time order (integer ns keys): appends and pruning amortized O(1), windows by
    bisection. An item older than the newest is inserted in place."""

    def __init__(self) -> None:
        self._keys: list[int] = []
        self._items: list[_T] = []
        self._head = 0

    def __len__(self) -> int:
        return len(self._keys) - self._head

    def add(self, key: int, item: _T) -> None:
        """Insert ``item`` at ``key`` (after the items of equal key)."""
        if len(self) == 0 or key >= self._keys[-1]:
            self._keys.append(key)
            self._items.append(item)
        else:
            i = bisect.bisect_right(self._keys, key, lo=self._head)
            self._keys.insert(i, key)
            self._items.insert(i, item)

    @property
    def last_key(self) -> int | None:
        """Largest key, or None when empty."""
        return self._keys[-1] if len(self) else None

    @property
    def last(self) -> _T | None:
        """The item of the largest key (the last added of them), or None when empty."""
        return self._items[-1] if len(self) else None

    @property
    def first_key(self) -> int | None:
        """Smallest key, or None when empty."""
        return self._keys[self._head] if len(self) else None

    def window(self, lo: int, hi: int) -> list[_T]:
        """Items with ``lo <= key < hi``, in key order."""
        a = bisect.bisect_left(self._keys, lo, lo=self._head)
        b = bisect.bisect_left(self._keys, hi, lo=a)
        return self._items[a:b]

    def around(self, lo: int, hi: int) -> tuple[list[int], list[_T]]:
        """Keys and items with ``lo <= key <= hi`` and one neighbour on each side."""
        a = max(bisect.bisect_left(self._keys, lo, lo=self._head) - 1, self._head)
        b = min(bisect.bisect_right(self._keys, hi, lo=a) + 1, len(self._keys))
        return self._keys[a:b], self._items[a:b]

    def last_before(self, key: int) -> _T | None:
        """The last item with a key < ``key``, or None."""
        i = bisect.bisect_left(self._keys, key, lo=self._head)
        return self._items[i - 1] if i > self._head else None

    def prune(self, cut: int, keep: int = 0) -> None:
        """Drop the items with key < ``cut`` except the last ``keep`` of them."""
        i = bisect.bisect_left(self._keys, cut, lo=self._head) - keep
        self._head = max(i, self._head)
        if self._head > 1024 and self._head * 2 > len(self._keys):
            del self._keys[: self._head]
            del self._items[: self._head]
            self._head = 0


class AttitudeBuffer(TimeBuffer[Array]):
    """Attitude samples (J2000 → body quaternions, as received) by stamp, ns."""

    def __init__(self, max_gap_s: float = 5.0) -> None:
        super().__init__()
        self.max_gap_s = float(max_gap_s)

    def history(self, lo_ns: int, hi_ns: int) -> AttitudeHistory:
        """The samples from ``lo_ns`` to ``hi_ns`` with one neighbour on each side: for any
        query in that span it interpolates exactly as the whole buffer would.

        Raises:
            InputError: on non-finite samples.
        """
        keys, qs = self.around(lo_ns, hi_ns)
        t = np.asarray(keys, dtype=np.int64) / NS_PER_S
        return AttitudeHistory.from_arrays(
            t, np.asarray(qs, dtype=np.float64).reshape(-1, 4), self.max_gap_s
        )


@dataclass(frozen=True)
class Increments:
    """ΔV per control interval: the sum of the rows whose interval ends at each stamp.

    Attributes:
        stamp_ns: (N,) interval ends, UTC POSIX ns, increasing.
        dv_icrf: (N, 3) m/s ICRF (ME rows misalignment-corrected).
    """

    stamp_ns: IntArray
    dv_icrf: Array

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

    @classmethod
    def of_rows(cls, stamp_ns: ArrayLike, dv_icrf: ArrayLike) -> Increments:
        """Sum rows (interval end ns, ΔV) per interval end."""
        keys, inv = np.unique(np.asarray(stamp_ns, dtype=np.int64), return_inverse=True)
        sums = np.zeros((keys.size, 3))
        np.add.at(sums, inv.ravel(), np.asarray(dv_icrf, dtype=np.float64).reshape(-1, 3))
        return cls(np.asarray(keys, dtype=np.int64), sums)

    @classmethod
    def empty(cls) -> Increments:
        """No increment."""
        return cls(np.zeros(0, dtype=np.int64), np.zeros((0, 3)))


def per_interval(table: IncrementTable) -> Increments:
    """The rows of a :class:`DvResult`'s increments summed per control interval (what
    ``/dv/increment`` carries)."""
    return Increments.of_rows(_ns(table.t_end), table.dv_icrf)


def _ns(t_s: Array) -> IntArray:
    return np.asarray(np.round(t_s * NS_PER_S).astype(np.int64))


class IncrementStream:
    """``/dv/increment`` live: the per-interval ΔV of one open event window, each interval
    computed once, as soon as its input is complete, with the values :func:`compute_events`
    gives the closed window.

    Feed it the window's records (stamps ≥ ``start_ns``) as they arrive and call
    :meth:`advance` with the horizon up to which the input is complete (the node: latest
    attitude − ``settle_s``). Every input of an interval is causal: eq. 1's share of a pulse
    held open across intervals needs its pieces so far and whether the next interval
    continues it (known once the input has passed the piece's end); eq. 2's k_bias comes
    from the quiescent samples before ignition and eq. 3's rotation from the attitude at
    ignition and across the offset turn, all known at the first engine-on sample. Each row
    is processed once (cost linear in the window's length); a row still open (a piece that
    may continue, a burn-phase sample before ignition is seen) holds back its interval and
    every later one. Assumes the input arrives in time order, as a replay sends it; input
    that does not is only in the closed window's :func:`compute_events`, which the caller
    compares with what was streamed.

    Args:
        config: propulsion configuration.
        start_ns: start of the window, UTC POSIX ns.
        event_id: the window's event id ("" for unnamed RCS activity: no main engine).
    """

    def __init__(self, config: PropulsionConfig, start_ns: int, event_id: str = "") -> None:
        self.config = config
        self.start_ns = int(start_ns)
        self.event_id = event_id
        self.horizon_ns = int(start_ns)
        self._index, self._dirs, self._coupled = _thruster_lookup(config.rcs)
        self._pulses: list[ThrusterPulses] = []
        self._accel: list[AccelCounts] = []
        self._modes: list[AacsModeState] = []
        self._carry = PulseTable.from_arrays([], [], [])
        self._carry_base = np.zeros(0)
        self._carry_due = math.inf  # a carried piece may end its pulse once the horizon passes
        self._spans: list[tuple[Array, Array]] = []
        self._quiet: list[AccelCounts] = []
        self._held: list[AccelCounts] = []
        self._ignition_s: float | None = None
        self._k_bias = config.accelerometer.k_bias_default
        self._rotation = np.eye(3)
        self._out_keys: list[IntArray] = []
        self._out_dv: list[Array] = []
        #: pulse rows taken through eq. 1 (an open piece again at each advance): the work done
        self.rows_processed = 0

    def add_pulses(self, p: ThrusterPulses) -> None:
        """A pulse record of the window (one with a damaged interval is left to the batch,
        which rejects it)."""
        iv = p.interval
        if math.isnan(iv) or 0.0 < iv <= MAX_SAMPLE_INTERVAL_S:
            self._pulses.append(p)

    def add_accel(self, a: AccelCounts) -> None:
        """An accelerometer record of the window (one with a damaged interval: see above)."""
        if 0.0 < a.interval <= MAX_SAMPLE_INTERVAL_S:
            self._accel.append(a)

    def add_mode(self, m: AacsModeState) -> None:
        """A mode record of the window (its own event id)."""
        self._modes.append(m)

    def advance(self, horizon_ns: int, attitude: AttitudeBuffer) -> Increments:
        """Compute what the input up to ``horizon_ns`` settles; return the intervals that
        are complete and not returned before.

        Raises:
            InputError: on a non-finite attitude sample.
        """
        if horizon_ns <= self.horizon_ns:
            return _NO_INCREMENTS
        self.horizon_ns = int(horizon_ns)
        h = horizon_ns / NS_PER_S
        ready_p = [p for p in self._pulses if p.stamp_ns <= horizon_ns] if self._pulses else []
        if ready_p:
            self._pulses = [p for p in self._pulses if p.stamp_ns > horizon_ns]
        if ready_p or (len(self._carry) and h > self._carry_due):
            self._rcs(PulseTable.from_messages(ready_p), h, attitude)
        if self.event_id and self._accel:
            ready_a = [a for a in self._accel if a.stamp_ns <= horizon_ns]
            if ready_a:
                self._accel = [a for a in self._accel if a.stamp_ns > horizon_ns]
                self._main_engine(ready_a, attitude)
        return self._emit()

    # eq. 1 -----------------------------------------------------------------------------
    def _rcs(self, fresh: PulseTable, h: float, attitude: AttitudeBuffer) -> None:
        rcs = self.config.rcs
        c = self._carry
        p = PulseTable(
            np.concatenate((c.t, fresh.t)),
            np.concatenate((c.thruster_id, fresh.thruster_id)),
            np.concatenate((c.on_time, fresh.on_time)),
            np.concatenate((c.interval, fresh.interval)),
            np.concatenate((c.seq, fresh.seq)),
        )
        base = np.concatenate((self._carry_base, np.zeros(len(fresh))))
        self.rows_processed += len(p)
        k, valid, _ = validate_pulses(p, rcs, lookup=self._index)
        coupled = np.zeros(len(p), dtype=np.bool_)
        coupled[valid] = self._coupled[k[valid]]
        use = valid & ~coupled
        if self.event_id and self._ignition_s is None:
            fresh_use = use.copy()
            fresh_use[: len(c)] = False
            fresh_use &= p.on_time > 0.0
            self._spans.append((p.t[fresh_use], p.t[fresh_use] + p.on_time[fresh_use]))
        rows = np.flatnonzero(use)
        if rows.size == 0:
            self._carry, self._carry_base = PulseTable.from_arrays([], [], []), np.zeros(0)
            self._carry_due = math.inf
            return
        srt = rows[np.lexsort((p.t[rows], p.thruster_id[rows]))]
        t, w = p.t[srt], p.on_time[srt]
        new, last = _chains(p.thruster_id[srt], t, w, rcs)
        e = _chain_offsets(w, new, base[srt][new])
        # a pulse's last piece so far is open while its continuation may still arrive
        open_ = last & (t + w + rcs.contiguity_tolerance_s >= h)
        keep = srt[open_]
        self._carry = PulseTable(
            p.t[keep], p.thruster_id[keep], p.on_time[keep], p.interval[keep], p.seq[keep]
        )
        self._carry_base = (e - w)[open_]
        self._carry_due = (
            float(np.min(t[open_] + w[open_])) + rcs.contiguity_tolerance_s
            if np.any(open_)
            else math.inf
        )
        done = ~open_
        if not np.any(done):
            return
        rows_d = srt[done]
        width = _chain_widths(w[done], e[done], last[done], rcs)
        scale = rcs.thrust_n / self.config.mass_kg
        dv_body = (width * scale)[:, None] * self._dirs[k[rows_d]]
        tq = p.t[rows_d] + 0.5 * p.on_time[rows_d]
        hist = attitude.history(
            math.floor(float(np.min(tq)) * NS_PER_S), math.ceil(float(np.max(tq)) * NS_PER_S)
        )
        q, ok = hist.at(tq)
        if not np.any(ok):
            return
        iv = p.interval[rows_d]
        t_end = p.t[rows_d] + np.where(np.isfinite(iv), iv, p.on_time[rows_d])
        self._out_keys.append(_ns(t_end[ok]))
        self._out_dv.append(frames.rotate_to_j2000(q[ok], dv_body[ok]))

    # eq. 2 and 3 -------------------------------------------------------------------------
    def _main_engine(self, ready: list[AccelCounts], attitude: AttitudeBuffer) -> None:
        segs = [
            sg
            for sg in segment(self._modes, start_ns=self.start_ns, end_ns=self.horizon_ns + 1)
            if sg.named
        ]
        sg = segs[0] if segs else None
        me = sg is not None and sg.kind == EventKind.MAIN_ENGINE_MANEUVER
        burn_like = np.array(
            [r.phase == Phase.BURN or r.control == ControlMode.MAIN_ENGINE for r in sg.runs]
            if sg is not None
            else [],
            dtype=np.bool_,
        )
        starts = np.array([r.start_ns for r in sg.runs] if sg else [], dtype=np.int64)

        def in_burn(a: AccelTable) -> BoolArray:
            if not me or a.t_end.size == 0:
                return np.zeros(len(a), dtype=np.bool_)
            fi = _flat_index(a.t_end - 0.5 * a.interval, starts)
            return np.asarray((fi >= 0) & burn_like[np.clip(fi, 0, None)])

        if self._ignition_s is not None:
            table = AccelTable.from_messages(ready)
            rows = np.flatnonzero(in_burn(table) & (table.t_end > self._ignition_s + 1e-6))
            self._burn_rows(table, rows, attitude)
            return
        table = AccelTable.from_messages(ready)
        burn = in_burn(table)
        self._quiet += [a for a, on in zip(ready, table.engine_on, strict=True) if not on]
        self._held += [a for a, b in zip(ready, burn, strict=True) if b]
        fired = burn & table.engine_on
        if not np.any(fired) or sg is None:
            return
        t_ign = float(np.min(table.t_end[fired] - table.interval[fired]))
        self._ignition_s = t_ign
        quiet = AccelTable.from_messages(
            [a for a in self._quiet if a.stamp_ns / NS_PER_S <= t_ign + 1e-6]
        )
        if len(quiet) and self._spans:
            p0 = np.concatenate([s0 for s0, _ in self._spans])
            p1 = np.concatenate([s1 for _, s1 in self._spans])
            ov = _overlaps(quiet.t_end - quiet.interval, quiet.t_end, p0, p1)
            quiet = _take_accel(quiet, ~ov)
        self._k_bias = estimate_k_bias(quiet.dn, quiet.interval, self.config.accelerometer).k_bias
        ignition_ns = round(t_ign * NS_PER_S)
        offset = [r for r in sg.runs if r.phase == Phase.OFFSET_TURN]
        lo = offset[0].start_ns if offset else ignition_ns
        hist = attitude.history(
            min(lo, ignition_ns), max(ignition_ns, offset[0].end_ns if offset else 0)
        )
        self._rotation = _misalignment(
            sg, np.zeros(3), ignition_ns, hist, self.config
        ).rotation_icrf
        held = AccelTable.from_messages(self._held)
        self._quiet, self._held, self._spans = [], [], []
        self._burn_rows(held, np.flatnonzero(held.t_end > t_ign + 1e-6), attitude)

    def _burn_rows(self, table: AccelTable, rows: IntArray, attitude: AttitudeBuffer) -> None:
        if rows.size == 0:
            return
        t1 = table.t_end[rows]
        t0 = t1 - table.interval[rows]
        hist = attitude.history(
            math.floor(float(np.min(t0)) * NS_PER_S), math.ceil(float(np.max(t1)) * NS_PER_S)
        )
        dv_i, _, ok, _ = me_increment_dv(table, rows, self._k_bias, self.config, hist)
        if np.any(ok):
            self._out_keys.append(_ns(t1[ok]))
            self._out_dv.append((dv_i @ self._rotation.T)[ok])

    def _emit(self) -> Increments:
        if not self._out_keys:
            return _NO_INCREMENTS
        frontier = self.horizon_ns
        if len(self._carry):
            iv = self._carry.interval
            ends = self._carry.t + np.where(np.isfinite(iv), iv, self._carry.on_time)
            frontier = min(frontier, int(np.min(_ns(ends))) - 1)
        if self._held:
            frontier = min(frontier, min(a.stamp_ns for a in self._held) - 1)
        keys = np.concatenate(self._out_keys) if len(self._out_keys) > 1 else self._out_keys[0]
        if int(np.min(keys)) > frontier:
            self._out_keys = [keys]
            self._out_dv = [np.concatenate(self._out_dv).reshape(-1, 3)]
            return _NO_INCREMENTS
        dv = np.concatenate(self._out_dv).reshape(-1, 3)
        now = keys <= frontier
        if np.all(now):
            self._out_keys, self._out_dv = [], []
        else:
            self._out_keys, self._out_dv = [keys[~now]], [dv[~now]]
        return Increments.of_rows(keys[now], dv[now])


_NO_INCREMENTS = Increments.empty()


# --- serialization -------------------------------------------------------------------------


def iso_utc(stamp_ns: int) -> str:
    """UTC POSIX ns → ISO 8601 with milliseconds and a Z."""
    return _iso(stamp_ns)


def event_to_dict(e: DvEvent) -> dict[str, Any]:
    """A JSON-ready record of an event (SI; times as POSIX ns and ISO UTC).

    Keys: ``event_id, kind, start_ns, end_ns, epoch_ns, start_utc, end_utc, epoch_utc,
    dv_icrf_m_s [3], magnitude_m_s, ra_deg, dec_deg, covariance_icrf_m2_s2 [9, row-major],
    dv_telemetry_icrf_m_s [3], commanded_dv_icrf_m_s [3] | null, source, flagged,
    flag_reason, n_rejected, sigma {parameter: {telemetry_m_s, apriori_m_s, chosen}},
    components [{name, source, start_ns, end_ns, dv_icrf_m_s, magnitude_m_s,
    n_samples}], misalignment {...} | null, k_bias {...} | null,
    virtual_accelerometer {...} | null, pointing_plane {...} | null``.
    """
    ra, dec = e.ra_dec_deg

    def vec(a: Array | None) -> list[float] | None:
        return None if a is None else [float(x) for x in np.asarray(a).ravel()]

    def num(x: float) -> float | None:
        return float(x) if math.isfinite(x) else None

    out: dict[str, Any] = {
        "event_id": e.event_id,
        "kind": e.kind.name.lower(),
        "start_ns": int(e.start_ns),
        "end_ns": int(e.end_ns),
        "epoch_ns": int(e.epoch_ns),
        "start_utc": _iso(e.start_ns),
        "end_utc": _iso(e.end_ns),
        "epoch_utc": _iso(e.epoch_ns),
        "dv_icrf_m_s": vec(e.dv_icrf),
        "magnitude_m_s": e.magnitude,
        "ra_deg": ra,
        "dec_deg": dec,
        "covariance_icrf_m2_s2": vec(e.covariance_icrf),
        "dv_telemetry_icrf_m_s": vec(e.dv_telemetry_icrf),
        "commanded_dv_icrf_m_s": vec(e.commanded_dv_icrf),
        "source": e.source,
        "flagged": e.flagged,
        "flag_reason": e.flag_reason,
        "n_rejected": int(e.n_rejected),
        "sigma": {
            c.parameter.value: {
                "telemetry_m_s": num(c.sigma_telemetry),
                "apriori_m_s": num(c.sigma_apriori),
                "chosen": c.chosen,
            }
            for c in e.uncertainty.choices
        },
        "components": [
            {
                "name": c.name,
                "source": c.source.name.lower(),
                "start_ns": int(c.start_ns),
                "end_ns": int(c.end_ns),
                "dv_icrf_m_s": vec(c.dv_icrf),
                "magnitude_m_s": c.magnitude,
                "n_samples": int(c.n_samples),
            }
            for c in e.components
        ],
        "misalignment": None,
        "k_bias": None,
        "virtual_accelerometer": None,
        "pointing_plane": None,
    }
    if e.misalignment is not None:
        m = e.misalignment
        out["misalignment"] = {
            "applied": m.applied,
            "angle_deg": math.degrees(m.angle_rad),
            "offset_axis_body": vec(m.offset_axis_body),
            "axis_source": m.axis_source,
            "measured_turn_deg": num(math.degrees(m.measured_turn_rad)),
            "dv_biased_icrf_m_s": vec(m.dv_biased_icrf),
            "dv_corrected_icrf_m_s": vec(m.dv_corrected_icrf),
            "note": m.note,
        }
    if e.k_bias is not None:
        b = e.k_bias
        out["k_bias"] = {
            "k_bias_m_s2": b.k_bias,
            "quiescent_s": b.quiescent_s,
            "n_samples": b.n_samples,
            "estimated": b.estimated,
            "sigma_m_s2": num(b.sigma),
        }
    if e.virtual_accelerometer is not None:
        v = e.virtual_accelerometer
        out["virtual_accelerometer"] = {
            "commanded_m_s": v.commanded,
            "burn_m_s": v.burn,
            "difference_m_s": v.difference,
            "tolerance_m_s": v.tolerance,
            "terminated": v.terminated,
        }
    if e.pointing_plane is not None:
        pp = e.pointing_plane
        out["pointing_plane"] = {
            "magnitude_error_m_s": pp.magnitude_error,
            "magnitude_error_fraction": pp.magnitude_error_fraction,
            "x_m_s": pp.x,
            "y_m_s": pp.y,
            "angle_mrad": pp.angle_rad * 1e3,
            "covariance_xy_m2_s2": vec(pp.covariance_xy),
        }
    return out
