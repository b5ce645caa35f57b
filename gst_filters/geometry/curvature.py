"""Fold curvature of the seed paper, Eqs. (15) and (16).

``r(v) = min_{i, j in p(v)} n_i . n_j`` over the triangles p(v) around
vertex v: the cosine of the sharpest fold at v (1 on a flat patch, -1 where
the surface folds back on itself).

Definitions where the paper is silent
-------------------------------------
* A vertex with a single incident triangle (a corner of an open mesh) has no
  pair of faces: ``r = 1`` (no fold can be seen there).
* Boundary vertices use the same formula over the triangles they have; no
  phantom faces are added.
* Isolated vertices (no triangle) get ``r = 1``.
* Degenerate triangles (zero area, no normal) are left out of p(v).
"""

from __future__ import annotations

import numpy as np

from gst_filters.errors import BadMeshError
from gst_filters.geometry.mesh import face_normals, validate_mesh

__all__ = ["fold_curvature", "fold_curvature_difference"]


def fold_curvature(V, F) -> np.ndarray:
    """Per-vertex fold curvature r(v), Eq. (15) of the seed paper.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int

    Returns
    -------
    r : (n,) float64 in [-1, 1]

    Notes
    -----
    Vectorised by vertex degree: vertices of equal degree d are handled
    together as an (count, d, d) block of normal dot products.
    """
    V, F = validate_mesh(V, F, "fold curvature")
    n = V.shape[0]
    N, norms = face_normals(V, F)
    scale = max(float(np.abs(V).max()), 1.0)
    ok = norms > (1e-14 * scale * scale)
    face_ids = np.repeat(np.arange(F.shape[0]), 3)[np.repeat(ok, 3)]
    verts = F[ok].reshape(-1)
    order = np.argsort(verts, kind="stable")
    verts, face_ids = verts[order], face_ids[order]
    deg = np.bincount(verts, minlength=n)
    start = np.concatenate([[0], np.cumsum(deg)[:-1]])
    r = np.ones(n, dtype=np.float64)
    for d in np.unique(deg):
        if d < 2:
            continue
        vs = np.flatnonzero(deg == d)
        idx = start[vs][:, None] + np.arange(d)[None, :]
        Nv = N[face_ids[idx]]  # (c, d, 3)
        dots = np.einsum("cik,cjk->cij", Nv, Nv)
        r[vs] = dots.reshape(len(vs), -1).min(axis=1)
    return np.clip(r, -1.0, 1.0)


def fold_curvature_difference(VA, FA, VB, FB):
    """Per-vertex |r_A - r_B| and r_AB, Eq. (16) of the seed paper.

    Parameters
    ----------
    VA, VB : (n, 3) float
        two versions of one garment (same vertex order).
    FA, FB : (m, 3) int
        their faces; they must be identical.

    Returns
    -------
    delta : (n,) float64
        |r(A_i) - r(B_i)| per vertex.
    r_ab : float
        mean of ``delta`` (Eq. 16).

    Raises
    ------
    BadMeshError
        the two meshes differ in topology.
    """
    VA, FA = validate_mesh(VA, FA, "curvature difference, mesh A")
    VB, FB = validate_mesh(VB, FB, "curvature difference, mesh B")
    if VA.shape != VB.shape or FA.shape != FB.shape or not np.array_equal(FA, FB):
        raise BadMeshError(
            "curvature difference needs two meshes of the same topology: "
            f"A has {VA.shape[0]} vertices and {FA.shape[0]} faces, "
            f"B has {VB.shape[0]} vertices and {FB.shape[0]} faces"
            + ("" if FA.shape != FB.shape else " (face lists differ)")
        )
    delta = np.abs(fold_curvature(VA, FA) - fold_curvature(VB, FB))
    return delta, float(delta.mean())
