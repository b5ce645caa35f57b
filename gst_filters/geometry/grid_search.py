"""Each group's nearest point within a radius, on a uniform grid of 3- or 4-d points.

Mode field's likeness asks of its samples (10^5-10^6 points: every
training garment's cloth, in place and offset from the skin, grouped by
style) at the garment's likeness points (10^3): each style's nearest
sample within the kernel width.  One KD-tree a style answers it with one
query a style and point (68 x 1,745 for the sample dataset's 18k dress:
0.078 s); a grid of cells of the kernel width answers it from the 3^d
cells around each point, every style at once (0.023 s).

The distances are exact and the same bits as
:meth:`scipy.spatial.cKDTree.query`'s: the square root of the squared
differences summed in the order cKDTree sums them (the first four
coordinates pairwise, ``((d0 + d1) + d2) + d3``, a fifth and more in
turn).  (For the k nearest points, mode field keeps cKDTree: in 4-d the
3^4 cells around a point hold 10-100 times the points of the ball its 64
nearest fill, and a grid is slower.)
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from gst_filters.errors import BadParameterError

__all__ = ["PointGrid"]

#: cells of the grid at most (its cell grows where the points would need
#: more): the cell-start table stays within 16 MB
_MAX_CELLS = 2_000_000


class PointGrid:
    """The points ``S`` (N, d), d 3 or 4, sorted into cubes of side ``cell``.

    Parameters
    ----------
    S : (N, d) float
    cell : float > 0
        the cube's side: the farthest the queries look (the kernel width);
        larger where the grid would have more than ``_MAX_CELLS`` cells.
    """

    def __init__(self, S, cell: float):
        S = np.ascontiguousarray(S, dtype=np.float64)
        if S.ndim != 2 or S.shape[1] not in (3, 4) or S.shape[0] == 0:
            raise BadParameterError(f"point grid: expected (N, 3) or (N, 4) points, got {S.shape}")
        if not (np.isfinite(cell) and cell > 0) or not np.isfinite(S).all():
            raise BadParameterError("point grid: the cell must be > 0 and the points finite")
        lo = S.min(axis=0)
        ext = S.max(axis=0) - lo
        h = float(cell)
        while float(np.prod(np.floor(ext / h) + 1)) > _MAX_CELLS:
            h *= 1.25
        dims = (np.floor(ext / h) + 1).astype(np.int64)
        key = np.minimum(np.floor((S - lo) / h).astype(np.int64), dims - 1)
        flat = np.ravel_multi_index(tuple(key.T), tuple(int(x) for x in dims))
        order = np.argsort(flat, kind="stable")
        counts = np.bincount(flat, minlength=int(np.prod(dims)))
        self.starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.order = order.astype(np.int64)
        self.points = np.ascontiguousarray(S[order])
        self.lo, self.cell, self.dims = lo, h, dims
        self.n = S.shape[0]

    def nearest_by_group(self, Q, group, n_groups: int, radius: float) -> np.ndarray:
        """(n, n_groups): each row's distance to the nearest point of each
        group (``group`` (N,) int: each point's, in the points' order)
        within ``radius``, inf where none is; ``radius`` at most the cell."""
        Q = self._check(Q)
        if not 0 < radius <= self.cell:
            raise BadParameterError(f"point grid: the radius must be > 0 and at most the cell ({self.cell})")
        g = np.ascontiguousarray(np.asarray(group, dtype=np.int64)[self.order])
        return _group_nearest(Q, self.points, g, int(n_groups), self.starts, self.lo, self.cell, self.dims, radius)

    def _check(self, Q) -> np.ndarray:
        Q = np.ascontiguousarray(Q, dtype=np.float64)
        if Q.ndim != 2 or Q.shape[1] != self.points.shape[1]:
            raise BadParameterError(f"point grid: queries of {self.points.shape[1]} coordinates expected")
        return Q


@njit(cache=True, inline="always")
def _sq_distance(p, q):  # pragma: no cover (numba)
    """Squared distance in cKDTree's order: the first four coordinates
    pairwise (``((d0 + d1) + d2) + d3``), the rest in turn."""
    m = p.shape[0]
    s = 0.0
    a = 0
    while a + 4 <= m:
        t0 = p[a] - q[a]
        t1 = p[a + 1] - q[a + 1]
        t2 = p[a + 2] - q[a + 2]
        t3 = p[a + 3] - q[a + 3]
        s += ((t0 * t0 + t1 * t1) + t2 * t2) + t3 * t3
        a += 4
    while a < m:
        t = p[a] - q[a]
        s += t * t
        a += 1
    return s


@njit(cache=True, inline="always")
def _cell_of(q, lo, h, dims, c):  # pragma: no cover (numba)
    for a in range(q.shape[0]):
        v = int(np.floor((q[a] - lo[a]) / h))
        c[a] = v


@njit(cache=True, parallel=True)
def _group_nearest(Q, P, group, n_groups, starts, lo, h, dims, radius):  # pragma: no cover (numba)
    n, m = Q.shape
    out = np.full((n, n_groups), np.inf)
    r2 = radius * radius
    for i in prange(n):
        q = Q[i]
        c = np.empty(m, dtype=np.int64)
        _cell_of(q, lo, h, dims, c)
        best = np.full(n_groups, np.inf)
        lo_c = np.empty(m, dtype=np.int64)
        hi_c = np.empty(m, dtype=np.int64)
        empty = False
        for a in range(m):
            lo_c[a] = max(c[a] - 1, 0)
            hi_c[a] = min(c[a] + 1, dims[a] - 1)
            if lo_c[a] > hi_c[a]:
                empty = True
        if not empty:
            cur = lo_c.copy()
            while True:
                flat = 0
                for a in range(m):
                    flat = flat * dims[a] + cur[a]
                for t in range(starts[flat], starts[flat + 1]):
                    d2 = _sq_distance(P[t], q)
                    gi = group[t]
                    if d2 < best[gi]:
                        best[gi] = d2
                a = m - 1
                while a >= 0:
                    cur[a] += 1
                    if cur[a] <= hi_c[a]:
                        break
                    cur[a] = lo_c[a]
                    a -= 1
                if a < 0:
                    break
        for g in range(n_groups):
            if best[g] < r2:
                out[i, g] = np.sqrt(best[g])
    return out
