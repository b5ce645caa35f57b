"""The dataset builder (``gst dataset build``) on a tiny analytic case: the
two-panel skirt on two radially scaled revolved bodies, so a build takes
seconds; one style that always fails (a one-step sew cap) exercises the
failure handling.  Every test that drapes, or uses the module's build
(``built``, tens of seconds), is marked slow; the CLI's argument checks
are not."""

import json
import os
import shutil
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner

from gst_filters.dataset.build import build_dataset, check_output_folder
from gst_filters.dataset.jobs import job_list
from gst_filters.dataset.read import TIMES_FILE, read_dataset
from gst_filters.dataset.sources import primitive_body_sources, primitive_style_source
from gst_filters.drape.params import DrapeParams
from gst_filters.errors import BadFileError, BadParameterError, DrapeFailedError
from gst_filters.io.mesh import read_mesh, read_vertex_attributes, write_mesh
from runner.cli import main

# the analytic skirt on a body of revolution, with a coarser body SDF and
# a weak contact term (1), on which these tests' figures were set: it
# settles in 1029 steps there (737 at the default 100, which the library
# garments on the sample bodies need, docs/drape.md; test_drape drapes it
# at the default too)
PRM = DrapeParams(sdf_spacing=0.008, contact_weight=1.0)


def _styles(bad=True):
    s = [primitive_style_source("skirt", 9, 7)]
    if bad:
        # a larger pattern: with jobs its drapes are submitted first
        s.append(primitive_style_source("skirt_bad", 9, 8, max_sew_steps=1))
    return s


@pytest.fixture(scope="module")
def bodies():
    return primitive_body_sources()


@pytest.fixture(scope="module")
def built(tmp_path_factory, bodies):
    out = tmp_path_factory.mktemp("ds") / "data"
    lines = []
    res = build_dataset(out, _styles(), bodies, params=PRM, keep_going=True, log=lines.append)
    return out, res, lines


def _files(root):
    out = {}
    for d, _, fs in os.walk(root):
        for f in fs:
            p = os.path.join(d, f)
            out[os.path.relpath(p, root)] = open(p, "rb").read()
    return out


@pytest.mark.slow
def test_layout_is_readable_and_complete(built, bodies):
    out, res, lines = built
    ds = read_dataset(out)
    assert ds.standard_body == "standard"
    assert sorted(ds.bodies) == ["slim", "standard"]
    assert ds.styles == ["skirt"]
    man = json.load(open(out / "manifest.json"))
    e = man["styles"]["skirt"]
    assert e["type"] == "skirt" and e["params"] == {"nu": 9, "nv": 7}
    assert set(e["garments"]) == {"standard", "slim"}
    assert e["perturbed"] == {"standard": "garments/skirt/standard_perturbed.ply"}
    assert e["vertices"] == ds.garments["skirt"]["standard"][0].shape[0]
    for b in ("standard", "slim"):
        d = e["drape"][b]
        assert d["status"] == "ok" and "seconds" not in d and "gates" in d
        assert d["steps"] == d["sew_steps"] + d["settle_steps"]
    assert e["perturbed_drape"]["standard"]["params"]["perturbation"] == 0.002
    # one topology per style
    F0 = ds.garments["skirt"]["standard"][1]
    assert np.array_equal(ds.garments["skirt"]["slim"][1], F0)
    # the drapes differ by body
    assert not np.allclose(ds.garments["skirt"]["slim"][0], ds.garments["skirt"]["standard"][0])
    # stretch as vertex quality, and no second copy of it; floats, not doubles
    att = read_vertex_attributes(out / "garments/skirt/standard.ply")
    assert set(att) == {"quality"}
    head = (out / "garments/skirt/standard.ply").read_bytes().split(b"end_header")[0].decode()
    assert "property float x" in head and "property float quality" in head and "double" not in head
    q = att["quality"]
    assert q.max() == pytest.approx(e["drape"]["standard"]["gates"]["stretch_max"])
    # the failing style is listed with its reasons, its folder is gone
    f = man["failed"]["skirt_bad"]
    assert any("standard: seams did not close" in r for r in f["reasons"])
    assert not (out / "garments/skirt_bad").exists()
    assert man["bodies"]["slim"]["radial_scale"] == 0.95
    # times are beside the manifest, not in it
    t = json.load(open(out / TIMES_FILE))
    assert t["styles"]["skirt"]["drape"]["slim"]["total"] > 0
    assert "perturbed" in t["styles"]["skirt"]
    assert any("FAILED" in ln for ln in lines) and lines[-1].startswith("wrote ")
    # no temporary folder left beside it
    assert os.listdir(out.parent) == ["data"]
    assert os.stat(out).st_mode & 0o777 == 0o777 & ~_umask()


