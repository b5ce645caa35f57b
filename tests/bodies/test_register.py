"""Fitting the sample topology to a scan: the scan's normalisation, the
registration's fit error, the refusals of what is not a standing body.

The scan is the pear re-meshed to another topology (pymeshlab's isotropic
re-meshing, about 15,000 vertices), with holes cut, a stray speck and an
inner box added, in millimetres, y up and moved away
(:func:`gst_filters.bodies.synthetic_scan.make_scan`); the templates are
the banana and the apple only, so the pear (hip 108 cm, the templates' at
most 100 cm) is outside their span."""

import numpy as np
import pymeshlab
import pytest

import gst_filters
from gst_filters.bodies.measure import measure_body, mesh_topology
from gst_filters.bodies.register import fit_body_to_scan, shape_space
from gst_filters.bodies.scan import normalise_scan
from gst_filters.bodies.synthetic_scan import box, default_hole_centres, make_scan
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.io.bodies import load_body
from gst_filters.self_intersection import self_intersecting_faces


def remesh(V, F, edge: float):
    """pymeshlab's isotropic re-meshing at ``edge`` metres: another topology."""
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F.astype(np.int32)))
    ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(edge), iterations=3)
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix()), np.asarray(m.face_matrix(), dtype=np.int64)


@pytest.fixture(scope="module")
def bodies():
    return {n: load_body(n) for n in ("banana", "pear", "apple")}


@pytest.fixture(scope="module")
def templates(bodies):
    return np.stack([bodies["banana"][0], bodies["apple"][0]]), bodies["banana"][1]


@pytest.fixture(scope="module")
def scan(bodies):
    Vr, Fr = remesh(*bodies["pear"], 0.0115)
    Vs, Fs, facts = make_scan(Vr, Fr, units="mm", up="y", offset=(0.4, -0.25, 1.2))
    return Vs, Fs, facts, Vr


@pytest.fixture(scope="module")
def fit(scan, templates):
    Vs, Fs, _, _ = scan
    T, faces = templates
    return fit_body_to_scan(Vs, Fs, T, faces, self_intersections=self_intersecting_faces, what="pear scan")


def in_body_frame(rep, V):
    """The scan's vertices in the fitted body's frame (the reported transform)."""
    A = np.asarray(rep["scan"]["transform"])
    return V @ A[:3, :3].T + A[:3, 3]


@pytest.mark.slow
def test_the_scan_is_another_topology_with_holes_and_strays(scan, bodies):
    Vs, Fs, facts, _ = scan
    assert Vs.shape[0] != bodies["pear"][0].shape[0] and 13000 < facts["body_vertices"] < 17000
    topo = mesh_topology(Vs, Fs)
    assert topo["components"] == 3 and topo["boundary_edges"] > 0
    assert 1000 < np.ptp(Vs[:, 1]) < 2000  # mm, y up


@pytest.mark.slow
def test_units_up_and_stray_pieces_are_detected(fit, scan):
    _, _, facts, _ = scan
    sc = fit[2]["scan"]
    assert (sc["units"], sc["units_detected"], sc["up"], sc["up_detected"]) == ("mm", True, "y", True)
    assert (sc["components"], sc["components_kept"], sc["components_dropped"]) == (3, 1, 2)
    assert sc["dropped_area_share"] == pytest.approx(facts["stray_area_share"], rel=1e-6)
    assert sc["facing"] == "-y" and not sc["turned"]
    assert sc["holes"] >= facts["holes"] and sc["boundary_edges"] > 0
    assert sc["vertices"] == facts["body_vertices"]
    assert not fit[2]["passthrough"]


@pytest.mark.slow
def test_the_fit_is_on_the_sample_topology_closed_and_untangled(fit, templates):
    V, distance, rep = fit
    _, faces = templates
    assert V.shape == (13348, 3) and distance.shape == (13348,)
    topo = mesh_topology(V, faces)
    assert topo["closed"] and topo["two_manifold"] and topo["oriented"] and topo["components"] == 1
    assert rep["self_intersecting_faces"] == 0
    assert not self_intersecting_faces(V, faces).any()
    assert abs(V[:, 2].min()) < 0.01  # feet on the floor


@pytest.mark.slow
def test_fit_error_is_within_the_floor(fit, scan, templates):
    """The issue's floor, mean <= 3 mm and p95 <= 10 mm, in the report and
    measured here again: every vertex of the scan's body (strays left out)
    to the fitted surface, unweighted."""
    V, _, rep = fit
    Vs, _, facts, _ = scan
    _, faces = templates
    err = rep["fit_error"]
    for direction in ("scan_to_body", "body_to_scan"):
        assert err[direction]["mean_mm"] <= 3.0 and err[direction]["p95_mm"] <= 10.0, err
    assert err["body_area_compared"] > 0.95
    P = in_body_frame(rep, Vs[: facts["body_vertices"]])
    d = 1000 * SurfaceQuery(V, faces).distance(P)
    assert d.mean() <= 3.0 and np.percentile(d, 95) <= 10.0
    assert abs(d.mean() - err["scan_to_body"]["mean_mm"]) < 0.5  # area-weighted there


