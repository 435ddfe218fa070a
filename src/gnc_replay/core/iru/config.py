"""Settings of the mission-level IRU knowledge: its prior and its random walk.

The state is ``x = [ε_x, ε_y, ε_z, θ_xy, θ_xz, θ_yx, θ_yz, θ_zx, θ_zy]`` (Burk eq. 2):
scale-factor errors (fractions) and misalignments (rad, order
:data:`gnc_replay.core.reacq.config.MISALIGNMENT_AXES`), with
``ω_meas = (I + diag(ε) + M(θ)) ω_true + b``, body frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnc_replay.core import spec
from gnc_replay.core.reacq.config import MISALIGNMENT_AXES
from gnc_replay.core.spec import setting

Array = NDArray[np.float64]

#: Names of the state's entries, in order.
STATE_NAMES: tuple[str, ...] = (
    "eps_x",
    "eps_y",
    "eps_z",
    *(f"th_{'xyz'[i]}{'xyz'[j]}" for i, j in MISALIGNMENT_AXES),
)
#: Seconds in a mean Gregorian month and year (the walk rates are quoted per month/year).
MONTH_S = 30.436875 * 86400.0
YEAR_S = 365.2425 * 86400.0


@dataclass(frozen=True)
class IruConfig:
    """Prior and random walk of the IRU's slowly varying state (``config/iru_calibration.yaml``).

    The prior ``N(mean, diag(σ²))`` holds at ``prior_epoch_ns``; from there the state
    walks: ``x(t₂) − x(t₁) ~ N(0, diag(q²) |t₂ − t₁|)``, the same before and after the
    prior's epoch (the prior is one more item of evidence about ``x(prior_epoch)``).

    Attributes:
        prior_epoch_ns: epoch of the prior, UTC POSIX ns.
        prior_scale_factor_mean: (3,) prior mean of ε, fractions, body X Y Z.
        prior_scale_factor_sigma: (3,) prior 1σ of ε, fractions.
        prior_misalignment_sigma: prior 1σ of each misalignment, rad (mean 0).
        scale_factor_walk: random-walk rate q of ε_z, 1/√s.
        scale_factor_walk_xy: random-walk rate q of ε_x and ε_y, 1/√s.
        misalignment_walk: random-walk rate q of each misalignment, rad/√s.
    """

    prior_epoch_ns: int = setting(
        1_492_300_800_000_000_000,
        "epoch the prior holds at, UTC POSIX ns",
        unit="ns",
        low=0,
        high=4.0e18,
    )
    prior_scale_factor_mean: Array = setting(
        default_factory=lambda: np.array([-0.003e-2, 0.026e-2, -0.03e-2]),
        description="prior mean of the scale factors, fractions, body X Y Z",
        length=3,
    )
    prior_scale_factor_sigma: Array = setting(
        default_factory=lambda: np.array([0.02e-2, 0.005e-2, 0.005e-2]),
        description="prior 1-sigma of the scale factors, fractions",
        length=3,
        low=0.0,
        low_open=True,
    )
    prior_misalignment_sigma: float = setting(
        1.3e-5,
        "prior 1-sigma of each misalignment (mean 0)",
        unit="rad",
        low=0.0,
        low_open=True,
        high=1.0,
    )
    scale_factor_walk: float = setting(
        4.6249e-9,  # 7.5e-6 / sqrt(MONTH_S): 0.00075 % per month
        "random-walk rate of the Z scale factor",
        unit="1/sqrt(s)",
        low=0.0,
        high=1e-3,
    )
    misalignment_walk: float = setting(
        3.5603e-10,  # 2e-6 / sqrt(YEAR_S): 2 µrad per year
        "random-walk rate of each misalignment",
        unit="rad/sqrt(s)",
        low=0.0,
        high=1e-3,
    )

    scale_factor_walk_xy: float = setting(
        0.0,  # Burk gives no X or Y trend; the campaign truth ages Z only
        "random-walk rate of the X and Y scale factors",
        unit="1/sqrt(s)",
        low=0.0,
        high=1e-3,
    )

    def __post_init__(self) -> None:
        spec.as_arrays(self)
        spec.check(self, "iru_calibration")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> IruConfig:
        """Build from a parameter mapping (``config/iru_calibration.yaml`` names).

        Raises:
            ConfigError: when a value has the wrong type or is out of range.
        """
        return spec.from_mapping(cls, values, "iru_calibration")

    @property
    def prior_mean(self) -> Array:
        """(9,) prior mean of the state."""
        return np.concatenate((self.prior_scale_factor_mean, np.zeros(6)))

    @property
    def prior_covariance(self) -> Array:
        """(9, 9) prior covariance of the state."""
        sigma = np.concatenate(
            (self.prior_scale_factor_sigma, np.full(6, self.prior_misalignment_sigma))
        )
        return np.diag(sigma**2)

    @property
    def walk_variance(self) -> Array:
        """(9,) variance rate of the walk per entry, per s."""
        xy, z = self.scale_factor_walk_xy, self.scale_factor_walk
        sf = np.array([xy, xy, z])
        return np.concatenate((sf**2, np.full(6, self.misalignment_walk**2)))
