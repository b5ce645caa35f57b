"""gst run / gst filters / gst script export through click's CliRunner."""

import json
import os
import re

import numpy as np
import pymeshlab
import pytest
from click.testing import CliRunner
from conftest import grid_mesh

from gst_filters.io.mesh import read_vertex_attributes, write_mesh
from gst_filters.registry import all_filters
from runner.builtins import supported_builtins
from runner.cli import main
from runner.mlp import read_project
from runner.mlx import read_script

FOLD = "Garment Style Transfer: Fold Curvature per Vertex"
SCRIPT = f"""<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="Remove Duplicate Vertices"/>
 <filter name="{FOLD}">
  <Param type="RichMesh" value="0" name="Mesh"/>
 </filter>
 <filter name="Discrete Curvatures">
  <Param value="1" type="RichEnum" enum_val0="Mean Curvature" enum_val1="Gaussian Curvature" name="CurvatureType" enum_val3="ABS Curvature" enum_val2="RMS Curvature" enum_cardinality="4"/>
 </filter>
</FilterScript>
"""  # noqa: E501


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture
def inputs(tmp_path):
    V, F = grid_mesh(8, 7)
    V[:, 2] = 0.2 * np.sin(4 * V[:, 0])
    mesh = tmp_path / "g.ply"
    write_mesh(mesh, V, F)
    V2, F2 = grid_mesh(4, 4)
    write_mesh(tmp_path / "h.ply", V2 + 2.0, F2)
    script = tmp_path / "s.mlx"
    script.write_text(SCRIPT)
    return mesh, script


def test_run_writes_layers_project_results(inputs, tmp_path):
    mesh, script = inputs
    out = tmp_path / "out"
    r = invoke("run", script, "-i", mesh, "-i", tmp_path / "h.ply", "-o", out)
    assert r.exit_code == 0, r.output
    assert f"[2/3] {FOLD} ..." in r.output and "wrote" in r.output
    assert sorted(os.listdir(out)) == [
        ".gst-output",
        "00_g.ply",
        "01_h.ply",
        "project.mlp",
        "results.json",
        "timings.json",
    ]
    assert json.loads((out / ".gst-output").read_text()) == {"format": "gst-output", "kind": "run"}
    res = json.loads((out / "results.json").read_text())
    assert [f["name"] for f in res["filters"]] == [
        "meshing_remove_duplicate_vertices",
        "compute_scalar_by_fold_curvature_per_vertex",
        "compute_scalar_by_discrete_curvature_per_vertex",
    ]
    assert res["filters"][2]["params"] == {"curvaturetype": "Gaussian Curvature"}
    assert res["filters"][1]["result"]["vertex_count"] == 56
    assert [L["label"] for L in res["layers"]] == ["g", "h"]
    assert [L.label for L in read_project(out / "project.mlp").layers] == ["g", "h"]
    a = read_vertex_attributes(out / "00_g.ply")
    assert set(a) == {"quality", "fold_curvature"}
    # the built-in ran on the current layer (our filter made layer 0 current): quality is
    # pymeshlab's Gaussian curvature, the fold curvature stays as a named attribute
    ref = pymeshlab.MeshSet()
    ref.load_new_mesh(str(mesh))
    ref.compute_scalar_by_discrete_curvature_per_vertex(curvaturetype="Gaussian Curvature")
    assert np.allclose(a["quality"], ref.current_mesh().vertex_scalar_array())
    t = json.loads((out / "timings.json").read_text())
    assert len(t["filters"]) == 3 and t["total_seconds"] > 0


