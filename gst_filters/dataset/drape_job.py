"""One drape from files to files (used by ``gst drape`` and the dataset build).

Reads a body (sample name or mesh file) and a pattern (.npz placed pattern
or .json spec), drapes it, checks the gates (pymeshlab self-intersections
included) and writes the garment as binary PLY with per-vertex stretch as
quality and custom attribute ``stretch``; statistics go to a JSON file.
Both writes are atomic.  A failed drape writes no mesh: its statistics
(``"status": "failed"``) are still written when a stats path is given, and
:class:`~gst_filters.errors.DrapeFailedError` is raised.
"""

from __future__ import annotations

import json
import os

from gst_filters.drape.params import DrapeParams
from gst_filters.drape.solver import drape
from gst_filters.errors import BadFileError, DrapeFailedError
from gst_filters.io.atomic import check_output_file, write_text
from gst_filters.io.bodies import load_body
from gst_filters.io.mesh import write_mesh
from gst_filters.io.placed import pattern_input
from gst_filters.self_intersection import self_intersecting_faces

__all__ = ["write_json_atomic", "drape_files", "write_drape"]


def write_json_atomic(path, obj, *, overwrite: bool = False) -> None:
    """UTF-8 JSON, keys sorted, 2-space indent, newline at the end; atomic
    (:func:`gst_filters.io.atomic.write_text`).  Unlike
    :func:`~gst_filters.io.atomic.write_json` it accepts a NaN (written as
    ``NaN``).

    Raises
    ------
    BadFileError
        ``path`` exists and ``overwrite`` is False, or its folder does not exist.
    """
    write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n", overwrite=overwrite)


def write_drape(
    path, result, *, overwrite: bool = False, stretch_attribute: bool = True, single_precision: bool = False
) -> None:
    """The draped garment as binary PLY: stretch as vertex quality and, with
    ``stretch_attribute``, a second copy as the named attribute ``stretch``
    (the dataset leaves it out: 8 bytes a vertex, and writes
    ``single_precision``: 16 more)."""
    write_mesh(
        path,
        result.V,
        result.F,
        quality=result.vertex_stretch,
        attributes={"stretch": result.vertex_stretch} if stretch_attribute else None,
        overwrite=overwrite,
        single_precision=single_precision,
    )


def drape_files(
    pattern_path,
    body,
    out_path,
    *,
    stats_path=None,
    params: DrapeParams | None = None,
    edge_length_m: float = 0.015,
    coarse_vertices: int | None = None,
    vertices: int | None = None,
    arm_placement: str = "axis",
    overwrite: bool = False,
    progress=None,
) -> dict:
    """Drape ``pattern_path`` on ``body`` and write ``out_path`` (+ stats).

    Returns the drape statistics.  Raises BadFileError (existing outputs
    without ``overwrite``, an output that is an input or the other output,
    unreadable inputs) before any simulation, and DrapeFailedError after
    writing the failed statistics.
    """
    inputs = [os.fspath(p) for p in (pattern_path, body) if os.path.isfile(os.fspath(p))]
    for p in (out_path, stats_path):
        if p is not None:
            check_output_file(p, inputs=inputs, overwrite=overwrite)
    if stats_path is not None and os.path.realpath(os.fspath(stats_path)) == os.path.realpath(os.fspath(out_path)):
        raise BadFileError(f"{out_path}: the garment and its statistics would be the same file")
    BV, BF = load_body(body)
    pattern = pattern_input(
        pattern_path,
        BV,
        BF,
        edge_length_m=edge_length_m,
        coarse_vertices=coarse_vertices,
        vertices=vertices,
        arm_placement=arm_placement,
    )
    res = drape(
        pattern, BV, BF, params, self_intersections=self_intersecting_faces, raise_on_failure=False, progress=progress
    )
    stats = dict(res.stats)
    stats["pattern"] = os.path.basename(os.fspath(pattern_path))
    stats["body"] = os.path.basename(os.fspath(body))
    if res.status == "ok":
        write_drape(out_path, res, overwrite=overwrite)
    if stats_path is not None:
        write_json_atomic(stats_path, stats, overwrite=overwrite)
    if res.status != "ok":
        raise DrapeFailedError("drape failed: " + "; ".join(res.failures))
    return stats
