"""Poses' files: a body with its rig, a motion file, and the self-intersection
test of a posed body (MeshLab's).

:func:`load_posable_body` reads any body of the sample topology with a rig:
a sample name (its baked rig), a mesh file with ``NAME_rig.npz`` beside it
or a given rig file (``gst body make --rig``), or a body of the sample
topology without one (a fitted scan, ``gst body fit``), whose rig is
regressed from the body family (:func:`gst_filters.poses.rig_fit.regress_rig`).
:func:`load_motion` reads a library motion by name, a motion file (JSON,
docs/poses.md) or motion capture (BVH, retargeted onto the body's rig:
:mod:`gst_filters.poses.bvh`).
"""

from __future__ import annotations

import json
import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from gst_filters.errors import BadFileError, BadMeshError, BadParameterError, GSTError
from gst_filters.io.bodies import FAMILY_BODIES, load_body, load_rig, sample_body_path
from gst_filters.io.mesh import read_mesh
from gst_filters.poses.body import face_regions, self_intersection_report
from gst_filters.poses.bvh import bvh_motion_object, parse_bvh
from gst_filters.poses.kinematics import Rig
from gst_filters.poses.library import MOTIONS, get_motion
from gst_filters.poses.rig_fit import fit_joint_regressor, regress_rig
from gst_filters.poses.spec import Motion, parse_motion
from gst_filters.self_intersection import self_intersecting_faces

__all__ = [
    "RIG_KEYS",
    "load_rig_file",
    "rig_path_beside",
    "family_rigs",
    "rig_for_body",
    "load_posable_body",
    "load_motion",
    "bvh_motion",
    "posed_self_intersections",
]

#: the arrays of a rig file (``io.bodies.load_rig``)
RIG_KEYS = ("bone_labels", "bone_parents", "bone_poses", "vertex_bone_indices", "vertex_bone_weights")


def load_rig_file(path) -> Rig:
    """A rig from an ``.npz`` file of :data:`RIG_KEYS` (BadFileError naming
    the file and what is wrong)."""
    src = os.fspath(path)
    if not os.path.isfile(src):
        raise BadFileError(f"{src}: rig file does not exist")
    try:
        with np.load(src, allow_pickle=False) as z:
            missing = [k for k in RIG_KEYS if k not in z.files]
            if missing:
                raise BadFileError(f"{src}: not a rig file (no {', '.join(missing)})")
            arrays = {k: z[k] for k in RIG_KEYS}
    except BadFileError:
        raise
    except (OSError, ValueError, EOFError) as exc:
        raise BadFileError(f"{src}: not a rig file ({exc})") from None
    try:
        return Rig.from_arrays(arrays)
    except (GSTError, ValueError, TypeError) as exc:
        raise BadFileError(f"{src}: not a usable rig ({exc})") from None


def rig_path_beside(path) -> Path:
    """``NAME_rig.npz`` beside the body file ``NAME.ext``."""
    p = Path(path)
    return p.with_name(p.stem + "_rig.npz")


@lru_cache(maxsize=1)
def _family():
    """The baked family bodies with their rigs, their faces and the joint
    regressor fitted to them (read once a process)."""
    names = [n for n in FAMILY_BODIES if sample_body_path(n).is_file() and sample_body_path(n, "npz").is_file()]
    if not names:
        raise BadMeshError("no family bodies with rigs in sample_projects/bodies (run `gst body build-samples`)")
    faces = None
    family = {}
    for name in names:
        V, F = read_mesh(sample_body_path(name))
        faces = F if faces is None else faces
        family[name] = (V, Rig.from_arrays(load_rig(name)))
    Vs = np.stack([family[n][0] for n in names])
    Js = np.stack([family[n][1].joints() for n in names])
    return family, np.asarray(faces, dtype=np.int64), fit_joint_regressor(Vs, Js)


def family_rigs() -> dict:
    """name -> (V, Rig) of the baked family bodies."""
    return dict(_family()[0])


def rig_for_body(V, F, what: str, rig_path=None, report: dict | None = None) -> Rig:
    """The rig of the body ``(V, F)`` (``what``: its name in messages): the
    rig file ``rig_path`` where given; a family body's own rig where ``V``
    is that body; a rig regressed from the family for any other body of the
    sample topology.

    ``report`` is filled with ``rig`` (``file``, ``sample`` or
    ``regressed``), ``rig_file`` and, for a regressed rig, ``nearest`` (the
    family body whose orientations and weights it takes) and
    ``nearest_mean_distance_mm``.

    Raises
    ------
    BadMeshError
        a body of another topology without a rig file (it must be fitted
        onto the sample topology first), or a rig of another vertex count.
    BadFileError
        an unreadable rig file.
    """
    V = np.asarray(V, dtype=np.float64)
    rep: dict = {}
    if rig_path is not None:
        rig = load_rig_file(rig_path)
        rep.update(rig="file", rig_file=os.fspath(rig_path))
    else:
        family, faces, regressor = _family()
        n0 = len(next(iter(family.values()))[0])
        if V.shape[0] != n0 or not np.array_equal(np.asarray(F), faces):
            raise BadMeshError(
                f"{what}: has {V.shape[0]} vertices and {len(F)} triangles and no rig; the sample topology has "
                f"{n0} and {len(faces)}: fit it onto the sample topology first (gst body fit)"
            )
        same = next((n for n, (Vn, _) in family.items() if np.array_equal(Vn, V)), None)
        if same is not None:
            rig = family[same][1]
            # the file's name only: the report's bytes must not depend on where the checkout is
            rep.update(rig="sample", rig_file=sample_body_path(same, "npz").name)
        else:
            sub: dict = {}
            rig = regress_rig(V, family, regressor=regressor, report=sub)
            rep.update(rig="regressed", rig_file=None, **sub)
    if rig.n_vertices != V.shape[0]:
        raise BadMeshError(
            f"{what}: has {V.shape[0]} vertices, its rig {rep['rig_file']} skins {rig.n_vertices}; "
            "the rig belongs to another body"
        )
    if report is not None:
        report.update(rep)
    return rig


