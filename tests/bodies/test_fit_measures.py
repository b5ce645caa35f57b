"""Fit measures (gst_filters/bodies/fit_measures.py): landmarks, regions,
ease, proportion, the filter compute_scalar_by_ease and the evaluation's
fit-measure columns."""

from pathlib import Path

import numpy as np
import pymeshlab
import pytest
from conftest import grid_mesh

import gst_filters
from gst_filters.bodies import fit_measures as fm
from gst_filters.bodies.fit_measures import (
    LANDMARK_KEYS,
    PROPORTION_KEYS,
    REGIONS,
    FitBody,
    body_landmarks,
    boundary_loops,
    ease_by_region,
    ease_difference,
    ease_field,
    proportions,
    region_means,
)
from gst_filters.dataset.synthetic import GarmentStyle, body_mesh, garment_mesh
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.evaluation.scoring import FIT_COLUMNS, FitColumns, FitMeasures
from gst_filters.geometry.mesh import face_normals
from gst_filters.io.bodies import SAMPLE_BODIES, load_body, load_rig
from gst_filters.io.mesh import read_mesh
from gst_filters.layers import add_layer, vertex_attribute_names

GARMENTS = Path(__file__).resolve().parents[2] / "sample_projects" / "dataset" / "garments"


@pytest.fixture(scope="module")
def fits():
    return {n: FitBody(*load_body(n), what=n) for n in SAMPLE_BODIES}


def garment(style, body):
    V, F = read_mesh(GARMENTS / style / f"{body}.ply")[:2]
    return np.asarray(V, np.float64), np.asarray(F, np.int64)


def outward(V, F, fit, d):
    """The garment moved ``d`` metres along its own vertex normals, turned to
    point away from the body."""
    n, _ = face_normals(V, F)
    vn = np.zeros_like(V)
    for k in range(3):
        np.add.at(vn, F[:, k], n)
    vn /= np.linalg.norm(vn, axis=1)[:, None]
    sd = fit.query.signed_distance(V)
    if np.mean(fit.query.signed_distance(V + 0.002 * vn) > sd) < 0.5:
        vn = -vn
    return V + d * vn


def rig_joint(body, label):
    rig = load_rig(body)
    i = list(rig["bone_labels"]).index(label)
    return 100.0 * rig["bone_poses"][i, :3, 3]


def legless_body():
    """The synthetic sample body: a smooth column, no legs and no arms."""
    return body_mesh("pear", n_around=24, n_rings=20)


#: a synthetic dress from 55 cm up to the shoulders (an open tube)
DRESS = GarmentStyle(
    name="dress", z_lo=0.55, z_hi=1.36, ease=0.01, slope=0.5, folds=8, fold_amp=0.2, phase=0.0, twist=0.0
)


# --------------------------------------------------------------------------
# landmarks
# --------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("name", SAMPLE_BODIES)
def test_landmarks_of_the_sample_bodies_are_in_order_and_near_the_rig(fits, name):
    L = fits[name].landmarks
    assert all(L[k] is not None for k in LANDMARK_KEYS)
    order = ["ankle_z", "knee_z", "crotch_z", "hip_z", "waist_z", "bust_z", "armpit_z", "neck_base_z"]
    assert [L[k] for k in order] == sorted(L[k] for k in order)
    assert L["neck_base_z"] < L["neck_z"] < L["height"]
    # the elbow between the shoulder (the armpit below it) and the wrist
    assert L["wrist_z"] < L["elbow_z"] < L["armpit_z"]
    # against the skeleton the sample bodies ship with (cm)
    knee, elbow, wrist = rig_joint(name, "lowerleg01.L"), rig_joint(name, "lowerarm01.L"), rig_joint(name, "wrist.L")
    assert abs(L["knee_z"] - knee[2]) < 1.0
    assert abs(L["elbow_z"] - elbow[2]) < 2.0
    assert abs(L["wrist_z"] - wrist[2]) < 3.0
    assert abs(L["neck_base_z"] - rig_joint(name, "neck01")[2]) < 2.0
    P = L["points"]
    assert np.linalg.norm(np.subtract(P["elbow_left"], elbow)) < 3.0
    # left and right mirror each other (the sample bodies are symmetric)
    for k in ("knee", "elbow", "wrist", "armpit", "crotch", "ankle"):
        a, b = np.array(P[f"{k}_left"]), np.array(P[f"{k}_right"])
        np.testing.assert_allclose(a * [-1, 1, 1], b, atol=0.2)
        assert a[0] > 0


