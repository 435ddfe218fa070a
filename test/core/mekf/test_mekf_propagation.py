"""The EKF's propagation kernels (gnc_replay.core.mekf.propagation)."""

from __future__ import annotations

import numpy as np
import pytest

from gnc_replay.core.mekf.propagation import _rows_product, chain


@pytest.mark.parametrize("k", [65, 80, 129, 256])
def test_chain_of_a_batch_is_the_long_runs_product_to_the_bit(k: int) -> None:
    """Up to 256 samples the doubling product runs on stacked rows; each attitude is the
    same float as the per-component form (a run over 256 samples) gives for that sample."""
    rng = np.random.default_rng(k)
    phi = rng.normal(size=(300, 3)) * 10.0 ** rng.uniform(-12.0, -1.0, size=(300, 1))
    phi[::17] = 0.0  # the small-angle series
    q0 = rng.normal(size=4)
    q0 /= np.linalg.norm(q0)
    assert chain(q0, phi[:k]).tobytes() == chain(q0, phi)[: k + 1].tobytes()


def test_the_row_product_is_the_scalar_form_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(4, 50)) * 10.0 ** rng.uniform(-9.0, 1.0, size=(1, 50))
    for b in (rng.normal(size=(4, 50)), rng.normal(size=(4, 1))):
        (ax, ay, az, aw), (bx, by, bz, bw) = a, b
        scalar = np.array(
            (
                aw * bx + ax * bw + ay * bz - az * by,
                aw * by - ax * bz + ay * bw + az * bx,
                aw * bz + ax * by - ay * bx + az * bw,
                aw * bw - ax * bx - ay * by - az * bz,
            )
        )
        assert _rows_product(a, b).tobytes() == scalar.tobytes()