def load_posable_body(path_or_name, rig_path=None, report: dict | None = None):
    """A body and its rig.

    Parameters
    ----------
    path_or_name : str or path
        a family body's name or a body mesh file (closed, metres, A-pose).
    rig_path : str or path, optional
        its rig (``.npz``); default: the family body's rig, ``NAME_rig.npz``
        beside the file, or :func:`rig_for_body`'s.
    report : dict, optional
        filled with ``body`` (the source) and :func:`rig_for_body`'s facts.

    Returns
    -------
    V : (n, 3) float64, F : (m, 3) int64, rig : Rig

    Raises
    ------
    BadMeshError, BadFileError
        as :func:`~gst_filters.io.bodies.load_body` and :func:`rig_for_body`.
    """
    src = os.fspath(path_or_name)
    V, F = load_body(src)
    rep: dict = {"body": src}
    sample = rig_path is None and src in FAMILY_BODIES
    if sample:
        rig_path = sample_body_path(src, "npz")
    elif rig_path is None and rig_path_beside(src).is_file():
        rig_path = rig_path_beside(src)
    rig = rig_for_body(V, F, src, rig_path, rep)
    if sample:
        rep.update(rig="sample", rig_file=Path(rig_path).name)
    if report is not None:
        report.update(rep)
    return V, F, rig


def load_motion(name_or_path, rig_labels=None, *, rig: Rig | None = None, body=None, bvh_options=None) -> Motion:
    """A library motion by name, a motion file (``.json``: one motion
    object, docs/poses.md) or a BVH file (``.bvh``, retargeted onto ``rig``
    and the A-pose ``body`` vertices with ``bvh_options``,
    :func:`~gst_filters.poses.bvh.bvh_motion_object`'s settings); its bones
    checked against ``rig_labels`` (default: the rig's)."""
    src = os.fspath(name_or_path)
    if rig_labels is None and rig is not None:
        rig_labels = rig.labels
    if src in MOTIONS and not os.path.isfile(src):
        m = get_motion(src)
        if rig_labels is not None:
            unknown = sorted(set(m.bones()) - set(rig_labels))
            if unknown:
                raise BadParameterError(f"motion {src!r}: unknown bone {unknown[0]!r} for this rig")
        return m
    if src.lower().endswith(".bvh"):
        return parse_motion(bvh_motion(src, rig, body_V=body, **(bvh_options or {})), rig_labels, source=src)
    if not src.lower().endswith(".json"):
        if not os.path.exists(src):
            get_motion(src)  # the unknown name, with the valid ones
        raise BadFileError(f"{src}: a motion file must be a .json (or .bvh) file")
    try:
        with open(src, encoding="utf-8") as fh:
            obj = json.load(fh)
    except FileNotFoundError:
        raise BadFileError(f"{src}: motion file does not exist") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadFileError(f"{src}: not a JSON file ({exc})") from None
    return parse_motion(obj, rig_labels, source=src)


def bvh_motion(path, rig: Rig | None, **options) -> dict:
    """The motion object of a BVH file retargeted onto ``rig``
    (:func:`~gst_filters.poses.bvh.bvh_motion_object`; the motion named
    after the file)."""
    src = os.fspath(path)
    if rig is None:
        raise BadParameterError(f"{src}: motion capture needs the body's rig to be retargeted onto")
    try:
        with open(src, "rb") as fh:
            data = fh.read(_MAX_BVH_BYTES + 1)
    except FileNotFoundError:
        raise BadFileError(f"{src}: motion file does not exist") from None
    except OSError as exc:
        raise BadFileError(f"{src}: cannot be read ({exc.strerror or exc})") from None
    if len(data) > _MAX_BVH_BYTES:
        raise BadFileError(f"{src}: larger than {_MAX_BVH_BYTES // 2**20} MiB")
    if b"\x00" in data:
        raise BadFileError(f"{src}: not a BVH file (not text)")
    # (joint names in another encoding read as they can: the numbers are ASCII)
    text = data.decode("utf-8", errors="replace")
    bvh = parse_bvh(text, src)
    name = os.path.splitext(os.path.basename(src))[0]
    return bvh_motion_object(bvh, rig, name=name, source=src, **options)


#: the largest BVH file read (an hour of 120 Hz capture of a 30-joint body is about 250 MiB)
_MAX_BVH_BYTES = 512 * 2**20


def posed_self_intersections(V, F, rig: Rig, regions=None) -> dict:
    """:func:`~gst_filters.poses.body.self_intersection_report` of the
    faces MeshLab's test selects on the posed body ``(V, F)``."""
    if regions is None:
        regions = face_regions(rig, F)
    selected = self_intersecting_faces(V, F)
    return self_intersection_report(V, F, rig, selected, regions=regions)
