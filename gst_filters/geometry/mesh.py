"""Small mesh utilities shared by the kernels: validation, normals, areas,
vertex-face incidence, connected components, boundary vertices."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from gst_filters.errors import BadMeshError

__all__ = [
    "validate_mesh",
    "face_normals",
    "face_areas",
    "vertex_face_incidence",
    "vertex_components",
    "boundary_vertices",
]


def validate_mesh(V, F, what: str = "mesh"):
    """Coerce and check a triangle mesh.

    Parameters
    ----------
    V : (n, 3) array_like of float
    F : (m, 3) array_like of int
    what : str
        name used in error messages (a layer label or a file name).

    Returns
    -------
    V : (n, 3) float64
    F : (m, 3) int64

    Raises
    ------
    BadMeshError
        empty, wrong shape, non-finite vertex, or face index out of range.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3:
        raise BadMeshError(f"{what}: vertices must be an (n, 3) array, got shape {V.shape}")
    if V.shape[0] == 0:
        raise BadMeshError(f"{what}: mesh is empty (no vertices)")
    if F.size == 0:
        raise BadMeshError(f"{what}: mesh has no faces")
    if F.ndim != 2 or F.shape[1] != 3:
        raise BadMeshError(f"{what}: faces must be an (m, 3) array of triangles, got shape {F.shape}")
    if not np.issubdtype(F.dtype, np.integer):
        raise BadMeshError(f"{what}: face indices must be integers, got {F.dtype}")
    F = F.astype(np.int64)
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        raise BadMeshError(
            f"{what}: {int(bad.sum())} vertices are NaN or inf (first: vertex {int(np.flatnonzero(bad)[0])})"
        )
    if F.min() < 0 or F.max() >= V.shape[0]:
        raise BadMeshError(
            f"{what}: face index out of range: indices span {F.min()}..{F.max()}, mesh has {V.shape[0]} vertices"
        )
    return V, F


def face_normals(V, F, *, eps: float = 0.0):
    """Unit face normals and the raw cross-product norms.

    Returns
    -------
    N : (m, 3) float64
        unit normals; zero rows for faces whose doubled area is <= eps.
    norms : (m,) float64
        |(v1 - v0) x (v2 - v0)| (twice the area).
    """
    C = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    norms = np.linalg.norm(C, axis=1)
    N = np.zeros_like(C)
    ok = norms > eps
    N[ok] = C[ok] / norms[ok, None]
    return N, norms


def face_areas(V, F):
    """Triangle areas, (m,) float64."""
    return 0.5 * face_normals(V, F)[1]


def vertex_face_incidence(F, n_vertices: int) -> sp.csr_matrix:
    """Sparse (n_vertices, m) incidence matrix: entry (v, f) = 1 if v in f."""
    m = F.shape[0]
    rows = F.reshape(-1)
    cols = np.repeat(np.arange(m), 3)
    A = sp.csr_matrix((np.ones(rows.shape[0]), (rows, cols)), shape=(n_vertices, m))
    A.sum_duplicates()
    A.data[:] = 1.0
    return A


def vertex_components(F, n_vertices: int) -> np.ndarray:
    """Connected-component label per vertex (through faces), (n,) int."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    A = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    return connected_components(A, directed=False)[1]


def boundary_vertices(F, n_vertices: int) -> np.ndarray:
    """Boolean mask of vertices on an edge used by exactly one face."""
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    key = e[:, 0] * np.int64(n_vertices) + e[:, 1]
    uniq, counts = np.unique(key, return_counts=True)
    b = uniq[counts == 1]
    mask = np.zeros(n_vertices, dtype=bool)
    mask[b // n_vertices] = True
    mask[b % n_vertices] = True
    return mask
