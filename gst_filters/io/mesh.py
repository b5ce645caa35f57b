"""Mesh files: read with pymeshlab, write binary PLY atomically.

PLY I/O goes through pymeshlab (OBJ, PLY, STL, OFF, ... are all readable;
:func:`read_mesh` reads a binary PLY of vertices and triangles alone with
numpy, the same arrays).
Our PLY files carry, per vertex, ``quality`` (double), RGBA colour and any
named custom scalar attributes (``single_precision``: positions, quality
and attributes as float, written with ``plyfile``, which the dataset's
garments use: 16 bytes a vertex fewer, and MeshLab 2020.09 itself writes
float); pymeshlab does not read custom attributes
back, so :func:`read_vertex_attributes` reads them with ``plyfile``.

Reading checks the file itself before and after pymeshlab loads it
(:func:`load_mesh_file`, used by :func:`read_mesh` and by the runner's
project and layer loaders), because pymeshlab drops a vertex with a NaN or
infinite coordinate without a word (4,626 vertices in the file, 4,625
loaded) and allocates whatever a header claims (a PLY header of 2e9
vertices is a ``MemoryError``):

* PLY: the header is parsed (:func:`read_ply_header`); element counts the
  file's size cannot hold are refused before loading, and every vertex
  position is read (numpy, or plyfile where the layout needs it) and
  checked to be finite;
* STL: every triangle's coordinates are read and checked;
* OFF: the header's counts are checked against the file's size;
* OBJ and OFF: the number of vertices pymeshlab loads must be the number
  the file holds (OBJ: its ``v`` lines; OFF: its header).

Writes go through :func:`gst_filters.io.atomic.atomic_file`: a temporary
file in the destination folder, renamed into place when complete, so a
failed write leaves no partial file.
"""

from __future__ import annotations

import os
import re
import struct
from dataclasses import dataclass

import numpy as np
import plyfile
import pymeshlab

from gst_filters.errors import BadFileError, BadMeshError, one_line
from gst_filters.io.atomic import atomic_file, check_new_file

__all__ = [
    "PlyHeader",
    "read_ply_header",
    "ply_element_data",
    "load_mesh_file",
    "pymeshlab_message",
    "read_mesh",
    "read_vertex_attributes",
    "write_mesh",
]


