"""The model for any body: weights, the field it makes, its file, the commands."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
from click.testing import CliRunner

from gst_filters.dataset.read import read_dataset
from gst_filters.errors import BadModelError, BadParameterError
from gst_filters.io.any_body_file import load_any_model, save_any_body_model
from gst_filters.io.model_file import load_model, save_model
from gst_filters.transfer.any_body import AnyBodyModel, body_weights, drop_styles, learn_any_body_model
from gst_filters.transfer.garment import GarmentTransfer
from runner.cli import main

DATASET = os.path.join(os.path.dirname(__file__), "..", "..", "sample_projects", "dataset")
STYLES = ("tshirt_semi", "dress_shift")


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    """The sample dataset's bodies and two styles (a folder of its own)."""
    root = tmp_path_factory.mktemp("ds") / "ds"
    with open(os.path.join(DATASET, "manifest.json"), encoding="utf-8") as fh:
        man = json.load(fh)
    man["styles"] = {s: man["styles"][s] for s in STYLES}
    man["build"]["styles"] = list(STYLES)
    for b in man["bodies"].values():
        os.makedirs(root / os.path.dirname(b["file"]), exist_ok=True)
        shutil.copy(os.path.join(DATASET, b["file"]), root / b["file"])
    for s in STYLES:
        os.makedirs(root / "garments" / s)
        for rel in list(man["styles"][s]["garments"].values()) + list(man["styles"][s].get("perturbed", {}).values()):
            shutil.copy(os.path.join(DATASET, rel), root / rel)
    with open(root / "manifest.json", "w", encoding="utf-8") as fh:
        json.dump(man, fh, indent=2, sort_keys=True)
    return str(root)


@pytest.fixture(scope="module")
def family(small_dataset):
    ds = read_dataset(small_dataset)
    Vs, F = ds.bodies[ds.standard_body]
    fam = {b: (ds.bodies[b][0], ds.pairs(b)) for b in ("pear", "apple")}
    return ds, Vs, F, learn_any_body_model(Vs, F, fam)


def test_weights_of_a_family_body_and_a_blend():
    rng = np.random.default_rng(0)
    Vs = rng.normal(size=(400, 3)) * 0.3
    U = rng.normal(size=(3, 400, 3)) * 0.02
    for radius in (0.0, 0.3):
        _, a, res = body_weights(U, U[1], Vs, radius=radius, ridge=1e-4)
        assert np.allclose(a, [0.0, 1.0, 0.0], atol=0.02) and res < 1e-3
        _, a, res = body_weights(U, 0.25 * U[0] + 0.5 * U[2], Vs, radius=radius, ridge=1e-4)
        assert np.allclose(a, [0.25, 0.0, 0.5], atol=0.02) and res < 1e-3
    # a displacement the family does not hold: reported as outside its span
    _, _, res = body_weights(U, rng.normal(size=(400, 3)) * 0.02, Vs, radius=0.0, ridge=1e-4)
    assert res > 0.9


def test_a_family_body_gets_its_own_field(family):
    ds, Vs, F, model = family
    for i, b in enumerate(model.names):
        pair, info = model.for_body(Vs, F, ds.bodies[b][0], radius=0.0, ridge=1e-4)
        dev = np.linalg.norm(pair.field_displacements - model.displacements[i], axis=1)
        assert info["nearest_family_body"] == b and info["outside_span"] < 0.01
        assert dev.mean() < 0.5e-3 and dev.max() < 5e-3
        pair.check_bodies(Vs, F, ds.bodies[b][0], F)  # a per-pair model of exactly this pair


