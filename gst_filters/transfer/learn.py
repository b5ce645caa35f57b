"""Learning the deformation model: PCA of per-body-triangle garment transforms,
Eqs. (7)-(14) of the seed paper, with the corrections of METHOD.md.

From k garment pairs (style i draped on the standard body, A_i, and on the
target body, B_i):

* ``D_i = [q_1i ... q_tm,i]`` (Eq. 7): for every body triangle j the 3x3
  transform of its pass-1 garment triangle (:mod:`.correspondence`), flattened
  to 9 numbers, with a validity mask (the triangle is covered by the garment
  and the garment triangle is not degenerate);
* ``Phi = [D_1 ... D_k]`` (Eq. 8), per-entry mean ``Phi_bar`` over the styles
  where the entry is valid (Eq. 9); body triangles valid in fewer than
  ``min_count`` styles fall back to the body's own transform (Eq. 4 on the
  standard -> target body pair) and take no part in the PCA;
* centred ``L_i = D_i - Phi_bar`` (Eq. 11), missing entries set to the mean
  (so ``L`` is 0 there);
* PCA (Eqs. 10, 12) through the k x k Gram matrix ``G = L L^T`` (never the
  9 t_m x 9 t_m covariance): ``G = W S^2 W^T``, components
  ``C = S^-1 W^T L``, coefficients of the training styles ``beta = W S``
  (Eq. 14);
* the reconstruction that is applied is ``Phi_bar + C_x^T beta`` (Eq. 13 with
  the mean the printed equation omits).

What is applied to a *new* garment (no target instance, so no beta of its
own) is a choice, see :data:`gst_filters.transfer.params.MODES`: the mean alone (beta = 0), or the mean
plus the components with beta predicted from the new garment's looseness per
body region by ridge regression (regularisation chosen by leave-one-out over
the training styles), or the body's own transform.

Leave-one-out evaluation
------------------------
The expensive part of learning is per style (correspondence and Eq. 4 on
tens of thousands of triangles).  :func:`build_training_set` does it once
for all k styles; :func:`fit_model` then fits a model on any subset of them
in O(k^2 * 9 t_m) (the subset's masked mean and k x k Gram matrix), about
0.1 s for k = 20 and t_m = 37,000.  :func:`leave_one_out_models` yields the k
models that each leave one style out.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from gst_filters.errors import BadParameterError
from gst_filters.geometry.affine import AffineTransforms, affine_transforms, body_transforms
from gst_filters.geometry.correspondence import (
    TREE_OPTIONS,
    VARIANTS,
    body_transform_field,
    face_centroids,
    garment_body_correspondence,
)
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.geometry.mesh import cube_representatives, face_areas, validate_mesh
from gst_filters.transfer.model import DeformationModel, mesh_hashes, spread_components

__all__ = [
    "BodyPair",
    "TrainingSet",
    "BodyBands",
    "face_regions",
    "garment_features",
    "field_sample_indices",
    "build_training_set",
    "fit_model",
    "learn_deformation_model",
    "leave_one_out_models",
]

#: mode field's samples: a style whose median edge is shorter than
#: FIELD_SAMPLE_CELL (metres) gives one sample per cube of that side (the
#: vertex nearest the cube's centre), so that a fine garment (the 78k gown,
#: 5 mm edges) does not fill the field's nearest samples by its density
#: alone; every style of the sample dataset but that one has edges of 8.5
#: mm or more and keeps all its vertices
FIELD_SAMPLE_CELL = 0.008


@dataclass
class BodyPair:
    """The standard and the target body (one topology) with what every
    learning and transfer step reuses: the body's own transforms (Eq. 4),
    triangle centroids and a KD-tree on the standard body's centroids, and
    the height bands that define the looseness regions.

    Build with :meth:`BodyPair.from_arrays`.
    """

    V_standard: np.ndarray
    V_target: np.ndarray
    F: np.ndarray
    transforms: AffineTransforms
    centroids: np.ndarray
    centroids_target: np.ndarray
    tree: cKDTree
    region_edges: np.ndarray
    face_region: np.ndarray

    @classmethod
    def from_arrays(cls, V_standard, V_target, F, *, n_regions: int = 8, region_edges=None) -> "BodyPair":
        """Parameters
        ----------
        V_standard, V_target : (n, 3) float
        F : (t_m, 3) int
        n_regions : int
            height bands of the standard body (equal width between its lowest
            and highest point) used as looseness regions.
        region_edges : (n_regions + 1,) float, optional
            explicit band edges (a loaded model's), overriding ``n_regions``.
        """
        Vs, F = validate_mesh(V_standard, F, "standard body")
        Vt, Ft = validate_mesh(V_target, F, "target body")
        if Vs.shape != Vt.shape:
            raise BadParameterError(
                f"standard and target body differ in topology: {Vs.shape[0]} vs {Vt.shape[0]} vertices"
            )
        tr = body_transforms(Vs, Vt, F)
        c = face_centroids(Vs, F)
        if region_edges is None:
            z0, z1 = float(Vs[:, 2].min()), float(Vs[:, 2].max())
            region_edges = np.linspace(z0, z1, int(n_regions) + 1)
        region_edges = np.asarray(region_edges, dtype=np.float64)
        reg = face_regions(c, region_edges)
        return cls(Vs, Vt, F, tr, c, face_centroids(Vt, F), cKDTree(c, **TREE_OPTIONS), region_edges, reg)

    @property
    def n_regions(self) -> int:
        return int(self.region_edges.shape[0] - 1)


def face_regions(centroids, region_edges) -> np.ndarray:
    """The height band of each body triangle (t,) int64 from its centroid
    and the bands' edges (n_regions + 1,); below the first edge band 0, above
    the last the top band."""
    edges = np.asarray(region_edges, dtype=np.float64)
    nr = edges.shape[0] - 1
    return np.clip(np.searchsorted(edges, np.asarray(centroids)[:, 2], side="right") - 1, 0, nr - 1)


def garment_features(body: BodyPair | BodyBands, corr, V_garment, F_garment) -> np.ndarray:
    """Looseness features of a standard garment, the regressors of the
    coefficient prediction.

    ``body``: anything with the standard body's ``face_region`` (t,) and
    ``n_regions`` (a :class:`BodyPair`, or :class:`BodyBands`).
    For each height band r of the standard body:
    ``loose_r`` = area-weighted mean centroid distance of the garment
    triangles that pass 2 maps into band r (0 where none), and
    ``cover_r`` = fraction of band r's body triangles that the garment covers
    (``corr.body_valid``).

    Returns
    -------
    (2 * n_regions,) float64 ``[loose_0 .. loose_R-1, cover_0 .. cover_R-1]``
    """
    nr = body.n_regions
    reg_g = body.face_region[corr.garment_to_body]
    a = face_areas(V_garment, F_garment)
    wsum = np.bincount(reg_g, weights=a, minlength=nr)
    dsum = np.bincount(reg_g, weights=a * corr.garment_distance, minlength=nr)
    loose = np.where(wsum > 0, dsum / np.where(wsum > 0, wsum, 1.0), 0.0)
    tot = np.bincount(body.face_region, minlength=nr)
    cov = np.bincount(body.face_region, weights=corr.body_valid.astype(float), minlength=nr)
    cover = cov / np.maximum(tot, 1)
    return np.concatenate([loose, cover])


@dataclass(frozen=True)
class BodyBands:
    """The standard body's height bands alone (what :func:`garment_features`
    reads of a :class:`BodyPair`), for a garment's features at transfer time."""

    face_region: np.ndarray
    n_regions: int


