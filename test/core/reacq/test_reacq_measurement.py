"""θ_reacq from the fixes after reacquisition."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose
from reacq_cases import SRU_SIGMA, _post_reacq

from gnc_replay.core import frames
from gnc_replay.core import reacq as rq


def test_single_fix_estimate_is_the_attitude_error() -> None:
    stamp, q_ref, t_fix, fixes, dphi, _ = _post_reacq(0, 1, (0, 0, 0))
    m = rq.estimate_reacquisition(
        int(stamp[0]),
        q_ref,
        t_fix,
        fixes,
        np.tile(SRU_SIGMA, (1, 1)),
        stamp,
        dphi,
        rq.ReacqConfig(),
    )
    assert m.n_fixes == 1
    assert_allclose(m.theta, frames.attitude_error(fixes[0], q_ref), atol=1e-15)
    assert_allclose(np.sqrt(np.diag(m.covariance)), SRU_SIGMA, rtol=1e-12)


def test_several_minutes_of_fixes_beat_one_fix_and_covariance_is_honest() -> None:
    cfg = rq.ReacqConfig(reacq_window=300.0)
    err_one, err_many, nees = [], [], []
    for seed in range(60):
        stamp, q_ref, t_fix, fixes, dphi, theta = _post_reacq(seed, 150, (0.0, 2e-4, 1e-4))
        one = rq.estimate_reacquisition(
            int(stamp[0]), q_ref, t_fix[:1], fixes[:1], np.tile(SRU_SIGMA, (1, 1)), stamp, dphi, cfg
        )
        many = rq.estimate_reacquisition(
            int(stamp[0]),
            q_ref,
            t_fix,
            fixes,
            np.tile(SRU_SIGMA, (t_fix.size, 1)),
            stamp,
            dphi,
            cfg,
        )
        assert many.n_fixes == 150
        err_one.append(one.theta - theta)
        err_many.append(many.theta - theta)
        e = many.theta - theta
        nees.append(e @ np.linalg.solve(many.covariance, e))
    e1 = np.sqrt(np.mean(np.square(err_one), axis=0))
    em = np.sqrt(np.mean(np.square(err_many), axis=0))
    assert np.all(em < 0.4 * e1), (e1, em)
    # NEES of a 3-vector averages 3; 60 trials: 95 % band of the mean ≈ [2.4, 3.7].
    assert 2.0 < float(np.mean(nees)) < 4.2
