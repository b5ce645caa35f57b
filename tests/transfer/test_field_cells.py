"""The field fitted at one point per cell, the field of a model with styles
left out (its parent's query structures), the solver at another anchor
length, one point per cube."""

from types import SimpleNamespace

import numpy as np
import pytest

from gst_filters.errors import BadParameterError
from gst_filters.geometry.mesh import cube_representatives
from gst_filters.transfer.field import displacement_field, parent_view, style_grid
from gst_filters.transfer.solver import GarmentSolver


def _smooth_model(n=3000, seed=0, styles=(1200, 1000, 800)):
    """Samples on a wavy sheet with a smooth displacement, three styles."""
    rng = np.random.default_rng(seed)
    uv = rng.uniform(-0.15, 0.15, (n, 2))
    P = np.c_[uv, 0.02 * np.sin(10 * uv[:, 0])] + [0.04, 0.0, 1.0]
    D = np.c_[0.01 * np.cos(8 * uv[:, 1]), 0.005 * uv[:, 0] * 20, 0.003 * np.sin(6 * uv.sum(axis=1))]
    D += rng.normal(scale=5e-4, size=D.shape)
    O = 0.01 + 0.01 * (uv[:, 0] + 0.15)
    return SimpleNamespace(
        field_points=P,
        field_displacements=D,
        field_offsets=O,
        field_counts=np.array(styles),
        style_names=np.array([f"s{i}" for i in range(len(styles))]),
        source="smooth",
    )


def test_cube_representatives_one_per_cube_nearest_the_centre():
    rng = np.random.default_rng(1)
    P = rng.uniform(0.0, 0.1, (500, 3))
    cell = 0.025
    rep = cube_representatives(P, cell)
    key = np.floor(P / cell).astype(np.int64)
    assert np.all(np.diff(rep) > 0)
    assert len({tuple(k) for k in key[rep]}) == rep.size == len({tuple(k) for k in key})
    d = np.linalg.norm(P - (key + 0.5) * cell, axis=1)
    for i in rep:
        same = np.flatnonzero((key == key[i]).all(axis=1))
        assert d[i] == d[same].min()
    # any dimension; a tie goes to the lower index; no points, no cubes
    Q = np.array([[0.375] * 4, [0.125] * 4, [0.125] * 4, [0.3] * 4])
    assert cube_representatives(Q[:3], 0.5).tolist() == [0]
    assert cube_representatives(Q[1:3], 0.5).tolist() == [0]
    assert cube_representatives(Q, 0.5).tolist() == [3]
    assert cube_representatives(np.zeros((0, 3)), 0.01).shape == (0,)


def test_field_fitted_per_cell_is_the_fit_at_its_points_and_near_it_elsewhere():
    model = _smooth_model()
    rng = np.random.default_rng(2)
    uv = rng.uniform(-0.12, 0.12, (2000, 2))
    x = np.c_[uv, 0.02 * np.sin(10 * uv[:, 0])] + [0.04, 0.0, 1.0]
    o = 0.01 + 0.01 * (uv[:, 0] + 0.15)
    kw = dict(offsets=o, offset_scale=0.01, slope_ridge=0.03, neighbours=32, fallback=np.zeros_like(x))
    full = displacement_field(model, x, **kw)
    cell = 0.02
    got = displacement_field(model, x, cell=cell, **kw)
    Q = np.c_[x, (0.03 / 0.01) * o]
    rep = cube_representatives(Q, cell)
    assert 0 < rep.size < len(x)
    # at the points fitted: the fit itself (to rounding)
    np.testing.assert_allclose(got[rep], full[rep], atol=1e-12)
    # elsewhere: the nearest fit extended by its slopes, far nearer than
    # the nearest fit's value alone, and well within the field's range
    err = np.linalg.norm(got - full, axis=1)
    _, near = __import__("scipy.spatial", fromlist=["cKDTree"]).cKDTree(Q[rep]).query(Q)
    err0 = np.linalg.norm(full[rep][near] - full, axis=1)
    assert err.mean() < 0.5 * err0.mean()
    assert err.max() < 0.1 * np.ptp(full, axis=0).max()
    # a cell no point shares with another is the fit at every point; the
    # kernel mean (ridge 0) is always fitted at every point
    np.testing.assert_allclose(displacement_field(model, x, cell=1e-6, **kw), full, atol=1e-12)
    km = {**kw, "slope_ridge": 0.0}
    assert displacement_field(model, x, cell=cell, **km).tobytes() == displacement_field(model, x, **km).tobytes()
    for bad in (-0.01, float("nan"), "x"):
        with pytest.raises(BadParameterError, match="the cell must be a number >= 0"):
            displacement_field(model, x, cell=bad, **kw)


