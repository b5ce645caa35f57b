import json
import os

import numpy as np
import pymeshlab
import pytest

import gst_filters
from gst_filters.dataset.read import read_dataset
from gst_filters.dataset.synthetic import make_sample
from gst_filters.dataset.training import training_set_from_dataset
from gst_filters.errors import BadDatasetError, BadFileError, BadModelError, BadParameterError
from gst_filters.io.model_file import load_model, save_model
from gst_filters.transfer.learn import (
    build_training_set,
    fit_model,
    learn_deformation_model,
    leave_one_out_models,
)

BODY = (24, 20)
GARMENT = (30, 14)


@pytest.fixture(scope="module")
def sample():
    return make_sample(3, n_styles=6, targets=("pear",), body_res=BODY, garment_res=GARMENT)


def pairs_of(smp, target="pear", names=None):
    names = sorted(smp.styles) if names is None else names
    return [(n, smp.styles[n]["banana"][0], smp.styles[n][target][0], smp.styles[n]["banana"][1]) for n in names]


@pytest.fixture(scope="module")
def training(sample):
    Vs, F = sample.bodies["banana"]
    Vt, _ = sample.bodies["pear"]
    return build_training_set(Vs, Vt, F, pairs_of(sample))


def test_identical_pairs_give_identity_mean(sample):
    Vs, F = sample.bodies["banana"]
    pairs = [(n, A, A, FA) for n, A, _, FA in pairs_of(sample)]
    m = learn_deformation_model(Vs, Vs, F, pairs)
    np.testing.assert_allclose(m.mean.reshape(-1, 3, 3), np.broadcast_to(np.eye(3), (len(F), 3, 3)), atol=1e-6)
    assert m.n_components == 0


