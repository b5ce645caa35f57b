"""The deformation-model file: one versioned ``.npz`` format.

:func:`save_model` writes a :class:`~gst_filters.transfer.model.DeformationModel`
(atomically; an existing file only with ``overwrite``), :func:`load_model`
reads and checks it: every array's presence, shape, dtype and finiteness,
before anything uses it.  A file of another format version is refused with
a message that says how to re-learn it.

Layout (an ``.npz``: a zip of ``.npy`` members that ``np.load`` reads, no
pickles; :func:`save_model` writes them in a fixed order with fixed
timestamps, so the same model gives the same bytes): ``format`` =
``"gst-deformation-model"``, ``format_version`` = :data:`MODEL_VERSION`, the
float arrays of :data:`~gst_filters.transfer.model.FLOAT_ARRAYS` as float32,
``style_names``, ``ridge_alpha``, ``valid_count``, ``fallback``,
``field_counts``, ``body_<fact>`` and ``param_<name>`` scalars, and, where
the model holds a tuning table, ``tuning_loose``, ``tuning_terms`` and
(where it tunes the tight anchor too) ``tuning_anchor``, then ``format``.

The components are stored over the body triangles where some component is
not 0 (``components`` (x, 9 u), the triangles' indices ``component_triangles``
(u,) int32, increasing; the others' columns are zeros: the body triangles no
training garment covers) and spread over all t_m triangles on reading, the
same array.

The members in :data:`_STORED` (float32 positions, displacements, offsets,
transforms and components, which deflate to only 78-92 % of their size, at
zlib's pace of about 40 MB/s) are stored as they are; the others (integers,
flags, names, small arrays) are deflated at zlib level 1.  The sample
model: 37 MiB, written in 0.1-0.2 s and read in 0.06 s (deflated
full-width components: 32 MiB, 0.6 s and 0.24 s).
"""

from __future__ import annotations

import io
import math
import os
import zipfile
from typing import Any

import numpy as np
from numpy.lib import format as npy_format

from gst_filters.errors import BadFileError, BadModelError, one_line
from gst_filters.io.atomic import atomic_file
from gst_filters.transfer.model import FLOAT_ARRAYS, DeformationModel, spread_components

__all__ = [
    "MODEL_FORMAT",
    "MODEL_VERSION",
    "save_model",
    "load_model",
    "model_arrays",
    "model_from_arrays",
    "read_arrays",
]

MODEL_FORMAT = "gst-deformation-model"
MODEL_VERSION = 8

_BODY_KEYS = (
    "standard_vertices",
    "standard_faces",
    "standard_vertices_hash",
    "standard_faces_hash",
    "target_vertices",
    "target_faces",
    "target_vertices_hash",
    "target_faces_hash",
)
_PARAM_KEYS = ("max_distance", "min_count", "variant", "components", "variance")
#: a model file larger than this is not a model of ours (the 78k gown's, 68 styles: ~40 MB)
_MAX_UNCOMPRESSED = 4 << 30
#: the members written without compression (see the module notes)
_STORED = frozenset({"field_points", "field_displacements", "field_offsets", "mean", "body_transform", "components"})
#: the zlib level of the other members
_ZLIB_LEVEL = 1
#: the zip timestamp of every member (zip's epoch: the bytes do not depend on when)
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def model_arrays(model: DeformationModel) -> dict[str, Any]:
    """The arrays of a model file (:func:`save_model`'s layout), without ``format``."""
    arrays: dict[str, Any] = {k: np.ascontiguousarray(getattr(model, k), dtype=np.float32) for k in FLOAT_ARRAYS}
    t = np.asarray(model.mean).shape[0]
    arrays["components"], arrays["component_triangles"] = _compact(arrays["components"], t)
    arrays.update(
        format_version=np.array(MODEL_VERSION, dtype=np.int32),
        style_names=np.asarray(model.style_names, dtype=str),
        ridge_alpha=np.array(model.ridge_alpha, dtype=np.float64),
        valid_count=np.asarray(model.valid_count, dtype=np.int32),
        fallback=np.asarray(model.fallback, dtype=bool),
        field_counts=np.asarray(model.field_counts, dtype=np.int32),
    )
    if model.tuning_terms is not None:
        arrays["tuning_loose"] = np.asarray(model.tuning_loose, dtype=np.float64)
        arrays["tuning_terms"] = np.asarray(model.tuning_terms, dtype=np.float64)
        if model.tuning_anchor is not None and np.any(np.asarray(model.tuning_anchor) > 0):
            arrays["tuning_anchor"] = np.asarray(model.tuning_anchor, dtype=np.float64)
    for k, v in model.bodies.items():
        arrays[f"body_{k}"] = np.array(v)
    for k, v in model.params.items():
        arrays[f"param_{k}"] = np.array("" if v is None else v)
    return arrays


