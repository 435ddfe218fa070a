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
arrival order within the latency. Every valid fix is gated on the attitude covariance
widened by the scale-factor and misalignment priors over the rotation since the last fix;
the first valid fix after a SID suspend that passes it and is confirmed by the fixes after
it (:mod:`~.confirm`) is the reacquisition measurement: it is reported (θ_reacq with
covariance, suspend start, end, duration) and the attitude is re-initialized from it; it
never updates the bias. Rejected fixes are bad inputs (``fix_gated``, ``fix_unconfirmed``).

Modules: :mod:`~.config` (settings, Burk eq. 2's calibration matrix), :mod:`~.results`
(what the filter hands out), :mod:`~.inputs` (IRU screening and gap bridges),
:mod:`~.confirm` (the widened gate, a reacquisition's confirmation),
:mod:`~.propagation` (the numerical kernels), :mod:`~.batch` (the state and its
propagation), :mod:`~.suspend` (fixes, gate, suspends), :mod:`~.filter` (:class:`Mekf`: the
merge of the inputs, the checkpoint).
"""

from __future__ import annotations

from gnc_replay.core.mekf.config import (
    MISALIGNMENT_ORDER,
    FilterMode,
    MekfConfig,
    calibration_matrix,
    correct_delta_angles,
)
from gnc_replay.core.mekf.filter import Mekf
from gnc_replay.core.mekf.inputs import slice_samples
from gnc_replay.core.mekf.results import (
    NOTHING,
    BadInput,
    Estimate,
    FixUpdate,
    Reacquisition,
    Reset,
    StepResult,
)

__all__ = [
    "MISALIGNMENT_ORDER",
    "NOTHING",
    "BadInput",
    "Estimate",
    "FilterMode",
    "FixUpdate",
    "Mekf",
    "MekfConfig",
    "Reacquisition",
    "Reset",
    "StepResult",
    "calibration_matrix",
    "correct_delta_angles",
    "slice_samples",
]
