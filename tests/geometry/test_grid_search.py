"""The point grid's nearest point of each group within a radius: the
distances cKDTree gives, bit for bit, in 3 and 4 dimensions, queries
outside the points' box included."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from gst_filters.errors import BadParameterError
from gst_filters.geometry.grid_search import PointGrid


@pytest.mark.parametrize("d", [3, 4])
def test_nearest_by_group_is_ckdtrees(d):
    rng = np.random.default_rng(d)
    S = rng.uniform(-0.2, 0.2, (20000, d)) * np.r_[1.0, 0.5, 2.0, 0.3][:d]
    group = rng.integers(0, 7, 20000)
    group[group == 5] = 4  # (a group without points: inf everywhere)
    Q = np.r_[rng.uniform(-0.25, 0.25, (400, d)), S[:50] + 1e-4, np.full((3, d), 5.0)]
    radius = 0.03
    got = PointGrid(S, radius).nearest_by_group(Q, group, 7, radius)
    want = np.full((Q.shape[0], 7), np.inf)
    for g in range(7):
        if (group == g).any():
            want[:, g] = cKDTree(S[group == g]).query(Q, k=1, distance_upper_bound=radius)[0]
    assert np.isinf(got[:, 5]).all() and np.isinf(got[-3:]).all()
    assert np.isfinite(got).sum() > 300
    assert got.tobytes() == want.tobytes()


def test_a_coarser_grid_where_the_cells_would_be_too_many():
    rng = np.random.default_rng(1)
    S = np.r_[rng.uniform(0, 1e-3, (100, 3)), [[50.0, 50.0, 50.0]]]
    grid = PointGrid(S, 1e-3)
    assert grid.cell > 1e-3 and np.prod(grid.dims) <= 2_000_000
    got = grid.nearest_by_group(S[:10] + 1e-5, np.zeros(101, dtype=np.int64), 1, 1e-3)
    assert np.isfinite(got).all()


def test_refusals():
    with pytest.raises(BadParameterError, match="expected"):
        PointGrid(np.zeros((0, 3)), 0.1)
    with pytest.raises(BadParameterError, match="cell"):
        PointGrid(np.zeros((4, 3)), 0.0)
    g = PointGrid(np.zeros((4, 3)), 0.1)
    with pytest.raises(BadParameterError, match="radius"):
        g.nearest_by_group(np.zeros((1, 3)), np.zeros(4, dtype=np.int64), 1, 0.2)
    with pytest.raises(BadParameterError, match="coordinates"):
        g.nearest_by_group(np.zeros((1, 4)), np.zeros(4, dtype=np.int64), 1, 0.1)
