import dataclasses

import numpy as np
import pymeshlab
import pytest
from conftest import sphere

import gst_filters
from gst_filters.dataset.synthetic import garment_mesh, make_sample, random_style
from gst_filters.errors import BadModelError, BadParameterError
from gst_filters.geometry.correspondence import face_centroids
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.io.model_file import MODEL_VERSION, load_model, save_model
from gst_filters.transfer.garment import GarmentTransfer, transfer_garment
from gst_filters.transfer.learn import learn_deformation_model
from gst_filters.transfer.likeness import looseness_log
from gst_filters.transfer.params import TransferParams
from gst_filters.transfer.penetration import resolve_penetration
from gst_filters.transfer.tuning import FIELD_TUNE_LOOSE

P0 = TransferParams()
BODY = (24, 20)
GARMENT = (30, 14)


@pytest.fixture(scope="module")
def sample():
    return make_sample(5, n_styles=5, targets=("pear",), body_res=BODY, garment_res=GARMENT)


def pairs_of(smp, target="pear"):
    return [
        (n, smp.styles[n]["banana"][0], smp.styles[n][target][0], smp.styles[n]["banana"][1])
        for n in sorted(smp.styles)
    ]


def new_garment(seed=99, body="banana"):
    st = random_style(np.random.default_rng(seed), "new")
    return garment_mesh(st, body, n_around=36, n_rows=16)


def test_identity_model_returns_garment_unchanged(sample):
    Vs, F = sample.bodies["banana"]
    pairs = [(n, A, A, FA) for n, A, _, FA in pairs_of(sample)]
    model = learn_deformation_model(Vs, Vs, F, pairs)
    Vg, Fg = new_garment()
    r = transfer_garment(Vs, Vs, F, Vg, Fg, model=model, mode="mean", resolve_collisions=False)
    np.testing.assert_allclose(r.V, Vg, atol=1e-6)  # the model is float32
    r = transfer_garment(Vs, Vs, F, Vg, Fg, mode="identity", resolve_collisions=False)
    np.testing.assert_allclose(r.V, Vg, atol=1e-10)
    # with collision handling on: the garment clears the body by more than the clearance
    sd = SurfaceQuery(Vs, F).signed_distance(Vg)
    assert sd.min() > 0.003
    r = transfer_garment(Vs, Vs, F, Vg, Fg, mode="identity", clearance=0.003)
    np.testing.assert_allclose(r.V, Vg, atol=1e-10)
    assert r.stats["moved"] == 0 and r.stats["inside_0mm"] == 0


def test_global_similarity_is_reproduced(sample):
    """Pairs that differ by one similarity S(x) = sRx + t: every Q is sR
    (Sumner's square root), so the gradient term is minimised by S(V) + c;
    the anchors v + (S(c_j) - c_j) differ from S(v) by (I - sR)(v - c_j), so
    the result lies within ||I - sR||_2 * max_v |v - c_j(v)| of S(V)."""
    th = np.deg2rad(4.0)
    R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1.0]])
    s, t = 1.05, np.array([0.03, -0.02, 0.04])
    S = lambda X: s * X @ R.T + t  # noqa: E731
    Vs, F = sample.bodies["banana"]
    pairs = [(n, A, S(A), FA) for n, A, _, FA in pairs_of(sample)]
    model = learn_deformation_model(Vs, S(Vs), F, pairs)
    np.testing.assert_allclose(model.mean.reshape(-1, 3, 3), np.broadcast_to(s * R, (len(F), 3, 3)), atol=1e-5)
    Vg, Fg = new_garment()
    r = transfer_garment(Vs, S(Vs), F, Vg, Fg, model=model, mode="mean", resolve_collisions=False)
    gt = GarmentTransfer(Vs, F, Vg, Fg)
    offset = np.linalg.norm(Vg - face_centroids(Vs, F)[gt.vertex_to_body], axis=1).max()
    bound = np.linalg.norm(np.eye(3) - s * R, 2) * offset
    err = np.linalg.norm(r.V - S(Vg), axis=1).max()
    moved = np.linalg.norm(S(Vg) - Vg, axis=1).min()
    assert err <= bound + 1e-6
    assert moved > 5 * bound  # the check is not vacuous


def test_field_mode_reproduces_a_translation_and_keeps_folds(sample):
    """Mode field: training pairs that differ by one translation t give the
    displacement t everywhere, so the garment moves by exactly t (identity
    transforms, anchors v + t: the solve returns V + t to round-off)."""
    t = np.array([0.02, -0.01, 0.015])
    Vs, F = sample.bodies["banana"]
    pairs = [(n, A, A + t, FA) for n, A, _, FA in pairs_of(sample)]
    model = learn_deformation_model(Vs, Vs + t, F, pairs)
    assert model.field_points.shape == model.field_displacements.shape
    assert model.field_points.shape[0] == sum(p[1].shape[0] for p in pairs)
    Vg, Fg = new_garment()
    r = transfer_garment(Vs, Vs + t, F, Vg, Fg, model=model, mode="field", resolve_collisions=False)
    np.testing.assert_allclose(r.V, Vg + t, atol=1e-6)  # float32 samples
    # a field that varies: the real sample pairs; the result is finite, moved,
    # and no vertex is inside the target body after the collision step
    Vt = sample.bodies["pear"][0]
    model = learn_deformation_model(Vs, Vt, F, pairs_of(sample))
    gt = GarmentTransfer(Vs, F, Vg, Fg)
    r = gt.to_body(Vt, model=model, mode="field")
    assert np.isfinite(r.V).all() and r.stats["inside_1mm"] == 0
    assert r.timings["factorisation"] == gt.solver_for(gt.field_anchor(P0)).factor_seconds
    with pytest.raises(BadParameterError, match="needs a deformation model"):
        gt.to_body(Vt, mode="field")
    # the anchor length: the default is P0.field_anchor_length (the same
    # factorisation, the same bytes); a shorter one follows the field more
    # closely (a smaller residual to the anchors v + phi(v)); one system per length
    from gst_filters.transfer.field import displacement_field

    r0 = gt.to_body(Vt, model=model, mode="field", resolve_collisions=False)
    r1 = gt.to_body(Vt, model=model, mode="field", resolve_collisions=False, field_anchor_length=P0.field_anchor_length)
    assert r0.V.tobytes() == r1.V.tobytes()
    assert gt.solver_for(0.01) is gt.solver_for(0.01)  # one system per anchor length, kept
    j = gt.vertex_to_body
    target = Vg + displacement_field(
        model,
        Vg,
        fallback=face_centroids(Vt, F)[j] - face_centroids(Vs, F)[j],
        offsets=gt.offsets(),
        offset_scale=P0.field_offset_scale,
        slope_ridge=P0.field_slope_ridge,
        style_weights=gt.style_weights(model, P0),
        mirror=gt.mirror_ok(Vt, P0),
    )
    # (loose = tight: the one anchor length for this garment whatever its offset)
    res = [
        np.abs(
            gt.to_body(
                Vt, model=model, mode="field", resolve_collisions=False, field_anchor_length=a, field_anchor_loose=a
            ).V
            - target
        ).mean()
        for a in (0.01, 0.03, 0.1)
    ]
    assert res[0] < res[1] < res[2]
    assert gt.solver_for(0.01) is not gt.solver_for(0.03)
    for bad, why in (
        (0, "must be >= 0.001"),
        (-0.02, "must be >= 0.001"),
        (float("nan"), "a finite number"),
        ("x", "a finite number"),
    ):
        with pytest.raises(BadParameterError, match=f"transfer setting 'field_anchor_length' .*{why}"):
            gt.to_body(Vt, model=model, mode="field", field_anchor_length=bad)


