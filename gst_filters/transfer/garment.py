"""Fit prediction: apply a deformation model to a new standard garment
(section 2 (4) of the seed paper, METHOD.md step 4).

1. **Per-triangle targets.**  Every garment triangle k takes the transform
   ``T_k = D[b(k)]`` of its pass-2 body triangle ``b(k)`` (nearest centroid on
   the standard body, :mod:`.correspondence`), where ``D`` (one 3x3 per body
   triangle) is chosen by ``mode`` (:data:`MODES`):

   ``"mean"``       the model's mean ``Phi_bar`` (beta = 0);
   ``"predicted"``  ``Phi_bar + C_x^T beta`` with beta predicted from the
                    garment's looseness features (ridge regression stored in
                    the model);
   ``"body"``       the body's own transform (Eq. 4 on standard -> target body);
   ``"identity"``   ``I`` (a check of the solver: the garment only moves with
                    the translation anchors);
   ``"field"``      a documented variant beside the paper's (not in it):
                    ``I`` per triangle, and the anchors moved by the learned
                    displacement field instead of the body displacement
                    (:func:`displacement_field`), with the shorter anchor
                    length ``FIELD_ANCHOR_LENGTH``: the garment moves as the
                    training garments' cloth moved at the same place, low-
                    passed below that length, and keeps its own folds
                    (the training cloth weighted by its offset from the
                    skin and by its style's likeness to the garment around
                    each vertex, and mirrored where the bodies are
                    mirror-symmetric).

2. **Vertex reconstruction** (vertex-only formulation, Botsch et al. 2006's
   gradient form of Sumner & Popovic 2004's deformation transfer).  With
   ``G`` the per-triangle gradient operator of the standard garment and
   ``P_k`` the projector onto triangle k's plane, the new vertices minimise

       E(V') = sum_k a_k || grad_k(V') - T_k P_k ||_F^2
               + lam * sum_v m_v || v' - anchor_v ||^2

   (a_k triangle areas, m_v vertex areas).  The normal equations are
   ``(L + lam M) V' = G^T A (T P) + lam M anchors`` with ``L = G^T A G`` the
   cotangent Laplacian.  The matrix depends only on the standard garment:
   :class:`GarmentSolver` factorises it once (scipy ``splu``,
   ``MMD_AT_PLUS_A`` ordering, sparse throughout) and every target body is
   three back-substitutions.

3. **Translation and drift.**  Gradients fix a shape up to a translation per
   connected component.  The anchor of vertex v is v moved by the body
   displacement at the standard-body triangle j that pass 2 gives one of v's
   faces (centroid c_j, its twin c'_j on the target body):
   ``anchor_v = v + (c'_j - c_j)``.  Summing
   the normal equations over one component, the Laplacian and divergence
   terms cancel, so *each component's area-weighted centroid moves exactly
   by the area-weighted mean body displacement under it*, whatever ``lam``:
   that pins translation per component.  ``lam = 1 / anchor_length^2`` sets
   the length above which the body displacement also corrects low-frequency
   drift (inconsistent transforms integrate to a slowly bending garment);
   shorter details (folds) follow the transforms.  For a global similarity
   ``S(x) = sRx + t`` (every T_k = sR) the exact minimiser of the gradient
   term is ``S(V)`` plus a constant, and the anchors differ from ``S(v)`` by
   ``(I - sR)(v - c_j)``: the result is within
   ``||I - sR||_2 * max_v |v - c_j(v)|`` of ``S(V)``.

4. **Penetration resolution** against the target body, without
   refactorising: vertices closer than ``clearance`` to the body (or
   inside) are pushed out along the outward normal at their closest body
   point by what they lack; the push spreads to neighbouring vertices with a
   geometric falloff (``spread`` rings, factor ``falloff``), so a contact
   region lifts as a whole and folds keep their shape.  A few rounds, then a
   last projection of any vertex still inside onto ``closest point +
   clearance * normal``: no vertex ends inside the body deeper than the
   float32 precision of the query.  Only the vertices that a conservative
   grid bound (:meth:`.SurfaceQuery.candidates`) cannot place outside the
   body and farther than the contact distance (``clearance + 1.1 mm``) are
   queried exactly: the others need no push.

Sparse solver: :mod:`.sparse_solve` (CHOLMOD's supernodal Cholesky when the
``cholmod`` extra is installed, SciPy's SuperLU otherwise; the direct and
iterative solvers measured against them are listed there).
"""

from __future__ import annotations

import hashlib
import time


import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from gst_filters.errors import BadMeshError, BadModelError, BadParameterError
from gst_filters.geometry.affine import REL_AREA, FrameInverse
from gst_filters.geometry.correspondence import face_centroids, garment_body_correspondence
from gst_filters.transfer.model import MODES, BodyPair, DeformationModel, garment_features, mesh_hashes
from gst_filters.geometry.fit_metrics import SurfaceQuery, inside_counts
from gst_filters.geometry.mesh import validate_mesh
from gst_filters.geometry.sparse_solve import factorize

__all__ = [
    "MODES",
    "GarmentSolver",
    "GarmentTransfer",
    "TransferResult",
    "resolve_penetration",
    "displacement_field",
    "check_field_anchor",
    "check_field_offset",
    "check_field_slope",
    "check_field_style",
    "check_field_loose",
    "check_field_mirror",
    "check_field_radius",
    "check_field_looseness",
    "check_field_neighbours",
    "mirror_symmetric",
    "transfer_garment",
    "result_fields",
]