@pytest.mark.slow
def test_rebuild_is_byte_identical_with_two_jobs(built, bodies, tmp_path):
    out, _, _ = built
    out2 = tmp_path / "again"
    build_dataset(out2, _styles(), bodies, params=PRM, keep_going=True, jobs=2)
    a, b = _files(out), _files(out2)
    assert sorted(a) == sorted(b)
    for k in a:
        if k != TIMES_FILE:
            assert a[k] == b[k], k


@pytest.mark.slow
def test_failure_without_keep_going_writes_nothing(bodies, tmp_path):
    out = tmp_path / "data"
    styles = _styles()[::-1]  # the failing style first: the build stops at once
    with pytest.raises(DrapeFailedError, match="style 'skirt_bad' failed on body 'standard'") as exc:
        build_dataset(out, styles, bodies, params=PRM)
    assert str(exc.value).endswith("; no dataset written")  # what is wrong, no option named
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_existing_out_refused_without_force(built, bodies, tmp_path):
    out, _, _ = built
    before = _files(out)
    with pytest.raises(BadFileError, match="exists; refusing to overwrite"):
        build_dataset(out, _styles(), bodies, params=PRM)
    assert _files(out) == before
    # --force replaces a dataset (here by one whose only style fails) ...
    copy = tmp_path / "copy"
    copy.mkdir()
    for k, v in before.items():
        (copy / k).parent.mkdir(parents=True, exist_ok=True)
        (copy / k).write_bytes(v)
    build_dataset(
        copy,
        [primitive_style_source("skirt_bad", 9, 7, max_sew_steps=1)],
        bodies,
        params=PRM,
        perturbed=False,
        force=True,
        keep_going=True,
    )
    man = json.load(open(copy / "manifest.json"))
    assert man["styles"] == {} and list(man["failed"]) == ["skirt_bad"]
    assert not (copy / "garments/skirt").exists()
    assert sorted(os.listdir(tmp_path)) == ["copy"]
    # ... but never a folder that is not a dataset
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(BadFileError, match="holds files this tool did not write; refusing to replace it"):
        build_dataset(other, _styles(), bodies, params=PRM, force=True)
    assert os.listdir(other) == ["notes.txt"]


def test_output_folder_checks(tmp_path):
    """OUT: a new name, or with force an empty folder or a dataset; never a
    file, a link or a folder of other files (the messages name no option)."""
    with pytest.raises(BadFileError, match=r"parent folder .* does not exist"):
        check_output_folder(tmp_path / "nowhere" / "data")
    assert check_output_folder(tmp_path / "data") == str(tmp_path / "data")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(BadFileError) as exc:
        check_output_folder(empty)
    assert str(exc.value) == f"{empty}: exists; refusing to overwrite"
    assert check_output_folder(empty, force=True) == str(empty)
    ds = tmp_path / "ds"
    ds.mkdir()
    (ds / "manifest.json").write_text(json.dumps({"format": "gst-dataset"}))
    assert check_output_folder(ds, force=True) == str(ds)
    (tmp_path / "file").write_text("x")
    with pytest.raises(BadFileError, match="exists and is not a folder; refusing to replace it"):
        check_output_folder(tmp_path / "file", force=True)
    os.symlink(ds, tmp_path / "link")
    with pytest.raises(BadFileError, match="exists and is not a folder; refusing to replace it"):
        check_output_folder(tmp_path / "link", force=True)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    (other / "manifest.json").write_text("[1]")
    with pytest.raises(BadFileError, match="holds files this tool did not write; refusing to replace it"):
        check_output_folder(other, force=True)


