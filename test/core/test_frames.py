"""The project's one attitude convention, and the rotation helpers built on it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from gnc_replay.core import frames

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
quat = (
    st.tuples(finite, finite, finite, finite)
    .filter(lambda t: np.linalg.norm(t) > 1e-3)
    .map(lambda t: frames.normalize(np.array(t)))
)


def test_convention_example_from_the_readme() -> None:
    """Body turned +90° about J2000 Z: q = (0, 0, -0.7071, 0.7071), x̂_J2000 → body (0, -1, 0)."""
    q = frames.frame_rotation([0, 0, 1], np.pi / 2)
    assert_allclose(q, [0, 0, -np.sqrt(0.5), np.sqrt(0.5)], atol=1e-15)
    assert_allclose(frames.rotate_to_body(q, [1, 0, 0]), [0, -1, 0], atol=1e-15)
    # The body's own +X axis points along J2000 +Y.
    assert_allclose(frames.rotate_to_j2000(q, [1, 0, 0]), [0, 1, 0], atol=1e-15)


def test_matrix_is_scipy_hamilton_matrix() -> None:
    q = frames.normalize([0.1, -0.4, 0.3, 0.8])
    assert_allclose(frames.to_matrix(q), Rotation.from_quat(q).as_matrix(), atol=1e-15)


def test_positive_body_rate_about_z_turns_j2000_x_negative_in_body() -> None:
    """dR/dt = -[ω×]R: a body spinning +Z sees fixed stars move the other way."""
    q = frames.step(frames.identity(), [0, 0, 0.1])
    v = frames.rotate_to_body(q, [1, 0, 0])
    assert v[1] < 0
    assert_allclose(v, [np.cos(0.1), -np.sin(0.1), 0], atol=1e-15)


@given(quat, quat)
def test_product_composes_matrices(p: np.ndarray, q: np.ndarray) -> None:
    assert_allclose(
        frames.to_matrix(frames.multiply(p, q)),
        frames.to_matrix(p) @ frames.to_matrix(q),
        atol=1e-12,
    )


@given(quat)
def test_matrix_roundtrip_and_unit_norm(q: np.ndarray) -> None:
    back = frames.from_matrix(frames.to_matrix(q))
    assert_allclose(np.linalg.norm(back), 1.0, atol=1e-14)
    assert_allclose(abs(np.dot(back, q)), 1.0, atol=1e-10)  # same rotation, q and -q


@given(vec3.filter(lambda v: np.linalg.norm(v) < 3.0))
def test_rotvec_roundtrip(v: np.ndarray) -> None:
    assert_allclose(frames.to_rotvec(frames.from_rotvec(v)), v, atol=1e-12)
    assert_allclose(
        frames.to_matrix(frames.from_rotvec(v)), Rotation.from_rotvec(v).as_matrix(), atol=1e-12
    )


def test_small_rotvec_series_branch() -> None:
    v = np.array([1e-10, -2e-10, 3e-11])
    assert_allclose(frames.to_rotvec(frames.from_rotvec(v)), v, rtol=1e-12, atol=0)


@given(quat, vec3.map(lambda v: v * 1e-6))
def test_attitude_error_inverts_left_correction(q: np.ndarray, theta: np.ndarray) -> None:
    """q_ref = q(θ) ⊗ q_est ⇒ attitude_error(q_ref, q_est) = θ."""
    q_ref = frames.multiply(frames.from_rotvec(theta), q)
    assert_allclose(frames.attitude_error(q_ref, q), theta, atol=1e-14)


def test_integrate_matches_sequential_steps_and_analytic_spin() -> None:
    rng = np.random.default_rng(1)
    phi = rng.normal(0, 0.01, size=(1000, 3))
    q0 = frames.normalize([0.2, 0.1, -0.3, 0.9])
    out = frames.integrate(q0, phi)
    q = q0
    for k in range(phi.shape[0]):
        q = frames.normalize(frames.step(q, phi[k]))
    assert_allclose(out[-1], q, atol=1e-13)
    spin = frames.integrate(frames.identity(), np.tile([0, 0, 0.001], (4096, 1)))
    assert_allclose(spin[-1], frames.normalize(frames.frame_rotation([0, 0, 1], 4.096)), atol=1e-12)


@settings(max_examples=25)
@given(st.integers(1, 300), st.integers(0, 2**31))
def test_integrate_unit_norm_any_length(n: int, seed: int) -> None:
    phi = np.random.default_rng(seed).normal(0, 0.1, size=(n, 3))
    out = frames.integrate(frames.identity(), phi)
    assert out.shape == (n + 1, 4)
    assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-14)


def test_ra_dec_wraps_and_inverts() -> None:
    ra, dec = frames.ra_dec_deg(np.array([[0, -1, 0], [1, 0, 1]]))
    assert_allclose(ra, [270, 0])
    assert_allclose(dec, [0, 45])
    assert_allclose(frames.unit_from_ra_dec(270.0, 0.0), [0, -1, 0], atol=1e-15)


def test_normalize_rejects_zero() -> None:
    with pytest.raises(ValueError, match="zero"):
        frames.normalize([0, 0, 0, 0])
    with pytest.raises(ValueError, match="non-finite"):
        frames.normalize([np.nan, 0, 0, 1])
    with pytest.raises(ValueError, match="non-finite"):
        frames.normalize([1e200, 0, 0, 1])  # its squared norm overflows, as in the stack path


@settings(max_examples=300, deadline=None)
@given(
    q=st.tuples(*[st.floats(-1e6, 1e6, allow_nan=False)] * 4).filter(
        lambda v: any(abs(x) > 1e-150 for x in v)
    )
)
def test_normalize_one_quaternion_is_the_stack_path(q: tuple[float, ...]) -> None:
    one = frames.normalize(np.array(q))  # the scalar path
    stack = frames.normalize(np.array([q, q]))[0]  # numpy's (its sum order may vary by CPU)
    np.testing.assert_array_max_ulp(one, stack, maxulp=2)
    assert one[3] >= 0.0 and np.signbit(one[3]) == np.signbit(stack[3])


def test_slerp_halfway() -> None:
    a = frames.identity()
    b = frames.frame_rotation([0, 0, 1], 1.0)
    assert_allclose(frames.slerp(a, b, 0.5), frames.frame_rotation([0, 0, 1], 0.5), atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(a=quat, b=quat, v=st.tuples(*[st.floats(-3.0, 3.0)] * 3).map(np.array))
def test_single_quaternion_helpers_are_the_vectorized_ones(
    a: np.ndarray, b: np.ndarray, v: np.ndarray
) -> None:
    """The EKF's one-quaternion forms: the product bit for bit, the rest to an ulp or two
    (``math`` against numpy's sin/cos/arctan2 and dot)."""
    np.testing.assert_array_equal(frames.multiply_one(a, b), frames.multiply(a, b))
    np.testing.assert_array_max_ulp(frames.normalize_one(3.0 * b), frames.normalize(3.0 * b), 2)
    assert_allclose(frames.from_rotvec_one(v), frames.from_rotvec(v), rtol=1e-15, atol=1e-15)
    assert_allclose(frames.from_rotvec_one(1e-10 * v), frames.from_rotvec(1e-10 * v), atol=1e-24)
    assert_allclose(frames.attitude_error_one(a, b), frames.attitude_error(a, b), atol=1e-14)
    near = frames.multiply(frames.from_rotvec(1e-10 * v), b)
    assert_allclose(frames.attitude_error_one(near, b), frames.attitude_error(near, b), atol=1e-22)
