"""Skin-weight files: a garment's skinning weights as an ``.npz`` beside it,
and the rig of the body they were carried from.

A skin-weight file (``GARMENT_skin.npz`` beside ``GARMENT.ply``,
:func:`skin_weights_path`) holds

* ``format`` (the string ``gst-skin-weights``) and ``version`` (1);
* ``bones`` (g, k) int64 and ``weights`` (g, k) float64: each garment
  vertex's bones (indices into ``bone_labels``) and weights, rows in [0, 1]
  summing to 1;
* ``matched`` (g,) bool: the vertices bound by their closest body point
  (:mod:`gst_filters.poses.weights`; the others were inpainted);
* ``bone_labels`` (b,) str: the rig's bone names, so that a reader can
  check the weights against the rig it poses the garment with;
* ``stats`` (a JSON string): the transfer's counts and settings.

It is written atomically with fixed zip timestamps (the same weights give
the same bytes) and validated on load (:class:`BadFileError` naming the
file and what is wrong).

:func:`load_body_rig` reads a body's rig: a sample body's name, or the path
of a ``NAME_rig.npz`` (the layout :func:`gst_filters.io.bodies.load_rig`
returns).

On a MeshLab layer (and in a PLY written from it) the weights are
per-vertex scalar attributes, :func:`skin_weight_attributes`; a PLY's
attributes come back with :func:`skin_weights_from_attributes` (single
precision keeps a bone index exact and a weight to about 1e-7, renormalised).
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from gst_filters.errors import BadFileError
from gst_filters.io.atomic import check_new_file
from gst_filters.io.bodies import FAMILY_BODIES, load_rig, save_npz_deterministic
from gst_filters.poses.weights import SkinWeights

__all__ = [
    "SKIN_FORMAT",
    "SKIN_VERSION",
    "RIG_KEYS",
    "skin_weights_path",
    "save_skin_weights",
    "load_skin_weights",
    "load_body_rig",
    "attribute_names",
    "skin_weight_attributes",
    "skin_weights_from_attributes",
]

SKIN_FORMAT = "gst-skin-weights"
SKIN_VERSION = 1
#: the arrays of a rig file (:func:`gst_filters.io.bodies.load_rig`)
RIG_KEYS = ("bone_labels", "bone_parents", "bone_poses", "vertex_bone_indices", "vertex_bone_weights")
_KEYS = ("format", "version", "bones", "weights", "matched", "bone_labels", "stats")


def skin_weights_path(garment_path) -> Path:
    """``GARMENT_skin.npz`` beside the garment file ``GARMENT.EXT``."""
    p = Path(os.fspath(garment_path))
    return p.with_name(p.stem + "_skin.npz")


def save_skin_weights(path, sw: SkinWeights, bone_labels, *, overwrite: bool = True) -> str:
    """Write ``sw`` to ``path``; returns the path.

    Raises
    ------
    BadFileError
        weights that would not load back (checked before anything is
        written), an existing file without ``overwrite``, or a folder that
        cannot be written.
    """
    path = os.fspath(path)
    check_new_file(path, overwrite=overwrite)
    labels = np.asarray([str(s) for s in np.asarray(bone_labels).reshape(-1).tolist()])
    arrays = {
        "format": np.asarray(SKIN_FORMAT),
        "version": np.asarray(SKIN_VERSION, dtype=np.int64),
        "bones": np.ascontiguousarray(sw.bones, dtype=np.int64),
        "weights": np.ascontiguousarray(sw.weights, dtype=np.float64),
        "matched": np.ascontiguousarray(sw.matched, dtype=bool),
        "bone_labels": labels,
        "stats": np.asarray(json.dumps(sw.stats, sort_keys=True)),
    }
    _check_arrays(arrays, path)
    try:
        save_npz_deterministic(path, arrays)
    except OSError as exc:
        raise BadFileError(f"{path}: cannot write the skin weights: {exc.strerror or exc}") from None
    return path


def load_skin_weights(path, *, n_vertices: int | None = None, bone_labels=None) -> SkinWeights:
    """Read a skin-weight file.

    Parameters
    ----------
    n_vertices : int, optional
        the garment's vertex count, which the file must have.
    bone_labels : sequence of str, optional
        the rig's bone names, which the file's must equal.

    Raises
    ------
    BadFileError
        a missing, unreadable or malformed file, or one that does not fit
        the garment or the rig.
    """
    path = os.fspath(path)
    arrays = _read_npz(path, "skin weights")
    missing = [k for k in _KEYS if k not in arrays]
    if missing:
        raise BadFileError(f"{path}: not a skin-weight file (missing {', '.join(missing)})")
    _check_arrays(arrays, path)
    g = arrays["bones"].shape[0]
    if n_vertices is not None and g != int(n_vertices):
        raise BadFileError(f"{path}: skin weights for {g} vertices, but the garment has {int(n_vertices)}")
    labels = [str(s) for s in arrays["bone_labels"].tolist()]
    if bone_labels is not None:
        want = [str(s) for s in np.asarray(bone_labels).reshape(-1).tolist()]
        if labels != want:
            raise BadFileError(
                f"{path}: the skin weights name {len(labels)} bones, not the rig's {len(want)} "
                f"(first difference at bone {_first_difference(labels, want)})"
            )
    try:
        stats = json.loads(str(arrays["stats"]))
    except ValueError:
        raise BadFileError(f"{path}: the skin weights' stats are not JSON") from None
    return SkinWeights(
        bones=arrays["bones"].astype(np.int64),
        weights=arrays["weights"].astype(np.float64),
        matched=arrays["matched"].astype(bool),
        stats=stats if isinstance(stats, dict) else {},
    )


def _first_difference(a: list, b: list) -> int:
    for i, (x, y) in enumerate(zip(a, b)):
        if x != y:
            return i
    return min(len(a), len(b))


def _read_npz(path: str, what: str) -> dict:
    if not os.path.isfile(path):
        raise BadFileError(f"{path}: {what} file not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise BadFileError(f"{path}: not a readable .npz {what} file ({' '.join(str(exc).split())})") from None


def _check_arrays(a: dict, path: str) -> None:
    """The layout and values of a skin-weight file (module notes)."""
    if a["format"].shape != () or str(a["format"]) != SKIN_FORMAT:
        raise BadFileError(f"{path}: format is not {SKIN_FORMAT!r}")
    if a["version"].shape != () or int(a["version"]) != SKIN_VERSION:
        raise BadFileError(f"{path}: skin-weight file version {a['version']!r}, this tool reads {SKIN_VERSION}")
    bones, weights, matched, labels = a["bones"], a["weights"], a["matched"], a["bone_labels"]
    if bones.ndim != 2 or bones.shape != weights.shape or bones.shape[1] < 1 or bones.shape[0] < 1:
        raise BadFileError(f"{path}: bones {bones.shape} and weights {weights.shape} must be one (g, k) shape")
    if matched.shape != (bones.shape[0],) or matched.dtype != bool:
        raise BadFileError(f"{path}: 'matched' must be {bones.shape[0]} booleans, got {matched.shape} {matched.dtype}")
    if not np.issubdtype(bones.dtype, np.integer) or not np.issubdtype(weights.dtype, np.floating):
        raise BadFileError(f"{path}: bones must be integers and weights floats, got {bones.dtype} and {weights.dtype}")
    if labels.ndim != 1 or labels.dtype.kind != "U" or labels.size < 1:
        raise BadFileError(f"{path}: 'bone_labels' must be a list of bone names")
    if bones.min() < 0 or bones.max() >= labels.size:
        raise BadFileError(f"{path}: bone indices span {bones.min()}..{bones.max()}, the rig has {labels.size} bones")
    if not np.isfinite(weights).all() or weights.min() < 0 or weights.max() > 1 + 1e-9:
        raise BadFileError(f"{path}: weights must be finite and in [0, 1]")
    bad = np.abs(weights.sum(axis=1) - 1.0) > 1e-6
    if bad.any():
        raise BadFileError(
            f"{path}: the weights of {int(bad.sum())} vertices do not sum to 1 (first: vertex {int(np.argmax(bad))})"
        )
    if a["stats"].shape != () or a["stats"].dtype.kind != "U":
        raise BadFileError(f"{path}: 'stats' must be a JSON string")


def load_body_rig(name_or_path) -> dict:
    """A body's rig: a sample body's name (its shipped ``NAME_rig.npz``) or
    the path of a rig file; the arrays of :data:`RIG_KEYS`.

    Raises
    ------
    BadFileError
        a missing or malformed rig file.
    """
    src = os.fspath(name_or_path)
    if src in FAMILY_BODIES:
        return load_rig(src)
    arrays = _read_npz(src, "rig")
    missing = [k for k in RIG_KEYS if k not in arrays]
    if missing:
        raise BadFileError(f"{src}: not a rig file (missing {', '.join(missing)})")
    b = arrays["bone_labels"].shape[0]
    idx, w = arrays["vertex_bone_indices"], arrays["vertex_bone_weights"]
    if (
        arrays["bone_parents"].shape != (b,)
        or arrays["bone_poses"].shape != (b, 4, 4)
        or idx.ndim != 2
        or idx.shape != w.shape
        or not np.issubdtype(idx.dtype, np.integer)
    ):
        raise BadFileError(f"{src}: the rig's arrays do not fit together ({b} bones)")
    if idx.size and (idx.min() < 0 or idx.max() >= b):
        raise BadFileError(f"{src}: a vertex names a bone outside 0..{b - 1}")
    if not np.isfinite(w).all() or not np.isfinite(arrays["bone_poses"]).all():
        raise BadFileError(f"{src}: the rig has non-finite values")
    return arrays


def attribute_names(k: int) -> list[str]:
    """``skin_bone_0 .. skin_bone_{k-1}``, ``skin_weight_0 ..`` and ``skin_matched``."""
    return [f"skin_bone_{j}" for j in range(k)] + [f"skin_weight_{j}" for j in range(k)] + ["skin_matched"]


def skin_weight_attributes(sw: SkinWeights) -> dict:
    """The skin weights as per-vertex scalars (doubles, as MeshLab stores
    them): ``skin_bone_J`` (the bone index), ``skin_weight_J`` (J = 0 .. k-1,
    heaviest first) and ``skin_matched`` (1 matched, 0 inpainted)."""
    out = {}
    for j in range(sw.bones.shape[1]):
        out[f"skin_bone_{j}"] = sw.bones[:, j].astype(np.float64)
    for j in range(sw.bones.shape[1]):
        out[f"skin_weight_{j}"] = sw.weights[:, j].astype(np.float64)
    out["skin_matched"] = sw.matched.astype(np.float64)
    return out


def skin_weights_from_attributes(attributes: dict, what: str, *, n_bones: int | None = None) -> SkinWeights:
    """The skin weights back from per-vertex scalars (a PLY's attributes,
    :func:`gst_filters.io.mesh.read_vertex_attributes`).

    Raises
    ------
    BadFileError
        no skin weights, or values that are not bone indices and weights
        (``what`` names the file or layer).
    """
    k = 0
    while f"skin_bone_{k}" in attributes and f"skin_weight_{k}" in attributes:
        k += 1
    if k == 0 or "skin_matched" not in attributes:
        raise BadFileError(f"{what}: no skin weights (attributes skin_bone_0, skin_weight_0, skin_matched)")
    B = np.stack([np.asarray(attributes[f"skin_bone_{j}"], dtype=np.float64) for j in range(k)], axis=1)
    W = np.stack([np.asarray(attributes[f"skin_weight_{j}"], dtype=np.float64) for j in range(k)], axis=1)
    if not np.isfinite(B).all() or np.any(B != np.round(B)) or B.min() < 0:
        raise BadFileError(f"{what}: the skin_bone attributes are not bone indices")
    if n_bones is not None and B.max() >= n_bones:
        raise BadFileError(f"{what}: a skin_bone attribute names bone {int(B.max())}, the rig has {n_bones} bones")
    if not np.isfinite(W).all() or W.min() < 0 or np.any(np.abs(W.sum(axis=1) - 1.0) > 1e-5):
        raise BadFileError(f"{what}: the skin_weight attributes are not weights summing to 1")
    return SkinWeights(
        bones=B.astype(np.int64),
        weights=W / W.sum(axis=1, keepdims=True),
        matched=np.asarray(attributes["skin_matched"]) > 0.5,
        stats={},
    )
