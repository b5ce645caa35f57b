"""``gst evaluate`` and :mod:`gst_filters.evaluation` on tiny generated datasets."""

import json
import os

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial import cKDTree

from gst_filters.dataset.synthetic import make_sample
from gst_filters.dataset.write import write_dataset
from gst_filters.errors import BadDatasetError, BadParameterError
from gst_filters.evaluation.leave_one_out import evaluate_dataset
from gst_filters.evaluation.paper import paper_garment
from gst_filters.evaluation.references import BASELINES
from gst_filters.evaluation.scoring import TIE_MARGIN, choose_variant
from gst_filters.evaluation.variants import FIELD_VARIANT, QUICK_VARIANTS, Variant, parse_variant
from gst_filters.evaluation.write import write_evaluation
from gst_filters.geometry.correspondence import face_centroids
from gst_filters.transfer.params import TransferParams
from runner.cli import main


def _tiny(root, n_styles=4, seed=5, perturbed=True):
    smp = make_sample(seed, n_styles=n_styles, body_res=(24, 20), garment_res=(28, 12))
    smp.write(root)
    if perturbed:
        # a perturbed standard drape of every style (the noise-floor row),
        # and one on pear (the noise_floor_target row; none on apple)
        rng = np.random.default_rng(seed)
        from gst_filters.io.mesh import write_mesh

        with open(os.path.join(root, "manifest.json")) as fh:
            man = json.load(fh)
        for s, g in smp.styles.items():
            V, F = g["banana"]
            rel = f"garments/{s}/banana_perturbed.ply"
            write_mesh(os.path.join(root, rel), V + rng.normal(0, 5e-4, V.shape), F)
            rel_p = f"garments/{s}/pear_perturbed.ply"
            write_mesh(os.path.join(root, rel_p), g["pear"][0] + rng.normal(0, 5e-4, V.shape), F)
            man["styles"][s]["perturbed"] = {"banana": rel, "pear": rel_p}
            man["styles"][s]["drape"] = {"pear": {"seconds": 12.5}}
        with open(os.path.join(root, "manifest.json"), "w") as fh:
            json.dump(man, fh, indent=2, sort_keys=True)
    return smp


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds") / "tiny"
    smp = _tiny(str(root))
    ev = evaluate_dataset(str(root), variants=QUICK_VARIANTS)
    return root, smp, ev


def _row(ev, t, s, m):
    (r,) = [r for r in ev.results["rows"] if (r["target"], r["style"], r["method"]) == (t, s, m)]
    return r


