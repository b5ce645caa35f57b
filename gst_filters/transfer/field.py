"""Mode ``field``: the learned displacement field of the training drapes.

A deformation model keeps, for every training style, its standard drape's
vertices (the field's *samples*) and their displacement to the style's
target drape.  :func:`displacement_field` evaluates a kernel-weighted,
locally linear fit of those displacements at any points on the standard
body's side (docs/method.md, "Mode field"); the transfer moves the
garment's anchors by it.

``phi(x) = sum_i w_i d_i / sum_i w_i`` over the ``neighbours`` nearest
samples (``model.field_points``: every training style's standard-drape
vertices; ``d_i`` their displacement to the target drape), with
Gaussian weights ``w_i = exp(-|x - a_i|^2 / (2 sigma^2))``: how the
training garments' cloth at that place moved from the standard to the
target body, averaged over styles.  With ``offset_scale`` tau > 0 the
weights are ``exp(-|x - a_i|^2 / (2 sigma^2) - (o(x) - o_i)^2 / (2
tau^2))``, ``offsets`` o(x) of ``P`` and ``sample_offsets`` o_i (default
``model.field_offsets``) the distances to the standard body: cloth
that hangs as far off the skin as the new garment's counts as near (a
tight hem moves with the hip, a loose one less), and the neighbours are
the nearest in that metric.  ``fallback`` (k, 3) enters with weight
1e-3 (where no sample is within ~3.7 sigma it takes over; the transfer
passes the body displacement there).

``slope_ridge`` R > 0 makes it a local-linear fit: with ``z_i`` the
sample's place relative to x in that metric, divided by sigma (3-d, or
4-d with the offset ``(sigma / tau) (o_i - o(x))``), ``d_i ~ c + B z_i``
is fitted by weighted least squares with ``R * sum_i w_i * |B|_F^2``
added, and ``phi(x) = c``.  Where the samples lie to one side of x (at
a garment's edge, or where the new garment hangs farther off the skin
than the others) the kernel mean is biased towards them; the affine fit
follows the trend instead.  R -> infinity is the kernel mean.

``sample_weights`` (N,) >= 0 multiply each sample's weight, and
``style_weights`` (len(P), k: per point and training style) >= 0 the
weight of each sample of style i at point p by ``style_weights[p, i]``
(needs ``model.field_counts``; the transfer passes the styles' likeness
to the new garment around each vertex,
:meth:`~gst_filters.transfer.garment.GarmentTransfer.style_weights`);
the neighbours stay the nearest in place (and offset).

``mirror``: every sample's mirror image about x = 0 (the point and its
displacement with x negated, the same offset, style and weight) is a
sample too; for bodies that are both mirror-symmetric (the transfer
checks, :meth:`~gst_filters.transfer.garment.GarmentTransfer.mirror_ok`).

``cell`` > 0 (with the local-linear fit): the fit is made at one point
per cube of that side in the field's metric (place, and the offset scaled
by sigma / tau), and every other point takes the fit of its nearest such
point, extended to it by the fit's slopes, ``c + B z``.  The field is
smooth at the kernel's width, and the transfer keeps the detail shorter
than its anchor length (1 cm or more) from the garment itself, so the
anchors need the field's trend, not its value at every vertex.

The field is linear in the samples' displacements and the fallback:
:func:`field_operator` holds the neighbours and the fit's weights at the
points, and :meth:`FieldOperator.apply` reads the displacements, so that
models with the same samples (the same training garments on the standard
body, other target bodies) share the queries and the fits.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from scipy.spatial import cKDTree

from gst_filters.errors import BadModelError, BadParameterError
from gst_filters.geometry.correspondence import TREE_OPTIONS
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.geometry.grid_search import PointGrid
from gst_filters.geometry.mesh import cube_representatives
from gst_filters.transfer.model import DeformationModel

__all__ = [
    "FieldOperator",
    "displacement_field",
    "field_operator",
    "mirror_symmetric",
    "parent_view",
    "samples_key",
    "style_grid",
]

#: points per block of :func:`field_operator` (its neighbour queries and
#: fits: a block holds (points, neighbours, 5) float64 twice)
_FIELD_BLOCK = 8192
#: the vertices whose mirror images test a body's symmetry: every 8th
_MIRROR_STRIDE = 8
#: the fallback's weight beside the samples' (it takes over where no sample
#: is within ~3.7 kernel widths)
_FALLBACK_WEIGHT = 1e-3
#: x -> -x (the left side of the body is at +x, docs/bodies.md)
_FLIP = np.array([-1.0, 1.0, 1.0])


def mirror_symmetric(V, F, *, tolerance: float, query: SurfaceQuery | None = None) -> bool:
    """Whether the closed surface (V, F) is mirror-symmetric about x = 0:
    the mean distance from its vertices mirrored (x -> -x) to it is at most
    ``tolerance`` (m), the mean taken over every ``_MIRROR_STRIDE``-th vertex
    (a body's vertices are spread over all of it); ``query`` a prepared
    query structure of it."""
    V = np.asarray(V, dtype=np.float64)
    q = query if query is not None else SurfaceQuery(V, F, what="body")
    return bool(q.distance(V[::_MIRROR_STRIDE] * _FLIP).mean() <= tolerance)


def _nonnegative(x, what: str) -> float:
    try:
        a = float(x)
    except (TypeError, ValueError):
        a = float("nan")
    if not (np.isfinite(a) and a >= 0):
        raise BadParameterError(f"displacement_field: {what} must be a number >= 0, got {x!r}")
    return a


def displacement_field(
    model: DeformationModel,
    P,
    *,
    fallback=None,
    sigma: float = 0.03,
    neighbours: int = 64,
    offsets=None,
    sample_offsets=None,
    offset_scale: float = 0.0,
    slope_ridge: float = 0.0,
    sample_weights=None,
    style_weights=None,
    mirror: bool = False,
    cell: float = 0.0,
) -> np.ndarray:
    """The learned displacement at points ``P`` on the standard body's side
    (mode ``field``; the module notes give the kernel and the fit).

    Parameters
    ----------
    model : DeformationModel
        its ``field_points``, ``field_displacements`` (N, 3), ``field_offsets``
        (N,) and ``field_counts`` (k,) are the samples.
    P : (n, 3) float
    fallback : (n, 3) float, optional
        a sample at each point with weight 1e-3 (the transfer passes the
        body displacement).
    sigma : float
        the kernel's Gaussian width in space (m).
    neighbours : int
        the nearest samples each point's value is fitted from.
    offsets : (n,) float, optional
        the points' distances to the standard body (with ``offset_scale`` > 0).
    sample_offsets : (N,) float, optional
        the samples' (default ``model.field_offsets``).
    offset_scale : float >= 0
        the kernel's width in the offset (0: space alone).
    slope_ridge : float >= 0
        the local-linear fit's ridge (0: the kernel mean).
    sample_weights : (N,) float >= 0, optional
    style_weights : (n, k) float >= 0, optional
        or ``(rows, index)``: point p's weights ``rows[index[p]]``.
    mirror : bool
        the samples' mirror images about x = 0 join them.
    cell : float >= 0
        with the local-linear fit: the fit made at one point per cube of
        this side in the field's metric only, each point taking the fit of
        its nearest such point there, extended to it by the fit's slopes
        (0: the fit at every point; module notes).

    Returns
    -------
    (n, 3) float64

    Raises
    ------
    BadModelError
        the model has no samples.
    BadParameterError
        a scale < 0, or weights or offsets of the wrong shape.
    """
    return field_operator(
        model,
        P,
        with_fallback=fallback is not None,
        sigma=sigma,
        neighbours=neighbours,
        offsets=offsets,
        sample_offsets=sample_offsets,
        offset_scale=offset_scale,
        slope_ridge=slope_ridge,
        sample_weights=sample_weights,
        style_weights=style_weights,
        mirror=mirror,
        cell=cell,
    ).apply(model.field_displacements, fallback)


@dataclass(frozen=True)
class FieldOperator:
    """The field at fixed points as a linear map of the samples'
    displacements and the fallback (:func:`field_operator`): what the
    neighbour queries, weights and fits of :func:`displacement_field` give
    before any displacement is read, so that models with the same samples
    and other displacements (other target bodies) reuse it.

    Attributes
    ----------
    idx : (r, k) int64
        each fitted point's neighbours among the samples (mirror images
        after the samples; the model's parent's where ``keep`` is given).
    G : (r, q, k) float64, g : (r, q) float64
        the fit's first ``q`` coefficients (the value; with ``near`` the
        slopes too) as weights of the neighbours' displacements and of the
        fallback.
    points : (r,) int64 or None
        the fitted points among the points (None: all of them).
    near : (n,) int64 or None, z : (n, q - 1) float64 or None
        each point's nearest fitted point (an index into ``points``) and its
        place relative to it in units of the kernel width.
    keep : (N_parent,) bool or None
        the samples of the parent that the model keeps (see :func:`parent_view`).
    mirror : bool
    """

    idx: np.ndarray
    G: np.ndarray
    g: np.ndarray
    points: np.ndarray | None
    near: np.ndarray | None
    z: np.ndarray | None
    keep: np.ndarray | None
    mirror: bool

    @property
    def nbytes(self) -> int:
        return sum(int(a.nbytes) for a in (self.idx, self.G, self.g, self.near, self.z) if a is not None)

    def apply(self, displacements, fallback=None) -> np.ndarray:
        """The field (n, 3) for the samples' ``displacements`` (N, 3) (the
        model's own samples, in its order) and the ``fallback`` (n, 3) (None
        where the operator was made without one)."""
        d = np.asarray(displacements, dtype=np.float64).reshape(-1, 3)
        if self.keep is not None:
            full = np.zeros((self.keep.shape[0], 3))
            full[self.keep] = d
            d = full
        if self.mirror:
            d = np.r_[d, d * _FLIP]
        n_fit = self.idx.shape[0]
        fb = np.zeros((0, 3)) if fallback is None else np.asarray(fallback, dtype=np.float64).reshape(-1, 3)
        if fb.shape[0] and self.points is not None:
            fb = fb[self.points]
        if fb.shape[0] not in (0, n_fit):
            raise BadParameterError(f"displacement_field: {fb.shape[0]} fallback values for {n_fit} points")
        coef = _apply_rows(self.idx, self.G, self.g, np.ascontiguousarray(d), np.ascontiguousarray(fb))
        if self.near is None:
            return coef[:, 0, :]
        assert self.z is not None
        return _taylor(coef, self.near, self.z)


def field_operator(
    model: DeformationModel,
    P,
    *,
    with_fallback: bool = False,
    sigma: float = 0.03,
    neighbours: int = 64,
    offsets=None,
    sample_offsets=None,
    offset_scale: float = 0.0,
    slope_ridge: float = 0.0,
    sample_weights=None,
    style_weights=None,
    mirror: bool = False,
    cell: float = 0.0,
) -> FieldOperator:
    """:func:`displacement_field` at the points ``P`` as a
    :class:`FieldOperator` (the same arguments; ``with_fallback``: whether
    a fallback will be given)."""
    P = np.asarray(P, dtype=np.float64).reshape(-1, 3)
    tau = _nonnegative(offset_scale, "the offset scale")
    ridge = _nonnegative(slope_ridge, "the slope ridge")
    cell = _nonnegative(cell, "the cell")
    mirror = bool(mirror)
    n_s = np.asarray(model.field_points).shape[0]
    if n_s == 0:
        raise BadModelError(f"model {model.source}: has no displacement-field samples")
    W, style = _style_columns(model, style_weights, P.shape[0], mirror)
    k = int(min(neighbours, n_s * (2 if mirror else 1)))
    view = parent_view(model) if sample_offsets is None and sample_weights is None else None
    keep = None
    if view is None:
        tree, Q = _field_tree(model, P, float(sigma), tau, offsets, sample_offsets, mirror)
        sw = _sample_weights(sample_weights, n_s, mirror)
    else:
        # the samples of the model this one was made from, those left out
        # never chosen: the same neighbours as a structure of its own
        src, keep, _ = view
        tree, Q = _field_tree(src, P, float(sigma), tau, offsets, None, mirror)
        sw = None
        if style is not None:
            full = np.zeros(keep.shape[0], dtype=np.int64)
            full[keep] = style[: int(keep.sum())]
            style = np.r_[full, full] if mirror else full
    keep_q = None if keep is None else (np.r_[keep, keep] if mirror else keep)
    fit = (tree, k, float(sigma), ridge, sw, style, keep_q, bool(with_fallback))
    points = cube_representatives(Q, cell) if cell > 0 and ridge > 0 else None
    if points is not None and points.shape[0] == P.shape[0]:
        points = None
    if points is None:
        idx, G, g = _rows(fit, Q, _weights_at(W), 1)
        return FieldOperator(idx, G, g, None, None, None, keep, mirror)
    idx, G, g = _rows(fit, Q[points], _weights_at(W, points), Q.shape[1] + 1)
    _, near = cKDTree(Q[points], **TREE_OPTIONS).query(Q, k=1, workers=-1)
    z = (Q - Q[points][near]) / float(sigma)
    return FieldOperator(idx, G, g, points, np.asarray(near, dtype=np.int64), z, keep, mirror)


def _rows(fit, Q, W, q: int):
    """``(idx, G, g)`` of :class:`FieldOperator` at the query points ``Q``,
    block by block: every point's rows depend on its own neighbours only,
    so the blocks give the same numbers as one pass, and a block's arrays
    stay small."""
    tree, k, sigma, ridge, sw, style, keep, with_fb = fit
    n = Q.shape[0]
    q = q if ridge > 0 else 1
    idx = np.empty((n, k), dtype=np.int64)
    G = np.empty((n, q, k))
    g = np.empty((n, q))
    fb_w = _FALLBACK_WEIGHT if with_fb else 0.0
    empty = np.zeros((0, 0))
    for a in range(0, n, _FIELD_BLOCK):
        b = min(n, a + _FIELD_BLOCK)
        dist, ib = _neighbours(tree, Q[a:b], k, keep)
        idx[a:b] = ib
        G[a:b], g[a:b] = _fit_rows(
            tree.data,
            np.ascontiguousarray(Q[a:b], dtype=np.float64),
            np.ascontiguousarray(ib, dtype=np.int64),
            np.ascontiguousarray(dist, dtype=np.float64),
            np.zeros(0) if sw is None else sw,
            empty if W is None else np.ascontiguousarray(W[a:b], dtype=np.float64),
            np.zeros(0, dtype=np.int64) if style is None else style,
            float(sigma),
            float(ridge),
            float(fb_w),
            q,
        )
    return idx, G, g


def _neighbours(tree, Q, k: int, keep):
    """``(dist, idx)`` (n, k): the ``k`` nearest samples of ``tree`` to each
    point of ``Q`` among those ``keep`` marks (all where None), nearest
    first."""
    if keep is None:
        dist, idx = tree.query(Q, k=k, workers=-1)
        return dist.reshape(Q.shape[0], k), idx.reshape(Q.shape[0], k)
    dist = np.empty((Q.shape[0], k))
    idx = np.empty((Q.shape[0], k), dtype=np.int64)
    todo = np.arange(Q.shape[0])
    kq = min(tree.n, 2 * k)
    while todo.size:
        d, i = tree.query(Q[todo], k=kq, workers=-1)
        d, i = d.reshape(todo.size, kq), i.reshape(todo.size, kq)
        ok = keep[np.minimum(i, tree.n - 1)] & (i < tree.n)
        enough = ok.sum(axis=1) >= k
        if kq == tree.n:
            enough[:] = True  # (every sample kept is among them)
        # the first k kept of each row, in the order of the query (nearest first)
        pos = np.argsort(~ok[enough], axis=1, kind="stable")[:, :k]
        dist[todo[enough]] = np.take_along_axis(d[enough], pos, axis=1)
        idx[todo[enough]] = np.take_along_axis(i[enough], pos, axis=1)
        todo = todo[~enough]
        kq = min(tree.n, 4 * kq)
    return dist, idx


def _field_tree(model: DeformationModel, P, sigma: float, tau: float, offsets, sample_offsets, mirror: bool):
    """The KD-tree of the samples in the field's metric (place, and
    ``sigma / tau`` times the offset where ``tau`` > 0; mirrored samples
    appended), kept on the model, and the query points in that metric."""
    pts = np.asarray(model.field_points, dtype=np.float64)
    n_s = pts.shape[0]

    def places():
        return np.r_[pts, pts * _FLIP] if mirror else pts

    # one tree per metric, kept on the model (a transfer to many bodies or
    # of many garments with one model builds it once)
    trees = vars(model).setdefault("_field_trees", {})
    if tau <= 0:
        key: tuple = (0.0, mirror)
        if key not in trees:
            trees[key] = cKDTree(places(), **TREE_OPTIONS)
        return trees[key], P
    so = np.asarray(model.field_offsets if sample_offsets is None else sample_offsets, dtype=np.float64)
    if offsets is None or so.shape != (n_s,):
        raise BadParameterError(
            f"displacement_field: an offset scale needs the offsets of the points and of the model's {n_s} samples"
        )
    o = np.asarray(offsets, dtype=np.float64).reshape(-1)
    if o.shape[0] != P.shape[0]:
        raise BadParameterError(f"displacement_field: {o.shape[0]} offsets for {P.shape[0]} points")
    kap = sigma / tau
    # the model's own offsets by name (hashing its 10^5-10^6 of them on every
    # call costs more than the rest of this), other offsets by their hash
    tag = "model" if sample_offsets is None else hashlib.sha1(so.tobytes()).hexdigest()
    key = (kap, mirror, tag)
    if key not in trees:
        sm = np.r_[so, so] if mirror else so
        trees[key] = cKDTree(np.c_[places(), kap * sm], **TREE_OPTIONS)
    return trees[key], np.c_[P, kap * o]


def _sample_weights(sample_weights, n_s: int, mirror: bool):
    """The samples' own weights (N,) checked (mirrored ones appended), or None."""
    if sample_weights is None:
        return None
    sw = np.asarray(sample_weights, dtype=np.float64).reshape(-1)
    if sw.shape[0] != n_s or not (np.isfinite(sw).all() and (sw >= 0).all()):
        raise BadParameterError(f"displacement_field: sample weights must be {n_s} numbers >= 0")
    return np.r_[sw, sw] if mirror else sw


