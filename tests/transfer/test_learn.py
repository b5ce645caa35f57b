"""CLI tests of ``gst learn`` and ``gst transfer`` (click's CliRunner, tmp_path)."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from gst_filters.dataset.synthetic import make_sample
from gst_filters.io.mesh import read_mesh, read_vertex_attributes
from gst_filters.io.model_file import load_model
from runner.cli import main


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli") / "ds"
    smp = make_sample(7, n_styles=5, targets=("pear",), body_res=(24, 20), garment_res=(30, 14))
    smp.write(root)
    return root


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_learn_then_transfer(dataset, tmp_path):
    model = tmp_path / "pear.npz"
    r = run("learn", dataset, "--target", "pear", "-o", model, "--components", 2)
    assert r.exit_code == 0, r.output
    assert load_model(model).n_components == 2
    out = tmp_path / "t.ply"
    r = run(
        "transfer",
        model,
        dataset / "garments/style_00/banana.ply",
        "--standard-body",
        dataset / "bodies/banana.ply",
        "--target-body",
        dataset / "bodies/pear.ply",
        "-o",
        out,
        "--mode",
        "predicted",
    )
    assert r.exit_code == 0, r.output
    info = json.loads(r.output.strip().splitlines()[-1])
    assert info["inside_1mm"] == 0 and info["mode"] == "predicted"
    V, F = read_mesh(out)
    V0, F0 = read_mesh(dataset / "garments/style_00/banana.ply")
    assert V.shape == V0.shape and np.array_equal(F, F0)
    attrs = read_vertex_attributes(out)
    assert {"quality", "fold_curvature", "fold_curvature_diff", "displacement", "body_signed_distance"} <= set(attrs)
    assert attrs["body_signed_distance"].min() > -0.001
    np.testing.assert_allclose(attrs["fold_curvature_diff"].mean(), info["r_ab"], rtol=1e-6)


def test_learn_errors(dataset, tmp_path):
    model = tmp_path / "m.npz"
    model.write_bytes(b"x")
    r = run("learn", dataset, "--target", "pear", "-o", model)
    assert r.exit_code == 2
    assert r.output.strip() == f"error: {model}: exists; use --force to replace it"
    assert model.read_bytes() == b"x"
    r = run("learn", dataset, "--target", "pear", "-o", tmp_path / "n.npz", "--components", 1, "--variance", 0.9)
    assert r.exit_code == 2 and r.output.strip() == "error: give --components or --variance, not both"
    r = run("learn", dataset, "--target", "apple", "-o", tmp_path / "n.npz")
    assert r.exit_code == 2
    assert r.output.strip() == f"error: {dataset}/manifest.json: no body 'apple'; bodies: banana, pear"
    assert not (tmp_path / "n.npz").exists()
    r = run("learn", tmp_path / "nothing", "--target", "pear", "-o", tmp_path / "n.npz")
    assert r.exit_code == 2
    assert r.output.strip() == f"error: {tmp_path / 'nothing'}: dataset folder does not exist"


def test_transfer_errors(dataset, tmp_path):
    model = tmp_path / "pear.npz"
    assert run("learn", dataset, "--target", "pear", "-o", model).exit_code == 0
    args = [dataset / "garments/style_01/banana.ply", "--standard-body", dataset / "bodies/banana.ply"]
    # the model applied to the wrong body
    r = run("transfer", model, *args, "--target-body", dataset / "bodies/banana.ply", "-o", tmp_path / "o.ply")
    assert r.exit_code == 2
    assert r.output.strip().startswith(f"error: model {model} was learned on another target body (vertex hash ")
    assert r.output.strip().endswith("a transfer needs the bodies the model was learned on")
    assert len(r.output.strip().splitlines()) == 1
    assert not (tmp_path / "o.ply").exists()
    # an existing output is not overwritten
    (tmp_path / "o.ply").write_text("keep")
    r = run("transfer", model, *args, "--target-body", dataset / "bodies/pear.ply", "-o", tmp_path / "o.ply")
    assert r.exit_code == 2
    assert r.output.strip() == f"error: {tmp_path / 'o.ply'}: exists; use --force to replace it"
    assert (tmp_path / "o.ply").read_text() == "keep"
    r = run("transfer", model, *args, "--target-body", dataset / "bodies/pear.ply", "-o", tmp_path / "o.ply", "--force")
    assert r.exit_code == 0, r.output
    # a field anchor length out of its range, a clearance out of its range:
    # one line, exit 2, nothing written; a good value transfers
    for out, opt, bad, msg, good in [
        (
            "f.ply",
            "--field-anchor-length",
            0,
            "transfer setting 'field_anchor_length' must be >= 0.001 and <= 1, got 0.0",
            0.02,
        ),
        (
            "j.ply",
            "--field-anchor-loose",
            -1,
            "transfer setting 'field_anchor_loose' must be >= 0 and <= 1, got -1.0",
            0.02,
        ),
        ("c.ply", "--clearance", 0.5, "transfer setting 'clearance' must be >= 0 and <= 0.05, got 0.5", 0.002),
    ]:
        field = (*args, "--target-body", dataset / "bodies/pear.ply", "-o", tmp_path / out, "--mode", "field", opt)
        r = run("transfer", model, *field, bad)
        assert r.exit_code == 2
        assert r.output.strip() == "error: " + msg
        assert not (tmp_path / out).exists()
        r = run("transfer", model, *field, good)
        assert r.exit_code == 0, r.output
    # the research settings are not options (the evaluation measures them)
    for opt in (
        "--field-offset-scale",
        "--field-slope-ridge",
        "--field-style-scale",
        "--field-neighbours",
        "--no-field-mirror",
        "--anchor-length",
    ):
        r = run(
            "transfer", model, *args, "--target-body", dataset / "bodies/pear.ply", "-o", tmp_path / "x.ply", opt, "1"
        )
        assert (
            r.exit_code == 2
            and r.output.startswith(f"error: No such option '{opt}'.")
            and r.output.count("\n") == 1
            and not (tmp_path / "x.ply").exists()
        )
    # the mirror: on where both bodies are mirror-symmetric (the sample
    # bodies are); the output says so
    field = (*args, "--target-body", dataset / "bodies/pear.ply", "--mode", "field", "--force")
    on = run("transfer", model, *field, "-o", tmp_path / "m1.ply")
    assert on.exit_code == 0, on.output
    assert json.loads(on.output.splitlines()[-1])["field_mirrored"] is True
    # not a model file
    r = run(
        "transfer", tmp_path / "o.ply", *args, "--target-body", dataset / "bodies/pear.ply", "-o", tmp_path / "p.ply"
    )
    assert r.exit_code == 2
    assert r.output.strip().startswith(f"error: {tmp_path / 'o.ply'}: not a readable model file")


def test_transfer_help_names_the_defaults():
    # the help of gst transfer states the defaults of its settings, made from
    # the settings object itself (runner/options.py); at most a dozen options
    from gst_filters.transfer.params import TransferParams

    P0 = TransferParams()
    r = run("transfer", "--help")
    assert r.exit_code == 0
    text = " ".join(r.output.split())
    for opt, value in (
        ("--field-anchor-length", P0.field_anchor_length),
        ("--field-anchor-loose", P0.field_anchor_loose),
        ("--clearance", P0.clearance),
        ("--mode", P0.mode),
    ):
        after = text[text.index(opt) :]
        assert f"[default: {value}]" in after[:600], opt
    assert P0.mode == "field"
    options = [line.split()[0] for line in r.output.splitlines() if line.strip().startswith("-")]
    assert len(options) <= 12, options