def test_job_list_order_and_parameters():
    """The fixed job order: per style its drapes on the standard body, then
    the other bodies sorted, then its perturbed drapes; a style's overrides
    in its drapes, the perturbation and seed in the perturbed ones only."""
    styles = [
        primitive_style_source("a"),
        primitive_style_source("b", cloth_friction=0.5),
        replace(primitive_style_source("c"), perturbed=False),
    ]
    todo = job_list(
        styles, ["std", "x", "y"], PRM, perturbed=True, perturbation=0.003, seed=7, perturbed_bodies=["std", "y"]
    )
    assert [(styles[j.style].name, j.body, j.kind, j.rel) for j in todo] == [
        ("a", "std", "drape", "garments/a/std.ply"),
        ("a", "x", "drape", "garments/a/x.ply"),
        ("a", "y", "drape", "garments/a/y.ply"),
        ("a", "std", "perturbed", "garments/a/std_perturbed.ply"),
        ("a", "y", "perturbed", "garments/a/y_perturbed.ply"),
        ("b", "std", "drape", "garments/b/std.ply"),
        ("b", "x", "drape", "garments/b/x.ply"),
        ("b", "y", "drape", "garments/b/y.ply"),
        ("b", "std", "perturbed", "garments/b/std_perturbed.ply"),
        ("b", "y", "perturbed", "garments/b/y_perturbed.ply"),
        ("c", "std", "drape", "garments/c/std.ply"),
        ("c", "x", "drape", "garments/c/x.ply"),
        ("c", "y", "drape", "garments/c/y.ply"),
    ]
    assert todo[0].params == PRM.to_dict()
    assert todo[3].params == replace(PRM, perturbation=0.003, seed=7).to_dict()
    assert todo[5].params == replace(PRM, cloth_friction=0.5).to_dict()
    assert todo[8].params == replace(PRM, cloth_friction=0.5, perturbation=0.003, seed=7).to_dict()


@pytest.mark.parametrize(
    "kw, msg",
    [
        ({"jobs": 0}, "the number of worker processes must be >= 1, got 0"),
        ({"perturbation": 0.0}, "perturbation must be > 0 m, got 0.0"),
        ({"standard_body": "tall"}, "standard body 'tall' is not among the bodies (standard, slim)"),
        ({"perturbed_on": ["tall"]}, "perturbed drapes on body/bodies not built: tall (bodies: standard, slim)"),
    ],
)
def test_bad_build_arguments_name_no_option(bodies, tmp_path, kw, msg):
    with pytest.raises(BadParameterError) as exc:
        build_dataset(tmp_path / "data", _styles(bad=False), bodies, params=PRM, **kw)
    assert str(exc.value) == msg
    assert os.listdir(tmp_path) == []


def _invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.mark.parametrize(
    "args, msg",
    [
        (["--styles", "tshirt_classic,nope"], "unknown style(s) nope"),
        (["--bodies", "banana,giraffe"], "unknown body 'giraffe'"),
        (["--styles", "tshirt_classic", "--vertices-for", "tshirt_classic:300"], "expected STYLE=N"),
        (["--styles", "tshirt_classic", "--vertices-for", "dress_midi=300"], "not among the styles"),
        (["--vertices", "500", "--edge-length", "0.02"], "exclude each other"),
        (
            ["--styles", "tshirt_classic", "--bodies", "banana", "--vertices", "300", "--jobs", "0"],
            "--jobs must be >= 1",
        ),
        (
            ["--styles", "tshirt_classic", "--arm-placement", "bent"],
            "arm placement must be one of axis, centreline, got 'bent'",
        ),
        (
            ["--styles", "tshirt_classic", "--arm-placement-for", "tshirt_classic=bent"],
            "expected STYLE=axis|centreline",
        ),
        (["--styles", "tshirt_classic", "--arm-placement-for", "dress_midi=centreline"], "not among the styles"),
        (["--styles", "tshirt_classic", "--no-perturbed-for", "dress_midi"], "not among the styles"),
        (["--styles", "tshirt_classic", "--perturbed-on", "banana,giraffe"], "not among --bodies"),
        (["--styles", "tshirt_classic", "--perturbed-on", " , "], "--perturbed-on: no body given"),
        (["--styles", "tshirt_classic", "--no-perturbed", "--perturbed-on", "pear"], "needs --perturbed"),
        (["--styles", "tshirt_classic", "--drape-for", "tshirt_classic=cloth_friction"], "expected STYLE:NAME=VALUE"),
        (["--styles", "tshirt_classic", "--drape-for", "dress_midi:cloth_friction=1"], "not among the styles"),
        (
            ["--styles", "tshirt_classic", "--drape-for", "tshirt_classic:stiffness=1"],
            "unknown drape parameter 'stiffness'",
        ),
        (
            ["--styles", "tshirt_classic", "--drape-for", "tshirt_classic:iterations=2.5"],
            "iterations must be an integer",
        ),
        (
            ["--styles", "tshirt_classic", "--drape-for", "tshirt_classic:self_collision=maybe"],
            "self_collision must be true or false",
        ),
        (
            ["--styles", "tshirt_classic", "--drape-for", "tshirt_classic:cloth_friction=-1"],
            "'cloth_friction' must be >= 0",
        ),
        (["--styles", "tshirt_classic", "--drape-for", "tshirt_classic:seed=3"], "is the build's"),
        (
            [
                "--styles",
                "tshirt_classic",
                "--drape-for",
                "tshirt_classic:cloth_friction=1",
                "--drape-for",
                "tshirt_classic:cloth_friction=0.5",
            ],
            "given twice",
        ),
    ],
)
def test_cli_bad_arguments_one_line_exit_2(tmp_path, args, msg):
    out = tmp_path / "data"
    r = _invoke("dataset", "build", out, *args)
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and msg in lines[0]
    assert os.listdir(tmp_path) == []