def test_field_anchor_follows_the_garments_offset(sample):
    # the anchor length goes from the tight length (median offset from the
    # skin <= 1 cm) to the loose one (>= 3 cm; by default, without a tuning
    # table, the first tuning candidate), linear between; loose = tight: the
    # one length; the transfer solves with that length's system
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    model = learn_deformation_model(Vs, Vt, F, pairs_of(sample))
    Vg, Fg = new_garment()
    gt = GarmentTransfer(Vs, F, Vg, Fg)
    o0, o1 = P0.field_anchor_offsets
    tight, loose = P0.field_anchor_length, FIELD_TUNE_LOOSE[0]
    same = P0.replace(field_anchor_length=0.01, field_anchor_loose=0.01)
    for med, want in ((0.5 * o0, tight), (o0, tight), (2 * o1, loose), (0.5 * (o0 + o1), 0.5 * (tight + loose))):
        gt._offsets = np.full(len(Vg), med)
        assert gt.field_anchor(P0) == pytest.approx(want, abs=1e-15)
        assert gt.field_anchor(same) == 0.01
        # the tuning's choice replaces the loose (and the tight) setting
        assert gt.field_anchor(P0, loose=0.01) == 0.01
        assert gt.field_anchor(P0, loose=0.02, tight=0.02) == 0.02
    gt._offsets = None
    med = float(np.median(gt.offsets()))
    t = min(1.0, max(0.0, (med - o0) / (o1 - o0)))
    p = P0.replace(field_anchor_length=0.01, field_anchor_loose=0.04)
    assert gt.field_anchor(p) == pytest.approx(0.01 + 0.03 * t)
    r = gt.to_body(Vt, model=model, params=p, resolve_collisions=False)
    a = gt.field_anchor(p)
    same = gt.to_body(
        Vt, model=model, mode="field", resolve_collisions=False, field_anchor_length=a, field_anchor_loose=a
    )
    assert r.V.tobytes() == same.V.tobytes()
    assert r.stats["field_anchor_length"] == a
    for bad, why in (
        (-0.01, "must be >= 0"),
        (float("nan"), "a finite number"),
        ("x", "a finite number"),
        (1.5, "must be >= 0 and <= 1"),
    ):
        with pytest.raises(BadParameterError, match=f"transfer setting 'field_anchor_loose' .*{why}"):
            gt.to_body(Vt, model=model, mode="field", field_anchor_loose=bad)


def test_displacement_field_weights_and_fallback(sample):
    from gst_filters.transfer.field import displacement_field

    Vs, F = sample.bodies["banana"]
    pairs = pairs_of(sample)
    model = learn_deformation_model(Vs, sample.bodies["pear"][0], F, pairs)
    P, D = model.field_points.astype(np.float64), model.field_displacements.astype(np.float64)
    x = P[:3] + 1e-4
    phi = displacement_field(model, x, sigma=0.03, neighbours=16)
    # the same weighted mean by brute force over all samples, 16 nearest
    d = np.linalg.norm(P[None] - x[:, None], axis=2)
    nn = np.argsort(d, axis=1)[:, :16]
    w = np.exp(-0.5 * (np.take_along_axis(d, nn, 1) / 0.03) ** 2)
    ref = np.einsum("ik,ikc->ic", w, D[nn]) / w.sum(1)[:, None]
    np.testing.assert_allclose(phi, ref, atol=1e-12)
    # far from every sample the fallback takes over
    far = np.array([[10.0, 10.0, 10.0]])
    np.testing.assert_allclose(displacement_field(model, far, fallback=[[1.0, 2.0, 3.0]]), [[1.0, 2.0, 3.0]])


def test_displacement_field_offset_kernel(sample):
    # the samples' offsets are their distances to the standard body; with an
    # offset scale tau the kernel is Gaussian in (space, offset), its
    # neighbours the nearest in that metric (brute force over all samples)
    from gst_filters.transfer.field import displacement_field

    Vs, F = sample.bodies["banana"]
    model = learn_deformation_model(Vs, sample.bodies["pear"][0], F, pairs_of(sample))
    P, D = model.field_points.astype(np.float64), model.field_displacements.astype(np.float64)
    O = model.field_offsets.astype(np.float64)
    assert O.shape == (len(P),)
    np.testing.assert_allclose(O, SurfaceQuery(Vs, F).distance(P), atol=1e-6)
    assert O.min() >= 0 and O.max() > 0.01  # cloth on and off the skin
    x, ox = P[:3] + 1e-4, np.array([0.0, 0.01, 0.05])
    sigma, tau = 0.03, 0.01
    phi = displacement_field(model, x, sigma=sigma, neighbours=16, offsets=ox, offset_scale=tau)
    d2 = ((P[None] - x[:, None]) ** 2).sum(2) + (sigma / tau) ** 2 * (O[None] - ox[:, None]) ** 2
    nn = np.argsort(d2, axis=1)[:, :16]
    w = np.exp(-0.5 * np.take_along_axis(d2, nn, 1) / sigma**2)
    ref = np.einsum("ik,ikc->ic", w, D[nn]) / w.sum(1)[:, None]
    np.testing.assert_allclose(phi, ref, atol=1e-12)
    # the offset changes the answer; scale 0 is space alone
    assert np.abs(phi - displacement_field(model, x, sigma=sigma, neighbours=16)).max() > 1e-4
    np.testing.assert_array_equal(
        displacement_field(model, x, offsets=ox, offset_scale=0.0), displacement_field(model, x)
    )
    with pytest.raises(BadParameterError, match="offset scale needs the offsets"):
        displacement_field(model, x, offset_scale=tau)
    with pytest.raises(BadParameterError, match="2 offsets for 3 points"):
        displacement_field(model, x, offsets=ox[:2], offset_scale=tau)
    with pytest.raises(BadParameterError, match="the offset scale must be a number >= 0"):
        displacement_field(model, x, offsets=ox, offset_scale=-0.01)


def _affine_field_model(offsets=False):
    # samples on one side of x = 0 (random in a box in x <= 0), displacements an
    # affine function of the place (and of the offset)
    from types import SimpleNamespace

    rng = np.random.default_rng(5)
    P = rng.uniform([-0.1, -0.05, -0.05], [0.0, 0.05, 0.05], (1500, 3))
    O = rng.uniform(0.0, 0.02, len(P))
    A = np.array([[0.3, -0.1, 0.05], [0.2, 0.1, 0.0], [-0.15, 0.05, 0.2]])
    t = np.array([0.01, -0.02, 0.005])
    c = np.array([0.5, -1.0, 0.25]) if offsets else np.zeros(3)
    D = P @ A.T + t + O[:, None] * c
    model = SimpleNamespace(
        field_points=P.astype(np.float32),
        field_displacements=D.astype(np.float32),
        field_offsets=O.astype(np.float32),
        source="affine",
    )
    truth = lambda x, o=0.0: x @ A.T + t + np.asarray(o).reshape(-1, 1) * c  # noqa: E731
    return model, truth


