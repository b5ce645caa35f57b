"""Sewing patterns: spec validation, the style library and its sizing,
triangulation, placement, the generate_placed_pattern filter and the
`gst pattern` commands."""

import copy
import json

import numpy as np
import pymeshlab
import pytest
from click.testing import CliRunner

import gst_filters
from gst_filters.bodies.measure import mesh_topology
from gst_filters.drape.placed import weld_map
from gst_filters.errors import BadParameterError
from gst_filters.io.bodies import SAMPLE_BODIES, load_body
from gst_filters.io.pattern_files import resolve_pattern, sample_sizing
from gst_filters.patterns import (
    STYLES,
    edge_length_for_vertex_count,
    garment_ease,
    library_pattern,
    mesh_pattern,
    pattern_from_dict,
    pattern_to_dict,
    place_pattern,
    style_names,
)
from gst_filters.patterns.triangulate import triangle_quality, triangulate_polygon
from runner.cli import main

H_TEST = 2.0  # cm: coarse meshes keep the tests quick


def square_spec():
    """Two 40 x 60 cm rectangles sewn along both sides (a tube)."""

    def rect(facing):
        return {
            "edges": [
                {"name": "hem", "kind": "line", "points": [[-20, 80]]},
                {"name": "side_a", "kind": "line", "points": [[20, 80]]},
                {"name": "top", "kind": "quadratic", "points": [[20, 140], [0, 150]]},
                {"name": "side_b", "kind": "line", "points": [[-20, 140]]},
            ],
            "placement": {"kind": "torso", "facing": facing, "anchor_v": 120.0, "landmark": "bust", "clearance": 3.0},
        }

    return {
        "spec_version": 1,
        "name": "tube",
        "units": "cm",
        "panels": {"front": rect("front"), "back": rect("back")},
        "seams": [
            {"a": ["front", "side_a"], "b": ["back", "side_b"], "orientation": "reversed"},
            {"a": ["front", "side_b"], "b": ["back", "side_a"], "orientation": "reversed"},
        ],
    }


@pytest.fixture(scope="module")
def banana():
    return load_body("banana")


@pytest.fixture(scope="module")
def sizes():
    """The library's sizing of the three sample bodies."""
    return sample_sizing()


# ---------------------------------------------------------------- spec
def test_spec_round_trip_and_area():
    p = pattern_from_dict(square_spec(), "tube.json")
    # rectangle 40 x 60 plus a parabolic cap: 2/3 * 40 * 5 (the quadratic
    # with control 10 above the chord peaks 5 above it)
    exact = 40 * 60 + 2.0 / 3.0 * 40 * 5
    assert p.panel("front").area() == pytest.approx(exact, rel=1e-4)
    q = pattern_from_dict(json.loads(json.dumps(pattern_to_dict(p))), "again")
    assert pattern_to_dict(q) == pattern_to_dict(p)


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.pop("seams"), "tube.json: seams: missing"),
        (lambda d: d.update(colour="red"), "tube.json: pattern: unknown field 'colour'"),
        (lambda d: d.update(spec_version=2), "tube.json: spec_version: expects 1, got 2"),
        (
            lambda d: d["panels"]["front"]["edges"][2].update(kind="spline"),
            "tube.json: panels.front.edges[2].kind: expects one of line, quadratic, cubic, polyline, got 'spline'",
        ),
        (
            lambda d: d["panels"]["front"]["edges"][2].update(kind="cubic"),
            "tube.json: panels.front.edges[2].points: expects 3 points (start and 2 controls) for a cubic edge, got 2",
        ),
        (
            lambda d: d["panels"]["front"]["edges"][1].update(points=[[20, "x"]]),
            "tube.json: panels.front.edges[1].points[0]: expects a point [x, y] of two finite numbers, got [20, 'x']",
        ),
        (
            lambda d: d["panels"]["front"].update(edges=d["panels"]["front"]["edges"][::-1]),
            "tube.json: panels.front.edges: outline must run counter-clockwise",
        ),
        (
            lambda d: d["panels"]["front"]["placement"].update(facing="up"),
            "tube.json: panels.front.placement.facing: expects one of front, back, left, right or an angle",
        ),
        (
            lambda d: d["panels"]["back"]["placement"].pop("anchor_v"),
            "tube.json: panels.back.placement.anchor_v: missing",
        ),
        (
            lambda d: d["seams"][0].update(b=["back", "sleeve"]),
            "tube.json: seams[0].b: panel 'back' has no edge 'sleeve'; edges: hem, side_a, top, side_b",
        ),
        (
            lambda d: d["seams"][1].update(a=["front", "side_a"]),
            "tube.json: seams[1].a: edge front.side_a is already sewn in seams[0]",
        ),
        (
            lambda d: d["seams"][0].update(orientation="twisted"),
            "tube.json: seams[0].orientation: expects one of reversed, same, got 'twisted'",
        ),
        (
            lambda d: d["panels"]["front"]["edges"][1].update(points=[[-20, 80]]),
            "tube.json: panels.front.edges[0]: edge 'hem' has zero length",
        ),
        (
            lambda d: d["panels"]["front"]["placement"].update(clearance=0),
            "tube.json: panels.front.placement.clearance: expects a number >= 0.1, got 0",
        ),
    ],
)
def test_spec_errors_name_file_and_field(mutate, message):
    d = square_spec()
    mutate(d)
    with pytest.raises(BadParameterError) as exc:
        pattern_from_dict(d, "tube.json")
    assert str(exc.value).startswith(message)


