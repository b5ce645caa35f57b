"""Mode ``field``: how alike each training style is to the new garment.

The field weighs each training style's samples by its likeness to the
garment, around each of the garment's vertices (docs/method.md, "Styles
like the garment"):

* the *miss* of style i at a garment point p is ``c_i(p) = min(1, d^2 /
  sigma^2)``, d the distance from p to the style's nearest sample in the
  field's metric (place, and the offset from the skin scaled by sigma /
  tau): 0 where the style has cloth there, as far off the skin, 1 where it
  has none within sigma (:func:`style_misses`, at one garment point per
  cube of ``cell``);
* ``D_i(p)``, its Gaussian average over the points within the radius R
  (standard deviation R / 2; R = 0: the mean over the whole garment), and
  the weight ``exp(-(D_i(p) - min_j D_j(p)) / h)``, h the style scale:
  around every point the likest style weighs 1 (:func:`likeness_weights`);
* optionally times the likeness in looseness (:func:`looseness_log`): the
  mean distance of the cloth off the body per height band, against each
  style's, in units of the styles' spread there.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from scipy.spatial import cKDTree

from gst_filters.transfer.field import style_grid
from gst_filters.transfer.learn import field_sample_indices
from gst_filters.transfer.model import DeformationModel

__all__ = ["looseness_log", "style_misses", "likeness_rows", "likeness_weights"]


def looseness_log(train_features, garment_features, scale: float) -> np.ndarray:
    """The log of each training style's likeness to the garment in looseness,
    (k,): ``-d_i^2 / (2 s^2)``, ``d_i^2`` the mean over the height bands
    where both the garment and style i have cloth of ``((l_g - l_i) /
    spread)^2``, ``l`` the band's looseness (the first half of
    :func:`~gst_filters.transfer.learn.garment_features`) and ``spread`` its
    standard deviation over the styles with cloth there; 0 where they share
    no band (or a band's spread is 0), and for ``scale`` 0."""
    FI = np.asarray(train_features, dtype=np.float64)
    k = FI.shape[0]
    if scale == 0 or k == 0:
        return np.zeros(k)
    nr = FI.shape[1] // 2
    L = FI[:, :nr]
    g = np.asarray(garment_features, dtype=np.float64)[:nr]
    has = L > 0
    spread = np.array([L[has[:, j], j].std() if has[:, j].sum() > 1 else 0.0 for j in range(nr)])
    use = has & (g > 0)[None, :] & (spread > 0)[None, :]
    z2 = np.where(use, ((L - g[None, :]) / np.where(spread > 0, spread, 1.0)[None, :]) ** 2, 0.0)
    n = use.sum(axis=1)
    d2 = np.where(n > 0, z2.sum(axis=1) / np.maximum(n, 1), 0.0)
    return -0.5 * d2 / scale**2


def style_misses(
    model: DeformationModel, V, F, offsets, sample_offsets, *, sigma: float, kap: float, cell: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(sub, C)``: the garment points at which the likeness is measured
    (indices into ``V``, one per cube of ``cell``) and each style's miss
    there, (len(sub), k) in [0, 1] (module notes); ``kap`` = sigma / tau
    (0: place alone)."""
    sub = field_sample_indices(V, F, cell=cell)
    Pq = np.c_[V[sub], kap * offsets[sub]] if kap > 0 else V[sub]
    grid, style, n_styles, columns = style_grid(model, kap, sample_offsets, sigma)
    # farther than sigma is a miss of 1 (inf here)
    if grid is None:
        d = np.full((sub.shape[0], n_styles), np.inf)
    else:
        d = grid.nearest_by_group(Pq, style, n_styles, sigma)
    if columns is not None:
        d = d[:, columns]
    C = np.minimum(1.0, (d / sigma) ** 2)
    return sub, C


def _times_likeness(W, D, h, log_like):
    """Style weights ``W = exp(-(D - min D) / h)`` (rows) times the
    likeness ``exp(log_like)``, each row divided by its largest; a row
    whose products all underflow to 0 is computed in the exponent."""
    W = W * np.exp(log_like)[None, :]
    m = W.max(axis=1, keepdims=True)
    bad = ~(m[:, 0] > 0)
    if bad.any():
        E = -(D[bad] - D[bad].min(axis=1, keepdims=True)) / h + log_like[None, :]
        W[bad] = np.exp(E - E.max(axis=1, keepdims=True))
        m[bad] = 1.0
    return W / m


def likeness_weights(V, sub, C, *, style_scale: float, style_radius: float, log_like: np.ndarray | None) -> np.ndarray:
    """Each style's weight around each garment vertex, (len(V), k), from the
    misses ``C`` at the points ``sub`` (:func:`style_misses`; module notes):
    each vertex takes its nearest point's weights; ``log_like``: the
    looseness likeness (:func:`looseness_log`) or None."""
    rows, index = likeness_rows(V, sub, C, style_scale=style_scale, style_radius=style_radius, log_like=log_like)
    if style_radius <= 0:  # (one row for the whole garment)
        return np.broadcast_to(rows[0], (V.shape[0], C.shape[1]))
    return rows[index]


def likeness_rows(V, sub, C, *, style_scale: float, style_radius: float, log_like: np.ndarray | None):
    """:func:`likeness_weights` as ``(rows, index)``: the weights of vertex v
    are ``rows[index[v]]`` (a row per likeness point, or one row for the
    whole garment with radius 0), without the (len(V), k) array."""
    h, R = style_scale, style_radius
    if R > 0:
        pts = np.ascontiguousarray(V[sub], dtype=np.float64)
        ptree = cKDTree(pts)
        D = _gaussian_average(pts, np.ascontiguousarray(C, dtype=np.float64), float(R))
        W = np.exp(-(D - D.min(axis=1, keepdims=True)) / h)
        if log_like is not None:
            W = _times_likeness(W, D, h, log_like)
        _, nn = ptree.query(V, k=1, workers=-1)
        return W, np.asarray(nn, dtype=np.int64)
    D = C.mean(axis=0)
    w = np.exp(-(D - D.min()) / h)
    if log_like is not None:
        w = _times_likeness(w[None, :], D[None, :], h, log_like)[0]
    return w[None, :], np.zeros(V.shape[0], dtype=np.int64)


@njit(cache=True, parallel=True)
def _gaussian_average(P, C, R):  # pragma: no cover (numba)
    """Each point's Gaussian average (standard deviation ``R / 2``) of the
    rows of ``C`` (n, k) over the points ``P`` (n, 3) within ``R`` of it,
    itself included.  The points are a garment's likeness points, one per
    cube of a few centimetres (10^3-10^4): every pair is tested, each
    point's sums run over the others in their order (the same numbers on
    any number of threads)."""
    n, k = C.shape
    out = np.empty((n, k))
    s2 = (0.5 * R) ** 2
    for i in prange(n):
        acc = np.zeros(k)
        wsum = 0.0
        for j in range(n):
            d2 = 0.0
            for a in range(3):
                t = P[j, a] - P[i, a]
                d2 += t * t
            if np.sqrt(d2) <= R:
                g = np.exp(-0.5 * d2 / s2)
                wsum += g
                for c in range(k):
                    acc[c] += g * C[j, c]
        for c in range(k):
            out[i, c] = acc[c] / wsum
    return out
