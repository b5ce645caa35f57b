import numpy as np
import pymeshlab
import pytest
from conftest import grid_mesh

import gst_filters
from gst_filters.errors import BadMeshError
from gst_filters.geometry.curvature import fold_curvature, fold_curvature_difference


def test_flat_patch_is_one():
    V, F = grid_mesh()
    r = fold_curvature(V, F)
    np.testing.assert_allclose(r, 1.0, atol=1e-12)


@pytest.mark.parametrize("phi", [0.1, 0.7, 1.5, 2.5])
def test_two_faces_give_cos_phi(phi):
    # two triangles sharing edge (0,1) along x; the second is rotated by phi
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -np.cos(phi), -np.sin(phi)]], dtype=float)
    F = np.array([[0, 1, 2], [1, 0, 3]])
    r = fold_curvature(V, F)
    np.testing.assert_allclose(r[[0, 1]], np.cos(phi), atol=1e-12)
    # vertices with a single triangle: r = 1 by definition
    np.testing.assert_allclose(r[[2, 3]], 1.0)


def test_difference_symmetric_and_zero(rng):
    V, F = grid_mesh(8, 8)
    W = V + rng.normal(scale=0.02, size=V.shape)
    d0, r0 = fold_curvature_difference(V, F, V, F)
    assert r0 == 0.0 and np.all(d0 == 0)
    _, rab = fold_curvature_difference(V, F, W, F)
    _, rba = fold_curvature_difference(W, F, V, F)
    assert rab > 0
    assert rab == pytest.approx(rba, abs=1e-15)


def test_difference_topology_mismatch():
    V, F = grid_mesh(5, 5)
    V2, F2 = grid_mesh(5, 6)
    with pytest.raises(BadMeshError, match="same topology: A has 25 vertices"):
        fold_curvature_difference(V, F, V2, F2)


def test_filters_on_meshset(rng):
    V, F = grid_mesh(8, 8)
    W = V + rng.normal(scale=0.02, size=V.shape)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F), "a")
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=W, face_matrix=F), "b")
    out = gst_filters.apply_filter(ms, "compute_scalar_by_fold_curvature_per_vertex", mesh=1)
    q = ms.mesh(1).vertex_scalar_array()
    np.testing.assert_allclose(q, fold_curvature(W, F))
    assert out["mean_r"] == pytest.approx(q.mean())
    res = gst_filters.apply_filter(ms, "compute_scalar_by_fold_curvature_difference", mesh_a=0, mesh_b=1)
    assert ms.mesh_number() == 3
    assert ms.mesh(2).label() == "a_curvature_diff"
    assert res["r_ab"] == pytest.approx(np.mean(ms.mesh(2).vertex_scalar_array()))
