"""The sparse SPD factorisation backends (gst_filters.geometry.sparse_solve)."""

import numpy as np
import pytest
import scipy.sparse as sp

from gst_filters.dataset.synthetic import garment_mesh, random_style
from gst_filters.errors import BadParameterError
from gst_filters.geometry import sparse_solve
from gst_filters.geometry.sparse_solve import available_backends, default_backend, factorize
from gst_filters.transfer.garment import GarmentSolver


def _grid_laplacian(k=30, shift=1e-3):
    """A k x k grid graph Laplacian plus a small diagonal shift (SPD)."""
    i = np.arange(k * k).reshape(k, k)
    e = np.concatenate(
        [np.stack([i[:, :-1].ravel(), i[:, 1:].ravel()], 1), np.stack([i[:-1].ravel(), i[1:].ravel()], 1)]
    )
    A = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(k * k, k * k))
    A = (A + A.T).tocsc()
    return (sp.diags(np.asarray(A.sum(1)).ravel() + shift) - A).tocsc()


@pytest.mark.parametrize("backend", available_backends())
def test_backend_solves_to_round_off(backend):
    K = _grid_laplacian()
    B = np.random.default_rng(0).standard_normal((K.shape[0], 3))
    f = factorize(K, backend)
    assert f.backend == backend
    X = f.solve(B)
    assert X.shape == B.shape
    assert np.abs(K @ X - B).max() < 1e-9 * np.abs(B).max() * 1e3
    # one right-hand side as a vector
    x = f.solve(B[:, 0])
    assert np.allclose(x.ravel(), X[:, 0], rtol=0, atol=1e-10)
    # deterministic: the same bytes on a second factorisation
    assert factorize(K, backend).solve(B).tobytes() == X.tobytes()


def test_backends_agree():
    if "cholmod" not in available_backends():
        pytest.skip("the cholmod extra is not installed")
    K = _grid_laplacian()
    B = np.random.default_rng(1).standard_normal((K.shape[0], 3))
    a, b = factorize(K, "cholmod").solve(B), factorize(K, "splu").solve(B)
    assert np.abs(a - b).max() < 1e-9 * np.abs(a).max()


def test_transfer_solver_backends_agree():
    if "cholmod" not in available_backends():
        pytest.skip("the cholmod extra is not installed")
    V, F = garment_mesh(random_style(np.random.default_rng(2), "s"), "banana", n_around=40, n_rows=24)
    T = np.tile(np.diag([1.05, 0.97, 1.0]), (F.shape[0], 1, 1))
    anchors = V + [0.0, 0.01, 0.0]
    xs = [GarmentSolver(V, F, backend=b).solve(T, anchors) for b in ("cholmod", "splu")]
    assert np.abs(xs[0] - xs[1]).max() < 1e-10


def test_one_analysis_serves_every_matrix_of_its_pattern(monkeypatch):
    if "cholmod" not in available_backends():
        pytest.skip("the cholmod extra is not installed")
    K1, K2 = _grid_laplacian(shift=1e-3), _grid_laplacian(shift=0.5)
    B = np.random.default_rng(3).standard_normal((K1.shape[0], 3))
    cache = sparse_solve.SymbolicCache()
    analyses = []
    real = sparse_solve._cholmod_module().analyze
    monkeypatch.setattr(sparse_solve._cholmod_module(), "analyze", lambda *a, **k: analyses.append(1) or real(*a, **k))
    got = [factorize(K, "cholmod", symbolic=cache).solve(B) for K in (K1, K2)]
    assert len(analyses) == 1 and cache.get(K2) is not None
    for K, X in zip((K1, K2), got):  # the bytes of a factorisation from scratch
        assert X.tobytes() == factorize(K, "cholmod").solve(B).tobytes()
    other = _grid_laplacian(k=20)  # another pattern: analysed anew
    assert (
        factorize(other, "cholmod", symbolic=cache).solve(B[:400]).tobytes()
        == factorize(other, "cholmod").solve(B[:400]).tobytes()
    )
    assert cache.get(K1) is None  # (the last pattern kept)


def test_transfer_solver_lengths_share_one_analysis():
    V, F = garment_mesh(random_style(np.random.default_rng(4), "s"), "banana", n_around=40, n_rows=24)
    T = np.tile(np.diag([1.05, 0.97, 1.0]), (F.shape[0], 1, 1))
    s = GarmentSolver(V, F, anchor_length=0.02)
    s.solve(T, V)
    other = s.with_anchor_length(0.03)
    assert other._symbolic is s._symbolic
    got = other.solve(T, V + 0.01)
    assert got.tobytes() == GarmentSolver(V, F, anchor_length=0.03).solve(T, V + 0.01).tobytes()


def test_auto_and_env(monkeypatch):
    monkeypatch.delenv(sparse_solve.ENV, raising=False)
    assert default_backend() == "auto"
    assert factorize(_grid_laplacian(5)).backend == available_backends()[0]
    monkeypatch.setenv(sparse_solve.ENV, "splu")
    assert factorize(_grid_laplacian(5)).backend == "splu"
    monkeypatch.setenv(sparse_solve.ENV, "umfpack")
    with pytest.raises(BadParameterError, match="GST_SPARSE_BACKEND='umfpack'"):
        factorize(_grid_laplacian(5))


