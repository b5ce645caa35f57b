"""read_mesh reads simple binary PLYs with numpy: the same arrays as pymeshlab's."""

from __future__ import annotations

import numpy as np
import plyfile
import pymeshlab
import pytest

from gst_filters.io import mesh as meshio


def _pymeshlab(path):
    ms = pymeshlab.MeshSet()
    meshio.load_mesh_file(ms, str(path))
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix(), dtype=np.float64), np.asarray(m.face_matrix(), dtype=np.int64).reshape(-1, 3)


def _mesh(seed: int):
    rng = np.random.default_rng(seed)
    V = rng.standard_normal((40, 3))
    F = np.array([rng.permutation(40)[:3] for _ in range(60)])
    return V, F


@pytest.mark.parametrize("single", [False, True])
def test_our_files_take_the_fast_path_with_pymeshlabs_arrays(tmp_path, single):
    V, F = _mesh(1)
    p = tmp_path / "m.ply"
    meshio.write_mesh(str(p), V, F, quality=np.arange(40.0), single_precision=single)
    fast = meshio._read_triangle_ply(str(p))
    assert fast is not None
    want = _pymeshlab(p)
    for got, ref in zip(fast, want):
        assert got.dtype == ref.dtype
        np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(meshio.read_mesh(p)[1], want[1])


def test_a_face_that_repeats_a_vertex_goes_to_pymeshlab(tmp_path):
    V, F = _mesh(2)
    F[5] = [3, 3, 7]
    p = tmp_path / "m.ply"
    meshio.write_mesh(str(p), V, F)
    assert meshio._read_triangle_ply(str(p)) is None
    got, want = meshio.read_mesh(p), _pymeshlab(p)
    assert got[1].shape[0] == F.shape[0] - 1  # (pymeshlab drops it)
    np.testing.assert_array_equal(got[1], want[1])


def test_other_layouts_go_to_pymeshlab(tmp_path):
    V, F = _mesh(3)
    p = tmp_path / "m.ply"
    meshio.write_mesh(str(p), V, F)
    (tmp_path / "long.ply").write_bytes(p.read_bytes() + b"\0")  # data after the faces
    assert meshio._read_triangle_ply(str(tmp_path / "long.ply")) is None
    vd = np.array([tuple(v) for v in V], dtype=[("x", ">f8"), ("y", ">f8"), ("z", ">f8")])
    fd = np.array([(list(f),) for f in F], dtype=[("vertex_indices", ">i4", (3,))])
    big = tmp_path / "big.ply"
    elements = [plyfile.PlyElement.describe(vd, "vertex"), plyfile.PlyElement.describe(fd, "face")]
    plyfile.PlyData(elements, byte_order=">").write(str(big))
    assert meshio._read_triangle_ply(str(big)) is None
    np.testing.assert_array_equal(meshio.read_mesh(big)[1], _pymeshlab(big)[1])
    quad = tmp_path / "quad.ply"
    qd = np.array([([0, 1, 2, 3],)], dtype=[("vertex_indices", "<i4", (4,))])
    plyfile.PlyData([elements[0], plyfile.PlyElement.describe(qd, "face")], byte_order="<").write(str(quad))
    assert meshio._read_triangle_ply(str(quad)) is None
    assert meshio.read_mesh(quad)[1].shape == (2, 3)
