"""Declarative settings (gnc_replay.core.spec): metadata, types, one validation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from gnc_replay.core import spec
from gnc_replay.core.spec import setting
from gnc_replay.errors import ConfigError


@dataclass(frozen=True)
class Example:
    gain: float = setting(0.5, "a gain", low=0.0, high=1.0)
    sigma: float = setting(1e-6, "a 1-sigma", unit="rad/s", low=0.0, low_open=True)
    count: int = setting(3, "how many", low=1)
    mode: str = setting("auto", "the mode", choices=("off", "on", "auto"))
    flag: bool = setting(False, "a flag")
    vector: np.ndarray = setting(
        default_factory=lambda: np.zeros(3), description="a vector", unit="rad", length=3, low=0.0
    )
    derived: float = setting(1.0, "computed by the node", parameter=False)

    def __post_init__(self) -> None:
        spec.check(self, "example")


def test_specs_list_every_setting_in_field_order() -> None:
    names = list(spec.specs(Example))
    assert names == ["gain", "sigma", "count", "mode", "flag", "vector", "derived"]
    assert "derived" not in spec.parameters(Example)
    assert spec.specs(Example)["sigma"].text() == "a 1-sigma, rad/s"
    assert spec.specs(Example)["sigma"].constraint() == "> 0"
    assert spec.specs(Example)["gain"].constraint() == ">= 0; <= 1"


def test_kind_comes_from_the_annotation() -> None:
    kinds = {n: spec.kind(Example, n) for n in spec.specs(Example)}
    assert kinds == {
        "gain": float, "sigma": float, "count": int, "mode": str, "flag": bool,
        "vector": list, "derived": float,
    }  # fmt: skip


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("gain", 1.5, "gain must be >= 0; <= 1"),
        ("gain", float("nan"), "gain must be finite"),
        ("sigma", 0.0, "sigma must be > 0"),
        ("count", 0, "count must be >= 1"),
        ("mode", "sometimes", "mode must be one of off, on, auto"),
        ("vector", np.array([1.0, -1.0, 0.0]), "vector must be >= 0"),
        ("vector", np.zeros(2), "vector must be 3 numbers, got 2"),
    ],
)
def test_one_validation_names_the_setting(name: str, value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        Example(**{name: value})  # type: ignore[arg-type]


def test_from_mapping_coerces_and_ignores_other_keys() -> None:
    built = spec.from_mapping(
        Example, {"gain": 1, "count": 4.0, "vector": [1, 2, 3], "unrelated": "x"}, "example"
    )
    assert isinstance(built.gain, float) and built.gain == 1.0
    assert isinstance(built.count, int) and built.count == 4
    assert_allclose(built.vector, [1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match="count must be an integer"):
        spec.from_mapping(Example, {"count": 2.5}, "example")
    with pytest.raises(ConfigError, match="flag must be true or false"):
        spec.from_mapping(Example, {"flag": "yes"}, "example")


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_a_value_is_accepted_exactly_when_it_is_in_range(value: float) -> None:
    inside = 0.0 <= value <= 1.0
    assert (spec.specs(Example)["gain"].violation(value) == "") == inside


@dataclass(frozen=True)
class Vectors:
    vector: np.ndarray = setting(
        default_factory=lambda: np.zeros(3), description="a vector", length=3, low=0.0
    )
    scale: float = setting(1.0, "a scalar", low=0.0)

    def __post_init__(self) -> None:
        spec.as_arrays(self)
        spec.check(self, "vectors")


def test_as_arrays_stores_vectors_as_float_arrays() -> None:
    built = Vectors(vector=[1, 2, 3])  # type: ignore[arg-type]
    assert isinstance(built.vector, np.ndarray) and built.vector.dtype == np.float64
    assert_allclose(built.vector, [1.0, 2.0, 3.0])
    assert built.scale == 1.0
    with pytest.raises(ConfigError, match="vectors: vector must be 3 numbers, got 2"):
        Vectors(vector=(1.0, 2.0))  # type: ignore[arg-type]


@dataclass(frozen=True)
class Lists:
    topics: tuple[str, ...] = setting((), "topics")
    modes: tuple[str, ...] = setting(("on",), "modes", choices=("on", "off"))
    until_ns: int = setting(0, "a POSIX time", unit="ns", low=0, high=2**62)

    def __post_init__(self) -> None:
        spec.check(self, "lists")


def test_string_lists_and_exact_64_bit_integers() -> None:
    assert spec.kind(Lists, "topics") is tuple and spec.kind(Lists, "until_ns") is int
    built = spec.from_mapping(
        Lists, {"topics": ["/a", "/b"], "until_ns": 1_494_312_300_000_000_001}, "lists"
    )
    assert built.topics == ("/a", "/b")
    assert built.until_ns == 1_494_312_300_000_000_001  # beyond a float's integers
    with pytest.raises(ConfigError, match="topics must be a list of strings"):
        spec.from_mapping(Lists, {"topics": "/a"}, "lists")
    with pytest.raises(ConfigError, match="modes must each be one of on, off"):
        Lists(modes=("on", "sometimes"))
    with pytest.raises(ConfigError, match="until_ns must be >= 0"):
        Lists(until_ns=-1)