def test_results_are_the_same_bytes_every_run(inputs, tmp_path):
    mesh, script = inputs
    outs = [tmp_path / "o1", tmp_path / "o2"]
    for o in outs:
        assert invoke("run", script, "-i", mesh, "-o", o, "--quiet").exit_code == 0
    for name in ("results.json", "project.mlp", "00_g.ply"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes()
    r = invoke("run", script, "-i", mesh, "-o", outs[0], "--json")
    assert r.exit_code == 2
    assert r.output == f"error: {outs[0]}: exists; use --force to replace it\n"
    r = invoke("run", script, "-i", mesh, "-o", outs[0], "--json", "--force")
    assert r.exit_code == 0
    assert json.loads(r.stdout) == json.loads((outs[1] / "results.json").read_text())
    assert (outs[0] / "results.json").read_bytes() == (outs[1] / "results.json").read_bytes()


def test_run_on_project_keeps_hidden_and_freezes_matrix(inputs, tmp_path):
    mesh, script = inputs
    proj = tmp_path / "p.mlp"
    proj.write_text("""<!DOCTYPE MeshLabDocument>
<MeshLabProject><MeshGroup>
 <MLMesh label="g" filename="g.ply" visible="1"><MLMatrix44>
1 0 0 5
0 1 0 0
0 0 1 0
0 0 0 1
</MLMatrix44></MLMesh>
 <MLMesh label="h" filename="h.ply" visible="0"><MLMatrix44>1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1</MLMatrix44></MLMesh>
</MeshGroup><RasterGroup/></MeshLabProject>""")
    out = tmp_path / "out"
    r = invoke("run", script, "--project", proj, "-o", out, "--quiet")
    assert r.exit_code == 0, r.output
    back = read_project(out / "project.mlp")
    assert [L.visible for L in back.layers] == [True, False]
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(out / "00_g.ply"))
    ref = pymeshlab.MeshSet()
    ref.load_new_mesh(str(mesh))
    assert np.allclose(ms.current_mesh().vertex_matrix(), ref.current_mesh().vertex_matrix() + [5, 0, 0])


@pytest.mark.parametrize(
    "args, message",
    [
        (["-o", "{t}/o"], "error: give either --project P.mlp or one or more -i MESH"),
        (
            ["-i", "{t}/g.ply", "--project", "{t}/p.mlp", "-o", "{t}/o"],
            "error: give either --project P.mlp or one or more -i MESH",
        ),
        (["-i", "{t}/none.ply", "-o", "{t}/o"], "error: {t}/none.ply: no such file"),
        (["-i", "{t}/g.ply", "-o", "{t}/no/such/o"], "error: {t}/no/such/o: parent folder {t}/no/such does not exist"),
    ],
)
def test_run_input_errors(inputs, tmp_path, args, message):
    _, script = inputs
    r = invoke("run", script, *[a.format(t=tmp_path) for a in args])
    assert r.exit_code == 2
    assert r.output == message.format(t=tmp_path) + "\n"
    assert not (tmp_path / "o").exists()


def test_library_refusals_name_no_flag(inputs, tmp_path):
    from gst_filters.errors import BadFileError
    from runner.engine import run_script_to_folder

    mesh, script = inputs
    with pytest.raises(BadFileError, match="^give either a project or one or more meshes$"):
        run_script_to_folder(str(script), str(tmp_path / "o"))
    (tmp_path / "o").mkdir()
    with pytest.raises(BadFileError, match=f"^{tmp_path / 'o'}: exists; refusing to overwrite$"):
        run_script_to_folder(str(script), str(tmp_path / "o"), meshes=(str(mesh),))
    doc = run_script_to_folder(str(script), str(tmp_path / "o"), meshes=(str(mesh),), force=True)
    assert json.loads((tmp_path / "o" / "results.json").read_text()) == doc


def test_bad_script_and_failing_filter_exit_2_without_output(inputs, tmp_path):
    mesh, _ = inputs
    bad = tmp_path / "bad.mlx"
    bad.write_text(SCRIPT.replace('name="CurvatureType"', 'name="curvatureType"'))
    r = invoke("run", bad, "-i", mesh, "-o", tmp_path / "o")
    assert r.exit_code == 2
    assert r.output == (
        f"error: {bad}:8: filter 'Discrete Curvatures': parameter 'curvatureType': unknown parameter "
        "(did you mean 'CurvatureType'? names are case-sensitive); valid: CurvatureType\n"
    )
    # a filter that fails on the data: located error, nothing written
    fail = tmp_path / "fail.mlx"
    fail.write_text(
        f'<FilterScript>\n<filter name="{FOLD}"><Param name="Mesh" type="RichMesh" value="3"/></filter>\n'
        "</FilterScript>"
    )
    r = invoke("run", fail, "-i", mesh, "-o", tmp_path / "o", "--quiet")
    assert r.exit_code == 2
    assert r.output == (
        f"error: {fail}:2: filter '{FOLD}': filter 'compute_scalar_by_fold_curvature_per_vertex': "
        "parameter 'mesh' = 3 is not a layer; the MeshSet has 1 layer(s), ids 0..0\n"
    )
    pm = tmp_path / "pm.mlx"
    pm.write_text('<FilterScript>\n<filter name="Transfer Color: Face to Vertex"/>\n</FilterScript>')
    r = invoke("run", pm, "-i", mesh, "-o", tmp_path / "o")
    assert r.output.startswith("[1/1] Transfer Color: Face to Vertex ...\nerror: ")
    r = invoke("run", pm, "-i", mesh, "-o", tmp_path / "o", "--quiet")
    assert r.exit_code == 2
    assert r.output.startswith(
        f"error: {pm}:2: filter 'Transfer Color: Face to Vertex': "
        "pymeshlab's compute_color_transfer_face_to_vertex failed: "
    )
    assert sorted(os.listdir(tmp_path)) == ["bad.mlx", "fail.mlx", "g.ply", "h.ply", "pm.mlx", "s.mlx"]


