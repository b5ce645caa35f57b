"""MeshLab projects (``.mlp``): read, load into a MeshSet, save with the meshes.

The format MeshLab writes::

    <!DOCTYPE MeshLabDocument>
    <MeshLabProject>
     <MeshGroup>
      <MLMesh label="garment" filename="garment.ply" visible="1">
       <MLMatrix44>
    1 0 0 0
    0 1 0 0
    0 0 1 0
    0 0 0 1
    </MLMatrix44>
      </MLMesh>
     </MeshGroup>
     <RasterGroup/>
    </MeshLabProject>

* ``filename`` is relative to the project file (absolute paths are kept).
* ``MLMatrix44``: 16 numbers, row-major, translation in the last column
  (MeshLab writes four rows; pymeshlab one line; both are read).
* Hidden layers (``visible="0"``) are loaded and saved as hidden (pymeshlab's
  ``save_project`` drops them).
* MeshLab keeps a layer's matrix apart from its vertices.  On load the matrix
  is kept on the layer (``set_matrix(freeze=False)``), so built-in filters
  see what MeshLab shows them and our filters read world coordinates
  (:func:`gst_filters.layers.read_layer` applies the matrix).  On save every
  layer is written with frozen (world) coordinates and an identity matrix.
* On save every layer's mesh is written beside the project as binary PLY,
  ``NN_<label>.ply``, with vertex quality, vertex colour and the named
  custom per-vertex attributes (pymeshlab's ``save_project`` writes no mesh
  data).  On load the custom attributes of PLY layers are read back with
  ``plyfile`` and attached to the layer again (pymeshlab does not read them).
* ``RasterGroup`` is kept as it is, with its image paths re-expressed
  relative to the new project file.

Errors are :class:`~gst_filters.errors.BadProjectError` naming the project
file and the layer.
"""

from __future__ import annotations

import copy
import os
import re
import xml.etree.ElementTree as ET
import xml.parsers.expat
from dataclasses import dataclass, field

import numpy as np
import pymeshlab

from gst_filters.errors import BadFileError, BadProjectError, GSTError
from gst_filters.io.atomic import check_new_file, write_text
from gst_filters.io.mesh import load_mesh_file, ply_element_data, read_ply_header, read_vertex_attributes, write_mesh
from gst_filters.layers import record_vertex_attribute, vertex_attribute_names

__all__ = [
    "ProjectLayer",
    "Project",
    "read_project",
    "load_project",
    "load_meshes",
    "save_project",
    "project_text",
    "layer_file_name",
    "mesh_ids",
    "vertex_attributes",
]


@dataclass
class ProjectLayer:
    """One ``MLMesh``: label, absolute file path, visibility, matrix (4, 4),
    the line of its element in the project file (0: not read from one)."""

    label: str
    filename: str
    visible: bool = True
    matrix: np.ndarray = field(default_factory=lambda: np.eye(4))
    line: int = 0


@dataclass
class Project:
    """A project file's content (``rasters``: the RasterGroup element, kept)."""

    layers: list[ProjectLayer] = field(default_factory=list)
    rasters: ET.Element | None = None
    path: str = ""
    hidden: set[int] = field(default_factory=set)
    """mesh ids of hidden layers once loaded into a MeshSet"""


#: a matrix entry beyond this is not a placement of a mesh (metres: 1000 km)
_MAX_MATRIX_ENTRY = 1e6


def _parse_matrix(text: str | None, where: str) -> np.ndarray:
    """The (4, 4) matrix of an ``MLMatrix44``: 16 finite numbers, none beyond
    :data:`_MAX_MATRIX_ENTRY`, a linear part that does not flatten the mesh
    (its singular values within 1e9 of each other) and a last row not zero."""
    parts = (text or "").split()
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        raise BadProjectError(f"{where}: MLMatrix44 has a value that is not a number") from None
    if len(vals) != 16:
        raise BadProjectError(f"{where}: MLMatrix44 has {len(vals)} numbers, expected 16")
    M = np.array(vals, dtype=np.float64).reshape(4, 4)
    if not np.isfinite(M).all():
        raise BadProjectError(f"{where}: MLMatrix44 is not finite")
    if not M.any():
        raise BadProjectError(f"{where}: MLMatrix44 is all zeros")
    big = float(np.abs(M).max())
    if big > _MAX_MATRIX_ENTRY:
        raise BadProjectError(
            f"{where}: MLMatrix44 has an entry of {big:.6g}, beyond {_MAX_MATRIX_ENTRY:.0f} (not a mesh's placement)"
        )
    s = np.linalg.svd(M[:3, :3], compute_uv=False)
    if s[0] == 0 or s[-1] <= 1e-9 * s[0] or not M[3].any():
        raise BadProjectError(f"{where}: MLMatrix44 is singular (it flattens the mesh)")
    return M


