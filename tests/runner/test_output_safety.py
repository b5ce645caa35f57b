"""What an output may be: every command refuses an output that would
replace the user's data (the current folder, an input, a folder holding one,
a folder of other files, a path a script gives outside OUT) with one line,
exit 2, and nothing written or changed; --force replaces only the tool's
own output (its marker ``.gst-output``) or an empty folder."""

import json
import os

import pytest
from click.testing import CliRunner
from conftest import grid_mesh, make_dataset

from gst_filters.dataset.build import check_output_folder as dataset_output_folder
from gst_filters.errors import BadFileError
from gst_filters.io.atomic import OUTPUT_MARKER, OutputExistsError, check_output_folder, output_kind, write_marker
from gst_filters.io.mesh import write_mesh
from runner.cli import main

CHECKOUT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FOLD = "Garment Style Transfer: Fold Curvature per Vertex"
SCRIPT = f"""<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="{FOLD}">
  <Param type="RichMesh" value="0" name="Mesh"/>
 </filter>
</FilterScript>
"""
LEARN = "Garment Style Transfer: Learn Deformation Model"


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def snapshot(root):
    """{relative path: bytes, or None for a folder} of everything under
    ``root``, hidden entries included."""
    out = {}
    for d, dirs, files in os.walk(root):
        for n in dirs:
            out[os.path.relpath(os.path.join(d, n), root)] = None
        for n in files:
            p = os.path.join(d, n)
            with open(p, "rb") as fh:
                out[os.path.relpath(p, root)] = fh.read()
    return out


def refused(root, args, message):
    """Run ``gst args``: exit 2, the one line ``message``, ``root`` unchanged."""
    before = snapshot(root)
    r = invoke(*args)
    assert (r.exit_code, r.output) == (2, message + "\n")
    assert snapshot(root) == before


@pytest.fixture
def work(tmp_path, monkeypatch):
    """A project: proj/s.mlx, meshes/g.ply, a folder of the user's files
    (mine/), and the current folder tmp_path/cwd (holding a file)."""
    (tmp_path / "proj").mkdir()
    (tmp_path / "meshes").mkdir()
    (tmp_path / "mine").mkdir()
    (tmp_path / "cwd").mkdir()
    V, F = grid_mesh(6, 5)
    write_mesh(tmp_path / "meshes" / "g.ply", V, F)
    (tmp_path / "proj" / "s.mlx").write_text(SCRIPT)
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    (tmp_path / "cwd" / "keep.txt").write_text("keep")
    monkeypatch.chdir(tmp_path / "cwd")
    return tmp_path


def _run(work, out, *more):
    return ["run", work / "proj" / "s.mlx", "-i", work / "meshes" / "g.ply", "-o", out, "--quiet", *more]


# ---------------------------------------------------------------------------
# gst run -o
@pytest.mark.parametrize(
    "out, message",
    [
        ("", "error: '': an empty name is not a folder name"),
        (".", "error: {t}/cwd: is the current folder; refusing to write there"),
        ("{t}/cwd", "error: {t}/cwd: is the current folder; refusing to write there"),
        ("..", "error: {t}: holds the current folder ({t}/cwd); refusing to write there"),
        ("/", "error: /: is the filesystem root; refusing to write there"),
        ("{t}/proj", "error: {t}/proj: holds the input {t}/proj/s.mlx; refusing to write there"),
        ("{t}/meshes", "error: {t}/meshes: holds the input {t}/meshes/g.ply; refusing to write there"),
        ("{t}/mine", "error: {t}/mine: holds files this tool did not write; refusing to replace it"),
    ],
)
def test_run_refuses_what_is_not_its_output(work, out, message):
    out = out.format(t=work)
    refused(work, _run(work, out, "--force"), message.format(t=work))


def test_run_refuses_the_home_folder_and_what_holds_it(work, monkeypatch):
    home = work / "mine" / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    refused(work, _run(work, home, "--force"), f"error: {home}: is the home folder; refusing to write there")
    refused(
        work,
        _run(work, work / "mine", "--force"),
        f"error: {work / 'mine'}: holds the home folder ({home}); refusing to write there",
    )


