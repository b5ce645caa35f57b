"""Reading and writing MeshSet layers (the only module of the filter room
that talks to pymeshlab meshes directly, beside the registry).

Conventions
-----------
* A layer is addressed by its MeshLab layer id (``RichMesh``), which equals
  its 0-based position while no layer of the MeshSet was deleted.
* Filters compute in world coordinates: each layer's transformation matrix is
  applied on read.  Layers we add carry frozen coordinates and an identity
  matrix.
* A per-vertex scalar that a filter computes is stored as vertex quality
  (``v_scalar_array``); where a filter computes several, each is also stored
  as a named custom per-vertex attribute.  Vertices are coloured by the main
  quality with :func:`gst_filters.geometry.colormap.quality_to_rgba`.
* A filter that measures a layer in place replaces its own fields there, so
  it runs again on a layer that already carries them (a transferred layer, a
  project written by an earlier run of the same script).  pymeshlab can
  neither remove a custom attribute nor overwrite one from numpy, but
  MeshLab's "Define New Per Vertex Custom Scalar Attribute" overwrites an
  existing attribute from an expression; a replaced field is therefore
  attached under a fresh scratch name and copied over by that filter (exact
  to the bit).  The layer keeps its id, label, geometry, colours and every
  other attribute.  Each replacement leaves its scratch attribute behind
  (one double per vertex), which is never recorded, so no listing, project
  or PLY of ours shows it.
"""

from __future__ import annotations

import itertools
import re
import weakref

import numpy as np
import pymeshlab

from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.geometry.colormap import quality_to_rgba

__all__ = ["read_layer", "add_layer", "layer_label", "record_vertex_attribute", "vertex_attribute_names"]

# pymeshlab cannot list a mesh's custom attributes: the names we attach are
# recorded here (MeshSet -> {mesh id: [names]}), so projects can save them.
_ATTRIBUTE_NAMES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
_ALL_NAMES: set[str] = set()
# numbers of the scratch attributes that carry a replaced field's values
_SCRATCH = itertools.count()
# a name MeshLab's expressions (muparser) accept; on a layer with an
# attribute of another name ("a-b", "1x") every expression filter fails with
# "Caught an unknown exception!", after which a later pymeshlab call can
# crash the process (a save did, in a test run)
_EXPRESSION_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def record_vertex_attribute(ms, layer: int, name: str) -> None:
    """Remember that layer ``layer`` of ``ms`` carries custom attribute ``name``."""
    names = _ATTRIBUTE_NAMES.setdefault(ms, {}).setdefault(int(layer), [])
    if name not in names:
        names.append(name)
    _ALL_NAMES.add(name)


def vertex_attribute_names(ms, layer: int) -> list[str]:
    """Names of the custom per-vertex scalar attributes of a layer: those
    attached through this module (or by a project load), and any other name
    attached that way in this process that the layer has; in attaching order."""
    m = ms.mesh(int(layer))
    recorded = list(_ATTRIBUTE_NAMES.get(ms, {}).get(int(layer), []))
    out = []
    for name in recorded + sorted(_ALL_NAMES.difference(recorded)):
        if _has_vertex_attribute(m, name):
            out.append(name)
    return out


def _has_vertex_attribute(m, name: str) -> bool:
    try:
        m.vertex_custom_scalar_attribute_array(name)
    except pymeshlab.PyMeshLabException:  # "No valid per vertex scalar attribute named ..."
        return False
    return True


def _mesh(ms, layer: int, filter_name: str, param: str):
    n = ms.mesh_number()
    if n == 0:
        raise BadParameterError(f"filter '{filter_name}': parameter '{param}' = {layer} but the MeshSet has no layers")
    if not ms.mesh_id_exists(int(layer)):
        raise BadParameterError(
            f"filter '{filter_name}': parameter '{param}' = {layer} is not a layer; "
            f"the MeshSet has {n} layer(s), ids 0..{n - 1}"
        )
    return ms.mesh(int(layer))