@pytest.mark.slow
def test_landmarks_follow_a_body_of_other_proportions(fits):
    """The banana body with legs 15 % longer, and 10 % wider: every landmark
    moves with the part of the body it is on."""
    V, F = load_body("banana")
    L = fits["banana"].landmarks
    crotch = L["crotch_z"] / 100.0
    k = 1.15
    V2 = V.copy()
    z = V[:, 2]
    V2[:, 2] = np.where(z < crotch, k * z, z + (k - 1.0) * crotch)
    V2[:, 0] *= 1.10
    L2 = body_landmarks(V2, F)
    for key in ("ankle_z", "knee_z", "crotch_z"):
        assert L2[key] == pytest.approx(k * L[key], abs=0.5), key
    shift = (k - 1.0) * L["crotch_z"]
    for key in ("hip_z", "bust_z", "armpit_z", "elbow_z", "wrist_z", "neck_base_z", "neck_z"):
        assert L2[key] == pytest.approx(L[key] + shift, abs=0.5), key
    # the natural waist is a shallow minimum of the girth (measure_body): it moves a little with the width
    assert L2["waist_z"] == pytest.approx(L["waist_z"] + shift, abs=2.0)
    assert L2["points"]["elbow_left"][0] == pytest.approx(1.1 * L["points"]["elbow_left"][0], abs=1.0)


def test_a_body_without_legs_or_arms_has_none_of_their_landmarks():
    fit = FitBody(*legless_body())
    L = fit.landmarks
    for k in ("crotch_z", "ankle_z", "knee_z", "armpit_z", "wrist_z", "elbow_z"):
        assert L[k] is None, k
    assert L["hip_z"] < L["waist_z"] < L["bust_z"] < L["neck_base_z"] < L["neck_z"]
    present = {REGIONS[i] for i in np.unique(fit.vertex_region)}
    assert present == {"neck", "shoulders", "bust", "waist", "hip"}


def test_the_elbow_is_the_bend_of_the_arm_line():
    z = np.linspace(1.0, 1.25, 51)
    forward = np.where(z < 1.1, 0.4 * (1.1 - z), 0.0)  # the lower segment turns forward below 1.1 m
    c = np.stack([0.3 + 0.8 * (1.25 - z), -forward], axis=1)
    assert fm._bend(z, c) == pytest.approx(1.1, abs=0.006)
    assert fm._bend(z, np.stack([0.3 + 0.8 * (1.25 - z), 0.01 * z], axis=1)) is None  # straight: no bend


def test_not_a_standing_figure_is_refused():
    V, F = grid_mesh()
    with pytest.raises(BadMeshError, match="flat mesh"):
        body_landmarks(V, F)


# --------------------------------------------------------------------------
# regions and ease
# --------------------------------------------------------------------------
@pytest.mark.slow
def test_regions_of_the_sample_bodies(fits):
    for name, fit in fits.items():
        V, L = fit.V, fit.landmarks
        r = fit.vertex_region
        z = 100.0 * V[:, 2] - L["floor_z"]
        count = np.bincount(r, minlength=len(REGIONS))
        assert (count > 100).all(), (name, dict(zip(REGIONS, count)))
        arm = np.isin(r, [REGIONS.index("upper_arm"), REGIONS.index("forearm")])
        leg = np.isin(r, [REGIONS.index("thigh"), REGIONS.index("lower_leg")])
        # the limbs: left and right alike, arms lateral, legs below the crotch
        assert abs(int((arm & (V[:, 0] > 0)).sum()) - int((arm & (V[:, 0] < 0)).sum())) <= 2
        assert np.abs(V[arm, 0]).min() > 0.12
        assert z[leg].max() < L["crotch_z"] and z[r == REGIONS.index("lower_leg")].max() < L["knee_z"]
        assert z[r == REGIONS.index("forearm")].max() < L["armpit_z"]
        torso = {n: z[r == REGIONS.index(n)] for n in ("hip", "waist", "bust", "shoulders", "neck")}
        assert torso["hip"].max() < torso["waist"].min() and torso["waist"].max() < torso["bust"].min()
        assert torso["bust"].max() < L["armpit_z"] <= torso["shoulders"].min()
        assert torso["neck"].min() >= L["neck_base_z"] - 0.01