def test_internal_failure_exits_1(inputs, tmp_path, monkeypatch):
    mesh, script = inputs
    import runner.engine

    def boom(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(runner.engine, "write_outputs", boom)
    r = invoke("run", script, "-i", mesh, "-o", tmp_path / "o")
    assert r.exit_code == 1 and isinstance(r.exception, SystemExit)  # one line, no traceback
    assert r.output.endswith("error: internal error: RuntimeError: boom (please report this)\n")
    assert not (tmp_path / "o").exists()
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]  # temp folder removed


@pytest.mark.parametrize(
    "args, message",
    [
        (["--nope"], "error: No such option '--nope'."),
        (["nope"], "error: No such command 'nope'."),
        (["run"], "error: Missing argument 'SCRIPT'."),
        (["run", "s.mlx", "--quiet"], "error: Missing option '-o' / '--output'."),
        (
            ["batch", "ds", "--script", "s.mlx", "-o", "out", "-j", "0"],
            "error: Invalid value for '-j' / '--jobs': 0 is not in the range x>=1.",
        ),
        (["script", "export", "-o", "s.mlx"], "error: Missing argument 'FILTERS...'."),
    ],
)
def test_usage_errors_are_one_line(args, message):
    r = invoke(*args)
    assert r.exit_code == 2
    assert r.output == message + "\n"


def test_help_is_clicks():
    # (CliRunner names the program after the function, main)
    r = invoke("--help")
    assert r.exit_code == 0 and r.output.startswith("Usage: main [OPTIONS] COMMAND [ARGS]...\n")
    assert "  run " in r.output and "  batch " in r.output
    r = invoke("script")  # a group without its command: its help, exit 2
    assert r.exit_code == 2 and r.output.startswith("Usage: main script [OPTIONS] COMMAND [ARGS]...\n")
    assert "  export " in r.output


def test_filters_lists_ours_and_builtins():
    r = invoke("filters")
    assert r.exit_code == 0
    for d in all_filters():
        assert d.name in r.output and d.display_name in r.output
    assert re.search(r"^  compute_scalar_by_discrete_curvature_per_vertex +Discrete Curvatures$", r.output, re.M)
    assert f"Supported pymeshlab built-ins ({len(supported_builtins())}):" in r.output
    doc = json.loads(invoke("filters", "--json").output)
    kinds = [d["kind"] for d in doc]
    assert kinds.count("gst") == len(all_filters()) and kinds.count("pymeshlab") == len(supported_builtins())
    d = json.loads(invoke("filters", "Discrete Curvatures", "--json").output)
    assert d["name"] == "compute_scalar_by_discrete_curvature_per_vertex"
    assert d["params"][0]["mlx_name"] == "CurvatureType" and d["params"][0]["rich_type"] == "RichEnum"
    r = invoke("filters", "meshing_close_holes")
    assert "MaxHoleSize" in r.output and "RichAbsPerc" in r.output
    r = invoke("filters", FOLD)
    assert "compute_scalar_by_fold_curvature_per_vertex" in r.output and "Mesh" in r.output
    r = invoke("filters", "Discrete Curvature")
    assert r.exit_code == 2 and r.output.startswith(
        "error: gst filters: unknown filter 'Discrete Curvature' (did you mean 'Discrete Curvatures'"
    )


