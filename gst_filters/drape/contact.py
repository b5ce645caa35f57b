"""Contact for the cloth drape: body signed distance and cloth-cloth proximity.

Two pieces, both plain arrays in and out (numba-compiled; the loops that
run in parallel write disjoint rows and every sum is made serially in a
fixed order, so the results do not depend on the threads):

* :class:`BodySDF` - the body's signed distance sampled once on a regular
  grid (open3d ``RaycastingScene``, exact distance to the triangles, sign by
  ray parity: the body must be closed) and read back by trilinear
  interpolation with its analytic gradient.  Positive outside.
* :func:`project_body` - pushes cloth vertices out to ``clearance`` from the
  skin along the distance gradient, with Coulomb friction on the motion of
  the substep.
* :func:`self_contact` - vertex-triangle proximity within a cloth
  ``thickness``: triangles are hashed into a uniform grid (a dense grid over
  the cloth's box, filled by counting sort), every vertex tests the
  triangles of its cell, topological neighbours are skipped, and each
  violating pair is pushed apart to ``thickness`` on the side the vertex was
  on at the start of the substep.  Corrections are averaged per vertex
  (Jacobi), accumulated in a fixed order.  :class:`ContactCandidates` keeps
  the candidate pairs between passes (a Verlet list, patched for a few fast
  vertices) with the same result.  Pairs of edges whose closest points are
  interior to both (a fold at the mesh scale, which the vertex-triangle
  test misses) are kept apart the same way, in a second pass.
* :class:`BodyDistances` keeps each vertex's body distance between pushes:
  one that cannot have come within the clearance (by the distance's
  gradient bound) is not looked up again, with the same result.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from gst_filters.errors import BadMeshError

__all__ = ["BodySDF", "BodyDistances", "ContactCandidates", "project_body", "project_edges", "self_contact", "ring_csr",
           "scene_signed_distance"]

#: rays whose majority gives the sign of an exact signed distance: one ray's
#: parity is wrong where it passes through an edge or vertex of the body
#: (pear body: a skirt hem vertex 109 mm outside read -109 mm, failing a drape
#: that had passed); 5 rays cost 25 % more than one on 80k points
SIGN_RAYS = 5


def scene_signed_distance(scene, X) -> np.ndarray:
    """Signed distance (positive outside, float64) of points ``X`` to the
    closed mesh of an open3d ``RaycastingScene``: exact distance, sign by the
    majority of :data:`SIGN_RAYS` rays' parity."""
    import open3d as o3d

    q = o3d.core.Tensor(np.ascontiguousarray(np.asarray(X, dtype=np.float32).reshape(-1, 3)))
    return scene.compute_signed_distance(q, nsamples=SIGN_RAYS).numpy().astype(np.float64)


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

    Notes
    -----
    Outside the grid the distance is taken as +``margin`` with no gradient
    (cloth that far from the body does not touch it).
    """

    def __init__(self, V, F, spacing: float = 0.005, margin: float = 0.06):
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
        shape = np.ceil((hi - lo) / spacing).astype(np.int64) + 1
        self.origin = lo
        self.shape = shape
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32))
        )
        self._scene = scene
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
        band = np.abs(d) < 2.0 * hc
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
def _sdf_one(p0, p1, p2, grid, origin, h, far):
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
        di, gx, gy, gz = _sdf_one(X[i, 0], X[i, 1], X[i, 2], grid, origin, h, far)
        d[i] = di
        g[i, 0] = gx
        g[i, 1] = gy
        g[i, 2] = gz
    return d, g


@njit(cache=True, inline="always")
def _ridge_step(px, py, pz, d, gx, gy, gz, grid, origin, h, far, clearance):
    """Push of a point closer than ``clearance`` to the skin, given its
    distance ``d`` and gradient: returns (step, nx, ny, nz), step 0 for no
    push.

    Where the skin folds (the armpit) the distance has a ridge closer to the
    skin than the clearance: a full push would jump over it and the next one
    jump back, forever.  The push is accepted only where it increases the
    distance, halved up to 4 times; a point on the ridge stays there (at its
    largest distance, outside the body)."""
    if d >= clearance:
        return 0.0, 0.0, 0.0, 0.0
    gl = np.sqrt(gx * gx + gy * gy + gz * gz)
    if gl < 1e-12:
        return 0.0, 0.0, 0.0, 0.0
    nx = gx / gl
    ny = gy / gl
    nz = gz / gl
    step = clearance - d
    for _k in range(5):
        d2, _a, _b, _c = _sdf_one(px + step * nx, py + step * ny, pz + step * nz, grid, origin, h, far)
        if d2 > d:
            return step, nx, ny, nz
        step *= 0.5
    return 0.0, 0.0, 0.0, 0.0


@njit(cache=True, parallel=True)
def _project_body(X, Xprev, grid, origin, h, far, clearance, friction, apply_friction, Xlast, dlast, lip):
    # every vertex on its own (in parallel: no vertex reads another).  A
    # vertex whose distance was known at Xlast (dlast; NaN: not known) is
    # skipped when that distance, less lip times how far it has moved since,
    # still exceeds the clearance: then it needs no push, exactly
    n = X.shape[0]
    ncontact = 0
    skipped = 0
    for i in prange(n):
        px = X[i, 0]
        py = X[i, 1]
        pz = X[i, 2]
        if dlast[i] > clearance and clearance >= 0.0:
            mx = px - Xlast[i, 0]
            my = py - Xlast[i, 1]
            mz = pz - Xlast[i, 2]
            if dlast[i] - lip * np.sqrt(mx * mx + my * my + mz * mz) - 1e-12 >= clearance:
                skipped += 1
                continue
        d, gx, gy, gz = _sdf_one(px, py, pz, grid, origin, h, far)
        if d < far:  # inside the grid: the bound holds from here
            Xlast[i, 0] = px
            Xlast[i, 1] = py
            Xlast[i, 2] = pz
            dlast[i] = d
        else:
            dlast[i] = np.nan
        pen, nx, ny, nz = _ridge_step(px, py, pz, d, gx, gy, gz, grid, origin, h, far, clearance)
        if pen == 0.0:
            continue
        X[i, 0] += pen * nx
        X[i, 1] += pen * ny
        X[i, 2] += pen * nz
        ncontact += 1
        if apply_friction:
            # tangential motion of the substep, reduced by Coulomb friction
            dx = X[i, 0] - Xprev[i, 0]
            dy = X[i, 1] - Xprev[i, 1]
            dz = X[i, 2] - Xprev[i, 2]
            dn = dx * nx + dy * ny + dz * nz
            tx = dx - dn * nx
            ty = dy - dn * ny
            tz = dz - dn * nz
            tl = np.sqrt(tx * tx + ty * ty + tz * tz)
            if tl > 0.0:
                s = friction * pen / tl
                if s > 1.0:
                    s = 1.0
                X[i, 0] -= s * tx
                X[i, 1] -= s * ty
                X[i, 2] -= s * tz
    return ncontact, skipped


@njit(cache=True, parallel=True)
def _edge_pushes(X, E, grid, origin, h, far, clearance, push, Mlast, dlast, lip):
    # each edge's push (in parallel: each writes only its own row); the
    # midpoint's distance kept as in _project_body
    for e in prange(E.shape[0]):
        a = E[e, 0]
        b = E[e, 1]
        mx = 0.5 * (X[a, 0] + X[b, 0])
        my = 0.5 * (X[a, 1] + X[b, 1])
        mz = 0.5 * (X[a, 2] + X[b, 2])
        if dlast[e] > clearance and clearance >= 0.0:
            ux = mx - Mlast[e, 0]
            uy = my - Mlast[e, 1]
            uz = mz - Mlast[e, 2]
            if dlast[e] - lip * np.sqrt(ux * ux + uy * uy + uz * uz) - 1e-12 >= clearance:
                push[e, 0] = 0.0
                push[e, 1] = 0.0
                push[e, 2] = 0.0
                push[e, 3] = 0.0
                continue
        d, gx, gy, gz = _sdf_one(mx, my, mz, grid, origin, h, far)
        if d < far:
            Mlast[e, 0] = mx
            Mlast[e, 1] = my
            Mlast[e, 2] = mz
            dlast[e] = d
        else:
            dlast[e] = np.nan
        step, nx, ny, nz = _ridge_step(mx, my, mz, d, gx, gy, gz, grid, origin, h, far, clearance)
        push[e, 0] = step
        push[e, 1] = nx
        push[e, 2] = ny
        push[e, 3] = nz


@njit(cache=True)
def _project_edges(X, E, pairs, grid, origin, h, far, clearance, passes, Mlast, dlast, lip):
    n = X.shape[0]
    acc = np.zeros((n, 3))
    cnt = np.zeros(n)
    push = np.empty((E.shape[0], 4))
    total = 0
    for _p in range(passes):
        acc[:] = 0.0
        cnt[:] = 0.0
        hit = 0
        _edge_pushes(X, E, grid, origin, h, far, clearance, push, Mlast, dlast, lip)
        # accumulated serially in edge order (bytes independent of threads)
        for e in range(E.shape[0]):
            step = push[e, 0]
            if step == 0.0:
                continue
            nx = push[e, 1]
            ny = push[e, 2]
            nz = push[e, 3]
            a = E[e, 0]
            b = E[e, 1]
            hit += 1
            # translate the edge: both ends move with its midpoint
            for v in (a, b):
                acc[v, 0] += step * nx
                acc[v, 1] += step * ny
                acc[v, 2] += step * nz
                cnt[v] += 1.0
        # the two vertices of a seam pair move alike (so the push never
        # holds a closing seam open)
        for k in range(pairs.shape[0]):
            a = pairs[k, 0]
            b = pairs[k, 1]
            if cnt[a] + cnt[b] > 0.0:
                for c in range(3):
                    sa = acc[a, c] + acc[b, c]
                    acc[a, c] = sa
                    acc[b, c] = sa
                sc = cnt[a] + cnt[b]
                cnt[a] = sc
                cnt[b] = sc
        for i in range(n):
            if cnt[i] > 0.0:
                X[i, 0] += acc[i, 0] / cnt[i]
                X[i, 1] += acc[i, 1] / cnt[i]
                X[i, 2] += acc[i, 2] / cnt[i]
        total += hit
        if hit == 0:
            break
    return total


def project_edges(X, E, sdf: BodySDF, clearance: float, passes: int = 2, pairs=None,
                  known: BodyDistances | None = None) -> int:
    """Push every cloth edge whose midpoint is closer than ``clearance`` to
    the skin back out, in place (both ends move with the midpoint; a vertex
    on several such edges takes their mean).  Vertex contact alone lets an
    edge straddle a thin part of the body (an arm, the armpit wedge) with
    both ends outside; this keeps the cloth's edges out too.  The two
    vertices of each of ``pairs`` (seam pairs, before the weld) get the same
    correction.  ``known``: the midpoints' distances kept from earlier
    calls on the same edges (:class:`BodyDistances` of ``len(E)``).  Returns
    the number of edge contacts."""
    pairs = np.zeros((0, 2), np.int64) if pairs is None else np.ascontiguousarray(pairs, dtype=np.int64)
    if known is None:
        known = BodyDistances(len(E))
    kx, kd = known.arrays_for(sdf, len(E))
    return int(
        _project_edges(X, np.ascontiguousarray(E, dtype=np.int64), pairs, sdf.grid, sdf.origin, sdf.spacing,
                       sdf.margin, float(clearance), int(passes), kx, kd, float(sdf.lipschitz))
    )


class BodyDistances:
    """The body distance last found at each cloth vertex, kept between
    :func:`project_body` calls: a vertex that was farther from the skin than
    the clearance and has not moved enough since to come within it (the
    distance changes by at most ``sdf.lipschitz`` per metre) needs no new
    lookup.  The same pushes as without it, bit for bit."""

    def __init__(self, n: int):
        self.X = np.zeros((int(n), 3))
        self.d = np.full(int(n), np.nan)
        self.skipped = 0  # lookups saved (project_body)
        self._sdf = None

    def arrays_for(self, sdf: BodySDF, n: int):
        """The kept positions and distances, forgotten when they were found
        on another body's distance (or for another number of points)."""
        if self._sdf is not sdf or len(self.d) != n:
            self.__init__(n)
            self._sdf = sdf
        return self.X, self.d


