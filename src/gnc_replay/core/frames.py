"""Rotations in the project's one attitude convention.

A quaternion ``q = (x, y, z, w)`` (Hamilton, scalar last) stands for the attitude matrix
``R(q)`` with ``v_body = R(q) @ v_J2000``: the SPICE C-matrix, which is the conjugate of
REP-103's "orientation of body in world". ``R(q)`` is the ordinary Hamilton rotation matrix
of ``q`` (what ``scipy.spatial.transform.Rotation.from_quat(q).as_matrix()`` returns), and
``R(p ⊗ q) = R(p) @ R(q)``.

Example: a body turned +90° about J2000 Z has ``q = (0, 0, -0.7071, 0.7071)``, which maps
J2000 x̂ to body ``(0, -1, 0)``.

Kinematics: with body rate ω (rad/s, body frame), ``dR/dt = -[ω×] R``; a body-frame delta
angle φ over a step gives ``R_{k+1} = exp(-[φ×]) R_k``, i.e. ``q_{k+1} = q(-φ) ⊗ q_k``.

J2000 and ICRF are treated as one frame (they differ by ~20 mas, far below these errors).

All functions are vectorized over leading axes: quaternions are ``(..., 4)``, vectors
``(..., 3)``, matrices ``(..., 3, 3)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gnc_replay.errors import NumericError

Array = NDArray[np.float64]

_SMALL = 1e-8


def as_quat(q: ArrayLike) -> Array:
    """Return ``q`` as a float array of shape ``(..., 4)`` (x, y, z, w)."""
    arr = np.asarray(q, dtype=np.float64)
    if arr.shape[-1:] != (4,):
        raise NumericError(f"quaternion must have 4 components (x, y, z, w), got shape {arr.shape}")
    return arr


def identity(shape: tuple[int, ...] = ()) -> Array:
    """Identity quaternion(s) of the given leading shape."""
    q = np.zeros((*shape, 4))
    q[..., 3] = 1.0
    return q


def normalize(q: ArrayLike) -> Array:
    """Unit quaternion(s) with non-negative scalar part (one sign per rotation).

    Raises:
        NumericError: (a ValueError) when a quaternion has zero or non-finite norm.
    """
    arr = as_quat(q)
    if arr.shape == (4,):  # one quaternion: scalar maths, as below to rounding
        x, y, z, w = arr.tolist()
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        if not math.isfinite(norm) or norm == 0.0:
            raise NumericError("quaternion of zero or non-finite norm cannot be normalized")
        if w / norm < 0.0:
            norm = -norm
        return np.array((x / norm, y / norm, z / norm, w / norm))
    n = np.linalg.norm(arr, axis=-1, keepdims=True)
    if not np.all(np.isfinite(n)) or np.any(n == 0.0):
        raise NumericError("quaternion of zero or non-finite norm cannot be normalized")
    out = arr / n
    signed: Array = np.where(out[..., 3:4] < 0.0, -out, out)
    return signed


def conjugate(q: ArrayLike) -> Array:
    """Conjugate (inverse of a unit quaternion): ``R(q*) = R(q).T``."""
    out = np.array(as_quat(q), copy=True)
    out[..., :3] *= -1.0
    return out


def multiply(p: ArrayLike, q: ArrayLike) -> Array:
    """Hamilton product ``p ⊗ q``, so that ``R(p ⊗ q) = R(p) @ R(q)``."""
    a = as_quat(p)
    b = as_quat(q)
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ),
        axis=-1,
    )


def to_matrix(q: ArrayLike) -> Array:
    """Attitude matrix ``R(q)`` (J2000 → body): ``v_body = R @ v_J2000``."""
    a = as_quat(q)
    x, y, z, w = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    r = np.empty((*a.shape[:-1], 3, 3))
    r[..., 0, 0] = 1 - 2 * (yy + zz)
    r[..., 0, 1] = 2 * (xy - wz)
    r[..., 0, 2] = 2 * (xz + wy)
    r[..., 1, 0] = 2 * (xy + wz)
    r[..., 1, 1] = 1 - 2 * (xx + zz)
    r[..., 1, 2] = 2 * (yz - wx)
    r[..., 2, 0] = 2 * (xz - wy)
    r[..., 2, 1] = 2 * (yz + wx)
    r[..., 2, 2] = 1 - 2 * (xx + yy)
    return r


def from_matrix(r: ArrayLike) -> Array:
    """Unit quaternion of an attitude (rotation) matrix, scalar part ≥ 0."""
    m = np.asarray(r, dtype=np.float64)
    if m.shape[-2:] != (3, 3):
        raise NumericError(f"rotation matrix must be 3x3, got shape {m.shape}")
    flat = m.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    tr = np.trace(flat, axis1=1, axis2=2)
    diag = np.diagonal(flat, axis1=1, axis2=2)
    choice = np.argmax(np.column_stack((diag, tr)), axis=1)
    for k in range(4):
        idx = choice == k
        if not np.any(idx):
            continue
        mk = flat[idx]
        if k == 3:
            s = np.sqrt(1.0 + tr[idx]) * 2.0
            out[idx] = np.column_stack(
                (
                    (mk[:, 2, 1] - mk[:, 1, 2]) / s,
                    (mk[:, 0, 2] - mk[:, 2, 0]) / s,
                    (mk[:, 1, 0] - mk[:, 0, 1]) / s,
                    0.25 * s,
                )
            )
        else:
            i, j, m3 = k, (k + 1) % 3, (k + 2) % 3
            s = np.sqrt(1.0 + mk[:, i, i] - mk[:, j, j] - mk[:, m3, m3]) * 2.0
            comp = np.empty((mk.shape[0], 4))
            comp[:, i] = 0.25 * s
            comp[:, j] = (mk[:, j, i] + mk[:, i, j]) / s
            comp[:, m3] = (mk[:, m3, i] + mk[:, i, m3]) / s
            comp[:, 3] = (mk[:, m3, j] - mk[:, j, m3]) / s
            out[idx] = comp
    return normalize(out.reshape((*m.shape[:-2], 4)))


def from_rotvec(theta: ArrayLike) -> Array:
    """Quaternion ``q(θ)`` of a rotation vector θ (rad): ``R(q(θ)) = exp([θ×])``."""
    v = np.asarray(theta, dtype=np.float64)
    if v.shape[-1:] != (3,):
        raise NumericError(f"rotation vector must have 3 components, got shape {v.shape}")
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    small = angle < _SMALL
    safe = np.where(small, 1.0, angle)
    scale = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / safe)
    return np.concatenate((v * scale, np.cos(half)), axis=-1)


def to_rotvec(q: ArrayLike) -> Array:
    """Rotation vector θ (rad, |θ| ≤ π) of a unit quaternion: inverse of :func:`from_rotvec`."""
    a = as_quat(q)
    a = np.where(a[..., 3:4] < 0.0, -a, a)
    vec = a[..., :3]
    s = np.linalg.norm(vec, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, a[..., 3:4])
    small = s < _SMALL
    # Small angles: angle / s = 2 asin(s) / s = 2 (1 + s²/6 + ...), with no division by w
    # (a half turn, w = 0, would divide by zero in the branch np.where discards).
    scale = np.where(small, 2.0 * (1.0 + s**2 / 6.0), angle / np.where(small, 1.0, s))
    rotvec: Array = vec * scale
    return rotvec


def from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> Array:
    """Quaternion of a right-handed rotation by ``angle`` (rad) about unit ``axis``."""
    ax = np.asarray(axis, dtype=np.float64)
    ax = ax / np.linalg.norm(ax, axis=-1, keepdims=True)
    return from_rotvec(ax * np.asarray(angle, dtype=np.float64)[..., None])


def frame_rotation(axis: ArrayLike, angle: ArrayLike) -> Array:
    """Attitude of a body turned by ``angle`` (rad) about ``axis`` (J2000) from J2000 itself.

    The body frame's axes are the J2000 axes rotated actively; its attitude matrix (J2000 →
    body) is the transpose of that rotation: ``q = from_axis_angle(axis, -angle)``.
    """
    return from_axis_angle(axis, -np.asarray(angle, dtype=np.float64))


def rotate_to_body(q: ArrayLike, v_j2000: ArrayLike) -> Array:
    """``v_body = R(q) @ v_J2000``."""
    out: Array = np.einsum("...ij,...j->...i", to_matrix(q), np.asarray(v_j2000, dtype=float))
    return out


def rotate_to_j2000(q: ArrayLike, v_body: ArrayLike) -> Array:
    """``v_J2000 = R(q).T @ v_body``."""
    out: Array = np.einsum("...ji,...j->...i", to_matrix(q), np.asarray(v_body, dtype=float))
    return out


def attitude_error(q_ref: ArrayLike, q_est: ArrayLike) -> Array:
    """Small rotation θ (body, rad) with ``q_ref = q(θ) ⊗ q_est``.

    This is the rotation that takes the estimate onto the reference, in the sense of
    :mod:`gnc_replay.core.frames`: ``R_ref = exp([θ×]) R_est``. For a gyro-only estimate
    and the true attitude it equals the accumulated gyro error (measured − true).
    """
    return to_rotvec(multiply(as_quat(q_ref), conjugate(q_est)))


def step(q: ArrayLike, delta_angle_body: ArrayLike) -> Array:
    """Propagate attitude(s) by body-frame delta angle(s) φ: ``q(-φ) ⊗ q``."""
    return multiply(from_rotvec(-np.asarray(delta_angle_body, dtype=np.float64)), q)


def integrate(q0: ArrayLike, delta_angles_body: ArrayLike) -> Array:
    """Attitude history from body-frame delta angles, exactly (rotation-vector exponential).

    Computes ``q_k = q(-φ_k) ⊗ ... ⊗ q(-φ_1) ⊗ q0`` for every k with a log-depth parallel
    prefix product, so a 5-hour 8 Hz history (144k steps) costs ~18 vectorized passes.

    Args:
        q0: initial attitude (4,), J2000 → body.
        delta_angles_body: (N, 3) body-frame rotation increments, rad.

    Returns:
        (N + 1, 4) attitudes, row 0 is ``q0``, each normalized.
    """
    phi = np.asarray(delta_angles_body, dtype=np.float64).reshape(-1, 3)
    steps = from_rotvec(-phi)
    n = steps.shape[0]
    shift = 1
    while shift < n:
        later = steps[shift:]
        steps = np.concatenate((steps[:shift], multiply(later, steps[:-shift])), axis=0)
        shift *= 2
    out = np.empty((n + 1, 4))
    out[0] = normalize(q0)
    if n:
        out[1:] = normalize(multiply(steps, out[0]))
    return out


# Single quaternions on Python floats: the same expressions as the vectorized functions,
# without the generality that costs tens of µs per call on one quaternion (the EKF calls
# them per fix). Inputs are assumed finite; nothing is checked.


def multiply_one(a: Array, b: Array) -> Array:
    """Hamilton product ``a ⊗ b`` of two single quaternions (x, y, z, w), as :func:`multiply`."""
    ax, ay, az, aw = float(a[0]), float(a[1]), float(a[2]), float(a[3])
    bx, by, bz, bw = float(b[0]), float(b[1]), float(b[2]), float(b[3])
    return np.array(
        (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        )
    )


def normalize_one(q: Array) -> Array:
    """Unit single quaternion with w ≥ 0 (norm from ``q @ q``; a zero norm is not caught)."""
    n = math.sqrt(float(q @ q))
    if q[3] < 0.0:
        n = -n
    out: Array = q / n
    return out


def from_rotvec_one(v: Array) -> Array:
    """``q(θ)`` of one rotation vector θ (rad), as :func:`from_rotvec` with :mod:`math`."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    angle = math.sqrt(x * x + y * y + z * z)
    s = 0.5 - angle * angle / 48.0 if angle < _SMALL else math.sin(0.5 * angle) / angle
    return np.array((x * s, y * s, z * s, math.cos(0.5 * angle)))