def _style_columns(model: DeformationModel, style_weights, n_points: int, mirror: bool):
    """``(W, style)``: the per-point, per-style weights checked, and each
    sample's style index (mirrored ones appended); ``(None, None)`` without
    style weights."""
    if style_weights is None:
        return None, None
    counts = getattr(model, "field_counts", None)
    if counts is None:
        raise BadParameterError("displacement_field: style weights need a model with the samples' count per style")
    counts = np.asarray(counts, dtype=np.int64)
    bad = BadParameterError(
        f"displacement_field: style weights must be ({n_points}, {counts.shape[0]}) "
        "numbers >= 0 (one per point and style)"
    )
    if isinstance(style_weights, tuple):  # (rows, index): point p's weights rows[index[p]]
        rows = np.asarray(style_weights[0], dtype=np.float64)
        index = np.asarray(style_weights[1])
        if rows.ndim != 2 or index.shape != (n_points,) or index.dtype.kind not in "iu":
            raise bad
        if index.size and (index.min() < 0 or index.max() >= rows.shape[0]):
            raise bad
        W: tuple | np.ndarray = (rows, index.astype(np.int64))
    else:
        rows = W = np.asarray(style_weights, dtype=np.float64)
        if W.shape[0] != n_points:
            raise bad
    if rows.ndim != 2 or rows.shape[1] != counts.shape[0] or not (np.isfinite(rows).all() and (rows >= 0).all()):
        raise bad
    style = np.repeat(np.arange(counts.shape[0]), counts)
    return W, (np.r_[style, style] if mirror else style)


