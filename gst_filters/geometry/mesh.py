"""Small mesh utilities shared by the kernels: validation (of a mesh, and of
a garment's units and placement on a body), normals, areas, vertex-face
incidence, connected components, boundary vertices, one point per cube."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from gst_filters.errors import BadMeshError

__all__ = [
    "GARMENT_SIZE_RATIO",
    "GARMENT_REACH",
    "validate_mesh",
    "check_garment_on_body",
    "face_normals",
    "face_areas",
    "vertex_face_incidence",
    "vertex_components",
    "boundary_vertices",
    "cube_representatives",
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


#: a garment whose bounding box is more than this many times the body's is in
#: another unit (a garment's is at most about the body's: the sample gowns', 0.81 times)
GARMENT_SIZE_RATIO = 10.0
#: metres a garment's bounding box may lie outside the body's (a cape, a train)
GARMENT_REACH = 0.2


def _metres(x: float) -> str:
    return f"{x:.3g}" if x < 1000 else f"{x:.0f}"


def check_garment_on_body(V_body, V_garment, body: str = "standard body") -> None:
    """Refuse a garment in another unit or away from the body it is on.

    Parameters
    ----------
    V_body : (n_b, 3) float64
    V_garment : (n, 3) float64
        finite vertices (as :func:`validate_mesh` returns them), in metres.
    body : str
        the body's name in messages.

    Raises
    ------
    BadMeshError
        the garment's bounding-box diagonal is more than
        :data:`GARMENT_SIZE_RATIO` times the body's (a garment in millimetres
        is about 1000 times), or its bounding box does not meet the body's
        grown by :data:`GARMENT_REACH` on every side.
    """
    lo_b, hi_b = V_body.min(axis=0), V_body.max(axis=0)
    lo_g, hi_g = V_garment.min(axis=0), V_garment.max(axis=0)
    d_body, d_garment = float(np.linalg.norm(hi_b - lo_b)), float(np.linalg.norm(hi_g - lo_g))
    if d_body > 0 and d_garment > GARMENT_SIZE_RATIO * d_body:
        ratio = d_garment / d_body
        unit = "millimetres" if ratio > 300 else "centimetres" if ratio > 30 else "another unit"
        raise BadMeshError(
            f"garment: its bounding box ({_metres(d_garment)} m) is {ratio:.0f} times the {body}'s "
            f"({_metres(d_body)} m): is it in {unit}? this tool works in metres"
        )
    gap = float(np.linalg.norm(np.maximum(0.0, np.maximum(lo_g - hi_b, lo_b - hi_g))))
    if gap > GARMENT_REACH:
        raise BadMeshError(f"garment: {_metres(gap)} m from the {body}: it must be placed on it")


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


def cube_representatives(P, cell: float) -> np.ndarray:
    """One point of ``P`` (n, d) per cube of side ``cell`` of the grid
    aligned with the origin: the point nearest the cube's centre, the lower
    index on a tie; the indices ascending.  The same indices for the same
    points whatever else is computed."""
    P = np.asarray(P, dtype=np.float64)
    n = P.shape[0]
    if n == 0:
        return np.arange(0)
    key = np.floor(P / cell).astype(np.int64)
    d = np.linalg.norm(P - (key + 0.5) * cell, axis=1)
    # one integer a cube (row-major over the cubes the points span) where
    # that fits in int64, else the cube's coordinates as keys
    k0 = key - key.min(axis=0)
    span = k0.max(axis=0) + 1
    if float(np.prod(span.astype(np.float64))) < 2.0**62:
        flat = np.ravel_multi_index(tuple(k0.T), tuple(int(x) for x in span))
        order = np.lexsort((np.arange(n), d, flat))
        ks = flat[order]
        first = np.ones(n, dtype=bool)
        first[1:] = ks[1:] != ks[:-1]
    else:  # (lexsort: the last key is the primary one)
        order = np.lexsort((np.arange(n), d) + tuple(key[:, j] for j in reversed(range(P.shape[1]))))
        kk = key[order]
        first = np.ones(n, dtype=bool)
        first[1:] = np.any(kk[1:] != kk[:-1], axis=1)
    return np.sort(order[first])
