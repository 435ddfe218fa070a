"""The EKF's propagation kernels (gnc_replay.core.mekf.propagation)."""

from __future__ import annotations

import numpy as np
import pytest

from gnc_replay.core.mekf.propagation import chain


@pytest.mark.parametrize("k", [65, 80, 129, 256])
def test_chain_of_a_batch_is_the_long_runs_product_to_the_bit(k: int) -> None:
    """Up to 256 samples the doubling product runs on stacked rows; each attitude is the
    same float as the column form's (a run over 256 samples) gives for that sample."""
    rng = np.random.default_rng(k)
    phi = rng.normal(size=(300, 3)) * 10.0 ** rng.uniform(-12.0, -1.0, size=(300, 1))
    phi[::17] = 0.0  # the small-angle series
    q0 = rng.normal(size=4)
    q0 /= np.linalg.norm(q0)
    assert chain(q0, phi[:k]).tobytes() == chain(q0, phi)[: k + 1].tobytes()