def test_cli_refuses_a_folder_of_other_files_before_triangulating(tmp_path):
    out = tmp_path / "data"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    r = _invoke(
        "dataset", "build", out, "--styles", "tshirt_classic", "--bodies", "banana", "--vertices", "300", "--force"
    )
    assert r.exit_code == 2
    assert r.stderr.strip().splitlines() == [
        f"error: {out}: holds files this tool did not write; refusing to replace it"
    ]
    assert "triangulating" not in r.stderr
    assert os.listdir(out) == ["keep.txt"]


def test_cli_existing_out_refused(tmp_path):
    out = tmp_path / "data"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    r = _invoke("dataset", "build", out, "--styles", "tshirt_classic", "--bodies", "banana", "--vertices", "300")
    assert r.exit_code == 2
    # (not told to use --force, which would not replace it either)
    assert r.stderr.strip().splitlines() == [
        f"error: {out}: holds files this tool did not write; refusing to replace it"
    ]
    assert os.listdir(out) == ["keep.txt"]
    (out / "keep.txt").unlink()
    r = _invoke("dataset", "build", out, "--styles", "tshirt_classic", "--bodies", "banana", "--vertices", "300")
    assert r.exit_code == 2
    assert r.stderr.strip().splitlines() == [f"error: {out}: exists; refusing to overwrite (use --force)"]
    assert os.listdir(out) == []


@pytest.mark.slow
def test_cli_build_twice_gives_the_same_bytes(tmp_path):
    """Two runs of ``gst dataset build`` (a library style at 200 vertices on
    two sample bodies, with its perturbed drape), one and two jobs, into two
    folders: manifest.json and every PLY the same bytes; only times.json
    differs."""
    runs = []
    for out, jobs in (("a", 1), ("b", 2)):
        args = ["dataset", "build", tmp_path / out, "--styles", "tshirt_cropped", "--bodies", "banana,pear"]
        r = _invoke(*args, "--vertices", 200, "-j", jobs, "-q")
        assert r.exit_code == 0, r.output
        runs.append(_files(tmp_path / out))
    a, b = runs
    assert sorted(a) == sorted(b)
    plys = [k for k in a if k.endswith(".ply")]
    assert "manifest.json" in a and TIMES_FILE in a and len(plys) == 5, sorted(a)  # 2 bodies, 3 drapes
    for k in a:
        if k != TIMES_FILE:
            assert a[k] == b[k], k


