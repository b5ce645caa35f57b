"""Fit metrics: how a garment sits on a body, and how far it is from a
reference garment.

* Signed distance of every garment vertex to a closed body surface
  (positive outside, negative inside), by open3d's
  ``RaycastingScene``: the closest point on the surface gives the distance,
  a ray-parity occupancy test the sign (odd ``nsamples`` rays, so a ray
  through an edge cannot flip it).  Queries are float32, as open3d needs.
* Counts of vertices inside the body deeper than 0, 1, 2 and 5 mm.
* Distance to a reference garment: per vertex (same indices; the two
  versions of one garment) and point-to-surface (every vertex to the
  nearest point of the reference surface): mean, 95th percentile, max.

Units are those of the meshes (metres for ours).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from gst_filters.errors import BadMeshError
from gst_filters.geometry.mesh import validate_mesh

__all__ = [
    "INSIDE_DEPTHS",
    "SurfaceQuery",
    "signed_distance",
    "inside_counts",
    "vertex_distance",
    "surface_distance",
    "distance_summary",
    "fit_report",
]

#: depths (metres) at which :func:`inside_counts` counts vertices inside
INSIDE_DEPTHS = (0.0, 0.001, 0.002, 0.005)


def _o3d():
    try:
        import open3d as o3d
    except ImportError as exc:  # pragma: no cover - a core dependency
        raise ImportError(
            "fit metrics and penetration resolution need open3d: pip install open3d-cpu "
            "(and apt-get install libusb-1.0-0)"
        ) from exc
    return o3d


_MARK_BOXES = None


def _mark_boxes():
    """The JIT kernel that sets ``occ[a_t : b_t]`` (a box per row) to True,
    compiled (and cached on disk) on first use."""
    global _MARK_BOXES
    if _MARK_BOXES is None:
        from numba import njit

        @njit(cache=True)
        def mark(a, b, occ):  # pragma: no cover - compiled
            for t in range(a.shape[0]):
                for x in range(a[t, 0], b[t, 0]):
                    for y in range(a[t, 1], b[t, 1]):
                        for z in range(a[t, 2], b[t, 2]):
                            occ[x, y, z] = True

        _MARK_BOXES = mark
    return _MARK_BOXES


class SurfaceQuery:
    """Closest-point and signed-distance queries against one triangle mesh.

    Parameters
    ----------
    V : (n, 3) float, F : (m, 3) int
        the surface (closed, for a meaningful sign).
    nsamples : int, odd
        rays of the inside test.
    """

    def __init__(self, V, F, *, nsamples: int = 3, what: str = "body"):
        V, F = validate_mesh(V, F, what)
        o3d = _o3d()
        self.V, self.F = V, F
        self.nsamples = int(nsamples)
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(V, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(F, dtype=np.uint32)),
        )
        # outward orientation of the primitive normals: the sign of the
        # enclosed volume (divergence theorem)
        vol = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum()
        self.orientation = 1.0 if vol >= 0 else -1.0
        self._grids: dict = {}

    def _tensor(self, P):
        o3d = _o3d()
        return o3d.core.Tensor(np.ascontiguousarray(P, dtype=np.float32).reshape(-1, 3))

    def closest(self, P):
        """Closest surface points, outward unit normals of the triangles they
        lie on, and triangle ids: ``(points (k, 3), normals (k, 3), ids (k,))``."""
        ans = self._scene.compute_closest_points(self._tensor(P))
        pts = ans["points"].numpy().astype(np.float64)
        nrm = ans["primitive_normals"].numpy().astype(np.float64) * self.orientation
        return pts, nrm, ans["primitive_ids"].numpy().astype(np.int64)

    def inside(self, P) -> np.ndarray:
        """(k,) bool: inside the closed surface (ray parity)."""
        occ = self._scene.compute_occupancy(self._tensor(P), nsamples=self.nsamples)
        return occ.numpy() > 0.5

    def signed_distance(self, P, *, with_closest: bool = False):
        """Signed distance (positive outside), float64 (k,); with
        ``with_closest`` also the closest points and outward normals.

        The sign: where the offset from the closest point is within 8
        degrees of that triangle's outward normal (or of its opposite) and
        longer than 1 um, the side of the normal it lies on; elsewhere the
        ray-parity test :meth:`inside` (about 30 % of points near a body).
        Where the closest point lies inside a triangle the offset is along
        its normal, so the rule is exact there.  Where it lies on an edge or
        a vertex, the offset is in the cone of the normals of the triangles
        around it (inward normals for a point inside); it can be within 8
        degrees of the wrong side of one of them only if two of them are
        more than 172 degrees apart, a fold no closed body surface has.  (A
        60-degree rule got the sign wrong at the sample body's gluteal
        cleft, whose triangles' normals are up to 144 degrees apart.)"""
        P = np.asarray(P, dtype=np.float64).reshape(-1, 3)
        pts, nrm, _ = self.closest(P)
        off = P - pts
        d = np.linalg.norm(off, axis=1)
        along = np.einsum("ij,ij->i", off, nrm)
        sure = (np.abs(along) >= 0.99 * d) & (d > 1e-6)
        inside = along < 0
        rest = np.flatnonzero(~sure)
        if rest.size:
            inside[rest] = self.inside(P[rest])
        sd = np.where(inside, -d, d)
        return (sd, pts, nrm) if with_closest else sd

    def _grid(self, delta: float):
        """Candidate grid of :meth:`candidates` (cached per ``delta``):
        ``(origin, h, cand)``."""
        key = float(delta)
        g = self._grids.get(key)
        if g is None:
            V, F = self.V, self.F
            lo0, hi0 = V.min(axis=0), V.max(axis=0)
            # cell size: 3 delta (fewer cells, a looser bound), at most
            # ~(200 per axis)^3 cells
            h = max(3.0 * key, float(np.max(hi0 - lo0)) / 200.0, 1e-9)
            lo = lo0 - 2 * h - key
            dims = np.floor((hi0 + key - lo) / h).astype(np.int64) + 3
            # every triangle's bounding box grown by delta, in whole cells:
            # a cell is near when some grown box covers it (a numba kernel:
            # the boxes are 1-3 cells a side)
            p0, p1, p2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
            a = np.floor((np.minimum(np.minimum(p0, p1), p2) - (key + lo)) / h).astype(np.int64)
            b = np.floor((np.maximum(np.maximum(p0, p1), p2) + (key - lo)) / h).astype(np.int64) + 1
            near = np.zeros(tuple(dims), dtype=bool)
            _mark_boxes()(a, b, near)
            # the far cells 6-connected to the margin are outside; any other
            # (enclosed) cell may be inside and stays a candidate
            lab, _ = ndimage.label(~near)
            g = self._grids[key] = (lo, h, lab != lab[0, 0, 0])
        return g

    def candidates(self, P, delta: float) -> np.ndarray:
        """(k,) bool: the points that may be within ``delta`` of the surface
        or inside it; every other point is outside, farther than ``delta``.

        A conservative bound from a uniform grid of cell ``h = 3 delta``:
        the cells that meet some triangle's bounding box grown by ``delta``,
        and every cell not 6-connected to the grid's margin through the other
        cells (for a closed surface that holds its inside).  No exact query
        is made; the grid is built once per ``delta`` (about 15 ms for a
        35k-triangle body on the 2-core benchmark machine)."""
        lo, h, cand = self._grid(delta)
        P = np.asarray(P, dtype=np.float64).reshape(-1, 3)
        c = np.floor((P - lo) / h)
        ok = np.all((c >= 0) & (c < np.asarray(cand.shape)), axis=1)
        out = np.zeros(P.shape[0], dtype=bool)
        ci = c[ok].astype(np.int64)
        out[ok] = cand[ci[:, 0], ci[:, 1], ci[:, 2]]
        return out

    def distance(self, P) -> np.ndarray:
        """Unsigned distance to the surface, float64 (k,)."""
        ans = self._scene.compute_distance(self._tensor(P))
        return ans.numpy().astype(np.float64)


def signed_distance(V_body, F_body, P) -> np.ndarray:
    """Per-point signed distance to a closed body, (k,) float64, positive
    outside (see :class:`SurfaceQuery`)."""
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or not np.isfinite(P).all():
        raise BadMeshError(f"signed distance: query points must be finite (k, 3), got {P.shape}")
    return SurfaceQuery(V_body, F_body).signed_distance(P)


def inside_counts(sd, depths=INSIDE_DEPTHS) -> dict:
    """Number of points deeper inside than each depth:
    ``{"inside_0mm": ..., "inside_1mm": ..., ...}`` (``sd < -depth``)."""
    sd = np.asarray(sd, dtype=np.float64)
    return {f"inside_{round(d * 1000):d}mm": int(np.sum(sd < -d)) for d in depths}


def vertex_distance(V, V_ref) -> np.ndarray:
    """|v_i - v_ref,i| for two versions of one garment, (n,) float64.

    Raises
    ------
    BadMeshError
        different vertex counts.
    """
    V = np.asarray(V, dtype=np.float64)
    V_ref = np.asarray(V_ref, dtype=np.float64)
    if V.shape != V_ref.shape:
        raise BadMeshError(
            f"per-vertex distance needs two versions of one garment: {V.shape[0]} vs {V_ref.shape[0]} vertices"
        )
    return np.linalg.norm(V - V_ref, axis=1)


def surface_distance(V, V_ref, F_ref) -> np.ndarray:
    """Distance of every vertex of ``V`` to the surface (V_ref, F_ref), (n,)."""
    return SurfaceQuery(V_ref, F_ref, what="reference garment").distance(V)


def distance_summary(d, prefix: str = "") -> dict:
    """``{prefix}mean``, ``{prefix}p95``, ``{prefix}max`` of a distance array."""
    d = np.asarray(d, dtype=np.float64)
    return {
        f"{prefix}mean": float(d.mean()),
        f"{prefix}p95": float(np.percentile(d, 95)),
        f"{prefix}max": float(d.max()),
    }


def fit_report(V, F, V_body, F_body, *, V_ref=None, F_ref=None) -> dict:
    """Fit metrics of garment (V, F) on a body, and against a reference
    garment if given.

    Returns
    -------
    dict with ``signed_distance`` ((n,) array), the inside counts,
    ``min_signed_distance``, and where a reference is given
    ``vertex_distance`` ((n,) array, same topology only) with its summary
    ``vertex_mean/p95/max`` and ``surface_mean/p95/max``.
    """
    validate_mesh(V, F, "garment")
    sd = SurfaceQuery(V_body, F_body).signed_distance(V)
    out = {"signed_distance": sd, "min_signed_distance": float(sd.min()), **inside_counts(sd)}
    if V_ref is not None:
        V_ref, F_ref = validate_mesh(V_ref, F_ref, "reference garment")
        if np.asarray(V).shape == V_ref.shape:
            vd = vertex_distance(V, V_ref)
            out["vertex_distance"] = vd
            out.update(distance_summary(vd, "vertex_"))
        out.update(distance_summary(surface_distance(V, V_ref, F_ref), "surface_"))
    return out
