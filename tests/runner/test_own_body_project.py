"""The sample project own_body (scripts/make_own_body_project.py): a
customer's scan, garments transferred to the body fitted to it.  The
committed project replays through ``gst run`` to its expected numbers,
writes only into its output folder, and has the layers its README names."""

import importlib.util
import json
import os
import shutil
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from gst_filters.dataset.synthetic import make_sample
from gst_filters.errors import BadDatasetError, BadFileError
from gst_filters.io.mesh import read_mesh
from runner.cli import main
from runner.mlp import layer_file_name, read_project, vertex_attributes
from runner.mlx import read_script, write_script

CHECKOUT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PROJECT = os.path.join(CHECKOUT, "sample_projects", "own_body")
_spec = importlib.util.spec_from_file_location(
    "make_own_body_project", os.path.join(CHECKOUT, "scripts", "make_own_body_project.py")
)
mob = sys.modules["make_own_body_project"] = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mob)

LEARN = "Garment Style Transfer: Learn Deformation Model"


#: the ease (mm) per region may stray this far from the committed number:
#: a region's ease is a mean over the vertices that fall in it, and float
#: rounding that differs between machines and library builds (the scan fit's
#: p95 moving by 0.001 mm) moves vertices at a region's border (measured: up
#: to 0.08 mm); a change of the method moves it by more
_EASE_MM = 0.2


def _param(script, filter_name: str, param: str) -> str:
    (f,) = [f for f in script.filters if f.name == filter_name]
    return f.param(param).value


def _files(root) -> dict:
    """Every file under ``root`` (links not followed): its size and modification time."""
    out = {}
    for d, _dirs, names in os.walk(root):
        for n in names:
            p = os.path.join(d, n)
            if not os.path.islink(p):
                st = os.stat(p)
                out[os.path.relpath(p, root)] = (st.st_size, st.st_mtime_ns)
    return out


def _close(got, exp, where: str = "") -> None:
    """``got`` equals ``exp`` (nested dicts and lists); floats within their
    rounding: r_AB to 6 decimals, the lengths and fractions to 3, the ease
    within ``_EASE_MM``."""
    if isinstance(exp, dict):
        assert isinstance(got, dict) and sorted(got) == sorted(exp), where
        for k in exp:
            _close(got[k], exp[k], f"{where}.{k}")
    elif isinstance(exp, list):
        assert isinstance(got, list) and len(got) == len(exp), where
        for i, (g, e) in enumerate(zip(got, exp)):
            _close(g, e, f"{where}[{i}]")
    elif isinstance(exp, float):
        tol = 2e-6 if where.endswith("r_ab") else 1.1e-3
        if ".ease_mm." in where:
            tol = _EASE_MM
        assert got == pytest.approx(exp, rel=1e-4, abs=tol), where
    else:
        assert got == exp, where


def test_the_script_names_its_dataset_and_layers(tmp_path):
    """The script as the generator writes it: the dataset relative to the
    project, the model for any body with the garments left out, the layers
    of the project convention."""
    path = tmp_path / "transfer.mlx"
    write_script(mob.project_script(dataset_rel="../family_dataset"), path)
    s = read_script(str(path))
    assert [f.name.removeprefix("Garment Style Transfer: ") for f in s.filters] == [
        "Fit Body to Scan",
        "Learn Deformation Model",
        "Apply Garment Style Transfer",
        "Apply Garment Style Transfer",
        "Ease and Proportion",
        "Ease and Proportion",
    ]
    assert _param(s, LEARN, "Dataset") == "../family_dataset"
    assert _param(s, LEARN, "AnyBody") is True
    assert _param(s, LEARN, "ExcludeStyles") == "tshirt_semi,dress_shift"
    applies = [f for f in s.filters if f.name.endswith("Apply Garment Style Transfer")]
    assert [(f.param("TargetBody").value, f.param("Garment").value) for f in applies] == [(4, 2), (4, 3)]
    eases = [f for f in s.filters if f.name.endswith("Ease and Proportion")]
    assert [(f.param("Mesh").value, f.param("Body").value, f.param("Reference").value) for f in eases] == [
        (5, 4, 2),
        (6, 4, 3),
    ]