@pytest.mark.slow
def test_evaluate_reads_drape_times_from_times_json(built):
    from gst_filters.dataset.read import read_times
    from gst_filters.evaluation.references import drape_seconds as _drape_seconds

    out, res, _ = built
    t = read_times(out)["styles"]["skirt"]
    entry = json.load(open(out / "manifest.json"))["styles"]["skirt"]
    assert _drape_seconds(entry, "slim", t) == t["drape"]["slim"]["total"] > 0
    assert _drape_seconds(entry, "slim") is None  # the manifest itself has no times
    assert read_times(out.parent) == {}


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m


@pytest.mark.slow
def test_a_failing_perturbed_drape_leaves_the_style_without_its_noise_floor(bodies, tmp_path):
    # a start perturbed by 5 cm per vertex cannot drape cleanly; the style's
    # own drapes are fine, so it stays, without the perturbed garment
    out = tmp_path / "d"
    build_dataset(out, _styles(bad=False), bodies, params=PRM, perturbation=0.05, keep_going=True)
    man = json.load(open(out / "manifest.json"))
    assert "failed" not in man
    e = man["styles"]["skirt"]
    assert "perturbed" not in e
    assert e["perturbed_failed"] and all(r.startswith("standard (perturbed): ") for r in e["perturbed_failed"])
    assert not (out / "garments/skirt/standard_perturbed.ply").exists()
    assert set(read_dataset(str(out)).garments["skirt"]) == set(e["garments"])