@pytest.mark.slow
@pytest.mark.parametrize("style", ["tshirt_semi", "dress_shift", "jumpsuit_capri"])
def test_a_garment_moved_out_by_1_cm_has_1_cm_more_ease_in_every_region(fits, style):
    fit = fits["pear"]
    V, F = garment(style, "pear")
    e0 = fit.ease_by_region(V, F)
    e1 = fit.ease_by_region(outward(V, F, fit, 0.01), F)
    got = {r: e1[r] - e0[r] for r in REGIONS if e0[r] is not None and e1[r] is not None}
    assert len(got) >= 4
    for r, d in got.items():
        assert d == pytest.approx(10.0, abs=1.5), r
    diff = ease_difference(e1, e0)
    assert {r for r, v in diff.items() if v is not None} == set(got)


@pytest.mark.slow
def test_ease_of_dataset_garments(fits):
    """A loose shift dress stands further off the waist than a fitted T-shirt;
    the apple's fuller waist leaves the same styles less ease there; nothing
    hangs on a region it does not reach."""
    e = {(s, b): fits[b].ease_by_region(*garment(s, b)) for s in ("tshirt_semi", "dress_shift") for b in SAMPLE_BODIES}
    for s in ("tshirt_semi", "dress_shift"):
        assert e[(s, "apple")]["waist"] < 0.6 * e[(s, "banana")]["waist"]
        assert 0.0 < e[(s, "banana")]["shoulders"] < 6.0  # the garment hangs from the shoulders
    assert e[("tshirt_semi", "banana")]["thigh"] is None and e[("tshirt_semi", "banana")]["forearm"] is None
    assert e[("dress_shift", "banana")]["thigh"] > 20.0
    # the module function agrees with the prepared body
    V, F = garment("tshirt_semi", "banana")
    Vb, Fb = load_body("banana")
    assert ease_by_region(V, F, Vb, Fb, fits["banana"].landmarks) == e[("tshirt_semi", "banana")]


def test_ease_field_and_its_difference_from_a_reference():
    fit = FitBody(*legless_body())
    V, _ = garment_mesh(DRESS, "pear", n_around=32, n_rows=20)
    f = fit.query.signed_distance(V)
    got = ease_field(V, fit)
    np.testing.assert_array_equal(got["ease"], f)
    assert got["difference"] is None and got["reference_ease"] is None
    moved = V * [1.01, 1.01, 1.0]
    got = ease_field(moved, fit, V)
    np.testing.assert_allclose(got["difference"], fit.query.signed_distance(moved) - f, atol=1e-12)
    assert (got["difference"] > 0).mean() > 0.95
    with pytest.raises(BadMeshError, match="two versions of one garment: 640 vs 639 vertices"):
        ease_field(V, fit, V[:-1])


def test_region_means_need_a_share_of_the_area():
    reg = np.array([0, 0, 1, 2])
    got = region_means(np.array([0.01, 0.03, 0.02, 0.5]), reg, np.array([1.0, 1.0, 2.0, 0.01]))
    assert got["neck"] == pytest.approx(20.0) and got["shoulders"] == pytest.approx(20.0)
    assert got["bust"] is None  # 0.25 % of the area
    assert all(got[r] is None for r in REGIONS[3:])
    assert ease_difference(got, {**got, "neck": 5.0})["neck"] == pytest.approx(15.0)