def test_run_refuses_the_folder_of_a_projects_meshes(work):
    proj = work / "p.mlp"
    proj.write_text(
        '<!DOCTYPE MeshLabDocument>\n<MeshLabProject><MeshGroup>\n <MLMesh label="g" filename="meshes/g.ply"/>\n'
        "</MeshGroup><RasterGroup/></MeshLabProject>\n"
    )
    args = ["run", work / "proj" / "s.mlx", "--project", proj, "-o", work / "meshes", "--force"]
    refused(
        work, args, f"error: {work / 'meshes'}: holds the input {work / 'meshes' / 'g.ply'}; refusing to write there"
    )
    args = ["run", work / "proj" / "s.mlx", "--project", proj, "-o", work, "--force"]
    refused(work, args, f"error: {work}: holds the current folder ({work / 'cwd'}); refusing to write there")


def test_run_refuses_a_folder_the_script_reads(work):
    """A dataset the script's learn filter reads (a RichOpenFile, relative to
    the script) is an input too."""
    make_dataset(str(work / "proj" / "ds"))
    s = work / "proj" / "learn.mlx"
    s.write_text(
        f'<FilterScript>\n<filter name="{LEARN}">\n <Param name="ModelFile" type="RichSaveFile" value="m.npz"/>\n'
        ' <Param name="Dataset" type="RichOpenFile" value="ds"/>\n</filter>\n</FilterScript>\n'
    )
    ds = work / "proj" / "ds"
    args = ["run", s, "-i", work / "meshes" / "g.ply", "-o", ds, "--force"]
    refused(work, args, f"error: {ds}: is an input of this command; refusing to write there")


def test_run_refuses_another_commands_output(work):
    other = work / "other"
    other.mkdir()
    write_marker(other, "batch")
    (other / "batch_report.json").write_text("{}")
    msg = f"error: {other}: holds batch output, not run output; refusing to replace it"
    refused(work, _run(work, other, "--force"), msg)
    refused(work, _run(work, other), msg)  # and not told to use --force


def test_force_replaces_the_runs_own_output_or_an_empty_folder(work):
    out = work / "out"
    r = invoke(*_run(work, out))
    assert r.exit_code == 0, r.output
    assert output_kind(out) == "run"
    first = snapshot(out)
    assert OUTPUT_MARKER in first
    refused(work, _run(work, out), f"error: {out}: exists; use --force to replace it")
    (out / "extra.txt").write_text("left by the user in an output folder")
    r = invoke(*_run(work, out, "--force"))
    assert r.exit_code == 0, r.output
    assert sorted(snapshot(out)) == sorted(first) and not (out / "extra.txt").exists()
    assert (out / "results.json").read_bytes() == first["results.json"]
    empty = work / "empty"
    empty.mkdir()
    r = invoke(*_run(work, empty, "--force"))
    assert r.exit_code == 0, r.output
    assert sorted(snapshot(empty)) == sorted(first)
    assert not [n for n in os.listdir(work) if n.startswith(".")]  # no temporary left


def test_a_stale_temporary_folder_is_removed_by_the_next_run(work):
    stale = work / ".out.tmp-x"
    stale.mkdir()
    (stale / "results.json").write_text("half written")
    old = work / ".out.old-123456789-y"  # (no such process)
    old.mkdir()
    live = work / f".out.tmp-{os.getpid()}-z"  # a run in progress: kept
    live.mkdir()
    other = work / ".outer.tmp-x"  # another output's: kept
    other.mkdir()
    r = invoke(*_run(work, work / "out"))
    assert r.exit_code == 0, r.output
    assert not stale.exists() and not old.exists()
    assert live.is_dir() and other.is_dir()


# ---------------------------------------------------------------------------
# save paths a script gives
def _learn_script(path, model_file):
    path.write_text(
        "<!DOCTYPE FilterScript>\n<FilterScript>\n"
        f' <filter name="{LEARN}">\n'
        f'  <Param name="ModelFile" type="RichSaveFile" value="{model_file}"/>\n'
        '  <Param name="TuneFieldAnchor" type="RichBool" value="false"/>\n'
        # (the tiny dataset's garments are 20 cm from its bodies)
        '  <Param name="MaxDistance" type="RichAbsPerc" value="1" min="0" max="100" absolute="true"/>\n'
        " </filter>\n</FilterScript>\n"
    )
    return path