@pytest.mark.slow
def test_reuse_copies_matching_drapes_and_gives_the_same_bytes(built, bodies, tmp_path):
    out, _, _ = built
    lines = []
    out2 = tmp_path / "reused"
    build_dataset(out2, _styles(), bodies, params=PRM, keep_going=True, reuse=out, log=lines.append)
    a, b = _files(out), _files(out2)
    assert sorted(a) == sorted(b)
    for k in a:
        if k != TIMES_FILE:
            assert a[k] == b[k], k
    # the skirt's three drapes are copied; the failed style's three drapes
    # are reused as the same failures (nothing is draped)
    assert "reused 6 of 6 drapes from " + str(out) in lines
    assert sum(": reused, " in ln for ln in lines) == 6
    assert sum(": reused, " in ln and "FAILED: seams did not close" in ln for ln in lines) == 3
    t = json.load(open(out2 / TIMES_FILE))["styles"]
    t0 = json.load(open(out / TIMES_FILE))["styles"]
    assert t["skirt"]["drape"]["slim"]["reused"] is True
    assert t["skirt"]["drape"]["slim"]["total"] == t0["skirt"]["drape"]["slim"]["total"]
    assert t["skirt_bad"]["drape"]["standard"]["reused"] is True
    # without keep_going a reused failure stops the build as a drape would
    with pytest.raises(DrapeFailedError, match="style 'skirt_bad' failed on body 'standard'"):
        build_dataset(tmp_path / "stops", _styles()[::-1], bodies, params=PRM, reuse=out)
    assert not (tmp_path / "stops").exists()
    # a changed input is draped again: another pattern size, other drape parameters
    lines.clear()
    out3 = tmp_path / "changed"
    build_dataset(out3, [primitive_style_source("skirt", 9, 6)], bodies, params=PRM, reuse=out, log=lines.append)
    assert "reused 0 of 3 drapes from " + str(out) in lines
    # one style's own drape parameters: draped again, and recorded in each drape
    lines.clear()
    out4 = tmp_path / "override"
    build_dataset(
        out4,
        [primitive_style_source("skirt", 9, 7, cloth_friction=0.5)],
        bodies,
        params=PRM,
        reuse=out,
        log=lines.append,
    )
    assert "reused 0 of 3 drapes from " + str(out) in lines
    d4 = json.load(open(out4 / "manifest.json"))["styles"]["skirt"]["drape"]
    assert {b: st["params"]["cloth_friction"] for b, st in d4.items()} == {b: 0.5 for b in d4}
    # a style without its perturbed drape: recorded so, and its two drapes
    # reused from a build that had one
    lines.clear()
    out6 = tmp_path / "no_perturbed"
    build_dataset(
        out6,
        [replace(primitive_style_source("skirt", 9, 7), perturbed=False)],
        bodies,
        params=PRM,
        reuse=out,
        log=lines.append,
    )
    assert "reused 2 of 2 drapes from " + str(out) in lines
    e6 = json.load(open(out6 / "manifest.json"))["styles"]["skirt"]
    assert e6["no_perturbed"] is True and "perturbed" not in e6 and "perturbed_drape" not in e6
    assert sorted(os.listdir(out6 / "garments/skirt")) == ["slim.ply", "standard.ply"]
    assert json.load(open(out6 / "manifest.json"))["build"]["perturbed"] is True
    for k, v in _files(out6).items():
        if k.startswith("garments"):
            assert v == a[k], k
    # two folders: each drape from the first one that has it (out3's skirt
    # is another triangulation, so out's drapes are taken)
    lines.clear()
    out5 = tmp_path / "two"
    build_dataset(
        out5, [primitive_style_source("skirt", 9, 7)], bodies, params=PRM, reuse=[out3, out], log=lines.append
    )
    assert f"reused 3 of 3 drapes from {out3}, {out}" in lines
    for k, v in _files(out5).items():
        if k.startswith("garments"):
            assert v == a[k], k
    lines.clear()
    out4 = tmp_path / "changed_params"
    build_dataset(
        out4, _styles(bad=False), bodies, params=replace(PRM, damping=5.0), perturbed=False, reuse=out, log=lines.append
    )
    assert "reused 0 of 2 drapes from " + str(out) in lines
    # a dataset built before a drape parameter existed: its records lack it,
    # and it compares at its default (cloth_friction 0 matches; 0.5 does not);
    # it recorded less of each drape (how it settled) and kept the stretch
    # a second time as a named attribute in each garment, with positions as
    # doubles: reused, the garments and the manifest are what a fresh build
    # writes
    older = tmp_path / "older"
    shutil.copytree(out, older)
    man = json.load(open(older / "manifest.json"))
    for e in list(man["styles"].values()) + list(man.get("failed", {}).values()):
        for k in ("drape", "perturbed_drape"):
            for st in (e.get(k) or {}).values():
                for name in ("cloth_friction", "settle_long_window", "settle_excursion"):
                    st["params"].pop(name)
                st.pop("settled_by")
                st.pop("long_window")
    (older / "manifest.json").write_text(json.dumps(man, indent=2, sort_keys=True) + "\n")
    for rel in ("garments/skirt/standard.ply", "garments/skirt/slim.ply"):
        V, F = read_mesh(older / rel)
        q = read_vertex_attributes(older / rel)["quality"]
        # doubles that a float does not hold (a quarter of a float's spacing
        # off), as an older build wrote a drape's positions
        V = V + 0.25 * np.spacing(np.abs(V).astype(np.float32)).astype(np.float64)
        assert not np.array_equal(V.astype(np.float32).astype(np.float64), V)
        write_mesh(older / rel, V, F, quality=q, attributes={"stretch": q}, overwrite=True)
        assert set(read_vertex_attributes(older / rel)) == {"quality", "stretch"}
    fresh = {k: v for k, v in a.items() if k != TIMES_FILE}

    def from_older(name, reused):
        lines.clear()
        build_dataset(tmp_path / name, _styles(), bodies, params=PRM, keep_going=True, reuse=older, log=lines.append)
        assert f"reused {reused} of 6 drapes from {older}" in lines
        assert {k: v for k, v in _files(tmp_path / name).items() if k != TIMES_FILE} == fresh

    from_older("from_older", 6)
    # a drape of such a build that hit the settle cap is draped again: the
    # test at the cap (settle_long_window) came later and may pass it now
    st = man["styles"]["skirt"]["drape"]["slim"]
    st.update(status="failed", settled=False, failures=["did not settle within 3000 steps (...)"])
    (older / "manifest.json").write_text(json.dumps(man, indent=2, sort_keys=True) + "\n")
    from_older("from_capped", 5)
    # without that test in the parameters the recorded failure stands
    lines.clear()
    build_dataset(
        tmp_path / "no_long",
        _styles(bad=False),
        bodies,
        params=replace(PRM, settle_long_window=0),
        perturbed=False,
        reuse=older,
        keep_going=True,
        log=lines.append,
    )
    assert "reused 2 of 2 drapes from " + str(older) in lines
    assert any("skirt on slim: reused" in ln and "did not settle within 3000 steps" in ln for ln in lines)
    lines.clear()
    build_dataset(
        tmp_path / "friction",
        _styles(bad=False),
        bodies,
        params=replace(PRM, cloth_friction=0.5),
        perturbed=False,
        reuse=older,
        log=lines.append,
    )
    assert "reused 0 of 2 drapes from " + str(older) in lines
    # the folder itself may be the one reused (rebuilt in place with --force)
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    build_dataset(copy, _styles(), bodies, params=PRM, keep_going=True, reuse=copy, force=True)
    assert {k: v for k, v in _files(copy).items() if k != TIMES_FILE} == {k: v for k, v in a.items() if k != TIMES_FILE}