def _compact(C, t: int) -> tuple[np.ndarray, np.ndarray]:
    """The components (x, 9 t) over the triangles where some entry is not 0:
    ``(C' (x, 9 u), triangles (u,) int32)``."""
    x = C.shape[0]
    C3 = C.reshape(x, t, 9)
    tri = np.flatnonzero((C3 != 0).any(axis=(0, 2))).astype(np.int32)
    return np.ascontiguousarray(C3[:, tri].reshape(x, 9 * tri.size)), tri


def save_model(model: DeformationModel, path, *, overwrite: bool = False) -> None:
    """Write ``model`` to ``path`` (``.npz``), atomically.

    Raises
    ------
    BadFileError
        ``path`` does not end in ``.npz``, exists (without ``overwrite``), or
        its folder does not exist.
    """
    path = os.fspath(path)
    if not path.endswith(".npz"):
        raise BadFileError(f"{path}: a model file must end in .npz")
    arrays = model_arrays(model)
    arrays["format"] = np.array(MODEL_FORMAT)
    with atomic_file(path, overwrite=overwrite) as tmp:
        with zipfile.ZipFile(tmp, "w", allowZip64=True) as zf:
            for key, value in arrays.items():
                buf = io.BytesIO()
                npy_format.write_array(buf, np.asanyarray(value), allow_pickle=False)
                info = zipfile.ZipInfo(key + ".npy", date_time=_ZIP_TIME)
                if key in _STORED:
                    zf.writestr(info, buf.getbuffer(), compress_type=zipfile.ZIP_STORED)
                else:
                    zf.writestr(info, buf.getbuffer(), compress_type=zipfile.ZIP_DEFLATED, compresslevel=_ZLIB_LEVEL)


def read_arrays(path: str) -> dict:
    """Every array of the ``.npz`` at ``path`` (no pickles), or BadModelError.

    The sizes are checked before anything is allocated: the members' sizes in
    the zip directory (at most :data:`_MAX_UNCOMPRESSED` in all) and, in each
    member's ``.npy`` header, the array's size against the member's.
    """
    if not os.path.isfile(path):
        raise BadModelError(f"{path}: no such model file")
    try:
        with zipfile.ZipFile(path) as zf:
            size = sum(i.file_size for i in zf.infolist())
            if size > _MAX_UNCOMPRESSED:
                raise BadModelError(f"{path}: not a model file (it unpacks to {size / 2**30:.0f} GiB)")
            for info in zf.infolist():
                _check_member(zf, info, path)
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except OSError as exc:  # (no permission, an I/O error: the OS's reason, without the path again)
        raise BadModelError(f"{path}: not a readable model file ({one_line(exc.strerror or str(exc))})") from None
    except (ValueError, zipfile.BadZipFile, EOFError, KeyError) as exc:
        raise BadModelError(f"{path}: not a readable model file ({one_line(str(exc))})") from None