def test_self_crossing_outline_rejected():
    d = square_spec()
    # a bow tie: swap two corners
    d["panels"]["front"]["edges"] = [
        {"name": "a", "kind": "line", "points": [[0, 0]]},
        {"name": "b", "kind": "line", "points": [[40, 0]]},
        {"name": "c", "kind": "line", "points": [[40, 60]]},
        {"name": "d", "kind": "line", "points": [[60, 30]]},
        {"name": "e", "kind": "line", "points": [[-10, 30]]},
    ]
    d["seams"] = []
    with pytest.raises(BadParameterError, match="outline crosses itself"):
        pattern_from_dict(d, "bow.json")


# ---------------------------------------------------------------- library
@pytest.mark.slow
def test_library_has_20_styles_of_4_types(sizes):
    names = style_names()
    assert len(names) >= 20
    types = {STYLES[n].garment_type for n in names}
    assert types == {"tshirt", "dress", "gown", "jumpsuit"}
    # distinct: no two styles draft the same outline
    areas = {round(library_pattern(n, sizes).area(), 3) for n in names}
    assert len(areas) == len(names)


@pytest.mark.parametrize("name", sorted(STYLES))
def test_ease_non_negative_on_every_body(name, sizes):
    p = library_pattern(name, sizes)
    ease = garment_ease(p, sizes)
    assert set(ease) == set(SAMPLE_BODIES)
    st = STYLES[name]
    for body, e in ease.items():
        assert "bust" in e and "arm" in e
        for k, v in e.items():
            assert v >= 0.0, (body, k, v)
        # the drafted bust ease is kept (the underarm point is widened where
        # the bust line is above the armhole's bottom)
        assert e["bust"] >= st.ease_bust - 0.5


def test_style_file_holds_every_style_by_named_fields():
    import json
    from dataclasses import fields
    from importlib import resources

    from gst_filters.patterns.library import STYLE_FILE, Style

    rows = json.loads(resources.files("gst_filters.patterns").joinpath(STYLE_FILE).read_text())["styles"]
    names = [f.name for f in fields(Style)]
    assert [r["name"] for r in rows] == list(STYLES)
    for r in rows:
        assert set(r) - {"note"} == {"name", *names}
        assert STYLES[r["name"]] == Style(**{k: r[k] for k in names})
    # the form of a number is kept: the pattern's parameters (and the
    # dataset manifests that record them) hold the value as written
    p = STYLES["tshirt_classic"]
    assert type(p.length) is int and type(p.flare) is float