def read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a mesh file (checked by :func:`load_mesh_file`).

    Returns
    -------
    V : (n, 3) float64
    F : (m, 3) int64

    Polygons are split into triangles as pymeshlab loads them.  A binary
    PLY of vertices and triangles alone, every index in range (the
    dataset's and our writer's files), is read with numpy
    (:func:`_read_triangle_ply`: the same arrays, 7x faster); any other
    file, or one that fails a check, goes through pymeshlab.

    Raises
    ------
    BadFileError
        missing, empty or unreadable file, or a header the file cannot hold.
    BadMeshError
        no vertices, NaN/inf vertices.
    """
    path = os.fspath(path)
    fast = _read_triangle_ply(path)
    if fast is not None:
        return fast
    ms = pymeshlab.MeshSet()
    load_mesh_file(ms, path)
    m = ms.current_mesh()
    V = np.asarray(m.vertex_matrix(), dtype=np.float64)
    F = np.asarray(m.face_matrix(), dtype=np.int64).reshape(-1, 3)
    if V.shape[0] == 0:
        raise BadMeshError(f"{path}: mesh has no vertices")
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        raise BadMeshError(f"{path}: {int(bad.sum())} vertices are NaN or inf")
    return V, F


#: the face rows :func:`_read_triangle_ply` reads: a uchar count 3 and three
#: int indices, little-endian
_TRIANGLE_ROWS = {t: np.dtype([("n", "u1"), ("i", "<" + t, 3)]) for t in ("i4", "u4")}


def _read_triangle_ply(path: str) -> tuple[np.ndarray, np.ndarray] | None:
    """``(V, F)`` of a little-endian binary PLY file whose elements are a
    vertex element without lists (x, y, z among its properties) and a face
    element of one list of int indices, every face a triangle of three
    vertices, every position finite, the file's size exactly that of its
    data; None for any other file (then :func:`read_mesh` loads it with
    pymeshlab and its checks say what is wrong; pymeshlab 2025.7 reads a
    big-endian file's doubles byte-swapped, and this keeps to what it
    reads)."""
    if not path.lower().endswith(".ply") or not os.path.isfile(path):
        return None
    try:
        header = read_ply_header(path)
        if header.format != "binary_little_endian" or [e[0] for e in header.elements] != ["vertex", "face"]:
            return None
        (_, nv, _), (_, nf, fprops) = header.elements
        vrow = header.row_dtype("vertex")
        lst = fprops[0] if len(fprops) == 1 else ()
        if vrow is None or nv == 0 or not {"x", "y", "z"} <= set(vrow.names or ()) or lst[1:3] != ("list", "uchar"):
            return None
        frow = _TRIANGLE_ROWS.get(_PLY_TYPES.get(lst[3], ""))
        if frow is None or os.path.getsize(path) != header.data_offset + nv * vrow.itemsize + nf * frow.itemsize:
            return None
        vd = np.fromfile(path, dtype=vrow, count=nv, offset=header.data_offset)
        fd = np.fromfile(path, dtype=frow, count=nf, offset=header.data_offset + nv * vrow.itemsize)
    except (OSError, BadFileError, ValueError):
        return None
    V = np.stack([vd[c].astype(np.float64) for c in "xyz"], axis=1)
    F = fd["i"].astype(np.int64)
    if vd.shape[0] != nv or fd.shape[0] != nf or not np.isfinite(V).all() or (fd["n"] != 3).any():
        return None
    if nf and (F.min() < 0 or F.max() >= nv):
        return None
    if ((F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 2] == F[:, 0])).any():
        return None  # (pymeshlab drops a face that repeats a vertex)
    return V, F


def pymeshlab_message(exc: BaseException) -> str:
    """pymeshlab's message on one line: of a load error, its details
    (``"Unable to open file: F\\nError encountered ...\\nError details: Unexpected EOF"``
    gives ``"Unexpected EOF"``)."""
    text = str(exc)
    details = re.search(r"Error details:(.*)", text, re.S)
    return one_line(details.group(1) if details and details.group(1).strip() else text)


def load_mesh_file(ms, path) -> None:
    """Load the mesh file ``path`` into MeshSet ``ms`` as a new layer, checked.

    Raises
    ------
    BadFileError
        missing, empty or unreadable file (pymeshlab's message on one
        line), a folder, or a header claiming more elements than the file
        can hold.
    BadMeshError
        a vertex with a NaN or infinite coordinate (PLY, STL), or fewer
        vertices loaded than the file holds (OBJ, OFF: pymeshlab drops such
        vertices and malformed lines).
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise BadFileError(f"{path}: is a folder, not a mesh file")
    if not os.path.isfile(path):
        raise BadFileError(f"{path}: no such file")
    if os.path.getsize(path) == 0:
        raise BadFileError(f"{path}: cannot read mesh (the file is empty)")
    in_file = _check_mesh_file(path)
    try:
        ms.load_new_mesh(os.path.abspath(path))
    except pymeshlab.PyMeshLabException as exc:
        raise BadFileError(f"{path}: cannot read mesh ({pymeshlab_message(exc)})") from None
    except MemoryError:
        raise BadFileError(f"{path}: cannot read mesh (not enough memory to load it)") from None
    loaded = ms.current_mesh().vertex_number()
    if in_file is not None and loaded != in_file:
        raise BadMeshError(
            f"{path}: {in_file} vertices in the file, {loaded} loaded: a non-finite coordinate or a malformed line"
        )


def _check_mesh_file(path: str) -> int | None:
    """The checks before loading, by extension; the vertex count the file
    states (None where the format does not state one, or is not checked)."""
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext == ".ply":
            return _check_ply(path)
        if ext == ".stl":
            _check_stl(path)
        elif ext == ".obj":
            with open(path, "rb") as f:
                return len(_OBJ_VERTEX.findall(f.read()))
        elif ext == ".off":
            return _check_off(path)
    except OSError as exc:
        raise BadFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return None


# --------------------------------------------------------------------------
# PLY
# --------------------------------------------------------------------------
_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_PLY_FORMATS = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}
#: a header longer than this is not a mesh's (ours are about 300 bytes)
_MAX_PLY_HEADER = 1 << 20


@dataclass(frozen=True)
class PlyHeader:
    """A PLY file's header.

    Attributes
    ----------
    format : str
        ``ascii``, ``binary_little_endian`` or ``binary_big_endian``.
    elements : tuple of (name, count, properties)
        in file order; a property is ``(name, type)`` or, for a list,
        ``(name, "list", count type, item type)``.
    data_offset : int
        the byte where the data begins.
    """

    format: str
    elements: tuple[tuple[str, int, tuple[tuple[str, ...], ...]], ...]
    data_offset: int

    def count(self, element: str) -> int:
        """The number of ``element`` rows the header states (0 if none)."""
        return next((n for name, n, _ in self.elements if name == element), 0)

    def row_dtype(self, element: str) -> np.dtype | None:
        """The numpy dtype of one binary row of ``element``; None for ASCII
        or where it has a list property (rows of varying size)."""
        order = _PLY_FORMATS[self.format]
        props = next((p for name, _, p in self.elements if name == element), None)
        if not order or props is None or any(p[1] == "list" for p in props):
            return None
        return np.dtype([(p[0], order + _PLY_TYPES[p[1]]) for p in props])


