"""Interop with real MeshLab 2020.09 (meshlabserver under xvfb) and with
pymeshlab's own script replay."""

import os
import shutil
import subprocess

import numpy as np
import plyfile
import pymeshlab
import pytest
from click.testing import CliRunner
from conftest import grid_mesh

from gst_filters.io.mesh import write_mesh
from runner.cli import main
from runner.mlp import read_project
from runner.mlx import read_script

HAVE_MESHLAB = shutil.which("meshlabserver") is not None and shutil.which("xvfb-run") is not None
needs_meshlab = pytest.mark.skipif(
    not HAVE_MESHLAB,
    reason="meshlabserver or xvfb-run not installed (Debian: apt-get install meshlab xvfb; CI has them)",
)

FOLD = "Garment Style Transfer: Fold Curvature per Vertex"


def meshlabserver(*args, cwd):
    r = subprocess.run(
        ["xvfb-run", "-a", "meshlabserver", *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout + r.stderr


def _wavy(n=9):
    V, F = grid_mesh(n, n - 1)
    V[:, 2] = 0.15 * np.sin(5 * V[:, 0]) * np.cos(3 * V[:, 1])
    return V, F


@pytest.fixture
def run_output(tmp_path):
    V, F = _wavy()
    write_mesh(tmp_path / "garment.ply", V, F)
    write_mesh(tmp_path / "body.ply", V * 0.5, F)
    script = tmp_path / "s.mlx"
    script.write_text(f"""<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="{FOLD}"><Param type="RichMesh" value="0" name="Mesh"/></filter>
 <filter name="Garment Style Transfer: Fold Curvature Difference">
  <Param type="RichMesh" value="0" name="MeshA"/><Param type="RichMesh" value="1" name="MeshB"/>
 </filter>
</FilterScript>
""")
    out = tmp_path / "out"
    r = CliRunner().invoke(
        main,
        [
            "run",
            str(script),
            "-i",
            str(tmp_path / "garment.ply"),
            "-i",
            str(tmp_path / "body.ply"),
            "-o",
            str(out),
            "--quiet",
        ],
    )
    assert r.exit_code == 0, r.output
    return out


@needs_meshlab
def test_meshlab_loads_our_project_with_every_layer(run_output, tmp_path):
    check = tmp_path / "check.mlp"
    meshlabserver("-p", run_output / "project.mlp", "-w", check, cwd=tmp_path)
    ours = read_project(run_output / "project.mlp")
    theirs = read_project(check)
    assert len(ours.layers) == 3
    # meshlabserver -w saves every loaded layer again as <file>_out.ply, labelled by file
    stems = [os.path.splitext(os.path.basename(L.filename))[0] for L in ours.layers]
    assert [L.label for L in theirs.layers] == [f"{s}_out.ply" for s in stems]
    assert all(np.array_equal(L.matrix, np.eye(4)) for L in theirs.layers)
    for a, b in zip(ours.layers, theirs.layers):  # each layer came with all its data
        pa, pb = plyfile.PlyData.read(a.filename), plyfile.PlyData.read(b.filename)
        assert (len(pa["vertex"]), len(pa["face"])) == (len(pb["vertex"]), len(pb["face"]))


@needs_meshlab
def test_meshlab_loads_hidden_layers_of_our_project(run_output, tmp_path):
    """A hidden layer survives gst run (pymeshlab's save_project drops it) and MeshLab loads it."""
    src = run_output / "hidden.mlp"
    src.write_text((run_output / "project.mlp").read_text().replace('visible="1"', 'visible="0"', 1))
    empty = tmp_path / "empty.mlx"
    empty.write_text("<!DOCTYPE FilterScript>\n<FilterScript/>\n")
    out2 = tmp_path / "out2"
    r = CliRunner().invoke(main, ["run", str(empty), "--project", str(src), "-o", str(out2), "--quiet"])
    assert r.exit_code == 0, r.output
    assert [L.visible for L in read_project(out2 / "project.mlp").layers] == [False, True, True]
    check = tmp_path / "check2.mlp"
    meshlabserver("-p", out2 / "project.mlp", "-w", check, cwd=tmp_path)
    assert len(read_project(check).layers) == 3


@needs_meshlab
def test_meshlab_keeps_our_vertex_quality(run_output, tmp_path):
    src = run_output / "00_garment.ply"
    dst = tmp_path / "y.ply"
    meshlabserver("-i", src, "-o", dst, "-m", "vq", cwd=tmp_path)
    a = plyfile.PlyData.read(str(src))["vertex"]
    b = plyfile.PlyData.read(str(dst))["vertex"]
    assert len(a) == len(b)
    q_ours = np.asarray(a["quality"], dtype=np.float64)
    q_meshlab = np.asarray(b["quality"], dtype=np.float64)
    assert np.ptp(q_ours) > 0.01  # a real field, not a constant
    # MeshLab 2020.09 stores quality as float: equal within float precision
    assert np.allclose(q_meshlab, q_ours, rtol=2**-23, atol=1e-7 * np.abs(q_ours).max())
    assert np.allclose(
        np.column_stack([b["x"], b["y"], b["z"]]), np.column_stack([a["x"], a["y"], a["z"]]), rtol=2**-23, atol=1e-7
    )


@needs_meshlab
def test_meshlab_reads_a_dataset_garment_in_single_precision_exactly(tmp_path):
    # the dataset's garments are floats (positions and the stretch quality):
    # MeshLab 2020.09 keeps them bit for bit and the faces as they are
    V, F = _wavy()
    V = V + 1.0 / 3.0
    src, dst = tmp_path / "g.ply", tmp_path / "g_ml.ply"
    write_mesh(src, V, F, quality=1.0 + V[:, 2] / 3.0, single_precision=True)
    meshlabserver("-i", src, "-o", dst, "-m", "vq", cwd=tmp_path)
    a, b = plyfile.PlyData.read(str(src)), plyfile.PlyData.read(str(dst))
    for n in ("x", "y", "z", "quality"):
        assert a["vertex"][n].dtype == np.float32
        np.testing.assert_array_equal(b["vertex"][n], a["vertex"][n])
    np.testing.assert_array_equal(np.vstack(b["face"]["vertex_indices"]), np.vstack(a["face"]["vertex_indices"]))


def test_pymeshlab_saved_script_replays_like_apply_filter_script(tmp_path):
    """A script written by pymeshlab's save_filter_script, replayed by gst run,
    gives the mesh pymeshlab's own apply_filter_script gives."""
    V, F = _wavy(12)
    centre = 5 * 11 + 5  # an interior vertex: drop its fan to make a hole to close
    F = F[~(F == centre).any(axis=1)]
    V = np.vstack([V, V[:5]])  # duplicated vertices for the first filter to remove
    write_mesh(tmp_path / "in.ply", V, F)
    rec = pymeshlab.MeshSet()
    rec.load_new_mesh(str(tmp_path / "in.ply"))
    rec.meshing_remove_duplicate_vertices()
    rec.meshing_remove_unreferenced_vertices()
    rec.apply_coord_laplacian_smoothing(stepsmoothnum=2, boundary=False)
    rec.meshing_close_holes(maxholesize=40, refinehole=True, refineholeedgelen=pymeshlab.PercentageValue(5.0))
    rec.compute_scalar_by_discrete_curvature_per_vertex(curvaturetype="ABS Curvature")
    # RichColor, RichDynamicFloat, RichDirection/RichPosition, RichMatrix44f
    rec.set_color_per_vertex(color1=pymeshlab.Color(200, 30, 40, 255))
    rec.apply_color_brightness_contrast_gamma_per_vertex(brightness=20.0, contrast=10.0, gamma=1.2)
    rec.compute_matrix_from_rotation(
        rotaxis="custom axis",
        customaxis=np.array([0.0, 1.0, 1.0]),
        angle=30.0,
        rotcenter="custom point",
        customcenter=np.array([0.1, 0.2, 0.3]),
    )
    M = np.array([[1.0, 0.1, 0.0, 0.5], [0.0, 1.0, 0.2, -0.25], [0.0, 0.0, 2.0, 1.0], [0.0, 0.0, 0.0, 1.0]])
    rec.set_matrix(transformmatrix=M)
    rec.save_filter_script(str(tmp_path / "pm.mlx"))
    types = {p.rich_type for f in read_script(tmp_path / "pm.mlx").filters for p in f.params}
    assert {
        "RichColor",
        "RichDynamicFloat",
        "RichDirection",
        "RichPosition",
        "RichMatrix44f",
        "RichAbsPerc",
        "RichEnum",
        "RichInt",
        "RichBool",
    } <= types

    ref = pymeshlab.MeshSet()
    ref.load_new_mesh(str(tmp_path / "in.ply"))
    ref.load_filter_script(str(tmp_path / "pm.mlx"))
    ref.apply_filter_script()

    out = tmp_path / "out"
    r = CliRunner().invoke(
        main, ["run", str(tmp_path / "pm.mlx"), "-i", str(tmp_path / "in.ply"), "-o", str(out), "--quiet"]
    )
    assert r.exit_code == 0, r.output
    got = pymeshlab.MeshSet()
    got.load_new_mesh(str(out / "00_in.ply"))
    g, e = got.current_mesh(), ref.current_mesh()
    assert g.vertex_number() == e.vertex_number() and g.face_number() == e.face_number()
    assert e.face_number() > F.shape[0] + 4  # the hole was closed and refined
    assert np.allclose(g.vertex_matrix(), e.vertex_matrix(), atol=1e-12)
    assert np.array_equal(g.face_matrix(), e.face_matrix())
    assert np.allclose(g.vertex_scalar_array(), e.vertex_scalar_array(), rtol=1e-12, atol=1e-12)
    assert np.array_equal(g.vertex_color_matrix(), e.vertex_color_matrix())
    assert np.ptp(e.vertex_matrix()[:, 2]) > 0.5  # the matrices were applied


@needs_meshlab
def test_exported_script_replays_in_meshlab_like_gst_run(tmp_path):
    """`gst script export` of built-ins whose parameters MeshLab 2020.09 has:
    meshlabserver -s and gst run give the same mesh (MeshLab computes in float)."""
    V, F = _wavy(10)
    write_mesh(tmp_path / "in.ply", V, F)
    s = tmp_path / "smooth.mlx"
    r = CliRunner().invoke(
        main,
        [
            "script",
            "export",
            "apply_coord_laplacian_smoothing",
            "Taubin Smooth",
            "-o",
            str(s),
            "--mesh",
            str(tmp_path / "in.ply"),
        ],
    )
    assert r.exit_code == 0, r.output
    meshlabserver("-i", tmp_path / "in.ply", "-o", tmp_path / "ml.ply", "-s", s, cwd=tmp_path)
    r = CliRunner().invoke(main, ["run", str(s), "-i", str(tmp_path / "in.ply"), "-o", str(tmp_path / "o"), "--quiet"])
    assert r.exit_code == 0, r.output
    a = plyfile.PlyData.read(str(tmp_path / "ml.ply"))["vertex"]
    b = plyfile.PlyData.read(str(tmp_path / "o" / "00_in.ply"))["vertex"]
    A = np.column_stack([a["x"], a["y"], a["z"]]).astype(np.float64)
    B = np.column_stack([b["x"], b["y"], b["z"]])
    assert np.abs(B - V).max() > 1e-3  # the smoothing moved vertices
    assert np.allclose(A, B, atol=1e-6)
