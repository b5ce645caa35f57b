"""A garment designed on another body than the standard body (a designer's
own mannequin): brought onto the standard body by the inverse of the
model's map, then transferred."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from click.testing import CliRunner

from gst_filters.dataset.read import read_dataset
from gst_filters.dataset.training import any_body_family, training_set_from_dataset
from gst_filters.errors import BadParameterError
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.io.any_body_file import save_any_body_model
from gst_filters.io.mesh import read_mesh
from gst_filters.io.model_file import save_model
from gst_filters.transfer.any_body import learn_any_body_model
from gst_filters.transfer.garment import GarmentTransfer
from gst_filters.transfer.learn import fit_model
from gst_filters.transfer.mannequin import to_standard_body
from runner.cli import main

CHECKOUT = os.path.join(os.path.dirname(__file__), "..", "..")
FAMILY = os.path.join(CHECKOUT, "sample_projects", "family_dataset")
BODIES = os.path.join(CHECKOUT, "sample_projects", "bodies")
STYLE, MANNEQUIN, TARGET = "tshirt_semi", "average", "pear"


@pytest.fixture(scope="module")
def setup():
    """The family's model for any body without the style, the mannequin and
    the target body (each new to it)."""
    ds = read_dataset(FAMILY)
    Vs, F = ds.bodies[ds.standard_body]
    fam = any_body_family(ds, exclude=(MANNEQUIN, TARGET))
    fam = {b: (V, [p for p in pairs if str(p[0]) != STYLE]) for b, (V, pairs) in fam.items()}
    return ds, Vs, F, learn_any_body_model(Vs, F, fam)


def test_the_model_carries_the_garment_back_to_the_design(setup):
    ds, Vs, F, model = setup
    Vm = ds.bodies[MANNEQUIN][0]
    GM, Fg = ds.garments[STYLE][MANNEQUIN]
    X, rep = to_standard_body(model, Vs, F, Vm, GM, Fg)
    assert X.shape == GM.shape and np.isfinite(X).all()
    # the inverse's steps take the residual far below the body transform's start
    assert rep["steps"] >= 1 and rep["residual_mean_mm"] < 0.3 * rep["start_mean_mm"]
    assert rep["residual_mean_mm"] < 1.0 and rep["inside_standard_1mm"] == 0
    # what the report says: the model's transfer of X to the mannequin is the design
    back = GarmentTransfer(Vs, F, X, Fg).to_body(Vm, model=model.for_body(Vs, F, Vm)[0]).V
    assert abs(np.linalg.norm(back - GM, axis=1).mean() * 1000 - rep["residual_mean_mm"]) < 1e-9
    # near the style's own drape on the standard body (which the model never saw)
    GS = ds.garments[STYLE][ds.standard_body][0]
    assert SurfaceQuery(GS, Fg).distance(X).mean() < 0.01
    again, rep2 = to_standard_body(model, Vs, F, Vm, GM, Fg)
    assert again.tobytes() == X.tobytes() and rep2 == rep


def test_no_steps_is_the_body_transform(setup):
    ds, Vs, F, model = setup
    Vm = ds.bodies[MANNEQUIN][0]
    GM, Fg = ds.garments[STYLE][MANNEQUIN]
    X, rep = to_standard_body(model, Vs, F, Vm, GM, Fg, steps=0)
    carried = GarmentTransfer(Vm, F, GM, Fg).to_body(Vs, mode="body").V
    assert rep["steps"] == 0 and rep["residual_mean_mm"] == rep["start_mean_mm"]
    assert np.array_equal(X, carried)


def test_a_per_pair_model_or_bad_steps_refused(setup):
    ds, Vs, F, model = setup
    GM, Fg = ds.garments[STYLE][MANNEQUIN]
    with pytest.raises(BadParameterError, match="model for any body"):
        to_standard_body(object(), Vs, F, ds.bodies[MANNEQUIN][0], GM, Fg)
    with pytest.raises(BadParameterError, match="steps"):
        to_standard_body(model, Vs, F, ds.bodies[MANNEQUIN][0], GM, Fg, steps=-1)


def test_transfer_command_with_a_garment_body(setup, tmp_path):
    ds, _, _, model = setup
    path = str(tmp_path / "any.npz")
    save_any_body_model(model, path)
    garment = os.path.join(FAMILY, "garments", STYLE, f"{MANNEQUIN}.ply")
    out = str(tmp_path / "out.ply")
    args = ["transfer", path, garment, "--standard-body", os.path.join(BODIES, "banana.ply")]
    args += ["--garment-body", os.path.join(BODIES, f"{MANNEQUIN}.ply"), "--target-body"]
    args += [os.path.join(BODIES, f"{TARGET}.ply"), "-o", out]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert "brought onto the standard body" in r.output
    stats = json.loads(r.output.strip().splitlines()[-1])
    assert stats["garment_body"]["residual_mean_mm"] < 1.0 and stats["inside_1mm"] == 0
    V, _ = read_mesh(out)
    redrape = SurfaceQuery(*ds.garments[STYLE][TARGET], what="re-drape")
    assert redrape.distance(V).mean() < 0.01  # within a centimetre of the re-drape on the target
    # a per-pair model cannot invert a map to another body: one line, exit 2, nothing written
    pair = str(tmp_path / "pair.npz")
    save_model(fit_model(training_set_from_dataset(ds, TARGET)), pair)
    out2 = str(tmp_path / "out2.ply")
    r = CliRunner().invoke(main, [pair if a == path else (out2 if a == out else a) for a in args])
    assert r.exit_code == 2 and not os.path.exists(out2)
    assert r.output.strip().splitlines() == [
        "error: --garment-body: a garment designed on another body needs a model for any body (gst learn --any-body)"
    ]


def test_apply_filter_with_a_garment_body_layer(setup, tmp_path):
    import pymeshlab

    import gst_filters
    from gst_filters.layers import add_layer

    ds, Vs, F, model = setup
    path = str(tmp_path / "any.npz")
    save_any_body_model(model, path)
    ms = pymeshlab.MeshSet()
    for name in (ds.standard_body, TARGET, MANNEQUIN):
        add_layer(ms, ds.bodies[name][0], F, name)
    GM, Fg = ds.garments[STYLE][MANNEQUIN]
    add_layer(ms, GM, Fg, STYLE)
    kw = dict(model_file=path, standard_body=0, target_body=1, garment=3)
    out = gst_filters.apply_filter(ms, "apply_garment_style_transfer", garment_body=2, **kw)
    assert out["stats"]["garment_body"]["residual_mean_mm"] < 1.0 and out["stats"]["inside_1mm"] == 0
    # the same numbers as the command line's function on the same arrays
    X, rep = to_standard_body(model, Vs, F, ds.bodies[MANNEQUIN][0], GM, Fg)
    assert out["stats"]["garment_body"] == rep
    # a body of another topology is refused, naming the filter's parameter
    add_layer(ms, GM, Fg, "not a body")
    with pytest.raises(BadParameterError, match="share the standard body's topology"):
        gst_filters.apply_filter(ms, "apply_garment_style_transfer", garment_body=ms.mesh_number() - 1, **kw)


@pytest.mark.slow
def test_a_garment_on_a_scan_of_the_mannequin(setup, tmp_path):
    """The mannequin as a scan (millimetres, y up, holes, strays): fitted,
    and the garment, given in the scan's frame, taken into the fitted
    body's with it."""
    from gst_filters.io.body_fit import fit_scan_arrays
    from gst_filters.io.mesh import write_mesh

    ds, Vs, F, model = setup
    scan = os.path.join(CHECKOUT, "sample_projects", "own_body", "1_scan.ply")
    Vfit, _, _, fit = fit_scan_arrays(*read_mesh(scan), what=scan)
    A = np.asarray(fit["scan"]["transform"])
    # a garment designed on that body: the style carried to it, then written in the scan's frame
    GS, Fg = ds.garments[STYLE][ds.standard_body]
    G = GarmentTransfer(Vs, F, GS, Fg).to_body(Vfit, model=model).V
    Ainv = np.linalg.inv(A)
    path = str(tmp_path / "garment_scan_frame.ply")
    write_mesh(path, G @ Ainv[:3, :3].T + Ainv[:3, 3], Fg)
    mpath = str(tmp_path / "any.npz")
    save_any_body_model(model, mpath)
    out = str(tmp_path / "out.ply")
    args = ["transfer", mpath, path, "--standard-body", os.path.join(BODIES, "banana.ply"), "--garment-body", scan]
    r = CliRunner().invoke(main, args + ["--target-body", os.path.join(BODIES, f"{TARGET}.ply"), "-o", out])
    assert r.exit_code == 0, r.output
    assert "fitted as a scan" in r.output and "brought onto the standard body" in r.output
    stats = json.loads(r.output.strip().splitlines()[-1])
    assert stats["garment_body"]["residual_mean_mm"] < 1.0
    # the garment lands near the style's re-drape on the target
    assert SurfaceQuery(*ds.garments[STYLE][TARGET]).distance(read_mesh(out)[0]).mean() < 0.01
