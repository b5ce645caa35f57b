import numpy as np
import pytest

from gst_filters.errors import BadFileError
from gst_filters.meshio import read_mesh, read_vertex_attributes, write_mesh

from conftest import grid_mesh


def test_roundtrip_with_attributes(tmp_path):
    V, F = grid_mesh(4, 3)
    q = np.linspace(0, 1, len(V))
    p = tmp_path / "m.ply"
    write_mesh(p, V, F, quality=q, attributes={"foo": 2 * q})
    V2, F2 = read_mesh(p)
    np.testing.assert_array_equal(V2, V)
    np.testing.assert_array_equal(F2, F)
    attrs = read_vertex_attributes(p)
    np.testing.assert_array_equal(attrs["quality"], q)
    np.testing.assert_array_equal(attrs["foo"], 2 * q)
    assert [x.name for x in tmp_path.iterdir()] == ["m.ply"]  # no temp file left


def test_no_overwrite_and_missing(tmp_path):
    V, F = grid_mesh(3, 3)
    p = tmp_path / "m.ply"
    write_mesh(p, V, F)
    with pytest.raises(BadFileError, match="exists; refusing to overwrite"):
        write_mesh(p, V, F)
    with pytest.raises(BadFileError, match="no such file"):
        read_mesh(tmp_path / "nope.ply")


def test_deterministic_bytes(tmp_path):
    V, F = grid_mesh(5, 5)
    write_mesh(tmp_path / "a.ply", V, F, quality=V[:, 0])
    write_mesh(tmp_path / "b.ply", V, F, quality=V[:, 0])
    assert (tmp_path / "a.ply").read_bytes() == (tmp_path / "b.ply").read_bytes()


def test_written_file_has_ordinary_permissions(tmp_path):
    import os

    V, F = grid_mesh(3, 3)
    p = tmp_path / "m.ply"
    umask = os.umask(0o022)
    try:
        write_mesh(p, V, F)
    finally:
        os.umask(umask)
    assert (p.stat().st_mode & 0o777) == 0o644
