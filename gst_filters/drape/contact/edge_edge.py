"""Cloth-cloth edge-edge contact.

The vertex-triangle test misses two edges crossing with every vertex
outside the other's triangles, which on a coarse mesh (edges several times
the thickness) is how a fold goes through itself: a vertex's closest point
on a nearby triangle lies on that triangle's edge and is left to the
neighbouring triangle, which is then one of the vertex's own.  Pairs of
edges whose closest points are interior to both (on a smooth, unfolded
surface two edges that share no vertex have their closest points at an end
of one of them) are kept ``thickness`` apart as the vertex-triangle pairs
are: along the direction between the same two points at the start of the
substep (:func:`edge_contact`, called by
:func:`~.vertex_triangle.self_contact`).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from gst_filters.drape.contact.candidates import kept_lists
from gst_filters.drape.contact.shared import add_averaged, capped_cell, compact_rows, hash_boxes, merged_next

__all__ = ["edge_contact"]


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
    return not (
        box[f, 0] > box[e, 3]
        or box[f, 3] < box[e, 0]
        or box[f, 1] > box[e, 4]
        or box[f, 4] < box[e, 1]
        or box[f, 2] > box[e, 5]
        or box[f, 5] < box[e, 2]
    )


@njit(cache=True, inline="always")
def _share_vertex(E, weld, e, f):
    # edges e and f share a (welded) vertex
    a = weld[E[e, 0]]
    b = weld[E[e, 1]]
    c = weld[E[f, 0]]
    d = weld[E[f, 1]]
    return a == c or a == d or b == c or b == d


@njit(cache=True, parallel=True)
def _box_cells(box, cell, lo):
    """The hash cell of every box's low corner: (k, 3)."""
    m = box.shape[0]
    c = np.empty((m, 3), dtype=np.int64)
    for e in prange(m):
        for k in range(3):
            c[e, k] = int((box[e, k] - lo[k]) / cell)
    return c


@njit(cache=True, parallel=True)
def _edge_candidates(E, weld, box, cell, lo, dims, start, ents, K):
    """Per edge ``e``, the edges ``f > e`` whose box meets its own and that
    share no (welded) vertex with it, each pair found once (in the first
    hash cell both boxes meet), at most ``K`` a row (``count`` says how
    many there were).  Edges in parallel, each writes its own row.

    A cell's edges are in index order (:func:`~.shared.hash_boxes`), so a
    cell is read from its last edge down to the first ``f <= e``: half the
    reads of a whole cell on average, the same pairs (rows are sorted
    after: :func:`_sort_rows`)."""
    m = E.shape[0]
    count = np.zeros(m, dtype=np.int64)
    out = np.empty((m, K), dtype=np.int64)
    c0 = _box_cells(box, cell, lo)
    for e in prange(m):
        i0 = c0[e, 0]
        j0 = c0[e, 1]
        k0 = c0[e, 2]
        i1 = int((box[e, 3] - lo[0]) / cell)
        j1 = int((box[e, 4] - lo[1]) / cell)
        k1 = int((box[e, 5] - lo[2]) / cell)
        k = 0
        for ix in range(i0, i1 + 1):
            for iy in range(j0, j1 + 1):
                for iz in range(k0, k1 + 1):
                    key = (ix * dims[1] + iy) * dims[2] + iz
                    for q in range(start[key + 1] - 1, start[key] - 1, -1):
                        f = ents[q]
                        if f <= e:
                            break
                        if not _boxes_meet(box, e, f):
                            continue
                        if ix != max(i0, c0[f, 0]) or iy != max(j0, c0[f, 1]) or iz != max(k0, c0[f, 2]):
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


def _edge_lists(X, E, weld, box, cell, cache=None):
    """The candidate partners of every edge as CSR, sorted per row.  A
    ``cache`` (:class:`~.candidates.ContactCandidates`) keeps the longest
    row of its last build as the room of the next (the same lists; a row
    longer than the room costs a second search)."""
    ext = X.max(axis=0) - X.min(axis=0) + 2.0 * (box[:, 3:] - box[:, :3]).max(initial=0.0) + 2.0 * cell
    cell = capped_cell(ext, cell)
    lo, dims, start, ents = hash_boxes(X, box, cell)
    K = max(32, cache.room if cache is not None else 0)
    while True:
        count, out = _edge_candidates(E, weld, box, cell, lo, dims, start, ents, K)
        if count.max(initial=0) <= K:
            break
        K = int(count.max())
    if cache is not None:
        cache.room = int(count.max(initial=0))
    ptr, cand = compact_rows(count, out)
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
    return (
        (1 - s) * X[a, 0] + s * X[b, 0] - (1 - t) * X[c, 0] - t * X[d, 0],
        (1 - s) * X[a, 1] + s * X[b, 1] - (1 - t) * X[c, 1] - t * X[d, 1],
        (1 - s) * X[a, 2] + s * X[b, 2] - (1 - t) * X[c, 2] - t * X[d, 2],
    )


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
        # e's box in registers (the writes below do not reload it)
        lx, ly, lz, hx, hy, hz = box[e, 0], box[e, 1], box[e, 2], box[e, 3], box[e, 4], box[e, 5]
        while i < iend or j < jend:
            f, i, j = merged_next(cand, i, iend, xcand, j, jend)
            if not (
                box[f, 0] > hx or box[f, 3] < lx or box[f, 1] > hy or box[f, 4] < ly or box[f, 2] > hz or box[f, 5] < lz
            ):  # the boxes meet (_boxes_meet)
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
            for v, g in (
                (E[e, 0], half * (1 - s) / ws),
                (E[e, 1], half * s / ws),
                (E[f, 0], -half * (1 - t) / wt),
                (E[f, 1], -half * t / wt),
            ):
                corr[v, 0] += nx * g
                corr[v, 1] += ny * g
                corr[v, 2] += nz * g
                ncorr[v] += 1
    add_averaged(X, corr, ncorr)
    return npairs


def edge_contact(X, Xprev, E, weld, thickness, cell, cache=None):
    """One Jacobi pass of the edge-edge correction, in place; the number of
    pairs corrected.  ``cache`` (a :class:`ContactCandidates`) keeps the
    candidate lists between passes: the same pairs, in the same order."""
    half = 0.5 * thickness
    box = _edge_boxes(X, E, half)
    m = E.shape[0]
    kept = kept_lists(
        cache,
        X,
        thickness,
        lambda fast: _edge_patch(E, weld, box, fast),
        lambda: _edge_lists(X, E, weld, _edge_boxes(X, E, half + cache.skin), cell + 2.0 * cache.skin, cache),
    )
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