# --------------------------------------------------------------------------
# proportion
# --------------------------------------------------------------------------
def test_boundary_loops_of_a_tube():
    n = 12
    i = np.arange(n)
    j = (i + 1) % n
    F = np.concatenate([np.stack([i + k * n, j + k * n, j + (k + 1) * n], 1) for k in (0, 1)])
    F = np.concatenate(
        [F, np.concatenate([np.stack([i + k * n, j + (k + 1) * n, i + (k + 1) * n], 1) for k in (0, 1)])]
    )
    loops = boundary_loops(F)
    assert len(loops) == 2
    got = sorted(tuple(np.unique(e)) for e in loops)
    assert got == [tuple(range(n)), tuple(range(2 * n, 3 * n))]
    assert boundary_loops(F[:0]) == []


@pytest.mark.slow
def test_proportions_of_dataset_drapes(fits):
    p = {(s, b): fits[b].proportions(*garment(s, b)) for s in _STYLES for b in ("banana", "pear")}
    for s in _STYLES:
        a, b = p[(s, "banana")], p[(s, "pear")]
        assert a["sleeve_ends"] == 2 and a["openings"] == (5 if s.startswith("jumpsuit") else 4)
        # the same style on two bodies: its hem keeps its place against the knee
        assert abs(a["hem_to_knee"] - b["hem_to_knee"]) < 3.0, s
        assert abs(a["sleeve_to_elbow"] - b["sleeve_to_elbow"]) < 2.0, s
        assert abs(a["neckline_depth"] - b["neckline_depth"]) < 2.0, s
        assert set(PROPORTION_KEYS) <= set(a)
    dress, tee = p[("dress_shift", "banana")], p[("tshirt_semi", "banana")]
    assert 0.5 < dress["hem_fraction"] < 1.2  # between the hip and just below the knee
    assert tee["hem_to_hip"] > 0 and tee["hem_fraction"] < 0  # a T-shirt ends above the hip
    assert p[("gown_column", "banana")]["hem_fraction"] > 1.7  # near the floor
    assert p[("jumpsuit_capri", "banana")]["hem_to_knee"] < -5.0 < p[("jumpsuit_romper", "banana")]["hem_to_knee"]
    assert tee["sleeve_to_elbow"] > 0 > dress["sleeve_to_elbow"]  # short sleeve above, long below the elbow
    assert 1.4 < dress["sleeve_fraction"] < 2.2 and 0.0 < tee["sleeve_fraction"] < 1.0
    vneck = p[("dress_shift_vneck", "banana")]
    assert vneck["neckline_depth"] > dress["neckline_depth"] + 3.0


_STYLES = ("dress_shift", "dress_shift_vneck", "tshirt_semi", "gown_column", "jumpsuit_capri", "jumpsuit_romper")


def test_proportions_on_a_body_without_legs():
    Vb, Fb = legless_body()
    L = body_landmarks(Vb, Fb)
    V, F = garment_mesh(DRESS, "pear", n_around=32, n_rows=20)
    p = proportions(V, F, L)
    assert p["hem_z"] == pytest.approx(55.0, abs=1.0) and p["hem_to_hip"] < 0
    assert p["neckline_z"] == pytest.approx(136.0, abs=1.0)
    assert p["hem_to_knee"] is None and p["hem_fraction"] is None and p["sleeve_z"] is None
    assert p["neckline_z"] is not None and p["sleeve_ends"] == 0 and p["openings"] == 2


# --------------------------------------------------------------------------
# the filter
# --------------------------------------------------------------------------
def _project_meshset():
    """0 standard body, 1 target body, 2 a garment on 0, 3 it on 1 (synthetic)."""
    ms = pymeshlab.MeshSet()
    for body in ("banana", "pear"):
        add_layer(ms, *body_mesh(body, n_around=24, n_rings=20), body)
    for body in ("banana", "pear"):
        add_layer(ms, *garment_mesh(DRESS, body, n_around=32, n_rows=20), f"dress_{body}")
    return ms


