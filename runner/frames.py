"""A folder of frames: meshes over time, a MeshLab project of the key poses,
a report and the timings (``gst pose ...``; docs/poses.md, "The frames
folder").

:func:`write_frames_folder` writes every mesh as binary PLY with its vertex
quality, ``project.mlp`` with one layer per key pose (``runner.mlp``'s
format), ``report.json`` (deterministic: the same inputs give the same
bytes) and ``times.json`` (the wall-clock times, apart), into a folder that
appears complete or not at all (``gst_filters.io.atomic.staging_folder``,
marked as ``pose`` output).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from gst_filters.errors import BadFileError
from gst_filters.io.atomic import OutputExistsError, check_output_folder, staging_folder, write_json, write_text
from gst_filters.io.mesh import write_mesh
from runner.mlp import ProjectLayer, project_text

__all__ = ["OUTPUT_KIND", "FrameMesh", "frame_file", "keypose_file", "check_frames_folder", "write_frames_folder"]

#: the output kind of a frames folder (its ``.gst-output`` marker)
OUTPUT_KIND = "pose"


@dataclass
class FrameMesh:
    """One mesh of a frames folder: its file name in the folder, vertices,
    triangles, vertex quality (or None), 32-bit floats (the frames) or
    64-bit (the key poses)."""

    file: str
    V: np.ndarray
    F: np.ndarray
    quality: np.ndarray | None = None
    single_precision: bool = False


def frame_file(index: int, prefix: str = "frame") -> str:
    """``frame_0000.ply`` of frame 0."""
    return f"{prefix}_{index:04d}.ply"


def keypose_file(name: str, prefix: str = "keypose") -> str:
    """``keypose_NAME.ply`` of key pose NAME."""
    return f"{prefix}_{name}.ply"


def check_frames_folder(out, *, inputs=(), force: bool = False) -> str:
    """``out`` as an absolute path where a frames folder may be written
    (``check_output_folder`` of kind :data:`OUTPUT_KIND`); an existing one
    only with ``force``, in the command's words."""
    try:
        return check_output_folder(out, kind=OUTPUT_KIND, inputs=inputs, force=force)
    except OutputExistsError as exc:
        raise BadFileError(f"{exc.path}: exists; use --force to replace it") from None


def write_frames_folder(out, meshes, layers, report: dict, timings: dict, *, force: bool = False) -> None:
    """Write a frames folder.

    Parameters
    ----------
    out : str
        the folder (checked with :func:`check_frames_folder` first).
    meshes : iterable of FrameMesh
        every mesh, written in this order.
    layers : list of (label, file)
        the project's layers, each a mesh of ``meshes``.
    report : dict
        ``report.json`` (no times in it, so that its bytes repeat).
    timings : dict
        ``times.json``, with ``write_s`` (the meshes, the project and the
        report) added.
    force : bool
        replace an existing frames folder.
    """
    t0 = time.perf_counter()
    with staging_folder(out, replace=force, marker=OUTPUT_KIND) as tmp:
        for m in meshes:
            write_mesh(
                os.path.join(tmp, m.file),
                m.V,
                m.F,
                quality=m.quality,
                single_precision=m.single_precision,
            )
        proj = [ProjectLayer(label, os.path.join(tmp, file)) for label, file in layers]
        write_text(os.path.join(tmp, "project.mlp"), project_text(proj, tmp))
        write_json(os.path.join(tmp, "report.json"), report)
        write_json(os.path.join(tmp, "times.json"), dict(timings, write_s=round(time.perf_counter() - t0, 3)))
