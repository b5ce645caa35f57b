import numpy as np
import pytest
from conftest import grid_mesh

from gst_filters.errors import BadFileError
from gst_filters.io.mesh import read_mesh, read_vertex_attributes, write_mesh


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


def test_single_precision_roundtrip(tmp_path):
    V, F = grid_mesh(4, 3)
    V = V * 1.7 + 1e-3 / 3  # values a float does not hold exactly
    q = np.linspace(1, 1.1, len(V)) / 3
    p = tmp_path / "m.ply"
    write_mesh(p, V, F, quality=q, attributes={"foo": 2 * q}, single_precision=True)
    head = p.read_bytes().split(b"end_header")[0].decode()
    assert head.startswith("ply\nformat binary_little_endian 1.0\n")
    assert "property float x" in head and "property float quality" in head and "property float foo" in head
    assert "double" not in head and "property list uchar int vertex_indices" in head
    V2, F2 = read_mesh(p)
    np.testing.assert_array_equal(V2, V.astype(np.float32))  # rounded to nearest, read back exactly
    assert 0 < np.abs(V2 - V).max() <= 1.7 * 2.0**-24 * 2
    np.testing.assert_array_equal(F2, F)
    attrs = read_vertex_attributes(p)
    np.testing.assert_array_equal(attrs["quality"], q.astype(np.float32))
    np.testing.assert_array_equal(attrs["foo"], (2 * q).astype(np.float32))
    assert [x.name for x in tmp_path.iterdir()] == ["m.ply"]  # no temp file left
    # 16 bytes a vertex fewer than doubles (positions and quality), the same bytes twice
    write_mesh(tmp_path / "d.ply", V, F, quality=q)
    write_mesh(tmp_path / "s.ply", V, F, quality=q, single_precision=True)
    write_mesh(tmp_path / "s2.ply", V2, F2, quality=attrs["quality"], single_precision=True)
    assert (tmp_path / "s.ply").read_bytes() == (tmp_path / "s2.ply").read_bytes()
    body = {n: len((tmp_path / n).read_bytes().split(b"end_header\n", 1)[1]) for n in ("d.ply", "s.ply")}
    assert body["d.ply"] - body["s.ply"] == 16 * len(V)
    with pytest.raises(BadFileError, match="exists; refusing to overwrite"):
        write_mesh(p, V, F, single_precision=True)
    from gst_filters.errors import BadMeshError

    with pytest.raises(BadMeshError, match="single precision is written as PLY without colours"):
        write_mesh(tmp_path / "m.obj", V, F, single_precision=True)