def _check_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, path: str) -> None:
    """A member is an ``.npy`` array of plain numbers or strings whose header
    claims no more data than the member holds (ValueError where its header
    is not an ``.npy`` header)."""
    with zf.open(info) as f:
        version = npy_format.read_magic(f)
        if version == (1, 0):
            shape, _, dtype = npy_format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, _, dtype = npy_format.read_array_header_2_0(f)
        else:
            raise BadModelError(f"{path}: not a model file (member {info.filename}: .npy format {version})")
    if dtype.hasobject:
        raise BadModelError(f"{path}: not a model file (member {info.filename} holds Python objects)")
    nbytes = math.prod(shape) * dtype.itemsize
    if nbytes > info.file_size:
        raise BadModelError(
            f"{path}: not a model file (member {info.filename} claims an array of {nbytes} bytes "
            f"in {info.file_size} bytes)"
        )


def load_model(path) -> DeformationModel:
    """Read and check a model file written by :func:`save_model`.

    Raises
    ------
    BadModelError
        missing, unreadable, not a model, another format version, or arrays
        of the wrong shape or with non-finite values.
    """
    path = os.fspath(path)
    data = read_arrays(path)
    if "format" not in data or str(data["format"]) != MODEL_FORMAT:
        raise BadModelError(f"{path}: not a {MODEL_FORMAT} file")
    return model_from_arrays(data, path)


def model_from_arrays(data: dict, path: str) -> DeformationModel:
    """A model from a model file's arrays (:func:`model_arrays`), checked."""
    fv = data.get("format_version")
    ver = int(fv) if fv is not None and fv.shape == () else -1
    if ver != MODEL_VERSION:
        raise BadModelError(
            f"{path}: model format version {ver}; this program reads version {MODEL_VERSION}: "
            "learn the model again (gst learn, or the Learn Deformation Model filter)"
        )
    need = set(FLOAT_ARRAYS) | {"style_names", "ridge_alpha", "valid_count", "fallback", "field_counts"}
    need |= {"component_triangles"}
    need |= {f"body_{k}" for k in _BODY_KEYS} | {f"param_{k}" for k in _PARAM_KEYS}
    missing = sorted(need - set(data))
    if missing:
        raise BadModelError(f"{path}: model file lacks " + ", ".join(missing))
    _check_kinds(data, path)
    _check_arrays(data, path)

    def scalar(a):
        v = a.item()
        return None if v == "" else v

    t = data["mean"].shape[0]
    floats = {k: data[k] for k in FLOAT_ARRAYS}
    floats["components"] = spread_components(data["components"], data["component_triangles"], t)
    return DeformationModel(
        **floats,
        style_names=data["style_names"],
        ridge_alpha=float(data["ridge_alpha"]),
        valid_count=data["valid_count"],
        fallback=data["fallback"],
        bodies={k: scalar(data[f"body_{k}"]) for k in _BODY_KEYS},
        params={k: scalar(data[f"param_{k}"]) for k in _PARAM_KEYS},
        source=path,
        field_counts=data["field_counts"].astype(np.int32),
        **_tuning(data, path),
    )


#: the kinds of number (numpy's ``dtype.kind``) of the arrays other than FLOAT_ARRAYS
_KINDS = {
    "style_names": ("U", "strings"),
    "valid_count": ("iu", "integers"),
    "fallback": ("b", "booleans"),
    "field_counts": ("iu", "integers"),
    "component_triangles": ("iu", "integers"),
    "ridge_alpha": ("f", "a float"),
    "body_standard_vertices": ("iu", "an integer"),
    "body_standard_faces": ("iu", "an integer"),
    "body_target_vertices": ("iu", "an integer"),
    "body_target_faces": ("iu", "an integer"),
}


def _check_kinds(data: dict, path: str) -> None:
    """The arrays other than the float ones hold what they should, and the
    scalars (``ridge_alpha``, ``body_*``, ``param_*``) are single values."""
    for k, (kinds, what) in _KINDS.items():
        if data[k].dtype.kind not in kinds:
            raise BadModelError(f"{path}: {k} is of type {data[k].dtype}, expected {what}")
    for k in ["ridge_alpha"] + [f"body_{b}" for b in _BODY_KEYS] + [f"param_{p}" for p in _PARAM_KEYS]:
        if data[k].shape != ():
            raise BadModelError(f"{path}: {k} has shape {data[k].shape}, expected a single value")