def test_transfer_to_a_body_between_the_family(family):
    ds, Vs, F, model = family
    Vmid = 0.5 * (ds.bodies["pear"][0] + ds.bodies["apple"][0])
    VA, Fg = ds.garments["tshirt_semi"][ds.standard_body]
    gt = GarmentTransfer(Vs, F, VA, Fg)
    res = gt.to_body(Vmid, model=model)
    w = res.stats["any_body"]["family_weights"]
    assert 0.2 < w["pear"] < 0.8 and 0.2 < w["apple"] < 0.8
    assert res.stats["inside_1mm"] == 0
    # between the two re-drapes: nearer their mean than either is to the other
    VP, VQ = ds.garments["tshirt_semi"]["pear"][0], ds.garments["tshirt_semi"]["apple"][0]
    mid = 0.5 * (VP + VQ)
    assert np.linalg.norm(res.V - mid, axis=1).mean() < 0.5 * np.linalg.norm(VP - VQ, axis=1).mean()
    with pytest.raises(BadParameterError, match="not conditioned on the body"):
        gt.to_body(Vmid, model=model, mode="mean")
    assert gt.to_body(Vmid, model=model, mode="body").stats.get("any_body") is None


def test_drop_styles_and_without(family):
    ds, Vs, F, model = family
    pair, _ = model.for_body(Vs, F, ds.bodies["pear"][0])
    one = drop_styles(pair, ["dress_shift"])
    assert list(one.style_names) == ["tshirt_semi"]
    assert one.field_points.shape[0] == int(one.field_counts.sum()) == int(pair.field_counts[1])
    assert list(model.without(["pear"]).names) == ["apple"]
    with pytest.raises(BadParameterError):
        model.without(["pear", "apple"])


def test_file_round_trip_and_refusals(family, tmp_path):
    ds, Vs, F, model = family
    p = str(tmp_path / "any.npz")
    save_any_body_model(model, p)
    back = load_any_model(p)
    assert isinstance(back, AnyBodyModel) and list(back.names) == list(model.names)
    assert np.array_equal(back.displacements, model.displacements)
    a = model.for_body(Vs, F, ds.bodies["apple"][0])[0].field_displacements
    assert np.array_equal(back.for_body(Vs, F, ds.bodies["apple"][0])[0].field_displacements, a)
    q = str(tmp_path / "pair.npz")
    save_model(model.base, q)
    assert not isinstance(load_any_model(q), AnyBodyModel)
    with pytest.raises(BadModelError, match="not a gst-deformation-model file"):
        load_model(p)
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["family_displacements"] = arrays["family_displacements"][:, :-1]
    bad = str(tmp_path / "bad.npz")
    np.savez(bad, **arrays)
    with pytest.raises(BadModelError, match="family arrays do not fit"):
        load_any_model(bad)
    with pytest.raises(BadModelError, match="another standard body"):
        model.check_standard(ds.bodies["pear"][0], F)


@pytest.mark.slow
def test_learn_and_transfer_commands(small_dataset, tmp_path):
    r = CliRunner()
    m = str(tmp_path / "any.npz")
    res = r.invoke(main, ["learn", small_dataset, "--any-body", "-o", m])
    assert res.exit_code == 0, res.output
    assert "a model for any body from 2 family bodies and 2 styles" in res.output
    res = r.invoke(main, ["learn", small_dataset, "--any-body", "--target", "pear", "-o", str(tmp_path / "x.npz")])
    assert res.exit_code == 2 and "--target BODY" in res.output and not (tmp_path / "x.npz").exists()
    body = os.path.join(small_dataset, "bodies")
    out = str(tmp_path / "t.ply")
    args = ["transfer", m, os.path.join(small_dataset, "garments", "dress_shift", "banana.ply")]
    args += ["--standard-body", f"{body}/banana.ply", "--target-body", f"{body}/apple.ply", "-o", out]
    res = r.invoke(main, args)
    assert res.exit_code == 0, res.output
    stats = json.loads(res.output.strip().splitlines()[-1])
    assert stats["any_body"]["nearest_family_body"] == "apple" and stats["inside_1mm"] == 0
    assert stats["rest_length_steps"] > 0  # (a model for any body: the rest lengths by default)
    res = r.invoke(main, args[:-1] + [str(tmp_path / "n.ply"), "--rest-lengths", "0"])
    assert res.exit_code == 0 and "rest_length_steps" not in json.loads(res.output.strip().splitlines()[-1])
    res = r.invoke(main, args[:-1] + [str(tmp_path / "u.ply"), "--mode", "mean"])
    assert res.exit_code == 2 and "not conditioned on the body" in res.output