#: default anchor length (metres): drift above this scale follows the body
ANCHOR_LENGTH = 0.3
#: mode "field": anchor length of the reconstruction (m) and the Gaussian
#: width and neighbour count of :func:`displacement_field`, chosen on the
#: pear body of the sample dataset (docs/evaluation.md; the anchor length
#: 3 cm until the eleventh session's dataset, 2.5 cm then, 2 cm with the
#: local-linear fit and the floor-shortfall criterion of the eighteenth
#: session, 1.5 cm with the anchor by looseness of the eighteenth, 1 cm with
#: the 49-style dataset of the twentieth)
FIELD_ANCHOR_LENGTH = 0.01
#: mode "field": the anchor length (m) of a loose garment; the garment's
#: anchor length goes linearly from FIELD_ANCHOR_LENGTH at a median offset
#: from the skin of FIELD_ANCHOR_OFFSETS[0] or less (a T-shirt) to this at
#: FIELD_ANCHOR_OFFSETS[1] or more (a gown's skirt keeps its folds);
#: 0: FIELD_ANCHOR_LENGTH for every garment (docs/method.md)
FIELD_ANCHOR_LOOSE = 0.025
FIELD_ANCHOR_OFFSETS = (0.01, 0.03)
FIELD_SIGMA = 0.03
#: (the nearest samples a point's field is fitted from; 128 tied on the pear
#: body in the twenty-eighth session, docs/evaluation.md)
FIELD_NEIGHBOURS = 64
#: mode "field": the Gaussian width (m) of its kernel in the cloth's offset
#: from the skin (the distance to the standard body), beside sigma in
#: space: a sample counts as near where its cloth hangs as far off the
#: skin as the new garment's does (0: space alone)
FIELD_OFFSET_SCALE = 0.01
#: mode "field": the ridge on the slopes of its local-linear fit (0: no
#: slope term, the kernel mean of the styles' displacements; > 0: a
#: kernel-weighted affine fit whose value at the point is the field, the
#: slopes penalised by this times the weight sum, in units of sigma);
#: chosen on the pear body with the anchor length (docs/evaluation.md; 0.1
#: until the twentieth session)
FIELD_SLOPE_RIDGE = 0.03
#: mode "field": the scale of the training styles' likeness to the new
#: garment (:meth:`GarmentTransfer.style_weights`): a style whose cloth
#: misses the garment's by D (the mean over the garment of the capped
#: squared distance, in units of sigma, from each point to the style's
#: nearest sample in place and offset) weighs exp(-(D - D_min) / h); 0:
#: every style alike; chosen on the pear body (docs/evaluation.md; until
#: the nineteenth session it scaled an RMS difference of looseness features;
#: 0.02 until the twenty-seventh, 0.04 with the likeness in looseness)
FIELD_STYLE_SCALE = 0.04
#: mode "field": the radius (m) over the garment of that likeness: D is
#: averaged around each point (Gaussian, standard deviation half the
#: radius, cut at it), so the legs of a romper take their field from the
#: other jumpsuit and its top from the T-shirts; 0: one likeness per style
FIELD_STYLE_RADIUS = 0.3
#: mode "field": the scale of a second likeness of the training styles to
#: the new garment, by their looseness (:meth:`GarmentTransfer.looseness_likeness`:
#: the mean distance of the cloth off the body per height band, the
#: regressors of mode predicted, each band in units of the styles' spread
#: there): a style whose looseness differs by d (RMS over the bands both
#: have cloth in) has its weights times exp(-d^2 / (2 s^2)); it tells a
#: loose dress, whose skirt hangs off the hip, from a fitted one whose cloth
#: lies on the same place; 0.5 chosen on the pear body (docs/evaluation.md,
#: twenty-seventh session); 0: off
FIELD_LOOSENESS_SCALE = 0.5
#: the cell (m) of the garment points at which the likeness is measured
#: (:func:`field_sample_indices`); each vertex takes its nearest point's
FIELD_LIKENESS_CELL = 0.03
#: mode "field": the training cloth's mirror images (x -> -x: the left side
#: of the body is at +x, docs/bodies.md) join the field's samples where both
#: bodies are mirror-symmetric about x = 0 (a mirrored training pair is then
#: a drape of the mirrored pattern: twice the samples, the drapes' own
#: left-right noise averaged)
FIELD_MIRROR = True
#: a body counts as mirror-symmetric where its vertices mirrored about
#: x = 0 lie on average within this (m) of its surface (the sample bodies:
#: 0.03-0.05 mm)
FIELD_MIRROR_TOLERANCE = 0.001
#: mode "field": a model's tuning table (if it has one) chooses the loose
#: anchor length per garment (:mod:`.tuning`; chosen on the pear body by the
#: evaluation, twenty-fourth session: floor shortfall 0.0270 -> 0.0236)
FIELD_TUNE = True
#: default clearance (metres) between garment and body after resolution
CLEARANCE = 0.003


def _metres(x, *, zero_ok: bool, what: str) -> float:
    try:
        a = float(x)
    except (TypeError, ValueError):
        a = float("nan")
    if not (np.isfinite(a) and (a >= 0 if zero_ok else a > 0)):
        raise BadParameterError(f"{what}, got {x!r}")
    return a


def check_field_anchor(anchor_length) -> float:
    """The anchor length (m) of mode ``field`` as a float, or
    :class:`BadParameterError` where it is not a finite number > 0."""
    return _metres(anchor_length, zero_ok=False, what="field anchor length must be a number > 0 (metres)")


def check_field_offset(offset_scale) -> float:
    """The offset scale (m) of mode ``field`` as a float, or
    :class:`BadParameterError` where it is not a finite number >= 0."""
    return _metres(offset_scale, zero_ok=True, what="field offset scale must be a number >= 0 (metres; 0: off)")


def check_field_loose(anchor_loose) -> float:
    """The loose garments' anchor length (m) of mode ``field`` as a float,
    or :class:`BadParameterError` where it is not a finite number >= 0."""
    return _metres(anchor_loose, zero_ok=True,
                   what="field loose anchor length must be a number >= 0 (metres; 0: the anchor length for all)")


def check_field_style(style_scale) -> float:
    """The style scale of mode ``field`` as a float, or
    :class:`BadParameterError` where it is not a finite number >= 0."""
    return _metres(style_scale, zero_ok=True,
                   what="field style scale must be a number >= 0 (0: every training style alike)")


def check_field_radius(style_radius) -> float:
    """The likeness radius (m) of mode ``field`` as a float, or
    :class:`BadParameterError` where it is not a finite number >= 0."""
    return _metres(style_radius, zero_ok=True,
                   what="field style radius must be a number >= 0 (metres; 0: one likeness per style)")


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


def check_field_looseness(scale) -> float:
    """The looseness-likeness scale of mode ``field`` as a float, or
    :class:`BadParameterError` where it is not a finite number >= 0."""
    return _metres(scale, zero_ok=True,
                   what="field looseness scale must be a number >= 0 (0: off)")


def check_field_neighbours(neighbours) -> int:
    """The neighbour count of mode ``field``'s kernel as an int, or
    :class:`BadParameterError` where it is not a whole number >= 1."""
    try:
        a = float(neighbours)
    except (TypeError, ValueError):
        a = float("nan")
    if isinstance(neighbours, (bool, np.bool_)) or not (np.isfinite(a) and a >= 1 and a == int(a)):
        raise BadParameterError(f"field neighbours must be a whole number >= 1, got {neighbours!r}")
    return int(a)


def check_field_mirror(mirror) -> bool:
    """Mode ``field``'s mirror switch as a bool (True, False, 1, 0 or
    their text), or :class:`BadParameterError`."""
    if isinstance(mirror, (bool, np.bool_)):
        return bool(mirror)
    text = str(mirror).strip().lower()
    if text in ("1", "1.0", "true", "yes", "on"):
        return True
    if text in ("0", "0.0", "false", "no", "off"):
        return False
    raise BadParameterError(f"field mirror must be true or false (1 or 0), got {mirror!r}")


def mirror_symmetric(V, F, *, tolerance: float = FIELD_MIRROR_TOLERANCE, query=None) -> bool:
    """Whether the closed surface (V, F) is mirror-symmetric about x = 0:
    the mean distance from its vertices mirrored (x -> -x) to it is at most
    ``tolerance`` (m)."""
    V = np.asarray(V, dtype=np.float64)
    q = query if query is not None else SurfaceQuery(V, F, what="body")
    return bool(q.distance(V * np.array([-1.0, 1.0, 1.0])).mean() <= tolerance)


def check_field_tune(tune) -> bool:
    """Mode ``field``'s tuning switch as a bool (as :func:`check_field_mirror`)."""
    try:
        return check_field_mirror(tune)
    except BadParameterError:
        raise BadParameterError(f"field tuning must be on or off (true/false, 1/0), got {tune!r}") from None


def check_field_slope(slope_ridge) -> float:
    """The slope ridge of mode ``field`` as a float, or
    :class:`BadParameterError` where it is not a finite number >= 0."""
    return _metres(slope_ridge, zero_ok=True,
                   what="field slope ridge must be a number >= 0 (0: no slope term, the kernel mean)")


_OPS_KERNEL = None