@pytest.mark.slow
def test_the_fit_corresponds_vertex_by_vertex(fit, bodies):
    """The scan was the pear: vertex i of the fit lands near the pear's
    vertex i (the registration slides little along the surface)."""
    V, _, _ = fit
    Vp = bodies["pear"][0]
    off = V - Vp
    d = 1000 * np.linalg.norm(off - np.median(off, axis=0), axis=1)
    assert np.median(d) < 1.5 and np.percentile(d, 95) < 6.0


@pytest.mark.slow
def test_holes_do_not_pull_the_surface_in(fit, bodies):
    """The crown, a sole, the upper back and a side of the waist are holes
    in the scan; the fitted body keeps the pear's height and girths."""
    V, _, rep = fit
    truth = measure_body(*bodies["pear"])
    assert rep["scan"]["height_m"] < truth["height"] / 100 - 0.004  # the crown is missing
    for k in ("height", "bust", "waist", "hip"):
        assert rep["measurements"][k] == pytest.approx(truth[k], abs=0.7), k


@pytest.mark.slow
def test_the_family_span_says_the_hip_is_outside(fit):
    span = fit[2]["family_span"]
    assert not span["inside"]
    assert span["hip"]["family_max"] == pytest.approx(100.0, abs=0.01)
    assert span["hip"]["outside_cm"] > 5.0
    assert span["height"]["outside_cm"] < 1.0


@pytest.mark.slow
def test_a_body_on_the_sample_topology_passes_through(bodies, templates):
    """The apple in millimetres, y up, moved: only normalised, exactly."""
    Va, Fa = bodies["apple"]
    V = np.stack([Va[:, 0], Va[:, 2], -Va[:, 1]], axis=1) * 1000 + [120.0, 40.0, -300.0]
    T, faces = templates
    Vf, distance, rep = fit_body_to_scan(V, Fa, T, faces)
    assert rep["passthrough"] and "shape_space" not in rep
    assert (rep["scan"]["units"], rep["scan"]["up"]) == ("mm", "y")
    assert np.abs(Vf - Va).max() < 1e-9
    assert distance.max() < 1e-6 and rep["fit_error"]["scan_to_body"]["max_mm"] < 1e-3


def test_a_scan_facing_plus_y_is_turned(bodies):
    Vp, Fp = bodies["pear"]
    V, _, rep = normalise_scan(Vp * [-1, -1, 1], Fp, centre="vertices")
    assert rep["facing"] == "+y" and rep["turned"]
    assert np.abs(V - Vp).max() < 1e-9


def test_units_and_up_can_be_given(bodies):
    Vp, Fp = bodies["pear"]
    V, _, rep = normalise_scan(Vp * 100, Fp, units="cm", up="z", centre="vertices")
    assert (rep["units"], rep["units_detected"], rep["up"], rep["up_detected"]) == ("cm", False, "z", False)
    assert np.abs(V - Vp).max() < 1e-9
    with pytest.raises(BadMeshError, match=r"scan: 0\.00165 m tall in mm \(along z\)"):
        normalise_scan(Vp, Fp, units="mm")
    with pytest.raises(BadParameterError, match="units 'in'"):
        normalise_scan(Vp, Fp, units="in")
    with pytest.raises(BadParameterError, match="up axis 'x'"):
        normalise_scan(Vp, Fp, up="x")


def test_a_piece_of_over_a_twentieth_of_the_area_is_kept(bodies):
    """Two halves of a body that a hole cut apart are one body."""
    Vp, Fp = bodies["pear"]
    H = Vp[:, 2].max()
    band = np.abs(Vp[:, 2] - 0.3 * H) < 0.02
    Fcut = Fp[~band[Fp].any(axis=1)]  # a band through both knees: three pieces
    _, _, rep = normalise_scan(Vp, Fcut)
    assert rep["components"] == 3 and rep["components_kept"] == 3 and rep["components_dropped"] == 0


def _chair():
    parts = [box((0, 0, 0.43), (0.45, 0.45, 0.48)), box((0, 0.4, 0.48), (0.45, 0.45, 0.95))]
    parts += [box((x, y, 0), (x + 0.05, y + 0.05, 0.43)) for x in (0, 0.4) for y in (0, 0.4)]
    V = np.concatenate([p[0] for p in parts])
    F = np.concatenate([p[1] + 8 * i for i, p in enumerate(parts)])
    return V, F