@pytest.mark.slow
def test_leave_one_body_out(small_dataset, tmp_path):
    r = CliRunner()
    out = str(tmp_path / "ev")
    res = r.invoke(main, ["evaluate", small_dataset, "--any-body", "-o", out])
    assert res.exit_code == 0, res.output
    with open(os.path.join(out, "results.json"), encoding="utf-8") as fh:
        results = json.load(fh)
    methods = {row["method"] for row in results["rows"]}
    assert {"any_body", "nearest_pair", "body_transform", "pushed_out", "noise_floor_target"} <= methods
    assert "any_body_rest_lengths" in methods
    for row in (r for r in results["rows"] if r["method"] == "any_body_rest_lengths"):
        assert row["inside_1mm"] == 0
    assert results["selection"]["bodies"] == ["apple"] and set(results["floors"]) == {"pear"}
    assert all("seconds" not in row for row in results["rows"])
    first = open(os.path.join(out, "results.json"), "rb").read()
    res = r.invoke(main, ["evaluate", small_dataset, "--any-body", "-o", out, "--force"])
    assert res.exit_code == 0 and open(os.path.join(out, "results.json"), "rb").read() == first


@pytest.mark.slow
def test_learn_filter_any_body_and_the_apply_filter(small_dataset, tmp_path):
    import pymeshlab

    from gst_filters import apply_filter

    m = str(tmp_path / "any.npz")
    ms = pymeshlab.MeshSet()
    kw = dict(model_file=m, dataset=small_dataset, any_body=True, exclude_styles="dress_shift")
    out = apply_filter(ms, "compute_deformation_model", **kw)
    assert out["kind"] == "any body" and out["styles"] == ["tshirt_semi"] and out["excluded"] == ["dress_shift"]
    ds = read_dataset(small_dataset)
    Vs, F = ds.bodies["banana"]
    Vmid = 0.5 * (ds.bodies["pear"][0] + ds.bodies["apple"][0])
    for V in (Vs, Vmid, ds.garments["dress_shift"]["banana"][0]):
        ms.add_mesh(pymeshlab.Mesh(V, F if V.shape == Vs.shape else ds.garments["dress_shift"]["banana"][1]))
    res = apply_filter(ms, "apply_garment_style_transfer", model_file=m, standard_body=0, target_body=1, garment=2)
    assert res["stats"]["inside_1mm"] == 0 and "any_body" in res["stats"]
    assert res["stats"]["rest_length_steps"] > 0  # (RestLengths -1: a model for any body's default)
    none = apply_filter(
        ms, "apply_garment_style_transfer", model_file=m, standard_body=0, target_body=1, garment=2, rest_lengths=0
    )
    assert "rest_length_steps" not in none["stats"]
    with pytest.raises(BadParameterError, match="learns from a dataset folder"):
        apply_filter(ms, "compute_deformation_model", model_file=str(tmp_path / "y.npz"), any_body=True)


def test_a_failed_drape_is_imputed_from_the_nearest_body(family):
    ds, Vs, F, model = family
    fam = {b: (ds.bodies[b][0], ds.pairs(b)) for b in ("pear", "apple")}
    fam["apple"] = (fam["apple"][0], [p for p in fam["apple"][1] if p[0] != "dress_shift"])
    m = learn_any_body_model(Vs, F, fam)
    assert list(m.style_names) == ["dress_shift", "tshirt_semi"]
    assert m.imputed.tolist() == [[True, False], [False, False]]
    assert m.summary()["imputed"] == {"apple": ["dress_shift"]}
    # apple's dress moves as the pear's cloth moved beyond the pear's body, on the apple's body
    n = int(m.base.field_counts[0])
    full = list(model.names).index("apple")
    assert list(m.names) == ["apple", "pear"]
    assert np.array_equal(m.displacements[0, n:], model.displacements[full, n:])
    assert not np.allclose(m.displacements[0, :n], model.displacements[full, :n], atol=1e-3)
    assert np.array_equal(m.displacements[1], model.displacements[list(model.names).index("pear")])
    assert np.isfinite(m.displacements).all()
