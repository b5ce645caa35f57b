"""The body's signed distance, sampled once on a regular grid.

:class:`BodySDF` samples the distance to a closed body mesh on a grid
(open3d's exact distance in a band around the skin, a coarse grid's
interpolation elsewhere) and reads it back by trilinear interpolation with
its analytic gradient; positive outside.  The grid's signs come from one
ray's parity, which a ray through an edge or vertex of the body gets wrong:
:func:`_resample_sign_flips` finds the samples whose sign the spacing rules
out and queries them again with a majority of rays.  ``lipschitz`` bounds
the interpolant's gradient outside the body, so that a point's distance can
be known without a lookup (:class:`~.body_push.BodyDistances`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from gst_filters.errors import BadMeshError
from gst_filters.geometry.signed_distance import scene_signed_distance

__all__ = ["BodySDF", "sdf_point"]


class BodySDF:
    """Signed distance to a closed body mesh on a regular grid.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
        closed triangle mesh (the body), metres.
    spacing : float
        grid spacing in metres (default 5 mm; trilinear error on a 5 cm
        radius is about 0.06 mm).
    margin : float
        how far the grid extends beyond the body's bounding box.
    box : (2, 3) float, optional
        the grid only within this box (lower and upper corner, clipped to
        the body's box plus the margin): a garment in motion needs the
        distance only near itself (:mod:`gst_filters.poses.garment`).
    band : (inside, outside) float, optional
        the exact distances only this far inside and outside the skin (m;
        default eight grid spacings either way); a narrower band is
        cheaper to build where the cloth never goes deep.

    Notes
    -----
    Outside the grid the distance is taken as +``margin`` with no gradient
    (cloth that far from the body does not touch it).
    """

    def __init__(self, V, F, spacing: float = 0.005, margin: float = 0.06, box=None, band=None):
        import open3d as o3d

        V = np.asarray(V, dtype=np.float64)
        F = np.asarray(F, dtype=np.int64)
        if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
            raise BadMeshError(f"body mesh: expected (n,3) vertices and (m,3) faces, got {V.shape} and {F.shape}")
        self.V, self.F = V, F
        self.spacing = float(spacing)
        self.margin = float(margin)
        lo = V.min(axis=0) - margin
        hi = V.max(axis=0) + margin
        if box is not None:
            lo = np.maximum(lo, np.asarray(box[0], dtype=np.float64))
            hi = np.maximum(np.minimum(hi, np.asarray(box[1], dtype=np.float64)), lo + 2 * spacing)
        shape = np.ceil((hi - lo) / spacing).astype(np.int64) + 1
        self.origin = lo
        self.shape = shape
        scene = o3d.t.geometry.RaycastingScene()
        verts, tris = V.astype(np.float32), F.astype(np.uint32)
        scene.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(tris))  # type: ignore[call-overload]
        self._scene = scene
        self.band = (8.0 * self.spacing, 8.0 * self.spacing) if band is None else (float(band[0]), float(band[1]))
        self.grid = self._banded_grid(scene, lo, shape)
        self.lipschitz = _outside_lipschitz(self.grid, self.spacing)

    def _banded_grid(self, scene, lo, shape):
        """Exact signed distance at the fine nodes within a band around the
        skin, coarse-grid interpolation (error well under the band) elsewhere."""
        import open3d as o3d

        h = self.spacing
        hc = 4 * h
        cshape = np.ceil((shape - 1) * h / hc).astype(np.int64) + 2
        xs = [lo[k] + hc * np.arange(cshape[k]) for k in range(3)]
        G = np.stack(np.meshgrid(*xs, indexing="ij"), axis=-1).reshape(-1, 3)
        dc = scene.compute_signed_distance(o3d.core.Tensor(G.astype(np.float32))).numpy().astype(np.float64)
        _resample_sign_flips(scene, G, dc, tuple(cshape), hc)
        coarse = np.ascontiguousarray(dc.reshape(tuple(cshape)))
        xs = [lo[k] + h * np.arange(shape[k]) for k in range(3)]
        P = np.ascontiguousarray(np.stack(np.meshgrid(*xs, indexing="ij"), axis=-1).reshape(-1, 3))
        d, _ = _sdf_query(P, coarse, lo, hc, 1.0)
        band = (d > -self.band[0]) & (d < self.band[1])
        d[band] = scene.compute_signed_distance(o3d.core.Tensor(P[band].astype(np.float32))).numpy()
        _resample_sign_flips(scene, P, d, tuple(shape), h, only=band)
        return np.ascontiguousarray(d.reshape(tuple(shape)))

    def query(self, X):
        """Interpolated signed distance and its gradient.

        Returns
        -------
        d : (k,) float64
        g : (k, 3) float64  (not normalised)
        """
        X = np.ascontiguousarray(X, dtype=np.float64)
        return _sdf_query(X, self.grid, self.origin, self.spacing, self.margin)

    def exact_signed_distance(self, X):
        """Signed distance to the triangles themselves (open3d, float32
        queries; the sign by a majority of rays, :func:`scene_signed_distance`)."""
        return scene_signed_distance(self._scene, X)


def _resample_sign_flips(scene, P, d, shape, h, only=None):
    """Mend the signs that one ray's parity got wrong (a ray through an edge
    or vertex of the body), in place.

    Two neighbouring samples of a signed distance with opposite signs have
    the skin between them, so ``|d_a| + |d_b| <= h``; both samples of a pair
    that breaks this are queried again by :func:`scene_signed_distance` (banana
    body: no such pair; apple: one sample 2 cm inside the body read +21 mm).
    ``only``: the samples that are exact distances (the rest interpolate)."""
    exact = np.ones(len(d), dtype=np.bool_) if only is None else np.ascontiguousarray(only, dtype=np.bool_)
    bad = _sign_flips(np.ascontiguousarray(d, dtype=np.float64).reshape(shape), exact.reshape(shape), float(h))
    idx = np.flatnonzero(bad.ravel())
    if len(idx):
        d[idx] = scene_signed_distance(scene, P[idx])
    return len(idx)


@njit(cache=True)
def _sign_flips(D, exact, h):
    # samples in a neighbouring pair of opposite signs farther apart in
    # distance than the spacing allows (both exact)
    nx, ny, nz = D.shape
    bad = np.zeros(D.shape, dtype=np.bool_)
    lim = 1.001 * h + 1e-6
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if not exact[i, j, k]:
                    continue
                a = D[i, j, k]
                for ax in range(3):
                    i2, j2, k2 = i + (ax == 0), j + (ax == 1), k + (ax == 2)
                    if i2 >= nx or j2 >= ny or k2 >= nz or not exact[i2, j2, k2]:
                        continue
                    b = D[i2, j2, k2]
                    if (a < 0.0) != (b < 0.0) and abs(a) + abs(b) > lim:
                        bad[i, j, k] = True
                        bad[i2, j2, k2] = True
    return bad


def _outside_lipschitz(grid, h):
    """A bound on the gradient of the interpolated distance outside the body.

    In a cell, each partial derivative of the trilinear interpolant is a
    mean of the cell's four grid differences along that axis (over h); the
    bound is taken over the cells with a corner outside the body, the only
    ones a path from a point outside the body to the clearance crosses (the
    coarse interpolation deep inside is steeper).  Used to skip lookups
    exactly (:class:`BodyDistances`)."""
    g = np.ascontiguousarray(grid, dtype=np.float64)
    if min(g.shape) < 2:
        return float("inf")
    steep = _cell_steepness(g)
    return float(np.sqrt((steep * steep).sum())) / h


@njit(cache=True)
def _cell_steepness(g):
    # the largest grid difference along each axis over the cells with a
    # corner > 0
    nx, ny, nz = g.shape
    out = np.zeros(3)
    for i in range(nx - 1):
        for j in range(ny - 1):
            for k in range(nz - 1):
                c = np.empty(8)
                q = 0
                top = -np.inf
                for di in range(2):
                    for dj in range(2):
                        for dk in range(2):
                            c[q] = g[i + di, j + dj, k + dk]
                            top = max(top, c[q])
                            q += 1
                if top <= 0.0:
                    continue
                # corner q = 4 di + 2 dj + dk
                for u in range(4):
                    out[0] = max(out[0], abs(c[u + 4] - c[u]))
                for u in (0, 1, 4, 5):
                    out[1] = max(out[1], abs(c[u + 2] - c[u]))
                for u in (0, 2, 4, 6):
                    out[2] = max(out[2], abs(c[u + 1] - c[u]))
    return out


@njit(cache=True)
def sdf_point(p0, p1, p2, grid, origin, h, far):
    nx, ny, nz = grid.shape
    fx = (p0 - origin[0]) / h
    fy = (p1 - origin[1]) / h
    fz = (p2 - origin[2]) / h
    ix = int(np.floor(fx))
    iy = int(np.floor(fy))
    iz = int(np.floor(fz))
    if ix < 0 or iy < 0 or iz < 0 or ix >= nx - 1 or iy >= ny - 1 or iz >= nz - 1:
        return far, 0.0, 0.0, 0.0
    tx = fx - ix
    ty = fy - iy
    tz = fz - iz
    c000 = grid[ix, iy, iz]
    c100 = grid[ix + 1, iy, iz]
    c010 = grid[ix, iy + 1, iz]
    c110 = grid[ix + 1, iy + 1, iz]
    c001 = grid[ix, iy, iz + 1]
    c101 = grid[ix + 1, iy, iz + 1]
    c011 = grid[ix, iy + 1, iz + 1]
    c111 = grid[ix + 1, iy + 1, iz + 1]
    c00 = c000 * (1 - tx) + c100 * tx
    c10 = c010 * (1 - tx) + c110 * tx
    c01 = c001 * (1 - tx) + c101 * tx
    c11 = c011 * (1 - tx) + c111 * tx
    c0 = c00 * (1 - ty) + c10 * ty
    c1 = c01 * (1 - ty) + c11 * ty
    d = c0 * (1 - tz) + c1 * tz
    # analytic gradient of the trilinear interpolant
    gx = (
        ((c100 - c000) * (1 - ty) + (c110 - c010) * ty) * (1 - tz)
        + ((c101 - c001) * (1 - ty) + (c111 - c011) * ty) * tz
    ) / h
    gy = ((c10 - c00) * (1 - tz) + (c11 - c01) * tz) / h
    gz = (c1 - c0) / h
    return d, gx, gy, gz


@njit(cache=True)
def _sdf_query(X, grid, origin, h, far):
    n = X.shape[0]
    d = np.empty(n)
    g = np.empty((n, 3))
    for i in range(n):
        di, gx, gy, gz = sdf_point(X[i, 0], X[i, 1], X[i, 2], grid, origin, h, far)
        d[i] = di
        g[i, 0] = gx
        g[i, 1] = gy
        g[i, 2] = gz
    return d, g
