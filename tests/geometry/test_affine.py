import numpy as np
import pymeshlab
import pytest
from conftest import empty_layer, grid_mesh

import gst_filters
from gst_filters.errors import BadMeshError
from gst_filters.geometry.affine import affine_transforms, body_transforms, degenerate_faces


def bumpy_mesh(rng, nx=7, ny=6):
    V, F = grid_mesh(nx, ny)
    V[:, 2] = 0.2 * np.sin(3 * V[:, 0]) * np.cos(2 * V[:, 1]) + 0.01 * rng.normal(size=len(V))
    return V, F


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def test_random_affine_maps_edges(rng):
    V, F = bumpy_mesh(rng)
    A = rng.normal(size=(3, 3)) + 2 * np.eye(3)
    W = V @ A.T + rng.normal(size=3)
    tr = affine_transforms(V, F, W, F)
    assert tr.valid.all() and tr.degenerate_count == 0
    for i, j in ((1, 0), (2, 0), (2, 1)):
        e = V[F[:, i]] - V[F[:, j]]
        f = W[F[:, i]] - W[F[:, j]]
        np.testing.assert_allclose(np.einsum("tij,tj->ti", tr.Q, e), f, atol=1e-9)


@pytest.mark.parametrize("scale", [0.5, 1.0, 2.3])
def test_similarity_gives_the_map(rng, scale):
    V, F = bumpy_mesh(rng)
    R = random_rotation(rng)
    W = scale * V @ R.T + np.array([0.3, -1.0, 2.0])
    tr = affine_transforms(V, F, W, F)
    np.testing.assert_allclose(tr.Q, np.broadcast_to(scale * R, tr.Q.shape), atol=1e-9)


def test_identity_pair(rng):
    V, F = bumpy_mesh(rng)
    tr = body_transforms(V, V, F)
    np.testing.assert_allclose(tr.Q, np.broadcast_to(np.eye(3), tr.Q.shape), atol=1e-12)


def test_degenerate_detected_reported_excluded(rng):
    V, F = bumpy_mesh(rng)
    W = V * 1.1
    # collapse face 3 in B (its third vertex onto its first) via a new vertex
    V2 = np.vstack([V, V[F[3, 0]]])
    W2 = np.vstack([W, W[F[3, 0]]])
    F2 = F.copy()
    F2[3, 2] = len(V)
    W2[-1] = W2[F2[3, 0]]  # zero area in B only
    # and a needle in A: face 5 gets a vertex on its first edge
    V2 = np.vstack([V2, 0.5 * (V[F[5, 0]] + V[F[5, 1]])])
    W2 = np.vstack([W2, 0.5 * (W[F[5, 0]] + W[F[5, 1]])])
    F2[5, 2] = len(V2) - 1
    tr = affine_transforms(V2, F2, W2, F2)
    assert set(tr.degenerate.tolist()) == {3, 5}
    assert np.isfinite(tr.Q).all()
    np.testing.assert_allclose(tr.Q[[3, 5]], np.broadcast_to(np.eye(3), (2, 3, 3)))
    assert tr.valid.sum() == len(F) - 2


def test_all_degenerate_raises():
    V = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0.0]])
    F = np.array([[0, 1, 2], [1, 2, 3]])
    assert degenerate_faces(V, F).all()
    with pytest.raises(BadMeshError, match="all 2 triangles are degenerate"):
        affine_transforms(V, F, V, F)


def test_topology_mismatch_and_nan(rng):
    V, F = grid_mesh(5, 5)
    V2, F2 = grid_mesh(5, 6)
    with pytest.raises(BadMeshError, match="pair differs in topology: A has 25 vertices"):
        affine_transforms(V, F, V2, F2)
    W = V.copy()
    W[4] = np.nan
    with pytest.raises(BadMeshError, match="1 vertices are NaN or inf"):
        affine_transforms(V, F, W, F)


def test_filter_compute_affine_transforms_per_face(rng):
    V, F = bumpy_mesh(rng)
    W = 1.5 * V
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F), "a")
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=W, face_matrix=F), "b")
    out = gst_filters.apply_filter(ms, "compute_affine_transforms_per_face", mesh_a=0, mesh_b=1)
    assert out["degenerate_count"] == 0 and out["degenerate_ids"] == []
    # Q = 1.5 I everywhere: ||Q - I||_F = 0.5 sqrt(3)
    np.testing.assert_allclose(ms.mesh(0).vertex_scalar_array(), 0.5 * np.sqrt(3), atol=1e-9)
    assert out["mean_deviation"] == pytest.approx(0.5 * np.sqrt(3))


def test_filter_empty_layer():
    ms = pymeshlab.MeshSet()
    empty_layer(ms, "empty")
    empty_layer(ms, "empty2")
    with pytest.raises(BadMeshError, match=r"layer 0 \('empty'\) is empty"):
        gst_filters.apply_filter(ms, "compute_affine_transforms_per_face", mesh_a=0, mesh_b=1)
