"""Energy terms of the projective-dynamics cloth solver (plain arrays).

* in-plane stretch and shear: per triangle, ``w A ||F - R||_F^2 / 2`` with
  ``F`` the 3x2 deformation gradient from the flat rest shape (``rest_uv``)
  to 3D and ``R`` its closest matrix with orthonormal columns (the polar
  factor; Bouaziz et al. 2014, "Projective Dynamics", strain constraint);
* bending: Bergou et al. 2006, "A quadratic bending model for inextensible
  surfaces" - for each interior edge a four-vertex stencil ``k`` that
  vanishes on every flat configuration, energy
  ``kb * 3 / (A1 + A2) * |sum_i k_i x_i|^2 / 2``, a constant quadratic form;
* lumped masses from the rest areas.

The stencils are built from each triangle's own rest frame, so hinges
across a welded seam (two panels, two frames) are handled the same way.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numba import njit, prange

__all__ = [
    "rest_frames",
    "strain_matrix",
    "bending_matrix",
    "lumped_mass",
    "strain_project",
    "strain_work",
    "strain_limit",
    "vertex_triangles",
    "vertex_corners",
    "rest_offsets",
    "deformation_singular_values",
]


def rest_frames(rest_uv, F):
    """Inverse rest edge matrices and rest areas.

    Returns
    -------
    Dinv : (m, 2, 2) float64
        inverse of ``[u1 - u0, u2 - u0]`` (columns).
    area : (m,) float64
        rest area (positive for counter-clockwise rest triangles).
    """
    U = np.asarray(rest_uv, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    D = np.stack([U[F[:, 1]] - U[F[:, 0]], U[F[:, 2]] - U[F[:, 0]]], axis=2)  # (m,2,2)
    det = D[:, 0, 0] * D[:, 1, 1] - D[:, 0, 1] * D[:, 1, 0]
    Dinv = np.empty_like(D)
    Dinv[:, 0, 0] = D[:, 1, 1] / det
    Dinv[:, 1, 1] = D[:, 0, 0] / det
    Dinv[:, 0, 1] = -D[:, 0, 1] / det
    Dinv[:, 1, 0] = -D[:, 1, 0] / det
    return Dinv, 0.5 * np.abs(det)


def _gvec(Dinv):
    # F = sum_k x_k g_k^T ; g1 = row 0 of Dinv, g2 = row 1, g0 = -(g1 + g2)
    g1 = Dinv[:, 0, :]
    g2 = Dinv[:, 1, :]
    return np.stack([-(g1 + g2), g1, g2], axis=1)  # (m, 3, 2)


def strain_matrix(n, F, Dinv, area, weight):
    """``sum_t w A_t G_t^T G_t`` (n x n, one coordinate), CSC."""
    F = np.asarray(F, dtype=np.int64)
    g = _gvec(Dinv)
    vals = (weight * area)[:, None, None] * np.einsum("tkd,tld->tkl", g, g)
    rows = np.repeat(F[:, :, None], 3, axis=2)
    cols = np.repeat(F[:, None, :], 3, axis=1)
    return sp.csc_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(n, n))


def bending_matrix(n, rest_uv, F, weld, kb):
    """Bergou's quadratic bending form over the interior edges of the mesh
    whose vertex ``i`` of ``F`` is welded vertex ``weld[i]`` (n welded
    vertices).  Rest geometry is read per triangle from ``rest_uv`` with the
    unwelded indices of ``F``.

    Returns
    -------
    K : (n, n) CSC (one coordinate), hinge_count : int
    """
    U = np.asarray(rest_uv, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    W = np.asarray(weld, dtype=np.int64)[F]  # welded corners
    m = len(F)
    # directed half-edges (a -> b) with the opposite corner, in welded ids
    he_a = np.concatenate([W[:, 0], W[:, 1], W[:, 2]])
    he_b = np.concatenate([W[:, 1], W[:, 2], W[:, 0]])
    loc = np.repeat(np.arange(3), m)  # local index of the edge start
    tri = np.tile(np.arange(m), 3)
    key_lo = np.minimum(he_a, he_b)
    key_hi = np.maximum(he_a, he_b)
    key = key_lo * n + key_hi
    order = np.lexsort((tri, key))
    ks = key[order]
    same = ks[1:] == ks[:-1]
    if not same.any():
        return sp.csc_matrix((n, n)), 0
    first = order[:-1][same]
    second = order[1:][same]
    # an edge shared by more than two faces (non-manifold): skip its hinges
    triple = np.zeros(len(ks), dtype=bool)
    if len(ks) > 2:
        t3 = ks[2:] == ks[:-2]
        triple[:-2] |= t3
        triple[1:-1] |= t3
        triple[2:] |= t3
    ok = ~(triple[:-1][same] | triple[1:][same])
    first, second = first[ok], second[ok]

    def geo(h):
        t = tri[h]
        l0 = loc[h]
        ia = F[t, l0]
        ib = F[t, (l0 + 1) % 3]
        ic = F[t, (l0 + 2) % 3]
        e = U[ib] - U[ia]
        L = np.linalg.norm(e, axis=1)
        w = U[ic] - U[ia]
        cross = np.abs(e[:, 0] * w[:, 1] - e[:, 1] * w[:, 0])  # 2A
        along = np.einsum("ij,ij->i", e, w) / L
        return W[t, l0], W[t, (l0 + 1) % 3], W[t, (l0 + 2) % 3], L, cross / L, along, 0.5 * cross

    a1, b1, c1, L1, h1, s1, A1 = geo(first)
    a2, b2, c2, L2, h2, s2, A2 = geo(second)
    # measure the second face's foot from a1 too (in a consistently
    # oriented mesh the second face runs the edge b1 -> a1)
    s2 = np.where(a2 == a1, s2, L2 - s2)
    L = 0.5 * (L1 + L2)
    good = (h1 > 1e-12 * L) & (h2 > 1e-12 * L)
    wk = L / np.where(good, h1, 1.0)
    wl = L / np.where(good, h2, 1.0)
    wj = -(wk * s1 / L1 * L + wl * s2 / L2 * L) / L
    wi = -(wj + wk + wl)
    kvec = np.stack([wi, wj, wk, wl], axis=1)[good]
    ids = np.stack([a1, b1, c1, c2], axis=1)[good]
    coef = (3.0 * kb / (A1 + A2))[good]
    vals = coef[:, None, None] * kvec[:, :, None] * kvec[:, None, :]
    rows = np.repeat(ids[:, :, None], 4, axis=2)
    cols = np.repeat(ids[:, None, :], 4, axis=1)
    K = sp.csc_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(n, n))
    return K, int(good.sum())


def lumped_mass(n, Fw, area, density):
    """Per-vertex mass: a third of each incident triangle's rest mass."""
    m = np.zeros(n)
    np.add.at(m, np.asarray(Fw, dtype=np.int64).ravel(), np.repeat(density * area / 3.0, 3))
    return m


