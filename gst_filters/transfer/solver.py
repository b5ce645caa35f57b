"""The reconstruction system of one standard garment (METHOD.md step 4).

Vertex-only formulation (Botsch et al. 2006's gradient form of Sumner &
Popovic 2004's deformation transfer).  With ``G`` the per-triangle gradient
operator of the standard garment and ``P_k`` the projector onto triangle k's
plane, the new vertices minimise

    E(V') = sum_k a_k || grad_k(V') - T_k P_k ||_F^2
            + lam * sum_v m_v || v' - anchor_v ||^2

(a_k triangle areas, m_v lumped vertex areas).  The normal equations are
``(L + lam M) V' = G^T A (T P) + lam M anchors`` with ``L = G^T A G`` the
cotangent Laplacian.  The matrix depends only on the standard garment and
the anchor length: :class:`GarmentSolver` assembles it once and factorises
it on the first solve (:mod:`gst_filters.geometry.sparse_solve`); every
target body is then three back-substitutions.

Translation and drift: gradients fix a shape up to a translation per
connected component.  Summing the normal equations over one component, the
Laplacian and divergence terms cancel, so each component's area-weighted
centroid moves exactly by the area-weighted mean of its anchors'
displacement, whatever ``lam``: the anchors pin translation.  ``lam = 1 /
anchor_length^2`` sets the length above which the anchors also correct
low-frequency drift (inconsistent transforms integrate to a slowly bending
garment); shorter detail (folds) follows the transforms.
"""

from __future__ import annotations

import copy
import time

import numpy as np
import scipy.sparse as sp

from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.geometry.affine import REL_AREA
from gst_filters.geometry.mesh import validate_mesh
from gst_filters.geometry.sparse_solve import SPDFactor, SymbolicCache, factorize

__all__ = ["GarmentSolver", "triangle_operators", "neighbour_operator"]

_OPS_KERNEL = None


