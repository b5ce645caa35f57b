"""Replaying a filter script on a MeshSet, and writing a run's output folder.

Used by ``gst run`` (:func:`run_script_to_folder`) and by every ``gst
batch`` job; holds no geometry.

A script is bound completely before anything runs, so a bad script fails
before any work is done.  Our filters (looked up by display name in the
registry) run through :func:`gst_filters.apply_filter`; MeshLab built-ins
through pymeshlab's ``apply_filter`` with only the stated parameters.

Output folder (``write_outputs``), built in a temporary folder beside it and
renamed into place when complete (:func:`gst_filters.io.atomic.staging_folder`):

* ``project.mlp`` and ``NN_<label>.ply`` per layer (see :mod:`runner.mlp`);
* ``results.json``: each filter's returned values and the layers (no times,
  no absolute paths: the same bytes on every run);
* ``timings.json``: seconds per filter, load and save;
* ``.gst-output``: the marker of a ``gst run`` output folder
  (:func:`gst_filters.io.atomic.check_output_folder`: only such a folder,
  or an empty one, is replaced).

A file a script saves (a RichSaveFile parameter) is written into the output
folder: its path is relative and stays inside it, which
:func:`bind_script` checks before anything runs.
"""

from __future__ import annotations

import math
import os
import re
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import pymeshlab

import gst_filters
from gst_filters.errors import BadFileError, BadMeshError, BadParameterError, BadScriptError, GSTError
from gst_filters.io.atomic import OUTPUT_MARKER, check_output_folder, dump_json, staging_folder, write_text
from gst_filters.registry import (
    Absolute,
    OpenFileParam,
    Percentage,
    SaveFileParam,
    get_filter_by_display_name,
)
from runner.builtins import builtin_params, find_builtin, unknown_filter_error
from runner.mlp import layer_file_name, load_meshes, load_project, mesh_ids, read_project, save_project
from runner.mlx import FilterScript, mlx_to_params, read_script

__all__ = [
    "Step",
    "bind_script",
    "run_steps",
    "jsonable",
    "write_outputs",
    "RESULTS_FORMAT",
    "run_script_to_folder",
    "script_inputs",
]

RESULTS_FORMAT = "gst-run-results"


@dataclass
class Step:
    """One bound filter of a script."""

    index: int
    display_name: str
    python_name: str
    kind: str  # "gst" or "pymeshlab"
    params: dict[str, Any]
    line: int
    stated: dict[str, Any] = field(default_factory=dict)
    total: int = 0
    files: dict[str, str] = field(default_factory=dict)
    """python name -> "open" or "save" for file parameters"""


def bind_script(script: FilterScript | str) -> list[Step]:
    """Bind every filter of ``script`` (a FilterScript or a path) to its implementation."""
    if not isinstance(script, FilterScript):
        script = read_script(script)
    steps = []
    for i, sf in enumerate(script.filters):
        desc = get_filter_by_display_name(sf.name)
        if desc is not None:
            params = mlx_to_params(desc, sf, script.path)
            saves = {p.mlx_name for p in desc.params if isinstance(p, SaveFileParam)}
            files = {
                p.name: ("save" if isinstance(p, SaveFileParam) else "open")
                for p in desc.params
                if isinstance(p, OpenFileParam) and p.name in params
            }
            steps.append(Step(i, sf.name, desc.name, "gst", params, sf.line, files=files))
        else:
            bf = find_builtin(sf.name)
            if bf is None:
                raise unknown_filter_error(f"{script.path}:{sf.line}", sf.name)
            params = builtin_params(bf, sf, script.path)
            by_mlx = {p.mlx_name: p.python_name for p in bf.params}
            saves = {q.name for q in sf.params if q.rich_type == "RichSaveFile"}
            files = {
                by_mlx[q.name]: ("save" if q.rich_type == "RichSaveFile" else "open")
                for q in sf.params
                if q.rich_type in ("RichOpenFile", "RichSaveFile")
            }
            steps.append(Step(i, sf.name, bf.python_name, "pymeshlab", params, sf.line, files=files))
        for q in sf.params:
            if q.name in saves:
                _check_save_path(q.value, f"{script.path}:{q.line}: filter '{sf.name}': parameter '{q.name}'")
    for s in steps:
        s.stated = {k: jsonable(v) for k, v in s.params.items()}
        s.total = len(steps)
    return steps


#: the names a run writes itself into its output folder (besides the layers, ``NN_<label>.ply``)
_RUN_FILES = ("project.mlp", "results.json", "timings.json", OUTPUT_MARKER, "COMPLETE")
_LAYER_FILE = re.compile(r"\d{2,}_.*\.ply")


