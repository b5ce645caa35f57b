"""Sample projects: scripts/make_sample_projects.py and their replay through ``gst run``."""

import importlib.util
import json
import os
import shutil
import sys

import pytest
from click.testing import CliRunner

from gst_filters.dataset.synthetic import make_sample
from gst_filters.errors import BadDatasetError, BadFileError, BadParameterError
from gst_filters.evaluation.leave_one_out import evaluate_dataset
from runner.cli import main
from runner.mlp import layer_file_name, vertex_attributes

CHECKOUT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
_spec = importlib.util.spec_from_file_location(
    "make_sample_projects", os.path.join(CHECKOUT, "scripts", "make_sample_projects.py")
)
msp = sys.modules["make_sample_projects"] = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(msp)
ProjectSpec, build_sample_projects = msp.ProjectSpec, msp.build_sample_projects
expected_numbers, parse_project_spec = msp.expected_numbers, msp.parse_project_spec
TYPES = {"style_00": "tshirt", "style_01": "mid_sleeve_dress", "style_02": "gown", "style_03": "skirt"}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A tiny dataset with the paper's garment types, and the default projects beside it."""
    root = tmp_path_factory.mktemp("sp")
    smp = make_sample(7, n_styles=4, body_res=(24, 20), garment_res=(28, 12))
    smp.write(root / "dataset")
    man = json.loads((root / "dataset" / "manifest.json").read_text())
    for s, t in TYPES.items():
        man["styles"][s]["type"] = t
    (root / "dataset" / "manifest.json").write_text(json.dumps(man, indent=2, sort_keys=True))
    (root / "projects").mkdir()
    assert msp.main([str(root / "dataset"), "-o", str(root / "projects")]) == 0
    return root


def _replay(project_dir, out):
    r = CliRunner().invoke(
        main,
        [
            "run",
            str(project_dir / "transfer.mlx"),
            "--project",
            str(project_dir / "project.mlp"),
            "-o",
            str(out),
            "--quiet",
        ],
    )
    assert r.exit_code == 0, r.output
    return json.loads((out / "results.json").read_text())


def test_default_projects_pick_the_paper_types(built):
    names = sorted(p.name for p in (built / "projects").iterdir())
    assert names == ["dress_pear", "gown_apple", "tshirt_apple"]
    want = {
        "tshirt_apple": ("style_00", "apple"),
        "dress_pear": ("style_01", "pear"),
        "gown_apple": ("style_02", "apple"),
    }
    for name, (style, target) in want.items():
        d = built / "projects" / name
        assert sorted(os.listdir(d)) == sorted(
            [
                ".gst-output",
                "0_standard_body.ply",
                "1_target_body.ply",
                f"2_{style}_banana.ply",
                f"3_{style}_{target}_redraped.ply",
                "README.md",
                "expected.json",
                "project.mlp",
                "transfer.mlx",
            ]
        )  # no model file shipped
        exp = json.loads((d / "expected.json").read_text())
        assert (exp["style"], exp["target"]) == (style, target)
        assert style not in exp["training_styles"] and len(exp["training_styles"]) == 3
        assert exp["inside_1mm"] == 0
        assert "../dataset" in (d / "transfer.mlx").read_text()
        assert f"{exp['r_ab_transferred']:.4f}" in (d / "README.md").read_text()


def test_projects_replay_to_their_expected_numbers(built, tmp_path):
    for name in ("tshirt_apple", "dress_pear", "gown_apple"):
        d = built / "projects" / name
        doc = _replay(d, tmp_path / name)
        exp = json.loads((d / "expected.json").read_text())
        got = expected_numbers(doc)
        assert got == {k: exp[k] for k in got}
        assert doc["layers"][4]["label"].endswith("_transferred")
        # layer 4's vertex quality is its fold curvature, as the README says;
        # the distance to the re-draped garment is in its attributes
        a4 = vertex_attributes(str(tmp_path / name / layer_file_name(4, doc["layers"][4]["label"])))
        assert (a4["quality"] == a4["fold_curvature"]).all()
        assert {"vertex_distance", "surface_distance", "body_signed_distance"} <= set(a4)
        # the transfer's stage times are in timings.json, not in results.json
        assert "timings" not in doc["filters"][1]["result"]
        times = json.loads((tmp_path / name / "timings.json").read_text())
        assert {"solve", "collision"} <= set(times["filters"][1]["stages"])
        # the model the script saves goes into the run's output folder, never
        # beside the user's project
        assert (tmp_path / name / f"model_{exp['target']}.npz").is_file()
        assert not (d / f"model_{exp['target']}.npz").exists()


