import numpy as np
import pymeshlab
import pytest
from conftest import empty_layer, grid_mesh, sphere

import gst_filters
from gst_filters.errors import BadMeshError
from gst_filters.geometry.fit_metrics import (
    SurfaceQuery,
    distance_summary,
    fit_report,
    inside_counts,
    signed_distance,
    surface_distance,
    vertex_distance,
)


def test_signed_distance_to_sphere(rng):
    R = 0.2
    V, F = sphere(R, n=60)
    d = rng.normal(size=(300, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = rng.uniform(0.05, 0.4, size=300)
    sd = signed_distance(V, F, d * r[:, None])
    # the polyhedron lies within R (1 - cos(pi / 60)) of the sphere, float32 queries
    tol = R * (1 - np.cos(np.pi / 60)) + 1e-6
    np.testing.assert_allclose(sd, r - R, atol=tol)
    far = np.abs(r - R) > tol
    assert far.sum() > 250
    np.testing.assert_array_equal(sd[far] < 0, r[far] < R)


def test_signed_distance_sign_matches_ray_parity_on_the_sample_body(rng):
    """The sign of the fast rule (offset along the closest triangle's normal)
    agrees with the ray-parity test everywhere, the body's creases included
    (a 60-degree rule got 15 of these points wrong at the gluteal cleft)."""
    from gst_filters.io.bodies import load_body

    V, F = load_body("banana")
    q = SurfaceQuery(V, F)
    P = np.concatenate(
        [
            V + rng.normal(0, 0.005, V.shape),
            V + rng.normal(0, 0.0005, V.shape),
            rng.uniform(V.min(0), V.max(0), (100000, 3)),
        ]
    )
    sd = q.signed_distance(P)
    pts, _, _ = q.closest(P)
    ref = np.where(q.inside(P), -1.0, 1.0) * np.linalg.norm(P - pts, axis=1)
    np.testing.assert_array_equal(sd, ref)


def test_inside_counts_thresholds():
    sd = np.array([0.01, 0.0, -0.0005, -0.0015, -0.003, -0.006, -0.02])
    assert inside_counts(sd) == {"inside_0mm": 5, "inside_1mm": 4, "inside_2mm": 3, "inside_5mm": 2}


def test_vertex_and_surface_distance():
    V, F = grid_mesh(6, 6)
    P = V.copy()
    P[:, 2] = 0.25
    np.testing.assert_allclose(vertex_distance(P, V), 0.25)
    np.testing.assert_allclose(surface_distance(P, V, F), 0.25, atol=1e-6)
    s = distance_summary(np.arange(101.0))
    assert s == {"mean": 50.0, "p95": 95.0, "max": 100.0}
    with pytest.raises(BadMeshError, match="36 vs 35 vertices"):
        vertex_distance(V, V[:-1])


def test_fit_report_and_nan():
    Vb, Fb = sphere(0.2)
    Vg, Fg = sphere(0.21, n=20)
    rep = fit_report(Vg, Fg, Vb, Fb, V_ref=Vg * 1.01, F_ref=Fg)
    assert rep["inside_0mm"] == 0 and rep["min_signed_distance"] > 0.005
    assert rep["vertex_max"] == pytest.approx(0.0021, rel=1e-6)
    Vg[3] = np.nan
    with pytest.raises(BadMeshError, match="NaN or inf"):
        fit_report(Vg, Fg, Vb, Fb)
    with pytest.raises(BadMeshError, match="query points must be finite"):
        signed_distance(Vb, Fb, Vg)


def test_filters_signed_distance_and_garment_distance():
    Vb, Fb = sphere(0.2)
    Vg, Fg = sphere(0.19, n=20)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vb, face_matrix=Fb), "body")
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vg, face_matrix=Fg), "garment")
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vg * 1.1, face_matrix=Fg), "reference")
    out = gst_filters.apply_filter(ms, "compute_scalar_by_body_signed_distance", mesh=1, body=0)
    assert out["inside_0mm"] == out["inside_5mm"] == len(Vg)
    q = ms.mesh(1).vertex_scalar_array()
    np.testing.assert_allclose(q, SurfaceQuery(Vb, Fb).signed_distance(Vg))
    out = gst_filters.apply_filter(ms, "compute_scalar_by_garment_distance", mesh=1, reference=2)
    np.testing.assert_allclose(
        ms.mesh(1).vertex_custom_scalar_attribute_array("vertex_distance"), 0.1 * np.linalg.norm(Vg, axis=1)
    )
    assert out["vertex_max"] == pytest.approx(0.019)
    assert out["surface_max"] <= out["vertex_max"] + 1e-6
    empty_layer(ms)
    with pytest.raises(BadMeshError, match="is empty"):
        gst_filters.apply_filter(ms, "compute_scalar_by_body_signed_distance", mesh=3, body=0)