def test_displacement_field_local_linear_follows_an_affine_trend():
    from gst_filters.transfer.field import displacement_field

    model, truth = _affine_field_model()
    P, D = model.field_points.astype(np.float64), model.field_displacements.astype(np.float64)
    # at the edge of the samples and beyond it the kernel mean is biased
    # towards the samples' side; the local-linear fit follows the trend
    x = np.array([[0.0, 0.0, 0.0], [0.02, -0.01, 0.03], [-0.05, 0.02, 0.04]])
    mean = displacement_field(model, x)
    ll = displacement_field(model, x, slope_ridge=1e-9)
    err_mean = np.abs(mean - truth(x)).max(axis=1)
    err_ll = np.abs(ll - truth(x)).max(axis=1)
    assert err_mean[:2].min() > 2e-3 and err_ll.max() < 1e-5  # float32 samples
    # the fit by brute force: weighted least squares over the 64 nearest,
    # ridge R * sum(w) on the slopes in units of sigma
    sigma, R = 0.03, 0.1
    got = displacement_field(model, x, slope_ridge=R)
    for i in range(len(x)):
        d = np.linalg.norm(P - x[i], axis=1)
        nn = np.argsort(d)[:64]
        w = np.exp(-0.5 * (d[nn] / sigma) ** 2)
        X = np.c_[np.ones(64), (P[nn] - x[i]) / sigma]
        M = X.T @ (w[:, None] * X) + np.diag([0.0, 1.0, 1.0, 1.0]) * R * w.sum()
        ref = np.linalg.solve(M, X.T @ (w[:, None] * D[nn]))[0]
        np.testing.assert_allclose(got[i], ref, atol=1e-12)
    # a heavy ridge is the kernel mean; 0 is the kernel mean itself (the same bytes)
    np.testing.assert_allclose(displacement_field(model, x, slope_ridge=1e9), mean, atol=1e-9)
    assert displacement_field(model, x, slope_ridge=0.0).tobytes() == mean.tobytes()
    # samples all in one plane (a garment's surface) and far points: finite,
    # and the fallback takes over where no sample is near
    flat = type(model)(**{**vars(model), "field_points": np.c_[P[:, :2], np.zeros(len(P))].astype(np.float32)})
    assert np.isfinite(displacement_field(flat, x, slope_ridge=1e-3)).all()
    far = np.array([[10.0, 10.0, 10.0]])
    np.testing.assert_allclose(
        displacement_field(model, far, fallback=[[1.0, 2.0, 3.0]], slope_ridge=0.1), [[1.0, 2.0, 3.0]]
    )
    assert displacement_field(model, far, slope_ridge=0.1).tolist() == [[0.0, 0.0, 0.0]]
    for bad in (-0.1, float("nan"), "x"):
        with pytest.raises(BadParameterError, match="transfer setting 'field_slope_ridge'"):
            TransferParams(field_slope_ridge=bad)
        with pytest.raises(BadParameterError, match="the slope ridge must be a number >= 0"):
            displacement_field(model, x, slope_ridge=bad)


def test_displacement_field_local_linear_in_the_offset():
    # with an offset scale the fit is affine in (place, offset) too: a new
    # garment hanging farther off the skin than every sample gets the
    # trend's value, the kernel mean that of the samples' offsets
    from gst_filters.transfer.field import displacement_field

    model, truth = _affine_field_model(offsets=True)
    x = np.array([[-0.05, 0.0, 0.0], [-0.02, 0.04, 0.01]])
    o = np.array([0.04, 0.03])
    kw = dict(offsets=o, offset_scale=0.01)
    err_mean = np.abs(displacement_field(model, x, **kw) - truth(x, o)).max()
    err_ll = np.abs(displacement_field(model, x, slope_ridge=1e-9, **kw) - truth(x, o)).max()
    assert err_mean > 5e-3 and err_ll < 1e-5


def test_displacement_field_in_blocks_is_the_one_pass_field(monkeypatch):
    # the field is computed block by block of points (its memory); each
    # point's value depends on its own neighbours only, so blocks of 7 points
    # give the same bytes as one pass, with every weight and the fallback
    import gst_filters.transfer.field as T

    model, _ = _affine_field_model(offsets=True)
    model.field_counts = np.array([900, 600])
    rng = np.random.default_rng(3)
    x = rng.uniform([-0.12, -0.06, -0.06], [0.02, 0.06, 0.06], (50, 3))
    kw = dict(
        offsets=rng.uniform(0.0, 0.03, len(x)),
        offset_scale=0.01,
        fallback=rng.normal(size=(len(x), 3)),
        sample_weights=rng.uniform(0.5, 1.0, 1500),
        style_weights=rng.uniform(0.1, 1.0, (len(x), 2)),
        mirror=True,
        neighbours=16,
    )
    for ridge in (0.0, 0.1):
        monkeypatch.setattr(T, "_FIELD_BLOCK", 8192)
        whole = T.displacement_field(model, x, slope_ridge=ridge, **kw)
        monkeypatch.setattr(T, "_FIELD_BLOCK", 7)
        blocks = T.displacement_field(model, x, slope_ridge=ridge, **kw)
        assert blocks.tobytes() == whole.tobytes()
        # (not a field that ignores its inputs: the style weights change it)
        swapped = {**kw, "style_weights": kw["style_weights"][:, ::-1]}
        other = T.displacement_field(model, x, slope_ridge=ridge, **swapped)
        assert np.abs(other - whole).max() > 1e-6
    assert T.displacement_field(
        model, x[:0], **{**kw, "offsets": kw["offsets"][:0], "fallback": None, "style_weights": None}
    ).shape == (0, 3)