def project_body(X, Xprev, sdf: BodySDF, clearance: float, friction: float = 0.0, apply_friction: bool = False,
                 known: BodyDistances | None = None) -> int:
    """Push every vertex closer than ``clearance`` to the skin back out, in place.

    With ``apply_friction`` the tangential motion since ``Xprev`` of each
    pushed vertex shrinks by ``friction`` times the push (Coulomb: it stops
    altogether when the push is large enough).  ``known``: distances kept
    from earlier calls on the same vertices (:class:`BodyDistances`).
    Returns the contact count.
    """
    if known is None:
        known = BodyDistances(len(X))
    kx, kd = known.arrays_for(sdf, len(X))
    ncontact, skipped = _project_body(X, Xprev, sdf.grid, sdf.origin, sdf.spacing, sdf.margin,
                                      float(clearance), float(friction), bool(apply_friction), kx, kd,
                                      float(sdf.lipschitz))
    known.skipped += int(skipped)
    return int(ncontact)


def ring_csr(n: int, F) -> tuple[np.ndarray, np.ndarray]:
    """Vertex 1-ring adjacency (including the vertex itself) as CSR arrays,
    rows sorted: ``indptr (n+1,)``, ``indices``."""
    from scipy.sparse import coo_matrix

    F = np.asarray(F, dtype=np.int64)
    i = np.concatenate([F[:, 0], F[:, 1], F[:, 2], F[:, 1], F[:, 2], F[:, 0], np.arange(n)])
    j = np.concatenate([F[:, 1], F[:, 2], F[:, 0], F[:, 0], F[:, 1], F[:, 2], np.arange(n)])
    A = coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
    A.sort_indices()
    return A.indptr.astype(np.int64), A.indices.astype(np.int64)


