"""Cloth-cloth vertex-triangle contact.

:func:`self_contact` keeps every cloth vertex ``thickness`` from the
triangles near it: the triangles' boxes are hashed into a uniform grid (a
dense grid over the cloth's box, filled by counting sort), every vertex
tests the triangles of its cell, topological neighbours are skipped, and
each violating pair is pushed apart to the thickness on the side the vertex
was on at the start of the substep.  Corrections are averaged per vertex
(Jacobi), accumulated serially in a fixed order, so the bytes do not depend
on the threads.  :class:`~.candidates.ContactCandidates` keeps the
candidate pairs between passes with the same result; the edge-edge pairs
(:mod:`.edge_edge`) follow in a second pass.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from scipy.sparse import coo_matrix

from gst_filters.drape.contact.candidates import ContactCandidates, kept_lists
from gst_filters.drape.contact.edge_edge import edge_contact
from gst_filters.drape.contact.shared import add_averaged, capped_cell, compact_rows, hash_boxes, merged_next

__all__ = ["ring_csr", "self_contact"]


def ring_csr(n: int, F) -> tuple[np.ndarray, np.ndarray]:
    """Vertex 1-ring adjacency (including the vertex itself) as CSR arrays,
    rows sorted: ``indptr (n+1,)``, ``indices``."""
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


@njit(cache=True, inline="always")
def _cell_of(X, v, lo, dims, cell):
    # the hash cell (flat index) that vertex v lies in
    ix = int((X[v, 0] - lo[0]) / cell)
    iy = int((X[v, 1] - lo[1]) / cell)
    iz = int((X[v, 2] - lo[2]) / cell)
    return (ix * dims[1] + iy) * dims[2] + iz


@njit(cache=True, inline="always")
def _in_box(X, v, box, t):
    return not (
        X[v, 0] < box[t, 0]
        or X[v, 0] > box[t, 3]
        or X[v, 1] < box[t, 1]
        or X[v, 1] > box[t, 4]
        or X[v, 2] < box[t, 2]
        or X[v, 2] > box[t, 5]
    )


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


def _candidate_lists(X, F, weld, rp, ri, ring1, box, cell, cache):
    # rows with room for the longest of the last build (a longer one costs a second search)
    lo, dims, start, tris = hash_boxes(X, box, cell)
    K = max(48, cache.room)
    while True:
        count, out = _candidates(X, F, weld, rp, ri, ring1, box, cell, lo, dims, start, tris, K)
        if count.max(initial=0) <= K:
            cache.room = int(count.max(initial=0))
            return compact_rows(count, out)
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
    b0, b1, b2 = _closest_on_triangle(
        X[v, 0],
        X[v, 1],
        X[v, 2],
        X[i0, 0],
        X[i0, 1],
        X[i0, 2],
        X[i1, 0],
        X[i1, 1],
        X[i1, 2],
        X[i2, 0],
        X[i2, 1],
        X[i2, 2],
    )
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
        px, py, pz = X[v, 0], X[v, 1], X[v, 2]  # in registers (the writes below do not reload them)
        while i < iend or j < jend:
            t, i, j = merged_next(cand, i, iend, xcand, j, jend)
            if not (
                px < box[t, 0] or px > box[t, 3] or py < box[t, 1] or py > box[t, 4] or pz < box[t, 2] or pz > box[t, 5]
            ):  # v in t's box (_in_box)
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
    add_averaged(X, corr, ncorr)
    return npairs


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


def _self_contact(X, Xprev, F, weld, rp, ri, thickness, cell, ring1, near, cache=None):
    box = _grown_boxes(X, F, thickness)
    n = X.shape[0]

    def build():
        grow = thickness + 2.0 * cache.skin
        return _candidate_lists(X, F, weld, rp, ri, ring1, _grown_boxes(X, F, grow), cell + grow - thickness, cache)

    kept = kept_lists(cache, X, thickness, lambda fast: _patch(X, F, weld, rp, ri, ring1, box, fast), build)
    lists = None
    if kept is not None:
        ptr, cand, extra = kept
        if extra is None:
            extra = (np.zeros(n + 1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(n, dtype=np.bool_))
        lists = (ptr, cand, *extra)
    grid = None if lists is not None else hash_boxes(X, box, cell)
    K = 16  # pairs a vertex may have before the pass is rerun with room for more
    while True:
        if lists is not None:
            count, tri, rec = _contact_pairs_list(X, Xprev, F, weld, rp, ri, near, thickness, box, *lists, K)
        else:
            count, tri, rec = _contact_pairs_grid(
                X, Xprev, F, weld, rp, ri, ring1, near, thickness, box, cell, *grid, K
            )
        if count.max(initial=0) <= K:
            return _apply_pairs(X, F, count, tri, rec)
        K = int(count.max())


def self_contact(
    X,
    Xprev,
    F,
    weld,
    ring,
    thickness: float,
    cell: float,
    ring1: bool = False,
    candidates: ContactCandidates | None = None,
    edges=None,
    edge_candidates: ContactCandidates | None = None,
    near=None,
) -> int:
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
        pass (:func:`~.edge_edge.edge_contact`).  Pass only edges where the
        cloth is coarse against the thickness: where edges are about the
        thickness, two of them a ring apart are within it at rest, and
        pushing them apart fights the cloth's stiffness (a 2.6-4.2 mm sheet
        at a 4 mm thickness never comes to rest under repeated passes).
    edge_candidates : ContactCandidates, optional
        the same for the edge pairs (a separate instance).
    near : (n,) float64, optional
        with ``ring1``, the distance each vertex keeps from the triangles
        within one ring of it (default ``thickness``; 0: not tested, as
        without ``ring1``): where edges are about the thickness a sharp fold
        brings a vertex that close to a neighbouring triangle at rest.

    Returns
    -------
    int : number of violating pairs corrected (both kinds).
    """
    rp, ri = ring
    # the hash is a dense grid over the cloth's box: a cloth spread far (a
    # panel falling away) gets larger cells rather than a huge grid
    ext = X.max(axis=0) - X.min(axis=0) + 4.0 * thickness + 2.0 * cell
    cell = capped_cell(ext, cell)
    near = _near_distances(near, len(X), thickness)
    n = int(_self_contact(X, Xprev, F, weld, rp, ri, float(thickness), cell, bool(ring1), near, candidates))
    if edges is not None and len(edges):
        n += int(
            edge_contact(
                X, Xprev, np.ascontiguousarray(edges, dtype=np.int64), weld, float(thickness), cell, edge_candidates
            )
        )
    return n


def _near_distances(near, n: int, thickness: float) -> np.ndarray:
    """``near`` (n,) as float64, ``thickness`` everywhere where None."""
    if near is None:
        return np.full(n, float(thickness))
    near = np.ascontiguousarray(near, dtype=np.float64)
    if near.shape != (n,):
        raise ValueError(f"near must be ({n},), got {near.shape}")
    return near
