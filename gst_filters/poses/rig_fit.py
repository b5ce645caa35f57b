"""A rig for a body of the sample topology that has none (a fitted scan,
a body edited elsewhere), learned from the body family's rigs.

Joints.  Every joint (a bone's rest origin) is a fixed linear combination
of the body's vertices, learned across the family bodies by ridge least
squares (:func:`fit_joint_regressor`): the support of a joint is the
:data:`SUPPORT` vertices nearest to it on the family's mean body; its
weights sum to one (so the joint moves with the body) and reproduce every
family body's joint, regularised towards the weights that reproduce the
mean body's joint with the least change from the support's centroid.  The
family's bodies are made by one body model whose joints move linearly
with its shape, so a combination that fits fourteen of them predicts the
fifteenth to a fraction of a millimetre (docs/poses.md, "A rig for any
body": the leave-one-out error).

Orientations and weights.  The family's rigs share their bones' rest
orientations and every vertex's skinning weights (one body model, one
topology: the bone axes do not follow the body's shape), so a regressed
rig takes both from the family body nearest to the new body (the least
mean vertex distance after removing the mean offset); should a family
differ, the nearest body's are the best guess.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.poses.kinematics import Rig

__all__ = [
    "SUPPORT",
    "RIDGE",
    "JointRegressor",
    "fit_joint_regressor",
    "regress_rig",
    "nearest_family_body",
    "leave_one_out_joint_errors",
]

#: the vertices each joint is a combination of
SUPPORT = 2048
#: the ridge weight, relative to the mean squared size of a row of the system
RIDGE = 1e-8


@dataclass(frozen=True)
class JointRegressor:
    """``support`` (b, s) vertex indices and ``weights`` (b, s): joint j is
    ``weights[j] @ V[support[j]]``."""

    support: np.ndarray
    weights: np.ndarray

    def joints(self, V) -> np.ndarray:
        """(b, 3) the joints of body ``V``."""
        V = np.asarray(V, dtype=np.float64)
        return np.einsum("bs,bsc->bc", self.weights, V[self.support])


def _stack(family):
    """(k, n, 3) vertices, (k, b, 3) joints and the rigs of a family
    ``{name: (V, Rig)}``; its bodies must share one topology and one rig."""
    if not family:
        raise BadParameterError("rig regression: the body family is empty")
    names = list(family)
    Vs = np.stack([np.asarray(family[n][0], dtype=np.float64) for n in names])
    rigs = [family[n][1] for n in names]
    labels = rigs[0].labels
    for n, r in zip(names, rigs):
        if r.labels != labels or not np.array_equal(r.parents, rigs[0].parents) or r.n_vertices != Vs.shape[1]:
            raise BadParameterError(f"rig regression: family body {n!r} has another rig or topology")
    Js = np.stack([r.joints() for r in rigs])
    return names, Vs, Js, rigs


def fit_joint_regressor(Vs, Js, *, support: int = SUPPORT, ridge: float = RIDGE) -> JointRegressor:
    """The joint regressor of bodies ``Vs`` (k, n, 3) with joints ``Js`` (k, b, 3).

    For each joint, the weights ``w`` over its support minimise
    ``sum_bodies |V_S^T w - J|^2 + lambda |w - w0|^2`` with ``sum w = 1``
    (as a heavily weighted row), ``w0`` the least change from uniform weights
    that reproduces the mean body's joint; solved in its dual form (one row
    per body and coordinate)."""
    Vs = np.asarray(Vs, dtype=np.float64)
    Js = np.asarray(Js, dtype=np.float64)
    k, n, _ = Vs.shape
    s = int(min(support, n))
    Vm, Jm = Vs.mean(axis=0), Js.mean(axis=0)
    _, S = cKDTree(Vm).query(Jm, k=s)
    S = np.sort(np.asarray(S, dtype=np.int64).reshape(len(Jm), s), axis=1)
    W = np.empty((len(Jm), s))
    for j in range(len(Jm)):
        idx = S[j]
        B = np.vstack([Vm[idx].T, np.ones((1, s))])
        u = np.full(s, 1.0 / s)
        w0 = u + B.T @ np.linalg.solve(B @ B.T, np.append(Jm[j], 1.0) - B @ u)
        A = np.vstack([np.transpose(Vs[:, idx, :], (0, 2, 1)).reshape(3 * k, s), 10.0 * np.ones((1, s))])
        y = np.append(Js[:, j, :].reshape(-1), 10.0)
        # (einsum, not BLAS: a threaded OpenBLAS GEMM of this shape slows
        # a hundredfold in a process where pymeshlab's OpenMP is loaded)
        G = np.einsum("ij,kj->ik", A, A)
        lam = ridge * np.trace(G) / len(G)
        W[j] = w0 + A.T @ np.linalg.solve(G + lam * np.eye(len(G)), y - A @ w0)
    return JointRegressor(S, W)


def nearest_family_body(V, Vs) -> tuple[int, float]:
    """Index of the family body (``Vs``, (k, n, 3)) nearest to ``V`` and its
    mean vertex distance (m), each with its mean offset removed."""
    V = np.asarray(V, dtype=np.float64)
    X = np.asarray(Vs, dtype=np.float64)
    d = np.linalg.norm((X - X.mean(axis=1, keepdims=True)) - (V - V.mean(axis=0)), axis=2).mean(axis=1)
    i = int(np.argmin(d))
    return i, float(d[i])


def regress_rig(V, family, *, regressor: JointRegressor | None = None, report: dict | None = None) -> Rig:
    """A rig for body ``V`` (the sample topology, A-pose) from a family.

    Parameters
    ----------
    V : (n, 3) float
    family : dict name -> (V, Rig)
        the family bodies and their rigs (one topology, one rig).
    regressor : JointRegressor, optional
        :func:`fit_joint_regressor` of the family (fitted when not given).
    report : dict, optional
        filled with ``nearest`` (the family body whose orientations and
        weights the rig takes), ``nearest_mean_distance_mm``.

    Raises
    ------
    BadMeshError
        ``V`` has another vertex count than the family's bodies.
    """
    names, Vs, Js, rigs = _stack(family)
    V = np.asarray(V, dtype=np.float64)
    if V.shape != Vs.shape[1:]:
        raise BadMeshError(
            f"body: has {len(V)} vertices, the family's {Vs.shape[1]}; it must be fitted onto the sample topology first"
        )
    reg = regressor if regressor is not None else fit_joint_regressor(Vs, Js)
    i, dist = nearest_family_body(V, Vs)
    near = rigs[i]
    rest = near.rest.copy()
    rest[:, :3, 3] = reg.joints(V)
    if report is not None:
        report.update(nearest=names[i], nearest_mean_distance_mm=round(1000.0 * dist, 3))
    return Rig(near.labels, near.parents, rest, near.vertex_bones, near.vertex_weights)


def leave_one_out_joint_errors(family, **kw) -> dict:
    """name -> (b,) each joint's error (m) when the body is held out of the
    family and its rig regressed from the others."""
    names, Vs, Js, _ = _stack(family)
    out = {}
    for i, name in enumerate(names):
        keep = np.arange(len(names)) != i
        reg = fit_joint_regressor(Vs[keep], Js[keep], **kw)
        out[name] = np.linalg.norm(reg.joints(Vs[i]) - Js[i], axis=1)
    return out
