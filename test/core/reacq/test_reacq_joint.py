"""The joint fit of several suspends sharing the gyro parameters."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose
from reacq_cases import (
    GROUP_A_LIKE,
    GROUP_B_LIKE,
    GROUP_D_LIKE,
    SRU_SIGMA,
    measurement,
    profile,
    rms,
    simulate,
)

from gnc_replay.core import frames
from gnc_replay.core import reacq as rq


def test_joint_fit_recovers_shared_scale_factors_and_beats_single_fits() -> None:
    """Rev 283's X scale factor shared by an A-, B-, D-like and a Y-spin suspend.

    Alone, the D-like suspend cannot tell ε_x from drift (see the test above); the X spin
    of the A-like one pins ε_x, and the joint fit hands that to the D-like suspend.
    """
    eps = np.array([-3.56e-4, 2.6e-4, -2.9e-4])
    cfg = rq.ReacqConfig()
    drifts = [
        np.array([-6e-8, 0, -4e-8]),
        np.array([8.5e-9, 6.6e-8, -5e-9]),
        np.array([0, 1.2e-8, 0]),
        np.array([2e-8, 8e-8, 1e-8]),
    ]
    profiles = [
        GROUP_A_LIKE,
        GROUP_B_LIKE,
        GROUP_D_LIKE,
        [(4000.0, (0.0, 3.0e-3, 0.0)), (1000.0, (0.0, 0.0, 0.0))],
    ]
    q0s = [None, frames.normalize([0.5, 0.1, -0.2, 0.8]), frames.normalize([0, 0.7, 0, 0.7]), None]
    truths = [
        simulate(profile(p), eps=eps, drift=d, arw=2.4e-7, q0=q, seed=i)
        for i, (p, d, q) in enumerate(zip(profiles, drifts, q0s, strict=True))
    ]
    models = [
        rq.build_model(rq.SuspendHistory(f"s{i}", t.stamp_ns, t.q_gyro))
        for i, t in enumerate(truths)
    ]
    meas = [measurement(t, SRU_SIGMA, seed=10 + i) for i, t in enumerate(truths)]
    joint = rq.fit_joint(models, meas, cfg)
    single = [rq.fit_suspend(m, r, cfg) for m, r in zip(models, meas, strict=True)]
    assert all(f.method is rq.Method.JOINT for f in joint)
    # One set of scale factors, recovered within the posterior's own 3σ; that σ is set by
    # the drift a single roll cannot tell from a scale factor (σ_w T / θ_slew ≈ 1e-5).
    for f in joint:
        assert_allclose(f.scale_factors, joint[0].scale_factors, atol=0)
    sig = np.sqrt(np.diag(joint[0].covariance))[:3]
    assert np.all(np.abs(joint[0].scale_factors - eps) < 3 * sig), (joint[0].scale_factors, sig)
    assert np.all(sig < 0.5 * cfg.scale_factor_sigma), sig
    assert abs(joint[0].scale_factors[0] - eps[0]) < 0.1 * cfg.scale_factor_sigma[0]
    # Sharing information: tighter posterior than any single fit, and better attitude.
    for f_j, f_s in zip(joint, single, strict=True):
        assert np.all(np.diag(f_j.covariance)[:3] <= np.diag(f_s.covariance)[:3] * (1 + 1e-9))
    err_joint, err_single = [], []
    for m, t, f_j, f_s in zip(models, truths, joint, single, strict=True):
        err_joint.append(rms(frames.attitude_error(t.q_true, rq.correct(m, f_j, cfg).attitude)))
        err_single.append(rms(frames.attitude_error(t.q_true, rq.correct(m, f_s, cfg).attitude)))
    # Never (materially) worse anywhere, and far better for the D-like suspend.
    assert np.all(np.array(err_joint) < 1.05 * np.array(err_single)), (err_joint, err_single)
    assert err_joint[2] < 0.5 * err_single[2], (err_joint, err_single)