@dataclass
class TrainingSet:
    """Per-style data of k garment pairs, computed once (see the module notes).

    Attributes
    ----------
    body : BodyPair
    styles : list of str (k)
    D : (k, t_m, 9) float64
        ``D_i`` (Eq. 7); rows where ``valid`` is False hold whatever the
        nearest garment triangle gave and are ignored.
    valid : (k, t_m) bool
    features : (k, p) float64
        :func:`garment_features` of each style's standard garment.
    degenerate : dict style -> int
        degenerate garment triangles excluded per style.
    max_distance : float
    variant : str
    """

    body: BodyPair
    styles: list
    D: np.ndarray
    valid: np.ndarray
    features: np.ndarray
    degenerate: dict = field(default_factory=dict)
    max_distance: float = 0.08
    variant: str = "pass1"
    #: per style: its standard-drape vertices (n_i, 3) and their displacement
    #: to the target drape (n_i, 3), the samples of the displacement field
    #: (mode ``field``, :func:`displacement_field`)
    field_points: list = field(default_factory=list)
    field_displacements: list = field(default_factory=list)
    #: per style: the distance of each of those vertices to the standard
    #: body (n_i,): how far its cloth hangs off the skin
    field_offsets: list = field(default_factory=list)


def field_sample_indices(V, F, *, cell: float | None = None) -> np.ndarray:
    """Which vertices of a garment (on the standard body) become samples of
    the displacement field: all of them, or, where the garment's median
    edge is shorter than ``cell`` (default FIELD_SAMPLE_CELL), one per cube
    of that side (the vertex nearest the cube's centre, the lower index on
    a tie), ascending: about 0.93 (h / cell)^2 of them for edges h, so the
    count does not jump at the threshold.  The same indices for the same
    mesh, whatever the other styles."""
    cell = FIELD_SAMPLE_CELL if cell is None else float(cell)
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = V.shape[0]
    if n == 0 or F.shape[0] == 0 or cell <= 0:
        return np.arange(n)
    P = V[F]
    e = P - np.roll(P, -1, axis=1)  # the edges 0-1, 1-2, 2-0 of every triangle
    if float(np.median(np.sqrt(np.einsum("tij,tij->ti", e, e)))) >= cell:
        return np.arange(n)
    return cube_representatives(V, cell)


