import os

os.environ.setdefault("OMP_NUM_THREADS", "2")

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def grid_mesh(nx=6, ny=5, size=1.0):
    """A flat (nx x ny)-vertex grid in the z = 0 plane, 2 triangles a cell."""
    xs, ys = np.meshgrid(np.linspace(0, size, nx), np.linspace(0, size, ny), indexing="ij")
    V = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F


def empty_layer(ms, label="empty"):
    """Add a layer with no vertices (pymeshlab refuses to build one directly)."""
    import pymeshlab

    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.eye(3)), label)
    ms.apply_filter("compute_selection_by_condition_per_vertex", condselect="x>-1e30")
    ms.apply_filter("meshing_remove_selected_vertices")
    return ms.current_mesh_id()