def _weights_at(W, sel=None):
    """The style weights of the points ``sel`` (all: None) of what
    :func:`_style_columns` checked; None without style weights."""
    if W is None:
        return None
    if isinstance(W, tuple):
        rows, index = W
        return rows[index if sel is None else index[sel]]
    return W if sel is None else W[sel]


@njit(cache=True, parallel=True)
def _fit_rows(S, Q, idx, dist, sw, W, style, sigma, ridge, fb_w, q):  # pragma: no cover (numba)
    """The first ``q`` coefficients of the fit at each query point ``Q``
    (n, m) to its neighbours ``S[idx]`` at the distances ``dist`` (see
    :func:`displacement_field`) as weights of their displacements ``G``
    (n, q, k) and of the fallback ``g`` (n, q), the value first: the
    kernel mean where ``ridge`` is 0 (``q`` 1), else the weighted affine
    fit.  ``sw`` (N,), ``W`` (n, styles) with ``style`` (N,): empty where
    absent; ``fb_w`` the fallback's weight (0: none)."""
    n, k = idx.shape
    m = Q.shape[1]
    p = m + 1 if ridge > 0 else 1
    G = np.empty((n, q, k))
    g = np.empty((n, q))
    for i in prange(n):
        w = np.empty(k)
        X = np.empty((k, p))
        wsum = 0.0
        for j in range(k):
            s = idx[i, j]
            wj = np.exp(-0.5 * (dist[i, j] / sigma) ** 2)
            if sw.shape[0] > 0:
                wj *= sw[s]
            if W.shape[0] > 0:
                wj *= W[i, style[s]]
            w[j] = wj
            wsum += wj
            X[j, 0] = 1.0
            for a in range(m if p > 1 else 0):
                X[j, a + 1] = (S[s, a] - Q[i, a]) / sigma
        if p == 1:
            den = max(wsum + fb_w, 1e-300)
            for j in range(k):
                G[i, 0, j] = w[j] / den
            g[i, 0] = fb_w / den
            continue
        # normal equations M c = X^T W d + e0 fb_w f, solved for the
        # right-hand sides X^T W (one column a neighbour) and e0 fb_w
        M = np.zeros((p, p))
        R = np.zeros((p, k + 1))
        for j in range(k):
            for a in range(p):
                wa = w[j] * X[j, a]
                R[a, j] = wa
                for b in range(a, p):
                    M[a, b] += wa * X[j, b]
        M[0, 0] += fb_w
        R[0, k] = fb_w
        for a in range(1, p):
            M[a, a] += ridge * (wsum + fb_w)
        # where every weight underflowed (no fallback): the value 0, as the
        # kernel mean gives there
        for a in range(p):
            M[a, a] += 1e-300
            for b in range(a):
                M[a, b] = M[b, a]
        C = _solve_small(M, R)
        for a in range(q):
            for j in range(k):
                G[i, a, j] = C[a, j]
            g[i, a] = C[a, k]
    return G, g