def layer_label(ms, layer: int) -> str:
    """The label (name) of layer ``layer``."""
    return ms.mesh(int(layer)).label()


def read_layer(ms, layer: int, filter_name: str, param: str, *, need_faces: bool = True):
    """World-coordinate vertices and faces of a layer.

    Returns
    -------
    V : (n, 3) float64
    F : (m, 3) int64

    Raises
    ------
    BadMeshError
        empty layer, non-finite vertex, face index out of range.
    """
    m = _mesh(ms, layer, filter_name, param)
    label = m.label()
    V = np.asarray(m.transformed_vertex_matrix(), dtype=np.float64)
    F = np.asarray(m.face_matrix(), dtype=np.int64).reshape(-1, 3)
    if V.shape[0] == 0:
        raise BadMeshError(f"filter '{filter_name}': layer {layer} ('{label}') is empty (no vertices)")
    if need_faces and F.shape[0] == 0:
        raise BadMeshError(f"filter '{filter_name}': layer {layer} ('{label}') has no faces")
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        raise BadMeshError(
            f"filter '{filter_name}': layer {layer} ('{label}') has {int(bad.sum())} "
            f"non-finite (NaN or inf) vertices, first is vertex {int(np.flatnonzero(bad)[0])}"
        )
    return V, F


def add_layer(
    ms,
    V,
    F,
    label: str,
    *,
    quality=None,
    attributes: dict | None = None,
    colors=None,
    color_range: tuple[float, float] | None = None,
) -> int:
    """Add a new layer and make it current; return its layer id.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    label : str
        layer name shown by MeshLab.
    quality : (n,) float, optional
        vertex quality; the vertices are coloured by it unless ``colors`` is given.
    attributes : dict of name -> (n,) float, optional
        named custom per-vertex scalar attributes.
    colors : (n, 4) float in [0, 1], optional
    color_range : (lo, hi), optional
        quality range of the colour map (default: min and max of ``quality``).
    """
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int32).reshape(-1, 3)
    kwargs = {"vertex_matrix": V, "face_matrix": F}
    if quality is not None:
        q = np.ascontiguousarray(quality, dtype=np.float64).reshape(-1)
        if q.shape[0] != V.shape[0]:
            raise ValueError("quality must have one value per vertex")
        kwargs["v_scalar_array"] = q
        if colors is None:
            colors = quality_to_rgba(q, color_range)
    if colors is not None:
        kwargs["v_color_matrix"] = np.ascontiguousarray(colors, dtype=np.float64)
    ms.add_mesh(pymeshlab.Mesh(**kwargs), label)
    # custom attributes only on a mesh owned by the MeshSet (on a free
    # pymeshlab.Mesh, add_vertex_custom_scalar_attribute crashes the process)
    mesh = ms.current_mesh()
    for name, arr in (attributes or {}).items():
        a = np.ascontiguousarray(arr, dtype=np.float64).reshape(-1)
        mesh.add_vertex_custom_scalar_attribute(a, name)
        record_vertex_attribute(ms, ms.current_mesh_id(), name)
    return ms.current_mesh_id()


