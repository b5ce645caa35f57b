"""The file of a model for any body (:class:`~gst_filters.transfer.any_body.AnyBodyModel`).

Layout (``np.savez_compressed``, no pickles): ``format`` =
``"gst-any-body-model"``, ``any_version`` = :data:`ANY_BODY_VERSION`; the
base per-pair model's arrays (:func:`~gst_filters.io.model_file.model_arrays`,
format version 8) under the prefix ``base_``; ``family_names`` (B,),
``family_bodies`` (B, n_b, 3) float32, ``family_displacements`` (B, N, 3)
float32, ``sample_triangles`` (N,) int32, ``weights_radius``, ``weights_ridge`` and
``family_imputed`` (B, k) bool (the failed drapes whose motion is imputed).
:func:`load_any_model` reads either kind of model file.
"""

from __future__ import annotations

import os

import numpy as np

from gst_filters.errors import BadFileError, BadModelError
from gst_filters.io.atomic import atomic_file
from gst_filters.io.model_file import MODEL_FORMAT, load_model, model_arrays, model_from_arrays, read_arrays
from gst_filters.transfer.any_body import AnyBodyModel
from gst_filters.transfer.model import DeformationModel

__all__ = ["ANY_BODY_FORMAT", "ANY_BODY_VERSION", "save_any_body_model", "load_any_model"]

ANY_BODY_FORMAT = "gst-any-body-model"
ANY_BODY_VERSION = 1


def save_any_body_model(model: AnyBodyModel, path, *, overwrite: bool = False) -> None:
    """Write ``model`` to ``path`` (``.npz``), atomically."""
    path = os.fspath(path)
    if not path.endswith(".npz"):
        raise BadFileError(f"{path}: a model file must end in .npz")
    arrays = {f"base_{k}": v for k, v in model_arrays(model.base).items()}
    arrays.update(
        format=np.array(ANY_BODY_FORMAT),
        any_version=np.array(ANY_BODY_VERSION, dtype=np.int32),
        family_names=np.asarray(model.names, dtype=str),
        family_bodies=np.ascontiguousarray(model.bodies, dtype=np.float32),
        family_displacements=np.ascontiguousarray(model.displacements, dtype=np.float32),
        sample_triangles=np.asarray(model.sample_triangles, dtype=np.int32),
        weights_radius=np.array(float(model.radius)),
        weights_ridge=np.array(float(model.ridge)),
    )
    if model.imputed is not None:
        arrays["family_imputed"] = np.asarray(model.imputed, dtype=bool)
    with atomic_file(path, overwrite=overwrite) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)


def load_any_model(path) -> DeformationModel | AnyBodyModel:
    """A per-pair model file or a model file for any body, read and checked.

    Raises
    ------
    BadModelError
        missing, unreadable, neither kind of model, another version, or
        arrays that do not fit together.
    """
    path = os.fspath(path)
    data = read_arrays(path)
    fmt = str(data["format"]) if "format" in data and data["format"].shape == () else ""
    if fmt == MODEL_FORMAT:
        return load_model(path)
    if fmt != ANY_BODY_FORMAT:
        raise BadModelError(f"{path}: not a {MODEL_FORMAT} or {ANY_BODY_FORMAT} file")
    ver = data.get("any_version")
    if ver is None or ver.shape != () or int(ver) != ANY_BODY_VERSION:
        raise BadModelError(
            f"{path}: any-body model version {ver}; this program reads version {ANY_BODY_VERSION}: "
            "learn the model again"
        )
    need = ("family_names", "family_bodies", "family_displacements", "sample_triangles", "weights_radius")
    missing = [k for k in need + ("weights_ridge",) if k not in data]
    if missing:
        raise BadModelError(f"{path}: model file lacks " + ", ".join(missing))
    base = model_from_arrays({k[5:]: v for k, v in data.items() if k.startswith("base_")}, path)
    names, bodies, disp, tri = (data[k] for k in need[:4])
    B, N = names.shape[0] if names.ndim == 1 else -1, base.field_points.shape[0]
    nb, t = int(base.bodies["standard_vertices"]), int(base.bodies["standard_faces"])
    if (
        names.dtype.kind != "U"
        or B < 1
        or bodies.shape != (B, nb, 3)
        or disp.shape != (B, N, 3)
        or tri.shape != (N,)
        or tri.dtype.kind not in "iu"
        or (N and (tri.min() < 0 or tri.max() >= t))
    ):
        raise BadModelError(f"{path}: its family arrays do not fit its {N} samples and {nb}-vertex bodies")
    for k in ("family_bodies", "family_displacements"):
        if data[k].dtype.kind != "f" or not np.isfinite(data[k]).all():
            raise BadModelError(f"{path}: array {k} is not finite floats")
    imputed = data.get("family_imputed")
    if imputed is not None and (imputed.dtype.kind != "b" or imputed.shape != (B, base.style_names.shape[0])):
        raise BadModelError(f"{path}: family_imputed is not one flag per family body and style")
    radius, ridge = float(data["weights_radius"]), float(data["weights_ridge"])
    if not (np.isfinite(radius) and np.isfinite(ridge) and radius >= 0 and ridge >= 0):
        raise BadModelError(f"{path}: its weights' radius and ridge must be numbers >= 0")
    return AnyBodyModel(
        base=base,
        names=names,
        bodies=bodies,
        displacements=disp,
        sample_triangles=tri.astype(np.int32),
        radius=radius,
        ridge=ridge,
        source=path,
        imputed=imputed,
    )
