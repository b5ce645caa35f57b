"""Skinning: a mesh carried by blended bone transforms.

Linear blend skinning averages the bones' matrices, which shrinks a joint
that bends or twists (the "candy wrapper" at an elbow or a shoulder);
dual-quaternion skinning (Kavan et al. 2008) blends the bones' rigid
motions as unit dual quaternions instead, so every vertex moves rigidly and
a twisted joint keeps its volume.  DQS is the default everywhere a body or
a garment is posed.
"""

from __future__ import annotations

import numpy as np

from gst_filters.errors import BadParameterError

__all__ = ["skin", "skin_lbs", "skin_dqs", "blended_transforms", "SKINNINGS"]

SKINNINGS = ("dqs", "lbs")


def _check(V, bones, weights, T):
    V = np.asarray(V, dtype=np.float64)
    bones = np.asarray(bones, dtype=np.int64)
    weights = np.asarray(weights, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3 or bones.shape != weights.shape or len(bones) != len(V):
        raise BadParameterError(
            f"skinning: {V.shape} vertices with {bones.shape} bone indices and {weights.shape} weights"
        )
    if T.ndim != 3 or T.shape[1:] != (4, 4) or (bones.size and bones.max() >= len(T)):
        raise BadParameterError(f"skinning: {T.shape} bone transforms for bone indices up to {bones.max()}")
    return V, bones, weights, T


def skin_lbs(V, bones, weights, T):
    """(n, 3) ``sum_k w_k T_k v`` (linear blend skinning)."""
    V, bones, weights, T = _check(V, bones, weights, T)
    M = np.einsum("nk,nkij->nij", weights, T[bones][:, :, :3, :])  # (n, 3, 4)
    return np.einsum("nij,nj->ni", M[:, :, :3], V) + M[:, :, 3]


def _to_dual_quaternions(T):
    """(b, 4) rotation quaternions (w, x, y, z) and (b, 4) dual parts of rigid transforms."""
    R = T[:, :3, :3]
    t = T[:, :3, 3]
    q = _matrix_to_quaternion(R)
    # dual part: 0.5 * (0, t) * q
    tw = np.zeros((len(T), 4))
    tw[:, 1:] = t
    d = 0.5 * _qmul(tw, q)
    return q, d


def _matrix_to_quaternion(R):
    """(b, 4) unit quaternions (w, x, y, z) of rotation matrices (Shepperd's method)."""
    b = len(R)
    q = np.empty((b, 4))
    tr = np.trace(R, axis1=1, axis2=2)
    diag = np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    pick = np.argmax(np.concatenate([tr[:, None], diag], axis=1), axis=1)
    for i in range(b):
        m = R[i]
        k = pick[i]
        if k == 0:
            s = 2.0 * np.sqrt(max(1.0 + tr[i], 1e-300))
            q[i] = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        elif k == 1:
            s = 2.0 * np.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 1e-300))
            q[i] = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
        elif k == 2:
            s = 2.0 * np.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 1e-300))
            q[i] = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
        else:
            s = 2.0 * np.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 1e-300))
            q[i] = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q


def _qmul(a, b):
    """Hamilton product of (..., 4) quaternions (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def blended_transforms(bones, weights, T, method: str = "dqs"):
    """(n, 3, 4) each vertex's blended transform (rigid for ``"dqs"``)."""
    bones = np.asarray(bones, dtype=np.int64)
    weights = np.asarray(weights, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    if method == "lbs":
        return np.einsum("nk,nkij->nij", weights, T[bones][:, :, :3, :])
    if method != "dqs":
        raise BadParameterError(f"skinning must be one of {', '.join(SKINNINGS)}, got {method!r}")
    q, d = _to_dual_quaternions(T)
    qv = q[bones]  # (n, k, 4)
    dv = d[bones]
    # antipodality: every bone's quaternion on the hemisphere of the vertex's heaviest bone
    ref = qv[np.arange(len(bones)), np.argmax(weights, axis=1)]
    sgn = np.where(np.einsum("nkc,nc->nk", qv, ref) < 0.0, -1.0, 1.0)
    w = weights * sgn
    qb = np.einsum("nk,nkc->nc", w, qv)
    db = np.einsum("nk,nkc->nc", w, dv)
    norm = np.linalg.norm(qb, axis=1)
    norm = np.where(norm > 1e-12, norm, 1.0)
    qb /= norm[:, None]
    db /= norm[:, None]
    qw, qx, qy, qz = qb.T
    R = np.empty((len(qb), 3, 3))
    R[:, 0, 0] = 1 - 2 * (qy * qy + qz * qz)
    R[:, 0, 1] = 2 * (qx * qy - qw * qz)
    R[:, 0, 2] = 2 * (qx * qz + qw * qy)
    R[:, 1, 0] = 2 * (qx * qy + qw * qz)
    R[:, 1, 1] = 1 - 2 * (qx * qx + qz * qz)
    R[:, 1, 2] = 2 * (qy * qz - qw * qx)
    R[:, 2, 0] = 2 * (qx * qz - qw * qy)
    R[:, 2, 1] = 2 * (qy * qz + qw * qx)
    R[:, 2, 2] = 1 - 2 * (qx * qx + qy * qy)
    # translation: 2 * d * conj(q), vector part (after the normalisation d . q = 0 is not needed)
    conj = qb * np.array([1.0, -1.0, -1.0, -1.0])
    # remove the part of d along q so that the blend is a rigid motion
    d_par = np.einsum("nc,nc->n", db, qb)[:, None] * qb
    t = 2.0 * _qmul(db - d_par, conj)[:, 1:]
    return np.concatenate([R, t[:, :, None]], axis=2)


def skin_dqs(V, bones, weights, T):
    """(n, 3) dual-quaternion skinning of ``V`` (Kavan et al. 2008)."""
    V, bones, weights, T = _check(V, bones, weights, T)
    M = blended_transforms(bones, weights, T, "dqs")
    return np.einsum("nij,nj->ni", M[:, :, :3], V) + M[:, :, 3]


def skin(V, bones, weights, T, method: str = "dqs"):
    """(n, 3) ``V`` skinned by ``method`` (``"dqs"`` or ``"lbs"``)."""
    if method == "lbs":
        return skin_lbs(V, bones, weights, T)
    if method == "dqs":
        return skin_dqs(V, bones, weights, T)
    raise BadParameterError(f"skinning must be one of {', '.join(SKINNINGS)}, got {method!r}")
