"""Bodies: measurements, presets, topology, user meshes, the body filters and CLI."""

import json

import numpy as np
import pymeshlab
import pytest
from click.testing import CliRunner

import gst_filters
from gst_filters.bodies.measure import measure_body, mesh_topology, signed_volume, slice_girth, slice_loops
from gst_filters.errors import BadFileError, BadMeshError, BadParameterError
from gst_filters.io.bodies import SAMPLE_BODIES, load_body, load_body_info, load_rig
from gst_filters.io.mesh import write_mesh
from runner.cli import main


@pytest.fixture(scope="module")
def bodies():
    return {n: load_body(n) for n in SAMPLE_BODIES}


def elliptic_cylinder(a, b, h, n=720, nz=8):
    """Closed, outward-oriented elliptic cylinder (axis z, 0 <= z <= h)."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    zs = np.linspace(0, h, nz)
    ring = np.stack([a * np.cos(t), b * np.sin(t)], 1)
    V = np.concatenate([np.column_stack([ring, np.full(n, z)]) for z in zs])
    F = []
    for k in range(nz - 1):
        i = np.arange(n) + k * n
        j = (np.arange(n) + 1) % n + k * n
        F += [np.stack([i, j, j + n], 1), np.stack([i, j + n, i + n], 1)]
    c0, c1 = len(V), len(V) + 1
    V = np.vstack([V, [0, 0, 0], [0, 0, h]])
    i = np.arange(n)
    j = (i + 1) % n
    F += [np.stack([np.full(n, c0), j, i], 1), np.stack([np.full(n, c1), i + (nz - 1) * n, j + (nz - 1) * n], 1)]
    return V, np.concatenate(F)


def ellipse_perimeter(a, b):
    t = np.linspace(0, 2 * np.pi, 200001)
    return np.trapezoid(np.hypot(a * np.sin(t), b * np.cos(t)), t)


def test_slice_of_elliptic_cylinder_matches_perimeter():
    a, b = 0.17, 0.11
    V, F = elliptic_cylinder(a, b, 1.0)
    assert signed_volume(V, F) > 0
    g, fy = slice_girth(V, F, 0.37)
    # polygon with 720 sides: relative error ~ (2 pi / 720)^2 / 24 ~ 3e-6
    assert g == pytest.approx(ellipse_perimeter(a, b), rel=1e-4)
    assert fy == pytest.approx(-b, abs=1e-6)
    _, _, loop, area = slice_loops(V, F, 0.37)
    assert len(area) == 1 and area[0] == pytest.approx(np.pi * a * b, rel=1e-4)


def test_slice_keeps_largest_loop_or_legs():
    # a big cylinder (torso) and a small one beside it (an arm): torso only
    V1, F1 = elliptic_cylinder(0.15, 0.1, 1.0)
    V2, F2 = elliptic_cylinder(0.03, 0.03, 1.0)
    V2 = V2 + [0.4, 0, 0]
    V = np.vstack([V1, V2])
    F = np.vstack([F1, F2 + len(V1)])
    g, _ = slice_girth(V, F, 0.5)
    assert g == pytest.approx(ellipse_perimeter(0.15, 0.1), rel=1e-4)
    g_all, _ = slice_girth(V, F, 0.5, torso_only=False)
    assert g_all > g + 0.5  # hull spans both
    # two equal "legs": both kept with legs=True: hull = 2 half ellipses + 2 gaps
    V3 = np.vstack([V1 - [0.2, 0, 0], V1 + [0.2, 0, 0]])
    F3 = np.vstack([F1, F1 + len(V1)])
    g_legs, _ = slice_girth(V3, F3, 0.5, legs=True)
    assert g_legs == pytest.approx(ellipse_perimeter(0.15, 0.1) + 4 * 0.2, rel=1e-3)


def test_measure_rejects_non_body():
    V, F = elliptic_cylinder(0.1, 0.1, 1.0)
    with pytest.raises(BadMeshError, match="flat mesh"):
        measure_body(V * [1, 1, 0], F)


@pytest.mark.parametrize("name", SAMPLE_BODIES)
def test_baked_measurements_meet_presets(bodies, name):
    V, F = bodies[name]
    info = load_body_info(name)
    m = measure_body(V, F)
    for k in ("height", "bust", "waist", "hip"):
        assert abs(m[k] - info["targets_cm"][k]) <= 1.0, (k, m[k])
    # landmarks at plausible heights: bust above waist above hip
    assert m["bust_z"] > m["waist_z"] > m["hip_z"]


def test_figure_types_differ(bodies):
    m = {n: measure_body(*bodies[n]) for n in SAMPLE_BODIES}
    assert m["pear"]["hip"] >= m["banana"]["hip"] + 12
    assert abs(m["pear"]["bust"] - m["banana"]["bust"]) <= 3
    assert abs(m["pear"]["waist"] - m["banana"]["waist"]) <= 3
    assert m["apple"]["waist"] >= m["banana"]["waist"] + 20


def test_bodies_topology(bodies):
    F0 = bodies["banana"][1]
    for V, F in bodies.values():
        assert 25_000 <= len(F) <= 40_000
        np.testing.assert_array_equal(F, F0)  # shared topology
        assert len(V) == len(bodies["banana"][0])
        # independent check with pymeshlab
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(V, F))
        t = ms.get_topological_measures()
        assert t["connected_components_number"] == 1
        assert t["is_mesh_two_manifold"]
        assert t["boundary_edges"] == 0 and t["number_holes"] == 0
        assert signed_volume(V, F) > 0.03  # outward, about 60 litres
        # conventions: feet on z = 0, facing -y (toes in front, at y < 0)
        assert V[:, 2].min() == pytest.approx(0.0, abs=1e-9)
        feet = V[V[:, 2] < 0.03]
        assert feet[:, 1].min() < -0.15 and feet[:, 1].max() < 0.1


def test_rig_shapes():
    V, _ = load_body("pear")
    rig = load_rig("pear")
    n = len(V)
    b = len(rig["bone_labels"])
    assert rig["bone_poses"].shape == (b, 4, 4)
    assert rig["bone_parents"].shape == (b,)
    assert rig["vertex_bone_indices"].shape[0] == n
    np.testing.assert_allclose(rig["vertex_bone_weights"].sum(1), 1.0, atol=1e-5)
    assert rig["vertex_bone_indices"].max() < b


def test_mesh_topology_detects_problems():
    V, F = elliptic_cylinder(0.1, 0.1, 1.0, n=16, nz=3)
    t = mesh_topology(V, F)
    assert t["closed"] and t["two_manifold"] and t["oriented"] and t["components"] == 1
    t = mesh_topology(V, F[1:])
    assert not t["closed"] and t["boundary_edges"] == 3
    # two cylinders sharing one vertex: a non-manifold vertex
    V2 = np.vstack([V, V + (V[0] - V[16]) * 0 + [0, 0, 0]])
    F2 = np.vstack([F, F + len(V)])
    F2[F2 == len(V)] = 0  # glue vertex 0 of both copies
    t2 = mesh_topology(V2, F2)
    assert t2["non_manifold_vertices"] >= 1 and not t2["two_manifold"]


@pytest.mark.slow
def test_user_mesh_file(tmp_path):
    V, F = load_body("banana")
    p = tmp_path / "me.obj"
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F[:, [0, 2, 1]]))  # inward-oriented: flipped back
    ms.save_current_mesh(str(p))
    rep = {}
    V2, F2 = load_body(p, report=rep)
    assert rep["flipped"] and signed_volume(V2, F2) > 0
    assert measure_body(V2, F2)["hip"] == pytest.approx(measure_body(V, F)["hip"], abs=1e-3)
    # an open mesh is refused with a clear message
    q = tmp_path / "open.ply"
    write_mesh(q, V, F[10:])
    with pytest.raises(BadMeshError, match=r"open.ply: body is not usable: .*boundary edges"):
        load_body(q)
    V3, _ = load_body(q, require_closed=False)
    assert len(V3) == len(V)
    with pytest.raises(BadParameterError, match="unknown sample body 'mango'"):
        load_body("mango")


def test_filters_generate_body_and_measurements():
    ms = pymeshlab.MeshSet()
    r = gst_filters.apply_filter(ms, "generate_body", body="apple")
    assert r["face_count"] == 26692 and ms.mesh_number() == 1
    r2 = gst_filters.apply_filter(ms, "compute_body_measurements", mesh=0)
    assert r2["waist"] == pytest.approx(r["waist"])
    assert abs(r2["waist"] - load_body_info("apple")["targets_cm"]["waist"]) <= 1.0


def test_cli_measure_and_check(tmp_path):
    runner = CliRunner()
    res = runner.invoke(main, ["body", "measure", "pear", "--json"])
    assert res.exit_code == 0, res.output
    m = json.loads(res.output)
    assert abs(m["hip"] - 108.0) <= 1.0
    res = runner.invoke(main, ["body", "check", "banana"])
    assert res.exit_code == 0 and "two_manifold           True" in res.output
    V, F = load_body("banana")
    q = tmp_path / "open.ply"
    write_mesh(q, V, F[10:])
    res = runner.invoke(main, ["body", "check", str(q)])
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines()[-1].startswith(f"error: {q}: body is not usable:")


@pytest.mark.slow
def test_build_samples_reproduces_baked_banana(tmp_path):
    pytest.importorskip("anny")
    from gst_filters.io.bodies import SAMPLE_BODY_DIR, build_sample_bodies

    facts = build_sample_bodies(tmp_path, names=("banana",))
    assert facts["banana"]["max_error_cm"] <= 1.0
    # the facts to the byte; the mesh and the rig to torch's rounding (its
    # kernels' summation order is the machine's, ~1e-14 m)
    assert (tmp_path / "banana.json").read_bytes() == (SAMPLE_BODY_DIR / "banana.json").read_bytes()
    V, F = load_body(str(tmp_path / "banana.ply"))
    V0, F0 = load_body("banana")
    assert np.array_equal(F, F0) and np.abs(V - V0).max() < 1e-6
    with np.load(tmp_path / "banana_rig.npz") as a, np.load(SAMPLE_BODY_DIR / "banana_rig.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            if a[k].dtype.kind in "fc":
                assert np.abs(a[k] - b[k]).max() < 1e-9, k
            else:
                assert np.array_equal(a[k], b[k]), k
    with pytest.raises(BadFileError, match="exists; refusing to overwrite"):
        build_sample_bodies(tmp_path, names=("banana",))


def test_build_samples_refuses_existing_files(tmp_path):
    """(before any fitting: Anny is not needed to be refused)"""
    from gst_filters.io.bodies import build_sample_bodies

    (tmp_path / "banana_rig.npz").write_bytes(b"")
    with pytest.raises(BadFileError, match=f"^{tmp_path / 'banana_rig.npz'}: exists; refusing to overwrite$"):
        build_sample_bodies(tmp_path, names=("banana",))
    res = CliRunner().invoke(main, ["body", "build-samples", "-o", str(tmp_path), "--name", "banana"])
    assert res.exit_code == 2
    assert res.output == f"error: {tmp_path / 'banana_rig.npz'}: exists; use --force to replace it\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["banana_rig.npz"]