def _row(**over):
    row = {
        "name": "tee",
        "garment_type": "tshirt",
        "length": 22,
        "ease_bust": 10,
        "ease_waist": 14,
        "ease_hip": 8,
        "sleeve_length": 16,
        "flare": 0.0,
        "neckline_depth": 8,
        "sleeve_ease": 8.0,
        "crotch_drop": 6.0,
    }
    row.update(over)
    return {k: v for k, v in row.items() if v is not None}


@pytest.mark.parametrize(
    "rows, message",
    [
        ([_row(flare=None)], "s.json: styles[0] (tee): missing field 'flare'; fields: name, garment_type, "),
        ([_row(colour="red")], "s.json: styles[0] (tee): unknown field 'colour'"),
        (
            [_row(garment_type="toga")],
            "s.json: styles[0] (tee): garment_type expects one of tshirt, dress, gown, jumpsuit, got 'toga'",
        ),
        ([_row(length=True)], "s.json: styles[0] (tee): length expects a finite number, got True"),
        ([_row(ease_hip="8")], "s.json: styles[0] (tee): ease_hip expects a finite number, got '8'"),
        ([_row(), _row(length=30)], "s.json: styles[1] (tee): style 'tee' given twice"),
        ([{"length": 22}], "s.json: styles[0]: expects an object with a 'name'"),
        ({"tee": _row()}, "s.json: expects a list of styles, got dict"),
    ],
)
def test_parse_styles_errors(rows, message):
    from gst_filters.patterns.library import parse_styles

    with pytest.raises(BadParameterError) as exc:
        parse_styles(rows, "s.json")
    assert str(exc.value).startswith(message)


def test_parse_styles_note_is_not_a_parameter():
    from gst_filters.patterns.library import Style, parse_styles

    st = parse_styles([_row(note="why")], "s.json")
    assert st == {"tee": Style("tshirt", 22, 10, 14, 8, 16, 0.0, 8, 8.0, 6.0)}


def test_library_is_sized_by_its_argument(sizes):
    # drafted for one body only, the garment is no wider than for all three
    # (whose girth at every height is the largest of theirs), and the ease
    # is measured on that body only
    from gst_filters.io.pattern_files import sample_frames
    from gst_filters.patterns import sizing

    one = sizing({"banana": sample_frames()["banana"]})
    p1 = library_pattern("tshirt_classic", one)
    p3 = library_pattern("tshirt_classic", sizes)
    assert p1.area() < p3.area()
    assert set(garment_ease(p1, one)) == {"banana"}
    with pytest.raises(BadParameterError, match="unknown style 'toga'; valid: dress_aline"):
        library_pattern("toga", sizes)


# ---------------------------------------------------------------- triangulation
def test_triangulate_square_area_and_quality():
    from gst_filters.patterns.triangulate import resample_polyline

    corners = np.array([[0, 0], [30, 0], [30, 20], [0, 20]], float)
    B = np.vstack(
        [
            resample_polyline(np.vstack([corners[k], corners[(k + 1) % 4]]), 15 if k % 2 == 0 else 10)[:-1]
            for k in range(4)
        ]
    )
    X, T = triangulate_polygon(B, 2.0)
    np.testing.assert_array_equal(X[: len(B)], B)  # boundary kept, in order
    q = triangle_quality(X, T, 2.0)
    assert q["min_angle_deg"] > 30
    a, b = X[T[:, 1]] - X[T[:, 0]], X[T[:, 2]] - X[T[:, 0]]
    area = 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()
    assert area == pytest.approx(600.0, rel=1e-9)