def _check_save_path(value: Any, where: str) -> None:
    """BadScriptError where a file a script saves would not be a new file
    inside the output folder: an absolute path, a path that leaves the
    folder (``..``), the folder itself, or a name the run writes itself."""
    if not isinstance(value, str) or not value:
        return  # (the filter says what it needs)
    if os.path.isabs(value):
        raise BadScriptError(f"{where}: {value!r} is an absolute path; a script saves only inside the output folder")
    key = os.path.normpath(value)
    if key == os.pardir or key.startswith(os.pardir + os.sep):
        raise BadScriptError(f"{where}: {value!r} leaves the output folder; a script saves only inside it")
    if key == os.curdir:
        raise BadScriptError(f"{where}: {value!r} names the output folder itself, not a file")
    if key in _RUN_FILES or _LAYER_FILE.fullmatch(key):
        raise BadScriptError(f"{where}: {value!r} is a file the run writes itself")


def jsonable(v: Any) -> Any:
    """A JSON-serialisable form of a filter result or parameter value."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else str(f)
    if isinstance(v, str) or v is None:
        return v
    if isinstance(v, Percentage):
        return {"percentage": v.value}
    if isinstance(v, Absolute):
        return {"absolute": v.value}
    cls = type(v).__name__
    if cls == "PercentageValue":
        return {"percentage": float(v.value())}
    if cls in ("PureValue", "AbsoluteValue"):
        return {"absolute": float(v.value())}
    if cls == "Color":
        return [int(v.red()), int(v.green()), int(v.blue()), int(v.alpha())]
    return repr(v)


def _file_params(steps: list[Step], script_dir: str, save_dir: str) -> list[dict]:
    """Each step's parameters with relative file paths resolved.

    A relative save path is taken inside ``save_dir`` (the run's output
    folder, so the file is part of the atomic output); a relative open path
    names the file an earlier step of this run saved under that name, or
    else a file relative to ``script_dir`` (the script's folder).
    """
    saved: dict[str, str] = {}
    out = []
    for s in steps:
        params = dict(s.params)
        for name, kind in s.files.items():
            v = params.get(name)
            if not isinstance(v, str) or not v or os.path.isabs(v):
                continue
            key = os.path.normpath(v)
            if kind == "save":
                params[name] = saved[key] = os.path.join(save_dir, key)
            else:
                params[name] = saved.get(key) or os.path.join(script_dir, key)
        out.append(params)
    return out


def run_steps(
    ms,
    steps: list[Step],
    script_path: str,
    on_step: Callable[[Step, str, float], None] | None = None,
    *,
    save_dir: str | None = None,
    script_dir: str | None = None,
) -> tuple[list[dict], list[float]]:
    """Apply ``steps`` to ``ms`` in order; return (results, seconds per step).

    ``on_step(step, phase, seconds)`` is called with phase "start" and "done".
    ``script_path`` names the script in messages; relative file paths: see
    :func:`_file_params` (``script_dir`` defaults to the folder of
    ``script_path``, ``save_dir`` to ``script_dir``).
    """
    script_dir = script_dir or os.path.dirname(os.path.abspath(script_path))
    resolved = _file_params(steps, script_dir, save_dir or script_dir)
    results, times = [], []
    for s, params in zip(steps, resolved):
        if on_step:
            on_step(s, "start", 0.0)
        t0 = time.perf_counter()
        where = f"{script_path}:{s.line}: filter '{s.display_name}'"
        try:
            if s.kind == "gst":
                out = gst_filters.apply_filter(ms, s.python_name, **params)
            else:
                out = ms.apply_filter(s.python_name, **params)
        except (pymeshlab.PyMeshLabException, RuntimeError) as exc:
            # (pymeshlab raises RuntimeError too, e.g. for an expression it cannot parse)
            msg = " ".join(str(exc).split())
            who = f"pymeshlab's {s.python_name}" if s.kind != "gst" else f"filter '{s.python_name}'"
            raise BadMeshError(f"{where}: {who} failed: {msg}") from None
        except BadParameterError as exc:
            raise BadScriptError(f"{where}: {exc}") from None
        except GSTError as exc:
            raise type(exc)(f"{where}: {exc}") from None
        dt = time.perf_counter() - t0
        times.append(dt)
        results.append(jsonable(out if out is not None else {}))
        if on_step:
            on_step(s, "done", dt)
    return results, times


def script_inputs(steps: list[Step], script_dir: str) -> list[str]:
    """The files and folders the steps open that the run does not save
    itself (resolved as :func:`_file_params` resolves them): inputs that
    an output folder may not be, nor hold."""
    saved: set[str] = set()
    out = []
    for s in steps:
        for name, kind in s.files.items():
            v = s.params.get(name)
            if not isinstance(v, str) or not v:
                continue
            key = os.path.normpath(v)
            if kind == "save":
                saved.add(key)
            elif os.path.isabs(v) or key not in saved:
                out.append(v if os.path.isabs(v) else os.path.join(script_dir, key))
    return out


def run_script_to_folder(
    script_path: str,
    outdir: str,
    *,
    project_path: str | None = None,
    meshes: tuple[str, ...] = (),
    force: bool = False,
    on_step: Callable[[Step, str, float], None] | None = None,
) -> dict:
    """Replay ``script_path`` on a project or on meshes; write ``outdir`` atomically.

    Parameters
    ----------
    script_path : str
        the filter script (.mlx).
    outdir : str
        the output folder (see the module docstring); built beside itself
        and renamed into place when complete.
    project_path : str, optional
        a MeshLab project (.mlp) to start from; or else
    meshes : tuple of str
        mesh files, one layer each, in order.
    force : bool
        replace an existing ``outdir`` (once the new one is complete), where
        it is empty or an earlier ``gst run`` output.
    on_step : callable, optional
        ``on_step(step, phase, seconds)``, see :func:`run_steps`.

    Returns
    -------
    dict
        the results document (what ``results.json`` holds).

    Raises
    ------
    BadFileError
        neither or both of ``project_path`` and ``meshes``; ``outdir`` may
        not be written (:func:`gst_filters.io.atomic.check_output_folder`:
        e.g. an input, a folder holding one, a folder of other files); an
        unreadable input.
    OutputExistsError
        ``outdir`` exists and not ``force``.
    GSTError
        a bad script, or a filter that fails on the data (nothing is written).
    """
    if bool(project_path) == bool(meshes):
        raise BadFileError("give either a project or one or more meshes")
    steps = bind_script(script_path)
    layer_files = [L.filename for L in read_project(project_path).layers] if project_path else list(meshes)
    script_dir = os.path.dirname(os.path.abspath(script_path))
    inputs = [script_path, project_path, *layer_files, *script_inputs(steps, script_dir)]
    outdir = check_output_folder(outdir, kind="run", inputs=inputs, force=force)
    t0 = time.perf_counter()
    project = None
    if project_path:
        ms, project = load_project(project_path)
        names = [os.path.basename(project_path)]
    else:
        ms = pymeshlab.MeshSet()
        load_meshes(ms, meshes)
        names = [os.path.basename(m) for m in meshes]
    load_s = time.perf_counter() - t0
    with staging_folder(outdir, replace=force, marker="run") as tmp:
        # files the script saves (relative names, checked by bind_script) go into the output folder
        results, times = run_steps(ms, steps, script_path, on_step, save_dir=tmp)
        return write_outputs(
            tmp,
            ms,
            steps,
            results,
            times,
            project=project,
            script_name=os.path.basename(script_path),
            inputs=names,
            extra_timings={"load_seconds": round(load_s, 6), "total_seconds": round(time.perf_counter() - t0, 6)},
        )


def write_outputs(
    folder: str,
    ms,
    steps: list[Step],
    results: list[dict],
    times: list[float],
    *,
    project=None,
    script_name: str,
    inputs: list[str],
    extra_timings: dict | None = None,
) -> dict:
    """Write project, layers, results.json and timings.json into ``folder``
    (an empty folder); return the results document.  A filter result's
    ``timings`` (seconds per stage) go to timings.json, so that results.json
    is the same bytes on every run."""
    stages = [r.get("timings") if isinstance(r, dict) else None for r in results]
    results = [{k: v for k, v in r.items() if k != "timings"} if isinstance(r, dict) else r for r in results]
    t0 = time.perf_counter()
    save_project(ms, os.path.join(folder, "project.mlp"), project=project)
    save_s = time.perf_counter() - t0
    hidden = project.hidden if project is not None else set()
    layers = []
    for pos, lid in enumerate(mesh_ids(ms)):
        m = ms.mesh(lid)
        layers.append(
            {
                "index": pos,
                "label": m.label(),
                "file": layer_file_name(pos, m.label()),
                "vertices": int(m.vertex_number()),
                "faces": int(m.face_number()),
                "visible": lid not in hidden,
            }
        )
    doc = {
        "format": RESULTS_FORMAT,
        "version": 1,
        "script": script_name,
        "inputs": inputs,
        "filters": [
            {
                "index": s.index,
                "display_name": s.display_name,
                "name": s.python_name,
                "kind": s.kind,
                "params": s.stated,
                "result": _relative_paths(r, folder),
            }
            for s, r in zip(steps, results)
        ],
        "layers": layers,
    }
    write_text(os.path.join(folder, "results.json"), dump_json(doc), overwrite=True)
    timing = {
        "filters": [
            {
                "index": s.index,
                "display_name": s.display_name,
                "seconds": round(t, 6),
                **({"stages": {k: round(float(v), 6) for k, v in st.items()}} if st else {}),
            }
            for s, t, st in zip(steps, times, stages)
        ],
        "save_seconds": round(save_s, 6),
    }
    timing.update(extra_timings or {})
    write_text(os.path.join(folder, "timings.json"), dump_json(timing), overwrite=True)
    return doc


def _relative_paths(v: Any, folder: str) -> Any:
    """Filter results with paths inside the (temporary) output folder made
    relative to it, so results.json does not depend on where it was built."""
    if isinstance(v, dict):
        return {k: _relative_paths(x, folder) for k, x in v.items()}
    if isinstance(v, list):
        return [_relative_paths(x, folder) for x in v]
    if isinstance(v, str) and os.path.isabs(v):
        rel = os.path.relpath(v, folder)
        if not rel.startswith(".."):
            return rel.replace(os.sep, "/")
    return v