def _ops_kernel():
    """The JIT kernel of :func:`_triangle_operators` (compiled, and cached on
    disk, on first use; numba is imported only then)."""
    global _OPS_KERNEL
    if _OPS_KERNEL is None:
        from numba import njit

        @njit(cache=True)
        def ops(V, F, rel_area, tiny2, agB, W, area, bad):  # pragma: no cover - compiled
            E = np.empty((3, 3))
            for k in range(F.shape[0]):
                a, b, c = F[k, 0], F[k, 1], F[k, 2]
                for r in range(3):
                    e1 = V[b, r] - V[a, r]
                    e2 = V[c, r] - V[a, r]
                    E[0, r] = e2 - e1  # opposite corner 0: p2 - p1
                    E[1, r] = -e2      # opposite corner 1: p0 - p2
                    E[2, r] = e1       # opposite corner 2: p1 - p0
                # N = e1 x e2 = E2 x (-E1)
                n0 = E[2, 1] * -E[1, 2] - E[2, 2] * -E[1, 1]
                n1 = E[2, 2] * -E[1, 0] - E[2, 0] * -E[1, 2]
                n2 = E[2, 0] * -E[1, 1] - E[2, 1] * -E[1, 0]
                dbl = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
                l1 = E[2, 0] ** 2 + E[2, 1] ** 2 + E[2, 2] ** 2
                l2 = E[1, 0] ** 2 + E[1, 1] ** 2 + E[1, 2] ** 2
                l3 = E[0, 0] ** 2 + E[0, 1] ** 2 + E[0, 2] ** 2
                lmax2 = max(max(l1, l2), l3)
                if dbl <= rel_area * lmax2 or lmax2 <= tiny2 or not dbl > 0:
                    bad[k] = True
                    area[k] = 0.0
                    for i in range(3):
                        for r in range(3):
                            agB[k, i, r] = 0.0
                            W[k, i, r] = 0.0
                    continue
                bad[k] = False
                area[k] = 0.5 * dbl
                inv = 0.5 / dbl
                for i in range(3):
                    agB[k, i, 0] = (n1 * E[i, 2] - n2 * E[i, 1]) * inv
                    agB[k, i, 1] = (n2 * E[i, 0] - n0 * E[i, 2]) * inv
                    agB[k, i, 2] = (n0 * E[i, 1] - n1 * E[i, 0]) * inv
                    for j in range(3):
                        W[k, i, j] = (E[i, 0] * E[j, 0] + E[i, 1] * E[j, 1]
                                      + E[i, 2] * E[j, 2]) * inv

        _OPS_KERNEL = ops
    return _OPS_KERNEL


def _triangle_operators(V, F):
    """Per-triangle pieces of the reconstruction system, in one pass.

    With ``E_i`` the edge opposite corner i (``p2 - p1, p0 - p2, p1 - p0``),
    ``N = E_2 x -E_1`` (twice the area times the unit normal) and
    ``d = |N|``, the hat-function gradient is ``grad B_i = (N x E_i) / d^2``,
    so that

    * ``a_k grad B_i = (N x E_i) / (2 d)`` (the divergence operator), and
    * ``a_k grad B_i . grad B_j = (E_i . E_j) / (2 d)`` (the cotangent
      weights: ``N . E_i = 0``).

    Returns ``agB`` (m, 3 corners, 3), ``W`` (m, 3, 3), the areas (m,) and
    the degenerate mask (m,), the last :func:`.affine.degenerate_faces`'s
    test (zeros in the other three there).  A numba kernel: one pass over
    the triangles (~5x the numpy version on a 78k-vertex garment)."""
    m = F.shape[0]
    agB = np.empty((m, 3, 3))
    W = np.empty((m, 3, 3))
    area = np.empty(m)
    bad = np.empty(m, dtype=np.bool_)
    scale = max(float(np.abs(V).max()), 1e-300)
    _ops_kernel()(np.ascontiguousarray(V, dtype=np.float64), np.ascontiguousarray(F, dtype=np.int64),
                  REL_AREA, (1e-12 * scale) ** 2, agB, W, area, bad)
    return agB, W, area, bad


class GarmentSolver:
    """The factorised reconstruction system of one standard garment.

    The system matrix ``K = L + lam M`` (cotangent Laplacian ``L = G^T A G``
    assembled per triangle from the hat-function gradients, lumped vertex
    areas ``M``) depends only on the standard garment; it is factorised once
    (``splu``, ``MMD_AT_PLUS_A`` ordering, symmetric mode) and
    :meth:`solve` is three back-substitutions.  The right-hand side
    ``G^T A (T P)`` is assembled per triangle as ``a_k T_k grad B_i`` (the
    projector P drops out: the hat gradients lie in the triangle's plane).

    Parameters
    ----------
    V : (n, 3) float, F : (m, 3) int
        the standard garment.
    anchor_length : float
        ``lam = 1 / anchor_length**2`` (see the module notes, item 3).
    backend : str, optional
        sparse factorisation, ``auto`` / ``cholmod`` / ``splu``
        (:mod:`.sparse_solve`; None: ``GST_SPARSE_BACKEND`` or ``auto``).

    Attributes
    ----------
    factor_seconds : float
        time spent assembling and factorising.
    backend : str
        the backend used.
    degenerate : (d,) int
        garment triangles left out of the energy (zero weight).
    mass : (n,) float
        lumped vertex areas (the anchor weights are ``lam * mass``).
    """

    def __init__(self, V, F, *, anchor_length: float = ANCHOR_LENGTH, backend: str | None = None):
        t0 = time.perf_counter()
        V, F = validate_mesh(V, F, "garment")
        if not (anchor_length > 0 and np.isfinite(anchor_length)):
            raise BadParameterError(f"anchor_length must be > 0, got {anchor_length!r}")
        self.V, self.F = V, F
        self.n, self.m = n, m = V.shape[0], F.shape[0]
        agB, Wl, area, bad = _triangle_operators(V, F)
        if bad.all():
            raise BadMeshError(f"garment: all {m} triangles are degenerate")
        self.degenerate = np.flatnonzero(bad)
        self.area = area
        self._agB = agB  # a_k grad B_i
        mass = np.bincount(F.ravel(), weights=np.repeat(area / 3.0, 3), minlength=n)
        floor = 1e-6 * float(mass[mass > 0].mean())
        self.mass = np.maximum(mass, floor)
        self.lam = 1.0 / float(anchor_length) ** 2
        rows = np.repeat(F, 3, axis=1).ravel()
        cols = np.tile(F, (1, 3)).ravel()
        diag = np.arange(n)
        K = sp.csc_matrix(
            (np.concatenate([Wl.ravel(), self.lam * self.mass]),
             (np.concatenate([rows, diag]), np.concatenate([cols, diag]))),
            shape=(n, n),
        )
        K.sum_duplicates()
        self.K = K
        # the divergence operator B (n x 3m): rhs[v, r] = sum over the
        # corners (k, i) at v of sum_s T_k[r, s] a_k gB_ki[s], i.e.
        # B[v, s m + k] = sum_i [F_ki = v] a_k gB_ki[s], applied to
        # T[k, r, s] laid out as (s m + k, r)
        # (built as CSC directly: column s m + k holds triangle k's three
        # corners, no sorting)
        self._div = sp.csc_matrix(
            (self._agB.transpose(2, 0, 1).ravel(), np.tile(F.ravel(), 3),
             np.arange(0, 9 * m + 1, 3)), shape=(n, 3 * m))
        self._lu = factorize(K, backend)
        self.backend = self._lu.backend
        self.factor_seconds = time.perf_counter() - t0

    def solve(self, T, anchors) -> np.ndarray:
        """New vertex positions.

        Parameters
        ----------
        T : (m, 3, 3) float
            target transform of every garment triangle.
        anchors : (n, 3) float
            anchor position of every vertex.

        Returns
        -------
        (n, 3) float64
        """
        T = np.asarray(T, dtype=np.float64)
        if T.shape != (self.m, 3, 3):
            raise BadParameterError(f"expected ({self.m}, 3, 3) transforms, got {T.shape}")
        anchors = np.asarray(anchors, dtype=np.float64)
        if anchors.shape != (self.n, 3):
            raise BadParameterError(f"expected ({self.n}, 3) anchors, got {anchors.shape}")
        Ts = np.ascontiguousarray(np.transpose(T, (2, 0, 1))).reshape(3 * self.m, 3)
        rhs = self._div @ Ts + (self.lam * self.mass)[:, None] * anchors
        return self._lu.solve(rhs)

    def neighbours(self) -> sp.csr_matrix:
        """Row-normalised vertex adjacency (n x n), from the matrix's pattern."""
        K = self.K.tocsr()
        A = sp.csr_matrix((np.ones(K.indices.shape[0]), K.indices, K.indptr), shape=K.shape)
        A.setdiag(0.0)
        A.eliminate_zeros()
        deg = np.asarray(A.sum(axis=1)).ravel()
        return (sp.diags(1.0 / np.maximum(deg, 1)) @ A).tocsr()