def test_refusals_before_the_work(tmp_path):
    """A missing folder, a dataset without the garments: refused before the
    scan is made (no body model needed), nothing written."""
    make_sample(3, n_styles=2, body_res=(12, 10), garment_res=(12, 6)).write(tmp_path / "dataset")
    (tmp_path / "out").mkdir()
    with pytest.raises(BadFileError, match="folder does not exist"):
        mob.build_own_body_project(tmp_path / "dataset", tmp_path / "nope")
    with pytest.raises(BadDatasetError, match="needs the styles tshirt_semi, dress_shift draped on the standard body"):
        mob.build_own_body_project(tmp_path / "dataset", tmp_path / "out")
    assert os.listdir(tmp_path / "out") == []


@pytest.mark.slow
def test_committed_own_body_project_replays(tmp_path):
    """The committed project, copied into tmp_path beside a link to the
    dataset its script names, replays to its expected numbers."""
    if not os.path.isfile(os.path.join(PROJECT, "transfer.mlx")):
        pytest.skip("sample_projects/own_body is not in this checkout")
    rel = _param(read_script(os.path.join(PROJECT, "transfer.mlx")), LEARN, "Dataset")
    source = os.path.normpath(os.path.join(PROJECT, rel))
    if not os.path.isdir(source):
        pytest.skip(f"the dataset the project names ({rel}) is not in this checkout")
    work = tmp_path / "work"
    shutil.copytree(PROJECT, work / "own_body")
    link = os.path.normpath(os.path.join(work / "own_body", rel))
    assert os.path.dirname(link) == str(work)
    os.symlink(source, link)
    before = _files(work)
    out = tmp_path / "out"
    r = CliRunner().invoke(
        main,
        ["run", str(work / "own_body/transfer.mlx"), "--project", str(work / "own_body/project.mlp"), "-o", str(out)],
    )
    assert r.exit_code == 0, r.output
    # the run writes only into its output folder (the model it learns too)
    assert _files(work) == before
    assert sorted(os.listdir(tmp_path)) == ["out", "work"]
    assert (out / mob.MODEL).is_file()
    doc = json.loads((out / "results.json").read_text())
    exp = json.loads((work / "own_body" / "expected.json").read_text())
    got = mob.expected_numbers(doc)
    _close(got, {k: exp[k] for k in got})
    assert exp["model_excluded"] == sorted(mob.STYLES)
    _check_layers(out, exp)


def _check_layers(out, exp) -> None:
    """The layers as the README names them: 0 standard body, 1 the scan (its
    own topology, mm), 2, 3 the garments, 4 the fitted body (the standard
    body's topology, metres, z up), 5, 6 the garments on it (quality: the
    ease difference from the design)."""
    labels = [L.label for L in read_project(str(out / "project.mlp")).layers]
    assert (
        labels
        == exp["layers"]
        == [
            "standard_body_banana",
            "scan",
            "tshirt_semi_banana",
            "dress_shift_banana",
            "fitted_body",
            "tshirt_semi_banana_transferred",
            "dress_shift_banana_transferred",
        ]
    )
    mesh = [read_mesh(str(out / layer_file_name(i, L))) for i, L in enumerate(labels)]
    assert mesh[1][0].shape[0] == exp["scan"]["vertices"] != mesh[0][0].shape[0]
    assert np.ptp(mesh[1][0][:, 1]) > 1000  # the scan as written: mm, y up
    assert np.array_equal(mesh[4][1], mesh[0][1])
    assert np.ptp(mesh[4][0][:, 2]) == pytest.approx(exp["fit"]["measurements_cm"]["height"] / 100, abs=0.01)
    a4 = vertex_attributes(str(out / layer_file_name(4, labels[4])))
    assert (a4["quality"] == a4["scan_distance"]).all()
    for g, t in ((2, 5), (3, 6)):
        assert mesh[t][0].shape == mesh[g][0].shape and np.array_equal(mesh[t][1], mesh[g][1])
        a = vertex_attributes(str(out / layer_file_name(t, labels[t])))
        assert {"ease", "ease_region", "ease_difference", "fold_curvature", "body_signed_distance"} <= set(a)
        assert (a["quality"] == a["ease_difference"]).all()