def attitude_error_one(q_ref: Array, q_est: Array) -> Array:
    """θ (body, rad) with ``q_ref = q(θ) ⊗ q_est`` for one pair, as :func:`attitude_error`."""
    conj = np.array((-q_est[0], -q_est[1], -q_est[2], q_est[3]))
    d = multiply_one(q_ref, conj)
    if d[3] < 0.0:
        d = -d
    s = math.sqrt(float(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]))
    w = float(d[3])
    scale = 2.0 / w * (1.0 - s * s / (3.0 * w * w)) if s < _SMALL else 2.0 * math.atan2(s, w) / s
    out: Array = d[:3] * scale
    return out


def slerp(q0: ArrayLike, q1: ArrayLike, fraction: ArrayLike) -> Array:
    """Spherical interpolation from ``q0`` (fraction 0) to ``q1`` (fraction 1)."""
    a = normalize(q0)
    b = normalize(q1)
    f = np.asarray(fraction, dtype=np.float64)
    delta = to_rotvec(multiply(b, conjugate(a)))
    return normalize(multiply(from_rotvec(delta * f[..., None]), a))


def skew(v: ArrayLike) -> Array:
    """Cross-product matrix ``[v×]`` with ``[v×] @ u = v × u``."""
    a = np.asarray(v, dtype=np.float64)
    out = np.zeros((*a.shape[:-1], 3, 3))
    out[..., 0, 1] = -a[..., 2]
    out[..., 0, 2] = a[..., 1]
    out[..., 1, 0] = a[..., 2]
    out[..., 1, 2] = -a[..., 0]
    out[..., 2, 0] = -a[..., 1]
    out[..., 2, 1] = a[..., 0]
    return out


def ra_dec_deg(v_icrf: ArrayLike) -> tuple[Array, Array]:
    """Right ascension in [0, 360) and declination in [-90, 90] (deg) of ICRF vector(s)."""
    v = np.asarray(v_icrf, dtype=np.float64)
    ra = np.degrees(np.arctan2(v[..., 1], v[..., 0])) % 360.0
    dec = np.degrees(np.arctan2(v[..., 2], np.hypot(v[..., 0], v[..., 1])))
    return ra, dec


def unit_from_ra_dec(ra_deg: ArrayLike, dec_deg: ArrayLike) -> Array:
    """ICRF unit vector(s) of right ascension and declination (deg)."""
    ra = np.radians(np.asarray(ra_deg, dtype=np.float64))
    dec = np.radians(np.asarray(dec_deg, dtype=np.float64))
    return np.stack((np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)), axis=-1)