@pytest.mark.slow
def test_reuse_takes_a_failed_styles_good_drapes_only_beside_its_reused_failure(built, bodies, tmp_path):
    """A style left out for a failure on one body keeps no meshes: its good
    drapes are reused as records where the failure is reused (nothing is
    draped, the style is left out again), and draped again where it is not
    (the style may pass now; its meshes are needed)."""
    out, _, _ = built
    fresh = {k: v for k, v in _files(out).items() if k != TIMES_FILE}
    # an earlier build in which the skirt failed a gate on slim (its good
    # standard and perturbed drapes recorded, no mesh kept)
    older = tmp_path / "older"
    shutil.copytree(out, older)
    man = json.load(open(older / "manifest.json"))
    e = man["styles"].pop("skirt")
    msg = "3 vertices inside the body, deepest 1.20 mm > 1 mm"
    e["drape"]["slim"].update(status="failed", failures=[msg])
    for k in ("garments", "vertices", "faces", "perturbed"):
        e.pop(k)
    e["reasons"] = [f"slim: {msg}"]
    man["failed"]["skirt"] = e
    (older / "manifest.json").write_text(json.dumps(man, indent=2, sort_keys=True) + "\n")
    shutil.rmtree(older / "garments/skirt")
    lines = []
    again = tmp_path / "again"
    build_dataset(again, _styles(), bodies, params=PRM, keep_going=True, reuse=older, log=lines.append)
    assert "reused 6 of 6 drapes from " + str(older) in lines
    assert any(
        ln.endswith("skirt on standard: reused, " + str(e["drape"]["standard"]["vertices"]) + " vertices")
        for ln in lines
    )
    m2 = json.load(open(again / "manifest.json"))
    assert m2["styles"] == {} and m2["failed"] == man["failed"]
    assert not (again / "garments/skirt").exists()
    assert {k: v for k, v in _files(again).items() if k != TIMES_FILE} == {
        k: v for k, v in _files(older).items() if k != TIMES_FILE
    }
    # the failure on slim not reusable (another drape parameter in its
    # record): slim is draped again and passes, and so are the standard and
    # perturbed drapes, whose meshes were not kept; the result is the fresh
    # build's bytes
    e["drape"]["slim"]["params"]["damping"] = 5.0
    (older / "manifest.json").write_text(json.dumps(man, indent=2, sort_keys=True) + "\n")
    lines.clear()
    redraped = tmp_path / "redraped"
    build_dataset(redraped, _styles(), bodies, params=PRM, keep_going=True, reuse=older, log=lines.append)
    assert "reused 3 of 6 drapes from " + str(older) in lines
    assert {k: v for k, v in _files(redraped).items() if k != TIMES_FILE} == fresh
    # without keep_going a reused failure stops the build before anything is draped
    with pytest.raises(DrapeFailedError, match="style 'skirt_bad' failed on body 'standard'"):
        build_dataset(tmp_path / "stops", _styles(), bodies, params=PRM, reuse=older)