def _neighbour_operator(F, n):
    """Row-normalised vertex adjacency (n x n, csr)."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    e = np.concatenate([e, e[:, ::-1]])
    A = sp.csr_matrix((np.ones(e.shape[0]), (e[:, 0], e[:, 1])), shape=(n, n))
    A.data[:] = 1.0
    deg = np.asarray(A.sum(axis=1)).ravel()
    return (sp.diags(1.0 / np.maximum(deg, 1)) @ A).tocsr()


def resolve_penetration(V, F, body: SurfaceQuery, *, clearance: float = CLEARANCE,
                        rounds: int = 4, spread: int = 4, falloff: float = 0.7,
                        neighbours=None, exact_far: bool = True) -> tuple[np.ndarray, dict]:
    """Push a garment out of a body (module notes, item 4).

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
    A = neighbours if neighbours is not None else _neighbour_operator(F, n)
    moved = np.zeros(n, dtype=bool)
    max_push = 0.0
    tol = 1e-6 * max(clearance, 1e-3)
    # the first round queries only the vertices that may be within the
    # contact distance of the body or inside it (a conservative grid bound,
    # SurfaceQuery.candidates); the others are outside, farther than
    # clearance, and need no push.  Later rounds query those that moved.
    contact = _contact_distance(clearance)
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
    for _ in range(int(rounds)):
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
        _spread(A, p, d, int(spread), float(falloff))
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
    # last: project whatever is still inside onto closest point + clearance
    projected = np.zeros(n, dtype=bool)
    for _ in range(3):
        bad = np.flatnonzero(sd_all < 0)
        if bad.size == 0:
            break
        pts, nrm, _ = body.closest(V[bad])
        V[bad] = pts + max(clearance, 1e-4) * nrm
        projected[bad] = moved[bad] = True
        sd_all[bad] = body.signed_distance(V[bad])
    info = {"moved": int(moved.sum()), "projected": int(projected.sum()), "max_push": max_push}
    unknown = np.isnan(sd_all)
    # every vertex left unqueried is at least this far outside
    info["unqueried_bound"] = float(lb[unknown].min()) if unknown.any() else float("inf")
    if exact_far:
        far = np.flatnonzero(np.isnan(sd_all))
        if far.size:
            sd_all[far] = body.signed_distance(V[far])
    return V, sd_all, info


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
    _SPREAD_KERNEL(A.indptr.astype(np.int64), A.indices.astype(np.int64),
                   np.asarray(A.data, dtype=np.float64), p, d,
                   np.flatnonzero(p > 0), int(rings), float(falloff))


def _contact_distance(clearance: float) -> float:
    """Distance within which :func:`resolve_penetration` queries exactly."""
    return clearance + max(1e-6 * max(clearance, 1e-3), 1e-4) + 1e-3


class TransferResult:
    """Result of one transfer.

    Attributes
    ----------
    V : (n, 3) float64
        transferred vertices (the garment's faces are unchanged).
    V_solved : (n, 3) float64
        before penetration resolution.
    mode : str
    beta : (x,) float64 or None
        coefficients used (``"predicted"`` mode).
    signed_distance : (n,) float64 or None
        of ``V`` to the target body (when collisions were resolved).
    stats : dict
        JSON-serialisable counts (inside at 0/1/2/5 mm, moved, projected).
    timings : dict
        seconds per stage: correspondence, factorisation, solve, collision.

    ``signed_distance`` of the vertices that the collision step's grid bound
    found far outside the body (not queried there) is computed, exactly, on
    first access (``fill_signed_distance``, called once with the array that
    has NaN there); so is ``stats["min_signed_distance"]`` when no vertex is
    within the contact distance (``lazy_min_signed_distance``).  The values
    are those of a full query.
    """

    def __init__(self, V, V_solved, mode, beta=None, signed_distance=None, stats=None,
                 timings=None, *, fill_signed_distance=None, lazy_min_signed_distance=False):
        self.V, self.V_solved, self.mode, self.beta = V, V_solved, mode, beta
        self._sd = signed_distance
        self._fill = fill_signed_distance
        self._stats = {} if stats is None else stats
        self._lazy_min = bool(lazy_min_signed_distance)
        self.timings = {} if timings is None else timings

    @property
    def stats(self) -> dict:
        if self._lazy_min:
            self._lazy_min = False
            self._stats["min_signed_distance"] = float(self.signed_distance.min())
        return self._stats

    @stats.setter
    def stats(self, value):
        self._stats, self._lazy_min = value, False

    @property
    def signed_distance(self) -> np.ndarray | None:
        if self._fill is not None:
            self._sd = self._fill(self._sd)
            self._fill = None
        return self._sd

    @signed_distance.setter
    def signed_distance(self, value):
        self._sd, self._fill = value, None

    def __repr__(self):
        return (f"TransferResult(mode={self.mode!r}, vertices={np.shape(self.V)[0]}, "
                f"stats={self.stats!r})")