@pytest.mark.parametrize(
    "value, problem",
    [
        ("{t}/x.npz", "'{t}/x.npz' is an absolute path; a script saves only inside the output folder"),
        ("../x.npz", "'../x.npz' leaves the output folder; a script saves only inside it"),
        ("sub/../../x.npz", "'sub/../../x.npz' leaves the output folder; a script saves only inside it"),
    ],
)
def test_a_scripts_save_path_stays_inside_out(work, value, problem):
    value, problem = value.format(t=work), problem.format(t=work)
    s = _learn_script(work / "proj" / "learn.mlx", value)
    where = f"{s}:4: filter '{LEARN}': parameter 'ModelFile'"
    refused(work, ["run", s, "-i", work / "meshes" / "g.ply", "-o", work / "out"], f"error: {where}: {problem}")
    make_dataset(str(work / "ds"))
    refused(
        work,
        ["batch", work / "ds", "--script", s, "-o", work / "out", "--quiet"],
        f"error: {where}: {problem}",
    )


@pytest.mark.parametrize(
    "value, problem",
    [
        (".", "'.' names the output folder itself, not a file"),
        ("results.json", "'results.json' is a file the run writes itself"),
        ("./.gst-output", "'./.gst-output' is a file the run writes itself"),
        ("00_g.ply", "'00_g.ply' is a file the run writes itself"),
    ],
)
def test_a_save_path_is_a_new_file(value, problem):
    """(The learn filter's ModelFile must end in .npz; a save parameter
    without that rule, a built-in's, is held to the same.)"""
    from gst_filters.errors import BadScriptError
    from runner.engine import _check_save_path

    with pytest.raises(BadScriptError) as exc:
        _check_save_path(value, "s.mlx:3: filter 'X': parameter 'File'")
    assert str(exc.value) == f"s.mlx:3: filter 'X': parameter 'File': {problem}"
    _check_save_path("sub/model.npz", "s.mlx:3")  # a new file inside OUT
    _check_save_path("", "s.mlx:3")  # (the filter says it needs one)


def test_a_saved_file_is_recorded_relative_to_out(work):
    make_dataset(str(work / "ds"), bodies="ab", styles=(("s1", "ab"),))
    s = _learn_script(work / "proj" / "learn.mlx", "models/../model.npz")
    d = work / "ds"
    ins = [d / "bodies/a.ply", d / "bodies/b.ply", d / "garments/s1/a.ply", d / "garments/s1/b.ply"]
    out = work / "out"
    r = invoke("run", s, *[x for p in ins for x in ("-i", p)], "-o", out, "--quiet")
    assert r.exit_code == 0, r.output
    assert (out / "model.npz").is_file()
    res = json.loads((out / "results.json").read_text())
    assert res["filters"][0]["params"]["model_file"] == "models/../model.npz"
    assert str(work) not in (out / "results.json").read_text()
    assert sorted(os.listdir(work)) == ["cwd", "ds", "meshes", "mine", "out", "proj"]


# ---------------------------------------------------------------------------
# gst batch -o
@pytest.fixture
def dataset(work):
    make_dataset(str(work / "ds"))
    return work / "ds"


def _batch(work, ds, out, *more):
    return ["batch", ds, "--script", work / "proj" / "s.mlx", "-o", out, "--quiet", *more]


@pytest.mark.parametrize(
    "out, more, message",
    [
        ("{t}/ds", ["--force"], "error: {t}/ds: is an input of this command; refusing to write there"),
        ("{t}/ds", [], "error: {t}/ds: is an input of this command; refusing to write there"),
        ("{t}/ds", ["--resume"], "error: {t}/ds: is an input of this command; refusing to write there"),
        (
            "{t}/ds/bodies",
            ["--force"],
            "error: {t}/ds/bodies: holds the input {t}/ds/bodies/a.ply; refusing to write there",
        ),
        ("{t}/proj", ["--force"], "error: {t}/proj: holds the input {t}/proj/s.mlx; refusing to write there"),
        ("", ["--force"], "error: '': an empty name is not a folder name"),
        (".", ["--force"], "error: {t}/cwd: is the current folder; refusing to write there"),
        ("{t}/mine", ["--force"], "error: {t}/mine: holds files this tool did not write; refusing to replace it"),
        ("{t}/mine", ["--resume"], "error: {t}/mine: holds files this tool did not write; refusing to write into it"),
        ("{t}/mine", [], "error: {t}/mine: holds files this tool did not write; refusing to replace it"),
    ],
)
def test_batch_refuses_what_is_not_its_output(work, dataset, out, more, message):
    refused(work, _batch(work, dataset, out.format(t=work), *more), message.format(t=work))