@pytest.mark.slow
def test_reuse_refuses_another_version_or_a_non_dataset(built, bodies, tmp_path):
    out, _, _ = built
    copy = tmp_path / "old"
    shutil.copytree(out, copy)
    man = json.load(open(copy / "manifest.json"))
    man["build"]["generator"] = "gst dataset build (gst_filters 0.0.1)"
    (copy / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(
        BadParameterError,
        match=r"built by gst dataset build \(gst_filters 0\.0\.1\), not by "
        r"this version \(gst dataset build \(gst_filters .*\)\); its drapes cannot be reused",
    ):
        build_dataset(tmp_path / "new", _styles(), bodies, params=PRM, reuse=copy)
    assert sorted(os.listdir(tmp_path)) == ["old"]
    r = _invoke(
        "dataset",
        "build",
        tmp_path / "new",
        "--styles",
        "tshirt_classic",
        "--bodies",
        "banana",
        "--vertices",
        "300",
        "--reuse",
        tmp_path / "nowhere",
    )
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "dataset folder does not exist" in lines[0] and "nowhere" in lines[0]
    assert sorted(os.listdir(tmp_path)) == ["old"]


@pytest.mark.slow
def test_perturbed_drapes_on_a_target_body(built, bodies, tmp_path):
    """``perturbed_on``: the perturbed drape on the target body too (the
    standard body's and the three drapes reused from a build that had only
    the standard one), recorded per body, read by the evaluation as the
    ``noise_floor_target`` row."""
    from gst_filters.evaluation.leave_one_out import evaluate_dataset
    from gst_filters.evaluation.variants import QUICK_VARIANTS

    out, _, _ = built
    lines = []
    out2 = tmp_path / "both"
    build_dataset(
        out2, _styles(bad=False), bodies, params=PRM, perturbed_on=["slim", "standard"], reuse=out, log=lines.append
    )
    assert "reused 3 of 4 drapes from " + str(out) in lines
    assert sum("skirt on slim (perturbed): ok" in ln for ln in lines) == 1
    man = json.load(open(out2 / "manifest.json"))
    e = man["styles"]["skirt"]
    assert e["perturbed"] == {
        "standard": "garments/skirt/standard_perturbed.ply",
        "slim": "garments/skirt/slim_perturbed.ply",
    }
    assert set(e["perturbed_drape"]) == {"standard", "slim"}
    assert e["perturbed_drape"]["slim"]["params"]["perturbation"] == 0.002
    assert man["build"]["perturbed_bodies"] == ["standard", "slim"]
    t = json.load(open(out2 / TIMES_FILE))["styles"]["skirt"]["perturbed"]
    assert set(t) == {"standard", "slim"} and t["standard"]["reused"] is True
    assert "reused" not in t["slim"]
    a, b = _files(out), _files(out2)
    for k in ("garments/skirt/standard.ply", "garments/skirt/slim.ply", "garments/skirt/standard_perturbed.ply"):
        assert a[k] == b[k], k
    VP = read_mesh(str(out2 / "garments/skirt/slim_perturbed.ply"))[0]
    VB = read_mesh(str(out2 / "garments/skirt/slim.ply"))[0]
    d = np.linalg.norm(VP - VB, axis=1)
    assert 0 < d.mean() < 0.01  # another drape of the same garment, near the re-drape
    # reusing that build gives the perturbed target drape back, byte for byte
    lines.clear()
    out3 = tmp_path / "again"
    build_dataset(out3, _styles(bad=False), bodies, params=PRM, perturbed_on=["slim"], reuse=out2, log=lines.append)
    assert "reused 3 of 3 drapes from " + str(out2) in lines
    c = _files(out3)
    assert c["garments/skirt/slim_perturbed.ply"] == b["garments/skirt/slim_perturbed.ply"]
    assert "garments/skirt/standard_perturbed.ply" not in c
    # a second style, so that leave-one-out has something to learn from
    shutil.copytree(out2 / "garments/skirt", out2 / "garments/skirt2")
    man["styles"]["skirt2"] = json.loads(json.dumps(e).replace("garments/skirt/", "garments/skirt2/"))
    with open(out2 / "manifest.json", "w") as fh:
        json.dump(man, fh)
    ev = evaluate_dataset(str(out2), variants=QUICK_VARIANTS[:1])
    (nt,) = [r for r in ev.results["rows"] if r["style"] == "skirt" and r["method"] == "noise_floor_target"]
    assert nt["target"] == "slim" and nt["vertex_mean"] == pytest.approx(d.mean() * 1000, abs=1e-3)
    assert ev.results["floors"]["slim"]["garments"]["skirt"]["distance_reachable"] in (True, False)
    with pytest.raises(BadParameterError, match="not built: giraffe"):
        build_dataset(tmp_path / "bad", _styles(bad=False), bodies, params=PRM, perturbed_on=["giraffe"])
