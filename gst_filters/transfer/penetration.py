"""Penetration resolution: push a garment out of a closed body (METHOD.md step 4).

Vertices closer than ``clearance`` to the body (or inside) are pushed out
along the outward normal at their closest body point by what they lack; the
push spreads to neighbouring vertices with a geometric falloff (``spread``
rings, factor ``falloff``), so a contact region lifts as a whole and folds
keep their shape.  A few rounds, then a last projection of any vertex still
inside onto ``closest point + clearance * normal``: no vertex ends inside
the body deeper than the float32 precision of the query.  Only the vertices
that a conservative grid bound (:meth:`.SurfaceQuery.candidates`) cannot
place outside the body and farther than the contact distance (``clearance +
1.1 mm``) are queried exactly: the others need no push.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from gst_filters.errors import BadParameterError
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.transfer.solver import neighbour_operator

__all__ = ["resolve_penetration", "contact_distance"]


def resolve_penetration(
    V,
    F,
    body: SurfaceQuery,
    *,
    clearance: float,
    rounds: int = 4,
    spread: int = 4,
    falloff: float = 0.7,
    neighbours=None,
    exact_far: bool = True,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Push a garment out of a body (module notes).

    Parameters
    ----------
    V : (n, 3) float, F : (m, 3) int
        the garment.
    body : SurfaceQuery
        the (closed) body.
    clearance : float >= 0
        wanted gap between garment and body.
    rounds : int
        push rounds before the final projection.
    spread, falloff
        the push reaches ``spread`` rings of neighbours, scaled by
        ``falloff`` per ring.
    neighbours : sparse (n, n), optional
        row-normalised adjacency (reused across bodies).
    exact_far : bool
        also query the signed distance of the vertices the grid bound left
        out (outside, farther than the contact distance ``clearance + 1.1
        mm``); False leaves NaN there (:meth:`GarmentTransfer.to_body` fills
        them only when the result's ``signed_distance`` is read).

    Returns
    -------
    V : (n, 3) float64
    sd : (n,) float64
        signed distance of the returned vertices to the body.
    info : dict
        ``moved`` (vertices displaced), ``projected`` (vertices that needed
        the final projection), ``max_push``, ``unqueried_bound`` (every
        vertex whose distance was not queried, NaN in ``sd`` without
        ``exact_far``, is at least this far outside; inf when none).
    """
    if clearance < 0 or not np.isfinite(clearance):
        raise BadParameterError(f"clearance must be >= 0, got {clearance!r}")
    V = np.array(V, dtype=np.float64)
    n = V.shape[0]
    A = neighbours if neighbours is not None else neighbour_operator(F, n)
    V, sd_all, lb, moved, max_push = _push_rounds(
        V, A, body, float(clearance), int(rounds), int(spread), float(falloff)
    )
    projected = _project_inside(V, sd_all, body, float(clearance))
    moved |= projected
    info = {"moved": int(moved.sum()), "projected": int(projected.sum()), "max_push": max_push}
    unknown = np.isnan(sd_all)
    # every vertex left unqueried is at least this far outside
    info["unqueried_bound"] = float(lb[unknown].min()) if unknown.any() else float("inf")
    if exact_far:
        far = np.flatnonzero(np.isnan(sd_all))
        if far.size:
            sd_all[far] = body.signed_distance(V[far])
    return V, sd_all, info


def _push_rounds(V, A, body: SurfaceQuery, clearance: float, rounds: int, spread: int, falloff: float):
    """The push rounds of :func:`resolve_penetration`, in place on ``V``:
    ``(V, sd, lb, moved, max_push)``, ``sd`` the signed distance where
    queried since the last move (NaN elsewhere), ``lb`` a lower bound of
    every vertex's signed distance."""
    n = V.shape[0]
    moved = np.zeros(n, dtype=bool)
    max_push = 0.0
    tol = 1e-6 * max(clearance, 1e-3)
    # the first round queries only the vertices that may be within the
    # contact distance of the body or inside it (a conservative grid bound,
    # SurfaceQuery.candidates); the others are outside, farther than
    # clearance, and need no push.  Later rounds query those that moved.
    contact = contact_distance(clearance)
    sd_all = np.full(n, np.nan)
    # lb: a lower bound of each vertex's signed distance (exact where
    # queried; the contact distance where the grid bound rules the vertex
    # out).  A vertex moved by p is at least lb - p from the body (the
    # distance is 1-Lipschitz), so a later round queries only the moved
    # vertices whose bound lets them need a push: the same pushes as
    # querying every moved vertex, with fewer queries.
    lb = np.full(n, contact)
    # (plus 1 um: the queries are float32, whose rounding of coordinates of
    # a few metres is a few 1e-7 m)
    skip = max(clearance - tol, 0.0) + 1e-6
    active = np.flatnonzero(body.candidates(V, contact))
    for _ in range(rounds):
        if active.size == 0:
            break
        sd, _, nrm = body.signed_distance(V[active], with_closest=True)
        sd_all[active] = sd
        lb[active] = sd
        need = clearance - sd
        hit = need > tol
        if not hit.any():
            break
        p = np.zeros(n)
        p[active[hit]] = need[hit]
        d = np.zeros((n, 3))
        d[active[hit]] = nrm[hit]
        _spread(A, p, d, spread, falloff)
        sel = np.flatnonzero(p > 0)
        V[sel] += p[sel, None] * d[sel]
        moved[sel] = True
        max_push = max(max_push, float(p.max()))
        sd_all[sel] = np.nan
        lb[sel] -= p[sel]
        active = sel[lb[sel] < skip]
    else:
        if active.size:
            sd_all[active] = body.signed_distance(V[active])
    return V, sd_all, lb, moved, max_push