def test_field_offset_scale_in_the_transfer_and_old_model_files(sample, tmp_path):
    from gst_filters.transfer.field import displacement_field

    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    model = learn_deformation_model(Vs, Vt, F, pairs_of(sample))
    Vg, Fg = new_garment()
    gt = GarmentTransfer(Vs, F, Vg, Fg)
    np.testing.assert_allclose(gt.offsets(), SurfaceQuery(Vs, F).distance(Vg))
    assert gt.offsets() is gt.offsets()  # measured once
    # (every style alike here: the style weights have their own test)
    # the default is P0.field_offset_scale; 0 is the field of space alone
    r0 = gt.to_body(Vt, model=model, mode="field", resolve_collisions=False, field_style_scale=0)
    r1 = gt.to_body(
        Vt,
        model=model,
        mode="field",
        resolve_collisions=False,
        field_offset_scale=P0.field_offset_scale,
        field_style_scale=0,
    )
    assert P0.field_offset_scale > 0 and r0.V.tobytes() == r1.V.tobytes()
    plain = gt.to_body(
        Vt, model=model, mode="field", resolve_collisions=False, field_offset_scale=0, field_style_scale=0
    )
    j = gt.vertex_to_body
    assert gt.mirror_ok(Vt, P0)  # the synthetic bodies are mirror-symmetric: the mirror is on
    phi = displacement_field(
        model,
        Vg,
        fallback=face_centroids(Vt, F)[j] - face_centroids(Vs, F)[j],
        slope_ridge=P0.field_slope_ridge,
        mirror=True,
    )
    np.testing.assert_allclose(
        plain.V,
        gt.solver_for(gt.field_anchor(P0)).solve(np.broadcast_to(np.eye(3), (len(Fg), 3, 3)), Vg + phi),
        atol=1e-12,
    )
    assert np.abs(plain.V - r0.V).max() > 1e-5
    for bad in (-0.01, float("nan"), float("inf"), "x"):
        with pytest.raises(BadParameterError, match="transfer setting 'field_offset_scale'"):
            gt.to_body(Vt, model=model, mode="field", field_offset_scale=bad)
    # the slope ridge (default P0.field_slope_ridge > 0, the local-linear
    # field): 0 is the kernel mean, fed to the same solve
    assert P0.field_slope_ridge > 0
    assert (
        gt.to_body(
            Vt,
            model=model,
            mode="field",
            resolve_collisions=False,
            field_slope_ridge=P0.field_slope_ridge,
            field_style_scale=0,
        ).V.tobytes()
        == r0.V.tobytes()
    )
    km = gt.to_body(Vt, model=model, mode="field", resolve_collisions=False, field_slope_ridge=0, field_style_scale=0)
    phi = displacement_field(
        model,
        Vg,
        fallback=face_centroids(Vt, F)[j] - face_centroids(Vs, F)[j],
        offsets=gt.offsets(),
        offset_scale=P0.field_offset_scale,
        mirror=True,
    )
    np.testing.assert_allclose(
        km.V,
        gt.solver_for(gt.field_anchor(P0)).solve(np.broadcast_to(np.eye(3), (len(Fg), 3, 3)), Vg + phi),
        atol=1e-12,
    )
    assert np.abs(km.V - r0.V).max() > 1e-5
    with pytest.raises(BadParameterError, match="transfer setting 'field_slope_ridge' must be >= 0"):
        gt.to_body(Vt, model=model, mode="field", field_slope_ridge=-1)
    # a model file keeps the offsets; a file of another format version is
    # refused with the way out
    save_model(model, tmp_path / "m.npz")
    back = load_model(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.field_offsets, model.field_offsets)
    with np.load(tmp_path / "m.npz") as z:
        old = {k: z[k] for k in z.files if k != "field_offsets"}
    for ver in (1, 2, 6):
        old["format_version"] = np.array(ver, dtype=np.int32)
        np.savez_compressed(tmp_path / f"v{ver}.npz", **old)
        with pytest.raises(
            BadModelError,
            match=f"model format version {ver}; this program reads version {MODEL_VERSION}: learn the model again",
        ):
            load_model(tmp_path / f"v{ver}.npz")


def test_field_style_weights(sample, tmp_path):
    # each training style's likeness to the new garment around each vertex:
    # the capped miss c_i(p) = min(1, d^2 / sigma^2) to the style's nearest
    # sample (place and scaled offset) at the garment's likeness points,
    # averaged over those within the radius (Gaussian, sd R / 2), then
    # exp(-(D_i - min D) / h); recomputed here by brute force
    from gst_filters.transfer.field import displacement_field
    from gst_filters.transfer.learn import field_sample_indices

    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    model = learn_deformation_model(Vs, Vt, F, pairs_of(sample))
    k = len(model.style_names)
    assert model.field_counts.shape == (k,) and int(model.field_counts.sum()) == len(model.field_points)
    Vg, Fg = new_garment()
    gt = GarmentTransfer(Vs, F, Vg, Fg)
    kap = P0.field_sigma / P0.field_offset_scale
    sub = field_sample_indices(Vg, Fg, cell=P0.field_likeness_cell)
    Pq = np.c_[Vg[sub], kap * gt.offsets()[sub]]
    S = np.c_[model.field_points.astype(np.float64), kap * model.field_offsets.astype(np.float64)]
    style = np.repeat(np.arange(k), model.field_counts)
    d2 = ((Pq[:, None, :] - S[None, :, :]) ** 2).sum(axis=2)
    C = np.stack([np.minimum(1.0, d2[:, style == i].min(axis=1) / P0.field_sigma**2) for i in range(k)], axis=1)
    nearest = ((Vg[:, None, :] - Vg[sub][None, :, :]) ** 2).sum(axis=2).argmin(axis=1)
    for h, R in ((P0.field_style_scale, P0.field_style_radius), (0.1, 0.05), (0.05, 0.0)):
        w = gt.style_weights(
            model, P0.replace(field_style_scale=h, field_style_radius=R, field_looseness_scale=0.0)
        )  # (the likeness in looseness off: its own test)
        assert w.shape == (len(Vg), k)
        if R > 0:
            dd = np.sqrt(((Vg[sub][:, None, :] - Vg[sub][None, :, :]) ** 2).sum(axis=2))
            G = np.where(dd <= R, np.exp(-0.5 * (dd / (0.5 * R)) ** 2), 0.0)
            D = (G @ C) / G.sum(axis=1, keepdims=True)
            want = np.exp(-(D - D.min(axis=1, keepdims=True)) / h)[nearest]
        else:
            D = C.mean(axis=0)
            want = np.broadcast_to(np.exp(-(D - D.min()) / h), (len(Vg), k))
        np.testing.assert_allclose(w, want, rtol=1e-9, atol=1e-12)
        assert np.allclose(w.max(axis=1), 1.0)
    # one likeness per style at radius 0; around each vertex otherwise
    assert (
        np.ptp(
            gt.style_weights(
                model, P0.replace(field_style_scale=0.05, field_style_radius=0.0, field_looseness_scale=0.0)
            ),
            axis=0,
        ).max()
        == 0.0
    )
    assert (
        np.ptp(
            gt.style_weights(
                model, P0.replace(field_style_scale=0.05, field_style_radius=0.05, field_looseness_scale=0.0)
            ),
            axis=0,
        ).max()
        > 1e-3
    )
    assert (
        np.ptp(gt.style_weights(model, P0.replace(field_style_scale=0.05, field_style_radius=0.0)), axis=0).max() == 0.0
    )
    assert gt.style_weights(model, P0.replace(field_style_scale=0)) is None
    for bad in (-0.1, float("nan"), "x"):
        with pytest.raises(BadParameterError, match="transfer setting 'field_style_radius'"):
            gt.to_body(Vt, model=model, mode="field", field_style_radius=bad)
    # the transfer: the field with those weights (and the mirror), fed to the solve
    r = gt.to_body(Vt, model=model, mode="field", resolve_collisions=False)
    assert r.stats["field_mirrored"] is True
    j = gt.vertex_to_body
    phi = displacement_field(
        model,
        Vg,
        fallback=face_centroids(Vt, F)[j] - face_centroids(Vs, F)[j],
        offsets=gt.offsets(),
        offset_scale=P0.field_offset_scale,
        slope_ridge=P0.field_slope_ridge,
        style_weights=gt.style_weights(model, P0),
        mirror=True,
    )
    np.testing.assert_allclose(
        r.V, gt.solver_for(gt.field_anchor(P0)).solve(np.broadcast_to(np.eye(3), (len(Fg), 3, 3)), Vg + phi), atol=1e-12
    )
    # (on these synthetic styles the likeness in looseness leaves the likest
    # style nearly alone, so the radius is measured without it)
    r0 = gt.to_body(Vt, model=model, mode="field", resolve_collisions=False, field_looseness_scale=0)
    one = gt.to_body(
        Vt, model=model, mode="field", resolve_collisions=False, field_style_radius=0, field_looseness_scale=0
    )
    assert np.abs(one.V - r0.V).max() > 1e-7
    alike = gt.to_body(Vt, model=model, mode="field", resolve_collisions=False, field_style_scale=0)
    assert np.abs(alike.V - r.V).max() > 1e-6
    for bad in (-0.5, float("nan"), "x"):
        with pytest.raises(BadParameterError, match="transfer setting 'field_style_scale'"):
            gt.to_body(Vt, model=model, mode="field", field_style_scale=bad)
    # the counts survive the file; wrong counts are refused by name
    save_model(model, tmp_path / "m.npz")
    back = load_model(tmp_path / "m.npz")
    assert back.field_counts.tolist() == model.field_counts.tolist()
    assert (
        GarmentTransfer(Vs, F, Vg, Fg).to_body(Vt, model=back, mode="field", resolve_collisions=False).V.tobytes()
        == r.V.tobytes()
    )
    with np.load(tmp_path / "m.npz") as zf:
        data = {key: zf[key] for key in zf.files}
    for bad in (model.field_counts[:-1], model.field_counts + 1):
        np.savez_compressed(tmp_path / "bad.npz", **{**data, "field_counts": bad})
        with pytest.raises(BadModelError, match="field_counts (do not give the|has shape)"):
            load_model(tmp_path / "bad.npz")
    np.savez_compressed(tmp_path / "none.npz", **{key: v for key, v in data.items() if key != "field_counts"})
    with pytest.raises(BadModelError, match="lacks field_counts"):
        load_model(tmp_path / "none.npz")