@pytest.mark.slow
def test_rows_hang_together(tiny):
    root, smp, ev = tiny
    res = ev.results
    assert res["targets"] == ["pear", "apple"]
    styles = sorted(smp.styles)
    names = [v.name for v in QUICK_VARIANTS]
    for t in res["targets"]:
        assert res["styles"][t] == styles
        # the re-drape's noise where the dataset has a perturbed drape on the target
        expect = {"method", *BASELINES, *names} - ({"noise_floor_target"} if t == "apple" else set())
        for s in styles:
            got = {r["method"] for r in res["rows"] if r["target"] == t and r["style"] == s}
            assert got == expect
            red = _row(ev, t, s, "redraped")
            # the re-draped garment against itself: r_AB 0, no distance
            assert red["r_ab_vs_redraped"] == 0.0
            assert red["vertex_mean"] == 0.0 and red["surface_mean"] == 0.0
            # its r_AB against the standard is the paper's second column of every row
            assert all(r["r_ab_redraped"] == red["r_ab"] for r in res["rows"] if r["target"] == t and r["style"] == s)
            # method is the chosen variant, row for row
            m = dict(_row(ev, t, s, "method"))
            c = dict(_row(ev, t, s, res["selection"]["chosen"]))
            m.pop("method"), c.pop("method")
            assert m == c
            assert _row(ev, t, s, "mean_only")["r_ab"] == _row(ev, t, s, "mean/pass1/mask")["r_ab"]
            # every transfer ends outside the target body (collision step)
            for r in res["rows"]:
                if r["target"] == t and r["method"] not in ("redraped", "noise_floor", "noise_floor_target"):
                    assert r["inside_1mm"] == 0 and r["inside_0mm"] == 0, r
            # the noise floor: the perturbed drape against the standard drape
            nf = _row(ev, t, s, "noise_floor")
            assert 0.0 < nf["vertex_mean"] < 1.0  # 0.5 mm noise, in mm
            # the field solve fed the re-drape's own displacement: nearer to
            # the re-drape than any learned field here, and far nearer than
            # the untouched garment
            orc, po = _row(ev, t, s, "oracle_field"), _row(ev, t, s, "pushed_out")
            assert orc["surface_mean"] < _row(ev, t, s, "method")["surface_mean"]
            assert orc["surface_mean"] < 0.25 * po["surface_mean"]
            if t == "pear":  # the perturbed pear drape against the re-drape on pear
                nt = _row(ev, t, s, "noise_floor_target")
                assert 0.0 < nt["vertex_mean"] < 1.0 and nt["surface_mean"] <= nt["vertex_mean"]
                assert nt["r_ab_redraped"] == red["r_ab"]
    # where a garment has the target noise row the floors say whether the
    # distance floor is within its reach: the noise row's distance against
    # half the pushed-out garment's
    fp, fa = res["floors"]["pear"], res["floors"]["apple"]
    for s in styles:
        nt, po = _row(ev, "pear", s, "noise_floor_target"), _row(ev, "pear", s, "pushed_out")
        want = nt["surface_mean"] <= min(10.0, 0.5 * po["surface_mean"])
        assert fp["garments"][s]["distance_reachable"] is want
        assert fa["garments"][s]["distance_reachable"] is None
    reach = [s for s in styles if fp["garments"][s]["distance_reachable"]]
    assert fp["distance_reachable"] == {
        "garments": len(styles),
        "reachable": len(reach),
        "passed_where_reachable": sum(fp["garments"][s]["distance"] for s in reach),
        "passed_where_not": sum(fp["garments"][s]["distance"] for s in styles if s not in reach),
    }
    assert fa["distance_reachable"]["garments"] == 0
    # the method beats the untouched garment on the fit
    for t in res["targets"]:
        sm = res["summary"][t]
        assert sm["method"]["surface_mean"] < sm["pushed_out"]["surface_mean"]
    assert res["selection"]["body"] == "pear"
    sc, sh = res["selection"]["scores"], res["selection"]["shortfalls"]
    assert set(sh) == set(sc) == set(names)
    best = min(sc, key=lambda n: (sh[n], sc[n], names.index(n)))
    dflt = FIELD_VARIANT.name
    assert res["selection"]["default"] == dflt and res["selection"]["tie_margin"] == TIE_MARGIN
    want = dflt if dflt in names and not sh[best] < (1 - TIE_MARGIN) * sh[dflt] else best
    assert res["selection"]["chosen"] == want
    assert res["selection"]["ties"] == sorted(
        (n for n in names if n != want and sh[n] <= sh[want] / (1 - TIE_MARGIN)),
        key=lambda n: (sh[n], sc[n], names.index(n)),
    )
    # the shortfall recomputed: over the pear garments within reach, each
    # floor's miss relative to it
    reach = [s for s in styles if fp["garments"][s]["distance_reachable"]] or styles
    assert res["selection"]["within_reach"] == sorted(reach)
    for n in names:
        terms = []
        for s in reach:
            r, po = _row(ev, "pear", s, n), _row(ev, "pear", s, "pushed_out")
            terms.append(
                max(0.0, r["surface_mean"] / min(10.0, 0.5 * po["surface_mean"]) - 1.0)
                + max(0.0, r["r_ab"] / (0.5 * r["r_ab_redraped"]) - 1.0)
                + (r["inside_1mm"] > 0)
            )
        assert sh[n] == pytest.approx(np.mean(terms), abs=2e-6)
        assert res["summary"]["pear"][n]["shortfall"] == sh[n]
    assert set(res["floors"]["apple"]["garments"]) == set(styles)


@pytest.mark.slow
def test_metric_values_recomputed_independently(tiny):
    """r_AB and distances of one row recomputed with the kernels directly."""
    from gst_filters.geometry.curvature import fold_curvature_difference
    from gst_filters.geometry.fit_metrics import SurfaceQuery

    root, smp, ev = tiny
    s = sorted(smp.styles)[1]
    VA, F = smp.styles[s]["banana"]
    VB = smp.styles[s]["apple"][0]
    X = ev.meshes[("apple", s)]["method"].astype(np.float64)
    r = _row(ev, "apple", s, "method")
    _, rab = fold_curvature_difference(VA, F, X, F)
    assert r["r_ab"] == pytest.approx(rab, abs=2e-5)  # X is stored as float32
    vd = np.linalg.norm(X - VB, axis=1).mean() * 1000
    assert r["vertex_mean"] == pytest.approx(vd, abs=1e-3)
    sd = SurfaceQuery(VB, F).distance(X).mean() * 1000
    assert r["surface_mean"] == pytest.approx(sd, abs=1e-3)