def _torso(V, F):
    H = V[:, 2].max()
    keep = (np.abs(V[:, 0]) < 0.22) & (V[:, 2] > 0.48 * H) & (V[:, 2] < 0.85 * H)
    return V, F[keep[F].all(axis=1)]


def _two_bodies(V, F):
    return np.concatenate([V, V + [0.8, 0, 0]]), np.concatenate([F, F + len(V)])


def _lying(V, F):
    return V[:, [2, 1, 0]] * [1, 1, -1], F  # the height along x (a rotation about y)


REFUSALS = [
    ("a box", lambda V, F: box((0, 0, 0), (0.6, 0.6, 0.6)), {}, "its depth (front to back, along y) is 1.00"),
    ("a chair", lambda V, F: _chair(), {}, "4 pieces in its cross-sections at 0.08-0.40 of its height"),
    ("a torso without legs", _torso, {}, "where a standing body has two legs (a torso without legs?)"),
    ("two bodies", _two_bodies, {}, "4 pieces in its cross-sections at 0.08-0.40 of its height"),
    ("a body lying down", _lying, {}, "times as long along x as it is tall along z (a body lying down?"),
    (
        "a body lying down, up given",
        lambda V, F: (V[:, [0, 2, 1]] * [1, -1, 1], F),
        {"up": "z"},
        "times as long along y as it is tall along z (a body lying down?",
    ),
]


@pytest.mark.parametrize("name, make, kw, problem", REFUSALS, ids=[r[0] for r in REFUSALS])
def test_what_is_not_a_standing_body_is_refused(bodies, templates, name, make, kw, problem):
    V, F = make(*bodies["pear"])
    T, faces = templates
    with pytest.raises(BadMeshError) as err:
        fit_body_to_scan(V, F, T, faces, what="in.ply", **kw)
    msg = str(err.value)
    assert msg.startswith("in.ply: not a standing body: ") and "\n" not in msg
    assert problem in msg


def test_refusals_hold_with_holes(bodies):
    """The shape tests on an open scan: holes at the places a scanner
    misses, and an open cut (the torso without legs) pass or fail as the
    closed mesh does."""
    Vp, Fp = bodies["pear"]
    near = np.zeros(len(Vp), bool)
    for c in default_hole_centres(Vp):
        near |= np.linalg.norm(Vp - c, axis=1) < 0.05
    _, _, rep = normalise_scan(Vp, Fp[~near[Fp].any(axis=1)])
    assert rep["leg_loops"] == [2] * 9 and rep["torso_loops"] == [1] * 5 and rep["holes"] >= 4


def test_shape_space_of_the_templates(templates):
    T, _ = templates
    sp = shape_space(T)
    assert sp.basis.shape == (1, T.shape[1], 3) and sp.sigma.shape == (1,)
    lo, hi = sp.body([-1.0]), sp.body([1.0])  # one standard deviation each side: the two bodies
    assert (
        np.allclose(lo, T[0], atol=1e-9)
        and np.allclose(hi, T[1], atol=1e-9)
        or (np.allclose(lo, T[1], atol=1e-9) and np.allclose(hi, T[0], atol=1e-9))
    )
    assert shape_space(T[:1]).basis.shape[0] == 0


@pytest.mark.slow
def test_the_filter_adds_the_fitted_layer(tmp_path, bodies):
    """generate_body_by_scan_fit on a coarse scan layer: a new layer of the
    sample topology whose vertex quality is its distance to the scan."""
    Vr, Fr = remesh(*bodies["pear"], 0.02)
    Vs, Fs, _ = make_scan(Vr, Fr, units="cm", up="z", offset=(0.0, 0.0, 0.3))
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vs, face_matrix=Fs.astype(np.int32)), "my scan")
    r = gst_filters.apply_filter(ms, "generate_body_by_scan_fit", scan=0)
    assert r["layer"] == 1 and ms.mesh_number() == 2
    m = ms.mesh(1)
    assert m.label() == "my scan fitted" and m.vertex_number() == 13348 and m.face_number() == 26692
    q = np.asarray(m.vertex_scalar_array())
    assert q.min() >= 0 and np.median(q) < 0.003  # metres
    assert (r["units"], r["up"], r["components_dropped"]) == ("cm", "z", 2)
    assert r["scan_to_body_mean_mm"] <= 3.0 and r["scan_to_body_p95_mm"] <= 10.0
    assert r["self_intersecting_faces"] == 0
    with pytest.raises(BadMeshError, match="not a standing body"):
        Vb, Fb = box((0, 0, 0), (1, 1, 1))
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vb, face_matrix=Fb.astype(np.int32)), "box")
        gst_filters.apply_filter(ms, "generate_body_by_scan_fit", scan=2)