def test_displacement_field_sample_weights():
    # two styles at the same places with different displacements: weights
    # that keep one style give its field; bad weights are refused
    from types import SimpleNamespace

    from gst_filters.transfer.field import displacement_field

    rng = np.random.default_rng(2)
    P = rng.uniform(-0.05, 0.05, (400, 3))
    pts = np.r_[P, P]
    D = np.r_[np.tile([0.01, 0.0, 0.0], (400, 1)), np.tile([0.0, 0.02, 0.0], (400, 1))]
    model = SimpleNamespace(
        field_points=pts.astype(np.float32),
        field_displacements=D.astype(np.float32),
        field_offsets=np.zeros(800, np.float32),
        source="two",
    )
    x = np.zeros((2, 3))
    sw = np.r_[np.zeros(400), np.ones(400)]
    for ridge in (0.0, 0.1):
        np.testing.assert_allclose(
            displacement_field(model, x, sample_weights=sw, slope_ridge=ridge, neighbours=200),
            [[0.0, 0.02, 0.0]] * 2,
            atol=1e-7,
        )
    both = displacement_field(model, x, neighbours=200)
    np.testing.assert_allclose(both, [[0.005, 0.01, 0.0]] * 2, atol=1e-7)
    np.testing.assert_array_equal(displacement_field(model, x, sample_weights=np.ones(800), neighbours=200), both)
    for bad in (np.ones(3), -np.ones(800), np.full(800, np.nan)):
        with pytest.raises(BadParameterError, match="sample weights must be 800 numbers >= 0"):
            displacement_field(model, x, sample_weights=bad)
    # per point and style: each point takes the style its row keeps
    with pytest.raises(BadParameterError, match="style weights need a model with the samples' count per style"):
        displacement_field(model, x, style_weights=np.ones((2, 2)))
    model.field_counts = np.array([400, 400])
    got = displacement_field(model, x, style_weights=np.array([[1.0, 0.0], [0.0, 1.0]]), neighbours=200)
    np.testing.assert_allclose(got, [[0.01, 0.0, 0.0], [0.0, 0.02, 0.0]], atol=1e-7)
    np.testing.assert_array_equal(displacement_field(model, x, style_weights=np.ones((2, 2)), neighbours=200), both)
    for bad in (np.ones((2, 3)), np.ones((3, 2)), -np.ones((2, 2)), np.full((2, 2), np.inf)):
        with pytest.raises(BadParameterError, match=r"style weights must be \(2, 2\) numbers >= 0"):
            displacement_field(model, x, style_weights=bad)


def test_displacement_field_mirror():
    # the mirror adds every sample's image about x = 0 (x of the point and of
    # the displacement negated): the same as a model that holds both
    from types import SimpleNamespace

    from gst_filters.transfer.field import displacement_field

    rng = np.random.default_rng(5)
    P = rng.uniform(-0.1, 0.1, (300, 3)) + [0.05, 0.0, 0.0]
    D = rng.normal(scale=0.01, size=(300, 3))
    O = rng.uniform(0.0, 0.03, 300)
    model = SimpleNamespace(
        field_points=P, field_displacements=D, field_offsets=O, source="m", field_counts=np.array([100, 200])
    )
    f = np.array([-1.0, 1.0, 1.0])
    both = SimpleNamespace(
        field_points=np.r_[P, P * f],
        field_displacements=np.r_[D, D * f],
        field_offsets=np.r_[O, O],
        source="b",
        field_counts=np.array([100, 200, 100, 200]),
    )
    x = rng.uniform(-0.1, 0.1, (50, 3))
    ox = rng.uniform(0.0, 0.03, 50)
    sw = rng.uniform(0.1, 1.0, (50, 2))
    for kw in ({}, {"offsets": ox, "offset_scale": 0.01}, {"slope_ridge": 0.1, "offsets": ox, "offset_scale": 0.01}):
        np.testing.assert_allclose(
            displacement_field(model, x, mirror=True, **kw), displacement_field(both, x, **kw), atol=1e-12
        )
        np.testing.assert_allclose(
            displacement_field(model, x, mirror=True, style_weights=sw, **kw),
            displacement_field(both, x, style_weights=np.c_[sw, sw], **kw),
            atol=1e-12,
        )
    # a field of mirrored points is the mirror of the field
    np.testing.assert_allclose(
        displacement_field(model, x * f, mirror=True), displacement_field(model, x, mirror=True) * f, atol=1e-12
    )
    assert np.abs(displacement_field(model, x, mirror=True) - displacement_field(model, x)).max() > 1e-4
    assert TransferParams(field_mirror=False).field_mirror is False
    for bad in ("maybe", 2, None, "0"):
        with pytest.raises(BadParameterError, match="transfer setting 'field_mirror'"):
            TransferParams(field_mirror=bad)


def test_mirror_symmetric_bodies(sample):
    from gst_filters.transfer.field import mirror_symmetric

    Vb, Fb = sphere()
    tol = P0.field_mirror_tolerance
    assert mirror_symmetric(Vb, Fb, tolerance=tol)
    assert not mirror_symmetric(Vb + [0.01, 0.0, 0.0], Fb, tolerance=tol)  # 1 cm off the plane x = 0
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    gt = GarmentTransfer(Vs, F, *new_garment())
    assert gt.mirror_ok(Vt, P0) and gt.mirror_ok(Vt, P0)  # (the second from the kept answer)
    assert not gt.mirror_ok(Vt + [0.004, 0.0, 0.0], P0)


