"""PlacedPattern files (``.npz``) and the pattern input of the drape.

A placed pattern is saved as an uncompressed ``.npz`` with the arrays
``rest_uv, placed, faces, panel, seam_pairs`` and two JSON strings,
``panel_names`` and ``meta``; its coarse levels (``PlacedPattern.coarse``,
the drape's coarse start), if any, as the same arrays prefixed ``coarse1_``,
``coarse2_``, ... (coarsest last).  :func:`pattern_input` turns what a user
gives the drape (a saved PlacedPattern, or a JSON pattern spec placed on
the given body) into a :class:`PlacedPattern`.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from gst_filters.drape.placed import PlacedPattern
from gst_filters.errors import BadFileError
from gst_filters.io.atomic import atomic_file
from gst_filters.io.pattern_files import load_pattern, sample_pattern
from gst_filters.patterns.library import STYLES, style_names
from gst_filters.patterns.panel_mesh import (
    COARSE_VERTICES,
    add_coarse_levels,
    edge_length_for_vertex_count,
    mesh_pattern,
)
from gst_filters.patterns.place import place_pattern

__all__ = ["save_placed_pattern", "load_placed_pattern", "pattern_input"]

_ARRAYS = ("rest_uv", "placed", "faces", "panel", "seam_pairs")


def save_placed_pattern(path, p: PlacedPattern, *, overwrite: bool = False) -> None:
    """Write ``p`` (and its coarse levels) to ``path`` (.npz), atomically.

    Raises
    ------
    BadFileError
        ``path`` exists and ``overwrite`` is False, or its folder does not exist.
    """
    arrays: dict[str, Any] = {}
    for level, q in enumerate(p.levels()):
        pre = f"coarse{level}_" if level else ""
        arrays.update({pre + k: np.asarray(getattr(q, k)) for k in _ARRAYS})
        arrays[pre + "panel_names"] = np.array(json.dumps(list(q.panel_names)))
        arrays[pre + "meta"] = np.array(json.dumps(q.meta, sort_keys=True))
    with atomic_file(path, overwrite=overwrite) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)


def load_placed_pattern(path) -> PlacedPattern:
    """Read a PlacedPattern written by :func:`save_placed_pattern`."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise BadFileError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in _ARRAYS if k not in z.files]
            if missing:
                raise BadFileError(f"{path}: not a placed pattern (missing {', '.join(missing)})")
            levels = []
            level = 0
            while True:
                pre = f"coarse{level}_" if level else ""
                if level and pre + "rest_uv" not in z.files:
                    break
                missing = [pre + k for k in _ARRAYS if pre + k not in z.files]
                if missing:
                    raise BadFileError(f"{path}: coarse level {level} incomplete (missing {', '.join(missing)})")
                arrs = {k: z[pre + k] for k in _ARRAYS}
                names = json.loads(str(z[pre + "panel_names"])) if pre + "panel_names" in z.files else []
                meta = json.loads(str(z[pre + "meta"])) if pre + "meta" in z.files else {}
                levels.append(PlacedPattern(**arrs, panel_names=names, meta=meta))
                level += 1
    except (OSError, ValueError) as exc:
        raise BadFileError(f"{path}: cannot read placed pattern ({exc})") from None
    for fine, coarse in zip(levels, levels[1:]):
        fine.coarse = coarse
    return levels[0]


def pattern_input(
    path,
    body_V,
    body_F,
    *,
    edge_length_m: float = 0.015,
    coarse_vertices: int | None = None,
    vertices: int | None = None,
    arm_placement: str = "axis",
) -> PlacedPattern:
    """The PlacedPattern for a drape input file.

    ``.npz``: a saved PlacedPattern (used as is, with the coarse levels it
    was saved with).  ``.json``: a sewing pattern spec
    (:mod:`gst_filters.patterns`), triangulated at ``edge_length_m``
    (with the coarse levels of ``coarse_vertices``, default
    ``COARSE_VERTICES``; 0: none) and placed around the body.  A library
    style name (``tshirt_classic``, see ``gst pattern list``) is treated
    like its spec.  ``vertices`` (a spec or library style): a target vertex
    count instead of ``edge_length_m``, the edge length chosen as
    ``gst dataset build --vertices-for`` chooses it, so that one drape of
    a dataset can be made again, the same bytes (the edge length the
    manifest records is rounded, and a placement 1e-7 m off drapes
    differently).  ``arm_placement``: how sleeves are placed
    (:func:`~gst_filters.patterns.place_pattern`; a spec or library
    style only).
    """
    cv = COARSE_VERTICES if coarse_vertices is None else coarse_vertices
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".npz", ".json") and not os.path.exists(path):
        if path in STYLES:
            return _place(sample_pattern(path), body_V, body_F, edge_length_m, cv, vertices, arm_placement)
        raise BadFileError(
            f"{path}: not a placed pattern (.npz), a pattern spec (.json) nor a library style "
            f"({', '.join(style_names())})"
        )
    if ext == ".npz":
        if vertices is not None:
            raise BadFileError(
                f"{path}: a placed pattern is triangulated already; a vertex count applies to "
                "a pattern spec (.json) or a library style"
            )
        if arm_placement != "axis":
            raise BadFileError(
                f"{path}: a placed pattern is placed already; an arm placement applies to "
                "a pattern spec (.json) or a library style"
            )
        return load_placed_pattern(path)
    if ext == ".json":
        if not os.path.isfile(path):
            raise BadFileError(f"{path}: no such file")
        return _place(load_pattern(path), body_V, body_F, edge_length_m, cv, vertices, arm_placement)
    raise BadFileError(f"{path}: a pattern must be a placed pattern (.npz) or a pattern spec (.json)")


def _place(pattern, body_V, body_F, edge_length_m, coarse_vertices, vertices, arm_placement="axis"):
    if vertices is None:
        return place_pattern(
            pattern, body_V, body_F, edge_length_m, coarse_vertices=coarse_vertices, arm_placement=arm_placement
        )
    # as gst_filters.dataset.build.library_style_sources meshes a style given a count
    h_cm = edge_length_for_vertex_count(pattern, int(vertices))
    mesh = add_coarse_levels(pattern, mesh_pattern(pattern, h_cm), coarse_vertices)
    return place_pattern(pattern, body_V, body_F, mesh=mesh, arm_placement=arm_placement)
