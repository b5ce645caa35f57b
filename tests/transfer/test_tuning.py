"""The loose anchor tuned on the likest training styles (gst_filters.transfer.tuning)."""

import numpy as np
import pytest

from gst_filters.dataset.synthetic import garment_mesh, make_sample, random_style
from gst_filters.errors import BadModelError, BadParameterError
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.io.model_file import MODEL_VERSION, load_model, save_model
from gst_filters.transfer import tuning, tuning_measure
from gst_filters.transfer.garment import GarmentTransfer
from gst_filters.transfer.learn import learn_deformation_model
from gst_filters.transfer.params import TransferParams

P0 = TransferParams()
BODY = (24, 20)
GARMENT = (30, 14)


@pytest.fixture(scope="module")
def sample():
    return make_sample(7, n_styles=5, targets=("pear",), body_res=BODY, garment_res=GARMENT)


def pairs_of(smp, target="pear", skip=()):
    return [
        (n, smp.styles[n]["banana"][0], smp.styles[n][target][0], smp.styles[n]["banana"][1])
        for n in sorted(smp.styles)
        if n not in skip
    ]


@pytest.fixture(scope="module")
def tuned(sample):
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    model = learn_deformation_model(Vs, Vt, F, pairs_of(sample))
    return model, tuning_measure.tune_model(model, pairs_of(sample), Vs, Vt, F)


def new_garment(seed=99, body="banana"):
    st = random_style(np.random.default_rng(seed), "new")
    return garment_mesh(st, body, n_around=36, n_rows=16)