def test_translation_pinned_per_component(sample):
    """Each component's area-weighted centroid moves by the area-weighted
    mean body displacement under it, exactly (summed normal equations)."""
    Vs, F = sample.bodies["banana"]
    Vt, _ = sample.bodies["pear"]
    st = random_style(np.random.default_rng(1), "a")
    st.z_lo, st.z_hi = 0.5, 0.8
    VA, FA = garment_mesh(st, "banana", n_around=24, n_rows=8)
    st.z_lo, st.z_hi = 1.0, 1.3
    VB, FB = garment_mesh(st, "banana", n_around=20, n_rows=7)
    Vg = np.vstack([VA, VB])
    Fg = np.vstack([FA, FB + len(VA)])
    gt = GarmentTransfer(Vs, F, Vg, Fg)
    r = gt.to_body(Vt, mode="body", resolve_collisions=False)
    m = gt.solver.mass
    disp = (face_centroids(Vt, F) - face_centroids(Vs, F))[gt.vertex_to_body]
    for sel in (slice(0, len(VA)), slice(len(VA), None)):
        got = (m[sel, None] * (r.V[sel] - Vg[sel])).sum(0) / m[sel].sum()
        want = (m[sel, None] * disp[sel]).sum(0) / m[sel].sum()
        np.testing.assert_allclose(got, want, atol=1e-9)


TUBE_NA, TUBE_NZ, TUBE_Z = 64, 30, (-0.06, 0.3)
TUBE_DZ = (TUBE_Z[1] - TUBE_Z[0]) / (TUBE_NZ - 1)  # row spacing


def wavy_tube():
    """A wavy tube around the sphere's equator, half of every fold inside."""
    n_a, n_z = TUBE_NA, TUBE_NZ
    ph = 2 * np.pi * np.arange(n_a) / n_a
    z = np.linspace(*TUBE_Z, n_z)
    Z, P = np.meshgrid(z, ph, indexing="ij")
    rho = 0.19 + 0.03 * np.sin(6 * P)
    Vg = np.stack([rho * np.cos(P), rho * np.sin(P), Z], -1).reshape(-1, 3)
    idx = np.arange(n_z * n_a).reshape(n_z, n_a)
    nxt = np.roll(idx, -1, axis=1)
    Fg = np.concatenate(
        [
            np.stack([idx[:-1], nxt[:-1], nxt[1:]], -1).reshape(-1, 3),
            np.stack([idx[:-1], nxt[1:], idx[1:]], -1).reshape(-1, 3),
        ]
    )
    return Vg, Fg


def test_penetration_resolution_leaves_nothing_inside_a_sphere():
    Vb, Fb = sphere()
    Vg, Fg = wavy_tube()
    q = SurfaceQuery(Vb, Fb)
    before = q.signed_distance(Vg)
    assert (before < -0.005).sum() > 100
    V, sd_r, info = resolve_penetration(Vg, Fg, q, clearance=0.003)
    sd = q.signed_distance(V)
    np.testing.assert_allclose(sd_r, sd, atol=1e-7)
    assert not q.inside(V).any()
    assert sd.min() >= 0.0
    assert info["moved"] > 0
    # rows beyond the reach of the push (spread = 4 rings) above the contact
    # stay where they were
    contact_top = Vg[before < 0.003, 2].max()
    far = Vg[:, 2] > contact_top + 5 * TUBE_DZ
    assert far.sum() >= 5 * TUBE_NA
    np.testing.assert_allclose(V[far], Vg[far], atol=1e-12)


def test_solver_reused_across_bodies(sample):
    Vs, F = sample.bodies["banana"]
    Vt, _ = sample.bodies["pear"]
    Vg, Fg = new_garment()
    gt = GarmentTransfer(Vs, F, Vg, Fg)
    lu = gt.solver.factor  # (factorised on first use)
    a = gt.to_body(Vt, mode="body")
    b = gt.to_body(Vs, mode="body", resolve_collisions=False)
    assert gt.solver.factor is lu
    np.testing.assert_allclose(a.V, transfer_garment(Vs, Vt, F, Vg, Fg, mode="body").V, atol=1e-12)
    np.testing.assert_allclose(b.V, Vg, atol=1e-9)  # body onto itself: Q = I, anchors = v


def test_transfer_errors(sample):
    Vs, F = sample.bodies["banana"]
    Vt, _ = sample.bodies["pear"]
    model = learn_deformation_model(Vs, Vt, F, pairs_of(sample))
    Vg, Fg = new_garment()
    with pytest.raises(BadModelError, match="learned on another target body"):
        transfer_garment(Vs, Vt * 1.02, F, Vg, Fg, model=model)
    with pytest.raises(BadParameterError, match="mode 'mean' needs a deformation model"):
        transfer_garment(Vs, Vt, F, Vg, Fg, mode="mean")
    with pytest.raises(BadParameterError, match="transfer setting 'mode' expects one of 'mean', 'predicted', 'body'"):
        transfer_garment(Vs, Vt, F, Vg, Fg, model=model, mode="avg")
    r = transfer_garment(Vs, Vt, F, Vg, Fg, model=model, mode="predicted")
    assert r.beta is not None and r.beta.shape == (model.n_components,)
    assert r.stats["inside_1mm"] == 0


