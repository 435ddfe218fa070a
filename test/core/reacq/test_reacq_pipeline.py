"""The streaming pipeline, as the reacquisition node drives it."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from reacq_cases import SRU_SIGMA, _stream, rms

from gnc_replay.core import frames
from gnc_replay.core import reacq as rq


def test_pipeline_corrects_a_streamed_suspend_like_the_node_will() -> None:
    stamp, q_true, q_gyro, meas, k0, k1 = _stream()
    cfg = rq.ReacqConfig()
    pipe = rq.ReacqPipeline(cfg)
    rng = np.random.default_rng(5)
    products = []
    for k in range(stamp.size):
        if k % 8 == 0 and k > 0:  # an IRU packet of 8 samples per second
            pipe.add_iru(stamp[k - 7 : k + 1], meas[k - 8 : k])
            gyro = k0 <= k <= k1
            q_fix = frames.multiply(frames.from_rotvec(rng.normal(0, SRU_SIGMA)), q_true[k])
            pipe.add_fix(int(stamp[k]), not (k0 < k < k1), q_fix, SRU_SIGMA)
            if k == k1:
                pipe.add_event("rev272", int(stamp[k0]), int(stamp[k1]), q_fix)
        if k % 16 == 0:  # /aacs/attitude every 2 s: gyro-only inside, truth outside
            gyro = k0 <= k <= k1
            pipe.add_history(int(stamp[k]), q_gyro[k] if gyro else q_true[k], gyro)
        if k % 80 == 0:
            products += pipe.advance()
    products += pipe.flush()
    assert len(products) == 1
    prod = products[0]
    assert prod.fit.suspend_id == "rev272" and prod.fit.suspend_ended
    # θ_reacq from 5 minutes of fixes, close to the truth at the end.
    truth_theta = frames.attitude_error(q_true[k1], q_gyro[k1])
    assert prod.fit.reacq is not None and prod.fit.reacq.n_fixes > 250
    assert np.all(
        np.abs(prod.fit.reacq.theta - truth_theta) < 3 * np.sqrt(np.diag(prod.fit.reacq.covariance))
    )
    # The corrected 2 s history against truth: far better than the uncorrected one.
    cor = prod.corrected
    idx = ((cor.stamp_ns - stamp[0]) // 125_000_000).astype(int)
    before = frames.attitude_error(q_true[idx], q_gyro[idx])
    after = frames.attitude_error(q_true[idx], cor.attitude)
    assert rms(after) < 0.05 * rms(before), (rms(after), rms(before))
    assert prod.report.reacq_n_fixes == prod.fit.reacq.n_fixes


def test_pipeline_flushes_an_unended_suspend() -> None:
    stamp, q_true, q_gyro, _meas, k0, k1 = _stream()
    pipe = rq.ReacqPipeline(rq.ReacqConfig())
    stop = k0 + (k1 - k0) // 2
    for k in range(0, stop, 16):
        pipe.add_history(int(stamp[k]), q_gyro[k] if k >= k0 else q_true[k], k >= k0)
    assert pipe.advance() == []
    out = pipe.flush()
    assert len(out) == 1
    assert not out[0].fit.suspend_ended
    assert out[0].report.to_dict()["suspend_ended"] is False
    assert out[0].corrected.stamp_ns[0] <= stamp[k0]
    assert out[0].corrected.stamp_ns[-1] == stamp[stop - 1 - (stop - 1) % 16]


@settings(max_examples=50, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    packet=st.integers(1, 9),
)
def test_iru_packets_keep_what_sample_by_sample_keeps(seed: int, packet: int) -> None:
    """add_iru on whole packets (its vectorized in-order path) keeps and drops the same
    samples as one call per sample: out-of-order stamps skipped, damaged rows counted."""
    rng = np.random.default_rng(seed)
    n = 40
    t = 10**18 + np.cumsum(rng.integers(1, 3, n)) * 125_000_000
    t[rng.random(n) < 0.1] -= 10**9  # some stamps run backwards
    d = rng.normal(0, 1e-4, (n, 3))
    d[rng.random(n) < 0.1, int(rng.integers(0, 3))] = rng.choice([np.nan, np.inf, 5.0])
    whole, single = rq.ReacqPipeline(rq.ReacqConfig()), rq.ReacqPipeline(rq.ReacqConfig())
    for a in range(0, n, packet):
        whole.add_iru(t[a : a + packet], d[a : a + packet])
    for k in range(n):
        single.add_iru(t[k : k + 1], d[k : k + 1])
    assert whole._deltas.t.tolist() == single._deltas.t.tolist()
    assert_allclose(whole._deltas.col(0), single._deltas.col(0))
    assert whole.dropped_iru == single.dropped_iru