class GarmentTransfer:
    """One standard garment on the standard body, ready to be transferred
    to any number of target bodies: correspondence and factorisation are
    done once here; :meth:`to_body` costs one body transform, three
    back-substitutions and the collision step.

    Parameters
    ----------
    V_standard_body : (n_b, 3) float, F_body : (t_m, 3) int
    V_garment : (n, 3) float, F_garment : (m, 3) int
        the new garment on the standard body.
    anchor_length : float
        see :class:`GarmentSolver`.
    overlap : bool
        factorise in a second thread while the correspondence is computed
        (``timings`` then holds each stage's own duration; they overlap).
        Off by default: it saves the correspondence time on an idle
        multi-core machine but raises peak memory (a second malloc arena;
        measured 525 -> 948 MiB over six 78k-vertex transfers).
    backend : str, optional
        sparse factorisation (see :class:`GarmentSolver`).
    """

    def __init__(self, V_standard_body, F_body, V_garment, F_garment, *,
                 anchor_length: float = ANCHOR_LENGTH, overlap: bool = False,
                 backend: str | None = None):
        self.Vb, self.Fb = validate_mesh(V_standard_body, F_body, "standard body")
        self.Vg, self.Fg = validate_mesh(V_garment, F_garment, "garment")
        if not (anchor_length > 0 and np.isfinite(anchor_length)):
            raise BadParameterError(f"anchor_length must be > 0, got {anchor_length!r}")
        self._body_frames = None
        self._body_hashes = None
        self._features = {}
        self._field_solvers = {}
        self._offsets = None
        self._symmetric = {}
        #: (model, settings, displacement) of the last field evaluated
        #: (the model held, so that `is` identifies it)
        self._field_cache = None
        #: (model, kappa, likeness points, misses) of the last likeness measured
        self._likeness_cache = None
        if overlap:
            # the factorisation runs beside the correspondence's KD-tree
            # queries; the results do not depend on it (SuperLU releases the
            # GIL; with CHOLMOD the benchmark measured no gain)
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(max_workers=1) as pool:
                fut = pool.submit(GarmentSolver, self.Vg, self.Fg, anchor_length=anchor_length,
                                  backend=backend)
                t_corr = self._correspond()
                self.solver = fut.result()
        else:
            t_corr = self._correspond()
            self.solver = GarmentSolver(self.Vg, self.Fg, anchor_length=anchor_length,
                                        backend=backend)
        self.timings = {"correspondence": t_corr, "factorisation": self.solver.factor_seconds}
        self.neighbours = self.solver.neighbours()

    def _correspond(self) -> float:
        """Pass 2 for the garment's triangles and vertices; returns seconds."""
        t0 = time.perf_counter()
        self.cb = face_centroids(self.Vb, self.Fb)
        self.tree = cKDTree(self.cb, leafsize=32, balanced_tree=False, compact_nodes=False)
        _, g2b = self.tree.query(face_centroids(self.Vg, self.Fg), k=1, workers=-1)
        self.garment_to_body = np.asarray(g2b, dtype=np.int64)
        # a vertex takes the body triangle of one of its faces (any: they are
        # neighbours); isolated vertices query the tree
        n, m = self.Vg.shape[0], self.Fg.shape[0]
        vface = np.full(n, -1, dtype=np.int64)
        vface[self.Fg.ravel()] = np.repeat(np.arange(m), 3)
        v2b = np.where(vface >= 0, self.garment_to_body[np.maximum(vface, 0)], -1)
        lone = np.flatnonzero(vface < 0)
        if lone.size:
            v2b[lone] = self.tree.query(self.Vg[lone], k=1)[1]
        self.vertex_to_body = v2b
        return time.perf_counter() - t0

    @property
    def body_frames(self) -> FrameInverse:
        """Frame inverses of the standard body (for the body transform), built once."""
        if self._body_frames is None:
            self._body_frames = FrameInverse(self.Vb, self.Fb)
        return self._body_frames

    def features(self, model: DeformationModel) -> np.ndarray:
        """:func:`garment_features` with the model's regions and coverage threshold."""
        # keyed by what the features depend on (not id(model): ids of freed
        # models are reused, and models differ in regions and threshold)
        key = (np.asarray(model.region_edges, dtype=np.float64).tobytes(),
               float(model.params["max_distance"]))
        if key not in self._features:
            body = BodyPair.from_arrays(self.Vb, self.Vb, self.Fb,
                                        region_edges=model.region_edges.astype(np.float64))
            corr = garment_body_correspondence(self.Vb, self.Fb, self.Vg, self.Fg,
                                               max_distance=float(model.params["max_distance"]),
                                               body_tree=self.tree)
            self._features[key] = garment_features(body, corr, self.Vg, self.Fg)
        return self._features[key]

    def _check_model(self, model, V_target_body, mode):
        if model is None:
            raise BadParameterError(f"mode '{mode}' needs a deformation model")
        if self._body_hashes is None:
            self._body_hashes = mesh_hashes(self.Vb, self.Fb)
        model.check_bodies(self.Vb, self.Fb, V_target_body, self.Fb,
                           standard_hashes=self._body_hashes)

    def field_anchor(self, anchor_length: float | None = None, anchor_loose: float | None = None) -> float:
        """This garment's anchor length (m) in mode ``field``: ``anchor_length``
        (default ``FIELD_ANCHOR_LENGTH``) where the median of its vertices'
        distances to the standard body is ``FIELD_ANCHOR_OFFSETS[0]`` or less,
        ``anchor_loose`` (default ``FIELD_ANCHOR_LOOSE``) where it is
        ``FIELD_ANCHOR_OFFSETS[1]`` or more, linear between; ``anchor_loose``
        0: ``anchor_length`` whatever the garment."""
        a = FIELD_ANCHOR_LENGTH if anchor_length is None else check_field_anchor(anchor_length)
        b = FIELD_ANCHOR_LOOSE if anchor_loose is None else check_field_loose(anchor_loose)
        if b == 0 or b == a:
            return a
        o0, o1 = FIELD_ANCHOR_OFFSETS
        t = min(1.0, max(0.0, (float(np.median(self.offsets())) - o0) / (o1 - o0)))
        return float(a + (b - a) * t)

    def field_solver(self, anchor_length: float | None = None) -> GarmentSolver:
        """The reconstruction system of mode ``field`` with this anchor length
        (default: :meth:`field_anchor`, this garment's at the defaults),
        factorised on first use and kept (one per anchor length)."""
        a = self.field_anchor() if anchor_length is None else check_field_anchor(anchor_length)
        if a not in self._field_solvers:
            self._field_solvers[a] = GarmentSolver(self.Vg, self.Fg, anchor_length=a,
                                                   backend=self.solver.backend)
        return self._field_solvers[a]

    def offsets(self) -> np.ndarray:
        """Each garment vertex's distance to the standard body (n,), measured
        once (mode ``field`` with an offset scale)."""
        if self._offsets is None:
            self._offsets = SurfaceQuery(self.Vb, self.Fb, what="standard body").distance(self.Vg)
        return self._offsets

    def _model_offsets(self, model: DeformationModel) -> np.ndarray:
        """The model's field-sample offsets; a model file of format version 2
        has none, and they are measured here on the standard body (which
        the model was checked to be learned on) and kept on the model."""
        off = np.asarray(model.field_offsets)
        if off.shape[0] != np.asarray(model.field_points).shape[0]:
            q = SurfaceQuery(self.Vb, self.Fb, what="standard body")
            model.field_offsets = q.distance(np.asarray(model.field_points, dtype=np.float64)).astype(np.float32)
            off = model.field_offsets
        return off

    def looseness_likeness(self, model: DeformationModel, scale: float) -> np.ndarray:
        """Each training style's likeness to this garment in looseness, (k,)
        in the order of ``model.style_names``: ``exp(-d_i^2 / (2 s^2))``,
        ``d_i^2`` the mean over the height bands where both the garment and
        style i have cloth of ``((l_g - l_i) / spread)^2``, ``l`` the mean
        distance of the cloth off the body in the band (the looseness
        features of mode predicted, :func:`garment_features`) and
        ``spread`` its standard deviation over the styles with cloth there;
        1 where they share no band (or a band's spread is 0).  ``scale`` s
        0: all 1."""
        return np.exp(self._looseness_log(model, scale))

    def _looseness_log(self, model: DeformationModel, scale: float) -> np.ndarray:
        """The log of :meth:`looseness_likeness`, ``-d_i^2 / (2 s^2)``."""
        s = check_field_looseness(scale)
        FI = np.asarray(model.train_features, dtype=np.float64)
        k = FI.shape[0]
        if s == 0 or k == 0:
            return np.zeros(k)
        nr = FI.shape[1] // 2
        L = FI[:, :nr]
        g = np.asarray(self.features(model), dtype=np.float64)[:nr]
        has = L > 0
        spread = np.array([L[has[:, j], j].std() if has[:, j].sum() > 1 else 0.0 for j in range(nr)])
        use = has & (g > 0)[None, :] & (spread > 0)[None, :]
        z2 = np.where(use, ((L - g[None, :]) / np.where(spread > 0, spread, 1.0)[None, :]) ** 2, 0.0)
        n = use.sum(axis=1)
        d2 = np.where(n > 0, z2.sum(axis=1) / np.maximum(n, 1), 0.0)
        return -0.5 * d2 / s ** 2

    def style_weights(self, model: DeformationModel, style_scale: float | None = None,
                      style_radius: float | None = None, offset_scale: float | None = None,
                      looseness_scale: float | None = None) -> np.ndarray | None:
        """The likeness of each training style to this garment around each of
        its vertices, (n, k) in the order of ``model.style_names``, or None
        where the field weighs every style alike (scale 0, or a model file
        without per-style counts).

        At the garment points of :func:`field_sample_indices` (one per
        ``FIELD_LIKENESS_CELL`` cube), style i's miss is ``c_i(p) = min(1,
        d^2 / sigma^2)``, d the distance from p to the style's nearest
        sample in the field's metric (place, and the offset from the skin
        scaled by sigma / tau where ``offset_scale`` tau > 0, default
        ``FIELD_OFFSET_SCALE``): 0 where the style has cloth there, as far
        off the skin, 1 where it has none within sigma.  ``D_i(p)`` is its
        Gaussian average over the points within ``style_radius`` R
        (default ``FIELD_STYLE_RADIUS``; standard deviation R / 2; R = 0:
        the mean over the whole garment), and the weight ``exp(-(D_i(p) -
        min_j D_j(p)) / h)``, h the style scale (default
        ``FIELD_STYLE_SCALE``): around every point the likest style weighs
        1, so a garment unlike every style still takes its field from the
        likest ones.  Each vertex takes its nearest point's weights.  With
        ``looseness_scale`` > 0 (default ``FIELD_LOOSENESS_SCALE``) each
        style's weights are also times its :meth:`looseness_likeness`, and
        each vertex's row divided by its largest again."""
        h = FIELD_STYLE_SCALE if style_scale is None else check_field_style(style_scale)
        sl = FIELD_LOOSENESS_SCALE if looseness_scale is None else check_field_looseness(looseness_scale)
        R = FIELD_STYLE_RADIUS if style_radius is None else check_field_radius(style_radius)
        tau = FIELD_OFFSET_SCALE if offset_scale is None else check_field_offset(offset_scale)
        if h == 0 or model.field_counts is None:
            return None
        from gst_filters.transfer.model import field_sample_indices

        kap = FIELD_SIGMA / tau if tau > 0 else 0.0
        # the misses depend on the model and the offset scale only: the
        # tuning's whole-garment likeness and the field's local one share them
        cached = self._likeness_cache
        if cached is not None and cached[0] is model and cached[1] == kap:
            sub, C = cached[2], cached[3]
        else:
            trees = _style_trees(model, kap, self._model_offsets(model))
            sub = field_sample_indices(self.Vg, self.Fg, cell=FIELD_LIKENESS_CELL)
            Pq = np.c_[self.Vg[sub], kap * self.offsets()[sub]] if kap > 0 else self.Vg[sub]
            C = np.ones((sub.shape[0], len(trees)))
            for i, tr in enumerate(trees):
                if tr is not None:
                    d, _ = tr.query(Pq, k=1)  # (one thread: a few thousand points)
                    C[:, i] = np.minimum(1.0, (d / FIELD_SIGMA) ** 2)
            self._likeness_cache = (model, kap, sub, C)
        if R > 0:
            pts = self.Vg[sub]
            ptree = cKDTree(pts)
            pairs = ptree.sparse_distance_matrix(ptree, R, output_type="ndarray")
            g = np.exp(-0.5 * (pairs["v"] / (0.5 * R)) ** 2)  # every point pairs with itself
            G = sp.coo_matrix((g, (pairs["i"], pairs["j"])), shape=(sub.shape[0],) * 2)
            D = (G @ C) / np.bincount(pairs["i"], weights=g, minlength=sub.shape[0])[:, None]
            W = np.exp(-(D - D.min(axis=1, keepdims=True)) / h)
            if sl > 0:
                W = _times_likeness(W, D, h, self._looseness_log(model, sl))
            _, nn = ptree.query(self.Vg, k=1, workers=-1)
            return W[nn]
        D = C.mean(axis=0)
        w = np.exp(-(D - D.min()) / h)
        if sl > 0:
            w = _times_likeness(w[None, :], D[None, :], h, self._looseness_log(model, sl))[0]
        return np.broadcast_to(w, (self.Vg.shape[0], C.shape[1]))

    def mirror_ok(self, V_target_body, query: SurfaceQuery | None = None) -> bool:
        """Whether both bodies are mirror-symmetric about x = 0
        (:func:`mirror_symmetric`; each body's answer kept, ``query`` a
        prepared query structure of the target body)."""
        V = np.ascontiguousarray(V_target_body, dtype=np.float64)
        if "standard" not in self._symmetric:
            self._symmetric["standard"] = mirror_symmetric(self.Vb, self.Fb)
        key = hashlib.sha1(V.tobytes()).hexdigest()
        if key not in self._symmetric:
            self._symmetric[key] = mirror_symmetric(V, self.Fb, query=query)
        return self._symmetric["standard"] and self._symmetric[key]

    def body_field(self, V_target_body, *, model: DeformationModel | None = None,
                   mode: str = "mean", body_Q=None):
        """One 3x3 per body triangle for ``mode``; returns ``(D, beta)``."""
        if mode not in MODES:
            raise BadParameterError(f"mode '{mode}' is not one of " + ", ".join(MODES))
        t = self.Fb.shape[0]
        if mode in ("identity", "field"):
            if mode == "field":
                self._check_model(model, V_target_body, mode)
            return np.broadcast_to(np.eye(3), (t, 3, 3)), None
        if mode == "body":
            if body_Q is None:
                body_Q = self.body_frames.transforms(V_target_body).Q
            return body_Q, None
        self._check_model(model, V_target_body, mode)
        if mode == "mean":
            return model.reconstruct(None), None
        beta = model.predict_coefficients(self.features(model))
        return model.reconstruct(beta), beta

    def to_body(self, V_target_body, *, model: DeformationModel | None = None,
                mode: str = "mean", clearance: float | None = CLEARANCE,
                body: SurfaceQuery | None = None,
                field_anchor_length: float | None = None,
                field_anchor_loose: float | None = None,
                field_offset_scale: float | None = None,
                field_slope_ridge: float | None = None,
                field_style_scale: float | None = None,
                field_style_radius: float | None = None,
                field_looseness_scale: float | None = None,
                field_mirror: bool | None = None,
                field_tune: bool | None = None,
                field_neighbours: int | None = None) -> TransferResult:
        """Transfer the garment to one target body.

        Parameters
        ----------
        V_target_body : (n_b, 3) float
            the target body (the standard body's topology).
        model : DeformationModel, optional
            required for ``"mean"`` and ``"predicted"``; it must have been
            learned on these two bodies (else :class:`BadModelError`).
        mode : {"mean", "predicted", "body", "identity", "field"}
        clearance : float or None
            penetration resolution with this clearance; None skips it.
        body : SurfaceQuery, optional
            a prepared query structure of the target body.
        field_anchor_length : float, optional
            mode ``"field"``: the anchor length (m) of its reconstruction
            of a tight garment (default ``FIELD_ANCHOR_LENGTH``; see
            :meth:`field_anchor`); ignored by the other modes.
        field_anchor_loose : float, optional
            mode ``"field"``: the anchor length (m) of a loose garment
            (default ``FIELD_ANCHOR_LOOSE``; 0: ``field_anchor_length`` for
            every garment); ignored by the other modes.
        field_offset_scale : float, optional
            mode ``"field"``: the width (m) of its kernel in the offset from
            the skin (default ``FIELD_OFFSET_SCALE``; 0: space alone);
            ignored by the other modes.
        field_slope_ridge : float, optional
            mode ``"field"``: the ridge on the slopes of its local-linear
            fit (default ``FIELD_SLOPE_RIDGE``; 0: the kernel mean);
            ignored by the other modes.
        field_style_scale : float, optional
            mode ``"field"``: the scale of the training styles' likeness to
            the garment (default ``FIELD_STYLE_SCALE``; 0: every style alike;
            :meth:`style_weights`); ignored by the other modes.
        field_style_radius : float, optional
            mode ``"field"``: the radius (m) over the garment of that
            likeness (default ``FIELD_STYLE_RADIUS``; 0: one likeness per
            style for the whole garment); ignored by the other modes.
        field_looseness_scale : float, optional
            mode ``"field"``: the scale of the styles' likeness to the
            garment in looseness, on top of that likeness (default
            ``FIELD_LOOSENESS_SCALE``; 0: off;
            :meth:`looseness_likeness`); ignored by the other modes.
        field_mirror : bool, optional
            mode ``"field"``: add the training cloth's mirror images to the
            field where both bodies are mirror-symmetric about x = 0
            (default ``FIELD_MIRROR``; :meth:`mirror_ok`; ``stats``
            ``field_mirrored`` says whether it did); ignored by the other
            modes.
        field_tune : bool, optional
            mode ``"field"``: where the model has a tuning table
            (:mod:`.tuning`), the loose anchor length is the table's choice
            for this garment instead of ``field_anchor_loose`` (and, where
            the table's candidates carry tight anchor lengths, its choice's
            instead of ``field_anchor_length`` unless that is the
            transfer's own; default ``FIELD_TUNE``; ``stats``
            ``field_anchor_loose``, ``field_anchor_tight`` and
            ``field_tuned_on`` say what it chose and from which styles);
            ignored by the other modes.
        field_neighbours : int, optional
            mode ``"field"``: the kernel's neighbour count, the nearest
            training samples each point's field is fitted from (default
            ``FIELD_NEIGHBOURS``); ignored by the other modes.
        """
        V_t, _ = validate_mesh(V_target_body, self.Fb, "target body")
        if V_t.shape != self.Vb.shape:
            raise BadMeshError(
                f"target body has {V_t.shape[0]} vertices, the standard body {self.Vb.shape[0]}: "
                "the two bodies must share one topology"
            )
        if mode == "field":
            tau = FIELD_OFFSET_SCALE if field_offset_scale is None else check_field_offset(field_offset_scale)
            ridge = FIELD_SLOPE_RIDGE if field_slope_ridge is None else check_field_slope(field_slope_ridge)
            h_style = FIELD_STYLE_SCALE if field_style_scale is None else check_field_style(field_style_scale)
            r_style = FIELD_STYLE_RADIUS if field_style_radius is None else check_field_radius(field_style_radius)
            s_loose = (FIELD_LOOSENESS_SCALE if field_looseness_scale is None
                       else check_field_looseness(field_looseness_scale))
            mirror = FIELD_MIRROR if field_mirror is None else check_field_mirror(field_mirror)
            tune = FIELD_TUNE if field_tune is None else check_field_tune(field_tune)
            n_nb = FIELD_NEIGHBOURS if field_neighbours is None else check_field_neighbours(field_neighbours)
        t0 = time.perf_counter()
        D, beta = self.body_field(V_t, model=model, mode=mode)
        T = D[self.garment_to_body]
        # the body displacement at each vertex's body triangle j (only the
        # centroids used: the same bits as face_centroids(V_t)[j])
        j = self.vertex_to_body
        Fj = self.Fb[j]
        anchors = self.Vg + ((V_t[Fj[:, 0]] + V_t[Fj[:, 1]] + V_t[Fj[:, 2]]) / 3.0 - self.cb[j])
        if mode == "field":
            tuned = untuned = None
            if tune and model is not None and model.tuning_terms is not None:
                from gst_filters.transfer.tuning import choose_loose

                tuned = choose_loose(self, model, offset_scale=tau, looseness_scale=s_loose)
                if tuned is not None:
                    field_anchor_loose = tuned[0]
                    if tuned[2] is not None:  # a table that tunes the tight length too
                        field_anchor_length = tuned[2]
                else:
                    untuned = "the model's tuning table lacks this garment's likest styles"
            t_f = time.perf_counter()
            a_len = self.field_anchor(field_anchor_length, field_anchor_loose)
            solver = self.field_solver(a_len)
            t0 += time.perf_counter() - t_f  # its factorisation is not the solve
            if tau > 0:
                off = dict(offsets=self.offsets(), sample_offsets=self._model_offsets(model), offset_scale=tau)
            else:
                off = {}
            mirrored = mirror and self.mirror_ok(V_t, body)
            # the field does not depend on the anchor length: transfers that
            # differ only in it (the tuning's candidates) evaluate it once
            key = (tau, ridge, h_style, r_style, s_loose, mirrored, n_nb, hashlib.sha1(V_t.tobytes()).hexdigest())
            cached = self._field_cache
            if cached is not None and cached[0] is model and cached[1] == key:
                disp = cached[2]
            else:
                disp = displacement_field(
                    model, self.Vg, fallback=anchors - self.Vg, slope_ridge=ridge, mirror=mirrored,
                    neighbours=n_nb, style_weights=self.style_weights(model, h_style, r_style, tau, s_loose),
                    **off)
                self._field_cache = (model, key, disp)
            anchors = self.Vg + disp
        else:
            solver = self.solver
        Vs = solver.solve(T, anchors)
        timings = dict(self.timings)
        if mode == "field":  # the factorisation this result used
            timings["factorisation"] = solver.factor_seconds
        timings["solve"] = time.perf_counter() - t0
        stats = {"degenerate_garment_faces": int(self.solver.degenerate.shape[0])}
        if mode == "field":
            stats["field_mirrored"] = bool(mirrored)
            stats["field_anchor_length"] = a_len
            if tuned is not None:
                stats["field_anchor_loose"] = tuned[0]
                if tuned[2] is not None:  # the tuned tight length (a_len: the garment's own from it)
                    stats["field_anchor_tight"] = tuned[2]
                stats["field_tuned_on"] = list(tuned[1])
            elif untuned:
                stats["field_untuned"] = untuned
        sd = None
        V = Vs
        if clearance is not None:
            t1 = time.perf_counter()
            q = body if body is not None else SurfaceQuery(V_t, self.Fb, what="target body")
            V, sd, info = resolve_penetration(Vs, self.Fg, q, clearance=float(clearance),
                                              neighbours=self.neighbours, exact_far=False)
            far = np.flatnonzero(np.isnan(sd))
            known = sd[np.isfinite(sd)]
            bound = info.pop("unqueried_bound")
            fill = None
            if far.size:
                def fill(sd_, V_=V, far_=far, q_=q):
                    sd_ = sd_.copy()
                    sd_[far_] = q_.signed_distance(V_[far_])
                    return sd_
            stats.update(info)
            stats.update(inside_counts(sd))  # far vertices (NaN) are outside
            # exact when some queried vertex is nearer than every unqueried
            # one can be; else left to the first read of ``stats``
            lazy_min = bool(far.size) and not (known.size and known.min() <= bound)
            if not lazy_min:
                stats["min_signed_distance"] = float(np.nanmin(sd))
            timings["collision"] = time.perf_counter() - t1
            return TransferResult(V=V, V_solved=Vs, mode=mode, beta=beta, signed_distance=sd,
                                  stats=stats, timings=timings, fill_signed_distance=fill,
                                  lazy_min_signed_distance=lazy_min)
        return TransferResult(V=V, V_solved=Vs, mode=mode, beta=beta, signed_distance=sd,
                              stats=stats, timings=timings)


