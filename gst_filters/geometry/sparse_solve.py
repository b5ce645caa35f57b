"""Factorisation of the transfer's sparse symmetric positive-definite system.

Two backends, one interface (:func:`factorize` -> :class:`SPDFactor`):

* ``cholmod``: CHOLMOD's supernodal Cholesky (SuiteSparse, through
  scikit-sparse; the optional extra ``garment-style-transfer[cholmod]``,
  which builds against Debian's ``libsuitesparse-dev`` and wants an
  optimised BLAS such as ``libopenblas0-pthread``: ``scripts/setup``
  installs both).  AMD ordering (METIS was slower to order than it saved in
  the factorisation here); BLAS on one thread (:func:`_single_thread_blas`);
  one ordering and symbolic analysis kept for the matrices of one pattern
  (:class:`SymbolicCache`: a garment's system at another anchor length
  differs in its diagonal only), the same factor as one from scratch.
  Note the licence: CHOLMOD's supernodal module
  is GPL-2.0+, so a program that ships with this extra installed carries
  that licence; the package itself needs only SciPy.
* ``splu``: SciPy's SuperLU in symmetric mode (no pivoting off the
  diagonal) after a METIS ordering (pymetis; SuperLU's own ordering then
  ``NATURAL``): the graph cut in two halves and a separator
  (:func:`two_way_dissection`), each nested-dissected, so that the two
  triangular solves run the halves in parallel (:class:`_BlockTriangular`,
  numba; the same bytes on 1 or 2 threads) when many solves follow
  (``repeated``, the drape); else one nested dissection and SuperLU's own
  solve.  Always available.

``auto`` (the default) takes CHOLMOD when it imports, else SuperLU.  The
environment variable ``GST_SPARSE_BACKEND`` (``auto``, ``cholmod``,
``splu``) sets the default.  The two agree to about 1e-12 relative; each
is deterministic (the same matrix gives the same bytes on a rerun), but the
bytes of a result can differ between backends in the last bits.

CHOLMOD factorises the 78k-vertex garment's system about twice as fast as
SuperLU; the direct and iterative solvers measured beside them are listed
in docs/decisions.md ("The transfer's sparse solver").
"""

from __future__ import annotations

import os
import time

import numpy as np
import pymetis
import scipy.sparse as sp
from numba import njit, prange
from scipy.sparse.linalg import splu

from gst_filters.errors import BadParameterError

__all__ = [
    "BACKENDS",
    "available_backends",
    "default_backend",
    "resolve_backend",
    "factorize",
    "SPDFactor",
    "SymbolicCache",
]

BACKENDS = ("auto", "cholmod", "splu")
ENV = "GST_SPARSE_BACKEND"

_cholmod = None  # the imported sksparse.cholmod module, or False


def _cholmod_module():
    global _cholmod
    if _cholmod is None:
        try:
            from sksparse import cholmod as mod

            _cholmod = mod
        except Exception:  # not installed, or its shared library is missing
            _cholmod = False
        else:
            _single_thread_blas()
    return _cholmod or None


def _single_thread_blas():
    """One thread for the BLAS that CHOLMOD calls (the system's libblas.so.3
    when it is OpenBLAS): two threads were no faster on an idle 2-core
    machine (0.52 vs 0.55 s) and 4x slower on a busy one (5.1 vs 1.3 s,
    e.g. beside `gst batch -j 2` or a drape), where threads wait for each
    other.  NumPy's own bundled BLAS is a different library and is left
    alone."""
    import ctypes

    try:
        lib = ctypes.CDLL("libblas.so.3")
        lib.openblas_set_num_threads(1)
    except (OSError, AttributeError):  # not OpenBLAS, or no such library
        pass


def available_backends() -> list[str]:
    """The concrete backends that work in this environment."""
    return (["cholmod"] if _cholmod_module() is not None else []) + ["splu"]


def default_backend() -> str:
    """``GST_SPARSE_BACKEND`` if set (checked), else ``auto``."""
    name = os.environ.get(ENV, "auto").strip().lower() or "auto"
    if name not in BACKENDS:
        raise BadParameterError(f"{ENV}={name!r}: expected one of {', '.join(BACKENDS)}")
    return name