def test_batch_refuses_a_run_output(work, dataset):
    r = invoke(*_run(work, work / "out"))
    assert r.exit_code == 0, r.output
    refused(
        work,
        _batch(work, dataset, work / "out", "--resume"),
        f"error: {work / 'out'}: holds run output, not batch output; refusing to write into it",
    )


@pytest.mark.slow
def test_batch_force_replaces_its_own_output(work, dataset):
    out = work / "out"
    r = invoke(*_batch(work, dataset, out, "-j", "2"))
    assert r.exit_code == 0, r.output
    assert output_kind(out) == "batch"
    first = {k: v for k, v in snapshot(out).items() if not k.endswith("timings.json")}
    (out / "s1" / "extra.txt").write_text("x")
    refused(
        work, _batch(work, dataset, out), f"error: {out}: exists; use --resume to complete it or --force to start again"
    )
    r = invoke(*_batch(work, dataset, out, "-j", "2", "--force"))
    assert r.exit_code == 0, r.output
    assert {k: v for k, v in snapshot(out).items() if not k.endswith("timings.json")} == first
    assert not [n for n in os.listdir(work) if n.startswith(".")]


# ---------------------------------------------------------------------------
# gst evaluate -o (refused before the evaluation)
@pytest.mark.parametrize(
    "out, more, message",
    [
        ("{t}/ds", [], "error: {t}/ds: is an input of this command; refusing to write there"),
        ("{t}/ds", ["--force"], "error: {t}/ds: is an input of this command; refusing to write there"),
        ("{t}", ["--force"], "error: {t}: holds the current folder ({t}/cwd); refusing to write there"),
        (
            "{t}/ds/garments",
            [],
            "error: {t}/ds/garments: holds files this tool did not write; refusing to write into it",
        ),
        ("", [], "error: '': an empty name is not a folder name"),
        (".", [], "error: {t}/cwd: is the current folder; refusing to write there"),
        ("{t}/mine", ["--force"], "error: {t}/mine: holds files this tool did not write; refusing to write into it"),
        ("{t}/mine", [], "error: {t}/mine: holds files this tool did not write; refusing to write into it"),
    ],
)
def test_evaluate_refuses_what_is_not_its_output(work, dataset, out, more, message):
    refused(work, ["evaluate", dataset, "-o", out.format(t=work), "--quick", *more], message.format(t=work))


def test_evaluate_writes_only_into_an_evaluation_folder(work, dataset):
    run_out = work / "out"
    assert invoke(*_run(work, run_out)).exit_code == 0
    refused(
        work,
        ["evaluate", dataset, "-o", run_out, "--quick", "--force"],
        f"error: {run_out}: holds run output, not evaluation output; refusing to write into it",
    )


# ---------------------------------------------------------------------------
# gst dataset build OUT (refused before the triangulation)
def _build(out, *more):
    return ["dataset", "build", out, "--styles", "tshirt_classic", "--bodies", "banana", "--vertices", "300", *more]


def test_dataset_build_refuses_what_is_not_its_output(work, dataset):
    refused(work, _build("", "--force"), "error: '': an empty name is not a folder name")
    refused(work, _build(".", "--force"), f"error: {work / 'cwd'}: is the current folder; refusing to write there")
    refused(
        work,
        _build(work / "mine", "--force"),
        f"error: {work / 'mine'}: holds files this tool did not write; refusing to replace it",
    )
    refused(
        work,
        _build(work, "--force", "--reuse", dataset),
        f"error: {work}: holds the current folder ({work / 'cwd'}); refusing to write there",
    )
    # a dataset may be replaced (by a build that reuses its drapes), never
    # when it holds another folder the build reads
    refused(
        work,
        _build(dataset, "--force", "--reuse", dataset / "bodies"),
        f"error: {dataset}: holds the input {dataset / 'bodies'}; refusing to write there",
    )