def transfer_garment(V_standard_body, V_target_body, F_body, V_garment, F_garment, *,
                     model: DeformationModel | None = None, mode: str = "mean",
                     clearance: float | None = CLEARANCE,
                     anchor_length: float = ANCHOR_LENGTH) -> TransferResult:
    """Transfer one garment to one target body in a single call (a
    :class:`GarmentTransfer` used once).  See :meth:`GarmentTransfer.to_body`."""
    if mode not in MODES:
        raise BadParameterError(f"mode '{mode}' is not one of " + ", ".join(MODES))
    if mode in ("mean", "predicted", "field") and model is None:
        raise BadParameterError(f"mode '{mode}' needs a deformation model")
    if model is not None:
        Vb = np.asarray(V_standard_body)
        model.check_bodies(Vb, F_body, V_target_body, F_body)
    gt = GarmentTransfer(V_standard_body, F_body, V_garment, F_garment, anchor_length=anchor_length)
    return gt.to_body(V_target_body, model=model, mode=mode, clearance=clearance)


def displacement_field(model: DeformationModel, P, *, fallback=None,
                       sigma: float = FIELD_SIGMA, neighbours: int = FIELD_NEIGHBOURS,
                       offsets=None, sample_offsets=None, offset_scale: float = 0.0,
                       slope_ridge: float = 0.0, sample_weights=None, style_weights=None,
                       mirror: bool = False) -> np.ndarray:
    """The learned displacement at points ``P`` on the standard body's side
    (mode ``field``), (k, 3) float64.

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
    :meth:`GarmentTransfer.style_weights`); the neighbours stay the nearest
    in place (and offset).

    ``mirror``: every sample's mirror image about x = 0 (the point and its
    displacement with x negated, the same offset, style and weight) is a
    sample too; for bodies that are both mirror-symmetric (the transfer
    checks, :meth:`GarmentTransfer.mirror_ok`)."""
    pts = np.asarray(model.field_points, dtype=np.float64)
    n_s = pts.shape[0]
    if n_s == 0:
        raise BadModelError(f"model {model.source}: has no displacement-field samples")
    P = np.asarray(P, dtype=np.float64).reshape(-1, 3)
    tau = check_field_offset(offset_scale)
    ridge = check_field_slope(slope_ridge)
    mirror = check_field_mirror(mirror)
    flip = np.array([-1.0, 1.0, 1.0])
    if mirror:
        pts = np.r_[pts, pts * flip]
    # one tree per metric, kept on the model (a transfer to many bodies or
    # of many garments with one model builds it once)
    trees = getattr(model, "_field_trees", None)
    if trees is None:
        trees = model._field_trees = {}
    if tau > 0:
        so = np.asarray(model.field_offsets if sample_offsets is None else sample_offsets, dtype=np.float64)
        if offsets is None or so.shape != (n_s,):
            raise BadParameterError("displacement_field: an offset scale needs the offsets of the points and of "
                                    f"the model's {n_s} samples")
        o = np.asarray(offsets, dtype=np.float64).reshape(-1)
        if o.shape[0] != P.shape[0]:
            raise BadParameterError(f"displacement_field: {o.shape[0]} offsets for {P.shape[0]} points")
        kap = float(sigma) / tau
        if mirror:
            so = np.r_[so, so]
        key = (kap, mirror, hashlib.sha1(so.tobytes()).hexdigest())
        if key not in trees:
            trees[key] = cKDTree(np.c_[pts, kap * so])
        tree, Q = trees[key], np.c_[P, kap * o]
    else:
        key = (0.0, mirror)
        if key not in trees:
            trees[key] = cKDTree(pts)
        tree, Q = trees[key], P
    k = int(min(neighbours, pts.shape[0]))
    sw = None
    if sample_weights is not None:
        sw = np.asarray(sample_weights, dtype=np.float64).reshape(-1)
        if sw.shape[0] != n_s or not (np.isfinite(sw).all() and (sw >= 0).all()):
            raise BadParameterError(f"displacement_field: sample weights must be {n_s} numbers >= 0")
        if mirror:
            sw = np.r_[sw, sw]
    W = style = None
    if style_weights is not None:
        counts = getattr(model, "field_counts", None)
        if counts is None:
            raise BadParameterError("displacement_field: style weights need a model with the samples' count per "
                                    "style (model format 4)")
        counts = np.asarray(counts, dtype=np.int64)
        W = np.asarray(style_weights, dtype=np.float64)
        if W.shape != (P.shape[0], counts.shape[0]) or not (np.isfinite(W).all() and (W >= 0).all()):
            raise BadParameterError(f"displacement_field: style weights must be ({P.shape[0]}, {counts.shape[0]}) "
                                    "numbers >= 0 (one per point and style)")
        style = np.repeat(np.arange(counts.shape[0]), counts)
        if mirror:
            style = np.r_[style, style]
    disp = np.asarray(model.field_displacements, dtype=np.float64)
    if mirror:
        disp = np.r_[disp, disp * flip]
    fb_w = 1e-3 if fallback is not None else 0.0
    fb = None if fallback is None else np.asarray(fallback, dtype=np.float64).reshape(-1, 3)
    out = np.empty((P.shape[0], 3))
    # block by block of points: every point's value depends on its own
    # neighbours only, so the blocks give the same numbers as one pass, and
    # the (points, neighbours) arrays stay a block's (the 78k gown: 244 MiB
    # at its peak in one pass)
    for a in range(0, P.shape[0], _FIELD_BLOCK):
        b = min(P.shape[0], a + _FIELD_BLOCK)
        dist, idx = tree.query(Q[a:b], k=k, workers=-1)
        dist, idx = dist.reshape(b - a, k), idx.reshape(b - a, k)
        w = np.exp(-0.5 * (dist / float(sigma)) ** 2)
        if sw is not None:
            w = w * sw[idx]
        if W is not None:
            w = w * np.take_along_axis(W[a:b], style[idx], axis=1)
        fbb = None if fb is None else fb[a:b]
        if ridge > 0:
            out[a:b] = _local_linear(tree.data, Q[a:b], idx, w, disp, float(sigma), ridge, fbb, fb_w)
            continue
        num = np.einsum("ik,ikc->ic", w, disp[idx])
        den = w.sum(axis=1)
        if fbb is not None:
            num += fb_w * fbb
            den = den + fb_w
        out[a:b] = num / np.maximum(den, 1e-300)[:, None]
    return out


