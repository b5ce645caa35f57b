"""Factorisation of the transfer's sparse symmetric positive-definite system.

Two backends, one interface (:func:`factorize` -> :class:`SPDFactor`):

* ``cholmod``: CHOLMOD's supernodal Cholesky (SuiteSparse, through
  scikit-sparse; the optional extra ``garment-style-transfer[cholmod]``,
  which builds against Debian's ``libsuitesparse-dev`` and wants an
  optimised BLAS such as ``libopenblas0-pthread``: ``scripts/setup``
  installs both).  AMD ordering (METIS was slower to order than it saved in
  the factorisation here); BLAS on one thread (:func:`_single_thread_blas`).  Note the licence: CHOLMOD's supernodal module
  is GPL-2.0+, so a program that ships with this extra installed carries
  that licence; the package itself needs only SciPy.
* ``splu``: SciPy's SuperLU, ``MMD_AT_PLUS_A`` ordering after a reverse
  Cuthill-McKee permutation, symmetric mode (no pivoting off the
  diagonal).  Always available.

``auto`` (the default) takes CHOLMOD when it imports, else SuperLU.  The
environment variable ``GST_SPARSE_BACKEND`` (``auto``, ``cholmod``,
``splu``) sets the default.  The two agree to about 1e-12 relative; each
is deterministic (the same matrix gives the same bytes on a rerun), but the
bytes of a result can differ between backends in the last bits.

Measured on the 2-core benchmark machine of 2026-12-16 (78k-vertex
garment, cotangent Laplacian + anchors, 7.3M fill; the machine of
2026-12-17 ran the same factorisations 2-3x faster: CHOLMOD 0.32 s on
the 78k synthetic garment, 0.35 s on the 83k gown, SuperLU 0.87 s): SuperLU 1.2-1.4 s (1.5 s after RCM;
on an 83k-vertex remeshed gown 29 s without RCM, 2.2 s with it, CHOLMOD
0.7-1.0 s); CHOLMOD supernodal with
OpenBLAS 0.55-0.6 s (0.07 s of it the AMD ordering; one BLAS thread), with
Debian's reference BLAS 1.5 s; CHOLMOD simplicial 1.1 s; MKL PARDISO (pypardiso)
0.45 s but 0.3 s a solve; QDLDL 1.7 s; SuperLU in float32 0.8-0.95 s.
Iterative, 3 right-hand sides warm-started from the anchors (the solution
is within 2.3 mm of them): PCG with a two-level smoothed-aggregation
preconditioner 0.3 s setup + 1.8 s (to a relative residual of 1e-10, 32
iterations); pyamg Ruge-Stuben 0.2 s + 1.25 s (0.22 s + 0.88 s to 1e-6, 8
iterations); ILU-PCG did not converge in 300 iterations.  A geometric
nested-dissection ordering for SuperLU gave more fill (8.3M vs 7.3M) and
no speed-up; before CHOLMOD (natural ordering after a coordinate-bisection
nested dissection of the 78k garment) it filled 4.68M against AMD's 4.85M
and METIS's 4.0M, and took 0.56 s to compute in numpy: no gain either.
"""

from __future__ import annotations

import os
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee
from scipy.sparse.linalg import splu

from ..errors import BadParameterError

__all__ = ["BACKENDS", "available_backends", "default_backend", "resolve_backend", "factorize", "SPDFactor"]

BACKENDS = ("auto", "cholmod", "splu")
ENV = "GST_SPARSE_BACKEND"

_cholmod = None  # the imported sksparse.cholmod module, or False


def _cholmod_module():
    global _cholmod
    if _cholmod is None:
        try:
            from sksparse import cholmod as mod  # type: ignore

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
            "'garment-style-transfer[cholmod]', which needs libsuitesparse-dev)")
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

    def __init__(self, K: sp.spmatrix, backend: str | None = None):
        self.backend = resolve_backend(backend)
        K = sp.csc_matrix(K)
        if K.shape[0] != K.shape[1]:
            raise BadParameterError(f"factorize: matrix must be square, got {K.shape}")
        self.n = K.shape[0]
        t0 = time.perf_counter()
        if self.backend == "cholmod":
            self._f = _cholmod_module().cholesky(K, mode="supernodal", ordering_method="amd")
        else:
            # reverse Cuthill-McKee first: MMD's result depends on the
            # incoming order, and on a pymeshlab-remeshed 83k-vertex garment
            # it filled in so much that the factorisation took 29 s (2.2 s
            # after RCM; on a row-by-row grid mesh 1.2 s either way)
            self._perm = reverse_cuthill_mckee(sp.csr_matrix(K), symmetric_mode=True)
            Kp = K[self._perm][:, self._perm].tocsc()
            self._f = splu(Kp, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options={"SymmetricMode": True})
        self.seconds = time.perf_counter() - t0

    def solve(self, B) -> np.ndarray:
        """``K^-1 B`` for a (n,) or (n, k) float array."""
        B = np.asarray(B, dtype=np.float64)
        if B.shape[0] != self.n:
            raise BadParameterError(f"solve: right-hand side has {B.shape[0]} rows, expected {self.n}")
        if self.backend == "cholmod":
            return np.asarray(self._f(B))
        X = np.empty_like(B)
        X[self._perm] = self._f.solve(np.asfortranarray(B[self._perm]))
        return X


def factorize(K, backend: str | None = None) -> SPDFactor:
    """Factorise a sparse SPD matrix with ``backend`` (``auto`` / ``cholmod``
    / ``splu``; None: :func:`default_backend`)."""
    return SPDFactor(K, backend)