def build_training_set(
    V_standard_body,
    V_target_body,
    F_body,
    pairs,
    *,
    max_distance: float = 0.08,
    variant: str = "pass1",
    n_regions: int = 8,
    body: BodyPair | None = None,
) -> TrainingSet:
    """Correspondence and per-triangle transforms of every training pair.

    Parameters
    ----------
    V_standard_body, V_target_body : (n, 3) float
    F_body : (t_m, 3) int
    pairs : sequence of (style, V_A, V_B, F)
        style name, the garment on the standard body (A_i), on the target
        body (B_i), and their shared faces.
    max_distance : float
        coverage threshold of :func:`garment_body_correspondence`.
    variant : {"pass1", "averaged"}
        see :func:`body_transform_field`.
    n_regions : int
        height bands of the looseness features.
    body : BodyPair, optional
        reuse an existing one (then the body arrays are ignored).

    Raises
    ------
    BadParameterError
        no pairs, duplicate style names, unknown variant.
    BadMeshError
        a pair differs in topology or is all degenerate.
    """
    if variant not in VARIANTS:
        raise BadParameterError(f"variant '{variant}' is not one of " + ", ".join(VARIANTS))
    if body is None:
        body = BodyPair.from_arrays(V_standard_body, V_target_body, F_body, n_regions=n_regions)
    pairs = list(pairs)
    if not pairs:
        raise BadParameterError("learning a deformation model needs at least one garment pair")
    names = [str(p[0]) for p in pairs]
    if len(set(names)) != len(names):
        raise BadParameterError("garment pairs have duplicate style names: " + ", ".join(names))
    D, valid, feats, degen = _style_transforms(body, pairs, max_distance, variant)
    fp, fd, fo = _field_arrays(body, pairs)
    return TrainingSet(
        body=body,
        styles=names,
        D=D,
        valid=valid,
        features=feats,
        degenerate=dict(zip(names, degen)),
        max_distance=float(max_distance),
        variant=variant,
        field_points=fp,
        field_displacements=fd,
        field_offsets=fo,
    )