@pytest.mark.parametrize("name", ["tshirt_classic", "dress_aline", "gown_ball", "jumpsuit_wide"])
def test_pattern_mesh_seams_areas_quality(name, sizes):
    p = library_pattern(name, sizes)
    m = mesh_pattern(p, H_TEST)
    # seams: both edges the same vertex count, pairs follow the orientation
    for s in p.seams:
        assert len(m.edge_vertices[s.a]) == len(m.edge_vertices[s.b])
    assert len(m.seam_pairs) == sum(len(m.edge_vertices[s.a]) for s in p.seams)
    # rest shape: triangle areas sum to the outline's area (chords of curves
    # lose a little)
    for pi, panel in enumerate(p.panels):
        F = m.faces[m.panel[m.faces[:, 0]] == pi]
        X = m.uv
        a = 0.5 * (
            (X[F[:, 1], 0] - X[F[:, 0], 0]) * (X[F[:, 2], 1] - X[F[:, 0], 1])
            - (X[F[:, 1], 1] - X[F[:, 0], 1]) * (X[F[:, 2], 0] - X[F[:, 0], 0])
        )
        assert (a > 0).all()  # counter-clockwise
        assert a.sum() == pytest.approx(panel.area(), rel=5e-3)
    # quality floor
    for q in m.quality.values():
        assert q["min_angle_deg"] >= 15.0
        assert q["p01_angle_deg"] >= 30.0
        assert 0.85 <= q["edge_mean_over_h"] <= 1.15
    # welding the seams gives one consistently oriented two-manifold
    w = weld_map(len(m.uv), m.seam_pairs)
    Fw = w[m.faces]
    topo = mesh_topology(np.zeros((w.max() + 1, 3)), Fw)
    assert topo["two_manifold"] and topo["oriented"] and topo["components"] == 1


@pytest.mark.slow
def test_edge_length_for_vertex_count(sizes):
    p = library_pattern("tshirt_classic", sizes)
    h = edge_length_for_vertex_count(p, 11000)
    n = len(mesh_pattern(p, h).uv)
    assert abs(n - 11000) <= 0.03 * 11000


# ---------------------------------------------------------------- placement
def _signed_distance(V, F, P):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
    q = o3d.core.Tensor(P.astype(np.float32))
    sd = scene.compute_signed_distance(q).numpy()
    cp = scene.compute_closest_points(q)["points"].numpy()
    return sd, cp