@njit(cache=True)
def _polar32(F00, F10, F20, F01, F11, F21):
    # closest matrix with orthonormal columns to the 3x2 F (polar factor)
    a = F00 * F00 + F10 * F10 + F20 * F20
    b = F00 * F01 + F10 * F11 + F20 * F21
    c = F01 * F01 + F11 * F11 + F21 * F21
    det = a * c - b * b
    if det < 0.0:
        det = 0.0
    s = np.sqrt(det)
    t = np.sqrt(a + c + 2.0 * s)
    if s > 1e-14 * (a + c) and t > 0.0:
        # C^{-1/2} = t (C + s I)^{-1}
        p = a + s
        r = c + s
        dd = p * r - b * b
        i00 = t * r / dd
        i01 = -t * b / dd
        i11 = t * p / dd
        return (
            F00 * i00 + F01 * i01,
            F10 * i00 + F11 * i01,
            F20 * i00 + F21 * i01,
            F00 * i01 + F01 * i11,
            F10 * i01 + F11 * i11,
            F20 * i01 + F21 * i11,
        )
    # degenerate: keep the longer column's direction, complete orthogonally
    if a >= c:
        l = np.sqrt(a)
        if l < 1e-300:
            return 1.0, 0.0, 0.0, 0.0, 1.0, 0.0
        u0, u1, u2 = F00 / l, F10 / l, F20 / l
    else:
        l = np.sqrt(c)
        u0, u1, u2 = F01 / l, F11 / l, F21 / l
    # any unit vector orthogonal to u
    if abs(u0) < 0.9:
        w0, w1, w2 = 0.0, -u2, u1
    else:
        w0, w1, w2 = u2, 0.0, -u0
    wl = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    w0, w1, w2 = w0 / wl, w1 / wl, w2 / wl
    if a >= c:
        return u0, u1, u2, w0, w1, w2
    return w0, w1, w2, u0, u1, u2