@pytest.mark.slow
def test_pure_scaling_is_recovered(tmp_path):
    """Training pairs that differ by a global scaling s about the origin:
    every transform is s I, so the gradient fit is S(A) up to the anchors'
    offsets.  The anchor of v is v + (c'_j - c_j) = S(v) - (s - 1)(v - c_j)
    (c_j the nearest standard-body centroid), and the solution deviates from
    S(A) by a weighted average of those offsets (transfer module notes,
    item 3): |x - S(v)| <= |s - 1| max_v |v - c_j(v)|, plus float32 file
    rounding (1e-5 m here).  The garments have 2 cm ease, so S(A) clears
    the scaled body by more than clearance + tolerance and the collision
    step has nothing to move."""
    import dataclasses

    from gst_filters.dataset.synthetic import body_mesh, garment_mesh, random_style
    from gst_filters.geometry.fit_metrics import SurfaceQuery

    s = 1.03
    rng = np.random.default_rng(2)
    Vb, Fb = body_mesh("banana", n_around=24, n_rings=20)
    garments = {}
    for i in range(4):
        st = dataclasses.replace(random_style(rng, f"style_{i:02d}"), ease_min=0.02)
        garments[st.name] = garment_mesh(st, "banana", n_around=28, n_rows=12)
    styles = {n: {"banana": (V, F), "scaled": (s * V, F)} for n, (V, F) in garments.items()}
    write_dataset(
        tmp_path / "ds", standard_body="banana", bodies={"banana": (Vb, Fb), "scaled": (s * Vb, Fb)}, styles=styles
    )
    # the paper's variants: the bound above is of their per-triangle solve
    # (the displacement field, the library's default, interpolates the
    # training displacements and is not bound by it)
    paper = [v for v in QUICK_VARIANTS if v.mode != "field"]
    ev = evaluate_dataset(tmp_path / "ds", variants=paper)
    assert ev.results["selection"]["chosen"] in {v.name for v in paper}
    assert ev.results["targets"] == ["scaled"] and ev.results["selection"]["body"] == "scaled"
    tree = cKDTree(face_centroids(Vb, Fb))
    q = SurfaceQuery(s * Vb, Fb)
    for n, (VA, _) in garments.items():
        d, _ = tree.query(VA)
        tol = abs(s - 1.0) * d.max() + 1e-5
        assert q.signed_distance(s * VA).min() > TransferParams().clearance + tol  # the premise
        for row in ("method", "mean_only", "body_transform"):
            X = ev.meshes[("scaled", n)][row].astype(np.float64)
            err = np.linalg.norm(X - s * VA, axis=1).max()
            assert err <= tol, (n, row, err, tol)
        # and the tolerance is not vacuous: the untouched garment is far off
        assert np.linalg.norm(ev.meshes[("scaled", n)]["pushed_out"] - s * VA, axis=1).max() > 3 * tol


@pytest.mark.slow
def test_write_evaluation_files_and_determinism(tiny, tmp_path):
    root, smp, ev = tiny
    out = tmp_path / "out"
    write_evaluation(out, ev, renders=1)
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        ".gst-output",
        "meshes",
        "report",
        "report.html",
        "results.csv",
        "results.json",
        "table.md",
        "times.json",
        "times.md",
    ]
    first = (out / "results.json").read_bytes()
    ev2 = evaluate_dataset(str(root), variants=QUICK_VARIANTS)
    write_evaluation(out, ev2, force=True, report=False)
    assert (out / "results.json").read_bytes() == first
    md = (out / "table.md").read_text()
    assert "| short-sleeve T-shirt | 11,413 | 22,866 | 37,744 | 0.0974 | 0.2619 | 0.37 |" in md
    # the target-noise sentence on pear (which has the perturbed drapes), not on apple
    pear_md, apple_md = md.split("## banana -> apple")
    dr = ev.results["floors"]["pear"]["distance_reachable"]
    assert (
        f"(`noise_floor_target`, {dr['garments']} garments): the distance floor is within its "
        f"reach on {dr['reachable']}"
    ) in pear_md
    assert "noise_floor_target" not in apple_md.split("### All rows")[0]
    assert "No style of this dataset has the type" in md
    times = (out / "times.md").read_text()
    assert "| pear | style_00 |" in times and "| 12.5 |" in times and "| apple | style_00 |" in times
    csv_lines = (out / "results.csv").read_text().splitlines()
    assert csv_lines[0].startswith("target,style,type,method,")
    assert len(csv_lines) == 1 + len(ev.results["rows"])
    assert sorted(os.listdir(out / "meshes" / "apple")) == [f"{s}.ply" for s in sorted(smp.styles)]
    html = (out / "report.html").read_text()
    assert "<table>" in html and "report/render_pear_style_00.png" in html
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary folder left