def test_field_looseness_likeness(sample):
    # each style's likeness in looseness: exp(-d^2 / (2 s^2)), d^2 the mean
    # over the height bands where both have cloth of the squared difference
    # of the cloth's mean distance off the body, in units of the styles'
    # spread there (the looseness features of mode predicted); recomputed
    # here band by band, and the field's weights are times it
    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    model = learn_deformation_model(Vs, Vt, F, pairs_of(sample))
    k = len(model.style_names)
    Vg, Fg = new_garment()
    gt = GarmentTransfer(Vs, F, Vg, Fg)
    L = np.asarray(model.train_features, dtype=np.float64)[:, : model.train_features.shape[1] // 2]
    g = gt.features(model)[: L.shape[1]]
    want = np.ones(k)
    for i in range(k):
        terms = []
        for j in range(L.shape[1]):
            there = L[:, j] > 0
            if L[i, j] > 0 and g[j] > 0 and there.sum() > 1 and L[there, j].std() > 0:
                terms.append(((L[i, j] - g[j]) / L[there, j].std()) ** 2)
        if terms:
            want[i] = np.exp(-0.5 * np.mean(terms) / 0.7**2)
    got = gt.looseness_likeness(model, 0.7)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert got.min() < 0.99 and got.max() <= 1.0  # the styles differ in looseness
    np.testing.assert_array_equal(gt.looseness_likeness(model, 0), np.ones(k))
    # a style of the garment's own looseness is like it
    feats = np.array(model.train_features, dtype=np.float64)
    feats[0] = gt.features(model)
    twin = dataclasses.replace(model, train_features=feats.astype(np.float32))
    assert gt.looseness_likeness(twin, 0.7)[0] == pytest.approx(1.0, abs=1e-6)
    # the field's weights: the place likeness times it, each row's largest 1
    for R in (0.0, 0.05):
        w0 = gt.style_weights(
            model, P0.replace(field_style_scale=0.05, field_style_radius=R, field_looseness_scale=0.0)
        )
        w = gt.style_weights(model, P0.replace(field_style_scale=0.05, field_style_radius=R, field_looseness_scale=0.7))
        u = w0 * got[None, :]
        np.testing.assert_allclose(w, u / u.max(axis=1, keepdims=True), rtol=1e-12)
        assert np.allclose(w.max(axis=1), 1.0)
    assert (
        gt.style_weights(model, P0).tobytes()
        == gt.style_weights(model, P0.replace(field_looseness_scale=P0.field_looseness_scale)).tobytes()
    )
    # a scale so small that every product underflows: the weights are taken
    # in the exponent, the likest style in looseness weighs 1 everywhere
    tiny = gt.looseness_likeness(model, 1e-4)
    assert tiny.max() == 0.0
    for R in (0.0, 0.05):
        w = gt.style_weights(
            model, P0.replace(field_style_scale=0.05, field_style_radius=R, field_looseness_scale=1e-4)
        )
        assert np.isfinite(w).all() and np.allclose(w.max(axis=1), 1.0)
        log_like = looseness_log(model.train_features, gt.features(model), 1e-4)
        assert (w[:, np.argmax(log_like)] == 1.0).all()
    # the transfer with it differs from the one without, and takes its value
    a = gt.to_body(Vt, model=model, mode="field", resolve_collisions=False, field_looseness_scale=0.0, field_tune=False)
    b = gt.to_body(Vt, model=model, mode="field", resolve_collisions=False, field_looseness_scale=0.3, field_tune=False)
    assert np.abs(a.V - b.V).max() > 1e-5
    for bad in (-0.1, float("nan"), "x"):
        with pytest.raises(BadParameterError, match="transfer setting 'field_looseness_scale'"):
            gt.to_body(Vt, model=model, mode="field", field_looseness_scale=bad)


def test_field_neighbours(sample):
    # the kernel's neighbour count: the default's bytes at P0.field_neighbours,
    # another field at another count (not a cached one), bad values refused
    from gst_filters.transfer.field import displacement_field

    Vs, F = sample.bodies["banana"]
    Vt = sample.bodies["pear"][0]
    model = learn_deformation_model(Vs, Vt, F, pairs_of(sample))
    Vg, Fg = new_garment()
    gt = GarmentTransfer(Vs, F, Vg, Fg)
    kw = dict(model=model, mode="field", resolve_collisions=False, field_tune=False)
    a = gt.to_body(Vt, **kw)
    b = gt.to_body(Vt, field_neighbours=P0.field_neighbours, **kw)
    c = gt.to_body(Vt, field_neighbours=4, **kw)  # after the default's, on the same object
    d = GarmentTransfer(Vs, F, Vg, Fg).to_body(Vt, field_neighbours=4, **kw)
    assert a.V.tobytes() == b.V.tobytes()
    assert c.V.tobytes() == d.V.tobytes() and np.abs(c.V - a.V).max() > 1e-5
    # the field itself: the kernel fitted from 4 samples differs from 64
    f4 = displacement_field(model, Vg, neighbours=4)
    f64 = displacement_field(model, Vg, neighbours=P0.field_neighbours)
    assert np.abs(f4 - f64).max() > 1e-5
    for bad in (0, -3, 2.5, "x", True, float("nan")):
        with pytest.raises(BadParameterError, match="transfer setting 'field_neighbours'"):
            gt.to_body(Vt, field_neighbours=bad, **kw)
    assert gt.to_body(Vt, field_neighbours=4.0, **kw).V.tobytes() == c.V.tobytes()


def test_filter_apply_garment_style_transfer(sample, tmp_path):
    Vs, F = sample.bodies["banana"]
    Vt, _ = sample.bodies["pear"]
    save_model(learn_deformation_model(Vs, Vt, F, pairs_of(sample)), tmp_path / "m.npz")
    Vg, Fg = new_garment()
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vs, face_matrix=F), "banana")
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vt, face_matrix=F), "pear")
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=Vg, face_matrix=Fg), "dress")
    with pytest.raises(BadParameterError, match="mode 'field' needs parameter 'model_file'"):
        gst_filters.apply_filter(ms, "apply_garment_style_transfer")
    out = gst_filters.apply_filter(ms, "apply_garment_style_transfer", model_file=str(tmp_path / "m.npz"), mode="mean")
    assert out["label"] == "dress_transferred" and ms.mesh(out["layer"]).label() == "dress_transferred"
    assert out["stats"]["inside_0mm"] == 0
    m = ms.mesh(out["layer"])
    r = m.vertex_scalar_array()
    assert r.shape == (len(Vg),) and r.max() <= 1.0
    np.testing.assert_allclose(m.vertex_custom_scalar_attribute_array("fold_curvature"), r)
    assert out["r_ab"] == pytest.approx(m.vertex_custom_scalar_attribute_array("fold_curvature_diff").mean())
    model = load_model(tmp_path / "m.npz")
    ref = transfer_garment(Vs, Vt, F, Vg, Fg, model=model, mode="mean")
    np.testing.assert_allclose(m.vertex_matrix(), ref.V, atol=1e-12)
    # mode field with its anchor length (FieldAnchorLength) and its offset
    # scale (FieldOffsetScale; 0: space alone): the kernel's result; a bad
    # value is refused by name and adds no layer
    for key, label, good, bad in (
        ("field_anchor_length", "FieldAnchorLength", 0.015, 0.0),
        ("field_anchor_loose", "FieldAnchorLengthLoose", 0.015, -0.01),
        ("clearance", "Clearance", 0.002, 0.2),
    ):
        out = gst_filters.apply_filter(
            ms,
            "apply_garment_style_transfer",
            model_file=str(tmp_path / "m.npz"),
            mode="field",
            garment=2,
            **{key: good},
        )
        ref = GarmentTransfer(Vs, F, Vg, Fg).to_body(Vt, model=model, mode="field", **{key: good})
        np.testing.assert_allclose(ms.mesh(out["layer"]).vertex_matrix(), ref.V, atol=1e-12)
        n = ms.mesh_number()
        with pytest.raises(BadParameterError, match=label):
            gst_filters.apply_filter(
                ms,
                "apply_garment_style_transfer",
                model_file=str(tmp_path / "m.npz"),
                mode="field",
                garment=2,
                **{key: bad},
            )
        assert ms.mesh_number() == n
    # the research settings are not the filter's: refused by name
    for key in (
        "field_offset_scale",
        "field_slope_ridge",
        "field_style_scale",
        "field_neighbours",
        "field_mirror",
        "anchor_length",
    ):
        with pytest.raises(BadParameterError, match=f"has no parameter '{key}'"):
            gst_filters.apply_filter(ms, "apply_garment_style_transfer", model_file=str(tmp_path / "m.npz"), **{key: 1})
    # the default mode is field (the sample projects' too)
    out = gst_filters.apply_filter(ms, "apply_garment_style_transfer", model_file=str(tmp_path / "m.npz"))
    assert out["mode"] == "field"