def test_push_out_gets_out_a_vertex_whose_normal_runs_along_the_skin():
    # a strip in the x-z plane (normal along y) reaching 5 cm into a body of
    # revolution at its waist (r 13 cm): pushed along its own normal, a
    # vertex moves along the skin, and 12 pushes of at most 6 mm leave 8 of
    # them inside; the pushes along the skin's normal that follow get every
    # one out
    from gst_filters.drape.primitives import revolved_body
    from gst_filters.patterns.push_out import push_out as _push_out

    V, F = revolved_body(60, 48)
    nu, nv = 21, 5
    X, Z = np.meshgrid(np.linspace(0.08, 0.30, nu), np.linspace(0.94, 0.96, nv), indexing="ij")
    P = np.stack([X.ravel(), np.zeros(X.size), Z.ravel()], axis=1)
    idx = np.arange(nu * nv).reshape(nu, nv)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    assert (_signed_distance(V, F, P)[0] < 0).sum() == 25
    P2, sd, moved, inside0, _ = _push_out(P, faces, V, F, 0.003)
    assert inside0.sum() == 25 and moved > 0
    np.testing.assert_allclose(sd, _signed_distance(V, F, P2)[0], atol=1e-6)
    assert sd.min() > 0.0
    # a strip the normal push gets out is left as that push leaves it
    Q = P + [0.04, 0.0, 0.0]
    Q2, sdq, _, _, _ = _push_out(Q, faces, V, F, 0.003)
    Q3, _, _, _, _ = _push_out(Q, faces, V, F, 0.003, iterations=40)
    assert sdq.min() > 0.0 and Q2.tobytes() == Q3.tobytes()


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, body",
    [("tshirt_classic", "apple"), ("gown_ball", "pear"), ("jumpsuit_classic", "banana"), ("dress_loose", "pear")],
)
def test_placed_pattern_outside_body(name, body, sizes):
    V, F = load_body(body)
    p = library_pattern(name, sizes)
    pp = place_pattern(p, V, F, edge_length_m=H_TEST / 100)
    n = len(pp.rest_uv)
    assert pp.placed.shape == (n, 3) and pp.panel.shape == (n,)
    assert pp.faces.dtype == np.int64 and pp.seam_pairs.shape[1] == 2
    np.testing.assert_allclose(pp.rest_uv * 100, mesh_pattern(p, H_TEST).uv)
    sd, cp = _signed_distance(V, F, pp.placed)
    assert sd.min() > 0.0  # no vertex inside the body
    assert pp.meta["placement_min_distance_m"] > 0.0
    # normals point away from the body: from the vertical body axis for the
    # torso panels, from the sleeve's own axis (its principal direction) for
    # the sleeves
    P = pp.placed[pp.faces]
    N = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
    C = P.mean(axis=1)
    fp = pp.panel[pp.faces[:, 0]]
    radial = C.copy()
    radial[:, 2] = 0.0
    for pi, pan in enumerate(p.panels):
        if pan.placement["kind"] == "arm":
            X = pp.placed[pp.panel == pi]
            c0 = X.mean(axis=0)
            axis = np.linalg.svd(X - c0, full_matrices=False)[2][0]
            sel = fp == pi
            d = C[sel] - c0
            radial[sel] = d - (d @ axis)[:, None] * axis
    out = (radial * N).sum(axis=1) > 0
    assert out.mean() > 0.995
    # panels do not intersect each other nor themselves (pymeshlab's check)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(pp.placed, pp.faces))
    ms.compute_selection_by_self_intersections_per_face()
    assert ms.current_mesh().selected_face_number() == 0
    # seam gaps bounded: panels start near their partners
    gap = np.linalg.norm(pp.placed[pp.seam_pairs[:, 0]] - pp.placed[pp.seam_pairs[:, 1]], axis=1)
    assert gap.max() < 0.45


@pytest.mark.parametrize("body", ["banana", "apple", "pear"])
def test_torso_panels_clear_the_arms(body, sizes):
    # the torso panels pass in front of / behind the arm roots: none of
    # their vertices starts inside the body (the push-out has nothing to
    # do), no edge runs through it, and the placement stretch stays small
    # (panels wrapped through the arms stretch about 4 at the armholes)
    from gst_filters.drape.pd_terms import deformation_singular_values, rest_frames

    V, F = load_body(body)
    pp = place_pattern(library_pattern("tshirt_classic", sizes), V, F, edge_length_m=H_TEST / 100)
    for name in ("front", "back"):
        assert pp.meta["placement_inside_before_push"][name] == 0
        assert pp.meta["placement_crossing_edges"][name] == 0
    # the sleeve caps (tall: the armhole leaves the side seam and the
    # shoulder line square) start with a few edges through the shoulder;
    # the drape's edge contact pushes them out in the first sew steps
    for name in ("sleeve_left", "sleeve_right"):
        assert pp.meta["placement_crossing_edges"][name] <= 8
    Dinv, _ = rest_frames(pp.rest_uv, pp.faces)
    s, _ = deformation_singular_values(pp.placed, pp.faces, Dinv)
    torso = np.isin(pp.panel[pp.faces[:, 0]], [pp.panel_names.index("front"), pp.panel_names.index("back")])
    # (about 2.8: the armhole leaves the side seam and the shoulder line square)
    assert s[torso].max() < 3.0
    assert np.percentile(s[torso], 99) < 1.7


def test_placement_is_deterministic(banana, sizes):
    p = library_pattern("tshirt_fitted", sizes)
    a = place_pattern(p, *banana, edge_length_m=0.025)
    b = place_pattern(p, *banana, edge_length_m=0.025)
    np.testing.assert_array_equal(a.placed, b.placed)
    np.testing.assert_array_equal(a.faces, b.faces)


