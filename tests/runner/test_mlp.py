"""runner.mlp: MeshLab projects, with matrices, hidden layers and custom attributes."""

import os

import numpy as np
import pymeshlab
import pytest
from conftest import grid_mesh

from gst_filters.errors import BadProjectError
from gst_filters.io.mesh import read_vertex_attributes, write_mesh
from gst_filters.layers import add_layer, read_layer, vertex_attribute_names
from runner.mlp import layer_file_name, load_meshes, load_project, read_project, save_project

M = np.array([[0.0, -1.0, 0.0, 1.5], [1.0, 0.0, 0.0, -2.0], [0.0, 0.0, 1.0, 0.25], [0.0, 0.0, 0.0, 1.0]])


def _two_layer_project(tmp_path):
    V, F = grid_mesh(5, 4)
    V[:, 2] = 0.1 * V[:, 0] ** 2
    q = V[:, 0] * 3.0
    os.makedirs(tmp_path / "meshes")
    write_mesh(tmp_path / "meshes" / "a.ply", V, F, quality=q, attributes={"heat": V[:, 1] + 1.0})
    write_mesh(tmp_path / "meshes" / "b.ply", V + 1.0, F)
    rows = "\n".join(" ".join(repr(float(x)) for x in r) + " " for r in M)
    (tmp_path / "p.mlp").write_text(f"""<!DOCTYPE MeshLabDocument>
<MeshLabProject>
 <MeshGroup>
  <MLMesh visible="1" filename="meshes/a.ply" label="garment">
   <MLMatrix44>
{rows}
</MLMatrix44>
  </MLMesh>
  <MLMesh label="hidden body" filename="{tmp_path / "meshes" / "b.ply"}" visible="0">
   <MLMatrix44>
1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1
</MLMatrix44>
  </MLMesh>
 </MeshGroup>
 <RasterGroup/>
</MeshLabProject>
""")
    return V, F, q


def test_read_project_resolves_paths_matrices_visibility(tmp_path):
    _two_layer_project(tmp_path)
    proj = read_project(tmp_path / "p.mlp")
    assert [L.label for L in proj.layers] == ["garment", "hidden body"]
    assert proj.layers[0].filename == str(tmp_path / "meshes" / "a.ply")
    assert [L.visible for L in proj.layers] == [True, False]
    assert np.array_equal(proj.layers[0].matrix, M)
    assert np.array_equal(proj.layers[1].matrix, np.eye(4))


def test_load_applies_matrix_and_reattaches_attributes(tmp_path):
    V, F, q = _two_layer_project(tmp_path)
    ms, proj = load_project(tmp_path / "p.mlp")
    assert ms.mesh_number() == 2 and proj.hidden == {1}
    Vw, Fw = read_layer(ms, 0, "test", "mesh")
    assert np.allclose(Vw, V @ M[:3, :3].T + M[:3, 3], atol=1e-12)
    assert np.array_equal(Fw, F)
    m = ms.mesh(0)
    assert np.allclose(m.vertex_scalar_array(), q)
    assert vertex_attribute_names(ms, 0) == ["heat"]
    assert np.allclose(m.vertex_custom_scalar_attribute_array("heat"), V[:, 1] + 1.0)


def test_save_freezes_matrices_keeps_hidden_and_attributes(tmp_path):
    V, F, q = _two_layer_project(tmp_path)
    ms, proj = load_project(tmp_path / "p.mlp")
    add_layer(ms, V * 2, F, "new/layer", quality=V[:, 2], attributes={"fold_curvature": V[:, 0]})
    out = tmp_path / "out"
    out.mkdir()
    written = save_project(ms, out / "saved.mlp", project=proj)
    names = [os.path.basename(w) for w in written]
    assert names == ["00_garment.ply", "01_hidden_body.ply", "02_new_layer.ply", "saved.mlp"]
    assert layer_file_name(2, "new/layer") == "02_new_layer.ply"
    back = read_project(out / "saved.mlp")
    assert [L.label for L in back.layers] == ["garment", "hidden body", "new/layer"]
    assert [L.visible for L in back.layers] == [True, False, True]
    assert all(np.array_equal(L.matrix, np.eye(4)) for L in back.layers)
    text = (out / "saved.mlp").read_text()
    assert 'filename="00_garment.ply"' in text and "1 0 0 0 \n0 1 0 0 \n" in text
    a0 = read_vertex_attributes(out / "00_garment.ply")
    assert set(a0) == {"quality", "heat"}
    assert np.allclose(a0["heat"], V[:, 1] + 1.0) and np.allclose(a0["quality"], q)
    a2 = read_vertex_attributes(out / "02_new_layer.ply")
    assert set(a2) == {"quality", "fold_curvature"}
    # reload: frozen world coordinates, identity matrix, same attributes
    ms2, proj2 = load_project(out / "saved.mlp")
    assert proj2.hidden == {1}
    assert np.allclose(ms2.mesh(0).vertex_matrix(), V @ M[:3, :3].T + M[:3, 3])
    assert np.array_equal(ms2.mesh(0).transform_matrix(), np.eye(4))
    assert vertex_attribute_names(ms2, 2) == ["fold_curvature"]
    # pymeshlab reads our project with every layer (its own save drops hidden ones)
    ref = pymeshlab.MeshSet()
    ref.load_project(str(out / "saved.mlp"))
    assert ref.mesh_number() == 3
    with pytest.raises(Exception, match="exists; refusing to overwrite"):
        save_project(ms, out / "saved.mlp", project=proj)