def layer_set(smp):
    """A MeshSet of the sample's bodies (layers 0, 1), each style's standard
    and target drape, and a new garment (the last layer): ``(ms, "a:b, ..."
    layer pairs, garment layer, Vg, Fg)``."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    for name in ("banana", "pear"):
        V, F = smp.bodies[name]
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F), name)
    spec = []
    for s in sorted(smp.styles):
        for b in ("banana", "pear"):
            V, F = smp.styles[s][b]
            ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F), s if b == "banana" else f"{s}_{b}")
        spec.append(f"{ms.mesh_number() - 2}:{ms.mesh_number() - 1}")
    Vg, Fg = new_garment()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vg, face_matrix=Fg), "new")
    return ms, ", ".join(spec), ms.mesh_number() - 1, Vg, Fg


def test_floor_term():
    assert tuning.floor_term(0.01, 0.04, 2.0, 8.0, 0) == 0.0  # every floor met
    # style ratio 0.75 against 0.5: 0.5; distance 6 mm against min(10, 4): 0.5; one vertex inside: 1
    assert tuning.floor_term(0.03, 0.04, 6.0, 8.0, 0) == pytest.approx(1.0)
    assert tuning.floor_term(0.03, 0.04, 6.0, 8.0, 3) == pytest.approx(2.0)
    assert tuning.floor_term(0.01, 0.04, 12.0, 40.0, 0) == pytest.approx(0.2)  # the floor is 10 mm at most
    assert tuning.floor_term(0.01, 0.0, 0.0, 0.0, 0) == 0.0  # zero denominators add nothing


def test_without_styles_is_the_field_learned_without_them(sample, tuned):
    model, tm = tuned
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    drop = sorted(sample.styles)[1:3]
    ref = learn_deformation_model(Vs, Vt, F, pairs_of(sample, skip=drop))
    sub = tuning.without_styles(tm, drop)
    assert list(sub.style_names) == list(ref.style_names)
    for k in ("field_points", "field_displacements", "field_offsets", "field_counts"):
        np.testing.assert_array_equal(getattr(sub, k), getattr(ref, k))
    names = [str(s) for s in tm.style_names]
    keep = [names.index(s) for s in ref.style_names]
    np.testing.assert_array_equal(sub.tuning_terms, tm.tuning_terms[keep])
    assert model.tuning_terms is None  # the model given is not changed


def test_tune_model_rows_are_the_styles_own_transfers(sample, tuned):
    model, tm = tuned
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    names = [str(s) for s in tm.style_names]
    assert tm.tuning_terms.shape == (len(names), len(tuning.FIELD_TUNE_LOOSE))
    assert np.isfinite(tm.tuning_terms).all() and (tm.tuning_terms >= 0).all()
    np.testing.assert_array_equal(tm.tuning_loose, tuning.FIELD_TUNE_LOOSE)
    # the row of one style, measured by hand: its transfer by the model of
    # the other styles with each candidate, scored against its own drape
    s = names[2]
    VA, VB, FA = sample.styles[s]["banana"][0], sample.styles[s]["pear"][0], sample.styles[s]["banana"][1]
    others = learn_deformation_model(Vs, Vt, F, pairs_of(sample, skip=(s,)))
    gt = GarmentTransfer(Vs, F, VA, FA)
    body = SurfaceQuery(Vt, F)
    ref = SurfaceQuery(VB, FA)
    from gst_filters.geometry.curvature import fold_curvature
    from gst_filters.transfer.penetration import resolve_penetration

    rA, rB = fold_curvature(VA, FA), fold_curvature(VB, FA)
    Vu, _, _ = resolve_penetration(VA, FA, body, clearance=P0.clearance, neighbours=gt.neighbours)
    push = ref.distance(Vu).mean() * 1000
    want = []
    for b in tuning.FIELD_TUNE_LOOSE:
        res = GarmentTransfer(Vs, F, VA, FA).to_body(
            Vt, model=others, mode="field", field_anchor_loose=b, field_tune=False
        )
        r = fold_curvature(res.V, FA)
        want.append(
            tuning.floor_term(
                np.abs(r - rA).mean(),
                np.abs(rB - rA).mean(),
                ref.distance(res.V).mean() * 1000,
                push,
                res.stats["inside_1mm"],
            )
        )
    np.testing.assert_allclose(tm.tuning_terms[2], want, rtol=1e-9, atol=1e-12)
    # the candidates differ on this sample (the check is not vacuous)
    assert np.ptp(tm.tuning_terms, axis=1).max() > 1e-4


def test_the_transfer_takes_the_likest_styles_choice(sample, tuned):
    model, tm = tuned
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    Vg, Fg = new_garment()
    gt = GarmentTransfer(Vs, F, Vg, Fg)
    names = [str(s) for s in tm.style_names]
    # the likeness: the lowest mean miss (style_weights at radius 0)
    W = gt.style_weights(tm, P0.replace(field_style_scale=1.0, field_style_radius=0.0))[0]
    sib = tuning.likest_styles(gt, tm, P0)
    assert sib == [names[i] for i in np.argsort(-W, kind="stable")[: P0.field_tune_styles]]
    mean = tm.tuning_terms[[names.index(s) for s in sib]].mean(axis=0)
    want = tuning.FIELD_TUNE_LOOSE[int(np.argmin(mean))]
    r = gt.to_body(Vt, model=tm, mode="field", field_tune=True)
    assert r.stats["field_anchor_loose"] == want and r.stats["field_tuned_on"] == sib
    same = gt.to_body(Vt, model=tm, mode="field", field_tune=False, field_anchor_loose=want)
    assert same.V.tobytes() == r.V.tobytes() and "field_anchor_loose" not in same.stats
    # a model without a table, or tuning off: the loose anchor given
    plain = gt.to_body(Vt, model=model, mode="field", field_tune=True)
    off = gt.to_body(Vt, model=tm, mode="field", field_tune=False)
    assert plain.V.tobytes() == off.V.tobytes() and "field_tuned_on" not in plain.stats
    # ties go to the first candidate (the default); a table without the
    # garment's likest styles does not tune it
    tie = tuning.with_tuning(tm, tuning.FIELD_TUNE_LOOSE, np.ones_like(tm.tuning_terms))
    assert tuning.choose_loose(gt, tie, P0)[0] == tuning.FIELD_TUNE_LOOSE[0]
    T = tm.tuning_terms.copy()
    T[names.index(sib[0])] = np.nan
    part = tuning.with_tuning(tm, tuning.FIELD_TUNE_LOOSE, T)
    assert tuning.choose_loose(gt, part, P0) is None
    r = gt.to_body(Vt, model=part, mode="field", field_tune=True)
    assert "likest styles" in r.stats["field_untuned"] and r.V.tobytes() == off.V.tobytes()
    with pytest.raises(BadParameterError, match="transfer setting 'field_tune' expects true or false"):
        gt.to_body(Vt, model=tm, mode="field", field_tune="maybe")


def test_tune_for_garment_measures_its_likest_styles_only(sample, tuned):
    model, tm = tuned
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    Vg, Fg = new_garment()
    one = tuning_measure.tune_for_garment(model, pairs_of(sample), Vs, Vt, F, Vg, Fg)
    names = [str(s) for s in one.style_names]
    sib = tuning.likest_styles(GarmentTransfer(Vs, F, Vg, Fg), model, P0)
    rows = [names[i] for i in range(len(names)) if np.isfinite(one.tuning_terms[i]).all()]
    assert sorted(rows) == sorted(sib)
    for s in sib:  # the same rows as the whole table's
        np.testing.assert_array_equal(one.tuning_terms[names.index(s)], tm.tuning_terms[names.index(s)])
    a = GarmentTransfer(Vs, F, Vg, Fg).to_body(Vt, model=one, mode="field", field_tune=True)
    b = GarmentTransfer(Vs, F, Vg, Fg).to_body(Vt, model=tm, mode="field", field_tune=True)
    assert a.V.tobytes() == b.V.tobytes() and a.stats["field_tuned_on"] == sib
    with pytest.raises(BadParameterError, match="no drapes of the style"):
        tuning_measure.tune_model(model, pairs_of(sample)[1:], Vs, Vt, F)


def test_model_file_keeps_the_table(sample, tuned, tmp_path):
    model, tm = tuned
    save_model(tm, tmp_path / "t.npz")
    back = load_model(tmp_path / "t.npz")
    np.testing.assert_array_equal(back.tuning_terms, tm.tuning_terms)
    np.testing.assert_array_equal(back.tuning_loose, tm.tuning_loose)
    with np.load(tmp_path / "t.npz") as z:
        assert int(z["format_version"]) == MODEL_VERSION
        data = {k: z[k] for k in z.files}
    save_model(model, tmp_path / "m.npz")  # without a table: the same format, no table arrays
    with np.load(tmp_path / "m.npz") as z:
        assert int(z["format_version"]) == MODEL_VERSION and "tuning_terms" not in z.files
    assert load_model(tmp_path / "m.npz").tuning_terms is None
    for bad in (data["tuning_terms"][:-1], -data["tuning_terms"] - 1.0, np.full_like(data["tuning_terms"], np.inf)):
        np.savez_compressed(tmp_path / "bad.npz", **{**data, "tuning_terms": bad})
        with pytest.raises(BadModelError, match="tuning table is not"):
            load_model(tmp_path / "bad.npz")
    np.savez_compressed(tmp_path / "lack.npz", **{k: v for k, v in data.items() if k != "tuning_loose"})
    with pytest.raises(BadModelError, match="lacks tuning_loose"):
        load_model(tmp_path / "lack.npz")


def test_learn_filter_and_cli_tune(sample, tmp_path):
    import json

    from click.testing import CliRunner

    import gst_filters
    from runner.cli import main

    ms, spec, g, Vg, Fg = layer_set(sample)
    out = gst_filters.apply_filter(
        ms, "compute_deformation_model", model_file=str(tmp_path / "g.npz"), garment_layers=spec, tune_for_garment=g
    )
    m = load_model(tmp_path / "g.npz")
    Vs, F = sample.bodies["banana"]
    sib = tuning.likest_styles(GarmentTransfer(Vs, F, Vg, Fg), m, P0)
    assert sorted(out["tuned_styles"]) == sorted(sib)
    out = gst_filters.apply_filter(
        ms, "compute_deformation_model", model_file=str(tmp_path / "a.npz"), garment_layers=spec
    )
    assert len(out["tuned_styles"]) == len(sample.styles)
    out = gst_filters.apply_filter(
        ms,
        "compute_deformation_model",
        model_file=str(tmp_path / "n.npz"),
        garment_layers=spec,
        tune_field_anchor=False,
    )
    assert out["tuned_styles"] == [] and load_model(tmp_path / "n.npz").tuning_terms is None
    # the transfer filter takes the table's choice (FieldAnchorLengthLoose 0, the
    # default), or the loose length it is given
    ms.set_current_mesh(0)
    res = gst_filters.apply_filter(
        ms, "apply_garment_style_transfer", model_file=str(tmp_path / "a.npz"), mode="field", garment=g
    )
    assert res["stats"]["field_tuned_on"] == sib
    res = gst_filters.apply_filter(
        ms,
        "apply_garment_style_transfer",
        model_file=str(tmp_path / "a.npz"),
        mode="field",
        garment=g,
        field_anchor_loose=0.025,
    )
    assert "field_tuned_on" not in res["stats"]
    # the command line
    root = tmp_path / "ds"
    sample.write(root)
    run = lambda *a: CliRunner().invoke(main, [str(x) for x in a])  # noqa: E731
    r = run("learn", root, "--target", "pear", "-o", tmp_path / "c.npz")
    assert r.exit_code == 0, r.output
    assert np.isfinite(load_model(tmp_path / "c.npz").tuning_terms).all()
    r = run("learn", root, "--target", "pear", "-o", tmp_path / "c0.npz", "--no-tune")
    assert r.exit_code == 0 and load_model(tmp_path / "c0.npz").tuning_terms is None
    garment = root / "garments" / sorted(sample.styles)[0] / "banana.ply"
    r = run("learn", root, "--target", "pear", "-o", tmp_path / "c1.npz", "--tune-for", garment)
    assert r.exit_code == 0, r.output
    assert np.isfinite(load_model(tmp_path / "c1.npz").tuning_terms).all(axis=1).sum() == P0.field_tune_styles
    r = run("learn", root, "--target", "pear", "-o", tmp_path / "c2.npz", "--tune-for", tmp_path / "none.ply")
    assert r.exit_code == 2 and "none.ply" in r.output and not (tmp_path / "c2.npz").exists()
    args = ["--standard-body", root / "bodies/banana.ply", "--target-body", root / "bodies/pear.ply", "--mode", "field"]
    r = run("transfer", tmp_path / "c.npz", garment, *args, "-o", tmp_path / "t.ply")
    assert r.exit_code == 0, r.output
    info = json.loads(r.output.strip().splitlines()[-1])
    assert info["field_anchor_loose"] in tuning.FIELD_TUNE_LOOSE and len(info["field_tuned_on"]) == 3
    r = run("transfer", tmp_path / "c.npz", garment, *args, "-o", tmp_path / "t0.ply", "--field-anchor-loose", "0.025")
    assert r.exit_code == 0 and "field_tuned_on" not in json.loads(r.output.strip().splitlines()[-1])


def test_tight_candidates():
    c, a = tuning.tight_candidates()
    n = len(tuning.FIELD_TUNE_LOOSE)
    np.testing.assert_array_equal(c, list(tuning.FIELD_TUNE_LOOSE) * (1 + len(tuning.FIELD_TUNE_TIGHT)))
    np.testing.assert_array_equal(a[:n], 0.0)  # the transfer's own first: it wins ties
    np.testing.assert_array_equal(a[n:], np.repeat(tuning.FIELD_TUNE_TIGHT, n))
    c2, a2 = tuning.tight_candidates((0.02,), (0.015, 0.02))
    np.testing.assert_array_equal(c2, [0.02] * 3)
    np.testing.assert_array_equal(a2, [0.0, 0.015, 0.02])
    for bad in ((0.0,), (-0.01,), (np.nan,)):
        with pytest.raises(BadParameterError, match="tight anchor lengths"):
            tuning.tight_candidates(tight=bad)
    with pytest.raises(BadParameterError, match="tight anchor lengths must be 3"):
        tuning.check_anchors([0.0, 0.01], 3)


@pytest.fixture(scope="module")
def tight(sample, tuned):
    model, tm = tuned
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    c, a = tuning.tight_candidates()
    return tuning_measure.tune_model(model, pairs_of(sample), Vs, Vt, F, candidates=c, anchors=a)


def test_tight_table_holds_the_styles_transfers_with_each_tight_length(sample, tuned, tight):
    model, tm = tuned
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    n = len(tuning.FIELD_TUNE_LOOSE)
    names = [str(s) for s in tight.style_names]
    assert tight.tuning_terms.shape == (len(names), n * (1 + len(tuning.FIELD_TUNE_TIGHT)))
    # the transfer's own tight length: the columns of the loose-only table
    np.testing.assert_array_equal(tight.tuning_terms[:, :n], tm.tuning_terms)
    # the tight columns, by hand: style_terms with that anchor length given
    s = names[1]
    VA, VB, FA = sample.styles[s]["banana"][0], sample.styles[s]["pear"][0], sample.styles[s]["banana"][1]
    gt = GarmentTransfer(Vs, F, VA, FA)
    q = SurfaceQuery(Vt, F)
    want = tuning_measure.style_terms(
        gt,
        tuning.without_styles(model, s),
        Vt,
        VB,
        q,
        tuning.FIELD_TUNE_LOOSE,
        params=P0.replace(field_anchor_length=tuning.FIELD_TUNE_TIGHT[0]),
    )
    np.testing.assert_allclose(tight.tuning_terms[1, n:], want, rtol=1e-9, atol=1e-12)
    assert np.abs(tight.tuning_terms[:, n:] - tight.tuning_terms[:, :n]).max() > 1e-4  # not vacuous


def test_the_transfer_takes_a_tight_choice(sample, tuned, tight):
    model, tm = tuned
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    Vg, Fg = new_garment()
    gt = GarmentTransfer(Vs, F, Vg, Fg)
    n = len(tuning.FIELD_TUNE_LOOSE)
    c, a = tuning.tight_candidates()
    # a table whose best candidate is the second loose length with 1.5 cm
    T = np.ones((len(tm.style_names), c.size))
    T[:, n + 1] = 0.0
    forced = tuning.with_tuning(tm, c, T, anchors=a)
    b, sib, al = tuning.choose_loose(gt, forced, P0)
    assert (b, al) == (tuning.FIELD_TUNE_LOOSE[1], tuning.FIELD_TUNE_TIGHT[0])
    r = gt.to_body(Vt, model=forced, mode="field", field_tune=True)
    same = gt.to_body(Vt, model=tm, mode="field", field_tune=False, field_anchor_loose=b, field_anchor_length=al)
    assert r.V.tobytes() == same.V.tobytes()
    assert r.stats["field_anchor_tight"] == al and r.stats["field_anchor_loose"] == b
    # a best candidate with the transfer's own tight length keeps it (and the
    # length the caller gives)
    T[:, n + 1] = 1.0
    T[:, 2] = 0.0
    own = tuning.with_tuning(tm, c, T, anchors=a)
    assert tuning.choose_loose(gt, own, P0)[2] is None
    r = gt.to_body(Vt, model=own, mode="field", field_tune=True, field_anchor_length=0.012)
    same = gt.to_body(
        Vt,
        model=tm,
        mode="field",
        field_tune=False,
        field_anchor_loose=tuning.FIELD_TUNE_LOOSE[2],
        field_anchor_length=0.012,
    )
    assert r.V.tobytes() == same.V.tobytes() and "field_anchor_tight" not in r.stats
    # ties: the first candidate, the transfer's own tight length
    tie = tuning.with_tuning(tm, c, np.ones_like(T), anchors=a)
    assert tuning.choose_loose(gt, tie, P0)[::2] == (tuning.FIELD_TUNE_LOOSE[0], None)
    # the real table's choice is one of its candidates
    b, sib, al = tuning.choose_loose(gt, tight, P0)
    assert b in tuning.FIELD_TUNE_LOOSE and al in (None,) + tuning.FIELD_TUNE_TIGHT


def test_model_file_keeps_the_tight_table(sample, tuned, tight, tmp_path):
    save_model(tight, tmp_path / "t.npz")
    back = load_model(tmp_path / "t.npz")
    for k in ("tuning_terms", "tuning_loose", "tuning_anchor"):
        np.testing.assert_array_equal(getattr(back, k), getattr(tight, k))
    with np.load(tmp_path / "t.npz") as z:
        assert int(z["format_version"]) == MODEL_VERSION
        data = {k: z[k] for k in z.files}
    # a table of loose lengths only has no tight anchors in the file
    _, tm = tuned
    save_model(tm, tmp_path / "l.npz")
    with np.load(tmp_path / "l.npz") as z:
        assert int(z["format_version"]) == MODEL_VERSION and "tuning_anchor" not in z.files
    assert load_model(tmp_path / "l.npz").tuning_anchor is None
    for bad in (data["tuning_anchor"][:-1], -data["tuning_anchor"] - 0.01, np.full_like(data["tuning_anchor"], np.nan)):
        np.savez_compressed(tmp_path / "bad.npz", **{**data, "tuning_anchor": bad})
        with pytest.raises(BadModelError, match="tight anchor lengths are not"):
            load_model(tmp_path / "bad.npz")
    # without its tight anchors the table is one of loose lengths only
    np.savez_compressed(tmp_path / "lack.npz", **{k: v for k, v in data.items() if k != "tuning_anchor"})
    assert load_model(tmp_path / "lack.npz").tuning_anchor is None
    # a transfer reads the same choice from the file as from memory
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    Vg, Fg = new_garment()
    a = GarmentTransfer(Vs, F, Vg, Fg).to_body(Vt, model=back, mode="field", field_tune=True)
    b = GarmentTransfer(Vs, F, Vg, Fg).to_body(Vt, model=tight, mode="field", field_tune=True)
    assert a.V.tobytes() == b.V.tobytes()


def test_learn_filter_and_cli_tune_tight(sample, tmp_path):
    # tuning the tight anchor too ties with the loose tuning alone on the
    # selection body (docs/decisions.md): a research setting, reached from
    # Python (LearnParams, tight_candidates), not a filter parameter or an option
    from click.testing import CliRunner

    import gst_filters
    from gst_filters.transfer.params import LearnParams
    from runner.cli import main

    ms, spec, g, Vg, Fg = layer_set(sample)
    with pytest.raises(BadParameterError, match="has no parameter 'tune_tight_anchor'"):
        gst_filters.apply_filter(
            ms,
            "compute_deformation_model",
            model_file=str(tmp_path / "g.npz"),
            garment_layers=spec,
            tune_for_garment=g,
            tune_tight_anchor=True,
        )
    assert LearnParams(tune_tight_anchor=True).tune_tight_anchor is True
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    model = learn_deformation_model(Vs, Vt, F, pairs_of(sample))
    c, a = tuning.tight_candidates()
    m = tuning_measure.tune_for_garment(model, pairs_of(sample), Vs, Vt, F, Vg, Fg, candidates=c, anchors=a)
    np.testing.assert_array_equal(m.tuning_loose, c)
    np.testing.assert_array_equal(m.tuning_anchor, a)
    assert np.isfinite(m.tuning_terms).all(axis=1).sum() == P0.field_tune_styles
    root = tmp_path / "ds"
    sample.write(root)
    garment = root / "garments" / sorted(sample.styles)[0] / "banana.ply"
    r = CliRunner().invoke(
        main,
        [
            "learn",
            str(root),
            "--target",
            "pear",
            "-o",
            str(tmp_path / "c.npz"),
            "--tune-for",
            str(garment),
            "--tune-tight",
        ],
    )
    assert (
        r.exit_code == 2
        and r.output.startswith("error: No such option '--tune-tight'.")
        and r.output.count("\n") == 1
        and not (tmp_path / "c.npz").exists()
    )
    r = CliRunner().invoke(
        main, ["learn", str(root), "--target", "pear", "-o", str(tmp_path / "d.npz"), "--tune-for", str(garment)]
    )
    assert r.exit_code == 0 and load_model(tmp_path / "d.npz").tuning_anchor is None


def test_candidates_of_one_anchor_length_are_measured_once(sample, tuned, monkeypatch):
    # a garment as tight as the tight offset takes the tight anchor length
    # whatever the loose candidate: one transfer gives every candidate's term
    model, _ = tuned
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    s = str(model.style_names[1])
    VA, VB, FA = sample.styles[s]["banana"][0], sample.styles[s]["pear"][0], sample.styles[s]["banana"][1]
    gt = GarmentTransfer(Vs, F, VA, FA)
    others = tuning.without_styles(model, s)
    q = SurfaceQuery(Vt, F)
    free = tuning_measure.style_terms(gt, others, Vt, VB, q, tuning.FIELD_TUNE_LOOSE)
    calls = []
    real = GarmentTransfer.to_body
    monkeypatch.setattr(GarmentTransfer, "to_body", lambda self, *a, **k: calls.append(k) or real(self, *a, **k))
    tight = P0.replace(field_anchor_offsets=(1.0, 2.0))  # every offset below the tight one
    got = tuning_measure.style_terms(gt, others, Vt, VB, q, tuning.FIELD_TUNE_LOOSE, params=tight)
    assert len(calls) == 1 and np.ptp(got) == 0.0
    res = real(gt, Vt, model=others, params=tight.replace(mode="field", field_anchor_loose=0.03), body=q)
    assert res.stats["field_anchor_length"] == P0.field_anchor_length
    calls.clear()
    tuning_measure.style_terms(gt, others, Vt, VB, q, tuning.FIELD_TUNE_LOOSE)
    lengths = {gt.field_anchor(P0.replace(field_anchor_loose=b), b) for b in tuning.FIELD_TUNE_LOOSE}
    assert len(calls) == len(lengths) > 1  # (this style is looser than the tight offset)
    np.testing.assert_array_equal(tuning_measure.style_terms(gt, others, Vt, VB, q, tuning.FIELD_TUNE_LOOSE), free)


def test_a_first_candidate_that_meets_every_floor_settles_the_garments_table(sample, tuned, monkeypatch, tmp_path):
    # terms are >= 0 and the first candidate wins ties: where it scores 0 on
    # each of the garment's likest styles, it is the choice whatever the
    # others would score, and they are not measured
    model, _ = tuned
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    Vg, Fg = new_garment()
    sib = tuning.likest_styles(GarmentTransfer(Vs, F, Vg, Fg), model, P0)
    calls = []
    real = GarmentTransfer.to_body
    monkeypatch.setattr(GarmentTransfer, "to_body", lambda self, *a, **k: calls.append(k) or real(self, *a, **k))
    monkeypatch.setattr(tuning_measure, "floor_term", lambda *a: 0.0)
    met = tuning_measure.tune_for_garment(model, pairs_of(sample), Vs, Vt, F, Vg, Fg)
    assert len(calls) == len(sib)  # one transfer a style: its first candidate's
    names = [str(s) for s in met.style_names]
    for s in sib:
        row = met.tuning_terms[names.index(s)]
        assert row[0] == 0.0 and np.isnan(row[1:]).all()
    assert tuning.choose_loose(GarmentTransfer(Vs, F, Vg, Fg), met, P0) == (tuning.FIELD_TUNE_LOOSE[0], sib, None)
    monkeypatch.setattr(GarmentTransfer, "to_body", real)
    save_model(met, tmp_path / "met.npz")
    back = load_model(tmp_path / "met.npz")
    r = GarmentTransfer(Vs, F, Vg, Fg).to_body(Vt, model=back, mode="field", field_tune=True)
    assert r.stats["field_tuned_on"] == sib and r.stats["field_anchor_loose"] == tuning.FIELD_TUNE_LOOSE[0]
    # a row of the likest styles whose first term is not 0 beside a settled
    # one: the unmeasured terms would decide, so the table does not choose
    T = np.asarray(met.tuning_terms).copy()
    T[names.index(sib[-1])] = [0.5, 0.1, 0.2]
    mixed = tuning.with_tuning(met, tuning.FIELD_TUNE_LOOSE, T)
    assert tuning.choose_loose(GarmentTransfer(Vs, F, Vg, Fg), mixed, P0) is None


def test_a_first_candidate_that_misses_a_floor_measures_every_candidate(sample, tuned, monkeypatch):
    model, tm = tuned
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    Vg, Fg = new_garment()
    real = tuning_measure.floor_term
    seen = []
    monkeypatch.setattr(tuning_measure, "floor_term", lambda *a: seen.append(real(*a)) or seen[-1])
    import gst_filters.transfer.garment as garment_module

    fields, real_op = [], garment_module.field_operator
    monkeypatch.setattr(garment_module, "field_operator", lambda *a, **k: fields.append(1) or real_op(*a, **k))
    one = tuning_measure.tune_for_garment(model, pairs_of(sample), Vs, Vt, F, Vg, Fg)
    names = [str(s) for s in one.style_names]
    sib = tuning.likest_styles(GarmentTransfer(Vs, F, Vg, Fg), model, P0)
    firsts = [tm.tuning_terms[names.index(s), 0] for s in sib]
    assert max(firsts) > 0  # (this garment's case)
    for s in sib:  # each row whole, as the whole table's, its first candidate measured once
        np.testing.assert_array_equal(one.tuning_terms[names.index(s)], tm.tuning_terms[names.index(s)])
    lengths = 0
    for s in sib:
        gt = GarmentTransfer(Vs, F, *[(p[1], p[3]) for p in pairs_of(sample) if p[0] == s][0])
        lengths += len({gt.field_anchor(P0.replace(field_anchor_loose=b), b) for b in tuning.FIELD_TUNE_LOOSE})
    assert len(seen) == lengths
    # one field a style, kept from its first candidate to the others
    assert len(fields) == len(sib)
