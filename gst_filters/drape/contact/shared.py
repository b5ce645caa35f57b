"""Numba helpers shared by the cloth-cloth contact tests.

The vertex-triangle test (:mod:`.vertex_triangle`) and the edge-edge test
(:mod:`.edge_edge`) hash boxes into the same dense grid, keep their
candidates as CSR rows, merge a row with its patch and average the
corrections per vertex the same way.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["MAX_CELLS", "add_averaged", "capped_cell", "compact_rows", "hash_boxes", "merged_next"]

#: the most cells of a contact hash: a cloth spread far (a panel falling
#: away) gets larger cells rather than a huge grid
MAX_CELLS = 4_000_000


def capped_cell(ext, cell: float) -> float:
    """The hash cell size for a grid over a box of extent ``ext`` (3,):
    ``cell``, or larger where the grid would have more than
    :data:`MAX_CELLS` cells."""
    return max(float(cell), float(np.prod(ext) / MAX_CELLS) ** (1.0 / 3.0))


@njit(cache=True)
def hash_boxes(X, box, cell):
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


@njit(cache=True)
def compact_rows(count, out):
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


@njit(cache=True, inline="always")
def merged_next(cand, i, iend, xcand, j, jend):
    """The next entry of two sorted lists merged (one entry where both hold
    it), and the advanced positions in each."""
    if j >= jend or (i < iend and cand[i] < xcand[j]):
        return cand[i], i + 1, j
    if i >= iend or xcand[j] < cand[i]:
        return xcand[j], i, j + 1
    return cand[i], i + 1, j + 1


@njit(cache=True, inline="always")
def add_averaged(X, corr, ncorr):
    # each vertex moves by the mean of the corrections it received
    for v in range(X.shape[0]):
        if ncorr[v] > 0:
            X[v, 0] += corr[v, 0] / ncorr[v]
            X[v, 1] += corr[v, 1] / ncorr[v]
            X[v, 2] += corr[v, 2] / ncorr[v]