def test_dataset_check_accepts_datasets_and_reuse_of_out(tmp_path, dataset):
    """A dataset folder without marker (the committed sample dataset, a
    synthetic one) counts as the build's own; OUT may be its own --reuse
    folder, never a folder holding one."""
    assert dataset_output_folder(dataset, force=True, inputs=[dataset]) == str(dataset)
    with pytest.raises(OutputExistsError, match=f"^{dataset}: exists; refusing to overwrite$"):
        dataset_output_folder(dataset, inputs=[dataset])
    with pytest.raises(BadFileError, match=f"^{dataset}: holds the input {dataset}/old; refusing to write there$"):
        dataset_output_folder(dataset, force=True, inputs=[dataset / "old"])
    committed = os.path.join(CHECKOUT, "sample_projects", "dataset")
    if not os.path.isdir(committed):
        pytest.skip("no sample dataset in this checkout")
    assert output_kind(committed) is None
    assert dataset_output_folder(committed, force=True, inputs=[committed]) == committed
    with pytest.raises(BadFileError, match="holds files this tool did not write"):
        check_output_folder(committed, kind="dataset", force=True)  # (without the dataset rule)


@pytest.mark.slow
def test_dataset_build_twice_with_force(tmp_path):
    """A dataset built by the tool carries its marker, and a second build
    with force replaces it (the same files)."""
    from gst_filters.dataset.build import build_dataset
    from gst_filters.dataset.sources import primitive_body_sources, primitive_style_source
    from gst_filters.drape.params import DrapeParams

    bodies = primitive_body_sources()
    styles = [primitive_style_source("skirt", 9, 7)]
    prm = DrapeParams(sdf_spacing=0.008, contact_weight=1.0)
    out = tmp_path / "data"
    build_dataset(out, styles, bodies, params=prm, perturbed=False)
    assert output_kind(out) == "dataset"
    first = {k: v for k, v in snapshot(out).items() if k != "times.json"}
    with pytest.raises(OutputExistsError):
        build_dataset(out, styles, bodies, params=prm, perturbed=False)
    build_dataset(out, styles, bodies, params=prm, perturbed=False, force=True, reuse=out)
    assert {k: v for k, v in snapshot(out).items() if k != "times.json"} == first
    assert sorted(os.listdir(tmp_path)) == ["data"]


# ---------------------------------------------------------------------------
# output files: never an input, never a folder
def test_output_files_are_never_an_input_or_a_folder(work):
    t = work
    g = t / "meshes" / "g.ply"
    (t / "m.npz").write_bytes(b"model")
    (t / "d.ply").mkdir()
    transfer = ["transfer", t / "m.npz", g, "--standard-body", g, "--target-body", g]
    refused(t, [*transfer, "-o", g, "--force"], f"error: {g}: is an input of this command; refusing to overwrite it")
    refused(t, [*transfer, "-o", g], f"error: {g}: is an input of this command; refusing to overwrite it")
    refused(
        t,
        [*transfer, "-o", t / "d.ply", "--force"],
        f"error: Invalid value for '-o' / '--output': File '{t / 'd.ply'}' is a directory.",
    )
    link = t / "link.ply"
    link.symlink_to(g)
    refused(
        t, [*transfer, "-o", link, "--force"], f"error: {link}: is an input of this command; refusing to overwrite it"
    )
    make_dataset(str(t / "ds"))
    (t / "g.npz").write_bytes(b"mesh")
    refused(
        t,
        ["learn", t / "ds", "--target", "b", "--tune-for", t / "g.npz", "-o", t / "g.npz", "--force"],
        f"error: {t / 'g.npz'}: is an input of this command; refusing to overwrite it",
    )
    (t / "dir.npz").mkdir()
    refused(
        t,
        ["learn", t / "ds", "--target", "b", "-o", t / "dir.npz", "--force"],
        f"error: Invalid value for '-o' / '--output': File '{t / 'dir.npz'}' is a directory.",
    )
    refused(
        t,
        ["learn", t / "ds", "--target", "b", "-o", t / "no" / "m.npz"],
        f"error: {t / 'no' / 'm.npz'}: folder {t / 'no'} does not exist",
    )
    refused(
        t,
        ["script", "export", FOLD, "--mesh", g, "-o", g, "--force"],
        f"error: {g}: is an input of this command; refusing to overwrite it",
    )