def _rebuilt(model, keep_styles):
    """The model with only ``keep_styles`` (bool per style), built from
    scratch (no link to ``model``)."""
    per = np.repeat(keep_styles, model.field_counts)
    return SimpleNamespace(
        field_points=model.field_points[per],
        field_displacements=model.field_displacements[per],
        field_offsets=model.field_offsets[per],
        field_counts=model.field_counts[keep_styles],
        style_names=model.style_names[keep_styles],
        source="rebuilt",
    )


def test_a_model_without_styles_reads_its_parents_structures_with_the_same_numbers(monkeypatch):
    import dataclasses

    import gst_filters.transfer.tuning as tuning

    model = _smooth_model()
    # without_styles copies a dataclass: a stand-in that replace() accepts
    Model = dataclasses.make_dataclass(
        "Model",
        [
            ("field_points", object),
            ("field_displacements", object),
            ("field_offsets", object),
            ("field_counts", object),
            ("style_names", object),
            ("train_coefficients", object),
            ("train_features", object),
            ("source", object),
            ("tuning_terms", object, None),
        ],
    )
    m = Model(**vars(model), train_coefficients=np.zeros((3, 1)), train_features=np.zeros((3, 2)))
    one = tuning.without_styles(m, "s0")
    two = tuning.without_styles(one, "s2")
    parent, samples, styles = parent_view(two)
    assert parent is m and styles.tolist() == [False, True, False]
    assert samples.sum() == 1000 and samples[1200:2200].all()
    assert parent_view(m) is None
    rng = np.random.default_rng(4)
    x = rng.uniform([-0.1, -0.15, 0.98], [0.19, 0.15, 1.02], (300, 3))
    o = rng.uniform(0.01, 0.013, 300)
    for derived, keep in ((one, [False, True, True]), (two, [False, True, False])):
        ref = _rebuilt(model, np.array(keep))
        sw = rng.uniform(0.1, 1.0, (300, int(np.sum(keep))))
        for kw in (
            dict(neighbours=48),
            dict(neighbours=48, slope_ridge=0.03, offsets=o, offset_scale=0.01, mirror=True, style_weights=sw),
            dict(neighbours=900, slope_ridge=0.1, offsets=o, offset_scale=0.01, style_weights=sw),
        ):
            got = displacement_field(derived, x, **kw)
            want = displacement_field(ref, x, **kw)
            assert got.tobytes() == want.tobytes()
        # the likeness's misses through the parent's grid: the same as the rebuilt model's own
        P = np.c_[x, 3.0 * o]
        for mdl in (derived, ref):
            grid, style, n, cols = style_grid(mdl, 3.0, mdl.field_offsets, 0.03)
            d = grid.nearest_by_group(P, style, n, 0.03)
            got_d = d if cols is None else d[:, cols]
            if mdl is derived:
                first = got_d
        assert cols is None and got_d.shape == (300, int(np.sum(keep))) and first.tobytes() == got_d.tobytes()
    # the parent's structure served: no tree of the derived model's own
    assert "_field_trees" not in vars(one) and vars(m)["_field_trees"]


def test_solver_at_another_anchor_length_is_that_lengths_solver():
    rng = np.random.default_rng(6)
    g = np.stack(np.meshgrid(np.linspace(0, 0.3, 25), np.linspace(0, 0.2, 18)), -1).reshape(-1, 2)
    V = np.c_[g, 0.01 * np.sin(20 * g[:, 0])]
    idx = np.arange(25 * 18).reshape(18, 25)
    F = np.r_[
        np.c_[idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()],
        np.c_[idx[:-1, :-1].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()],
    ]
    T = np.eye(3) + rng.normal(scale=0.05, size=(F.shape[0], 3, 3))
    anchors = V + rng.normal(scale=0.01, size=V.shape)
    base = GarmentSolver(V, F, anchor_length=0.3)
    for a in (0.01, 0.025):
        other = base.with_anchor_length(a)
        fresh = GarmentSolver(V, F, anchor_length=a)
        assert other.lam == fresh.lam and other.K.nnz == fresh.K.nnz
        np.testing.assert_array_equal(other.K.toarray(), fresh.K.toarray())
        np.testing.assert_allclose(other.solve(T, anchors), fresh.solve(T, anchors), atol=1e-12)
    assert base.lam == 1.0 / 0.3**2  # (the original untouched)
    assert (base.neighbours() != base.with_anchor_length(0.01).neighbours()).nnz == 0
    with pytest.raises(BadParameterError, match="anchor_length must be > 0"):
        base.with_anchor_length(0.0)
