"""Replaying a filter script on a MeshSet, and writing a run's output folder.

Used by ``gst run`` and by every ``gst batch`` job; holds no geometry.

A script is bound completely before anything runs, so a bad script fails
before any work is done.  Our filters (looked up by display name in the
registry) run through :func:`gst_filters.apply_filter`; MeshLab built-ins
through pymeshlab's ``apply_filter`` with only the stated parameters.

Output folder (``write_outputs``), built in a temporary folder beside it and
renamed into place when complete:

* ``project.mlp`` and ``NN_<label>.ply`` per layer (see :mod:`runner.mlp`);
* ``results.json``: each filter's returned values and the layers (no times,
  no absolute paths: the same bytes on every run);
* ``timings.json``: seconds per filter, load and save.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from gst_filters.errors import BadFileError, BadMeshError, BadParameterError, BadScriptError, GSTError

from runner.builtins import builtin_params, find_builtin, unknown_filter_error
from runner.mlx import FilterScript, mlx_to_params, read_script

__all__ = ["Step", "bind_script", "run_steps", "jsonable", "dump_json", "write_outputs",
           "RESULTS_FORMAT", "prepare_output_dir", "publish_dir"]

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
    from gst_filters.registry import get_filter_by_display_name

    if not isinstance(script, FilterScript):
        script = read_script(script)
    from gst_filters.registry import OpenFileParam, SaveFileParam

    steps = []
    for i, sf in enumerate(script.filters):
        desc = get_filter_by_display_name(sf.name)
        if desc is not None:
            params = mlx_to_params(desc, sf, script.path)
            files = {p.name: ("save" if isinstance(p, SaveFileParam) else "open")
                     for p in desc.params if isinstance(p, OpenFileParam) and p.name in params}
            steps.append(Step(i, sf.name, desc.name, "gst", params, sf.line, files=files))
            continue
        bf = find_builtin(sf.name)
        if bf is None:
            raise unknown_filter_error(f"{script.path}:{sf.line}", sf.name)
        params = builtin_params(bf, sf, script.path)
        by_mlx = {p.mlx_name: p.python_name for p in bf.params}
        files = {by_mlx[q.name]: ("save" if q.rich_type == "RichSaveFile" else "open")
                 for q in sf.params if q.rich_type in ("RichOpenFile", "RichSaveFile")}
        steps.append(Step(i, sf.name, bf.python_name, "pymeshlab", params, sf.line, files=files))
    for s in steps:
        s.stated = {k: jsonable(v) for k, v in s.params.items()}
        s.total = len(steps)
    return steps


def jsonable(v: Any) -> Any:
    """A JSON-serialisable form of a filter result or parameter value."""
    from gst_filters.registry import Absolute, Percentage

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


def dump_json(obj: Any) -> str:
    """Deterministic JSON text (sorted keys, 2-space indent, trailing newline)."""
    return json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"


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


def run_steps(ms, steps: list[Step], script_path: str,
              on_step: Callable[[Step, str, float], None] | None = None,
              *, save_dir: str | None = None,
              script_dir: str | None = None) -> tuple[list[dict], list[float]]:
    """Apply ``steps`` to ``ms`` in order; return (results, seconds per step).

    ``on_step(step, phase, seconds)`` is called with phase "start" and "done".
    ``script_path`` names the script in messages; relative file paths: see
    :func:`_file_params` (``script_dir`` defaults to the folder of
    ``script_path``, ``save_dir`` to ``script_dir``).
    """
    import pymeshlab

    import gst_filters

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
        except pymeshlab.PyMeshLabException as exc:
            msg = " ".join(str(exc).split())
            raise BadMeshError(f"{where} (pymeshlab {s.python_name}) failed: {msg}") from None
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


def prepare_output_dir(outdir: str, force: bool) -> None:
    """Refuse an existing ``outdir`` unless ``force``; its parent must exist."""
    outdir = os.path.abspath(outdir)
    parent = os.path.dirname(outdir)
    if not os.path.isdir(parent):
        raise BadFileError(f"{outdir}: parent folder {parent} does not exist")
    if os.path.exists(outdir) and not force:
        raise BadFileError(f"{outdir}: exists; refusing to overwrite (use --force)")
    if os.path.exists(outdir) and not os.path.isdir(outdir):
        raise BadFileError(f"{outdir}: exists and is not a folder")


def temp_dir_beside(outdir: str) -> str:
    outdir = os.path.abspath(outdir)
    return tempfile.mkdtemp(prefix=f".{os.path.basename(outdir)}.tmp-", dir=os.path.dirname(outdir))


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def fix_modes(folder: str) -> None:
    """Give ``folder`` and its files the modes a plain mkdir/open would
    (temporary names are created private)."""
    um = _umask()
    os.chmod(folder, 0o777 & ~um)
    for dirpath, dirnames, filenames in os.walk(folder):
        for d in dirnames:
            os.chmod(os.path.join(dirpath, d), 0o777 & ~um)
        for f in filenames:
            os.chmod(os.path.join(dirpath, f), 0o666 & ~um)


def publish_dir(tmp: str, outdir: str, force: bool) -> None:
    """Rename the finished ``tmp`` folder to ``outdir`` (replacing it if ``force``)."""
    outdir = os.path.abspath(outdir)
    fix_modes(tmp)
    if os.path.exists(outdir):
        if not force:
            raise BadFileError(f"{outdir}: exists; refusing to overwrite (use --force)")
        trash = tempfile.mkdtemp(prefix=f".{os.path.basename(outdir)}.old-", dir=os.path.dirname(outdir))
        os.rename(outdir, os.path.join(trash, "old"))
        os.rename(tmp, outdir)
        shutil.rmtree(trash, ignore_errors=True)
    else:
        os.rename(tmp, outdir)


def write_outputs(folder: str, ms, steps: list[Step], results: list[dict], times: list[float],
                  *, project=None, script_name: str, inputs: list[str],
                  extra_timings: dict | None = None) -> dict:
    """Write project, layers, results.json and timings.json into ``folder``
    (an empty folder); return the results document."""
    from runner.mlp import _mesh_ids, layer_file_name, save_project

    t0 = time.perf_counter()
    save_project(ms, os.path.join(folder, "project.mlp"), project=project)
    save_s = time.perf_counter() - t0
    hidden = project.hidden if project is not None else set()
    layers = []
    for pos, lid in enumerate(_mesh_ids(ms)):
        m = ms.mesh(lid)
        layers.append({
            "index": pos,
            "label": m.label(),
            "file": layer_file_name(pos, m.label()),
            "vertices": int(m.vertex_number()),
            "faces": int(m.face_number()),
            "visible": lid not in hidden,
        })
    doc = {
        "format": RESULTS_FORMAT,
        "version": 1,
        "script": script_name,
        "inputs": inputs,
        "filters": [
            {"index": s.index, "display_name": s.display_name, "name": s.python_name,
             "kind": s.kind, "params": s.stated, "result": _relative_paths(r, folder)}
            for s, r in zip(steps, results)
        ],
        "layers": layers,
    }
    _write_text(os.path.join(folder, "results.json"), dump_json(doc))
    timing = {
        "filters": [{"index": s.index, "display_name": s.display_name, "seconds": round(t, 6)}
                    for s, t in zip(steps, times)],
        "save_seconds": round(save_s, 6),
    }
    timing.update(extra_timings or {})
    _write_text(os.path.join(folder, "timings.json"), dump_json(timing))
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


def _write_text(path: str, text: str) -> None:
    from gst_filters.io.mesh import atomic_path

    tmp = atomic_path(path)
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
