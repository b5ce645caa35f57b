"""Body contact: cloth vertices and edge midpoints pushed out of the body.

:func:`project_body` pushes every vertex closer than the clearance to the
skin back out along the distance gradient (a line search where the
distance has a ridge, Coulomb friction on the substep's motion);
:func:`project_edges` does the same for the midpoints of the cloth's edges
(an edge straddling an arm with both ends outside).  :class:`BodyDistances`
keeps each point's distance between pushes, so that a point that cannot
have come within the clearance is not looked up again, with the same
result.  Every point is handled on its own (in parallel) and every sum is
made serially, so the bytes do not depend on the threads.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from gst_filters.drape.contact.body_sdf import BodySDF, sdf_point

__all__ = ["BodyDistances", "project_body", "project_edges"]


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
        d2, _a, _b, _c = sdf_point(px + step * nx, py + step * ny, pz + step * nz, grid, origin, h, far)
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
        d, gx, gy, gz = sdf_point(px, py, pz, grid, origin, h, far)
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
        d, gx, gy, gz = sdf_point(mx, my, mz, grid, origin, h, far)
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


def project_edges(
    X, E, sdf: BodySDF, clearance: float, passes: int = 2, pairs=None, known: BodyDistances | None = None
) -> int:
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
        _project_edges(
            X,
            np.ascontiguousarray(E, dtype=np.int64),
            pairs,
            sdf.grid,
            sdf.origin,
            sdf.spacing,
            sdf.margin,
            float(clearance),
            int(passes),
            kx,
            kd,
            float(sdf.lipschitz),
        )
    )


class BodyDistances:
    """The body distance last found at each cloth vertex, kept between
    :func:`project_body` calls: a vertex that was farther from the skin than
    the clearance and has not moved enough since to come within it (the
    distance changes by at most ``sdf.lipschitz`` per metre) needs no new
    lookup.  The same pushes as without it, bit for bit."""

    def __init__(self, n: int):
        self._sdf: BodySDF | None = None
        self._forget(n)

    def _forget(self, n: int) -> None:
        self.X = np.zeros((int(n), 3))
        self.d = np.full(int(n), np.nan)
        self.skipped = 0  # lookups saved (project_body)

    def arrays_for(self, sdf: BodySDF, n: int):
        """The kept positions and distances, forgotten when they were found
        on another body's distance (or for another number of points)."""
        if self._sdf is not sdf or len(self.d) != n:
            self._forget(n)
            self._sdf = sdf
        return self.X, self.d


def project_body(
    X,
    Xprev,
    sdf: BodySDF,
    clearance: float,
    friction: float = 0.0,
    apply_friction: bool = False,
    known: BodyDistances | None = None,
) -> int:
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
    ncontact, skipped = _project_body(
        X,
        Xprev,
        sdf.grid,
        sdf.origin,
        sdf.spacing,
        sdf.margin,
        float(clearance),
        float(friction),
        bool(apply_friction),
        kx,
        kd,
        float(sdf.lipschitz),
    )
    known.skipped += int(skipped)
    return int(ncontact)
