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
from numba import njit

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
    A compiled loop over the vertices, each over the pairs of its triangles
    (the triangles of each vertex in the order of ``F``).
    """
    V, F = validate_mesh(V, F, "fold curvature")
    n = V.shape[0]
    N, norms = face_normals(V, F)
    scale = max(float(np.abs(V).max()), 1.0)
    ok = norms > (1e-14 * scale * scale)
    return _fold_min(np.ascontiguousarray(N), np.ascontiguousarray(F, dtype=np.int64), ok, n)


@njit(cache=True)
def _fold_min(N, F, ok, n):  # pragma: no cover (numba)
    """r(v) clipped to [-1, 1]: the least dot product of the unit normals
    ``N`` over the pairs (each triangle with itself too) of the triangles
    around each vertex that ``ok`` keeps; 1 where a vertex has fewer than
    two."""
    m = F.shape[0]
    deg = np.zeros(n + 1, dtype=np.int64)
    for f in range(m):
        if ok[f]:
            for c in range(3):
                deg[F[f, c] + 1] += 1
    for v in range(n):
        deg[v + 1] += deg[v]
    fill = deg[:n].copy()
    faces = np.empty(deg[n], dtype=np.int64)
    for f in range(m):
        if ok[f]:
            for c in range(3):
                v = F[f, c]
                faces[fill[v]] = f
                fill[v] += 1
    r = np.ones(n)
    for v in range(n):
        a, b = deg[v], deg[v + 1]
        if b - a < 2:
            continue
        lo = np.inf
        for i in range(a, b):
            p = faces[i]
            for j in range(a, b):
                q = faces[j]
                # (in the order NumPy's einsum sums three products on x86-64:
                # the same bits as an einsum of the normals)
                d = (N[p, 0] * N[q, 0] + N[p, 2] * N[q, 2]) + N[p, 1] * N[q, 1]
                if d < lo:
                    lo = d
        r[v] = min(1.0, max(-1.0, lo))
    return r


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