def test_spec_with_radius_wrap(banana):
    d = square_spec()
    for pn in d["panels"].values():
        pn["placement"]["radius"] = 30.0
    p = pattern_from_dict(d, "tube.json")
    pp = place_pattern(p, *banana, edge_length_m=0.03)
    r = np.hypot(pp.placed[:, 0], pp.placed[:, 1])
    assert r.min() > 0.29  # on (or pushed out of) the 30 cm cylinder


@pytest.mark.slow
@pytest.mark.parametrize("name, body", [("dress_scoop", "banana"), ("tshirt_fitted", "pear")])
def test_sleeves_round_the_arm_centreline_start_outside_the_arm(name, body, sizes):
    # a straight tube along the fitted arm line starts with vertices inside
    # the arm near the hem (the A-pose arm bends); rings centred on the
    # arm's own slice centres start (almost) clear of it
    V, F = load_body(body)
    p = library_pattern(name, sizes)
    ax = place_pattern(p, V, F, edge_length_m=H_TEST / 100)
    cl = place_pattern(p, V, F, edge_length_m=H_TEST / 100, arm_placement="centreline")
    assert ax.meta["arm_placement"] == "axis" and cl.meta["arm_placement"] == "centreline"

    def inside(pp):
        return sum(v for k, v in pp.meta["placement_inside_before_push"].items() if k.startswith("sleeve"))

    assert inside(ax) > 0 and inside(cl) < inside(ax) / 2
    assert _signed_distance(V, F, cl.placed)[0].min() > 0.0
    # the torso panels and the triangulation are the same; only sleeves move
    np.testing.assert_array_equal(cl.faces, ax.faces)
    sleeve = np.isin(cl.panel, [i for i, n in enumerate(cl.panel_names) if n.startswith("sleeve")])
    assert np.abs(cl.placed[sleeve] - ax.placed[sleeve]).max() > 0.005
    # the default is "axis", the same bytes
    assert (
        place_pattern(p, V, F, edge_length_m=H_TEST / 100, arm_placement="axis").placed.tobytes() == ax.placed.tobytes()
    )
    with pytest.raises(BadParameterError, match="arm placement must be one of axis, centreline, got 'bent'"):
        place_pattern(p, V, F, edge_length_m=H_TEST / 100, arm_placement="bent")


# ---------------------------------------------------------------- filter + CLI
@pytest.mark.slow
def test_filter_generate_placed_pattern():
    ms = pymeshlab.MeshSet()
    gst_filters.apply_filter(ms, "generate_body", body="banana")
    r = gst_filters.apply_filter(ms, "generate_placed_pattern", pattern="tshirt_cropped", body=0, edge_length=0.03)
    assert ms.mesh_number() == 2 and r["layer"] == 1
    assert r["panel_count"] == 4 and r["min_body_distance_m"] > 0
    assert ms.current_mesh().vertex_number() == r["vertex_count"]
    a = ms.current_mesh().vertex_matrix().copy()
    r = gst_filters.apply_filter(
        ms, "generate_placed_pattern", pattern="tshirt_cropped", body=0, edge_length=0.03, arm_placement="centreline"
    )
    assert r["layer"] == 2 and ms.current_mesh().vertex_number() == len(a)
    assert not np.array_equal(ms.current_mesh().vertex_matrix(), a)
    with pytest.raises(BadParameterError, match="ArmPlacement"):
        gst_filters.apply_filter(
            ms, "generate_placed_pattern", pattern="tshirt_cropped", body=0, edge_length=0.03, arm_placement="bent"
        )
    assert ms.mesh_number() == 3
    with pytest.raises(BadParameterError, match="unknown style 'toga'"):
        gst_filters.apply_filter(ms, "generate_placed_pattern", pattern="toga", body=0, edge_length=0.03)