def _project_inside(V, sd_all, body: SurfaceQuery, clearance: float) -> np.ndarray:
    """Project whatever is still inside onto its closest body point plus the
    clearance, in place on ``V`` and ``sd_all``; the projected vertices' mask."""
    projected = np.zeros(V.shape[0], dtype=bool)
    for _ in range(3):
        bad = np.flatnonzero(sd_all < 0)
        if bad.size == 0:
            break
        pts, nrm, _ = body.closest(V[bad])
        V[bad] = pts + max(clearance, 1e-4) * nrm
        projected[bad] = True
        sd_all[bad] = body.signed_distance(V[bad])
    return projected


_SPREAD_KERNEL = None


def _spread(A, p, d, rings: int, falloff: float):
    """The push's spread (:func:`resolve_penetration`), in place on ``p``
    (n,) and ``d`` (n, 3): ``rings`` times, every vertex takes
    ``p' = falloff * (A p)`` and the direction of ``A (d p)`` where ``p'``
    exceeds its own push.  A numba kernel that visits only the vertices
    within reach of a pushed one (the others stay 0), in the same order of
    operations as the sparse products over all vertices, so the same bits.
    ``A`` is the row-normalised adjacency (CSR, symmetric pattern)."""
    global _SPREAD_KERNEL
    if _SPREAD_KERNEL is None:
        from numba import njit

        @njit(cache=True)
        def kernel(indptr, indices, data, p, d, seeds, rings, falloff):  # pragma: no cover
            n = p.shape[0]
            mark = np.zeros(n, dtype=np.bool_)
            S = seeds.copy()
            rows = np.empty(n, dtype=np.int64)
            pn = np.empty(n)
            dn = np.empty((n, 3))
            for _ in range(rings):
                cnt = 0
                for v in S:
                    if not mark[v]:
                        mark[v] = True
                        rows[cnt] = v
                        cnt += 1
                    for jj in range(indptr[v], indptr[v + 1]):
                        u = indices[jj]
                        if not mark[u]:
                            mark[u] = True
                            rows[cnt] = u
                            cnt += 1
                for r in range(cnt):
                    i = rows[r]
                    acc = 0.0
                    x0 = 0.0
                    x1 = 0.0
                    x2 = 0.0
                    for jj in range(indptr[i], indptr[i + 1]):
                        j = indices[jj]
                        a = data[jj]
                        pj = p[j]
                        acc += a * pj
                        x0 += a * (d[j, 0] * pj)
                        x1 += a * (d[j, 1] * pj)
                        x2 += a * (d[j, 2] * pj)
                    pn[r] = falloff * acc
                    dn[r, 0] = x0
                    dn[r, 1] = x1
                    dn[r, 2] = x2
                k = 0
                for r in range(cnt):
                    i = rows[r]
                    mark[i] = False
                    if pn[r] > p[i]:
                        nd = np.sqrt(dn[r, 0] * dn[r, 0] + dn[r, 1] * dn[r, 1] + dn[r, 2] * dn[r, 2])
                        if nd > 0:
                            p[i] = pn[r]
                            d[i, 0] = dn[r, 0] / nd
                            d[i, 1] = dn[r, 1] / nd
                            d[i, 2] = dn[r, 2] / nd
                    if p[i] > 0:
                        rows[k] = i
                        k += 1
                S = rows[:k].copy()

        _SPREAD_KERNEL = kernel
    A = A.tocsr() if not sp.isspmatrix_csr(A) else A
    _SPREAD_KERNEL(
        A.indptr.astype(np.int64),
        A.indices.astype(np.int64),
        np.asarray(A.data, dtype=np.float64),
        p,
        d,
        np.flatnonzero(p > 0),
        int(rings),
        float(falloff),
    )


def contact_distance(clearance: float) -> float:
    """Distance within which :func:`resolve_penetration` queries exactly."""
    return clearance + max(1e-6 * max(clearance, 1e-3), 1e-4) + 1e-3
