"""Declarative settings: a config dataclass field carries its description, unit and range.

A field made with :func:`setting` is one setting: the node declares a ROS parameter of the
same name from it (type from the annotation, descriptor from the metadata, see
``gnc_replay.params.declare_settings``), and :func:`check` validates every setting of an
instance in one place. Adding a setting is one edit: the field (plus its value, with its
source, in ``config/<node>.yaml``).

Example::

    @dataclass(frozen=True)
    class FilterConfig:
        arw: float = setting(2.4e-7, "angle random walk", unit="rad/sqrt(s)", low=0.0)

        def __post_init__(self) -> None:
            check(self, "ekf")
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from gnc_replay.errors import ConfigError

_KEY = "gnc_replay.setting"
_C = TypeVar("_C")


@dataclass(frozen=True)
class Spec:
    """What one setting means and which values it takes.

    Attributes:
        description: one line for a user (``ros2 param describe`` shows it).
        unit: SI unit ("" for dimensionless and strings).
        low: smallest allowed value (each element for a vector), or None.
        high: largest allowed value, or None.
        low_open: ``low`` itself is excluded (value > low).
        high_open: ``high`` itself is excluded (value < high).
        choices: the allowed strings of a string setting (empty: any string).
        length: the number of elements of a vector setting (None: a scalar).
        parameter: False for a field the node derives from other parameters.
    """

    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    length: int | None = None
    parameter: bool = True

    def text(self) -> str:
        """The description with its unit, as a parameter descriptor shows it."""
        unit = f", {self.unit}" if self.unit else ""
        return f"{self.description}{unit}"

    def constraint(self) -> str:
        """The allowed values in words ("" when anything goes)."""
        parts = []
        if self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high is not None:
            parts.append(f"{'<' if self.high_open else '<='} {self.high:g}")
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        if self.length is not None:
            parts.append(f"{self.length} values")
        return "; ".join(parts)

    def violation(self, value: Any) -> str:
        """Why ``value`` is not allowed ("" when it is)."""
        if isinstance(value, tuple) and all(isinstance(v, str) for v in value):
            bad = [v for v in value if self.choices and v not in self.choices]
            return f"must each be {self.constraint()}" if bad else ""
        if self.choices:
            return "" if str(value) in self.choices else f"must be {self.constraint()}"
        if isinstance(value, str | bool):
            return ""
        if isinstance(value, int):
            value = [value]  # exact: a POSIX time in ns is beyond a float's integers
        values = value if isinstance(value, list) else np.asarray(value, np.float64).reshape(-1)
        if self.length is not None and len(values) != self.length:
            return f"must be {self.length} numbers, got {len(values)}"
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                return "must be finite"
            if self.low is not None and (v <= self.low if self.low_open else v < self.low):
                return f"must be {self.constraint()}"
            if self.high is not None and (v >= self.high if self.high_open else v > self.high):
                return f"must be {self.constraint()}"
        return ""


def setting(
    default: Any = dataclasses.MISSING,
    description: str = "",
    *,
    default_factory: Callable[[], Any] | None = None,
    unit: str = "",
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    choices: tuple[str, ...] = (),
    length: int | None = None,
    parameter: bool = True,
) -> Any:
    """A dataclass field that is a setting (see :class:`Spec` for the arguments)."""
    spec = Spec(description, unit, low, high, low_open, high_open, choices, length, parameter)
    if default_factory is not None:
        return dataclasses.field(default_factory=default_factory, metadata={_KEY: spec})
    return dataclasses.field(default=default, metadata={_KEY: spec})


def specs(cls: type[Any] | Any) -> dict[str, Spec]:
    """The settings of a config dataclass (or instance), in field order."""
    return {f.name: f.metadata[_KEY] for f in dataclasses.fields(cls) if _KEY in f.metadata}


def parameters(cls: type[Any]) -> dict[str, Spec]:
    """The settings of ``cls`` that are node parameters."""
    return {name: s for name, s in specs(cls).items() if s.parameter}


def kind(cls: type[Any], name: str) -> type:
    """The value type of setting ``name``: ``float``, ``int``, ``bool``, ``str``, ``tuple``
    or ``list``.

    ``tuple`` stands for a list of strings (a ``tuple[str, ...]`` field: topics, paths),
    ``list`` for a vector of floats (an array or a tuple of floats).
    """
    hint = typing.get_type_hints(cls)[name]
    if hint in (float, int, bool, str):
        return typing.cast(type, hint)
    if typing.get_origin(hint) is tuple and typing.get_args(hint)[:1] == (str,):
        return tuple
    return list


def coerce(cls: type[Any], name: str, value: Any) -> Any:
    """``value`` converted to the type of setting ``name`` (a vector becomes an array)."""
    k = kind(cls, name)
    if k is list:
        return np.asarray(value, dtype=np.float64).reshape(-1)
    if k is tuple:
        if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
            raise ConfigError(f"{name} must be a list of strings, got {value!r}")
        return tuple(value)
    if k is bool and not isinstance(value, bool):
        raise ConfigError(f"{name} must be true or false, got {value!r}")
    if k is int:
        if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
            raise ConfigError(f"{name} must be an integer, got {value!r}")
        return int(value)
    return k(value)


def as_arrays(obj: Any) -> None:
    """Store each vector setting of the frozen instance ``obj`` as a flat float64 array.

    For ``__post_init__``, before :func:`check`: a list or tuple given for an array field
    becomes an array, so that the instance compares and computes the same either way.
    """
    for name in specs(obj):
        if kind(type(obj), name) is list:
            value = np.asarray(getattr(obj, name), dtype=np.float64).reshape(-1)
            object.__setattr__(obj, name, value)


def check(obj: Any, where: str) -> None:
    """Validate every setting of ``obj``.

    Raises:
        ConfigError: naming the first setting whose value is not allowed.
    """
    for name, spec in specs(obj).items():
        value = getattr(obj, name)
        why = spec.violation(value)
        if why:
            raise ConfigError(f"{where}: {name} {why}, got {_show(value)}")


def from_mapping(cls: type[_C], values: Mapping[str, Any], where: str) -> _C:
    """Build ``cls`` from the parameters in ``values`` (other keys are ignored).

    Settings absent from ``values`` keep their defaults; derived settings
    (``parameter=False``) are taken from ``values`` too when present.

    Raises:
        ConfigError: when a value has the wrong type or is out of range.
    """
    kwargs: dict[str, Any] = {}
    for name in specs(cls):
        if name in values:
            try:
                kwargs[name] = coerce(cls, name, values[name])
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"{where}: {name}: {exc}") from exc
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def _show(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return str(value.tolist())
    return repr(value)
