"""A node's settings class declared as its parameters, including what spec does not read yet.

:func:`gnc_replay.params.declare_settings` declares the fields made with
:func:`gnc_replay.core.spec.setting`. Two kinds of parameter it cannot take yet are fields
made here and declared by :func:`declare` after it:

* :func:`strings`: a list of strings (topics, bag paths), a ``STRING_ARRAY`` parameter
  (``spec.kind`` reads every non-scalar annotation as a vector of floats);
* :func:`integer`: an integer beyond 2**53 (a POSIX time in ns), which ``spec.coerce``
  rejects because it compares the value with its float.

:func:`undescribed` is the check every node's test makes of its descriptors.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from gnc_replay import params
from gnc_replay.core import spec
from gnc_replay.errors import ConfigError

_KEY = "gnc_replay.nodes.settings"
_C = TypeVar("_C")


@dataclass(frozen=True)
class Local:
    """A parameter declared here: what it means and whether it is a list of strings."""

    meaning: spec.Spec
    strings: bool


def strings(description: str) -> Any:
    """A ``tuple[str, ...]`` dataclass field that is a ``STRING_ARRAY`` parameter (default ())."""
    return dataclasses.field(default=(), metadata={_KEY: Local(spec.Spec(description), True)})


def integer(
    default: int,
    description: str,
    *,
    unit: str = "",
    low: int | None = None,
    high: int | None = None,
) -> Any:
    """An ``int`` dataclass field that is an ``INTEGER`` parameter, exact to 64 bits."""
    s = spec.Spec(description, unit, low, high)
    return dataclasses.field(default=default, metadata={_KEY: Local(s, False)})


def local_settings(cls: type[Any] | Any) -> dict[str, Local]:
    """The :func:`strings` and :func:`integer` fields of a settings dataclass, by name."""
    return {f.name: f.metadata[_KEY] for f in dataclasses.fields(cls) if _KEY in f.metadata}


def parameter_names(cls: type[Any]) -> list[str]:
    """Every parameter :func:`declare` declares for ``cls``, in field order."""
    names = set(spec.parameters(cls)) | set(local_settings(cls))
    return [f.name for f in dataclasses.fields(cls) if f.name in names]


def declare(
    node: Node,
    cls: type[_C],
    defaults: Mapping[str, Any],
    *,
    source: str,
    given: Mapping[str, Sequence[str]] | None = None,
) -> _C:
    """Declare every parameter of the settings dataclass ``cls`` on ``node`` and build it.

    Args:
        node: the node that owns the parameters.
        cls: a dataclass of :func:`~gnc_replay.core.spec.setting`, :func:`strings` and
            :func:`integer` fields.
        defaults: default values by parameter name (the node's ``ros__parameters``).
        source: where the defaults come from, for errors (e.g. ``config/player.yaml``).
        given: string lists that replace their parameters' values (still declared).

    Raises:
        ConfigError: when a default is missing, or a value has the wrong type or is out of
            range.
    """
    built = params.declare_settings(node, cls, defaults, source=source)
    values: dict[str, Any] = {}
    for name, local in local_settings(cls).items():
        if name not in defaults:
            raise ConfigError(f"{source} has no value for {name}")
        if local.strings:
            values[name] = _declare_strings(node, name, defaults[name], local.meaning, source)
        else:
            values[name] = _declare_integer(node, name, defaults[name], local.meaning, source)
    for name, given_values in (given or {}).items():
        values[name] = tuple(str(v) for v in given_values)
    return dataclasses.replace(built, **values)  # type: ignore[type-var]  # cls is a dataclass


def _declare_strings(
    node: Node, name: str, default: Any, s: spec.Spec, source: str
) -> tuple[str, ...]:
    if not isinstance(default, list | tuple) or not all(isinstance(v, str) for v in default):
        raise ConfigError(f"{source}: {name} must be a list of strings, got {default!r}")
    descriptor = ParameterDescriptor(description=s.text())
    initial: Any = list(default) if default else Parameter.Type.STRING_ARRAY
    try:
        value = node.declare_parameter(name, initial, descriptor).value
    except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
        raise ConfigError(f"{node.get_name()}: parameter {name}: {exc}") from exc
    return tuple(str(v) for v in value or ())


def _declare_integer(node: Node, name: str, default: Any, s: spec.Spec, source: str) -> int:
    if isinstance(default, bool) or not isinstance(default, int):
        raise ConfigError(f"{source}: {name} must be an integer, got {default!r}")
    value = params.declare(
        node, name, default, s.text(), low=s.low, high=s.high, additional_constraints=s.constraint()
    )
    return int(value)


def undescribed(node: Node, cls: type[Any]) -> dict[str, str]:
    """The parameters of ``cls`` on ``node`` whose descriptor lacks something, and what.

    Every parameter needs a description; a number also a range (a descriptor range, or
    the bound in ``additional_constraints`` when only one side is bounded).
    """
    missing: dict[str, str] = {}
    numbers = (Parameter.Type.DOUBLE.value, Parameter.Type.INTEGER.value)
    for name in parameter_names(cls):
        if not node.has_parameter(name):
            missing[name] = "not declared"
            continue
        d = node.describe_parameter(name)
        if not d.description:
            missing[name] = "no description"
        elif d.type in numbers and not (
            d.floating_point_range or d.integer_range or d.additional_constraints
        ):
            missing[name] = "no range"
    return missing