def test_rastergroup_is_kept_with_relative_paths(tmp_path):
    _two_layer_project(tmp_path)
    (tmp_path / "img.png").write_bytes(b"")
    text = (
        (tmp_path / "p.mlp")
        .read_text()
        .replace(
            "<RasterGroup/>",
            '<RasterGroup>\n  <MLRaster label="img"><VCGCamera/><Plane semantic="1" fileName="img.png"/>'
            "</MLRaster>\n </RasterGroup>",
        )
    )
    (tmp_path / "p.mlp").write_text(text)
    ms, proj = load_project(tmp_path / "p.mlp")
    (tmp_path / "deep").mkdir()
    save_project(ms, tmp_path / "deep" / "s.mlp", project=proj)
    saved = (tmp_path / "deep" / "s.mlp").read_text()
    assert 'fileName="../img.png"' in saved and '<MLRaster label="img">' in saved


@pytest.mark.parametrize(
    "body, message",
    [
        (
            '<MLMesh label="x" filename="" visible="1"/>',
            "p.mlp:2: layer 0 ('x'): no filename (the mesh was never saved)",
        ),
        (
            '<MLMesh label="x" filename="gone.ply" visible="1"/>',
            "p.mlp:2: layer 0 ('x'): mesh file {d}/gone.ply does not exist",
        ),
        ('<MLMesh label="x" filename="a.ply" visible="2"/>', "p.mlp:2: layer 0 ('x'): visible='2', expected 0 or 1"),
        (
            '<MLMesh label="x" filename="a.ply" visible="1"><MLMatrix44>1 0 0</MLMatrix44></MLMesh>',
            "p.mlp:2: layer 0 ('x'): MLMatrix44 has 3 numbers, expected 16",
        ),
        (
            '<MLMesh label="x" filename="a.ply" visible="1">'
            "<MLMatrix44>1 0 0 a 0 1 0 0 0 0 1 0 0 0 0 1</MLMatrix44></MLMesh>",
            "p.mlp:2: layer 0 ('x'): MLMatrix44 has a value that is not a number",
        ),
        (
            '<MLMesh label="x" filename="a.ply" visible="1">\n<MLMatrix44>\n' + "0 " * 16 + "\n</MLMatrix44></MLMesh>",
            "p.mlp:3: layer 0 ('x'): MLMatrix44 is all zeros",
        ),
        (
            '<MLMesh label="x" filename="a.ply" visible="1"><MLMatrix44>1 0 0 0 0 1 0 0 0 0 0 0 0 0 0 1</MLMatrix44>'
            "</MLMesh>",
            "p.mlp:2: layer 0 ('x'): MLMatrix44 is singular (it flattens the mesh)",
        ),
        (
            '<MLMesh label="x" filename="a.ply" visible="1"><MLMatrix44>1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 0</MLMatrix44>'
            "</MLMesh>",
            "p.mlp:2: layer 0 ('x'): MLMatrix44 is singular (it flattens the mesh)",
        ),
        (
            '<MLMesh label="x" filename="a.ply" visible="1"><MLMatrix44>1 0 0 0 0 1 0 0 0 0 1e-12 0 0 0 0 1'
            "</MLMatrix44></MLMesh>",
            "p.mlp:2: layer 0 ('x'): MLMatrix44 is singular (it flattens the mesh)",
        ),
        (
            '<MLMesh label="x" filename="a.ply" visible="1"><MLMatrix44>1e300 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1'
            "</MLMatrix44></MLMesh>",
            "p.mlp:2: layer 0 ('x'): MLMatrix44 has an entry of 1e+300, beyond 1000000 (not a mesh's placement)",
        ),
        (
            '<MLMesh label="x" filename="a.ply" visible="1"><MLMatrix44>1 0 0 2e6 0 1 0 0 0 0 1 0 0 0 0 1'
            "</MLMatrix44></MLMesh>",
            "p.mlp:2: layer 0 ('x'): MLMatrix44 has an entry of 2e+06, beyond 1000000 (not a mesh's placement)",
        ),
        (
            '<MLMesh label="x" filename="a.ply" visible="1"><MLMatrix44>nan 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1'
            "</MLMatrix44></MLMesh>",
            "p.mlp:2: layer 0 ('x'): MLMatrix44 is not finite",
        ),
    ],
)
def test_project_errors(tmp_path, body, message):
    V, F = grid_mesh(3, 3)
    write_mesh(tmp_path / "a.ply", V, F)
    p = tmp_path / "p.mlp"
    p.write_text(f"<!DOCTYPE MeshLabDocument>\n<MeshLabProject><MeshGroup>{body}</MeshGroup></MeshLabProject>")
    with pytest.raises(BadProjectError) as ei:
        load_project(p)
    assert str(ei.value).replace(str(tmp_path), "{d}") == "{d}/" + message.replace("{d}", "{d}")