def _style_transforms(body: BodyPair, pairs: list, max_distance: float, variant: str):
    """Eq. 7 for every pair: ``(D (k, t_m, 9), valid (k, t_m), features (k,
    p), degenerate counts)``."""
    k, t = len(pairs), body.F.shape[0]
    D = np.empty((k, t, 9))
    valid = np.empty((k, t), dtype=bool)
    feats: list = [None] * k
    degen = [0] * k

    def one(i):
        name, VA, VB, F = pairs[i]
        tr = affine_transforms(VA, F, VB, F, what=f"garment pair '{name}'")
        VA = np.asarray(VA, dtype=np.float64)
        F = np.asarray(F, dtype=np.int64)
        corr = garment_body_correspondence(
            body.V_standard, body.F, VA, F, max_distance=max_distance, body_tree=body.tree, bounded=True
        )
        Di, vi = body_transform_field(corr, tr.Q, tr.valid, variant=variant)
        D[i] = Di.reshape(t, 9)
        valid[i] = vi
        feats[i] = garment_features(body, corr, VA, F)
        degen[i] = tr.degenerate_count

    # styles are independent and each writes only its own rows, so threads
    # (numpy and the KD-tree release the GIL) give the same arrays as a loop
    workers = min(k, os.cpu_count() or 1)
    if workers > 1:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            for _ in pool.map(one, range(k)):
                pass
    else:
        for i in range(k):
            one(i)
    return D, valid, np.array(feats), degen


def _field_arrays(body: BodyPair, pairs: list):
    """The field's samples of every pair: points, displacements, offsets
    (lists of per-style arrays)."""
    keep = [field_sample_indices(p[1], p[3]) for p in pairs]
    fp = [np.asarray(p[1], dtype=np.float64)[j] for p, j in zip(pairs, keep)]
    fd = [np.asarray(p[2], dtype=np.float64)[j] - a for p, a, j in zip(pairs, fp, keep)]
    # one query structure, the styles in turn (in order: the same arrays)
    q = SurfaceQuery(body.V_standard, body.F, what="standard body")
    return fp, fd, [q.distance(a) for a in fp]


def _ridge_loo(X, Y, alphas=None):
    """Ridge regression Y ~ X with intercept, alpha chosen by exact
    leave-one-out (the hat-matrix shortcut e_i / (1 - H_ii)).

    Returns weights (p, q) on standardised X, intercept (q,), alpha,
    feature mean and scale.
    """
    k, p = X.shape
    mu = X.mean(axis=0)
    sd = X.std(axis=0)
    sd = np.where(sd > 1e-12, sd, 1.0)
    Z = (X - mu) / sd
    ym = Y.mean(axis=0)
    Yc = Y - ym
    q = Y.shape[1]
    if k < 3 or q == 0 or not np.any(Z):
        return np.zeros((p, q)), ym, float("inf"), mu, sd
    U, s, Vt = np.linalg.svd(Z, full_matrices=False)
    if alphas is None:
        alphas = (s.max() ** 2) * np.logspace(-4, 3, 36)
    best = None
    UtY = U.T @ Yc
    for a in alphas:
        f = s**2 / (s**2 + a)
        H = (U * f) @ U.T + 1.0 / k
        R = (Yc - U @ (f[:, None] * UtY)) / (1.0 - np.diag(H))[:, None]
        err = float((R**2).sum())
        if best is None or err < best[0] - 1e-15 * abs(best[0]):
            best = (err, a)
    a = best[1]
    W = Vt.T @ ((s / (s**2 + a))[:, None] * UtY)
    return W, ym, float(a), mu, sd


