"""Rotations as unit quaternions ``(w, x, y, z)``: conversions, the
exponential and logarithm maps, and spherical interpolation, on arrays of
any leading shape (the pose spec and the motion sampler use them)."""

from __future__ import annotations

import numpy as np

__all__ = [
    "axis_angle_matrix",
    "quaternion_matrix",
    "matrix_quaternion",
    "qmul",
    "qconj",
    "qexp",
    "qlog",
    "slerp",
]


def axis_angle_matrix(axis, degrees: float) -> np.ndarray:
    """(3, 3) rotation by ``degrees`` about ``axis`` (right-handed; the axis
    need not be unit, but not zero)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    t = np.radians(float(degrees))
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(t) * K + (1.0 - np.cos(t)) * (K @ K)


def quaternion_matrix(q) -> np.ndarray:
    """(..., 3, 3) rotation matrices of (..., 4) unit quaternions."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_quaternion(R) -> np.ndarray:
    """(..., 4) unit quaternions (w >= 0) of (..., 3, 3) rotation matrices.

    Each quaternion is the eigenvector of the largest eigenvalue of
    Bar-Itzhack's symmetric 4x4 matrix, which is exact for a rotation and
    the nearest rotation's for a matrix that is nearly one."""
    R = np.asarray(R, dtype=np.float64)
    m = R.reshape(-1, 3, 3)
    K = np.empty((len(m), 4, 4))
    r = {(i, j): m[:, i, j] for i in range(3) for j in range(3)}
    K[:, 0, 0] = r[0, 0] + r[1, 1] + r[2, 2]
    K[:, 1, 1] = r[0, 0] - r[1, 1] - r[2, 2]
    K[:, 2, 2] = r[1, 1] - r[0, 0] - r[2, 2]
    K[:, 3, 3] = r[2, 2] - r[0, 0] - r[1, 1]
    K[:, 0, 1] = K[:, 1, 0] = r[2, 1] - r[1, 2]
    K[:, 0, 2] = K[:, 2, 0] = r[0, 2] - r[2, 0]
    K[:, 0, 3] = K[:, 3, 0] = r[1, 0] - r[0, 1]
    K[:, 1, 2] = K[:, 2, 1] = r[0, 1] + r[1, 0]
    K[:, 1, 3] = K[:, 3, 1] = r[0, 2] + r[2, 0]
    K[:, 2, 3] = K[:, 3, 2] = r[1, 2] + r[2, 1]
    _, vecs = np.linalg.eigh(K)
    q = vecs[:, :, -1]
    q = q * np.where(q[:, :1] < 0.0, -1.0, 1.0)
    return (q / np.linalg.norm(q, axis=1, keepdims=True)).reshape(R.shape[:-2] + (4,))


def qmul(a, b) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def qconj(q) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    return np.asarray(q, dtype=np.float64) * np.array([1.0, -1.0, -1.0, -1.0])


def qexp(r) -> np.ndarray:
    """(..., 4) unit quaternion of the (..., 3) rotation vector ``r``
    (axis times angle in radians)."""
    r = np.asarray(r, dtype=np.float64)
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * theta
    # sin(theta/2)/theta, continued to 1/2 at theta = 0
    s = np.where(theta > 1e-12, np.sin(half) / np.where(theta > 1e-12, theta, 1.0), 0.5)
    return np.concatenate([np.cos(half), s * r], axis=-1)


def qlog(q) -> np.ndarray:
    """(..., 3) rotation vector of the (..., 4) unit quaternion ``q`` (the
    inverse of :func:`qexp`; the angle in [0, 2 pi) for ``w`` of either sign,
    so pass quaternions on the hemisphere ``w >= 0`` for the shortest one)."""
    q = np.asarray(q, dtype=np.float64)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    theta = 2.0 * np.arctan2(s, q[..., :1])
    k = np.where(s > 1e-12, theta / np.where(s > 1e-12, s, 1.0), 2.0)
    return k * v


def slerp(a, b, u) -> np.ndarray:
    """Spherical linear interpolation of (..., 4) unit quaternions at ``u``
    (broadcast), along the shorter arc."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)[..., None]
    d = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(d < 0.0, -b, b)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    sin_t = np.sin(theta)
    small = sin_t < 1e-9
    safe = np.where(small, 1.0, sin_t)
    wa = np.where(small, 1.0 - u, np.sin((1.0 - u) * theta) / safe)
    wb = np.where(small, u, np.sin(u * theta) / safe)
    out = wa * a + wb * b
    return out / np.linalg.norm(out, axis=-1, keepdims=True)