@njit(cache=True, parallel=True)
def _apply_rows(idx, G, g, d, fb):  # pragma: no cover (numba)
    """``coef[i, a] = sum_j G[i, a, j] d[idx[i, j]] + g[i, a] fb[i]`` (fb
    empty: no fallback), (n, q, 3)."""
    n, q, k = G.shape
    out = np.zeros((n, q, 3))
    for i in prange(n):
        for a in range(q):
            for j in range(k):
                s = idx[i, j]
                c = G[i, a, j]
                for r in range(3):
                    out[i, a, r] += c * d[s, r]
            if fb.shape[0] > 0:
                for r in range(3):
                    out[i, a, r] += g[i, a] * fb[i, r]
    return out


@njit(cache=True, parallel=True)
def _taylor(coef, near, z):  # pragma: no cover (numba)
    """Each point's nearest fit extended by its slopes: ``coef[near, 0] +
    z . coef[near, 1:]``, (n, 3)."""
    n = near.shape[0]
    m = z.shape[1]
    out = np.empty((n, 3))
    for i in prange(n):
        c = near[i]
        for r in range(3):
            v = coef[c, 0, r]
            for a in range(m):
                v += z[i, a] * coef[c, a + 1, r]
            out[i, r] = v
    return out


@njit(cache=True, inline="always")
def _solve_small(M, R):  # pragma: no cover (numba)
    """``M^-1 R`` for a small square ``M`` by Gaussian elimination with
    partial pivoting (``M`` and ``R`` overwritten)."""
    p = M.shape[0]
    for c in range(p):
        piv = c
        for r in range(c + 1, p):
            if abs(M[r, c]) > abs(M[piv, c]):
                piv = r
        if piv != c:
            for j in range(p):
                M[c, j], M[piv, j] = M[piv, j], M[c, j]
            for j in range(R.shape[1]):
                R[c, j], R[piv, j] = R[piv, j], R[c, j]
        for r in range(c + 1, p):
            f = M[r, c] / M[c, c]
            if f != 0.0:
                for j in range(c, p):
                    M[r, j] -= f * M[c, j]
                for j in range(R.shape[1]):
                    R[r, j] -= f * R[c, j]
    X = np.empty_like(R)
    for c in range(p - 1, -1, -1):
        for j in range(R.shape[1]):
            v = R[c, j]
            for r in range(c + 1, p):
                v -= M[c, r] * X[r, j]
            X[c, j] = v / M[c, c]
    return X