@pytest.mark.slow
def test_report_pngs_are_not_blank(tiny, tmp_path):
    import matplotlib.image as mpimg

    from gst_filters.evaluation.report import write_report

    _, _, ev = tiny
    write_report(str(tmp_path), ev, renders=1)
    pngs = sorted(os.listdir(tmp_path / "report"))
    assert {
        "variants.png",
        "r_ab_pear.png",
        "delta_r_apple.png",
        "penetration_apple.png",
        "distance_pear.png",
        "distance_apple.png",
        "render_apple_style_00.png",
    } <= set(pngs)
    for n in pngs:
        img = mpimg.imread(tmp_path / "report" / n)[..., :3]
        ink = np.any(img < 0.95, axis=-1).mean()
        assert ink > 0.02, n
    # the render shows the grey body and the coloured (curvature) garment
    img = mpimg.imread(tmp_path / "report" / "render_apple_style_00.png")[..., :3]
    sat = img.max(axis=-1) - img.min(axis=-1)
    grey = (sat < 0.05) & (img.mean(axis=-1) > 0.3) & (img.mean(axis=-1) < 0.9)
    assert (sat > 0.5).mean() > 0.02 and grey.mean() > 0.02


def test_render_panels_front_and_side(tmp_path):
    import matplotlib.image as mpimg

    from gst_filters.dataset.synthetic import body_mesh
    from gst_filters.evaluation.render import Scene, render_panels

    V, F = body_mesh("pear", n_around=16, n_rings=12)
    p = render_panels(str(tmp_path / "a.png"), [("front", Scene().add(V, F, (1, 0, 0, 1)))], azimuth=0.0)
    img = mpimg.imread(p)[..., :3]
    red = (img[..., 0] > 0.2) & (img[..., 1] < 0.1) & (img[..., 2] < 0.1)
    assert red.mean() > 0.05
    with pytest.raises(BadParameterError, match="no panels"):
        render_panels(str(tmp_path / "b.png"), [])
    with pytest.raises(BadParameterError, match="RGBA per face or vertex"):
        Scene().add(V, F, np.ones((5, 4)))


def test_parse_variant_round_trip_and_errors():
    for v in (
        Variant("mean", "pass1", True),
        Variant("predicted", "averaged", False, components=3),
        Variant("predicted", "pass1", True, variance=0.95),
        Variant("field", "pass1", False),
        Variant("field", "pass1", False, anchor=0.02),
        Variant("field", "pass1", False, offset=0.0),
        Variant("field", "pass1", False, anchor=0.02, offset=0.005),
        Variant("field", "pass1", False, slope=0.1),
        Variant("field", "pass1", False, slope=0.0),
        Variant("field", "pass1", False, anchor=0.03, offset=0.0, slope=1.0),
        Variant("field", "pass1", False, style=0.0),
        Variant("field", "pass1", False, slope=0.0, style=1.0),
        Variant("field", "pass1", False, loose=0.0),
        Variant("field", "pass1", False, anchor=0.02, loose=0.03, offset=0.0, slope=0.1, style=0.5),
        Variant("field", "pass1", False, radius=0.0),
        Variant("field", "pass1", False, mirror=0.0),
        Variant("field", "pass1", False, style=0.02, radius=0.3, mirror=1.0),
        Variant("field", "pass1", False, tune=0.0),
        Variant("field", "pass1", False, loose=0.03, tune=1.0),
        Variant("field", "pass1", False, tune=2.0),
        Variant("field", "pass1", False, style=0.02, tune=2.0),
        Variant("field", "pass1", False, neighbours=128.0),
        Variant("field", "pass1", False, looseness=1.0, neighbours=32.0, mirror=0.0, tune=0.0),
    ):
        assert parse_variant(v.name) == v
    assert Variant("field", "pass1", False, loose=0.03, tune=0.0).name == "field/pass1/nomask/loose=0.03/tune=0"
    assert Variant("field", "pass1", False, tune=2.0).name == "field/pass1/nomask/tune=2"
    assert (
        Variant("field", "pass1", False, neighbours=128.0, tune=0.0).name == "field/pass1/nomask/neighbours=128/tune=0"
    )
    assert Variant("field", "pass1", False, anchor=0.015).name == "field/pass1/nomask/anchor=0.015"
    assert Variant("field", "pass1", False, radius=0.0, mirror=0.0).name == "field/pass1/nomask/radius=0/mirror=0"
    assert Variant("field", "pass1", False, anchor=0.02, offset=0).name == "field/pass1/nomask/anchor=0.02/offset=0"
    for bad in (
        "mean",
        "mean/pass2/mask",
        "predicted/pass1/mask",
        "predicted/pass1/mask/x=0",
        "mean/pass1/mask/x=2",
        "predicted/pass1/mask/var=1.5",
        "field/pass1/nomask/anchor=0",
        "field/pass1/nomask/anchor=-1",
        "field/pass1/nomask/x=3",
        "mean/pass1/mask/anchor=0.02",
        "predicted/pass1/mask/anchor=0.02",
        "field/pass1/nomask/anchor=inf",
        "field/pass1/nomask/offset=-0.01",
        "field/pass1/nomask/offset=0.01/anchor=0.02",
        "field/pass1/nomask/offset=0/offset=0",
        "field/pass1/nomask/anchor=0.02/offset=x",
        "mean/pass1/mask/offset=0",
        "field/pass1/nomask/anchor=0.02/offset=0/x=1",
        "field/pass1/nomask/slope=-0.1",
        "field/pass1/nomask/slope=0.1/offset=0",
        "predicted/pass1/mask/slope=0.1",
        "field/pass1/nomask/slope=nan",
        "field/pass1/nomask/style=-1",
        "field/pass1/nomask/style=1/slope=0",
        "field/pass1/nomask/loose=-0.01",
        "field/pass1/nomask/loose=0.02/anchor=0.01",
        "field/pass1/nomask/radius=-0.1",
        "field/pass1/nomask/radius=0.1/style=0.02",
        "field/pass1/nomask/mirror=0.5",
        "field/pass1/nomask/mirror=2",
        "field/pass1/nomask/mirror=0/radius=0",
        "field/pass1/nomask/tune=0.5",
        "field/pass1/nomask/tune=1/mirror=0",
        "mean/pass1/mask/tune=1",
        "field/pass1/nomask/tune=3",
        "field/pass1/nomask/tune=-1",
        "field/pass1/nomask/neighbours=0",
        "field/pass1/nomask/neighbours=1.5",
        "field/pass1/nomask/mirror=0/neighbours=64",
    ):
        with pytest.raises(BadParameterError, match="variant must be MODE/"):
            parse_variant(bad)
    assert paper_garment("tshirt")["r_ab"] == 0.0974
    assert paper_garment("mid_sleeve_dress")["key"] == "dress"
    assert paper_garment("dress")["key"] == "dress"  # the pattern library's type
    assert paper_garment("gown_short_sleeve")["key"] == "gown"
    assert paper_garment("skirt") is None