@pytest.mark.slow
def test_filter_ease_on_a_meshset():
    ms = _project_meshset()
    name = "compute_scalar_by_ease"
    out = gst_filters.apply_filter(ms, name, mesh=3, body=1)
    Vb, Fb = ms.mesh(1).vertex_matrix(), ms.mesh(1).face_matrix()
    V, F = ms.mesh(3).vertex_matrix(), ms.mesh(3).face_matrix()
    fit = FitBody(Vb, Fb)
    assert out["ease_mm"] == fit.ease_by_region(V, F)
    assert out["proportions"] == fit.proportions(V, F)
    assert set(out["landmarks"]) == set(LANDMARK_KEYS) and out["vertex_count"] == len(V)
    m = ms.mesh(3)
    ease = m.vertex_custom_scalar_attribute_array("ease")
    np.testing.assert_allclose(ease, fit.query.signed_distance(V), atol=1e-12)
    np.testing.assert_array_equal(m.vertex_scalar_array(), ease)
    assert set(np.unique(m.vertex_custom_scalar_attribute_array("ease_region"))) <= set(range(len(REGIONS)))
    # against the same style on the standard body: per vertex and per region
    out2 = gst_filters.apply_filter(ms, name, mesh=3, body=1, reference=2, reference_body=0, set_quality=False)
    ref = FitBody(ms.mesh(0).vertex_matrix(), ms.mesh(0).face_matrix())
    Vr = ms.mesh(2).vertex_matrix()
    diff = m.vertex_custom_scalar_attribute_array("ease_difference")
    np.testing.assert_allclose(diff, ease - ref.query.signed_distance(Vr), atol=1e-12)
    np.testing.assert_array_equal(m.vertex_scalar_array(), ease)  # SetQuality off: the quality stays
    assert out2["reference_ease_mm"] == ref.ease_by_region(Vr, ms.mesh(2).face_matrix())
    assert out2["ease_difference_mm"] == ease_difference(out2["ease_mm"], out2["reference_ease_mm"])
    assert out2["mean_abs_ease_difference_mm"] == pytest.approx(1000 * np.abs(diff).mean())
    assert {"ease", "ease_region", "ease_difference"} <= set(vertex_attribute_names(ms, 3))


def test_filter_ease_refuses_a_reference_body_without_a_reference_and_a_missing_layer():
    ms = _project_meshset()
    with pytest.raises(BadParameterError, match="'reference_body' = 0 needs a reference garment"):
        gst_filters.apply_filter(ms, "compute_scalar_by_ease", mesh=3, body=1, reference_body=0)
    with pytest.raises(BadParameterError, match="parameter 'reference' = 7 is not a layer"):
        gst_filters.apply_filter(ms, "compute_scalar_by_ease", mesh=3, body=1, reference=7)
    with pytest.raises(BadParameterError, match=r"'reference' \(Reference\) = -2 is out of range"):
        gst_filters.apply_filter(ms, "compute_scalar_by_ease", mesh=3, body=1, reference=-2)


# --------------------------------------------------------------------------
# the evaluation's columns
# --------------------------------------------------------------------------
def test_fit_columns_of_the_re_drape_itself_and_of_a_looser_garment():
    Vs, Fb = body_mesh("banana", n_around=24, n_rings=20)
    Vt, _ = body_mesh("pear", n_around=24, n_rings=20)
    VA, F = garment_mesh(DRESS, "banana", n_around=32, n_rows=20)
    VB, _ = garment_mesh(DRESS, "pear", n_around=32, n_rows=20)
    from gst_filters.geometry.fit_metrics import SurfaceQuery

    fm = FitMeasures(
        {"banana": (Vs, Fb), "pear": (Vt, Fb)}, {"banana": SurfaceQuery(Vs, Fb), "pear": SurfaceQuery(Vt, Fb)}, "banana"
    )
    fc = fm.for_garment("dress", "pear", VA, VB, F)
    assert isinstance(fc, FitColumns)
    same = fc.columns(VB)
    assert list(same) == list(FIT_COLUMNS)
    assert same["ease_error"] == 0.0 and same["neckline_error"] == 0.0
    assert same["hem_knee_error"] is None  # no knee on this body
    assert same["ease_error_standard"] is not None
    looser = fc.columns(outward(VB, F, fm.bodies["pear"], 0.01))
    assert looser["ease_error"] == pytest.approx(10.0, abs=1.5)
