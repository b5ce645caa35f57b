"""Panel triangulation: boundary resampling, hex-grid interior, Delaunay,
smoothing, quality report.

A permissive route (no Shewchuk Triangle, whose licence bars commercial
use): every edge of a panel outline is resampled at the target edge length
``h`` (an edge on a seam gets the count shared with its partner edge, so
both sides of a seam have the same number of vertices); the interior is
filled with a hexagonal grid of spacing ``h`` (points closer than
``0.55 h`` to the boundary dropped), triangulated by scipy's Delaunay
(Qhull, BSD-like licence); triangles whose centroid is outside the outline
are dropped, and the boundary is checked to be present edge by edge (where
Delaunay misses a boundary segment, the interior points near it are
removed and the triangulation redone).  Interior vertices are then relaxed
by Laplacian smoothing with the boundary fixed (steps that would flip a
triangle are undone), and the quality is reported: angles and edge lengths.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import Delaunay, cKDTree

from gst_filters.errors import BadParameterError

__all__ = [
    "resample_polyline",
    "points_in_polygon",
    "triangulate_polygon",
    "triangle_quality",
]


def resample_polyline(P, n: int) -> np.ndarray:
    """``n + 1`` points evenly spaced in arc length along polyline P (ends kept)."""
    P = np.asarray(P, dtype=np.float64)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(t, s, P[:, 0]), np.interp(t, s, P[:, 1])], axis=1)


def points_in_polygon(Q, P) -> np.ndarray:
    """Even-odd test of points Q (m, 2) against the closed polygon P (n, 2)."""
    Q = np.asarray(Q, dtype=np.float64)
    A = np.asarray(P, dtype=np.float64)
    B = np.roll(A, -1, axis=0)
    inside = np.zeros(len(Q), dtype=bool)
    for s in range(0, len(Q), 2048):
        q = Q[s : s + 2048, None, :]
        ya, yb = A[None, :, 1], B[None, :, 1]
        cond = (ya > q[..., 1]) != (yb > q[..., 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = A[None, :, 0] + (q[..., 1] - ya) * (B[None, :, 0] - A[None, :, 0]) / (yb - ya)
        cross = cond & (q[..., 0] < xint)
        inside[s : s + 2048] = (cross.sum(axis=1) % 2) == 1
    return inside


def _hex_grid(lo, hi, h):
    dy = h * np.sqrt(3.0) / 2.0
    ys = np.arange(lo[1] - dy, hi[1] + dy, dy)
    xs = np.arange(lo[0] - h, hi[0] + h, h)
    X, Y = np.meshgrid(xs, ys)
    X = X + (np.arange(len(ys))[:, None] % 2) * (h / 2.0)
    return np.stack([X.ravel(), Y.ravel()], axis=1)


def _edges_of(T):
    e = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
    return e


def triangulate_polygon(B, h: float, *, smooth_iterations: int = 20, what: str = "panel"):
    """Triangulate the inside of a closed polygon with fixed boundary vertices.

    Parameters
    ----------
    B : (nb, 2) float64
        boundary vertices, counter-clockwise, not repeated; every boundary
        segment (B[k], B[k+1]) becomes a mesh edge.
    h : float
        target edge length (same unit as B).
    smooth_iterations : int
        Laplacian relaxation steps of the interior vertices.

    Returns
    -------
    X : (n, 2) float64
        vertices; the first ``nb`` are ``B`` in order.
    T : (m, 3) int64
        counter-clockwise triangles.

    Raises
    ------
    BadParameterError
        when the boundary cannot be recovered (an edge length too coarse for
        the outline's narrowest part).
    """
    B = np.asarray(B, dtype=np.float64)
    nb = len(B)
    if h <= 0:
        raise BadParameterError(f"{what}: edge length must be > 0, got {h}")
    G = _interior_points(B, h)
    X, T, missing = _delaunay_keeping_boundary(B, G, h)
    if missing:
        raise BadParameterError(
            f"{what}: {len(missing)} boundary edges cannot be recovered at edge length {h:.3g}; "
            "use a smaller edge length"
        )
    # orient counter-clockwise
    a = _signed_areas(X, T)
    T[a < 0] = T[a < 0][:, [0, 2, 1]]
    # drop unused interior points (points removed from every kept triangle)
    used = np.zeros(len(X), bool)
    used[T.ravel()] = True
    used[:nb] = True
    new = np.cumsum(used) - 1
    X, T = X[used], new[T]
    X = _smooth(X, T, nb, smooth_iterations)
    return X, T


def _interior_points(B, h):
    """The hexagonal grid of spacing ``h`` inside the polygon ``B``, less
    the points closer than ``0.55 h`` to its boundary."""
    nb = len(B)
    # boundary distance from a dense copy of the outline
    dense = np.vstack([resample_polyline(np.vstack([B[k], B[(k + 1) % nb]]), 4)[:-1] for k in range(nb)])
    tree = cKDTree(dense)
    G = _hex_grid(B.min(axis=0), B.max(axis=0), h)
    G = G[points_in_polygon(G, B)]
    d, _ = tree.query(G)
    return G[d > 0.55 * h]


def _delaunay_keeping_boundary(B, G, h):
    """Delaunay triangulation of the boundary ``B`` and interior points
    ``G``, triangles outside ``B`` dropped: ``(X, T, missing)``, ``missing``
    the boundary segments (index pairs) that are not mesh edges.

    Where a boundary segment is missing, the interior points within its
    length (at least ``h``) of its midpoint are removed and the
    triangulation redone, up to 8 times.
    """
    nb = len(B)
    bidx = np.arange(nb)
    bnd = np.stack([bidx, (bidx + 1) % nb], axis=1)
    bkey = set(map(tuple, np.sort(bnd, axis=1).tolist()))
    for _attempt in range(8):
        X = np.vstack([B, G])
        tri = Delaunay(X, qhull_options="Qbb Qc Qz Q12")
        T = tri.simplices.astype(np.int64)
        C = X[T].mean(axis=1)
        keep = points_in_polygon(C, B)
        # sliver triangles spanning boundary vertices only (ears of a
        # concave outline) are caught by the centroid test; an all-boundary
        # triangle whose centroid is inside is fine
        # Qhull keeps flat triangles on collinear hull points: drop them
        keep &= np.abs(_signed_areas(X, T)) > 1e-3 * h * h
        T = T[keep]
        E = np.sort(_edges_of(T), axis=1)
        have = set(map(tuple, np.unique(E, axis=0).tolist()))
        missing = [e for e in bkey if e not in have]
        if not missing:
            break
        mids = np.array([(B[a] + B[b]) / 2 for a, b in missing])
        lens = np.array([np.linalg.norm(B[a] - B[b]) for a, b in missing])
        gt = cKDTree(G)
        drop = set()
        for m, L in zip(mids, lens):
            drop.update(gt.query_ball_point(m, max(L, h)))
        if not drop:
            break
        G = np.delete(G, sorted(drop), axis=0)
    return X, T, missing


def _signed_areas(X, T):
    a, b, c = X[T[:, 0]], X[T[:, 1]], X[T[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _smooth(X, T, nb, iterations):
    """Laplacian relaxation of the vertices after the first ``nb`` (fixed)."""

    n = len(X)
    if n == nb or iterations <= 0:
        return X
    E = _edges_of(T)
    A = sp.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n)).tocsr()
    A = ((A + A.T) > 0).astype(np.float64)
    deg = np.asarray(A.sum(axis=1)).ravel()
    free = np.arange(n) >= nb
    X = X.copy()
    for _ in range(iterations):
        avg = (A @ X) / deg[:, None]
        Y = X.copy()
        Y[free] = X[free] + 0.5 * (avg[free] - X[free])
        if (_signed_areas(Y, T) <= 0).any():
            break
        X = Y
    return X


def triangle_quality(X, T, h: float | None = None) -> dict:
    """Angle and edge-length statistics of a triangulation (2D or 3D).

    Returns
    -------
    dict
        ``min_angle_deg``, ``p01_angle_deg`` (1st percentile of the smallest
        angle of each triangle), ``max_angle_deg``, ``edge_mean``,
        ``edge_min``, ``edge_max``, ``edge_cv`` (std / mean), and with ``h``
        ``edge_mean_over_h``.
    """
    X = np.asarray(X, dtype=np.float64)
    if X.shape[1] == 2:
        X = np.column_stack([X, np.zeros(len(X))])
    P = X[T]
    e = [P[:, 1] - P[:, 0], P[:, 2] - P[:, 1], P[:, 0] - P[:, 2]]

    def ang(u, v):
        c = -(u * v).sum(axis=1) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
        return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))

    A = np.stack([ang(e[2], e[0]), ang(e[0], e[1]), ang(e[1], e[2])], axis=1)
    amin = A.min(axis=1)
    Eu = np.unique(np.sort(_edges_of(np.asarray(T)), axis=1), axis=0)
    el = np.linalg.norm(X[Eu[:, 0]] - X[Eu[:, 1]], axis=1)
    out = {
        "triangles": int(len(T)),
        "min_angle_deg": float(amin.min()),
        "p01_angle_deg": float(np.percentile(amin, 1)),
        "mean_min_angle_deg": float(amin.mean()),
        "max_angle_deg": float(A.max()),
        "edge_mean": float(el.mean()),
        "edge_min": float(el.min()),
        "edge_max": float(el.max()),
        "edge_cv": float(el.std() / el.mean()),
    }
    if h:
        out["edge_mean_over_h"] = out["edge_mean"] / h
    return out
