import numpy as np
import pymeshlab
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


# -- bad input: refused at read, one line each --------------------------------
PLY_HEAD = (
    "ply\nformat {fmt} 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
    "element face {m}\nproperty list uchar int vertex_indices\nend_header\n"
)
QUAD = [(0, 0, 0), ("nan", 1, 0), (1, 1, 0), (0, 1, 0)]


def _ascii_ply(path, verts, faces=((0, 1, 2), (0, 2, 3))):
    body = "".join(" ".join(map(str, v)) + "\n" for v in verts) + "".join(f"3 {a} {b} {c}\n" for a, b, c in faces)
    path.write_text(PLY_HEAD.format(fmt="ascii", n=len(verts), m=len(faces)) + body)
    return path


def _binary_ply(path, verts, faces=((0, 1, 2), (0, 2, 3)), n=None):
    import struct

    head = PLY_HEAD.format(fmt="binary_little_endian", n=len(verts) if n is None else n, m=len(faces)).encode()
    data = b"".join(struct.pack("<3f", *map(float, v)) for v in verts)
    data += b"".join(struct.pack("<B3i", 3, *f) for f in faces)
    path.write_bytes(head + data)
    return path


def _stl_ascii(path, tris):
    facets = "".join(
        "facet normal 0 0 1\nouter loop\n" + "".join(f"vertex {x} {y} {z}\n" for x, y, z in t) + "endloop\nendfacet\n"
        for t in tris
    )
    path.write_text(f"solid x\n{facets}endsolid x\n")
    return path


def _stl_binary(path, tris):
    import struct

    data = b"\0" * 80 + struct.pack("<I", len(tris))
    data += b"".join(struct.pack("<12fH", 0, 0, 1, *(float(c) for v in t for c in v), 0) for t in tris)
    path.write_bytes(data)
    return path


TRIS = [((0, 0, 0), (1, 0, 0), (1, 1, 0)), ((0, 0, 0), (1, 1, 0), (0, "inf", 0))]


def _message(path):
    from gst_filters.errors import GSTError

    with pytest.raises(GSTError) as ei:
        read_mesh(path)
    assert "\n" not in str(ei.value)
    return str(ei.value).replace(str(path.parent) + "/", "")


def test_pymeshlab_drops_non_finite_vertices_silently(tmp_path):
    """Why read_mesh checks the file itself: 4 vertices in the file, 3 loaded, no error."""
    p = tmp_path / "m.obj"
    p.write_text("v 0 0 0\nv nan 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n")
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(p))
    assert ms.current_mesh().vertex_number() == 3


def test_non_finite_coordinates_are_refused(tmp_path):
    from gst_filters.errors import BadMeshError

    assert _message(_ascii_ply(tmp_path / "a.ply", QUAD)) == "a.ply: vertex 1 has a non-finite coordinate"
    assert _message(_binary_ply(tmp_path / "b.ply", QUAD)) == "b.ply: vertex 1 has a non-finite coordinate"
    two = [(0, 0, 0), (1, 0, "-inf"), (1, 1, 0), (0, 1e999, 0)]
    assert _message(_ascii_ply(tmp_path / "c.ply", two)) == "c.ply: vertex 1 has a non-finite coordinate (2 have one)"
    (tmp_path / "d.obj").write_text("v 0 0 0\nv nan 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n")
    assert _message(tmp_path / "d.obj") == (
        "d.obj: 4 vertices in the file, 3 loaded: a non-finite coordinate or a malformed line"
    )
    (tmp_path / "e.off").write_text("OFF\n# a comment\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1e999 0\n3 0 1 2\n3 0 2 3\n")
    assert _message(tmp_path / "e.off") == (
        "e.off: 4 vertices in the file, 3 loaded: a non-finite coordinate or a malformed line"
    )
    assert _message(_stl_ascii(tmp_path / "f.stl", TRIS)) == "f.stl: triangle 1 has a non-finite coordinate"
    assert _message(_stl_binary(tmp_path / "g.stl", TRIS)) == "g.stl: triangle 1 has a non-finite coordinate"
    with pytest.raises(BadMeshError):
        read_mesh(tmp_path / "a.ply")


def test_finite_files_of_each_format_read_whole(tmp_path):
    good = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
    for p in (_ascii_ply(tmp_path / "a.ply", good), _binary_ply(tmp_path / "b.ply", good)):
        V, F = read_mesh(p)
        np.testing.assert_array_equal(V, np.array(good, dtype=float))
        np.testing.assert_array_equal(F, [[0, 1, 2], [0, 2, 3]])
    (tmp_path / "c.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 5 5 5\nvn 0 0 1\nf 1 2 3 4\n")
    assert read_mesh(tmp_path / "c.obj")[0].shape == (5, 3)  # an unreferenced vertex is kept
    (tmp_path / "d.off").write_text("OFF 4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    assert read_mesh(tmp_path / "d.off")[1].shape == (2, 3)
    tris = [((0, 0, 0), (1, 0, 0), (1, 1, 0)), ((0, 0, 0), (1, 1, 0), (0, 1, 0))]
    for p in (_stl_ascii(tmp_path / "e.stl", tris), _stl_binary(tmp_path / "f.stl", tris)):
        assert read_mesh(p)[0].shape == (4, 3)  # pymeshlab merges the STL's corners


def test_the_vertex_check_reads_any_ply_layout(tmp_path):
    """numpy for fixed-size binary rows and ASCII; plyfile where a list comes
    first (faces before vertices): the same finding."""
    import struct

    head = (
        "ply\nformat binary_little_endian 1.0\nelement face 1\nproperty list uchar int vertex_indices\n"
        "element vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    )
    p = tmp_path / "f.ply"
    p.write_bytes(head.encode() + struct.pack("<B3i", 3, 0, 1, 2) + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, np.nan, 0))
    assert _message(p) == "f.ply: vertex 2 has a non-finite coordinate"
    p = tmp_path / "q.ply"
    p.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty list uchar float extra\n"
        "property float y\nproperty float z\nend_header\n0 1 5 0 0\n1 1 7 0 0\n0 2 5 5 inf 0\n"
    )
    assert _message(p) == "q.ply: vertex 2 has a non-finite coordinate"


