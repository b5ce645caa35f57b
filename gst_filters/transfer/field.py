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
"""

from __future__ import annotations

import hashlib

import numpy as np
from scipy.spatial import cKDTree

from gst_filters.errors import BadModelError, BadParameterError
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.transfer.model import DeformationModel

__all__ = ["displacement_field", "mirror_symmetric", "style_trees"]

#: points per block of :func:`displacement_field` (its neighbour queries,
#: weights and fit: a block holds (points, neighbours, 5) float64 twice)
_FIELD_BLOCK = 8192
#: x -> -x (the left side of the body is at +x, docs/bodies.md)
_FLIP = np.array([-1.0, 1.0, 1.0])


def mirror_symmetric(V, F, *, tolerance: float, query: SurfaceQuery | None = None) -> bool:
    """Whether the closed surface (V, F) is mirror-symmetric about x = 0:
    the mean distance from its vertices mirrored (x -> -x) to it is at most
    ``tolerance`` (m); ``query`` a prepared query structure of it."""
    V = np.asarray(V, dtype=np.float64)
    q = query if query is not None else SurfaceQuery(V, F, what="body")
    return bool(q.distance(V * _FLIP).mean() <= tolerance)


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
    mirror : bool
        the samples' mirror images about x = 0 join them.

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
    P = np.asarray(P, dtype=np.float64).reshape(-1, 3)
    tau = _nonnegative(offset_scale, "the offset scale")
    ridge = _nonnegative(slope_ridge, "the slope ridge")
    mirror = bool(mirror)
    n_s = np.asarray(model.field_points).shape[0]
    if n_s == 0:
        raise BadModelError(f"model {model.source}: has no displacement-field samples")
    tree, Q = _field_tree(model, P, float(sigma), tau, offsets, sample_offsets, mirror)
    sw = _sample_weights(sample_weights, n_s, mirror)
    W, style = _style_columns(model, style_weights, P.shape[0], mirror)
    disp = np.asarray(model.field_displacements, dtype=np.float64)
    if mirror:
        disp = np.r_[disp, disp * _FLIP]
    fb = None if fallback is None else np.asarray(fallback, dtype=np.float64).reshape(-1, 3)
    k = int(min(neighbours, tree.n))
    out = np.empty((P.shape[0], 3))
    # block by block of points: every point's value depends on its own
    # neighbours only, so the blocks give the same numbers as one pass, and
    # the (points, neighbours) arrays stay a block's
    for a in range(0, P.shape[0], _FIELD_BLOCK):
        b = min(P.shape[0], a + _FIELD_BLOCK)
        fbb = None if fb is None else fb[a:b]
        out[a:b] = _block(tree, Q[a:b], k, float(sigma), ridge, disp, sw, None if W is None else W[a:b], style, fbb)
    return out


def _block(tree, Q, k: int, sigma: float, ridge: float, disp, sw, W, style, fallback) -> np.ndarray:
    """The field at the query points ``Q`` of one block (its neighbours,
    weights and fit; ``W`` the block's rows of the style weights)."""
    fb_w = 1e-3 if fallback is not None else 0.0
    dist, idx = tree.query(Q, k=k, workers=-1)
    dist, idx = dist.reshape(Q.shape[0], k), idx.reshape(Q.shape[0], k)
    w = np.exp(-0.5 * (dist / sigma) ** 2)
    if sw is not None:
        w = w * sw[idx]
    if W is not None:
        w = w * np.take_along_axis(W, style[idx], axis=1)
    if ridge > 0:
        return _local_linear(tree.data, Q, idx, w, disp, sigma, ridge, fallback, fb_w)
    return _kernel_mean(idx, w, disp, fallback, fb_w)


def _field_tree(model: DeformationModel, P, sigma: float, tau: float, offsets, sample_offsets, mirror: bool):
    """The KD-tree of the samples in the field's metric (place, and
    ``sigma / tau`` times the offset where ``tau`` > 0; mirrored samples
    appended), kept on the model, and the query points in that metric."""
    pts = np.asarray(model.field_points, dtype=np.float64)
    n_s = pts.shape[0]
    if mirror:
        pts = np.r_[pts, pts * _FLIP]
    # one tree per metric, kept on the model (a transfer to many bodies or
    # of many garments with one model builds it once)
    trees = vars(model).setdefault("_field_trees", {})
    if tau <= 0:
        key: tuple = (0.0, mirror)
        if key not in trees:
            trees[key] = cKDTree(pts)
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
    if mirror:
        so = np.r_[so, so]
    key = (kap, mirror, hashlib.sha1(so.tobytes()).hexdigest())
    if key not in trees:
        trees[key] = cKDTree(np.c_[pts, kap * so])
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
    W = np.asarray(style_weights, dtype=np.float64)
    if W.shape != (n_points, counts.shape[0]) or not (np.isfinite(W).all() and (W >= 0).all()):
        raise BadParameterError(
            f"displacement_field: style weights must be ({n_points}, {counts.shape[0]}) "
            "numbers >= 0 (one per point and style)"
        )
    style = np.repeat(np.arange(counts.shape[0]), counts)
    return W, (np.r_[style, style] if mirror else style)


def _kernel_mean(idx, w, disp, fallback, fb_w: float) -> np.ndarray:
    """The kernel-weighted mean of the neighbours' displacements (and the
    fallback with weight ``fb_w``)."""
    num = np.einsum("ik,ikc->ic", w, disp[idx])
    den = w.sum(axis=1)
    if fallback is not None:
        num += fb_w * fallback
        den = den + fb_w
    return num / np.maximum(den, 1e-300)[:, None]


def _local_linear(S, Q, idx, w, disp, sigma, ridge, fallback, fb_w):
    """The value at each query point ``Q`` (n, m) of the weighted affine fit
    to the displacements ``disp[idx]`` of its neighbours ``S[idx]`` (see
    :func:`displacement_field`); ``fallback`` a sample at the point itself
    with weight ``fb_w`` (or None)."""
    p = Q.shape[1] + 1
    diag = np.arange(1, p)
    X = np.empty(w.shape + (p,))
    X[..., 0] = 1.0
    X[..., 1:] = (S[idx] - Q[:, None, :]) / sigma
    Xw = X * w[..., None]
    Xt = Xw.transpose(0, 2, 1)
    M = Xt @ X
    rhs = Xt @ disp[idx]
    W = w.sum(axis=1) + fb_w
    if fallback is not None:
        M[:, 0, 0] += fb_w
        rhs[:, 0, :] += fb_w * fallback
    M[:, diag, diag] += ridge * W[:, None]
    # where every weight underflowed (no fallback): the value 0, as the
    # kernel mean gives there
    M[:, np.arange(p), np.arange(p)] += 1e-300
    return np.linalg.solve(M, rhs)[:, 0, :]


def style_trees(model: DeformationModel, kap: float, sample_offsets) -> list:
    """One KD-tree per training style over its field samples in the field's
    metric (place, and ``kap`` times the offset), kept on the model; None
    for a style without samples."""
    cache = vars(model).setdefault("_style_trees", {})
    so = np.asarray(sample_offsets, dtype=np.float64)
    key = (kap, hashlib.sha1(so.tobytes()).hexdigest())
    if key not in cache:
        pts = np.asarray(model.field_points, dtype=np.float64)
        ends = np.cumsum(np.asarray(model.field_counts, dtype=np.int64))
        out, a = [], 0
        for b in ends:
            X = np.c_[pts[a:b], kap * so[a:b]] if kap > 0 else pts[a:b]
            out.append(cKDTree(X) if b > a else None)
            a = b
        cache[key] = out
    return cache[key]