def fit_model(
    ts: TrainingSet,
    *,
    styles=None,
    exclude=None,
    components: int | None = None,
    variance: float | None = None,
    min_count: int = 1,
) -> DeformationModel:
    """Fit the PCA deformation model on (a subset of) a training set.

    Parameters
    ----------
    ts : TrainingSet
    styles : sequence of str or int, optional
        the styles to learn from (default: all).
    exclude : str, int or sequence, optional
        styles to leave out (for leave-one-out).
    components : int, optional
        keep this many components (at most the number of non-zero ones,
        at most k - 1).
    variance : float in (0, 1], optional
        keep the fewest components whose explained-variance ratio reaches
        it.  Give at most one of ``components`` and ``variance``; with
        neither, 0.95.
    min_count : int in [1, number of styles]
        body triangles valid in fewer styles fall back to the body transform.

    Returns
    -------
    DeformationModel

    Raises
    ------
    BadParameterError
        an argument out of its range, or no body triangle valid in ``min_count`` styles.

    Notes
    -----
    Cost O(k^2 * 9 t_m): the masked mean, the centred data ``L`` (k x 9 t_m),
    the Gram matrix ``L L^T`` and its eigen-decomposition.
    """
    idx = _select(ts, styles, exclude)
    variance = _check_fit_args(components, variance, min_count, len(idx))
    mean, L, cols, count, fallback, Bq = _centred(ts, idx, int(min_count))
    C, s, beta, evr = _pca(L, components, variance, n_entries=mean.size)
    feats = ts.features[idx]
    Wr, b, alpha, fmu, fsd = _ridge_loo(feats, beta)
    fpts, fdis, foff, fcnt = _field_samples(ts, idx)
    f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    return DeformationModel(
        mean=f32(mean),
        components=spread_components(C, cols, mean.shape[0]),
        singular_values=f32(s),
        explained_variance_ratio=f32(evr),
        train_coefficients=f32(beta),
        style_names=np.array([ts.styles[i] for i in idx], dtype=str),
        train_features=f32(feats),
        feature_mean=f32(fmu),
        feature_scale=f32(fsd),
        ridge_weights=f32(Wr),
        ridge_intercept=f32(b),
        ridge_alpha=float(alpha),
        valid_count=count.astype(np.int32),
        fallback=fallback,
        body_transform=f32(Bq),
        region_edges=f32(ts.body.region_edges),
        field_points=f32(fpts),
        field_displacements=f32(fdis),
        field_offsets=f32(foff),
        field_counts=fcnt,
        bodies=_body_facts(ts.body),
        params=dict(
            max_distance=float(ts.max_distance),
            min_count=int(min_count),
            variant=ts.variant,
            components=None if components is None else int(components),
            variance=None if variance is None else float(variance),
        ),
    )


def _centred(ts: TrainingSet, idx: list[int], min_count: int):
    """The masked mean per entry over the styles ``idx`` (Eq. 9; the body
    transform where fewer than ``min_count`` styles are valid) and the
    centred data (Eq. 11; 0 where missing) of the u body triangles that do
    not fall back (the others' columns of ``L`` would be zeros): ``(mean
    (t_m, 9), L (k, 9 u), those triangles (u,), valid count (t_m,),
    fallback (t_m,), body transforms (t_m, 9))``."""
    t = ts.D.shape[1]
    M = ts.valid[idx]
    count = M.sum(axis=0)
    fallback = count < min_count
    if fallback.all():
        raise BadParameterError(
            f"no body triangle is valid in {min_count} or more of the {len(idx)} styles (a garment triangle "
            f"within max_distance = {ts.max_distance:g} m): the model would learn nothing"
        )
    Bq = ts.body.transforms.Q.reshape(t, 9)
    cols = np.flatnonzero(~fallback)
    L = ts.D[np.ix_(np.asarray(idx), cols)]  # a copy (k, u, 9): centred in place
    use = M[:, cols]
    mean = Bq.copy()
    mean[cols] = np.einsum("ku,kuc->uc", use.astype(np.float64), L) / count[cols, None]
    L -= mean[cols][None]
    L[~use] = 0.0
    return mean, L.reshape(len(idx), cols.size * 9), cols, count, fallback, Bq


