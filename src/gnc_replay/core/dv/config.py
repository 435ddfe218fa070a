"""Propulsion configuration of the ΔV computation: the dataclasses and their parsing.

Parses an already-loaded mapping (the content of ``config/cassini_propulsion.yaml``; see
the file for units); finding and reading the file is :mod:`gnc_replay.io.propulsion_config`'s
job. Values are converted to SI (angles rad) here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnc_replay.core.accuracy import GatesModel
from gnc_replay.errors import ConfigError

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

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
    rcs = _rcs_section(_get(data, "rcs", w), w)
    me = _main_engine_section(_get(data, "main_engine", w), w)
    acc = _accelerometer_section(_get(data, "accelerometer", w), w)
    models, names = _gates_section(_get(data, "gates_model", w), w, gates_main_engine, gates_rcs)
    telemetry = _telemetry_accuracy(data, w, telemetry_model)
    return PropulsionConfig(
        mass_kg=_num(sc, "mass_kg", f"{w}.spacecraft", positive=True),
        rcs=rcs,
        main_engine=me,
        accelerometer=acc,
        gates={k: models[n] for k, n in names.items()},
        gates_names=names,
        gates_models=models,
        telemetry=telemetry,
        source=source,
    )


def _thrusters(rcs_d: Mapping[str, Any], w: str) -> tuple[Thruster, ...]:
    """The thruster table; a coupled thruster needs a mutual partner that cancels it."""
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
    return tuple(thrusters)


def _rcs_section(rcs_d: Mapping[str, Any], w: str) -> RcsConfig:
    thrusters = _thrusters(rcs_d, w)
    return RcsConfig(
        thrust_n=_num(rcs_d, "thrust_n", f"{w}.rcs", positive=True),
        tau_rise_s=_num(rcs_d, "tau_rise_s", f"{w}.rcs", positive=True),
        tau_fall_s=_num(rcs_d, "tau_fall_s", f"{w}.rcs", positive=True),
        thrusters=thrusters,
        merge_contiguous_pulses=bool(rcs_d.get("merge_contiguous_pulses", True)),
        contiguity_tolerance_s=float(rcs_d.get("contiguity_tolerance_s", 1e-4)),
        on_time_tolerance_s=float(rcs_d.get("on_time_tolerance_s", 1e-6)),
        max_on_time_s=_num(rcs_d, "max_on_time_s", f"{w}.rcs", positive=True),
    )


def _main_engine_section(me_d: Mapping[str, Any], w: str) -> MainEngineConfig:
    return MainEngineConfig(
        thrust_n=_num(me_d, "thrust_n", f"{w}.main_engine", positive=True),
        thrust_direction_body=_unit(_get(me_d, "thrust_direction_body", w), f"{w}.main_engine"),
        misalignment_rad=math.radians(_num(me_d, "misalignment_deg", f"{w}.main_engine")),
        offset_turn_axis_body=_unit(_get(me_d, "offset_turn_axis_body", w), f"{w}.main_engine"),
        offset_turn_angle_tolerance_rad=math.radians(
            _num(me_d, "offset_turn_angle_tolerance_deg", f"{w}.main_engine", positive=True)
        ),
    )


def _accelerometer_section(ac_d: Mapping[str, Any], w: str) -> AccelerometerConfig:
    return AccelerometerConfig(
        k_sf=_num(ac_d, "k_sf_m_s_per_dn", f"{w}.accelerometer", positive=True),
        z_pre_aim=_num(ac_d, "z_pre_aim", f"{w}.accelerometer", positive=True),
        min_quiescent_s=_num(ac_d, "min_quiescent_s", f"{w}.accelerometer"),
        k_bias_default=_num(ac_d, "k_bias_default_m_s2", f"{w}.accelerometer"),
        min_projection=_num(ac_d, "min_projection", f"{w}.accelerometer", positive=True),
    )


def _gates_section(
    g_d: Mapping[str, Any], w: str, main_engine: str | None, rcs: str | None
) -> tuple[dict[str, GatesModel], dict[EventKind, str]]:
    """Every named Gates model and the one chosen per maneuver kind (overrides win)."""
    models = {
        str(name): _gates(m, f"{w}.gates_model.models.{name}")
        for name, m in _get(g_d, "models", f"{w}.gates_model").items()
    }
    names = {
        EventKind.MAIN_ENGINE_MANEUVER: main_engine or str(_get(g_d, "main_engine", w)),
        EventKind.RCS_MANEUVER: rcs or str(_get(g_d, "rcs", w)),
    }
    for kind, name in names.items():
        if name not in models:
            raise ConfigError(
                f"{w}: Gates model '{name}' for {kind.name} is not one of {sorted(models)}"
            )
    return models, names


def _telemetry_accuracy(
    data: Mapping[str, Any], w: str, telemetry_model: str | None
) -> TelemetryAccuracyConfig:
    """The telemetry-accuracy model ``telemetry_model`` (Roth Tables 2, 4, §III-C), SI."""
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
    return TelemetryAccuracyConfig(
        by_kind,
        bool(ta.get("apply_biases", False)),
        _num(ta, "propulsion_model_sigma_fraction", tw, positive=True),
        tname,
        tnames,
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