@njit(cache=True)
def _in_sorted(arr, lo, hi, v):
    # binary search v in arr[lo:hi]
    end = hi
    while lo < hi:
        mid = (lo + hi) // 2
        if arr[mid] < v:
            lo = mid + 1
        else:
            hi = mid
    return lo < end and arr[lo] == v


@njit(cache=True, inline="always")
def _closest_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    # Ericson, Real-Time Collision Detection 5.1.5; returns barycentrics.
    # Scalars throughout: no temporary arrays in the innermost loop.
    abx = bx - ax
    aby = by - ay
    abz = bz - az
    acx = cx - ax
    acy = cy - ay
    acz = cz - az
    apx = px - ax
    apy = py - ay
    apz = pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0 and d2 <= 0:
        return 1.0, 0.0, 0.0
    bpx = px - bx
    bpy = py - by
    bpz = pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0 and d4 <= d3:
        return 0.0, 1.0, 0.0
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        v = d1 / (d1 - d3)
        return 1 - v, v, 0.0
    cpx = px - cx
    cpy = py - cy
    cpz = pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0 and d5 <= d6:
        return 0.0, 0.0, 1.0
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        w = d2 / (d2 - d6)
        return 1 - w, 0.0, w
    va = d3 * d6 - d5 * d4
    if va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return 0.0, 1 - w, w
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return 1 - v - w, v, w


@njit(cache=True, inline="always")
def _cross_edges(X, i0, i1, i2):
    # (x1 - x0) x (x2 - x0): the triangle's unnormalised normal
    e1x = X[i1, 0] - X[i0, 0]
    e1y = X[i1, 1] - X[i0, 1]
    e1z = X[i1, 2] - X[i0, 2]
    e2x = X[i2, 0] - X[i0, 0]
    e2y = X[i2, 1] - X[i0, 1]
    e2z = X[i2, 2] - X[i0, 2]
    return e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x


_MAX_CELLS = 4_000_000


@njit(cache=True, parallel=True)
def _grown_boxes(X, F, grow):
    """Every triangle's bounding box grown by ``grow``: (m, 6), min xyz then
    max xyz (in parallel; each triangle writes its own row)."""
    m = F.shape[0]
    box = np.empty((m, 6))
    for t in prange(m):
        for k in range(3):
            a = X[F[t, 0], k]
            b = X[F[t, 1], k]
            c = X[F[t, 2], k]
            box[t, k] = min(a, min(b, c)) - grow
            box[t, 3 + k] = max(a, max(b, c)) + grow
    return box