def _check_fit_args(components, variance, min_count, n_styles: int) -> float | None:
    """The explained-variance fraction to use (0.95 where neither
    ``components`` nor ``variance`` is given), or BadParameterError."""
    if components is not None and variance is not None:
        raise BadParameterError("give either components or variance, not both")
    if components is None and variance is None:
        variance = 0.95
    if components is not None and (isinstance(components, bool) or int(components) != components or components < 0):
        raise BadParameterError(f"components must be an int >= 0, got {components!r}")
    if variance is not None and not (0.0 < float(variance) <= 1.0):
        raise BadParameterError(f"variance must be in (0, 1], got {variance!r}")
    if int(min_count) < 1:
        raise BadParameterError(f"min_count must be >= 1, got {min_count!r}")
    if int(min_count) > n_styles:
        raise BadParameterError(
            f"min_count = {min_count} but there are {n_styles} training styles: "
            "every body triangle would take the body's own transform"
        )
    return variance


def _pca(L, components, variance, *, n_entries: int | None = None):
    """PCA of the centred data ``L`` (k, n) through its k x k Gram matrix
    (Eqs. 10, 12, 14): ``(C (x, n), s (x,), beta (k, x), explained-variance
    ratios of every non-zero component)``.  ``n_entries``: the entries of
    the whole data (9 t_m) where ``L`` holds only its non-zero columns
    (the roundoff tolerance scales with it); default n."""
    k, n = L.shape
    n_all = n if n_entries is None else int(n_entries)
    G = _gram(L)
    lam, W = np.linalg.eigh(G)
    order = np.argsort(lam)[::-1]
    lam, W = np.clip(lam[order], 0.0, None), W[:, order]
    # deterministic sign: the largest |entry| of each eigenvector positive
    sgn = np.sign(W[np.argmax(np.abs(W), axis=0), np.arange(k)])
    W = W * np.where(sgn == 0, 1.0, sgn)
    # zero components: relative to the largest, and absolutely (transform
    # entries are O(1): singular values below 1e-9 * sqrt(9 t_m) are roundoff)
    tol = max(lam[0] * 1e-12, 1e-18 * n_all)
    nz = int(np.sum(lam > tol))
    total = float(lam[:nz].sum())
    evr = lam[:nz] / total if total > 0 else np.zeros(0)
    if components is not None:
        x = int(components)
        if x > nz:
            raise BadParameterError(f"components = {x} but the {k} training styles give only {nz} non-zero components")
    else:
        x = int(np.searchsorted(np.cumsum(evr), float(variance) - 1e-12) + 1) if nz else 0
        x = min(x, nz)
    s = np.sqrt(lam[:x])
    C = _project(W[:, :x].T, L) / s[:, None] if x else np.zeros((0, n))
    return C, s, W[:, :x] * s[None, :], evr


#: the most multiply-adds of one BLAS call in the PCA's products: OpenBLAS
#: runs a product this small on one thread (its bound, 4 x 65536), and its
#: threads on the whole k x 9 t_m product were 2-10x slower than one thread
#: on a busy 2-core machine (0.1-1.1 s for the Gram matrix of the sample
#: dataset, 67 x 115,000, against 0.05 s in blocks)
_BLAS_CALL = 1 << 18
#: the most bytes of a product's stack of block results at a time
_BLOCK_STACK = 4 << 20