@njit(cache=True, inline="always")
def _deformation(X, F, Dinv, t):
    # the 3x2 deformation gradient F = [x1 - x0, x2 - x0] Dinv of triangle t
    i0 = F[t, 0]
    i1 = F[t, 1]
    i2 = F[t, 2]
    e10 = X[i1, 0] - X[i0, 0]
    e11 = X[i1, 1] - X[i0, 1]
    e12 = X[i1, 2] - X[i0, 2]
    e20 = X[i2, 0] - X[i0, 0]
    e21 = X[i2, 1] - X[i0, 1]
    e22 = X[i2, 2] - X[i0, 2]
    d00 = Dinv[t, 0, 0]
    d01 = Dinv[t, 0, 1]
    d10 = Dinv[t, 1, 0]
    d11 = Dinv[t, 1, 1]
    return (
        e10 * d00 + e20 * d10,
        e11 * d00 + e21 * d10,
        e12 * d00 + e22 * d10,
        e10 * d01 + e20 * d11,
        e11 * d01 + e21 * d11,
        e12 * d01 + e22 * d11,
    )


@njit(cache=True, parallel=True)
def _strain_targets(X, F, Dinv, wa, G, e):
    # per triangle (in parallel; each writes only its own rows): the nine
    # right-hand-side terms w A R_t g_k and the energy
    m = F.shape[0]
    for t in prange(m):
        F00, F10, F20, F01, F11, F21 = _deformation(X, F, Dinv, t)
        d00 = Dinv[t, 0, 0]
        d01 = Dinv[t, 0, 1]
        d10 = Dinv[t, 1, 0]
        d11 = Dinv[t, 1, 1]
        R00, R10, R20, R01, R11, R21 = _polar32(F00, F10, F20, F01, F11, F21)
        w = wa[t]
        e[t] = (
            0.5
            * w
            * (
                (F00 - R00) ** 2
                + (F10 - R10) ** 2
                + (F20 - R20) ** 2
                + (F01 - R01) ** 2
                + (F11 - R11) ** 2
                + (F21 - R21) ** 2
            )
        )
        # g1 = (d00, d01), g2 = (d10, d11), g0 = -(g1 + g2)
        g0x = -(d00 + d10)
        g0y = -(d01 + d11)
        G[t, 0, 0] = w * (R00 * g0x + R01 * g0y)
        G[t, 0, 1] = w * (R10 * g0x + R11 * g0y)
        G[t, 0, 2] = w * (R20 * g0x + R21 * g0y)
        G[t, 1, 0] = w * (R00 * d00 + R01 * d01)
        G[t, 1, 1] = w * (R10 * d00 + R11 * d01)
        G[t, 1, 2] = w * (R20 * d00 + R21 * d01)
        G[t, 2, 0] = w * (R00 * d10 + R01 * d11)
        G[t, 2, 1] = w * (R10 * d10 + R11 * d11)
        G[t, 2, 2] = w * (R20 * d10 + R21 * d11)


@njit(cache=True)
def _scatter_targets(F, G, e, rhs):
    m = F.shape[0]
    energy = 0.0
    for t in range(m):
        energy += e[t]
        for k in range(3):
            i = F[t, k]
            rhs[i, 0] += G[t, k, 0]
            rhs[i, 1] += G[t, k, 1]
            rhs[i, 2] += G[t, k, 2]
    return energy


@njit(cache=True, parallel=True)
def _gather_targets(ptr, corners, G, e, rhs):
    # the same sums as _scatter_targets, each vertex adding its corners'
    # terms in triangle order (in parallel: each vertex writes its own row)
    n = rhs.shape[0]
    for i in prange(n):
        s0 = rhs[i, 0]
        s1 = rhs[i, 1]
        s2 = rhs[i, 2]
        for q in range(ptr[i], ptr[i + 1]):
            c = corners[q]
            t = c // 3
            k = c - 3 * t
            s0 += G[t, k, 0]
            s1 += G[t, k, 1]
            s2 += G[t, k, 2]
        rhs[i, 0] = s0
        rhs[i, 1] = s1
        rhs[i, 2] = s2
    energy = 0.0
    for t in range(e.shape[0]):
        energy += e[t]
    return energy