def set_vertex_fields(
    ms,
    layer: int,
    quality,
    name: str,
    *,
    filter_name: str,
    attributes: dict | None = None,
    color_range: tuple[float, float] | None = None,
    set_quality: bool = True,
) -> None:
    """Store a per-vertex field on an existing layer, in place.

    The field becomes the custom per-vertex attribute ``name`` and, with
    ``set_quality``, the vertex quality, the vertices then coloured by it with
    the ramp of :mod:`gst_filters.geometry.colormap` (evaluated by MeshLab's
    per-vertex colour function, so the colours match :func:`quality_to_rgba`
    to 8 bits).  Further ``attributes`` are stored as named custom
    attributes.  An attribute the layer already has is replaced (module
    notes): the layer keeps its id, label and every other attribute.

    Parameters
    ----------
    quality : (n,) float, finite
    name : str
        attribute name (letters, digits, underscore).
    filter_name : str
        the filter storing the field, for messages.
    attributes : dict of name -> (n,) float, optional
    color_range : (lo, hi), optional
        quality range of the colour map (default: min and max of ``quality``).
    set_quality : bool
        False: store the attributes only; the layer's vertex quality and
        colours stay as they are.

    Raises
    ------
    BadMeshError
        the layer has an attribute whose name MeshLab's expressions do not
        accept, or pymeshlab refuses to store a field (its message, on one
        line).
    """
    m = ms.mesh(int(layer))
    q = np.ascontiguousarray(quality, dtype=np.float64).reshape(-1)
    if q.shape[0] != m.vertex_number():
        raise ValueError("field must have one value per vertex")
    fields = {name: q, **(attributes or {})}
    if not all(_EXPRESSION_NAME.match(n) for n in fields):
        raise ValueError(f"field names must be letters, digits and underscores: {sorted(fields)}")
    bad = [n for n in vertex_attribute_names(ms, int(layer)) if not _EXPRESSION_NAME.match(n)]
    if bad:
        raise BadMeshError(
            f"filter '{filter_name}': layer {layer} ('{m.label()}') has the attribute '{bad[0]}', a name "
            "MeshLab's expressions do not accept (letters, digits, underscore), so no field can be stored on it"
        )
    ms.set_current_mesh(int(layer))
    field = name
    try:
        for field, arr in fields.items():
            _store_vertex_attribute(ms, int(layer), field, arr)
        field = name
        if set_quality:
            ms.compute_scalar_by_function_per_vertex(q=name)
            _color_by_quality(ms, q, color_range)
    except (pymeshlab.PyMeshLabException, RuntimeError) as exc:  # a muparser error: "Caught an unknown exception!"
        raise BadMeshError(
            f"filter '{filter_name}': layer {layer} ('{m.label()}'): cannot store per-vertex field "
            f"'{field}': {' '.join(str(exc).split())}"
        ) from None


def _store_vertex_attribute(ms, layer: int, name: str, values) -> None:
    """Attach custom attribute ``name`` to layer ``layer`` (the current
    mesh), replacing the one of that name it has (module notes)."""
    m = ms.mesh(layer)
    a = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    if not _has_vertex_attribute(m, name):
        m.add_vertex_custom_scalar_attribute(a, name)
    else:
        scratch = f"gst_scratch_{next(_SCRATCH)}"
        while _has_vertex_attribute(m, scratch):
            scratch = f"gst_scratch_{next(_SCRATCH)}"
        m.add_vertex_custom_scalar_attribute(a, scratch)
        ms.compute_new_custom_scalar_attribute_per_vertex(name=name, expr=scratch)
    record_vertex_attribute(ms, layer, name)


def _color_by_quality(ms, q, color_range: tuple[float, float] | None) -> None:
    """Colour the current mesh's vertices by their quality ``q`` (the ramp of
    :func:`gst_filters.geometry.colormap.quality_to_rgba`, on ``color_range``)."""
    if color_range is None:
        lo, hi = (float(q.min()), float(q.max())) if q.size else (0.0, 1.0)
    else:
        lo, hi = map(float, color_range)
    span = hi - lo
    if span <= 0:
        ms.compute_color_by_function_per_vertex(x="255", y="0", z="0", a="255")
        return
    h = f"(4*(q-({lo!r}))/({span!r}))"
    ms.compute_color_by_function_per_vertex(
        x=f"255*max(0,min(1,2-{h}))",
        y=f"255*({h}<3 ? max(0,min(1,{h})) : max(0,min(1,4-{h})))",
        z=f"255*max(0,min(1,{h}-2))",
        a="255",
    )