def test_bad_backend_and_missing_cholmod(monkeypatch):
    with pytest.raises(BadParameterError, match="expected one of auto, cholmod, splu"):
        factorize(_grid_laplacian(5), "pardiso")
    monkeypatch.setattr(sparse_solve, "_cholmod", False)
    assert available_backends() == ["splu"]
    assert factorize(_grid_laplacian(5), "auto").backend == "splu"
    with pytest.raises(BadParameterError, match="'cholmod' is not installed"):
        factorize(_grid_laplacian(5), "cholmod")


def test_shape_errors():
    f = factorize(_grid_laplacian(5), "splu")
    with pytest.raises(BadParameterError, match="right-hand side has 3 rows, expected 25"):
        f.solve(np.zeros((3, 2)))
    with pytest.raises(BadParameterError, match="must be square"):
        factorize(sp.eye(4, 5, format="csc"), "splu")


def test_assembly_matches_degenerate_faces_and_cotangent_weights():
    """The solver's one-pass kernel repeats affine.degenerate_faces's test and
    the cotangent formula: both checked against them directly."""
    from gst_filters.geometry.affine import degenerate_faces

    V, F = garment_mesh(random_style(np.random.default_rng(3), "s"), "banana", n_around=24, n_rows=12)
    V = V + np.random.default_rng(4).normal(0, 1e-3, V.shape)
    F = F.copy()
    F[3] = [F[3, 0], F[3, 0], F[3, 1]]  # a repeated vertex
    F[7] = [F[7, 0], F[7, 1], F[7, 1]]
    gs = GarmentSolver(V, F, backend="splu")
    np.testing.assert_array_equal(gs.degenerate, np.flatnonzero(degenerate_faces(V, F)))
    # K off-diagonal = -(cot a + cot b) / 2 over the two angles opposite each edge
    good = np.setdiff1d(np.arange(len(F)), gs.degenerate)
    W = {}
    for t in good:
        for k in range(3):
            i, j, o = F[t, k], F[t, (k + 1) % 3], F[t, (k + 2) % 3]
            u, v = V[i] - V[o], V[j] - V[o]
            cot = u @ v / np.linalg.norm(np.cross(u, v))
            key = (min(i, j), max(i, j))
            W[key] = W.get(key, 0.0) - 0.5 * cot
    K = gs.K.tocsr()
    for (i, j), w in list(W.items())[:200]:
        assert K[i, j] == pytest.approx(w, rel=1e-9, abs=1e-12)


def test_two_way_dissection_splits_the_graph():
    K = _grid_laplacian(40)
    perm, (na, nb) = sparse_solve.two_way_dissection(K)
    n = K.shape[0]
    assert sorted(perm.tolist()) == list(range(n))
    assert na > n // 3 and nb > n // 3 and n - na - nb < 80  # two halves, a separator of about one row
    Kp = sp.csr_matrix(K[perm][:, perm])
    assert Kp[:na, na : na + nb].nnz == 0  # no edge between the halves
    assert sparse_solve.two_way_dissection(K)[0].tobytes() == perm.tobytes()  # deterministic
    # too small to cut: one half, no separator
    small = _grid_laplacian(5)
    p2, (a2, b2) = sparse_solve.two_way_dissection(small)
    assert (a2, b2) == (25, 0) and sorted(p2.tolist()) == list(range(25))


def test_splu_block_solve_same_bytes_on_one_or_two_threads():
    import numba

    K = _grid_laplacian(40)
    assert type(factorize(K, "splu")._f).__name__ != "_BlockTriangular"  # one or two solves: SuperLU's
    f = factorize(K, "splu", repeated=True)
    assert type(f._f).__name__ == "_BlockTriangular"  # the parallel triangular solves
    B = np.random.default_rng(2).standard_normal((K.shape[0], 5))  # 3 + 2 columns
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        X1 = f.solve(B)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        X2 = f.solve(B)
    finally:
        numba.set_num_threads(before)
    assert X1.tobytes() == X2.tobytes()
    assert np.abs(K @ X1 - B).max() < 1e-9


def test_splu_falls_back_to_superlus_solve_when_it_reorders(monkeypatch):
    # if SuperLU permuted rows or columns after all, the block solve would be
    # wrong: the factor keeps SuperLU's own solve then
    real = sparse_solve.splu

    def reordering(A, permc_spec=None, **kw):
        return real(A, permc_spec="COLAMD", **kw)

    monkeypatch.setattr(sparse_solve, "splu", reordering)
    K = _grid_laplacian(20)
    f = factorize(K, "splu", repeated=True)
    assert type(f._f).__name__ != "_BlockTriangular"
    B = np.random.default_rng(3).standard_normal((K.shape[0], 3))
    assert np.abs(K @ f.solve(B) - B).max() < 1e-9