def test_gram_pca_matches_svd_of_centred_data(training):
    ts = training
    m = fit_model(ts, variance=1.0)
    k, t = ts.D.shape[:2]
    M = ts.valid & ~m.fallback[None, :]
    L = np.where(M[:, :, None], ts.D - m.mean.astype(np.float64)[None], 0.0).reshape(k, -1)
    U, s, Vt = np.linalg.svd(L, full_matrices=False)
    x = m.n_components
    assert x >= 1
    np.testing.assert_allclose(m.singular_values, s[:x], rtol=1e-4)
    # components equal the right singular vectors up to sign
    dots = np.abs(np.sum(m.components.astype(np.float64) * Vt[:x], axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-4)
    # with all components, each training style is reconstructed (Eq. 13 with the mean)
    for i in range(k):
        Dhat = m.reconstruct(m.train_coefficients[i]).reshape(t, 9)
        np.testing.assert_allclose(Dhat[M[i]], ts.D[i][M[i]], atol=2e-5)


def test_masked_mean_and_fallback(training):
    ts = training
    m = fit_model(ts, min_count=3, components=1)
    cnt = ts.valid.sum(axis=0)
    np.testing.assert_array_equal(m.valid_count, cnt)
    np.testing.assert_array_equal(m.fallback, cnt < 3)
    j = np.flatnonzero(cnt >= 3)[0]
    want = ts.D[ts.valid[:, j], j].mean(axis=0)
    np.testing.assert_allclose(m.mean[j], want, atol=1e-6)
    jf = np.flatnonzero(m.fallback)
    np.testing.assert_allclose(m.mean[jf], ts.body.transforms.Q.reshape(-1, 9)[jf], atol=1e-6)
    assert np.all(m.components.reshape(1, -1, 9)[:, jf] == 0)


def test_component_selection_errors(training):
    m = fit_model(training, variance=0.5)
    evr = np.cumsum(m.explained_variance_ratio)
    assert evr[m.n_components - 1] >= 0.5 - 1e-6
    assert m.n_components == 1 or evr[m.n_components - 2] < 0.5
    with pytest.raises(BadParameterError, match="components = 50 but the 6 training styles give only"):
        fit_model(training, components=50)
    with pytest.raises(BadParameterError, match="either components or variance"):
        fit_model(training, components=1, variance=0.5)
    with pytest.raises(BadParameterError, match="unknown style 'nope'"):
        fit_model(training, exclude="nope")


def test_a_model_that_would_learn_nothing_is_refused(training, sample):
    """min_count above the number of styles, or a coverage threshold no garment
    meets: every body triangle would take the body's own transform."""
    fit_model(training, components=1, min_count=6)
    with pytest.raises(BadParameterError) as ei:
        fit_model(training, components=1, min_count=7)
    assert str(ei.value) == (
        "min_count = 7 but there are 6 training styles: every body triangle would take the body's own transform"
    )
    with pytest.raises(BadParameterError, match="min_count = 6 but there are 5 training styles"):
        fit_model(training, exclude=training.styles[0], min_count=6)
    Vs, F = sample.bodies["banana"]
    Vt, _ = sample.bodies["pear"]
    tiny = build_training_set(Vs, Vt, F, pairs_of(sample), max_distance=1e-9)
    with pytest.raises(BadParameterError) as ei:
        fit_model(tiny, components=1)
    assert str(ei.value) == (
        "no body triangle is valid in 1 or more of the 6 styles (a garment triangle within "
        "max_distance = 1e-09 m): the model would learn nothing"
    )


def test_learn_settings_ranges():
    from gst_filters.transfer.params import LearnParams

    assert LearnParams(max_distance=1e-3).max_distance == 1e-3
    for bad in (0, -1, 0.0):
        with pytest.raises(BadParameterError) as ei:
            LearnParams(max_distance=bad)
        assert str(ei.value) == f"learn setting 'max_distance' must be > 0, got {float(bad)!r}"


def test_leave_one_out(training):
    models = dict(leave_one_out_models(training, components=2))
    assert set(models) == set(training.styles)
    for s, m in models.items():
        assert s not in list(m.style_names) and len(m.style_names) == 5


def test_ridge_recovers_linear_coefficients(training):
    """If beta is an exact linear function of the features, leave-one-out
    picks a small alpha and the prediction reproduces the training beta."""
    from gst_filters.transfer.learn import _ridge_loo

    rng = np.random.default_rng(0)
    X = rng.normal(size=(12, 4))
    B = X @ rng.normal(size=(4, 2)) + 0.3
    W, b, alpha, mu, sd = _ridge_loo(X, B)
    pred = ((X - mu) / sd) @ W + b
    np.testing.assert_allclose(pred, B, atol=1e-2 * np.abs(B).max())


def test_save_load_identical(training, tmp_path):
    m = fit_model(training, components=2)
    p = tmp_path / "m.npz"
    save_model(m, p)
    m2 = load_model(p)
    for k in (
        "mean",
        "components",
        "train_coefficients",
        "ridge_weights",
        "fallback",
        "valid_count",
        "style_names",
        "body_transform",
        "region_edges",
    ):
        a, b = getattr(m, k), getattr(m2, k)
        assert a.dtype == b.dtype and np.array_equal(a, b), k
    assert m2.mean.dtype == np.float32
    assert m2.bodies == m.bodies and m2.params == m.params
    with pytest.raises(BadFileError, match="exists; refusing to overwrite"):
        save_model(m, p)
    save_model(m, p, overwrite=True)


def test_model_on_wrong_body(training, sample):
    m = fit_model(training, components=1)
    Vs, F = sample.bodies["banana"]
    Vt, _ = sample.bodies["pear"]
    m.check_bodies(Vs, F, Vt, F)
    with pytest.raises(BadModelError, match="learned on another target body"):
        m.check_bodies(Vs, F, Vt * 1.01, F)
    with pytest.raises(BadModelError, match="learned on a standard body with 482 vertices"):
        m.check_bodies(Vs[:-1], F[:-2], Vt, F)


def test_a_garment_away_from_the_standard_body_is_refused(training, sample):
    """A garment whose vertices lie, at the median, beyond the model's
    coverage threshold from the standard body (moved from its place) is
    refused in the modes that read a model; mode body reads none."""
    from gst_filters.errors import BadMeshError
    from gst_filters.transfer.garment import GarmentTransfer

    m = fit_model(training, components=1)
    Vs, F = sample.bodies["banana"]
    Vt, _ = sample.bodies["pear"]
    name = sorted(sample.styles)[0]
    Vg, Fg = sample.styles[name]["banana"]
    d = GarmentTransfer(Vs, F, Vg, Fg).offsets()
    assert np.median(d) < m.params["max_distance"]
    for mode in ("mean", "field"):
        assert GarmentTransfer(Vs, F, Vg, Fg).to_body(Vt, model=m, mode=mode).V.shape == Vg.shape
    moved = Vg + [0.25, 0.0, 0.0]  # within reach of the body's box: only the distances tell
    gt = GarmentTransfer(Vs, F, moved, Fg)
    med = np.median(gt.offsets())
    assert med > m.params["max_distance"]
    for mode in ("mean", "field"):
        with pytest.raises(BadMeshError, match=f"median distance of its vertices to the body is {med * 1000:.0f} mm"):
            gt.to_body(Vt, model=m, mode=mode)
    assert gt.to_body(Vt, mode="body").V.shape == Vg.shape


def test_bad_model_files(tmp_path):
    with pytest.raises(BadModelError, match="no such model file"):
        load_model(tmp_path / "none.npz")
    p = tmp_path / "junk.npz"
    p.write_bytes(b"not a zip")
    with pytest.raises(BadModelError, match="not a readable model file"):
        load_model(p)
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(BadModelError, match="not a gst-deformation-model file"):
        load_model(tmp_path / "other.npz")


# -- dataset folder ---------------------------------------------------------
@pytest.fixture(scope="module")
def dataset_dir(sample, tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    sample.write(root)
    return root


def test_dataset_round_trip_and_learning(dataset_dir, sample):
    ds = read_dataset(dataset_dir)
    assert ds.standard_body == "banana" and ds.styles == sorted(sample.styles)
    ts = training_set_from_dataset(ds, "pear")
    assert ts.styles == sorted(sample.styles)
    with pytest.raises(BadDatasetError, match="target body 'banana' is the standard body"):
        training_set_from_dataset(ds, "banana")
    with pytest.raises(BadDatasetError, match="no body 'apple'"):
        training_set_from_dataset(ds, "apple")


def _copy(src, dst):
    import shutil

    shutil.copytree(src, dst)
    return dst


def _edit_manifest(root, fn):
    p = os.path.join(root, "manifest.json")
    with open(p) as fh:
        man = json.load(fh)
    fn(man)
    with open(p, "w") as fh:
        json.dump(man, fh)


def test_dataset_errors(dataset_dir, tmp_path, sample):
    with pytest.raises(BadDatasetError, match="no manifest.json"):
        read_dataset(tmp_path)
    d = _copy(dataset_dir, tmp_path / "a")
    _edit_manifest(d, lambda m: m.update(version=2))
    with pytest.raises(BadDatasetError, match="'version' must be 1, got 2"):
        read_dataset(d)
    d = _copy(dataset_dir, tmp_path / "b")
    _edit_manifest(d, lambda m: m.update(standard_body="hourglass"))
    with pytest.raises(BadDatasetError, match="'standard_body' = 'hourglass' does not name"):
        read_dataset(d)
    d = _copy(dataset_dir, tmp_path / "c")
    os.unlink(os.path.join(d, "garments", "style_01", "pear.ply"))
    with pytest.raises(
        BadDatasetError, match=r"style_01/pear.ply: style 'style_01' on body 'pear': file does not exist"
    ):
        read_dataset(d)
    d = _copy(dataset_dir, tmp_path / "e")
    _edit_manifest(d, lambda m: m["styles"]["style_02"]["garments"].pop("banana"))
    with pytest.raises(BadDatasetError, match="style 'style_02' has no garment on the standard body"):
        read_dataset(d)
    # a body of another topology
    from gst_filters.dataset.synthetic import body_mesh
    from gst_filters.io.mesh import write_mesh

    d = _copy(dataset_dir, tmp_path / "f")
    V, F = body_mesh("pear", n_around=20, n_rings=20)
    write_mesh(os.path.join(d, "bodies", "pear.ply"), V, F, overwrite=True)
    with pytest.raises(BadDatasetError, match=r"bodies/pear.ply: body 'pear' has 402 vertices .* one topology"):
        read_dataset(d)


# -- the filter -------------------------------------------------------------
def test_filter_compute_deformation_model(sample, dataset_dir, tmp_path):
    ms = pymeshlab.MeshSet()
    for name in ("banana", "pear"):
        V, F = sample.bodies[name]
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F), name)
    spec = []
    for s in sorted(sample.styles)[:4]:
        for b in ("banana", "pear"):
            V, F = sample.styles[s][b]
            ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F), f"{s}_{b}")
        spec.append(f"{ms.mesh_number() - 2}:{ms.mesh_number() - 1}")
    out = gst_filters.apply_filter(
        ms,
        "compute_deformation_model",
        model_file=str(tmp_path / "l.npz"),
        garment_layers=", ".join(spec),
        components=2,
    )
    assert out["components"] == 2 and len(out["styles"]) == 4
    m = load_model(tmp_path / "l.npz")
    assert m.n_components == 2
    with pytest.raises(BadParameterError, match="exists; set 'overwrite'"):
        gst_filters.apply_filter(ms, "compute_deformation_model", model_file=str(tmp_path / "l.npz"))
    with pytest.raises(BadParameterError, match="item '2-3' is not"):
        gst_filters.apply_filter(
            ms, "compute_deformation_model", model_file=str(tmp_path / "x.npz"), garment_layers="2-3"
        )
    out = gst_filters.apply_filter(
        ms,
        "compute_deformation_model",
        model_file=str(tmp_path / "d.npz"),
        dataset=str(dataset_dir),
        target_body_name="pear",
    )
    assert len(out["styles"]) == 6