def strain_project(X, F, Dinv, wa, rhs, corners=None, work=None):
    """Local step of the strain constraint: adds ``w A R_t g_k`` of every
    triangle to ``rhs`` (n x 3, in place), in triangle order.

    The projections are computed in parallel, then added in triangle order
    (serially, or with ``corners`` = :func:`vertex_corners` of ``F`` by
    each vertex in parallel, the same sums), so the bytes do not depend on
    the threads.  ``work``: :func:`strain_work` of ``F``, kept between
    calls (made here when not given).  Returns the strain energy
    ``sum w A ||F - R||^2 / 2``.
    """
    G, e = strain_work(F) if work is None else work
    _strain_targets(X, F, Dinv, wa, G, e)
    if corners is not None:
        return _gather_targets(corners[0], corners[1], G, e, rhs)
    return _scatter_targets(F, G, e, rhs)


def strain_work(F):
    """The buffers of :func:`strain_project` for the triangles ``F``: each
    triangle's nine right-hand-side terms and its energy."""
    m = F.shape[0]
    return np.empty((m, 3, 3)), np.empty(m)


def rest_offsets(Dinv):
    """Rest positions of each triangle's corners relative to its centroid,
    in the triangle's rest frame: (m, 3, 2)."""
    Dinv = np.asarray(Dinv, dtype=np.float64)
    det = Dinv[:, 0, 0] * Dinv[:, 1, 1] - Dinv[:, 0, 1] * Dinv[:, 1, 0]
    d1 = np.stack([Dinv[:, 1, 1], -Dinv[:, 1, 0]], axis=1) / det[:, None]
    d2 = np.stack([-Dinv[:, 0, 1], Dinv[:, 0, 0]], axis=1) / det[:, None]
    c = (d1 + d2) / 3.0
    return np.ascontiguousarray(np.stack([-c, d1 - c, d2 - c], axis=1))


@njit(cache=True, inline="always")
def _stretch2(F00, F10, F20, F01, F11, F21):
    # eigenvalues of C = F^T F (squared singular values of F) and its terms
    a = F00 * F00 + F10 * F10 + F20 * F20
    b = F00 * F01 + F10 * F11 + F20 * F21
    c = F01 * F01 + F11 * F11 + F21 * F21
    h = 0.5 * (a + c)
    disc = np.sqrt(max(0.25 * (a - c) * (a - c) + b * b, 0.0))
    return a, b, c, h, disc, h + disc


@njit(cache=True, parallel=True)
def _over_limit(X, F, Dinv, limit, visit):
    # which triangles are stretched beyond the limit now (in parallel; the
    # same arithmetic as _limit_sweeps, so the same verdicts bit for bit)
    for t in prange(F.shape[0]):
        F00, F10, F20, F01, F11, F21 = _deformation(X, F, Dinv, t)
        l1 = _stretch2(F00, F10, F20, F01, F11, F21)[5]
        visit[t] = 1 if l1 > limit * limit else 0


@njit(cache=True)
def _limit_sweeps(X, F, Dinv, R, limit, passes, visit, vt_ptr, vt_idx):
    # visit / later: one byte a triangle, padded to whole 8-byte words, so
    # that a pass skips eight unmarked triangles at a time
    m = F.shape[0]
    later = np.zeros(visit.shape[0], dtype=np.uint8)
    over = 0
    for _ in range(passes):
        over = 0
        words = visit.view(np.uint64)
        for w in range(words.shape[0]):
            if words[w] == 0:
                continue
            for t in range(8 * w, min(8 * w + 8, m)):
                if visit[t] == 0:
                    continue
                visit[t] = 0
                F00, F10, F20, F01, F11, F21 = _deformation(X, F, Dinv, t)
                a, b, c, h, disc, l1 = _stretch2(F00, F10, F20, F01, F11, F21)
                if l1 <= limit * limit:
                    continue
                over += 1
                l2 = max(h - disc, 0.0)
                # unit eigenvector of C = F^T F for l1
                if a >= c:
                    v0 = b
                    v1 = l1 - a
                    if abs(v0) + abs(v1) < 1e-300:
                        v0, v1 = 1.0, 0.0
                else:
                    v0 = l1 - c
                    v1 = b
                    if abs(v0) + abs(v1) < 1e-300:
                        v0, v1 = 0.0, 1.0
                vl = np.sqrt(v0 * v0 + v1 * v1)
                v0 /= vl
                v1 /= vl
                # M - I = sum_i (min(s_i, limit) / s_i - 1) v_i v_i^T
                k1 = limit / np.sqrt(l1) - 1.0
                k2 = 0.0
                if l2 > limit * limit:
                    k2 = limit / np.sqrt(l2) - 1.0
                # second eigenvector (-v1, v0)
                M00 = k1 * v0 * v0 + k2 * v1 * v1
                M01 = k1 * v0 * v1 - k2 * v0 * v1
                M11 = k1 * v1 * v1 + k2 * v0 * v0
                # Gauss-Seidel: the correction is applied at once, so the next
                # triangle sees it (serial, fixed order: deterministic)
                for k in range(3):
                    r0 = R[t, k, 0]
                    r1 = R[t, k, 1]
                    q0 = M00 * r0 + M01 * r1
                    q1 = M01 * r0 + M11 * r1
                    vi = F[t, k]
                    X[vi, 0] += F00 * q0 + F01 * q1
                    X[vi, 1] += F10 * q0 + F11 * q1
                    X[vi, 2] += F20 * q0 + F21 * q1
                    # the triangles at a moved vertex: those after t are looked
                    # at again in this pass, t and those before it in the next
                    for e in range(vt_ptr[vi], vt_ptr[vi + 1]):
                        u = vt_idx[e]
                        if u > t:
                            visit[u] = 1
                        else:
                            later[u] = 1
        if over == 0:
            break
        visit, later = later, visit  # visit is all zero after a pass
    return over