def read_ply_header(path) -> PlyHeader:
    """Parse the header of the PLY file ``path``.

    Raises
    ------
    BadFileError
        not a PLY file, an unknown format or property type, an element count
        that is not a whole number >= 0, or no ``end_header``.
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        head = f.read(_MAX_PLY_HEADER)
    end = re.search(rb"(?m)^end_header[ \t]*\r?\n", head)
    if not head.startswith(b"ply"):
        raise BadFileError(f"{path}: cannot read mesh (not a PLY file: it does not begin with 'ply')")
    if end is None:
        raise BadFileError(f"{path}: cannot read mesh (its PLY header has no end_header)")
    fmt = ""
    elements: list[tuple[str, int, list[tuple[str, ...]]]] = []
    for no, raw in enumerate(head[: end.start()].decode("ascii", "replace").splitlines()[1:], 2):
        try:
            fmt = _ply_header_line(raw.split(), elements) or fmt
        except ValueError as exc:
            raise BadFileError(f"{path}: cannot read mesh (PLY header line {no}: {exc})") from None
    if not fmt:
        raise BadFileError(f"{path}: cannot read mesh (its PLY header has no format line)")
    return PlyHeader(fmt, tuple((e, n, tuple(p)) for e, n, p in elements), end.end())


def _ply_header_line(parts: list[str], elements: list) -> str | None:
    """Read one header line into ``elements``; the format where it is the
    format line.  Raises ValueError saying what is wrong with it."""
    if not parts or parts[0] in ("comment", "obj_info"):
        return None
    line = " ".join(parts)
    if parts[0] == "format":
        if len(parts) < 2 or parts[1] not in _PLY_FORMATS:
            raise ValueError(f"unknown format {' '.join(parts[1:])!r}")
        return parts[1]
    if parts[0] == "element":
        if len(parts) != 3 or not parts[2].isdigit():
            raise ValueError(f"{line!r} is not 'element NAME COUNT'")
        elements.append((parts[1], int(parts[2]), []))
    elif parts[0] == "property":
        is_list = parts[1:2] == ["list"]
        if not elements or len(parts) != (5 if is_list else 3):
            raise ValueError(f"{line!r} is not a property of an element")
        if any(t not in _PLY_TYPES for t in (parts[2:4] if is_list else parts[1:2])):
            raise ValueError(f"unknown property type in {line!r}")
        elements[-1][2].append((parts[-1], *parts[1:-1]))
    return None


def _ply_min_bytes(header: PlyHeader) -> int:
    """The fewest bytes the data of ``header``'s elements can take (a list:
    its count alone; ASCII: a digit and a separator a value)."""
    total = 0
    for _, n, props in header.elements:
        if header.format == "ascii":
            row = 2 * len(props)
        else:
            row = sum(np.dtype(_PLY_TYPES[p[2] if p[1] == "list" else p[1]]).itemsize for p in props)
        total += n * row
    return total


def ply_element_data(path, header: PlyHeader, element: str) -> np.ndarray | None:
    """The rows of ``element`` of a binary PLY, read with numpy (a structured
    array of the header's property names), or None where the layout needs a
    full parser (ASCII, a list property in it or in an element before it).

    Raises
    ------
    BadFileError
        the file ends before the element's rows.
    """
    offset = header.data_offset
    for name, n, _ in header.elements:
        dtype = header.row_dtype(name)
        if dtype is None:
            return None
        if name == element:
            data = np.fromfile(path, dtype=dtype, count=n, offset=offset)
            if data.shape[0] != n:
                raise BadFileError(f"{path}: PLY ends before its {_counted(n, name)}")
            return data
        offset += n * dtype.itemsize
    return None


def _ply_positions(path: str, header: PlyHeader) -> np.ndarray | None:
    """The vertex positions (n, 3) of a PLY file, or None where its vertex
    element has no x, y, z."""
    props = next((p for name, _, p in header.elements if name == "vertex"), ())
    names = [p[0] for p in props]
    if not {"x", "y", "z"} <= set(names) or any(p[1] == "list" for p in props if p[0] in "xyz"):
        return None
    n = header.count("vertex")
    data = ply_element_data(path, header, "vertex")
    if data is None and header.format == "ascii" and header.elements[0][0] == "vertex":
        if not any(p[1] == "list" for p in props):
            with open(path, "rb") as f:
                f.seek(header.data_offset)
                try:
                    xyz = np.loadtxt(f, dtype=np.float64, max_rows=n, usecols=[names.index(c) for c in "xyz"], ndmin=2)
                except ValueError:
                    xyz = None
            if xyz is not None and xyz.shape == (n, 3):
                return xyz
    if data is None:
        try:
            data = plyfile.PlyData.read(path)["vertex"].data
        except (plyfile.PlyParseError, ValueError, KeyError, IndexError) as exc:
            raise BadFileError(f"{path}: cannot read mesh ({one_line(str(exc))})") from None
    return np.stack([np.asarray(data[c], dtype=np.float64) for c in "xyz"], axis=1)


def _check_ply(path: str) -> int:
    """Header against file size, then every vertex position finite; the vertex count."""
    header = read_ply_header(path)
    size = os.path.getsize(path) - header.data_offset
    if _ply_min_bytes(header) > size:
        claims = " and ".join(_counted(n, e) for e, n, _ in header.elements)
        raise BadFileError(f"{path}: its PLY header claims {claims}, more than its {size} bytes of data can hold")
    xyz = _ply_positions(path, header)
    if xyz is not None:
        _refuse_non_finite(path, xyz, "vertex")
    return header.count("vertex")


def _counted(n: int, element: str) -> str:
    """``"1 face"``, ``"2 vertices"``, ``"3 'edge' elements"``."""
    if element in ("vertex", "face"):
        return f"{n} {element}" if n == 1 else f"{n} {'vertices' if element == 'vertex' else 'faces'}"
    return f"{n} '{element}' element" + ("" if n == 1 else "s")


def _refuse_non_finite(path: str, X: np.ndarray, what: str) -> None:
    bad = np.flatnonzero(~np.isfinite(X).all(axis=1))
    if bad.size:
        more = f" ({bad.size} have one)" if bad.size > 1 else ""
        raise BadMeshError(f"{path}: {what} {int(bad[0])} has a non-finite coordinate{more}")


# --------------------------------------------------------------------------
# STL, OBJ, OFF
# --------------------------------------------------------------------------
_OBJ_VERTEX = re.compile(rb"(?m)^[ \t]*v[ \t]")
_STL_VERTEX = re.compile(rb"(?m)^[ \t]*vertex[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)")
_STL_ROW = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


def _check_stl(path: str) -> None:
    """Every triangle's corners finite (binary: the size its header's count
    gives; otherwise ASCII ``vertex`` lines)."""
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        data = f.read()
    n = struct.unpack("<I", data[80:84])[0] if size >= 84 else -1
    if size == 84 + 50 * n:
        corners = np.frombuffer(data, dtype=_STL_ROW, count=n, offset=84)["corners"].reshape(n, 9)
    elif data.lstrip().startswith(b"solid"):
        try:
            corners = np.array(_STL_VERTEX.findall(data), dtype=np.float64).reshape(-1, 9)
        except ValueError:
            raise BadFileError(f"{path}: cannot read mesh (a vertex line of this STL is not three numbers)") from None
    else:
        return  # neither: pymeshlab's reader says what is wrong
    _refuse_non_finite(path, corners, "triangle")


def _check_off(path: str) -> int | None:
    """An ASCII OFF's counts against the file size; its vertex count (None
    for the variants this does not parse: nOFF, 4OFF, binary)."""
    with open(path, "rb") as f:
        head = f.read(4096).decode("ascii", "replace")
    tokens: list[str] = []
    for line in head.splitlines():
        tokens += line.split("#", 1)[0].split()
        if len(tokens) >= 4:
            break
    kw = tokens[0] if tokens else ""
    if not (kw.endswith("OFF") and set(kw[:-3]) <= set("STCN")) or "BINARY" in tokens[1:2]:
        return None
    if len(tokens) < 4 or not all(t.isdigit() for t in tokens[1:3]):
        raise BadFileError(f"{path}: cannot read mesh (its OFF header does not give the vertex and face counts)")
    nv, nf = int(tokens[1]), int(tokens[2])
    size = os.path.getsize(path)
    if 6 * nv + 8 * nf > size:
        raise BadFileError(
            f"{path}: its OFF header claims {_counted(nv, 'vertex')} and {_counted(nf, 'face')}, "
            f"more than its {size} bytes can hold"
        )
    return nv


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
    # plyfile's header, the elements' bytes as plyfile writes them: its own
    # writer goes face by face through the list property in Python (0.1 s
    # for 10^4 faces); a packed record of the count and three indices is
    # the same bytes at once
    packed = np.empty(len(F), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    packed["n"] = 3
    packed["i"] = F
    with atomic_file(path, overwrite=overwrite) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(ply.header.encode("ascii") + b"\n")
            fh.write(vert.tobytes())
            fh.write(packed.tobytes())