def test_project_numbers_equal_the_evaluation(built):
    """Two pipelines, one answer: the replayed project (MeshSet layers, .mlx,
    PLY round trip) and gst evaluate's row for the same garment and variant."""
    ev = evaluate_dataset(built / "dataset", variants=["field/pass1/nomask"])
    for name in ("tshirt_apple", "gown_apple"):
        exp = json.loads((built / "projects" / name / "expected.json").read_text())
        assert exp["mode"] == "field"  # the filters' default
        (row,) = [
            r
            for r in ev.results["rows"]
            if r["target"] == exp["target"] and r["style"] == exp["style"] and r["method"] == "field/pass1/nomask"
        ]
        assert row["r_ab"] == pytest.approx(exp["r_ab_transferred"], abs=2e-6)
        assert row["r_ab_redraped"] == pytest.approx(exp["r_ab_redraped"], abs=2e-6)
        assert row["surface_mean"] == pytest.approx(exp["surface_mean_mm"], abs=2e-3)
        assert row["vertex_mean"] == pytest.approx(exp["vertex_mean_mm"], abs=2e-3)


def test_build_errors(built, tmp_path):
    ds = built / "dataset"
    assert msp.main([str(ds), "-o", str(built / "projects")]) == 2
    with pytest.raises(BadFileError, match=f"{built / 'projects' / 'tshirt_apple'}: exists; refusing to overwrite"):
        build_sample_projects(ds, built / "projects")
    with pytest.raises(BadDatasetError, match="no style named 'coat' and no style of that garment type"):
        build_sample_projects(ds, tmp_path, [ProjectSpec("x", "coat", "apple")])
    with pytest.raises(BadDatasetError, match="target body 'banana' is not a non-standard body"):
        build_sample_projects(ds, tmp_path, [ProjectSpec("x", "style_00", "banana")])
    with pytest.raises(BadFileError, match="folder does not exist"):
        build_sample_projects(ds, tmp_path / "nope", [ProjectSpec("x", "style_00", "apple")])
    with pytest.raises(BadParameterError, match="NAME=STYLE:TARGET"):
        parse_project_spec("tshirt_apple")
    assert parse_project_spec("a=style_03:pear") == ProjectSpec("a", "style_03", "pear")
    assert os.listdir(tmp_path) == []


def _made_here(folder: str) -> bool:
    """A project of scripts/make_sample_projects.py (its expected.json names
    a style; own_body, of scripts/make_own_body_project.py, has its own test)."""
    try:
        with open(os.path.join(folder, "expected.json"), encoding="utf-8") as fh:
            return "style" in json.load(fh)
    except (OSError, ValueError):
        return False


def _committed_projects():
    base = os.path.join(CHECKOUT, "sample_projects")
    if not os.path.isdir(base):
        return []
    return sorted(
        n
        for n in os.listdir(base)
        if os.path.isfile(os.path.join(base, n, "transfer.mlx")) and _made_here(os.path.join(base, n))
    )


@pytest.mark.slow
@pytest.mark.parametrize("name", _committed_projects() or ["(none committed)"])
def test_committed_sample_projects_replay(name, tmp_path):
    """Every sample project of the checkout replays to its expected numbers
    (copied into tmp_path beside a link to the checkout's dataset; the run
    writes only into its output folder)."""
    if name == "(none committed)":
        pytest.skip("no sample project committed yet (needs the real dataset)")
    base = os.path.join(CHECKOUT, "sample_projects")
    shutil.copytree(os.path.join(base, name), tmp_path / name)
    os.symlink(os.path.join(base, "dataset"), tmp_path / "dataset")
    doc = _replay(tmp_path / name, tmp_path / "out")
    exp = json.loads((tmp_path / name / "expected.json").read_text())
    got = expected_numbers(doc)
    for k, v in got.items():
        if isinstance(v, float):
            assert v == pytest.approx(exp[k], rel=1e-4, abs=1e-5), k
        else:
            assert v == exp[k], k


def test_learning_filter_exclude_styles(built, tmp_path):
    import pymeshlab

    import gst_filters

    ms = pymeshlab.MeshSet()
    kw = dict(dataset=str(built / "dataset"), target_body_name="pear")
    out = gst_filters.apply_filter(
        ms, "compute_deformation_model", model_file=str(tmp_path / "m.npz"), exclude_styles="style_01, style_03", **kw
    )
    assert out["styles"] == ["style_00", "style_02"] and out["excluded"] == ["style_01", "style_03"]
    with pytest.raises(BadParameterError, match=r"names unknown style\(s\) nope; styles: style_00"):
        gst_filters.apply_filter(
            ms, "compute_deformation_model", model_file=str(tmp_path / "n.npz"), exclude_styles="nope", **kw
        )
    with pytest.raises(BadParameterError, match="leaves no style to learn from"):
        gst_filters.apply_filter(
            ms,
            "compute_deformation_model",
            model_file=str(tmp_path / "n.npz"),
            exclude_styles="style_00,style_01,style_02,style_03",
            **kw,
        )
    assert sorted(os.listdir(tmp_path)) == ["m.npz"]