def _ops_kernel():
    """The JIT kernel of :func:`triangle_operators` (compiled, and cached on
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
                    E[1, r] = -e2  # opposite corner 1: p0 - p2
                    E[2, r] = e1  # opposite corner 2: p1 - p0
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
                        W[k, i, j] = (E[i, 0] * E[j, 0] + E[i, 1] * E[j, 1] + E[i, 2] * E[j, 2]) * inv

        _OPS_KERNEL = ops
    return _OPS_KERNEL


def triangle_operators(V, F):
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
    _ops_kernel()(
        np.ascontiguousarray(V, dtype=np.float64),
        np.ascontiguousarray(F, dtype=np.int64),
        REL_AREA,
        (1e-12 * scale) ** 2,
        agB,
        W,
        area,
        bad,
    )
    return agB, W, area, bad


class GarmentSolver:
    """The reconstruction system of one standard garment (module notes).

    The system matrix ``K = L + lam M`` (cotangent Laplacian ``L = G^T A G``
    assembled per triangle from the hat-function gradients, lumped vertex
    areas ``M``) is assembled here and factorised on the first
    :meth:`solve` (:func:`~gst_filters.geometry.sparse_solve.factorize`);
    each solve is then three back-substitutions.  The right-hand side
    ``G^T A (T P)`` is assembled per triangle as ``a_k T_k grad B_i`` (the
    projector P drops out: the hat gradients lie in the triangle's plane).

    Parameters
    ----------
    V : (n, 3) float, F : (m, 3) int
        the standard garment.
    anchor_length : float
        ``lam = 1 / anchor_length**2`` (module notes).
    backend : str, optional
        sparse factorisation, ``auto`` / ``cholmod`` / ``splu`` (None:
        ``GST_SPARSE_BACKEND`` or ``auto``).

    Attributes
    ----------
    factor_seconds : float
        time spent assembling and factorising (assembly alone until the
        first solve).
    degenerate : (d,) int
        garment triangles left out of the energy (zero weight).
    mass : (n,) float
        lumped vertex areas (the anchor weights are ``lam * mass``).
    """

    def __init__(self, V, F, *, anchor_length: float = 0.3, backend: str | None = None):
        t0 = time.perf_counter()
        V, F = validate_mesh(V, F, "garment")
        self.V, self.F = V, F
        self.n, self.m = n, m = V.shape[0], F.shape[0]
        agB, Wl, area, bad = triangle_operators(V, F)
        if bad.all():
            raise BadMeshError(f"garment: all {m} triangles are degenerate")
        self.degenerate = np.flatnonzero(bad)
        self.area = area
        mass = np.bincount(F.ravel(), weights=np.repeat(area / 3.0, 3), minlength=n)
        floor = 1e-6 * float(mass[mass > 0].mean())
        self.mass = np.maximum(mass, floor)
        rows = np.repeat(F, 3, axis=1).ravel()
        cols = np.tile(F, (1, 3)).ravel()
        diag = np.arange(n)
        # the cotangent Laplacian with every diagonal entry stored (0 where
        # a vertex has no triangle), so that every anchor length's matrix
        # is it plus the anchors' diagonal, in one pattern
        L = sp.csc_matrix(
            (np.concatenate([Wl.ravel(), np.zeros(n)]), (np.concatenate([rows, diag]), np.concatenate([cols, diag]))),
            shape=(n, n),
        )
        L.sum_duplicates()
        self._laplacian = L
        self._set_anchor_length(anchor_length)
        # the divergence operator B (n x 3m): rhs[v, r] = sum over the
        # corners (k, i) at v of sum_s T_k[r, s] a_k gB_ki[s], i.e.
        # B[v, s m + k] = sum_i [F_ki = v] a_k gB_ki[s], applied to
        # T[k, r, s] laid out as (s m + k, r); built as CSC directly
        # (column s m + k holds triangle k's three corners, no sorting)
        self._div = sp.csc_matrix(
            (agB.transpose(2, 0, 1).ravel(), np.tile(F.ravel(), 3), np.arange(0, 9 * m + 1, 3)), shape=(n, 3 * m)
        )
        self._backend = backend
        # one ordering for every anchor length (shared by with_anchor_length)
        self._symbolic = SymbolicCache()
        self._lu: SPDFactor | None = None
        self.factor_seconds = time.perf_counter() - t0

    def _set_anchor_length(self, anchor_length: float) -> None:
        """``lam`` and ``K = L + lam M`` for this anchor length (> 0)."""
        if not (anchor_length > 0 and np.isfinite(anchor_length)):
            raise BadParameterError(f"anchor_length must be > 0, got {anchor_length!r}")
        self.lam = 1.0 / float(anchor_length) ** 2
        self.K = (self._laplacian + sp.diags(self.lam * self.mass, format="csc")).tocsc()
        self.K.sort_indices()

    def with_anchor_length(self, anchor_length: float) -> GarmentSolver:
        """The same garment's system at another anchor length: the
        operators shared, the matrix assembled anew (not yet factorised);
        the same numbers as a solver made from the garment at that length."""
        t0 = time.perf_counter()
        out = copy.copy(self)
        out._set_anchor_length(anchor_length)
        out._lu = None
        out.factor_seconds = time.perf_counter() - t0
        return out

    @property
    def factor(self) -> SPDFactor:
        """The factorisation of ``K`` (computed on first use)."""
        if self._lu is None:
            t0 = time.perf_counter()
            self._lu = factorize(self.K, self._backend, symbolic=self._symbolic)
            self.factor_seconds += time.perf_counter() - t0
        return self._lu

    def drop_factor(self) -> None:
        """Free the factorisation (made again on the next solve)."""
        self._lu = None

    @property
    def backend(self) -> str:
        """The factorisation's backend (``cholmod`` or ``splu``)."""
        return self.factor.backend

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
        return self.factor.solve(rhs)

    def neighbours(self) -> sp.csr_matrix:
        """Row-normalised vertex adjacency (n x n), from the Laplacian's
        pattern (every edge of a triangle, whatever its weight)."""
        K = self._laplacian.tocsr()
        A = sp.csr_matrix((np.ones(K.indices.shape[0]), K.indices, K.indptr), shape=K.shape)
        A.setdiag(0.0)
        A.eliminate_zeros()
        deg = np.asarray(A.sum(axis=1)).ravel()
        return (sp.diags(1.0 / np.maximum(deg, 1)) @ A).tocsr()


def neighbour_operator(F, n: int) -> sp.csr_matrix:
    """Row-normalised vertex adjacency (n x n, csr) of the faces ``F``."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    e = np.concatenate([e, e[:, ::-1]])
    A = sp.csr_matrix((np.ones(e.shape[0]), (e[:, 0], e[:, 1])), shape=(n, n))
    A.data[:] = 1.0
    deg = np.asarray(A.sum(axis=1)).ravel()
    return (sp.diags(1.0 / np.maximum(deg, 1)) @ A).tocsr()