def test_evaluate_errors(tmp_path):
    root = tmp_path / "ds"
    _tiny(str(root), n_styles=2, perturbed=False)
    with pytest.raises(BadDatasetError, match="no body 'plum'"):
        evaluate_dataset(root, targets=["plum"])
    with pytest.raises(BadDatasetError, match="target 'banana' is the standard body"):
        evaluate_dataset(root, targets=["banana"])
    # a style with no garment on a target leaves too few for leave-one-out
    man = json.loads((root / "manifest.json").read_text())
    del man["styles"]["style_01"]["garments"]["apple"]
    (root / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(BadDatasetError, match="body 'apple' has 1 style"):
        evaluate_dataset(root, targets=["apple"])


def test_choose_variant_keeps_the_default_within_the_margin():
    """The library's default stays the method row unless another variant's
    shortfall is lower by more than the margin (a fraction of the
    default's); with margin 0 the lowest shortfall wins, ties by the score."""
    d = FIELD_VARIANT.name
    names = ["mean/pass1/mask", "a", d, "b"]
    sc = {"mean/pass1/mask": 2.0, "a": 1.0, d: 1.5, "b": 1.2}
    # a is 2 % better than the default: a tie, the default kept
    sh = {"mean/pass1/mask": 1.0, "a": 0.098, d: 0.1, "b": 0.1025}
    assert choose_variant(names, sh, sc, 0.03) == (d, ["a", "b"])
    # with no margin the strict minimum
    assert choose_variant(names, sh, sc, 0.0) == ("a", [])
    # 4 % better: displaced (the ties are counted from the chosen one's)
    sh["a"] = 0.096
    assert choose_variant(names, sh, sc, 0.03) == ("a", [])
    sh["b"] = 0.0985
    assert choose_variant(names, sh, sc, 0.03) == ("a", ["b"])
    # equal shortfalls: the score, then the order
    sh = {"mean/pass1/mask": 0.0, "a": 0.0, d: 0.1, "b": 0.0}
    assert choose_variant(names, sh, sc, 0.03) == ("a", ["b", "mean/pass1/mask"])
    # the default not measured: the lowest
    assert choose_variant(["x", "y"], {"x": 0.2, "y": 0.199}, {"x": 1, "y": 1}, 0.03) == ("y", ["x"])
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(BadParameterError, match="tie_margin must be in"):
            choose_variant(names, sh, sc, bad)
    assert TIE_MARGIN == 0.03


def test_bad_perturbed_drapes_are_named(tmp_path):
    """A perturbed drape naming a body the dataset lacks, or of another
    topology, is one clear error naming the manifest or the file."""
    from gst_filters.io.mesh import write_mesh

    root = tmp_path / "ds"
    smp = _tiny(str(root), n_styles=2, perturbed=False)
    man = json.loads((root / "manifest.json").read_text())
    V, F = smp.styles["style_00"]["pear"]
    write_mesh(str(root / "garments/style_00/pear_perturbed.ply"), V, F)
    man["styles"]["style_00"]["perturbed"] = {"plum": "garments/style_00/pear_perturbed.ply"}
    (root / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(
        BadDatasetError,
        match=r"manifest.json: style 'style_00': 'perturbed' must be an "
        r"object naming a file per body",
    ):
        evaluate_dataset(root, variants=QUICK_VARIANTS[:1])
    write_mesh(str(root / "garments/style_00/pear_perturbed2.ply"), V, F[:-1])
    man["styles"]["style_00"]["perturbed"] = {"pear": "garments/style_00/pear_perturbed2.ply"}
    (root / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(
        BadDatasetError,
        match=r"pear_perturbed2.ply: the perturbed drape of style 'style_00' "
        r"on 'pear' must have the style's topology",
    ):
        evaluate_dataset(root, variants=QUICK_VARIANTS[:1])
    r = CliRunner().invoke(main, ["evaluate", str(root), "-o", str(tmp_path / "ev"), "--quick"])
    # reported before any work (the training sets are built after the check)
    assert r.exit_code == 2 and r.output.strip().splitlines() == [r.output.strip()]
    assert r.output.startswith("error: ") and "the perturbed drape of style 'style_00' on 'pear'" in r.output
    assert not (tmp_path / "ev").exists()


def test_features_cache_follows_threshold():
    """GarmentTransfer.features depends on the model's coverage threshold."""
    from gst_filters.transfer.garment import GarmentTransfer
    from gst_filters.transfer.learn import build_training_set, fit_model

    smp = make_sample(1, n_styles=3, body_res=(24, 20), garment_res=(28, 12))
    Vs, Fb = smp.bodies["banana"]
    pairs = [(n, g["banana"][0], g["pear"][0], g["banana"][1]) for n, g in sorted(smp.styles.items())]
    gt = GarmentTransfer(Vs, Fb, *smp.styles["style_00"]["banana"])
    f = [
        gt.features(fit_model(build_training_set(Vs, smp.bodies["pear"][0], Fb, pairs, max_distance=d)))
        for d in (0.01, np.inf)
    ]
    assert not np.array_equal(f[0], f[1])
    assert np.all(f[1][8:] == 1.0)  # no mask: every region fully covered


def _files(root):
    """Every file under ``root``: relative path -> bytes."""
    out = {}
    for d, _, fs in os.walk(root):
        for f in fs:
            p = os.path.join(d, f)
            with open(p, "rb") as fh:
                out[os.path.relpath(p, root)] = fh.read()
    return out


@pytest.mark.slow
def test_cli_evaluate_twice_gives_the_same_bytes(tmp_path):
    """Two runs of ``gst evaluate`` into two folders: every file the same
    bytes (tables, meshes, report and its images) but the times files."""
    root = tmp_path / "ds"
    _tiny(str(root), n_styles=3)
    runs = []
    for out in ("e1", "e2"):
        args = ["evaluate", str(root), "-o", str(tmp_path / out), "--quick", "--renders", "1"]
        r = CliRunner().invoke(main, args)
        assert r.exit_code == 0, r.output
        runs.append(_files(tmp_path / out))
    a, b = runs
    assert sorted(a) == sorted(b)
    assert {"results.json", "results.csv", "table.md", "report.html", "times.json", "times.md"} <= set(a)
    assert any(k.startswith("meshes") for k in a) and any(k.endswith(".png") for k in a)
    for k in a:
        if k not in ("times.json", "times.md"):
            assert a[k] == b[k], k


@pytest.mark.slow
def test_cli_evaluate(tmp_path):
    root = tmp_path / "ds"
    _tiny(str(root), n_styles=3, perturbed=False)
    out = tmp_path / "ev"
    r = CliRunner().invoke(main, ["evaluate", str(root), "-o", str(out), "--quick", "--no-report"])
    assert r.exit_code == 0, r.output
    assert "method = " in r.output and "apple: 3 garments" in r.output
    assert not (out / "report.html").exists() and (out / "table.md").exists()
    r = CliRunner().invoke(main, ["evaluate", str(root), "-o", str(out), "--quick"])
    assert r.exit_code == 2
    assert r.output.strip() == (
        f"error: {out}: already holds evaluation output (results.json, results.csv, table.md, "
        "times.json, times.md, meshes); refusing to overwrite"
    )
    r = CliRunner().invoke(main, ["evaluate", str(root), "-o", str(tmp_path / "e2"), "--variant", "mean/pass3/mask"])
    assert r.exit_code == 2 and r.output.startswith("error: variant must be MODE/")
    r = CliRunner().invoke(main, ["evaluate", str(root), "-o", str(tmp_path / "e3"), "--targets", "plum"])
    assert r.exit_code == 2 and "no body 'plum'" in r.output
    r = CliRunner().invoke(main, ["evaluate", str(root), "-o", str(tmp_path / "e5"), "--tie-margin", "1.5"])
    assert r.exit_code == 2 and r.output.strip() == "error: --tie-margin must be in [0, 1), got 1.5"
    assert not (tmp_path / "e5").exists()
    assert not (tmp_path / "e2").exists() and not (tmp_path / "e3").exists()
    r = CliRunner().invoke(
        main,
        [
            "evaluate",
            str(root),
            "-o",
            str(tmp_path / "e4"),
            "--variant",
            "mean/pass1/nomask",
            "--targets",
            "apple",
            "--no-report",
        ],
    )
    assert r.exit_code == 0, r.output
    res = json.loads((tmp_path / "e4" / "results.json").read_text())
    assert [v["name"] for v in res["variants"]] == ["mean/pass1/mask", "mean/pass1/nomask"]
    assert res["selection"]["body"] == "apple"


def test_render_keeps_a_coarse_body_behind_its_garment(tmp_path):
    """Painter's order with the body's depth bias: no body pixel shows
    through the garment (isolated grey pixels inside the blue garment)."""
    import matplotlib.image as mpimg

    from gst_filters.evaluation.render import Scene, render_panels

    smp = make_sample(0, n_styles=1, targets=(), body_res=(32, 30), garment_res=(96, 40))
    Vb, Fb = smp.bodies["banana"]
    V, F = smp.styles["style_00"]["banana"]

    def holes(bias):
        sc = Scene().add(Vb, Fb, (0.8, 0.8, 0.8, 1), depth_bias=bias).add(V, F, (0, 0, 1, 1))
        img = mpimg.imread(render_panels(str(tmp_path / f"h{bias}.png"), [("x", sc)]))[..., :3]
        g = (img[..., 2] > 0.2) & (img[..., 0] < 0.1)
        grey = (np.ptp(img, axis=-1) < 0.05) & (img.mean(axis=-1) < 0.9) & (img.mean(axis=-1) > 0.1)
        return int((grey[1:-1, 1:-1] & g[:-2, 1:-1] & g[2:, 1:-1] & g[1:-1, :-2] & g[1:-1, 2:]).sum())

    assert holes(0.02) == 0
    assert holes(0.0) > 0  # the failure the bias is there for


def test_field_variants_tune_unless_the_loose_anchor_is_given():
    from gst_filters.evaluation.variants import DEFAULT_VARIANTS, FIELD_TIGHT_VARIANT

    assert FIELD_VARIANT.tunes()
    assert not Variant("field", "pass1", False, loose=0.03).tunes()
    assert Variant("field", "pass1", False, loose=0.03, tune=1.0).tunes()
    assert not Variant("field", "pass1", False, tune=0.0).tunes()
    assert FIELD_TIGHT_VARIANT.tunes()
    # the grid tunes the default only, and with the tight anchor (each tuned
    # variant costs its own rows)
    assert [v for v in DEFAULT_VARIANTS if v.mode == "field" and v.tunes()] == [FIELD_VARIANT, FIELD_TIGHT_VARIANT]
    assert Variant("field", "pass1", False, tune=0.0) in DEFAULT_VARIANTS
    assert Variant("field", "pass1", False, neighbours=128.0, tune=0.0) in DEFAULT_VARIANTS
    # base settings that leave the loose anchor to the table or not
    assert not FIELD_VARIANT.tunes(TransferParams(field_tune=False))
    assert not FIELD_VARIANT.tunes(TransferParams(field_anchor_loose=0.03))
    assert not Variant("mean", "pass1", True).tunes()


def test_variant_transfer_params():
    """Each variant key sets its transfer setting; the loose anchor: tuned
    (0, the table on), untuned at 2.5 cm (0, the table off), as given, or
    0 for the tight length of every garment."""
    from gst_filters.evaluation.variants import DEFAULT_VARIANTS
    from gst_filters.transfer.tuning import FIELD_TUNE_LOOSE

    base = TransferParams()
    p = FIELD_VARIANT.transfer_params(base)
    assert p == base.replace(mode="field", field_anchor_loose=0.0, field_tune=True)
    p = Variant("field", "pass1", False, tune=0.0).transfer_params(base)
    assert (p.field_anchor_loose, p.field_tune) == (0.0, False)
    p = Variant("field", "pass1", False, loose=0.03).transfer_params(base)
    assert (p.field_anchor_loose, p.field_tune) == (0.03, False)
    p = Variant("field", "pass1", False, loose=0.0, tune=0.0).transfer_params(base)
    assert p.field_anchor_loose == p.field_anchor_length == base.field_anchor_length and not p.field_tune
    p = Variant(
        "field", "pass1", False, anchor=0.03, loose=0.0, slope=0.0, style=0.0, mirror=0.0, tune=0.0
    ).transfer_params(base)
    assert (
        p.field_anchor_length,
        p.field_anchor_loose,
        p.field_slope_ridge,
        p.field_style_scale,
        p.field_mirror,
        p.field_tune,
    ) == (0.03, 0.03, 0.0, 0.0, False, False)
    p = Variant(
        "field", "pass1", False, offset=0.02, radius=0.15, looseness=1.0, neighbours=128.0, tune=0.0
    ).transfer_params(base)
    assert (p.field_offset_scale, p.field_style_radius, p.field_looseness_scale, p.field_neighbours) == (
        0.02,
        0.15,
        1.0,
        128,
    )
    assert isinstance(p.field_neighbours, int)
    assert Variant("field", "pass1", False, loose=0.03, tune=1.0).transfer_params(base).field_anchor_loose == 0.0
    assert Variant("predicted", "pass1", True, variance=0.95).transfer_params(base) == base.replace(mode="predicted")
    # the variants' base: other clearances and anchor lengths carry through
    base2 = TransferParams(clearance=0.004, anchor_length=0.2)
    for v in DEFAULT_VARIANTS:
        p = v.transfer_params(base2)
        assert (p.mode, p.clearance, p.anchor_length) == (v.mode, 0.004, 0.2)
    # the untuned default's loose length (2.5 cm) for a loose garment
    smp = make_sample(1, n_styles=1, body_res=(24, 20), garment_res=(28, 12))
    from gst_filters.transfer.garment import GarmentTransfer

    gt = GarmentTransfer(*smp.bodies["banana"], *smp.styles["style_00"]["banana"])
    untuned = Variant("field", "pass1", False, tune=0.0).transfer_params(base)
    loose = Variant("field", "pass1", False, loose=FIELD_TUNE_LOOSE[0], tune=0.0).transfer_params(base)
    assert gt.field_anchor(untuned) == gt.field_anchor(loose)
    tight = Variant("field", "pass1", False, loose=0.0, tune=0.0).transfer_params(base)
    assert gt.field_anchor(tight) == base.field_anchor_length


@pytest.mark.slow
def test_tight_tuning_reuses_the_default_tables_columns(tiny):
    """The nested table of tune=2 takes its loose columns from the tune=1
    table (the same transfers) and measures the tight ones; the same table
    as measured whole, and its transfer as the kernel's."""
    from gst_filters.dataset.read import read_dataset
    from gst_filters.evaluation.nested_tuning import TuningCache, nested_tuning
    from gst_filters.evaluation.variants import FIELD_TIGHT_VARIANT
    from gst_filters.geometry.fit_metrics import SurfaceQuery
    from gst_filters.transfer import tuning
    from gst_filters.transfer.garment import GarmentTransfer
    from gst_filters.transfer.learn import build_training_set, fit_model

    root, smp, ev = tiny
    ds = read_dataset(str(root))
    std = ds.standard_body
    Vs, Fb = ds.bodies[std]
    Vt = ds.bodies["pear"][0]
    ts = build_training_set(Vs, Vt, Fb, ds.pairs("pear"), max_distance=np.inf, variant="pass1")
    s = sorted(smp.styles)[0]
    model = fit_model(ts, exclude=s, variance=1.0, min_count=1)
    VA, F = ds.garments[s][std]
    gt = GarmentTransfer(Vs, Fb, VA, F)
    base_params = TransferParams()
    cache = TuningCache(ds, {"pear": SurfaceQuery(Vt, Fb)}, clearance=base_params.clearance)

    def table(v, base=None):
        return nested_tuning(model, gt, v, v.transfer_params(base_params), "pear", cache, base=base)

    base = table(FIELD_VARIANT)
    reused = table(FIELD_TIGHT_VARIANT, base=base)
    whole = table(FIELD_TIGHT_VARIANT)
    c, a = tuning.tight_candidates()
    n = len(tuning.FIELD_TUNE_LOOSE)
    np.testing.assert_array_equal(whole.tuning_loose, c)
    np.testing.assert_array_equal(whole.tuning_anchor, a)
    np.testing.assert_array_equal(reused.tuning_terms, whole.tuning_terms)
    rows = np.isfinite(whole.tuning_terms).all(axis=1)
    assert rows.sum() == base_params.field_tune_styles
    np.testing.assert_array_equal(whole.tuning_terms[rows, :n], base.tuning_terms[rows])
    # the evaluation's row is the transfer with that table
    r = gt.to_body(Vt, model=whole, params=base_params, body=cache.queries["pear"])
    ev2 = evaluate_dataset(str(root), variants=(FIELD_VARIANT, FIELD_TIGHT_VARIANT))
    row = _row(ev2, "pear", s, FIELD_TIGHT_VARIANT.name)
    VB = ds.garments[s]["pear"][0]
    assert row["surface_mean"] == pytest.approx(SurfaceQuery(VB, F).distance(r.V).mean() * 1000, abs=1e-3)
