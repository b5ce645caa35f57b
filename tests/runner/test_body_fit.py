"""``gst body fit``: a scan in, a body of the sample topology and its fit
report out (deterministic bytes); bad input is one line, exit 2, nothing
written."""

import json
import os

import numpy as np
import pymeshlab
import pytest
from click.testing import CliRunner

from gst_filters.bodies.measure import mesh_topology
from gst_filters.bodies.synthetic_scan import box, make_scan
from gst_filters.io.bodies import load_body
from gst_filters.io.mesh import read_mesh, read_vertex_attributes, write_mesh
from runner.cli import main


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def snapshot(root):
    out = {}
    for d, dirs, files in os.walk(root):
        for n in dirs:
            out[os.path.relpath(os.path.join(d, n), root)] = None
        for n in files:
            with open(os.path.join(d, n), "rb") as fh:
                out[os.path.relpath(os.path.join(d, n), root)] = fh.read()
    return out


def refused(root, args, message):
    before = snapshot(root)
    r = invoke(*args)
    assert (r.exit_code, r.output) == (2, f"error: {message}\n")
    assert snapshot(root) == before


@pytest.fixture(scope="module")
def scan_file(tmp_path_factory):
    """A coarse scan of a body outside the family (the pear 4 % taller and
    wider: 172 cm), re-meshed, with holes and strays, in cm, y up."""
    V, F = load_body("pear")
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V * 1.04, face_matrix=F.astype(np.int32)))
    ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(0.02), iterations=3)
    m = ms.current_mesh()
    Vs, Fs, _ = make_scan(m.vertex_matrix(), m.face_matrix().astype(np.int64), units="cm", up="y")
    path = tmp_path_factory.mktemp("scan") / "scan.ply"
    write_mesh(path, Vs, Fs)
    return path


@pytest.fixture
def work(tmp_path):
    """in/scan.ply: the pear in cm, y up (a body of the sample topology);
    in/box.ply: a 0.5 m box."""
    (tmp_path / "in").mkdir()
    (tmp_path / "out").mkdir()
    V, F = load_body("pear")
    write_mesh(tmp_path / "in" / "scan.ply", np.stack([V[:, 0], V[:, 2], -V[:, 1]], axis=1) * 100, F)
    Vb, Fb = box((0, 0, 0), (0.5, 0.5, 0.5))
    write_mesh(tmp_path / "in" / "box.ply", Vb, Fb)
    return tmp_path


@pytest.mark.slow
def test_fit_writes_the_body_and_its_report_the_same_bytes_twice(work, scan_file):
    scan = work / "in" / "remeshed.ply"
    scan.write_bytes(scan_file.read_bytes())
    out = work / "out" / "me.ply"
    r = invoke("body", "fit", scan, "-o", out)
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    assert lines[0].startswith("scan: units cm (detected), up y (detected), facing -y; 2 of 3 components dropped (")
    assert lines[1].startswith("fit error: scan -> body mean ")
    assert "outside its range" not in r.output or "(fitted anyway)" in r.output
    assert lines[-1].startswith(f"wrote {out} (13348 vertices, 26692 triangles) and {work}/out/me.fit.json in ")
    report = work / "out" / "me.fit.json"
    rep = json.loads(report.read_text())
    assert rep["source"] == str(scan) and len(rep["template_names"]) == rep["templates"]
    assert rep["fit_error"]["scan_to_body"]["mean_mm"] <= 3.0 and rep["fit_error"]["scan_to_body"]["p95_mm"] <= 10.0
    V, F = read_mesh(out)
    Vb, Fb = load_body("banana")
    assert np.array_equal(F, Fb) and V.shape == Vb.shape
    topo = mesh_topology(V, F)
    assert topo["closed"] and topo["two_manifold"] and topo["components"] == 1
    q = read_vertex_attributes(out)["quality"]
    assert q.shape == (13348,) and q.min() >= 0 and np.median(q) < 0.003
    first = (out.read_bytes(), report.read_bytes())
    refused(work, ("body", "fit", scan, "-o", out), f"{out}: exists; use --force to replace it")
    r = invoke("body", "fit", scan, "-o", out, "--force", "--report", work / "out" / "me.fit.json")
    assert r.exit_code == 0, r.output
    assert (out.read_bytes(), report.read_bytes()) == first


def test_fit_refuses_what_is_not_a_standing_body(work):
    box_ply = work / "in" / "box.ply"
    refused(
        work,
        ("body", "fit", box_ply, "-o", work / "out" / "b.ply"),
        f"{box_ply}: not a standing body: its depth (front to back, along y) is 1.00 of its height along z, "
        "a standing body's is under 0.6 (a box? a chair?)",
    )


@pytest.mark.parametrize(
    "args, message",
    [
        (("{w}/in/missing.ply", "-o", "{w}/out/b.ply"), "{w}/in/missing.ply: no such file"),
        (("{w}/in/scan.ply", "-o", "{w}/out/b.obj"), "{w}/out/b.obj: must be a .ply file"),
        (
            ("{w}/in/scan.ply", "-o", "{w}/out/b.ply", "--report", "{w}/out/r.txt"),
            "{w}/out/r.txt: must be a .json file",
        ),
        (("{w}/in/scan.ply", "-o", "{w}/nowhere/b.ply"), "{w}/nowhere/b.ply: folder {w}/nowhere does not exist"),
        (("{w}/in/scan.ply", "-o", "{w}/out"), "Invalid value for '-o' / '--output': File '{w}/out' is a directory."),
        (("{w}/in/scan.ply", "-o", "{w}/out/b.ply", "--units", "mm"), None),
    ],
)
def test_fit_refuses_bad_arguments(work, args, message):
    args = [a.format(w=work) for a in args]
    if message is None:  # the pear, in cm, taken for mm
        height = np.ptp(read_mesh(work / "in" / "scan.ply")[0][:, 1]) / 1000
        message = f"{{w}}/in/scan.ply: {height:.4g} m tall in mm (along y): a standing person is 0.5-2.6 m; " + (
            "are the units right?"
        )
    refused(work, ("body", "fit", *args), message.format(w=work))


@pytest.mark.slow
def test_a_body_on_the_sample_topology_passes_through(work):
    out = work / "out" / "pear.ply"
    r = invoke("body", "fit", work / "in" / "scan.ply", "-o", out)
    assert r.exit_code == 0, r.output
    assert "scan: units cm (detected), up y (detected), facing -y; 0 of 1 components dropped" in r.output
    assert "already on the sample topology: units, up axis and placement normalised only" in r.output
    V, F = read_mesh(out)
    Vp, Fp = load_body("pear")
    assert np.array_equal(F, Fp) and np.abs(V - Vp).max() < 1e-9
    assert json.loads((work / "out" / "pear.fit.json").read_text())["passthrough"] is True


def test_fit_refuses_its_input_as_output(work):
    scan = work / "in" / "scan.ply"
    r = invoke("body", "fit", scan, "-o", scan, "--force")
    assert r.exit_code == 2 and r.output.startswith(f"error: {scan}: ") and r.output.count("\n") == 1
    refused(
        work,
        ("body", "fit", scan, "-o", work / "out" / "b.ply", "--report", work / "out" / "b.ply"),
        f"{work}/out/b.ply: the report and the body must be two files",
    )