def test_candidate_grid_is_conservative():
    # every point within delta of the surface, or inside it, is a candidate
    Vb, Fb = sphere()
    q = SurfaceQuery(Vb, Fb)
    rng = np.random.default_rng(3)
    P = rng.uniform(-0.3, 0.3, (20000, 3))
    delta = 0.0041
    cand = q.candidates(P, delta)
    sd = q.signed_distance(P)
    need = sd <= delta
    assert need.sum() > 1000 and (~cand).sum() > 1000
    assert cand[need].all()
    # a shell of points just outside and the deep inside are candidates too
    u = rng.standard_normal((2000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    assert q.candidates(u * (0.2 + 0.9 * delta), delta).all()
    assert q.candidates(u * 0.05, delta).all()


def test_penetration_far_vertices_left_out_exactly(sample):
    # exact_far=False: the same vertices, NaN only where the grid bound says
    # "outside, farther than the contact distance"; the lazy fill of
    # to_body's result equals a full query
    Vb, Fb = sphere()
    q = SurfaceQuery(Vb, Fb)
    Vg, Fg = wavy_tube()
    Va, sda, ia = resolve_penetration(Vg, Fg, q, clearance=0.003)
    Vb_, sdb, ib = resolve_penetration(Vg, Fg, q, clearance=0.003, exact_far=False)
    assert np.array_equal(Va, Vb_) and ia == ib
    far = np.isnan(sdb)
    assert far.sum() > 100 and not np.isnan(sda).any()
    np.testing.assert_array_equal(sda[~far], sdb[~far])
    assert (sda[far] > 0.003).all()

    Vs, F = sample.bodies["banana"]
    Vt, _ = sample.bodies["pear"]
    Vg, Fg = new_garment()
    gt = GarmentTransfer(Vs, F, Vg, Fg)
    body = SurfaceQuery(Vt, F)
    r = gt.to_body(Vt, mode="body", body=body)
    full = body.signed_distance(r.V)
    stats = r.stats
    np.testing.assert_array_equal(r.signed_distance, full)
    assert stats["min_signed_distance"] == float(full.min())
    assert stats["inside_0mm"] == int((full < 0).sum())


def test_field_samples_of_a_fine_garment_are_thinned(sample):
    """A garment with edges under FIELD_SAMPLE_CELL gives one field sample
    per cube of that side (the vertex nearest the cube's centre), so its
    density alone does not fill the field's nearest samples; coarser ones
    keep every vertex."""
    from gst_filters.transfer import learn as dm

    Vs, F = sample.bodies["banana"]
    coarse = pairs_of(sample)
    for _, A, _, FA in coarse:  # the synthetic garments are coarse: untouched
        np.testing.assert_array_equal(dm.field_sample_indices(A, FA), np.arange(len(A)))
    st = random_style(np.random.default_rng(7), "fine")
    A, FA = garment_mesh(st, "banana", n_around=400, n_rows=160)
    E = np.r_[FA[:, [0, 1]], FA[:, [1, 2]], FA[:, [2, 0]]]
    assert np.median(np.linalg.norm(A[E[:, 0]] - A[E[:, 1]], axis=1)) < dm.FIELD_SAMPLE_CELL
    j = dm.field_sample_indices(A, FA)
    assert np.all(np.diff(j) > 0)
    np.testing.assert_array_equal(j, dm.field_sample_indices(A.copy(), FA))
    c = dm.FIELD_SAMPLE_CELL
    key = np.floor(A / c).astype(np.int64)
    cells = {tuple(k) for k in key}
    assert len(j) == len(cells) < len(A) / 2
    assert len({tuple(k) for k in key[j]}) == len(j)  # one per cube
    d = np.linalg.norm(A - (key + 0.5) * c, axis=1)
    best = {}
    for i in range(len(A)):
        kk = tuple(key[i])
        if kk not in best or d[i] < d[best[kk]]:
            best[kk] = i
    np.testing.assert_array_equal(j, np.sort(list(best.values())))
    # in a learned model: the fine style's samples are those vertices,
    # their displacement its own (a translation here)
    t = np.array([0.0, 0.01, -0.02])
    model = learn_deformation_model(Vs, sample.bodies["pear"][0], F, coarse + [("fine", A, A + t, FA)])
    n_coarse = sum(len(p[1]) for p in coarse)
    P, D = model.field_points.astype(np.float64), model.field_displacements.astype(np.float64)
    assert len(P) == n_coarse + len(j)
    np.testing.assert_allclose(P[n_coarse:], A[j], atol=1e-6)
    np.testing.assert_allclose(D[n_coarse:], np.broadcast_to(t, (len(j), 3)), atol=1e-6)
    # the cube side is a parameter; 0 keeps every vertex
    assert len(dm.field_sample_indices(A, FA, cell=2 * c)) < len(j)
    np.testing.assert_array_equal(dm.field_sample_indices(A, FA, cell=0), np.arange(len(A)))


# -- plausibility: a garment in another unit or away from the body -----------
def _box(lo, hi):
    """The 8 corners of the box [lo, hi] (an (8, 3) vertex array)."""
    lo, hi = np.broadcast_to(np.asarray(lo, float), 3), np.broadcast_to(np.asarray(hi, float), 3)
    return np.array([[(hi if b >> k & 1 else lo)[k] for k in range(3)] for b in range(8)])


@pytest.mark.parametrize(
    "lo, hi, message",
    [
        (0, 1000, "its bounding box (1732 m) is 1000 times the standard body's (1.73 m): is it in millimetres?"),
        (0, 100, "its bounding box (173 m) is 100 times the standard body's (1.73 m): is it in centimetres?"),
        (0, 25.4, "its bounding box (44 m) is 25 times the standard body's (1.73 m): is it in another unit?"),
        ((0, 0, 10.8), (1, 1, 11), "9.8 m from the standard body: it must be placed on it"),
        ((-1, 0, 0), (-0.25, 1, 1), "0.25 m from the standard body: it must be placed on it"),
    ],
)
def test_garment_in_another_unit_or_away_from_the_body_is_refused(lo, hi, message):
    from gst_filters.errors import BadMeshError
    from gst_filters.geometry.mesh import check_garment_on_body

    with pytest.raises(BadMeshError) as ei:
        check_garment_on_body(_box(0, 1), _box(lo, hi))
    expected = f"garment: {message}" + (" this tool works in metres" if "?" in message else "")
    assert str(ei.value) == expected


def test_a_garment_on_the_body_passes_up_to_the_limits():
    from gst_filters.geometry.mesh import GARMENT_REACH, GARMENT_SIZE_RATIO, check_garment_on_body

    body = _box(0, 1)
    check_garment_on_body(body, _box(0, 0.999 * GARMENT_SIZE_RATIO))  # 10 times: not a unit
    check_garment_on_body(body, _box((0, 0, 1 + GARMENT_REACH), (1, 1, 1.5)))  # 20 cm off: a train
    check_garment_on_body(body, _box(0.4, 0.6))


def test_the_transfer_refuses_a_millimetre_garment_and_one_away_from_the_body(sample):
    from gst_filters.errors import BadMeshError

    Vs, F = sample.bodies["banana"]
    Vg, Fg = new_garment()
    mm = r"^garment: its bounding box \(\d+ m\) is \d+ times the standard body's \(1.\d+ m\): is it in millimetres"
    with pytest.raises(BadMeshError, match=mm):
        GarmentTransfer(Vs, F, Vg * 1000.0, Fg)
    away = Vg + [0.0, 0.0, Vs[:, 2].max() + 9.8 - Vg[:, 2].min()]
    with pytest.raises(BadMeshError) as ei:
        transfer_garment(Vs, Vs, F, away, Fg, mode="identity")
    assert str(ei.value) == "garment: 9.8 m from the standard body: it must be placed on it"


def test_field_anchor_offsets_are_a_tight_and_a_loose_offset():
    assert TransferParams(field_anchor_offsets=(0.0, 0.02)).field_anchor_offsets == (0.0, 0.02)
    for bad in ((0.02, 0.02), (0.03, 0.01), (0.01,), (0.01, 0.02, 0.03)):
        with pytest.raises(BadParameterError, match="'field_anchor_offsets' must be two offsets, the tight one"):
            TransferParams(field_anchor_offsets=bad)