def test_drape_outputs_are_never_its_inputs(work):
    t = work
    spec = t / "spec.json"
    spec.write_text("{}")
    g = t / "meshes" / "g.ply"
    # the statistics go to OUT with .json: here the pattern spec itself
    refused(
        t,
        ["drape", spec, "-b", "banana", "-o", t / "spec.ply", "--force", "-q"],
        f"error: {spec}: is an input of this command; refusing to overwrite it",
    )
    refused(
        t,
        ["drape", spec, "-b", g, "-o", g, "--force", "-q"],
        f"error: {g}: is an input of this command; refusing to overwrite it",
    )
    refused(
        t,
        ["drape", "tshirt_classic", "-b", "banana", "-o", t / "x.json", "-q"],
        f"error: {t / 'x.json'}: the garment and its statistics would be the same file",
    )
    refused(
        t,
        ["pattern", "mesh", spec, "-o", spec, "--force"],
        f"error: {spec}: is an input of this command; refusing to overwrite it",
    )
    refused(
        t,
        ["pattern", "export", "tshirt_classic", "-o", t / "mine", "--force"],
        f"error: Invalid value for '-o' / '--out': File '{t / 'mine'}' is a directory.",
    )
    refused(t, ["pattern", "export", "tshirt_classic", "-o", ""], "error: '': an empty name is not a file name")


def test_sample_projects_folders_count_as_the_scripts_own(tmp_path):
    """A project folder the sample-project script wrote before it marked its
    folders (the committed ones) may be replaced; a folder of other files
    or one holding the dataset may not."""
    import importlib.util
    import sys

    spec = importlib.util.spec_from_file_location(
        "make_sample_projects", os.path.join(CHECKOUT, "scripts", "make_sample_projects.py")
    )
    msp = sys.modules.setdefault("make_sample_projects", importlib.util.module_from_spec(spec))
    if not hasattr(msp, "build_sample_projects"):
        spec.loader.exec_module(msp)
    p = tmp_path / "tshirt_apple"
    p.mkdir()
    for f in ("transfer.mlx", "project.mlp"):
        (p / f).write_text("x")
    (p / "expected.json").write_text(json.dumps({"project": "tshirt_apple"}))
    assert msp._is_project(str(p))
    assert check_output_folder(p, kind="project", force=True, ours=msp._is_project) == str(p)
    (p / "expected.json").write_text(json.dumps({"project": "other"}))
    with pytest.raises(BadFileError, match="holds files this tool did not write; refusing to replace it"):
        check_output_folder(p, kind="project", force=True, ours=msp._is_project)
    ds = tmp_path / "ds"
    make_dataset(str(ds))
    with pytest.raises(BadFileError, match=f"^{tmp_path}: holds the input {ds}; refusing to write there$"):
        msp.build_sample_projects(ds, tmp_path.parent, [msp.ProjectSpec(tmp_path.name, "s1", "b")], force=True)
    for name in ("tshirt_apple", "dress_pear", "gown_apple"):
        committed = os.path.join(CHECKOUT, "sample_projects", name)
        if os.path.isdir(committed):
            assert msp._is_project(committed), committed


@pytest.mark.slow
def test_batch_resumed_into_an_empty_folder_marks_it(work, dataset):
    out = work / "out"
    out.mkdir()
    refused(
        work, _batch(work, dataset, out), f"error: {out}: exists; use --resume to complete it or --force to start again"
    )
    r = invoke(*_batch(work, dataset, out, "--resume", "-j", "1"))
    assert r.exit_code == 0, r.output
    assert output_kind(out) == "batch"
    from runner.batch import run_batch

    res = run_batch(str(dataset), str(work / "proj" / "s.mlx"), str(out), resume=True)
    assert (res["ran"], res["skipped"], res["failed"]) == (0, 4, 0)