def test_plausible_matrices_are_kept(tmp_path):
    """A millimetre-to-metre scale, a rotation, a mirror and a translation of 1000 km are placements."""
    V, F = grid_mesh(3, 3)
    write_mesh(tmp_path / "a.ply", V, F)
    th = np.deg2rad(30)
    R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    for A, t in ((0.001 * np.eye(3), (0, 0, 0)), (R, (1e6, 0, -1e6)), (np.diag([-1.0, 1, 1]), (0.5, 0, 0))):
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = A, t
        text = " ".join(repr(float(x)) for x in M.ravel())
        (tmp_path / "p.mlp").write_text(
            "<!DOCTYPE MeshLabDocument>\n<MeshLabProject><MeshGroup>"
            f'<MLMesh label="x" filename="a.ply" visible="1"><MLMatrix44>{text}</MLMatrix44></MLMesh>'
            "</MeshGroup></MeshLabProject>"
        )
        np.testing.assert_array_equal(read_project(tmp_path / "p.mlp").layers[0].matrix, M)


def test_project_layers_with_a_bad_mesh_name_the_line(tmp_path):
    (tmp_path / "a.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n"
    )
    p = tmp_path / "p.mlp"
    p.write_text(
        '<!DOCTYPE MeshLabDocument>\n<MeshLabProject>\n <MeshGroup>\n  <MLMesh label="x" filename="a.ply"/>\n'
        " </MeshGroup>\n</MeshLabProject>\n"
    )
    with pytest.raises(BadProjectError) as ei:
        load_project(p)
    assert str(ei.value) == f"{p}:4: layer 0 ('x'): {tmp_path / 'a.ply'}: vertex 1 has a non-finite coordinate"


def test_project_document_errors(tmp_path):
    p = tmp_path / "p.mlp"
    p.write_text("<MeshLabProject>")
    with pytest.raises(BadProjectError, match=r"p.mlp:1: not well-formed XML$"):
        read_project(p)
    p.write_text("<Foo/>")
    with pytest.raises(BadProjectError, match=r"root element is <Foo>, expected <MeshLabProject>$"):
        read_project(p)
    with pytest.raises(BadProjectError, match="cannot read project"):
        read_project(tmp_path / "none.mlp")


def test_fast_vertex_attribute_reader_agrees_with_plyfile(tmp_path):
    V, F = grid_mesh(6, 5)
    write_mesh(
        tmp_path / "b.ply",
        V,
        F,
        quality=V[:, 0],
        colors=np.full((len(V), 4), 0.5),
        attributes={"fold_curvature": V[:, 1], "heat": -V[:, 0]},
    )
    from runner.mlp import vertex_attributes

    fast, ref = vertex_attributes(str(tmp_path / "b.ply")), read_vertex_attributes(tmp_path / "b.ply")
    assert list(fast) == ["quality", "fold_curvature", "heat"] and list(ref) == list(fast)
    assert all(np.array_equal(fast[k], ref[k]) for k in fast)
    (tmp_path / "a.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "property float quality\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0 1.5\n1 0 0 2.5\n0 1 0 3.5\n3 0 1 2\n"
    )
    assert np.array_equal(vertex_attributes(str(tmp_path / "a.ply"))["quality"], [1.5, 2.5, 3.5])
    data = (tmp_path / "b.ply").read_bytes()
    (tmp_path / "t.ply").write_bytes(data[: data.index(b"end_header\n") + 11 + 50])
    with pytest.raises(Exception, match="PLY ends before its 30 vertices"):
        vertex_attributes(str(tmp_path / "t.ply"))


def test_a_vertex_property_meshlab_cannot_name_is_refused(tmp_path):
    # (MeshLab's expressions cannot name 'a-b'; pymeshlab fails on it later)
    import plyfile

    V, F = grid_mesh(3, 3)
    vert = np.empty(len(V), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("a-b", "<f4")])
    vert["x"], vert["y"], vert["z"], vert["a-b"] = V[:, 0], V[:, 1], V[:, 2], 1.0
    face = np.empty(len(F), dtype=[("vertex_indices", "<i4", (3,))])
    face["vertex_indices"] = F
    p = tmp_path / "odd.ply"
    plyfile.PlyData([plyfile.PlyElement.describe(vert, "vertex"), plyfile.PlyElement.describe(face, "face")]).write(
        str(p)
    )
    with pytest.raises(BadProjectError, match=r"vertex property 'a-b' is not a name MeshLab can use"):
        load_meshes(pymeshlab.MeshSet(), [str(p)])
