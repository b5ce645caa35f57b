"""Writing an evaluation into its folder (``gst evaluate -o OUT``): the
tables, the ``method`` meshes and the report, published at once
(:func:`gst_filters.io.atomic.staging_folder`) into a new folder or merged
into an earlier evaluation's (its marker ``.gst-output`` says so)."""

from __future__ import annotations

import os

import numpy as np

from gst_filters.errors import BadFileError
from gst_filters.evaluation.leave_one_out import Evaluation
from gst_filters.evaluation.report import write_report
from gst_filters.evaluation.tables import csv_text, markdown_text, times_markdown
from gst_filters.geometry.colormap import quality_to_rgba
from gst_filters.io import atomic
from gst_filters.io.atomic import staging_folder, write_json, write_text
from gst_filters.io.mesh import write_mesh

__all__ = ["OUTPUT_FILES", "check_output_folder", "write_evaluation"]

#: files :func:`write_evaluation` writes into its folder
OUTPUT_FILES = ("results.json", "results.csv", "table.md", "times.json", "times.md", "meshes", "report.html", "report")


def check_output_folder(out, *, force: bool = False, inputs=()) -> str:
    """``out`` as an absolute path where an evaluation may be written: a new
    folder, an empty one or an earlier evaluation's (merged into), as
    :func:`gst_filters.io.atomic.check_output_folder` checks it (``inputs``:
    the dataset).

    Raises
    ------
    BadFileError
        as :func:`gst_filters.io.atomic.check_output_folder` (e.g. ``out``
        is the dataset, a file, or a folder of other files); ``out`` holds
        evaluation output and not ``force``.
    """
    out = atomic.check_output_folder(out, kind="evaluation", inputs=inputs, force=force, into=True)
    clash = [f for f in OUTPUT_FILES if os.path.exists(os.path.join(out, f))]
    if clash and not force:
        raise BadFileError(f"{out}: already holds evaluation output ({', '.join(clash)}); refusing to overwrite")
    return out


def _write_meshes(folder: str, ev: Evaluation) -> None:
    """``meshes/<target>/<style>.ply``: the ``method`` result with its fold
    curvature as quality, colours and attributes."""
    for (t, s), m in sorted(ev.meshes.items()):
        d = os.path.join(folder, "meshes", t)
        os.makedirs(d, exist_ok=True)
        F = ev.dataset.garments[s][ev.dataset.standard_body][1]
        r = ev.fold_curvature[(t, s)]["method"].astype(np.float64)
        write_mesh(
            os.path.join(d, f"{s}.ply"),
            m["method"].astype(np.float64),
            F,
            quality=r,
            colors=quality_to_rgba(r, (-1.0, 1.0)),
            attributes={"fold_curvature": r, "fold_curvature_diff": np.abs(r - ev.fold_curvature[(t, s)]["standard"])},
        )


def write_evaluation(
    out, ev: Evaluation, *, force: bool = False, report: bool = True, renders: int = 3, log=None
) -> list[str]:
    """Write an evaluation into folder ``out``: built in a folder beside it
    and moved into place at the end (entries of an existing ``out`` that
    this does not write are kept), with the marker of an evaluation folder.

    Files: ``results.json`` (deterministic), ``results.csv``, ``table.md``,
    ``times.json`` and ``times.md`` (wall clock), ``meshes/<target>/<style>.ply``
    (the ``method`` result with fold-curvature quality and attributes),
    and with ``report`` ``report.html`` + ``report/*.png``
    (:func:`gst_filters.evaluation.report.write_report`; ``renders`` garments
    rendered per target).

    Returns
    -------
    list of str
        the paths written (of :data:`OUTPUT_FILES`).

    Raises
    ------
    BadFileError
        as :func:`check_output_folder`.
    """
    out = check_output_folder(out, force=force)
    res = ev.results
    with staging_folder(out, merge=True, marker="evaluation") as tmp:
        write_json(os.path.join(tmp, "results.json"), res)
        write_text(os.path.join(tmp, "results.csv"), csv_text(res))
        write_text(os.path.join(tmp, "table.md"), markdown_text(res))
        write_json(os.path.join(tmp, "times.json"), ev.times)
        write_text(os.path.join(tmp, "times.md"), times_markdown(res, ev.times))
        _write_meshes(tmp, ev)
        if report:
            write_report(tmp, ev, renders=renders, log=log)
    return [os.path.join(out, f) for f in OUTPUT_FILES if os.path.exists(os.path.join(out, f))]