@njit(cache=True)
def _hash_boxes(X, box, cell):
    """The boxes in the cells of a dense grid (over the vertices' box) that
    they meet, by counting sort: triangles in index order within a cell.

    Returns ``lo``, the grid dimensions, the first entry of each cell
    (``start``, one past the last cell too) and the triangles."""
    m = box.shape[0]
    lo = np.empty(3)
    dims = np.empty(3, dtype=np.int64)
    for k in range(3):
        lo[k] = min(X[:, k].min(), box[:, k].min()) - cell
        dims[k] = int((max(X[:, k].max(), box[:, 3 + k].max()) + cell - lo[k]) / cell) + 1
    tmin = np.empty((m, 3), dtype=np.int64)
    tmax = np.empty((m, 3), dtype=np.int64)
    ncell = dims[0] * dims[1] * dims[2]
    start = np.zeros(ncell + 1, dtype=np.int64)
    for t in range(m):
        for k in range(3):
            tmin[t, k] = int((box[t, k] - lo[k]) / cell)
            tmax[t, k] = int((box[t, 3 + k] - lo[k]) / cell)
        for ix in range(tmin[t, 0], tmax[t, 0] + 1):
            for iy in range(tmin[t, 1], tmax[t, 1] + 1):
                for iz in range(tmin[t, 2], tmax[t, 2] + 1):
                    start[(ix * dims[1] + iy) * dims[2] + iz + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    tris = np.empty(start[ncell], dtype=np.int64)
    for t in range(m):
        for ix in range(tmin[t, 0], tmax[t, 0] + 1):
            for iy in range(tmin[t, 1], tmax[t, 1] + 1):
                for iz in range(tmin[t, 2], tmax[t, 2] + 1):
                    key = (ix * dims[1] + iy) * dims[2] + iz
                    tris[fill[key]] = t
                    fill[key] += 1
    return lo, dims, start, tris


@njit(cache=True, inline="always")
def _cell_of(X, v, lo, dims, cell):
    # the hash cell (flat index) that vertex v lies in
    ix = int((X[v, 0] - lo[0]) / cell)
    iy = int((X[v, 1] - lo[1]) / cell)
    iz = int((X[v, 2] - lo[2]) / cell)
    return (ix * dims[1] + iy) * dims[2] + iz


@njit(cache=True, inline="always")
def _in_box(X, v, box, t):
    return not (X[v, 0] < box[t, 0] or X[v, 0] > box[t, 3] or X[v, 1] < box[t, 1] or X[v, 1] > box[t, 4]
                or X[v, 2] < box[t, 2] or X[v, 2] > box[t, 5])


@njit(cache=True, inline="always")
def _neighbour(F, weld, rp, ri, ring1, v, t):
    # v within one ring of a corner of t (in the welded numbering)
    wv = weld[v]
    for k in range(3):
        wc = weld[F[t, k]]
        if (wc == wv) if ring1 else _in_sorted(ri, rp[wc], rp[wc + 1], wv):
            return True
    return False


@njit(cache=True, parallel=True)
def _candidates(X, F, weld, rp, ri, ring1, box, cell, lo, dims, start, tris, K):
    """Per vertex, the triangles whose box contains it and that are not its
    topological neighbours, in index order, at most ``K`` of them (``count``
    says how many there were).  Vertices in parallel, each writes its own
    row."""
    n = X.shape[0]
    count = np.zeros(n, dtype=np.int64)
    out = np.empty((n, K), dtype=np.int64)
    for v in prange(n):
        key = _cell_of(X, v, lo, dims, cell)
        k = 0
        for e in range(start[key], start[key + 1]):
            t = tris[e]
            if _in_box(X, v, box, t) and not _neighbour(F, weld, rp, ri, ring1, v, t):
                if k < K:
                    out[v, k] = t
                k += 1
        count[v] = k
    return count, out


@njit(cache=True)
def _compact(count, out):
    # the rows of out, count[v] entries each, as CSR
    n = count.shape[0]
    ptr = np.zeros(n + 1, dtype=np.int64)
    for v in range(n):
        ptr[v + 1] = ptr[v] + count[v]
    cand = np.empty(ptr[n], dtype=np.int64)
    for v in range(n):
        for k in range(count[v]):
            cand[ptr[v] + k] = out[v, k]
    return ptr, cand


def _candidate_lists(X, F, weld, rp, ri, ring1, box, cell):
    lo, dims, start, tris = _hash_boxes(X, box, cell)
    K = 48
    while True:
        count, out = _candidates(X, F, weld, rp, ri, ring1, box, cell, lo, dims, start, tris, K)
        if count.max(initial=0) <= K:
            return _compact(count, out)
        K = int(count.max())


@njit(cache=True, inline="always")
def _pair(X, Xprev, F, thickness, v, t, k, tri, rec, weld, rp, ri, near):
    """Vertex v against triangle t: 1 if v is within ``thickness`` of t's
    interior on its side (``near[v]`` where t is within one ring of v), the
    pair recorded in row v, slot k of ``tri`` and ``rec`` (when there is
    room); else 0."""
    i0 = F[t, 0]
    i1 = F[t, 1]
    i2 = F[t, 2]
    b0, b1, b2 = _closest_on_triangle(X[v, 0], X[v, 1], X[v, 2], X[i0, 0], X[i0, 1], X[i0, 2],
                                      X[i1, 0], X[i1, 1], X[i1, 2], X[i2, 0], X[i2, 1], X[i2, 2])
    if b0 < 0.0 or b1 < 0.0 or b2 < 0.0 or b0 == 0.0 or b1 == 0.0 or b2 == 0.0:
        # closest point on an edge or corner: leave it to the
        # neighbouring triangle whose interior is closest
        return 0
    dx = X[v, 0] - (b0 * X[i0, 0] + b1 * X[i1, 0] + b2 * X[i2, 0])
    dy = X[v, 1] - (b0 * X[i0, 1] + b1 * X[i1, 1] + b2 * X[i2, 1])
    dz = X[v, 2] - (b0 * X[i0, 2] + b1 * X[i1, 2] + b2 * X[i2, 2])
    if dx * dx + dy * dy + dz * dz >= thickness * thickness:
        return 0
    # t within one ring of v (t is never at v: those pairs are not tested)
    if near[v] < thickness and _neighbour(F, weld, rp, ri, False, v, t):
        thickness = near[v]
        if dx * dx + dy * dy + dz * dz >= thickness * thickness:
            return 0
    # current unit normal
    nx, ny, nz = _cross_edges(X, i0, i1, i2)
    nl = np.sqrt(nx * nx + ny * ny + nz * nz)
    if nl < 1e-20:
        return 0
    nx /= nl
    ny /= nl
    nz /= nl
    # side at the start of the substep
    mx_, my_, mz_ = _cross_edges(Xprev, i0, i1, i2)
    sp = (
        (Xprev[v, 0] - (b0 * Xprev[i0, 0] + b1 * Xprev[i1, 0] + b2 * Xprev[i2, 0])) * mx_
        + (Xprev[v, 1] - (b0 * Xprev[i0, 1] + b1 * Xprev[i1, 1] + b2 * Xprev[i2, 1])) * my_
        + (Xprev[v, 2] - (b0 * Xprev[i0, 2] + b1 * Xprev[i1, 2] + b2 * Xprev[i2, 2])) * mz_
    )
    s = 1.0 if sp >= 0.0 else -1.0
    dist = s * (dx * nx + dy * ny + dz * nz)
    delta = thickness - dist
    if delta <= 0.0:
        return 0
    if k < tri.shape[1]:
        tri[v, k] = t
        rec[v, k, 0] = s
        rec[v, k, 1] = nx
        rec[v, k, 2] = ny
        rec[v, k, 3] = nz
        rec[v, k, 4] = delta
        rec[v, k, 5] = b0
        rec[v, k, 6] = b1
        rec[v, k, 7] = b2
    return 1


@njit(cache=True, parallel=True)
def _contact_pairs_grid(X, Xprev, F, weld, rp, ri, ring1, near, thickness, box, cell, lo, dims, start, tris, K):
    """The violating vertex-triangle pairs of every vertex (at most ``K``;
    ``count[v] > K`` says there were more), in triangle order: the triangles
    of the vertex's hash cell whose box (grown by ``thickness``) holds it,
    less its topological neighbours.  Vertices in parallel: each writes
    only its own rows."""
    n = X.shape[0]
    count = np.zeros(n, dtype=np.int64)
    tri = np.empty((n, K), dtype=np.int64)
    rec = np.empty((n, K, 8))
    for v in prange(n):
        key = _cell_of(X, v, lo, dims, cell)
        k = 0
        for e in range(start[key], start[key + 1]):
            t = tris[e]
            if _in_box(X, v, box, t) and not _neighbour(F, weld, rp, ri, ring1, v, t):
                k += _pair(X, Xprev, F, thickness, v, t, k, tri, rec, weld, rp, ri, near)
        count[v] = k
    return count, tri, rec


@njit(cache=True, inline="always")
def _merged_next(cand, i, iend, xcand, j, jend):
    """The next entry of two sorted lists merged (one entry where both hold
    it), and the advanced positions in each."""
    if j >= jend or (i < iend and cand[i] < xcand[j]):
        return cand[i], i + 1, j
    if i >= iend or xcand[j] < cand[i]:
        return xcand[j], i, j + 1
    return cand[i], i + 1, j + 1


@njit(cache=True, inline="always")
def _add_averaged(X, corr, ncorr):
    # each vertex moves by the mean of the corrections it received
    for v in range(X.shape[0]):
        if ncorr[v] > 0:
            X[v, 0] += corr[v, 0] / ncorr[v]
            X[v, 1] += corr[v, 1] / ncorr[v]
            X[v, 2] += corr[v, 2] / ncorr[v]


@njit(cache=True, parallel=True)
def _contact_pairs_list(X, Xprev, F, weld, rp, ri, near, thickness, box, ptr, cand, xptr, xcand, own, K):
    """The same pairs from candidate lists: those of v are its list ``cand``
    merged with its patch ``xcand`` (both sorted), or the patch alone where
    ``own[v]``; a candidate counts when the vertex is inside the triangle's
    box grown by ``thickness`` now (``box``)."""
    n = X.shape[0]
    count = np.zeros(n, dtype=np.int64)
    tri = np.empty((n, K), dtype=np.int64)
    rec = np.empty((n, K, 8))
    for v in prange(n):
        k = 0
        i = ptr[v + 1] if own[v] else ptr[v]
        iend = ptr[v + 1]
        j = xptr[v]
        jend = xptr[v + 1]
        while i < iend or j < jend:
            t, i, j = _merged_next(cand, i, iend, xcand, j, jend)
            if _in_box(X, v, box, t):
                k += _pair(X, Xprev, F, thickness, v, t, k, tri, rec, weld, rp, ri, near)
        count[v] = k
    return count, tri, rec


@njit(cache=True)
def _apply_pairs(X, F, count, tri, rec):
    """The Jacobi correction of the pairs, accumulated serially in vertex
    order (so the bytes do not depend on the threads)."""
    n = X.shape[0]
    corr = np.zeros((n, 3))
    ncorr = np.zeros(n, dtype=np.int64)
    npairs = 0
    for v in range(n):
        for k in range(count[v]):
            t = tri[v, k]
            s = rec[v, k, 0]
            nx = rec[v, k, 1]
            ny = rec[v, k, 2]
            nz = rec[v, k, 3]
            delta = rec[v, k, 4]
            b0 = rec[v, k, 5]
            b1 = rec[v, k, 6]
            b2 = rec[v, k, 7]
            npairs += 1
            # equal masses: the vertex takes half, the triangle half,
            # spread over its corners by barycentric weight
            bw = b0 * b0 + b1 * b1 + b2 * b2
            hv = 0.5 * delta
            corr[v, 0] += s * nx * hv
            corr[v, 1] += s * ny * hv
            corr[v, 2] += s * nz * hv
            ncorr[v] += 1
            for c, bc in ((F[t, 0], b0), (F[t, 1], b1), (F[t, 2], b2)):
                f = 0.5 * delta * bc / bw
                corr[c, 0] -= s * nx * f
                corr[c, 1] -= s * ny * f
                corr[c, 2] -= s * nz * f
                ncorr[c] += 1
    _add_averaged(X, corr, ncorr)
    return npairs


class ContactCandidates:
    """Cloth-cloth candidate pairs kept from one pass to the next (a Verlet
    list): built with the triangles' boxes grown by ``thickness + 2 skin``,
    they hold every pair a pass can find for as long as no vertex has moved
    ``skin`` (in any coordinate) since the build, so a pass then tests only
    these instead of hashing every triangle again.  A pass finds the same
    pairs in the same order as with a fresh hash: the same bytes.

    A few vertices that moved farther (a vertex caught between two layers
    jitters by a millimetre a pass while the rest of the cloth has settled)
    do not force a rebuild: up to ``max_patched`` of them get their
    candidates by brute force, and so do the triangles at them.

    Pass one to :func:`self_contact` for a mesh whose topology and welding
    stay the same (one per drape phase).
    """

    def __init__(self, skin: float = 0.001, max_patched: int = 8, backoff: int = 4):
        if not (np.isfinite(skin) and skin > 0):
            raise ValueError(f"skin must be > 0, got {skin!r}")
        self.skin = float(skin)
        self.max_patched = int(max_patched)
        self.backoff = int(backoff)
        self.Xref = None
        self.thickness = None
        self.ptr = None
        self.cand = None
        self._unused = False
        self._cold = 0
        self.builds = 0
        self.uses = 0
        self.patched = 0
        self.cold = 0

    def matches(self, X, thickness: float) -> bool:
        return self.Xref is not None and self.Xref.shape == X.shape and self.thickness == thickness

    def used(self, patched: bool):
        self._unused = False
        if patched:
            self.patched += 1
        else:
            self.uses += 1

    def build_now(self) -> bool:
        """Whether a stale list is to be rebuilt now.  A list that went
        stale before its first use (the cloth moving fast: the sew) is not
        worth its build: the next ``backoff`` passes hash afresh instead."""
        if self._unused:
            self._unused = False
            self.Xref = None
            self._cold = self.backoff
        if self._cold > 0:
            self._cold -= 1
            self.cold += 1
            return False
        return True

    def store(self, X, thickness, ptr, cand):
        self.Xref = X.copy()
        self.thickness = thickness
        self.ptr, self.cand = ptr, cand
        self._unused = True
        self.builds += 1


@njit(cache=True)
def _patch(X, F, weld, rp, ri, ring1, box, fast):
    """Candidates that a stale list may lack, found by brute force: every
    triangle for the ``fast`` vertices (their lists are replaced: ``own``),
    and every other vertex for the triangles with a fast corner (merged into
    those vertices' lists).  Returns ``xptr``, ``xcand`` (sorted per vertex)
    and ``own``."""
    n = X.shape[0]
    m = F.shape[0]
    hot = np.zeros(m, dtype=np.bool_)
    for t in range(m):
        hot[t] = fast[F[t, 0]] or fast[F[t, 1]] or fast[F[t, 2]]
    cnt = np.zeros(n + 1, dtype=np.int64)
    for v in range(n):
        if fast[v]:
            for t in range(m):
                if _in_box(X, v, box, t) and not _neighbour(F, weld, rp, ri, ring1, v, t):
                    cnt[v + 1] += 1
    for t in range(m):
        if hot[t]:
            for u in range(n):
                if not fast[u] and _in_box(X, u, box, t) and not _neighbour(F, weld, rp, ri, ring1, u, t):
                    cnt[u + 1] += 1
    xptr = np.cumsum(cnt)
    xcand = np.empty(xptr[n], dtype=np.int64)
    fill = xptr[:-1].copy()
    for v in range(n):
        if fast[v]:
            for t in range(m):
                if _in_box(X, v, box, t) and not _neighbour(F, weld, rp, ri, ring1, v, t):
                    xcand[fill[v]] = t
                    fill[v] += 1
    for t in range(m):  # in triangle order: each vertex's patch comes out sorted
        if hot[t]:
            for u in range(n):
                if not fast[u] and _in_box(X, u, box, t) and not _neighbour(F, weld, rp, ri, ring1, u, t):
                    xcand[fill[u]] = t
                    fill[u] += 1
    return xptr, xcand, fast.copy()


@njit(cache=True)
def _moved(X, Xref, limit):
    # which vertices moved ``limit`` or more in some coordinate, and how many
    n = X.shape[0]
    fast = np.zeros(n, dtype=np.bool_)
    k = 0
    for i in range(n):
        for c in range(3):
            if abs(X[i, c] - Xref[i, c]) >= limit:
                fast[i] = True
        if fast[i]:
            k += 1
    return fast, k


# --- edge-edge proximity -------------------------------------------------
#
# The vertex-triangle test misses two edges crossing with every vertex
# outside the other's triangles, which on a coarse mesh (edges several times
# the thickness) is how a fold goes through itself: a vertex's closest
# point on a nearby triangle lies on that triangle's edge and is left to
# the neighbouring triangle, which is then one of the vertex's own.  Pairs
# of edges whose closest points are interior to both (on a smooth, unfolded
# surface two edges that share no vertex have their closest points at an end
# of one of them) are kept ``thickness`` apart as the vertex-triangle pairs
# are: along the direction between the same two points at the start of the
# substep.


@njit(cache=True, parallel=True)
def _edge_boxes(X, E, grow):
    """Every edge's bounding box grown by ``grow``: (k, 6)."""
    m = E.shape[0]
    box = np.empty((m, 6))
    for e in prange(m):
        for k in range(3):
            a = X[E[e, 0], k]
            b = X[E[e, 1], k]
            box[e, k] = min(a, b) - grow
            box[e, 3 + k] = max(a, b) + grow
    return box


@njit(cache=True, inline="always")
def _boxes_meet(box, e, f):
    return not (box[f, 0] > box[e, 3] or box[f, 3] < box[e, 0] or box[f, 1] > box[e, 4] or box[f, 4] < box[e, 1]
                or box[f, 2] > box[e, 5] or box[f, 5] < box[e, 2])


@njit(cache=True, inline="always")
def _share_vertex(E, weld, e, f):
    # edges e and f share a (welded) vertex
    a = weld[E[e, 0]]
    b = weld[E[e, 1]]
    c = weld[E[f, 0]]
    d = weld[E[f, 1]]
    return a == c or a == d or b == c or b == d


@njit(cache=True, parallel=True)
def _edge_candidates(E, weld, box, cell, lo, dims, start, ents, K):
    """Per edge ``e``, the edges ``f > e`` whose box meets its own and that
    share no (welded) vertex with it, each pair found once (in the first
    hash cell both boxes meet), at most ``K`` a row (``count`` says how
    many there were).  Edges in parallel, each writes its own row."""
    m = E.shape[0]
    count = np.zeros(m, dtype=np.int64)
    out = np.empty((m, K), dtype=np.int64)
    for e in prange(m):
        i0 = int((box[e, 0] - lo[0]) / cell)
        j0 = int((box[e, 1] - lo[1]) / cell)
        k0 = int((box[e, 2] - lo[2]) / cell)
        i1 = int((box[e, 3] - lo[0]) / cell)
        j1 = int((box[e, 4] - lo[1]) / cell)
        k1 = int((box[e, 5] - lo[2]) / cell)
        k = 0
        for ix in range(i0, i1 + 1):
            for iy in range(j0, j1 + 1):
                for iz in range(k0, k1 + 1):
                    key = (ix * dims[1] + iy) * dims[2] + iz
                    for q in range(start[key], start[key + 1]):
                        f = ents[q]
                        if f <= e or not _boxes_meet(box, e, f):
                            continue
                        if (ix != max(i0, int((box[f, 0] - lo[0]) / cell))
                                or iy != max(j0, int((box[f, 1] - lo[1]) / cell))
                                or iz != max(k0, int((box[f, 2] - lo[2]) / cell))):
                            continue  # found in an earlier cell
                        if _share_vertex(E, weld, e, f):
                            continue
                        if k < K:
                            out[e, k] = f
                        k += 1
        count[e] = k
    return count, out


@njit(cache=True, parallel=True)
def _sort_rows(ptr, cand):
    # each CSR row sorted in place (insertion sort: rows are short)
    for e in prange(ptr.shape[0] - 1):
        for i in range(ptr[e] + 1, ptr[e + 1]):
            c = cand[i]
            j = i - 1
            while j >= ptr[e] and cand[j] > c:
                cand[j + 1] = cand[j]
                j -= 1
            cand[j + 1] = c


def _edge_lists(X, E, weld, box, cell):
    """The candidate partners of every edge as CSR, sorted per row."""
    ext = X.max(axis=0) - X.min(axis=0) + 2.0 * (box[:, 3:] - box[:, :3]).max(initial=0.0) + 2.0 * cell
    cell = max(float(cell), float(np.prod(ext) / _MAX_CELLS) ** (1.0 / 3.0))
    lo, dims, start, ents = _hash_boxes(X, box, cell)
    K = 32
    while True:
        count, out = _edge_candidates(E, weld, box, cell, lo, dims, start, ents, K)
        if count.max(initial=0) <= K:
            break
        K = int(count.max())
    ptr, cand = _compact(count, out)
    _sort_rows(ptr, cand)
    return ptr, cand


@njit(cache=True, parallel=True)
def _edge_patch(E, weld, box, fast):
    """The pairs a stale list may lack, by brute force: every edge with a
    ``fast`` end against every other edge (the hot edges in parallel).
    CSR over the lower edge of each pair, sorted and without repeats."""
    m = E.shape[0]
    hot = np.zeros(m, dtype=np.bool_)
    for e in range(m):
        hot[e] = fast[E[e, 0]] or fast[E[e, 1]]
    hots = np.nonzero(hot)[0]
    nh = hots.shape[0]
    cnt = np.zeros(nh, dtype=np.int64)
    for q in prange(nh):  # how many partners each hot edge has ...
        h = hots[q]
        for f in range(m):
            if f != h and not (hot[f] and f < h) and _boxes_meet(box, h, f) and not _share_vertex(E, weld, h, f):
                cnt[q] += 1
    start = np.zeros(nh + 1, dtype=np.int64)
    for q in range(nh):
        start[q + 1] = start[q] + cnt[q]
    part = np.empty(start[nh], dtype=np.int64)
    for q in prange(nh):  # ... and which
        h = hots[q]
        k = start[q]
        for f in range(m):
            if f != h and not (hot[f] and f < h) and _boxes_meet(box, h, f) and not _share_vertex(E, weld, h, f):
                part[k] = f
                k += 1
    rows = np.zeros(m + 1, dtype=np.int64)
    for q in range(nh):
        h = hots[q]
        for k in range(start[q], start[q + 1]):
            rows[min(h, part[k]) + 1] += 1
    ptr = np.cumsum(rows)
    cand = np.empty(ptr[m], dtype=np.int64)
    fill = ptr[:-1].copy()
    for q in range(nh):
        h = hots[q]
        for k in range(start[q], start[q + 1]):
            f = part[k]
            lo_ = min(h, f)
            cand[fill[lo_]] = max(h, f)
            fill[lo_] += 1
    _sort_rows(ptr, cand)
    return ptr, cand


@njit(cache=True, inline="always")
def _segment_params(X, a, b, c, d):
    """Parameters (s, t) of the closest points of segments ab and cd when
    both are interior (0 < s, t < 1; Ericson 5.1.9 before clamping), else
    (-1, -1); parallel segments (-1, -1) too."""
    d1x = X[b, 0] - X[a, 0]
    d1y = X[b, 1] - X[a, 1]
    d1z = X[b, 2] - X[a, 2]
    d2x = X[d, 0] - X[c, 0]
    d2y = X[d, 1] - X[c, 1]
    d2z = X[d, 2] - X[c, 2]
    rx = X[a, 0] - X[c, 0]
    ry = X[a, 1] - X[c, 1]
    rz = X[a, 2] - X[c, 2]
    aa = d1x * d1x + d1y * d1y + d1z * d1z
    ee = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    c1 = d1x * rx + d1y * ry + d1z * rz
    bb = d1x * d2x + d1y * d2y + d1z * d2z
    den = aa * ee - bb * bb
    if den <= 1e-12 * aa * ee:
        return -1.0, -1.0
    s = (bb * f - c1 * ee) / den
    if s <= 0.0 or s >= 1.0:
        return -1.0, -1.0
    t = (bb * s + f) / ee
    if t <= 0.0 or t >= 1.0:
        return -1.0, -1.0
    return s, t


@njit(cache=True, inline="always")
def _segment_gap(X, a, b, c, d, s, t):
    # the point at s on segment ab less the point at t on segment cd
    return ((1 - s) * X[a, 0] + s * X[b, 0] - (1 - t) * X[c, 0] - t * X[d, 0],
            (1 - s) * X[a, 1] + s * X[b, 1] - (1 - t) * X[c, 1] - t * X[d, 1],
            (1 - s) * X[a, 2] + s * X[b, 2] - (1 - t) * X[c, 2] - t * X[d, 2])


@njit(cache=True, inline="always")
def _edge_pair(X, Xprev, E, thickness, e, f, k, oth, rec):
    """Edge e against edge f: 1 if their interior closest points are within
    ``thickness`` on the side they were on at the start of the substep, the
    pair recorded in row e, slot k (when there is room); else 0."""
    a = E[e, 0]
    b = E[e, 1]
    c = E[f, 0]
    d = E[f, 1]
    s, t = _segment_params(X, a, b, c, d)
    if s < 0.0:
        return 0
    dx, dy, dz = _segment_gap(X, a, b, c, d, s, t)
    if dx * dx + dy * dy + dz * dz >= thickness * thickness:
        return 0
    ox, oy, oz = _segment_gap(Xprev, a, b, c, d, s, t)  # at the start of the substep
    ol = np.sqrt(ox * ox + oy * oy + oz * oz)
    if ol < 1e-9:
        return 0  # no side to keep
    nx = ox / ol
    ny = oy / ol
    nz = oz / ol
    delta = thickness - (dx * nx + dy * ny + dz * nz)
    if delta <= 0.0:
        return 0
    if k < oth.shape[1]:
        oth[e, k] = f
        rec[e, k, 0] = s
        rec[e, k, 1] = t
        rec[e, k, 2] = nx
        rec[e, k, 3] = ny
        rec[e, k, 4] = nz
        rec[e, k, 5] = delta
    return 1


@njit(cache=True, parallel=True)
def _edge_pairs_list(X, Xprev, E, thickness, box, ptr, cand, xptr, xcand, K):
    """The violating edge pairs of every edge, in partner order: its list
    ``cand`` merged with its patch ``xcand`` (both sorted), a candidate
    counting when the boxes grown by half the thickness meet now."""
    m = E.shape[0]
    count = np.zeros(m, dtype=np.int64)
    oth = np.empty((m, K), dtype=np.int64)
    rec = np.empty((m, K, 6))
    for e in prange(m):
        k = 0
        i = ptr[e]
        iend = ptr[e + 1]
        j = xptr[e]
        jend = xptr[e + 1]
        while i < iend or j < jend:
            f, i, j = _merged_next(cand, i, iend, xcand, j, jend)
            if _boxes_meet(box, e, f):
                k += _edge_pair(X, Xprev, E, thickness, e, f, k, oth, rec)
        count[e] = k
    return count, oth, rec


@njit(cache=True)
def _apply_edge_pairs(X, E, count, oth, rec):
    """The Jacobi correction of the edge pairs, accumulated serially in edge
    order: each side moves half the gap, spread over its two ends by their
    weights (equal masses)."""
    n = X.shape[0]
    corr = np.zeros((n, 3))
    ncorr = np.zeros(n, dtype=np.int64)
    npairs = 0
    for e in range(E.shape[0]):
        for k in range(count[e]):
            f = oth[e, k]
            s = rec[e, k, 0]
            t = rec[e, k, 1]
            nx = rec[e, k, 2]
            ny = rec[e, k, 3]
            nz = rec[e, k, 4]
            half = 0.5 * rec[e, k, 5]
            npairs += 1
            ws = (1 - s) * (1 - s) + s * s
            wt = (1 - t) * (1 - t) + t * t
            for v, g in ((E[e, 0], half * (1 - s) / ws), (E[e, 1], half * s / ws),
                         (E[f, 0], -half * (1 - t) / wt), (E[f, 1], -half * t / wt)):
                corr[v, 0] += nx * g
                corr[v, 1] += ny * g
                corr[v, 2] += nz * g
                ncorr[v] += 1
    _add_averaged(X, corr, ncorr)
    return npairs


def _edge_contact(X, Xprev, E, weld, thickness, cell, cache=None):
    """One Jacobi pass of the edge-edge correction, in place; the number of
    pairs corrected.  ``cache`` (a :class:`ContactCandidates`) keeps the
    candidate lists between passes: the same pairs, in the same order."""
    half = 0.5 * thickness
    box = _edge_boxes(X, E, half)
    m = E.shape[0]
    kept = _kept_lists(cache, X, thickness, lambda fast: _edge_patch(E, weld, box, fast),
                       lambda: _edge_lists(X, E, weld, _edge_boxes(X, E, half + cache.skin), cell + 2.0 * cache.skin))
    # without kept lists, lists of the pairs whose boxes meet now
    ptr, cand, extra = kept if kept is not None else (*_edge_lists(X, E, weld, box, cell), None)
    if extra is None:
        extra = (np.zeros(m + 1, dtype=np.int64), np.zeros(0, dtype=np.int64))
    lists = (ptr, cand, *extra)
    K = 8
    while True:
        count, oth, rec = _edge_pairs_list(X, Xprev, E, thickness, box, *lists, K)
        if count.max(initial=0) <= K:
            return _apply_edge_pairs(X, E, count, oth, rec)
        K = int(count.max())


def _kept_lists(cache, X, thickness, patch, build):
    """A pass's candidate lists from ``cache`` (a :class:`ContactCandidates`
    or None): the kept ones, ``(ptr, cand, patch(fast))`` where a few
    vertices moved too far since they were built (``None`` for the patch
    where none did); or ones built now, ``(*build(), None)``, kept for the
    next passes; or None (no cache, or a cold pass: hash afresh)."""
    if cache is None:
        return None
    if cache.matches(X, thickness):
        # 0.9: room for the rounding of the grown boxes
        fast, k = _moved(X, cache.Xref, 0.9 * cache.skin)
        if k <= cache.max_patched:
            cache.used(patched=k > 0)
            return cache.ptr, cache.cand, (patch(fast) if k else None)
    if cache.build_now():
        ptr, cand = build()
        cache.store(X, thickness, ptr, cand)
        return ptr, cand, None
    return None


def _self_contact(X, Xprev, F, weld, rp, ri, thickness, cell, ring1, near, cache=None):
    box = _grown_boxes(X, F, thickness)
    n = X.shape[0]

    def build():
        grow = thickness + 2.0 * cache.skin
        return _candidate_lists(X, F, weld, rp, ri, ring1, _grown_boxes(X, F, grow), cell + grow - thickness)

    kept = _kept_lists(cache, X, thickness, lambda fast: _patch(X, F, weld, rp, ri, ring1, box, fast), build)
    lists = None
    if kept is not None:
        ptr, cand, extra = kept
        if extra is None:
            extra = (np.zeros(n + 1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(n, dtype=np.bool_))
        lists = (ptr, cand, *extra)
    grid = None if lists is not None else _hash_boxes(X, box, cell)
    K = 16  # pairs a vertex may have before the pass is rerun with room for more
    while True:
        if lists is not None:
            count, tri, rec = _contact_pairs_list(X, Xprev, F, weld, rp, ri, near, thickness, box, *lists, K)
        else:
            count, tri, rec = _contact_pairs_grid(X, Xprev, F, weld, rp, ri, ring1, near, thickness, box, cell,
                                                  *grid, K)
        if count.max(initial=0) <= K:
            return _apply_pairs(X, F, count, tri, rec)
        K = int(count.max())


def self_contact(X, Xprev, F, weld, ring, thickness: float, cell: float, ring1: bool = False,
                 candidates: ContactCandidates | None = None, edges=None,
                 edge_candidates: ContactCandidates | None = None, near=None) -> int:
    """One Jacobi pass of cloth-cloth proximity correction, in place: the
    vertex-triangle pairs, then (with ``edges``) the edge-edge pairs.

    Parameters
    ----------
    X : (n, 3) float64, modified in place
    Xprev : (n, 3) float64
        positions at the start of the substep (decide each pair's side).
    F : (m, 3) int64
    weld : (n,) int64
        welded index of each vertex (identity after welding).
    ring : (indptr, indices)
        1-ring CSR of the welded mesh (:func:`ring_csr`); a vertex within one
        ring of a triangle's corner is its topological neighbour and skipped.
    ring1 : bool
        skip only the triangles the vertex is a corner of (for meshes whose
        edges are much longer than the thickness: a closest point on a
        neighbouring triangle's edge or corner is left alone anyway).
    thickness : float
        minimum vertex-triangle distance.
    cell : float
        hash cell size: any size gives the same result; about the size of a
        triangle's box grown by the thickness is fastest.
    candidates : ContactCandidates, optional
        candidate pairs kept between passes (rebuilt here when stale): the
        same result, without hashing every triangle in every pass.
    edges : (k, 2) int64, optional
        edges to keep ``thickness`` apart pairwise too, in a second Jacobi
        pass after the vertex-triangle one: pairs that share no (welded)
        vertex and whose closest points are interior to both (two edges can
        cross with every vertex outside the other's triangles).  Pass the
        edges where the cloth is coarse against the thickness (the drape
        takes those whose ends' rest edges are all at least twice the
        thickness): where edges are about the thickness, two of them a
        ring apart are within it at rest, and pushing them apart fights the
        cloth's stiffness (a 2.6-4.2 mm sheet at a 4 mm thickness never came
        to rest under repeated passes).
    edge_candidates : ContactCandidates, optional
        the same for the edge pairs (a separate instance).
    near : (n,) float64, optional
        with ``ring1``, the distance each vertex keeps from the triangles
        within one ring of it (default ``thickness``; 0: not tested, as
        without ``ring1``).  Where edges are about the thickness, a sharp
        fold brings a vertex within the thickness of a neighbouring triangle
        at rest, and holding it at the thickness fights the cloth's
        stiffness (the 20k T-shirt's underarm at 2.5 mm: a 60-substep
        cycle, 10 mm/s); a smaller distance still keeps the vertex on its
        side.

    Returns
    -------
    int : number of violating pairs corrected (both kinds).
    """
    rp, ri = ring
    # the hash is a dense grid over the cloth's box: a cloth spread far (a
    # panel falling away) gets larger cells rather than a huge grid
    ext = X.max(axis=0) - X.min(axis=0) + 4.0 * thickness + 2.0 * cell
    cell = max(float(cell), float(np.prod(ext) / _MAX_CELLS) ** (1.0 / 3.0))
    if near is None:
        near = np.full(len(X), float(thickness))
    else:
        near = np.ascontiguousarray(near, dtype=np.float64)
        if near.shape != (len(X),):
            raise ValueError(f"near must be ({len(X)},), got {near.shape}")
    n = int(_self_contact(X, Xprev, F, weld, rp, ri, float(thickness), cell, bool(ring1), near, candidates))
    if edges is not None and len(edges):
        n += int(_edge_contact(X, Xprev, np.ascontiguousarray(edges, dtype=np.int64), weld, float(thickness), cell,
                               edge_candidates))
    return n