def test_headers_claiming_more_than_the_file_holds(tmp_path):
    """Refused before pymeshlab allocates what they claim (a MemoryError)."""
    quad = [(0, 0, 0), (1, 0, 0), (1, 1, 0)]
    p = _binary_ply(tmp_path / "h.ply", quad, faces=((0, 1, 2),), n=2_000_000_000)
    assert _message(p) == (
        "h.ply: its PLY header claims 2000000000 vertices and 1 face, more than its 49 bytes of data can hold"
    )
    text = _ascii_ply(tmp_path / "a.ply", quad, faces=((0, 1, 2),)).read_text()
    (tmp_path / "a.ply").write_text(text.replace("element vertex 3", "element vertex 2000000000"))
    assert _message(tmp_path / "a.ply") == (
        "a.ply: its PLY header claims 2000000000 vertices and 1 face, more than its 26 bytes of data can hold"
    )
    (tmp_path / "o.off").write_text("OFF\n2000000000 1 0\n0 0 0\n1 0 0\n1 1 0\n3 0 1 2\n")
    assert _message(tmp_path / "o.off") == (
        "o.off: its OFF header claims 2000000000 vertices and 1 face, more than its 45 bytes can hold"
    )
    V, F = grid_mesh(4, 3)
    write_mesh(tmp_path / "m.ply", V, F)
    data = (tmp_path / "m.ply").read_bytes()
    (tmp_path / "t.ply").write_bytes(data[: data.index(b"end_header\n") + 11 + 20])  # cut in the vertices
    assert _message(tmp_path / "t.ply") == (
        "t.ply: its PLY header claims 12 vertices and 12 faces, more than its 20 bytes of data can hold"
    )
    (tmp_path / "u.ply").write_bytes(data[:-10])  # cut in the faces: pymeshlab's message, on one line
    assert _message(tmp_path / "u.ply") == "u.ply: cannot read mesh (Unexpected EOF)"


def test_unreadable_files_are_one_line(tmp_path):
    (tmp_path / "a.obj").write_text("v 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n")
    assert _message(tmp_path / "a.obj") == "a.obj: cannot read mesh (Vertex statement with fewer than 3 coords)"
    (tmp_path / "b.ply").write_text("garbage\n")
    assert _message(tmp_path / "b.ply") == "b.ply: cannot read mesh (not a PLY file: it does not begin with 'ply')"
    (tmp_path / "c.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\n")
    assert _message(tmp_path / "c.ply") == "c.ply: cannot read mesh (its PLY header has no end_header)"
    (tmp_path / "d.ply").write_text("ply\nformat ascii 1.0\nelement vertex -3\nend_header\n")
    assert _message(tmp_path / "d.ply") == (
        "d.ply: cannot read mesh (PLY header line 3: 'element vertex -3' is not 'element NAME COUNT')"
    )
    (tmp_path / "e.ply").write_text("ply\nformat xml 1.0\nend_header\n")
    assert _message(tmp_path / "e.ply") == "e.ply: cannot read mesh (PLY header line 2: unknown format 'xml 1.0')"
    (tmp_path / "f.ply").write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n0\n")
    assert _message(tmp_path / "f.ply") == (
        "f.ply: cannot read mesh (PLY header line 4: unknown property type in 'property quad x')"
    )
    (tmp_path / "g.stl").write_text("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 zero 0\nendloop\nendfacet\n")
    assert _message(tmp_path / "g.stl") == "g.stl: cannot read mesh (a vertex line of this STL is not three numbers)"
    (tmp_path / "h.off").write_text("OFF\nfour 1 0\n")
    assert _message(tmp_path / "h.off") == (
        "h.off: cannot read mesh (its OFF header does not give the vertex and face counts)"
    )


def test_pymeshlab_message_keeps_the_details():
    from gst_filters.io.mesh import pymeshlab_message

    exc = RuntimeError(
        'Unable to open file: /x/f.ply\nError encountered while loading file:\n"f.ply"\n\nError details: Unexpected EOF'
    )
    assert pymeshlab_message(exc) == "Unexpected EOF"
    assert pymeshlab_message(RuntimeError("line one\n\n  line two ")) == "line one; line two"