def _style_trees(model: DeformationModel, kap: float, sample_offsets) -> list:
    """One KD-tree per training style over its field samples in the field's
    metric (place, and ``kap`` times the offset), kept on the model; None
    for a style without samples."""
    cache = getattr(model, "_style_trees", None)
    if cache is None:
        cache = model._style_trees = {}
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


#: points per block of the local-linear fit (bounds its memory: a block
#: holds (points, neighbours, 5) float64 twice)
_LL_BLOCK = 8192
#: points per block of :func:`displacement_field` (its neighbour queries,
#: weights and fit)
_FIELD_BLOCK = 8192


def _local_linear(S, Q, idx, w, disp, sigma, ridge, fallback, fb_w):
    """The value at each query point ``Q`` (n, m) of the weighted affine fit
    to the displacements ``disp[idx]`` of its neighbours ``S[idx]`` (see
    :func:`displacement_field`); ``fallback`` a sample at the point itself
    with weight ``fb_w`` (or None)."""
    n, m = Q.shape
    out = np.empty((n, 3))
    p = m + 1
    diag = np.arange(1, p)
    for a in range(0, n, _LL_BLOCK):
        b = min(n, a + _LL_BLOCK)
        wb = w[a:b]
        X = np.empty(wb.shape + (p,))
        X[..., 0] = 1.0
        X[..., 1:] = (S[idx[a:b]] - Q[a:b, None, :]) / sigma
        Xw = X * wb[..., None]
        Xt = Xw.transpose(0, 2, 1)
        M = Xt @ X
        rhs = Xt @ disp[idx[a:b]]
        W = wb.sum(axis=1) + fb_w
        if fallback is not None:
            M[:, 0, 0] += fb_w
            rhs[:, 0, :] += fb_w * fallback[a:b]
        M[:, diag, diag] += ridge * W[:, None]
        # where every weight underflowed (no fallback): the value 0, as the
        # kernel mean gives there
        M[:, np.arange(p), np.arange(p)] += 1e-300
        out[a:b] = np.linalg.solve(M, rhs)[:, 0, :]
    return out


def result_fields(V_garment, F_garment, result: TransferResult) -> dict:
    """Per-vertex fields of a transferred garment, as stored on its layer or PLY.

    Returns
    -------
    dict name -> (n,) float64:
    ``fold_curvature`` (r of Eq. 15 on the transferred garment; the main
    quality), ``fold_curvature_diff`` (|r - r_standard|, Eq. 16 per vertex),
    ``displacement`` (|v' - v|), and, when collisions were resolved,
    ``body_signed_distance`` (to the target body, positive outside).
    """
    from gst_filters.geometry.curvature import fold_curvature, fold_curvature_difference

    r = fold_curvature(result.V, F_garment)
    delta, _ = fold_curvature_difference(V_garment, F_garment, result.V, F_garment)
    out = {"fold_curvature": r, "fold_curvature_diff": delta,
           "displacement": np.linalg.norm(result.V - np.asarray(V_garment), axis=1)}
    if result.signed_distance is not None:
        out["body_signed_distance"] = result.signed_distance
    return out