def _element_lines(data: bytes, path: str) -> list[int]:
    """The line of every element's start tag, in document order (the order of
    ElementTree's ``iter()``, which keeps no lines).

    An XML entity declaration is refused (BadProjectError): an entity
    expands (a "billion laughs" to gigabytes) or reads another file (an
    external entity); MeshLab's projects declare none."""
    lines: list[int] = []
    parser = xml.parsers.expat.ParserCreate()
    parser.StartElementHandler = lambda *_: lines.append(parser.CurrentLineNumber)

    def on_entity(name, *_):
        raise BadProjectError(
            f"{path}:{parser.CurrentLineNumber}: declares the XML entity '{name}'; a MeshLab project declares none"
        )

    parser.EntityDeclHandler = on_entity
    parser.Parse(data, True)
    return lines


def read_project(path) -> Project:
    """Parse the ``.mlp`` file ``path`` (files are resolved, not loaded).

    Raises
    ------
    BadProjectError
        unreadable, not well-formed, an XML entity declaration, not a
        MeshLab project, or a layer without
        a file, with a bad ``visible`` or matrix; the message starts with
        ``FILE:LINE:`` (a layer's: its ``MLMesh`` or ``MLMatrix44`` element).
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise BadProjectError(f"{path}: cannot read project ({exc.strerror or exc})") from None
    try:
        lines = _element_lines(data, path)
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise BadProjectError(f"{path}:{exc.position[0]}: not well-formed XML") from None
    except xml.parsers.expat.ExpatError as exc:
        raise BadProjectError(f"{path}:{exc.lineno}: not well-formed XML") from None
    if root.tag != "MeshLabProject":
        raise BadProjectError(f"{path}: root element is <{root.tag}>, expected <MeshLabProject>")
    line_of = dict(zip(root.iter(), lines))
    base = os.path.dirname(os.path.abspath(path))
    proj = Project(path=os.path.abspath(path))
    groups = root.findall("MeshGroup")
    if len(groups) > 1:
        raise BadProjectError(f"{path}: more than one <MeshGroup>")
    for i, el in enumerate(groups[0].findall("MLMesh") if groups else []):
        label = el.get("label")
        layer = f"layer {i}" + (f" ('{label}')" if label else "")
        where = f"{path}:{line_of[el]}: {layer}"
        if not label:
            label = f"layer{i}"
        fn = el.get("filename")
        if not fn:
            raise BadProjectError(f"{where}: no filename (the mesh was never saved)")
        full = fn if os.path.isabs(fn) else os.path.normpath(os.path.join(base, fn))
        vis = el.get("visible", "1")
        if vis not in ("0", "1"):
            raise BadProjectError(f"{where}: visible={vis!r}, expected 0 or 1")
        mel = el.find("MLMatrix44")
        M = np.eye(4) if mel is None else _parse_matrix(mel.text, f"{path}:{line_of[mel]}: {layer}")
        proj.layers.append(ProjectLayer(label, full, vis == "1", M, line_of[el]))
    rg = root.find("RasterGroup")
    if rg is not None:
        rg = copy.deepcopy(rg)
        for plane in rg.iter("Plane"):
            fn = plane.get("fileName")
            if fn and not os.path.isabs(fn):
                plane.set("fileName", os.path.normpath(os.path.join(base, fn)))
    proj.rasters = rg
    return proj


_NOT_ATTRIBUTES = {"x", "y", "z", "red", "green", "blue", "alpha", "nx", "ny", "nz"}


def vertex_attributes(path: str) -> dict[str, np.ndarray]:
    """Per-vertex scalar properties of a PLY file besides position, colour and
    normal (``quality`` and named custom attributes).

    Binary PLY whose vertex rows are of fixed size, with no list before them
    (as pymeshlab and MeshLab write them), is read straight with numpy,
    without parsing the faces; anything else goes through
    :func:`gst_filters.io.mesh.read_vertex_attributes` (plyfile, which reads
    the face lists in Python: 0.18 s for 20k faces).
    """
    try:
        header = read_ply_header(path)
    except OSError as exc:
        raise BadFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    data = ply_element_data(path, header, "vertex")
    if data is None:
        return read_vertex_attributes(path)
    names = data.dtype.names or ()
    return {name: np.asarray(data[name], dtype=np.float64) for name in names if name not in _NOT_ATTRIBUTES}


#: the names of per-vertex attributes MeshLab's expressions can use
_ATTRIBUTE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _attach_attributes(ms, layer_id: int, path: str, where: str) -> None:
    attrs = vertex_attributes(path)
    m = ms.mesh(layer_id)
    n = m.vertex_number()
    for name, arr in attrs.items():
        if name == "quality":
            continue
        if arr.shape[0] != n:
            raise BadProjectError(f"{where}: attribute '{name}' has {arr.shape[0]} values, the mesh {n} vertices")
        if not _ATTRIBUTE_NAME.fullmatch(name):
            # MeshLab's expressions (and the filters that replace a field
            # through them) cannot name it, and pymeshlab fails on it later
            raise BadProjectError(
                f"{where}: vertex property '{name}' is not a name MeshLab can use "
                "(letters, digits and _, not starting with a digit)"
            )
        m.add_vertex_custom_scalar_attribute(np.ascontiguousarray(arr, dtype=np.float64), name)
        record_vertex_attribute(ms, layer_id, name)


def load_meshes(ms, paths, labels=None) -> list[int]:
    """Add mesh files as new layers (identity matrix); return their ids.

    PLY custom attributes are attached; the label defaults to the file stem.
    """
    ids = []
    for i, p in enumerate(paths):
        p = os.fspath(p)
        load_mesh_file(ms, p)
        lid = ms.current_mesh_id()
        label = labels[i] if labels else os.path.splitext(os.path.basename(p))[0]
        ms.current_mesh().set_label(label)
        if p.lower().endswith(".ply"):
            _attach_attributes(ms, lid, p, p)
        ids.append(lid)
    return ids


def load_project(path, ms=None):
    """Load project ``path`` into a MeshSet (new unless ``ms`` is given).

    Returns
    -------
    ms : pymeshlab.MeshSet
    project : Project
        with ``hidden`` holding the mesh ids of the hidden layers.
    """
    proj = read_project(path)
    if ms is None:
        ms = pymeshlab.MeshSet()
    for i, layer in enumerate(proj.layers):
        where = f"{proj.path}:{layer.line}: layer {i} ('{layer.label}')"
        if os.path.isdir(layer.filename):
            raise BadProjectError(f"{where}: mesh file {layer.filename} is a folder")
        if not os.path.isfile(layer.filename):
            raise BadProjectError(f"{where}: mesh file {layer.filename} does not exist")
        try:
            load_mesh_file(ms, layer.filename)
        except GSTError as exc:
            raise BadProjectError(f"{where}: {exc}") from None
        lid = ms.current_mesh_id()
        ms.current_mesh().set_label(layer.label)
        if layer.filename.lower().endswith(".ply"):
            try:
                _attach_attributes(ms, lid, layer.filename, where)
            except BadFileError as exc:
                raise BadProjectError(f"{where}: {exc}") from None
        if not np.array_equal(layer.matrix, np.eye(4)):
            ms.set_matrix(transformmatrix=layer.matrix, freeze=False)
        if not layer.visible:
            proj.hidden.add(lid)
    return ms, proj


_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def layer_file_name(index: int, label: str) -> str:
    """The file name a layer gets beside a saved project: ``NN_<label>.ply``."""
    stem = _SAFE.sub("_", label).strip("._") or "layer"
    return f"{index:02d}_{stem[:80]}.ply"


def project_text(layers: list[ProjectLayer], base: str, rasters: ET.Element | None = None) -> str:
    """The ``.mlp`` text for ``layers`` with paths relative to folder ``base``."""
    out = ["<!DOCTYPE MeshLabDocument>", "<MeshLabProject>", " <MeshGroup>"]
    for L in layers:
        fn = os.path.relpath(L.filename, base) if os.path.isabs(L.filename) else L.filename
        attrs = ET.Element(
            "x", {"label": L.label, "filename": fn.replace(os.sep, "/"), "visible": "1" if L.visible else "0"}
        )
        a = ET.tostring(attrs, encoding="unicode")[2:-2].strip()
        # ElementTree writes attributes in insertion order: label filename visible
        out.append(f"  <MLMesh {a}>")
        out.append("   <MLMatrix44>")
        for row in np.asarray(L.matrix, dtype=np.float64).reshape(4, 4):
            out.append(" ".join(_num(v) for v in row) + " ")
        out.append("</MLMatrix44>")
        out.append("  </MLMesh>")
    out.append(" </MeshGroup>")
    if rasters is None or len(rasters) == 0:
        out.append(" <RasterGroup/>")
    else:
        rg = copy.deepcopy(rasters)
        for plane in rg.iter("Plane"):
            image = plane.get("fileName")
            if image and os.path.isabs(image):
                plane.set("fileName", os.path.relpath(image, base).replace(os.sep, "/"))
        ET.indent(rg, space=" ", level=1)
        out.append(" " + ET.tostring(rg, encoding="unicode").strip())
    out.append("</MeshLabProject>")
    return "\n".join(out) + "\n"


def _num(v: float) -> str:
    v = float(v)
    if v == 0:
        return "0"
    return str(int(v)) if v == int(v) and abs(v) < 1e15 else repr(v)


def save_project(ms, path, *, project: Project | None = None, overwrite: bool = False) -> list[str]:
    """Save every layer of ``ms`` beside ``path`` and write the project.

    Each layer is written as binary PLY ``NN_<label>.ply`` (world coordinates,
    quality, colour, custom attributes); the project lists them with identity
    matrices, hidden layers (``project.hidden``) as ``visible="0"``.

    Returns the written file paths (meshes, then the project).

    Raises
    ------
    BadFileError
        ``path`` exists and ``overwrite`` is False, its folder does not
        exist, or a layer cannot be written.
    """
    path = check_new_file(os.path.abspath(os.fspath(path)), overwrite=overwrite)
    base = os.path.dirname(path)
    hidden = project.hidden if project is not None else set()
    layers: list[ProjectLayer] = []
    written: list[str] = []
    ids = mesh_ids(ms)
    for pos, lid in enumerate(ids):
        m = ms.mesh(lid)
        fn = os.path.join(base, layer_file_name(pos, m.label()))
        V = np.asarray(m.transformed_vertex_matrix(), dtype=np.float64)
        F = np.asarray(m.face_matrix(), dtype=np.int64).reshape(-1, 3)
        q = np.asarray(m.vertex_scalar_array(), dtype=np.float64) if m.has_vertex_scalar() else None
        C = np.asarray(m.vertex_color_matrix(), dtype=np.float64) if m.has_vertex_color() else None
        attrs = {
            n: np.asarray(m.vertex_custom_scalar_attribute_array(n), dtype=np.float64)
            for n in vertex_attribute_names(ms, lid)
        }
        try:
            write_mesh(fn, V, F, quality=q, colors=C, attributes=attrs, overwrite=overwrite)
        except GSTError as exc:
            raise BadFileError(f"layer {pos} ('{m.label()}'): {exc}") from None
        written.append(fn)
        layers.append(ProjectLayer(m.label(), fn, lid not in hidden, np.eye(4)))
    text = project_text(layers, base, project.rasters if project is not None else None)
    write_text(path, text, overwrite=overwrite)
    written.append(path)
    return written


def mesh_ids(ms) -> list[int]:
    """Ids of the MeshSet's layers in order (ids survive deletions)."""
    n = ms.mesh_number()
    ids: list[int] = []
    i = 0
    while len(ids) < n and i < n + 10000:
        if ms.mesh_id_exists(i):
            ids.append(i)
        i += 1
    return ids