def vertex_corners(n, F):
    """Vertex -> triangle corners as CSR (``indptr``, ``corners``): corner
    ``3 t + k`` is vertex ``F[t, k]``; a vertex's corners in triangle
    order."""
    F = np.asarray(F, dtype=np.int64)
    order = np.argsort(F.ravel(), kind="stable")
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(ptr, F.ravel() + 1, 1)
    return np.cumsum(ptr), np.ascontiguousarray(order, dtype=np.int64)


def vertex_triangles(n, F):
    """Vertex -> triangle adjacency as CSR (``indptr``, ``indices``), the
    triangles of a vertex in increasing order."""
    ptr, corners = vertex_corners(n, F)
    return ptr, corners // 3


def strain_limit(X, F, Dinv, R, limit, passes, adjacency=None):
    """Strain limiting (in place): every triangle stretched beyond ``limit``
    (largest singular value of its deformation) is pulled back to it about
    its centroid, its directions kept, one triangle after the other
    (Gauss-Seidel, in triangle order), repeated up to ``passes`` times or
    until no triangle is over the limit.  Cloth is far stiffer beyond a few
    per cent of stretch than below (a biphasic response); this is that stiff
    branch (Provot 1995; Thomaszewski et al. 2009, "Continuum-based strain
    limiting").  Compression is left alone.

    The result is that of sweeping every triangle in every pass, but only the
    triangles that can be over the limit are looked at: those over it at the
    start (found in parallel), and in each pass those at a vertex that moved
    since they were last looked at; any other triangle's verdict cannot have
    changed.  Same bytes, a fraction of the work: on the 20k T-shirt a
    call of 10 passes takes 1.5 ms against 4.8 ms sweeping every triangle
    (about 1,000 of its 39k triangles are over the limit at the start).

    ``R``: :func:`rest_offsets`.  ``adjacency``: :func:`vertex_triangles`
    of ``F`` (made here when not given).  Returns the number of triangles
    over the limit at the start of the last pass.
    """
    if adjacency is None:
        adjacency = vertex_triangles(X.shape[0], F)
    visit = np.zeros(-(-F.shape[0] // 8) * 8, dtype=np.uint8)
    _over_limit(X, F, Dinv, limit, visit)
    return int(_limit_sweeps(X, F, Dinv, R, limit, passes, visit, adjacency[0], adjacency[1]))


def deformation_singular_values(X, F, Dinv):
    """Singular values (largest, smallest) of each triangle's 3x2 deformation
    gradient from rest to ``X``: the stretch and compression ratios.

    Returns
    -------
    smax, smin : (m,) float64
    """
    X = np.asarray(X, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    E = np.stack([X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]]], axis=2)  # (m,3,2)
    Fd = E @ Dinv
    C = np.einsum("tki,tkj->tij", Fd, Fd)
    tr = C[:, 0, 0] + C[:, 1, 1]
    det = C[:, 0, 0] * C[:, 1, 1] - C[:, 0, 1] ** 2
    disc = np.sqrt(np.maximum(tr * tr / 4 - det, 0.0))
    lmax = tr / 2 + disc
    lmin = np.maximum(tr / 2 - disc, 0.0)
    return np.sqrt(lmax), np.sqrt(lmin)