def resolve_backend(backend: str | None) -> str:
    """The concrete backend (``cholmod`` / ``splu``) that ``backend`` names
    here; raises :class:`BadParameterError` for an unknown or missing one."""
    name = default_backend() if backend is None else str(backend).lower()
    if name not in BACKENDS:
        raise BadParameterError(f"sparse backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if name == "auto":
        return "cholmod" if _cholmod_module() is not None else "splu"
    if name == "cholmod" and _cholmod_module() is None:
        raise BadParameterError(
            "sparse backend 'cholmod' is not installed (pip install "
            "'garment-style-transfer[cholmod]', which needs libsuitesparse-dev)"
        )
    return name


class SPDFactor:
    """A factorised symmetric positive-definite matrix.

    Attributes
    ----------
    backend : str
        ``cholmod`` or ``splu``.
    seconds : float
        time of the ordering and factorisation.
    """

    def __init__(self, K: sp.spmatrix, backend: str | None = None, repeated: bool = False, symbolic=None):
        self.backend = resolve_backend(backend)
        K = sp.csc_matrix(K)
        if K.shape[0] != K.shape[1]:
            raise BadParameterError(f"factorize: matrix must be square, got {K.shape}")
        self.n = K.shape[0]
        t0 = time.perf_counter()
        if self.backend == "cholmod":
            analysis = symbolic.get(K) if symbolic is not None else None
            if analysis is None:
                analysis = _cholmod_module().analyze(K, mode="supernodal", ordering_method="amd")
                if symbolic is not None:
                    symbolic.put(K, analysis)
            self._f = analysis.cholesky(K)
        else:
            # METIS's nested dissection, SuperLU's own column ordering off.
            # With ``repeated`` (the drape: thousands of solves with one
            # factor) the graph is first cut in two halves and a separator,
            # each nested-dissected, the separator last: L and U then have
            # no entries between the halves, and the two triangular solves
            # run the halves in parallel (_BlockTriangular).  The 20k-vertex
            # drape's system: 2.9M entries in L + U, 0.2 s to order and
            # factorise; a 3-column solve on 2 cores 3.4-4.1 ms by rows
            # against 5.9-6.4 ms by columns, the same bytes, and SuperLU's
            # own solve 1.5x the column solve.  Splitting L and U out of
            # SuperLU costs a copy of the factor, which a transfer's one or
            # two solves do not earn back (83k gown: 1.26 s and 1.4 GB peak against 0.81 s
            # and 0.86 GB).  SuperLU's MMD_AT_PLUS_A after a reverse
            # Cuthill-McKee permutation (the ordering before): 3.8M, 12.3 ms,
            # 0.26 s (and MMD alone, without RCM, filled a pymeshlab-remeshed
            # 83k gown so much that it took 29 s)
            if repeated:
                self._perm, halves = two_way_dissection(K)
            else:
                self._perm, halves = nested_dissection(K), None
            Kp = K[self._perm][:, self._perm].tocsc()
            lu = splu(Kp, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
            ident = np.arange(self.n)
            if halves is not None and np.array_equal(lu.perm_r, ident) and np.array_equal(lu.perm_c, ident):
                self._f = _BlockTriangular(lu, halves)
            else:  # SuperLU's own solve (a transfer, or SuperLU reordered after all)
                self._f = lu
        self.seconds = time.perf_counter() - t0

    def solve(self, B) -> np.ndarray:
        """``K^-1 B`` for a (n,) or (n, k) float array."""
        B = np.asarray(B, dtype=np.float64)
        if B.shape[0] != self.n:
            raise BadParameterError(f"solve: right-hand side has {B.shape[0]} rows, expected {self.n}")
        if self.backend == "cholmod":
            return np.asarray(self._f(B))
        if isinstance(self._f, _BlockTriangular):
            return self._f.solve(B, self._perm)
        X = np.empty_like(B)
        X[self._perm] = self._f.solve(np.asfortranarray(B[self._perm]))
        return X


@njit(cache=True, inline="always")
def _forward(Lp, Li, Lx, X, lo, hi, off):
    # unit lower triangular, CSR of the strictly lower entries, three
    # columns; row by row, each row's entries in increasing column order:
    # the subtractions of a column-by-column solve in the same order (the
    # same bytes), with no stores to the rows below
    for i in range(lo, hi):
        r = off + i
        s0 = X[r, 0]
        s1 = X[r, 1]
        s2 = X[r, 2]
        for p in range(Lp[i], Lp[i + 1]):
            j = off + Li[p]
            v = Lx[p]
            s0 -= v * X[j, 0]
            s1 -= v * X[j, 1]
            s2 -= v * X[j, 2]
        X[r, 0] = s0
        X[r, 1] = s1
        X[r, 2] = s2


@njit(cache=True, inline="always")
def _backward(Up, Ui, Ux, dinv, X, lo, hi, off):
    # upper triangular, CSR of the strictly upper entries and the diagonal's
    # inverse; rows from the last, each row's entries in decreasing column
    # order (those of a column-by-column solve)
    for i in range(hi - 1, lo - 1, -1):
        r = off + i
        s0 = X[r, 0]
        s1 = X[r, 1]
        s2 = X[r, 2]
        for p in range(Up[i + 1] - 1, Up[i] - 1, -1):
            j = off + Ui[p]
            v = Ux[p]
            s0 -= v * X[j, 0]
            s1 -= v * X[j, 1]
            s2 -= v * X[j, 2]
        d = dinv[r]
        X[r, 0] = s0 * d
        X[r, 1] = s1 * d
        X[r, 2] = s2 * d


@njit(cache=True, inline="always")
def _row_update(Rp, Ri, Rx, X, rows, r0, c0):
    # X[r0 + r] -= sum_p Rx[p] X[c0 + Ri[p]] for rows r in prange (CSR)
    for r in prange(rows):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for p in range(Rp[r], Rp[r + 1]):
            i = c0 + Ri[p]
            v = Rx[p]
            s0 += v * X[i, 0]
            s1 += v * X[i, 1]
            s2 += v * X[i, 2]
        X[r0 + r, 0] -= s0
        X[r0 + r, 1] -= s1
        X[r0 + r, 2] -= s2


@njit(cache=True, parallel=True)
def _block_solve(bounds, Lp, Li, Lx, Cp, Ci, Cx, SLp, SLi, SLx, Up, Ui, Ux, Rp, Ri, Rx, SUp, SUi, SUx, dinv, X):
    """``(LU)^-1 X`` in place for three columns: the two halves' forward
    solves in parallel, the separator's rows updated from them, its own
    forward and backward solves, the halves' rows updated from it, their
    backward solves in parallel.  Every entry of X is updated in one fixed
    order whatever the thread count: the same bytes on 1 or 2 threads."""
    m = bounds[2]
    ns = X.shape[0] - m
    for k in prange(2):
        _forward(Lp, Li, Lx, X, bounds[k], bounds[k + 1], 0)
    _row_update(Cp, Ci, Cx, X, ns, m, 0)
    _forward(SLp, SLi, SLx, X, 0, ns, m)
    _backward(SUp, SUi, SUx, dinv, X, 0, ns, m)
    _row_update(Rp, Ri, Rx, X, m, 0, m)
    for k in prange(2):
        _backward(Up, Ui, Ux, dinv, X, bounds[k], bounds[k + 1], 0)


class _BlockTriangular:
    """SuperLU's L and U of a matrix ordered [half A, half B, separator]
    (:func:`two_way_dissection`), split into the blocks :func:`_block_solve`
    reads, each in rows (CSR: a triangular solve row by row reads the rows
    it needs and writes each row once, 15-20 % faster than column by column
    with the same bytes); ``solve`` has SuperLU's signature (3 columns at a
    time)."""

    def __init__(self, lu, halves):
        n = lu.shape[0]
        nA, nB = halves
        m = nA + nB
        L = sp.tril(lu.L, -1).tocsc()
        U = lu.U.tocsc()
        self.dinv = np.ascontiguousarray(1.0 / U.diagonal())
        U = sp.triu(U, 1).tocsc()

        def arrays(M, fmt):
            M = M.asformat(fmt)
            M.sort_indices()
            return M.indptr.astype(np.int64), M.indices.astype(np.int32), np.ascontiguousarray(M.data)

        self.bounds = np.array([0, nA, m], dtype=np.int64)
        self.parts = (
            *arrays(L[:m, :m], "csr"),
            *arrays(L[m:, :m], "csr"),
            *arrays(L[m:, m:], "csr"),
            *arrays(U[:m, :m], "csr"),
            *arrays(U[:m, m:], "csr"),
            *arrays(U[m:, m:], "csr"),
        )
        self.n = n

    def solve(self, B, perm):
        """``(LU)^-1`` of ``B`` in the original numbering: row ``perm[i]`` of
        ``B`` is row i of the ordered system (gathered and scattered back in
        the kernel, no copies of B)."""
        B = np.asarray(B, dtype=np.float64)
        one = B.ndim == 1
        B2 = np.ascontiguousarray(B.reshape(self.n, -1))
        out = np.empty_like(B2)
        X = np.empty((self.n, 3))
        for c in range(0, B2.shape[1], 3):
            _gather3(B2, perm, c, X)
            _block_solve(self.bounds, *self.parts, self.dinv, X)
            _scatter3(X, perm, c, out)
        return out[:, 0] if one else out


@njit(cache=True)
def _gather3(B, perm, c, X):
    # X[i, :] = B[perm[i], c:c + 3], zero where B has fewer columns
    w = min(3, B.shape[1] - c)
    for i in range(X.shape[0]):
        r = perm[i]
        for j in range(3):
            X[i, j] = B[r, c + j] if j < w else 0.0


@njit(cache=True)
def _scatter3(X, perm, c, out):
    w = min(3, out.shape[1] - c)
    for i in range(X.shape[0]):
        r = perm[i]
        for j in range(w):
            out[r, c + j] = X[i, j]


def _graph(K):
    A = sp.csr_matrix(K, copy=True)
    A.setdiag(0)
    A.eliminate_zeros()
    A.sort_indices()
    return A


def nested_dissection(K) -> np.ndarray:
    """METIS's nested-dissection ordering of a symmetric sparse matrix's graph
    (``perm``: row ``i`` of the permuted matrix is row ``perm[i]``).  METIS
    seeds its random numbers with a constant: the same matrix gives the same
    ordering on every run."""
    A = _graph(K)
    if A.shape[0] < 3 or A.nnz == 0:  # nothing to dissect: any order is fill-free
        return np.arange(A.shape[0])
    perm, _ = pymetis.nested_dissection(pymetis.CSRAdjacency(A.indptr, A.indices))
    return np.asarray(perm, dtype=np.int64)


def two_way_dissection(K) -> tuple[np.ndarray, tuple[int, int]]:
    """An ordering [half A, half B, separator] of a symmetric matrix's graph:
    METIS's 2-way partition, the vertices of the second part with a
    neighbour in the first as the separator, each block ordered by
    :func:`nested_dissection`.  No edge joins A and B, so the Cholesky (or
    symmetric LU) factor has no entries between them.  Returns ``perm`` and
    ``(len(A), len(B))``; a graph too small to cut is one half."""
    A = _graph(K)
    n = A.shape[0]
    if n < 64 or A.nnz == 0:
        return nested_dissection(K), (n, 0)
    _, parts = pymetis.part_graph(2, pymetis.CSRAdjacency(A.indptr, A.indices))
    part = np.asarray(parts)
    C = A.tocoo()
    cut = (part[C.row] == 1) & (part[C.col] == 0)
    sep = np.zeros(n, dtype=bool)
    sep[C.row[cut]] = True
    blocks = [np.flatnonzero((part == 0) & ~sep), np.flatnonzero((part == 1) & ~sep), np.flatnonzero(sep)]
    perm = np.concatenate([b[nested_dissection(A[b][:, b])] for b in blocks])
    return perm.astype(np.int64), (len(blocks[0]), len(blocks[1]))


class SymbolicCache:
    """CHOLMOD's ordering and symbolic analysis of one sparsity pattern, kept
    for the matrices that share it (a garment's system at several anchor
    lengths differs only in its diagonal's values): the analysis of the
    first, the numeric factorisation of each.  The factor is the same as
    one made from scratch (the same ordering, the same arithmetic)."""

    def __init__(self):
        self._key = None
        self._analysis = None

    @staticmethod
    def _pattern(K) -> tuple:
        return (K.shape, K.indptr.tobytes(), K.indices.tobytes())

    def get(self, K):
        """The analysis kept for ``K``'s pattern, or None."""
        return self._analysis if self._key is not None and self._key == self._pattern(K) else None

    def put(self, K, analysis) -> None:
        self._key, self._analysis = self._pattern(K), analysis


def factorize(
    K, backend: str | None = None, repeated: bool = False, symbolic: SymbolicCache | None = None
) -> SPDFactor:
    """Factorise a sparse SPD matrix with ``backend`` (``auto`` / ``cholmod``
    / ``splu``; None: :func:`default_backend`).  ``repeated``: many solves
    will follow (``splu``: the parallel block solves, whose set-up copies
    the factor).  ``symbolic``: a :class:`SymbolicCache` shared by matrices
    of one pattern (``cholmod``; ``splu`` orders each anew)."""
    return SPDFactor(K, backend, repeated, symbolic)