@pytest.mark.slow
def test_cli_pattern_list_export_mesh(tmp_path, sizes):
    runner = CliRunner()
    res = runner.invoke(main, ["pattern", "list"])
    assert res.exit_code == 0
    assert len(res.output.strip().splitlines()) == len(STYLES)
    spec = tmp_path / "tee.json"
    res = runner.invoke(main, ["pattern", "export", "tshirt_cropped", "-o", str(spec)])
    assert res.exit_code == 0, res.output
    assert pattern_to_dict(resolve_pattern(str(spec))) == pattern_to_dict(library_pattern("tshirt_cropped", sizes))
    res = runner.invoke(main, ["pattern", "export", "tshirt_cropped", "-o", str(spec)])
    assert res.exit_code == 2
    assert res.stderr.strip() == f"error: {spec}: exists; refusing to overwrite"
    out = tmp_path / "placed.ply"
    res = runner.invoke(main, ["pattern", "mesh", str(spec), "--body", "pear", "--edge-length", "0.03", "-o", str(out)])
    assert res.exit_code == 0, res.output
    from gst_filters.io.mesh import read_mesh, read_vertex_attributes

    V, F = read_mesh(out)
    assert len(V) > 500 and read_vertex_attributes(out)["panel"].max() == 3
    out2 = tmp_path / "placed_cl.ply"
    res = runner.invoke(
        main,
        [
            "pattern",
            "mesh",
            str(spec),
            "--body",
            "pear",
            "--edge-length",
            "0.03",
            "--arm-placement",
            "centreline",
            "-o",
            str(out2),
        ],
    )
    assert res.exit_code == 0, res.output
    V2, F2 = read_mesh(out2)
    assert np.array_equal(F2, F) and not np.array_equal(V2, V)
    res = runner.invoke(main, ["pattern", "mesh", str(spec), "--arm-placement", "bent", "-o", str(tmp_path / "z.ply")])
    assert res.exit_code == 2 and not (tmp_path / "z.ply").exists()
    assert res.stderr.strip() == "error: arm placement must be one of axis, centreline, got 'bent'"
    res = runner.invoke(main, ["pattern", "mesh", "toga", "-o", str(tmp_path / "x.ply")])
    assert res.exit_code == 2 and res.stderr.startswith("error: unknown style 'toga'")
    assert not (tmp_path / "x.ply").exists()
    bad = copy.deepcopy(square_spec())
    bad["seams"][0]["orientation"] = "twisted"
    bp = tmp_path / "bad.json"
    bp.write_text(json.dumps(bad))
    res = runner.invoke(main, ["pattern", "mesh", str(bp), "-o", str(tmp_path / "y.ply")])
    assert res.exit_code == 2
    assert res.stderr.strip() == ("error: bad.json: seams[0].orientation: expects one of reversed, same, got 'twisted'")


# ---------------------------------------------------------------- layering
def test_patterns_package_reads_no_files_and_imports_nothing_above_it():
    # patterns/ works on plain data: its only read is its own style data
    # (importlib.resources); spec files and the sample bodies are io/'s
    import ast
    from pathlib import Path

    import gst_filters.patterns as pkg

    below = (
        "gst_filters.errors",
        "gst_filters.geometry",
        "gst_filters.bodies",
        "gst_filters.drape",
        "gst_filters.patterns",
    )
    banned_calls = {
        "open",
        "os.replace",
        "os.rename",
        "os.remove",
        "os.unlink",
        "np.save",
        "np.savez",
        "np.load",
        "json.dump",
        "json.load",
    }
    for path in sorted(Path(pkg.__file__).parent.glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("gst_filters"):
                assert node.module.startswith(below), (path.name, node.module)
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
                assert not {"shutil", "tempfile", "pickle"} & set(names), (path.name, names)
            if isinstance(node, ast.Call):
                name = ast.unparse(node.func)
                assert name not in banned_calls, (path.name, node.lineno, name)