def test_script_export_then_run(inputs, tmp_path):
    mesh, _ = inputs
    s = tmp_path / "exp.mlx"
    names = ["compute_scalar_by_fold_curvature_per_vertex", "Discrete Curvatures", "meshing_close_holes"]
    r = invoke("script", "export", *names, "-o", s)
    assert r.exit_code == 0, r.output
    sc = read_script(s)
    assert [f.name for f in sc.filters] == [FOLD, "Discrete Curvatures", "Close Holes"]
    ch = {p.name: p.value for p in sc.filters[2].params}
    assert ch["Selected"] is False and ch["MaxHoleSize"] == 30
    assert ch["RefineHoleEdgeLen"].percentage == pytest.approx(3.0)
    # pymeshlab reads our exported script too
    ms = pymeshlab.MeshSet()
    ms.load_filter_script(str(s))
    # exported defaults run: our filter's default layer is 2, so give three layers
    r = invoke("run", s, "-i", mesh, "-i", mesh, "-i", mesh, "-o", tmp_path / "o", "--quiet")
    assert r.exit_code == 0, r.output
    r = invoke("script", "export", "nope", "-o", s)
    assert r.exit_code == 2 and r.output == (
        "error: unknown filter 'nope': neither one of ours nor a supported pymeshlab built-in (see `gst filters`)\n"
    )
    r = invoke("script", "export", names[0], "-o", s)
    assert r.exit_code == 2 and r.output == f"error: {s}: exists; use --force to replace it\n"


def test_saved_files_go_into_the_output_folder_and_feed_later_filters(tmp_path):
    """Learn a model (RichSaveFile 'model.npz'), then apply it (RichOpenFile
    'model.npz'): the file is written inside OUTDIR and read back from there."""
    from conftest import make_dataset

    make_dataset(str(tmp_path / "ds"), bodies="ab", styles=(("s1", "ab"),))
    s = tmp_path / "learn.mlx"
    assert (
        invoke("script", "export", "compute_deformation_model", "apply_garment_style_transfer", "-o", s).exit_code == 0
    )
    s.write_text(
        s.read_text()
        .replace(
            'name="ModelFile" type="RichSaveFile" value=""', 'name="ModelFile" type="RichSaveFile" value="model.npz"'
        )
        .replace(
            'name="ModelFile" type="RichOpenFile" value=""', 'name="ModelFile" type="RichOpenFile" value="model.npz"'
        )
        # the tiny dataset's garments are 20 cm from its bodies: learn with a 1 m coverage threshold
        .replace(
            'name="MaxDistance" type="RichAbsPerc" value="0.08"', 'name="MaxDistance" type="RichAbsPerc" value="1"'
        )
    )
    d = tmp_path / "ds"
    ins = [d / "bodies/a.ply", d / "bodies/b.ply", d / "garments/s1/a.ply", d / "garments/s1/b.ply"]
    out = tmp_path / "out"
    r = invoke("run", s, *[x for p in ins for x in ("-i", p)], "-o", out, "--quiet")
    assert r.exit_code == 0, r.output
    assert (out / "model.npz").is_file() and not (tmp_path / "model.npz").exists()
    res = json.loads((out / "results.json").read_text())
    assert [f["params"]["model_file"] for f in res["filters"]] == ["model.npz", "model.npz"]
    assert res["layers"][-1]["label"].endswith("_transferred")
    assert str(tmp_path) not in (out / "results.json").read_text()


def test_file_parameter_resolution():
    from runner.engine import Step, _file_params

    steps = [
        Step(0, "A", "a", "gst", {"out": "m.npz", "inp": "data/x.obj"}, 3, files={"out": "save", "inp": "open"}),
        Step(1, "B", "b", "gst", {"inp": "./m.npz", "other": "/abs/y"}, 4, files={"inp": "open", "other": "open"}),
    ]
    first, second = _file_params(steps, "/scripts", "/out/tmp")
    assert first == {"out": "/out/tmp/m.npz", "inp": "/scripts/data/x.obj"}
    assert second == {"inp": "/out/tmp/m.npz", "other": "/abs/y"}