def _column_steps(n: int, b: int, per_block: int):
    """``(start, stop)`` of the column ranges of ``_gram`` and ``_project``:
    whole blocks of ``b`` columns, as many a step as keep their stack of
    results (``per_block`` bytes each) under _BLOCK_STACK, then the rest."""
    whole = n - n % b
    step = b * max(1, _BLOCK_STACK // max(per_block, 1))
    out = [(j, min(j + step, whole)) for j in range(0, whole, step)]
    return out + ([(whole, n)] if whole < n else [])


def _gram(L) -> np.ndarray:
    """``L L^T`` (k, k) of ``L`` (k, n), summed over column blocks small
    enough for one BLAS thread each (:data:`_BLAS_CALL`)."""
    k, n = L.shape
    b = max(1, _BLAS_CALL // max(k * k, 1))
    G = np.zeros((k, k))
    for j0, j1 in _column_steps(n, b, 8 * k * k):
        w = b if (j1 - j0) % b == 0 else j1 - j0
        A = L[:, j0:j1].reshape(k, -1, w).transpose(1, 0, 2)
        G += np.matmul(A, A.transpose(0, 2, 1)).sum(axis=0)
    return G


def _project(Wt, L) -> np.ndarray:
    """``Wt @ L`` ((x, k) by (k, n)) in column blocks small enough for one
    BLAS thread each (:data:`_BLAS_CALL`)."""
    x, k = Wt.shape
    n = L.shape[1]
    b = max(1, _BLAS_CALL // max(x * k, 1))
    out = np.empty((x, n))
    for j0, j1 in _column_steps(n, b, 8 * x * b):
        w = b if (j1 - j0) % b == 0 else j1 - j0
        A = L[:, j0:j1].reshape(k, -1, w).transpose(1, 0, 2)
        out[:, j0:j1].reshape(x, -1, w)[...] = np.matmul(Wt, A).transpose(1, 0, 2)
    return out


def _field_samples(ts: TrainingSet, idx: list[int]):
    """The displacement-field samples of the styles ``idx``: points,
    displacements, offsets and the count per style (int32)."""
    if ts.field_points:
        fpts = np.concatenate([ts.field_points[i] for i in idx])
        fdis = np.concatenate([ts.field_displacements[i] for i in idx])
        foff = np.concatenate([ts.field_offsets[i] for i in idx]) if ts.field_offsets else np.zeros(0)
        counts = [len(ts.field_points[i]) for i in idx]
    else:
        fpts = fdis = np.zeros((0, 3))
        foff = np.zeros(0)
        counts = [0] * len(idx)
    return fpts, fdis, foff, np.array(counts, dtype=np.int32)


def _body_facts(body: BodyPair) -> dict:
    """The two bodies' vertex and face counts and hashes, as a model records them."""
    vs, fs = mesh_hashes(body.V_standard, body.F)
    vt, ft = mesh_hashes(body.V_target, body.F)
    t = int(body.F.shape[0])
    return {
        "standard_vertices": int(body.V_standard.shape[0]),
        "standard_faces": t,
        "standard_vertices_hash": vs,
        "standard_faces_hash": fs,
        "target_vertices": int(body.V_target.shape[0]),
        "target_faces": t,
        "target_vertices_hash": vt,
        "target_faces_hash": ft,
    }


def _select(ts: TrainingSet, styles, exclude) -> list[int]:
    names = list(ts.styles)

    def index(s):
        if isinstance(s, (int, np.integer)) and not isinstance(s, bool):
            if not 0 <= int(s) < len(names):
                raise BadParameterError(f"style index {s} out of range 0..{len(names) - 1}")
            return int(s)
        if s not in names:
            raise BadParameterError(f"unknown style '{s}'; styles: " + ", ".join(names))
        return names.index(s)

    idx = list(range(len(names))) if styles is None else sorted({index(s) for s in styles})
    if exclude is not None:
        ex = [exclude] if isinstance(exclude, (str, int, np.integer)) else list(exclude)
        drop = {index(s) for s in ex}
        idx = [i for i in idx if i not in drop]
    if not idx:
        raise BadParameterError("no training style left to learn from")
    return idx


def learn_deformation_model(
    V_standard_body,
    V_target_body,
    F_body,
    pairs,
    *,
    components=None,
    variance=None,
    min_count: int = 1,
    max_distance: float = 0.08,
    variant: str = "pass1",
    n_regions: int = 8,
) -> DeformationModel:
    """Learn a model from k garment pairs in one call
    (:func:`build_training_set` then :func:`fit_model`)."""
    ts = build_training_set(
        V_standard_body, V_target_body, F_body, pairs, max_distance=max_distance, variant=variant, n_regions=n_regions
    )
    return fit_model(ts, components=components, variance=variance, min_count=min_count)


def leave_one_out_models(ts: TrainingSet, **fit_kw):
    """Yield ``(style, model)`` for every style, the model fitted on all the
    others (:func:`fit_model` with ``exclude=style``)."""
    for s in ts.styles:
        yield s, fit_model(ts, exclude=s, **fit_kw)
