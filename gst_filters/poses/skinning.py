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
from gst_filters.poses.rotations import matrix_quaternion, qmul, quaternion_matrix

__all__ = ["skin", "skin_lbs", "skin_dqs", "reskin", "blended_transforms", "SKINNINGS"]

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
    q = matrix_quaternion(T[:, :3, :3])
    # dual part: 0.5 * (0, t) * q
    tw = np.zeros((len(T), 4))
    tw[:, 1:] = T[:, :3, 3]
    return q, 0.5 * qmul(tw, q)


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
    R = quaternion_matrix(qb)
    # translation: the vector part of 2 d conj(q), with the part of d along q
    # removed (a blend of unit dual quaternions need not keep d . q = 0)
    conj = qb * np.array([1.0, -1.0, -1.0, -1.0])
    d_par = np.einsum("nc,nc->n", db, qb)[:, None] * qb
    t = 2.0 * qmul(db - d_par, conj)[:, 1:]
    return np.concatenate([R, t[:, :, None]], axis=2)


def skin_dqs(V, bones, weights, T):
    """(n, 3) dual-quaternion skinning of ``V`` (Kavan et al. 2008)."""
    V, bones, weights, T = _check(V, bones, weights, T)
    M = blended_transforms(bones, weights, T, "dqs")
    return np.einsum("nij,nj->ni", M[:, :, :3], V) + M[:, :, 3]


def reskin(X, bones, weights, T_from, T_to):
    """(n, 3) points ``X`` of a garment skinned at ``T_from`` moved to
    ``T_to``: back to the A-pose by each vertex's blended (rigid)
    transform at ``T_from``, then forward by its blend at ``T_to``
    (dual quaternions); where ``X`` is ``skin(V, ..., T_from)`` this is
    ``skin(V, ..., T_to)``, and whatever the cloth did at ``T_from``
    (a ride-up, a fold) goes along."""
    X, bones, weights, T_from = _check(X, bones, weights, T_from)
    Ma = blended_transforms(bones, weights, T_from, "dqs")
    Mb = blended_transforms(bones, weights, np.asarray(T_to, dtype=np.float64), "dqs")
    rest = np.einsum("nji,nj->ni", Ma[:, :, :3], X - Ma[:, :, 3])
    return np.einsum("nij,nj->ni", Mb[:, :, :3], rest) + Mb[:, :, 3]


def skin(V, bones, weights, T, method: str = "dqs"):
    """(n, 3) ``V`` skinned by ``method`` (``"dqs"`` or ``"lbs"``)."""
    if method == "lbs":
        return skin_lbs(V, bones, weights, T)
    if method == "dqs":
        return skin_dqs(V, bones, weights, T)
    raise BadParameterError(f"skinning must be one of {', '.join(SKINNINGS)}, got {method!r}")