def samples_key(model: DeformationModel) -> str:
    """A hash of what the field's queries, fits and likeness read of a
    model: its samples (places, offsets, count per style), the training
    styles' features and the regions and coverage threshold they are
    measured with (not the displacements); kept on the model."""
    got = vars(model).get("_samples_key")
    if got is None:
        h = hashlib.sha1()
        for name in ("field_points", "field_offsets", "field_counts", "train_features", "region_edges"):
            a = getattr(model, name, None)
            h.update(name.encode() + (b"-" if a is None else np.ascontiguousarray(a).tobytes()))
        params = getattr(model, "params", None) or {}
        h.update(repr(params.get("max_distance")).encode())
        got = vars(model)["_samples_key"] = h.hexdigest()
    return got


def parent_view(model: DeformationModel):
    """``(parent, samples, styles)`` for a model made from ``parent`` by
    leaving styles out (:func:`~gst_filters.transfer.tuning.without_styles`):
    which of the parent's samples (N,) and styles (k,) it keeps, bool; None
    for any other model.  Its field samples are the parent's kept ones, in
    their order, so the parent's query structures serve it."""
    return vars(model).get("_field_parent")


def style_grid(model: DeformationModel, kap: float, sample_offsets, cell: float):
    """``(grid, style, n_styles, columns)``: a :class:`~gst_filters.geometry.grid_search.PointGrid`
    of cell ``cell`` over the model's field samples in the field's metric
    (place, and ``kap`` times the offset ``sample_offsets``; None without
    samples), each sample's style index (N,), the styles of the grid's
    model, and those of them this model has, in its order (None: all);
    kept on the model.  A model made by
    leaving styles out (:func:`parent_view`) with its parent's offsets uses
    its parent's grid."""
    own = sample_offsets is model.field_offsets
    so = np.asarray(sample_offsets, dtype=np.float64)
    view = parent_view(model)
    if view is not None and (own or np.array_equal(so, np.asarray(model.field_offsets, dtype=np.float64))):
        parent, _, styles = view
        grid, style, n, _ = style_grid(parent, kap, parent.field_offsets, cell)
        return grid, style, n, np.flatnonzero(styles)
    cache = vars(model).setdefault("_style_grids", {})
    # the model's own offsets by name (no hash of 10^5-10^6 of them a call)
    key = (kap, float(cell), "model" if own else hashlib.sha1(so.tobytes()).hexdigest())
    if key not in cache:
        pts = np.asarray(model.field_points, dtype=np.float64)
        counts = np.asarray(model.field_counts, dtype=np.int64)
        X = np.c_[pts, kap * so] if kap > 0 else pts
        grid = PointGrid(X, cell) if X.shape[0] else None
        cache[key] = (grid, np.repeat(np.arange(counts.shape[0]), counts), int(counts.shape[0]))
    grid, style, n = cache[key]
    return grid, style, n, None
