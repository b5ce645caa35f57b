import numpy as np
import pymeshlab
import pytest
from conftest import grid_mesh

import gst_filters
from gst_filters.dataset.synthetic import body_mesh, garment_mesh, random_style
from gst_filters.errors import BadParameterError
from gst_filters.geometry.correspondence import (
    body_transform_field,
    face_centroids,
    face_to_vertex_mean,
    garment_body_correspondence,
)


@pytest.fixture
def body_and_garment(rng):
    Vb, Fb = body_mesh("banana", n_around=24, n_rings=20)
    st = random_style(rng, "s")
    Vg, Fg = garment_mesh(st, "banana", n_around=30, n_rows=12)
    return Vb, Fb, Vg, Fg


def test_passes_match_brute_force(body_and_garment):
    Vb, Fb, Vg, Fg = body_and_garment
    corr = garment_body_correspondence(Vb, Fb, Vg, Fg, max_distance=0.05)
    cb, cg = face_centroids(Vb, Fb), face_centroids(Vg, Fg)
    D = np.linalg.norm(cb[:, None, :] - cg[None, :, :], axis=2)
    np.testing.assert_allclose(corr.body_distance, D.min(axis=1), atol=1e-12)
    np.testing.assert_allclose(corr.garment_distance, D.min(axis=0), atol=1e-12)
    np.testing.assert_allclose(D[np.arange(len(cb)), corr.body_to_garment], D.min(axis=1), atol=1e-12)
    np.testing.assert_allclose(D[corr.garment_to_body, np.arange(len(cg))], D.min(axis=0), atol=1e-12)
    np.testing.assert_array_equal(corr.body_valid, D.min(axis=1) <= 0.05)
    # the head and feet are far from a garment: some body triangles are uncovered
    assert 0 < corr.body_valid.sum() < len(Fb)
    assert corr.covered_count.sum() == len(Fg)


def test_pass1_and_averaged_fields(body_and_garment, rng):
    Vb, Fb, Vg, Fg = body_and_garment
    corr = garment_body_correspondence(Vb, Fb, Vg, Fg, max_distance=0.05)
    Q = rng.normal(size=(len(Fg), 3, 3))
    qv = np.ones(len(Fg), bool)
    qv[::7] = False
    D1, v1 = body_transform_field(corr, Q, qv, variant="pass1")
    np.testing.assert_array_equal(D1, Q[corr.body_to_garment])
    np.testing.assert_array_equal(v1, corr.body_valid & qv[corr.body_to_garment])
    D2, v2 = body_transform_field(corr, Q, qv, variant="averaged")
    for j in range(len(Fb)):
        ks = np.flatnonzero((corr.garment_to_body == j) & qv)
        want = Q[ks].mean(axis=0) if len(ks) else Q[corr.body_to_garment[j]]
        np.testing.assert_allclose(D2[j], want, atol=1e-12)
    with pytest.raises(BadParameterError, match="variant 'nearest' is not one of pass1, averaged"):
        body_transform_field(corr, Q, variant="nearest")


def test_face_to_vertex_mean():
    V, F = grid_mesh(3, 3)
    vals = np.arange(len(F), dtype=float)
    out = face_to_vertex_mean(F, len(V), vals)
    for v in range(len(V)):
        np.testing.assert_allclose(out[v], vals[(F == v).any(axis=1)].mean())


def test_filter_compute_garment_body_correspondence(body_and_garment):
    Vb, Fb, Vg, Fg = body_and_garment
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vb, face_matrix=Fb), "body")
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vg, face_matrix=Fg), "garment")
    out = gst_filters.apply_filter(ms, "compute_garment_body_correspondence", body=0, garment=1, max_distance=0.05)
    corr = garment_body_correspondence(Vb, Fb, Vg, Fg, max_distance=0.05)
    assert out["covered_body_faces"] == int(corr.body_valid.sum())
    q = ms.mesh(1).vertex_scalar_array()
    np.testing.assert_allclose(q, face_to_vertex_mean(Fg, len(Vg), corr.garment_distance))
    cov = ms.mesh(0).vertex_scalar_array()
    assert cov.min() >= 0 and cov.max() <= 1 and cov.max() == 1
    # a percentage of the body's bbox diagonal (a fresh MeshSet: pymeshlab cannot
    # replace a custom attribute, so a field filter runs once per layer)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vb, face_matrix=Fb), "body")
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vg, face_matrix=Fg), "garment")
    out2 = gst_filters.apply_filter(
        ms, "compute_garment_body_correspondence", body=0, garment=1, max_distance=pymeshlab.PercentageValue(1.0)
    )
    diag = np.linalg.norm(Vb.max(0) - Vb.min(0))
    assert out2["max_distance"] == pytest.approx(0.01 * diag)