def _check_arrays(data: dict, path: str) -> None:
    """The arrays' shapes agree with each other and hold finite numbers."""

    def bad(what: str) -> BadModelError:
        return BadModelError(f"{path}: {what}")

    for k in FLOAT_ARRAYS:
        a = data[k]
        if a.dtype.kind != "f" or not np.isfinite(a).all():
            raise bad(f"array {k} is not finite floats")
    t = data["mean"].shape[0] if data["mean"].ndim == 2 else -1
    k_ = data["style_names"].shape[0] if data["style_names"].ndim == 1 else -1
    x = data["components"].shape[0] if data["components"].ndim == 2 else -1
    n = data["field_points"].shape[0] if data["field_points"].ndim == 2 else -1
    tri = data["component_triangles"]
    u = tri.shape[0] if tri.ndim == 1 else -1
    if u >= 0 and u and (tri.min() < 0 or tri.max() >= max(t, 0) or (np.diff(tri) <= 0).any()):
        raise bad(f"component_triangles are not increasing indices of its {t} body triangles")
    shapes = {
        "mean": (t, 9),
        "components": (x, 9 * u),
        "singular_values": (x,),
        "train_coefficients": (k_, x),
        "body_transform": (t, 9),
        "valid_count": (t,),
        "fallback": (t,),
        "field_points": (n, 3),
        "field_displacements": (n, 3),
        "field_offsets": (n,),
        "field_counts": (k_,),
    }
    if min(t, k_, x, n, u) < 0 or t == 0:
        raise bad("its arrays do not have the shapes of a model")
    for name, shape in shapes.items():
        if data[name].shape != shape:
            raise bad(f"array {name} has shape {data[name].shape}, expected {shape}")
    p = data["feature_mean"].shape
    if (
        data["train_features"].shape != (k_,) + p
        or data["feature_scale"].shape != p
        or data["ridge_weights"].shape != p + (x,)
        or data["ridge_intercept"].shape != (x,)
    ):
        raise bad("its ridge-regression arrays do not fit its features and components")
    c = data["field_counts"]
    if c.dtype.kind not in "iu" or (c < 0).any() or int(c.sum()) != n:
        raise bad(f"field_counts do not give the {n} field samples of the {k_} styles")
    if data["body_standard_faces"].item() != t:
        raise bad(
            f"its transforms are of {t} body triangles, its standard body has {data['body_standard_faces'].item()}"
        )


def _tuning(data: dict, path: str) -> dict:
    """The tuning table, checked: ``{}`` where the file has none."""
    if "tuning_loose" not in data and "tuning_terms" not in data:
        return {}
    for k in ("tuning_loose", "tuning_terms"):
        if k not in data:
            raise BadModelError(f"{path}: model file lacks {k}")
    n_styles = len(data["style_names"])
    if any(data[k].dtype.kind not in "fiu" for k in ("tuning_loose", "tuning_terms", "tuning_anchor") if k in data):
        raise BadModelError(f"{path}: its tuning table is not numbers")
    c = np.asarray(data["tuning_loose"], dtype=np.float64)
    T = np.asarray(data["tuning_terms"], dtype=np.float64)
    if (
        c.ndim != 1
        or c.size == 0
        or not (np.isfinite(c).all() and (c > 0).all())
        or T.shape != (n_styles, c.size)
        or (T[np.isfinite(T)] < 0).any()
        or np.isinf(T).any()
    ):
        raise BadModelError(f"{path}: its tuning table is not {n_styles} styles by {c.size} candidates of terms >= 0")
    out = {"tuning_loose": c, "tuning_terms": T}
    if "tuning_anchor" in data:
        a = np.asarray(data["tuning_anchor"], dtype=np.float64)
        if a.shape != c.shape or not (np.isfinite(a).all() and (a >= 0).all()):
            raise BadModelError(f"{path}: its tuning table's tight anchor lengths are not {c.size} lengths >= 0")
        out["tuning_anchor"] = a
    return out
