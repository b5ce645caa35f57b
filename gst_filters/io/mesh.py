"""Mesh files: read with pymeshlab, write binary PLY atomically.

PLY I/O goes through pymeshlab (OBJ, PLY, STL, OFF, ... are all readable).
Our PLY files carry, per vertex, ``quality`` (double), RGBA colour and any
named custom scalar attributes (``single_precision``: positions, quality
and attributes as float, written with ``plyfile``, which the dataset's
garments use: 16 bytes a vertex fewer, and MeshLab 2020.09 itself writes
float); pymeshlab does not read custom attributes
back, so :func:`read_vertex_attributes` reads them with ``plyfile``.

Writes go through :func:`gst_filters.io.atomic.atomic_file`: a temporary
file in the destination folder, renamed into place when complete, so a
failed write leaves no partial file.
"""

from __future__ import annotations

import os

import numpy as np
import plyfile
import pymeshlab

from gst_filters.errors import BadFileError, BadMeshError
from gst_filters.io.atomic import atomic_file, check_new_file

__all__ = ["read_mesh", "read_vertex_attributes", "write_mesh"]


def read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a mesh file.

    Returns
    -------
    V : (n, 3) float64
    F : (m, 3) int64

    Raises
    ------
    BadFileError
        missing or unreadable file.
    BadMeshError
        no vertices, NaN/inf vertices, or polygons that are not triangles.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise BadFileError(f"{path}: no such file")
    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(path)
    except pymeshlab.PyMeshLabException as exc:
        raise BadFileError(f"{path}: cannot read mesh ({str(exc).strip()})") from None
    m = ms.current_mesh()
    V = np.asarray(m.vertex_matrix(), dtype=np.float64)
    F = np.asarray(m.face_matrix(), dtype=np.int64).reshape(-1, 3)
    if V.shape[0] == 0:
        raise BadMeshError(f"{path}: mesh has no vertices")
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        raise BadMeshError(f"{path}: {int(bad.sum())} vertices are NaN or inf")
    return V, F


def read_vertex_attributes(path) -> dict[str, np.ndarray]:
    """Per-vertex scalar properties of a PLY file other than x, y, z and colour
    (``quality`` and our named custom attributes), read with plyfile."""
    path = os.fspath(path)
    try:
        ply = plyfile.PlyData.read(path)
    except (OSError, plyfile.PlyParseError) as exc:
        raise BadFileError(f"{path}: cannot read PLY ({exc})") from None
    if "vertex" not in ply:
        raise BadFileError(f"{path}: PLY has no vertex element")
    data = ply["vertex"].data
    skip = {"x", "y", "z", "red", "green", "blue", "alpha", "nx", "ny", "nz"}
    return {n: np.asarray(data[n], dtype=np.float64) for n in data.dtype.names if n not in skip}


def write_mesh(
    path,
    V,
    F,
    *,
    quality=None,
    colors=None,
    attributes: dict | None = None,
    overwrite: bool = False,
    single_precision: bool = False,
) -> None:
    """Write a binary PLY (or any format pymeshlab writes, by extension).

    Parameters
    ----------
    V : (n, 3) float, F : (m, 3) int
    quality : (n,) float, optional
        vertex quality (``property double quality``).
    colors : (n, 4) float in [0, 1], optional
    attributes : dict name -> (n,) float, optional
        named custom per-vertex scalars (PLY only).
    overwrite : bool
        replace an existing file (otherwise an existing file is an error).
    single_precision : bool
        a binary PLY with positions, quality and attributes as 32-bit
        floats (rounded to nearest; about 1e-7 m at 1.7 m) instead of
        doubles; PLY only, no colours.

    Raises
    ------
    BadFileError
        ``path`` exists and ``overwrite`` is False, or its folder does not exist.
    BadMeshError
        non-finite or malformed vertices.
    """
    path = check_new_file(path, overwrite=overwrite)
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int32).reshape(-1, 3)
    if V.ndim != 2 or V.shape[1] != 3 or not np.isfinite(V).all():
        raise BadMeshError(f"{path}: refusing to write non-finite or malformed vertices")
    if single_precision:
        if not path.lower().endswith(".ply") or colors is not None:
            raise BadMeshError(f"{path}: single precision is written as PLY without colours")
        _write_ply_single(path, V, F, quality, attributes or {}, overwrite)
        return
    kw = {"vertex_matrix": V, "face_matrix": F}
    if quality is not None:
        kw["v_scalar_array"] = np.ascontiguousarray(quality, dtype=np.float64).reshape(-1)
    if colors is not None:
        kw["v_color_matrix"] = np.ascontiguousarray(colors, dtype=np.float64)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(**kw), "mesh")
    m = ms.current_mesh()
    flags = {}
    for name, arr in (attributes or {}).items():
        m.add_vertex_custom_scalar_attribute(np.ascontiguousarray(arr, dtype=np.float64).reshape(-1), name)
        flags[f"__ca_vs__{name}"] = True
    is_ply = path.lower().endswith(".ply")
    save_kw = dict(save_vertex_quality=quality is not None, save_vertex_color=colors is not None)
    if is_ply:
        save_kw.update(binary=True, **flags)
    with atomic_file(path, overwrite=overwrite) as tmp:
        ms.save_current_mesh(tmp, **save_kw)


def _write_ply_single(path, V, F, quality, attributes: dict, overwrite: bool) -> None:
    """A binary little-endian PLY of 32-bit floats (plyfile), atomically."""
    cols = [("x", V[:, 0]), ("y", V[:, 1]), ("z", V[:, 2])]
    if quality is not None:
        cols.append(("quality", np.asarray(quality, dtype=np.float64).reshape(-1)))
    cols += [(name, np.asarray(a, dtype=np.float64).reshape(-1)) for name, a in attributes.items()]
    vert = np.empty(len(V), dtype=[(n, "<f4") for n, _ in cols])
    for n, a in cols:
        if a.shape != (len(V),):
            raise BadMeshError(f"{path}: vertex property {n!r} has {a.size} values for {len(V)} vertices")
        vert[n] = a
    face = np.empty(len(F), dtype=[("vertex_indices", "<i4", (3,))])
    face["vertex_indices"] = F
    ply = plyfile.PlyData(
        [
            plyfile.PlyElement.describe(vert, "vertex"),
            plyfile.PlyElement.describe(
                face, "face", len_types={"vertex_indices": "u1"}, val_types={"vertex_indices": "i4"}
            ),
        ],
        text=False,
        byte_order="<",
    )
    with atomic_file(path, overwrite=overwrite) as tmp:
        ply.write(tmp)
