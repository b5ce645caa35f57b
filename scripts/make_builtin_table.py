"""Regenerate ``runner/data/pymeshlab_filters.json``: MeshLab display name ->
pymeshlab python name, with each filter's parameters (python name, MeshLab
name, Rich type, default) for the pinned pymeshlab version.

pymeshlab has no such table.  The route (each filter in its own
subprocess, since some filters abort the interpreter):

1. ``applied``: apply the filter by python name with its defaults to a small
   two-layer MeshSet (a sphere with quality, colour, a face selection and a
   cube); ``save_filter_script`` then writes the display name and every
   parameter with its MeshLab name, Rich type and value (the defaults as
   computed on that mesh).
2. The one-filter script is read back with ``load_filter_script`` and
   ``print_filter_script``, which gives the old pymeshlab id and the python
   parameter names and types; ``keys.txt`` (shipped with pymeshlab) maps the
   old id to the current python name, which must be the one we started from.
3. ``inferred``: a filter that cannot run on the test MeshSet (it needs
   rasters, textures, a GPU, ...) gets its display name from the strings of
   the plugin libraries, kept where step 2 maps it to the python name, and
   its parameters from ``print_filter_parameter_list``; MeshLab names are the
   plugin strings that equal the python name ignoring case, and Rich types
   follow the python types.  Those entries say ``"source": "inferred"``.

Usage (from the checkout, about 3-5 minutes on 2 cores)::

    .venv/bin/python scripts/make_builtin_table.py [-o runner/data/pymeshlab_filters.json] [-j N]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from importlib.metadata import version as dist_version

import numpy as np
import pymeshlab

from gst_filters.io.atomic import write_text

CHECKOUT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_OUT = os.path.join(CHECKOUT, "runner", "data", "pymeshlab_filters.json")


@contextlib.contextmanager
def _capture_fd1():
    """Capture everything written to file descriptor 1 (C++ and Python)."""
    sys.stdout.flush()
    saved = os.dup(1)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 1)
        box = {}
        try:
            yield box
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
            tmp.seek(0)
            box["text"] = tmp.read().decode("utf-8", "replace")


def _keys() -> dict[str, str]:
    path = os.path.join(os.path.dirname(pymeshlab.__file__), "keys.txt")
    out = {}
    with open(path) as f:
        for line in f:
            parts = line.split()
            if len(parts) == 2:
                out[parts[0]] = parts[1]
    return out


_LINE = re.compile(r"^\t(\w+) : (.+?) = (.*)$")


def _parse_printed_params(text: str) -> list[dict]:
    """``name : type = value`` lines of print_filter_script/print_filter_parameter_list."""
    out = []
    for line in text.splitlines():
        m = _LINE.match(line)
        if m:
            out.append({"name": m.group(1), "python_type": m.group(2), "python_default": m.group(3)})
    return out


def _printed_script(path: str) -> tuple[list[str], list[list[dict]]]:
    """Old ids and python parameters of the filters of script ``path``."""
    ms = pymeshlab.MeshSet()
    with _capture_fd1() as box:
        ms.load_filter_script(path)
        ms.print_filter_script()
    ids: list[str] = []
    params: list[list[dict]] = []
    for line in box["text"].splitlines():
        m = re.match(r"^(\d+): (\S+)$", line)
        if m:
            ids.append(m.group(2))
            params.append([])
        elif params:
            params[-1].extend(_parse_printed_params(line))
    return ids, params


def _test_meshset():
    ms = pymeshlab.MeshSet()
    ms.create_sphere(subdiv=2)
    m = ms.current_mesh()
    V = np.array(m.vertex_matrix(), dtype=np.float64)
    F = np.array(m.face_matrix(), dtype=np.int32)
    q = V[:, 2].copy()
    C = np.column_stack([(V + 1) / 2, np.ones(len(V))])
    ms.clear()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F, v_scalar_array=q, v_color_matrix=C), "sphere")
    ms.compute_selection_by_condition_per_face(condselect="(z0 > 0.5)")
    ms.create_cube()
    ms.set_current_mesh(0)
    return ms


def _second_meshset():
    """A textured, face-quality variant of the test MeshSet (second try)."""
    ms = _test_meshset()
    for f, kw in (
        ("compute_texcoord_parametrization_trivial_per_wedge", {}),
        ("compute_scalar_by_function_per_face", {"q": "x0"}),
        ("compute_color_from_scalar_per_face", {}),
    ):
        try:
            with _capture_fd1():
                ms.apply_filter(f, **kw)
        except Exception:  # noqa: BLE001 - best effort set-up
            pass
    return ms


def _rich_param(el: ET.Element) -> dict:
    a = dict(el.attrib)
    d: dict = {"mlx_name": a.pop("name"), "rich_type": a.pop("type")}
    a.pop("tooltip", None)
    d["description"] = a.pop("description", "")
    d["attributes"] = dict(sorted(a.items()))
    return d


def one(name: str, out_path: str) -> None:
    """Subprocess body: describe built-in ``name`` into ``out_path`` (JSON)."""
    rec: dict = {"python_name": name}
    with tempfile.TemporaryDirectory() as td:
        script = os.path.join(td, "one.mlx")
        el = None
        for make in (_test_meshset, _second_meshset):
            ms = make()
            ms.clear_filter_script()
            try:
                with _capture_fd1():
                    ms.apply_filter(name)
                ms.save_filter_script(script)
                root = ET.parse(script).getroot()
                filters = [f for f in root.findall("filter")]
                el = filters[-1] if filters else None
                rec.pop("apply_error", None)
                break
            except Exception as exc:  # noqa: BLE001 - any pymeshlab failure means "cannot apply here"
                text = str(exc).strip()
                rec["apply_error"] = text.splitlines()[0][:200] if text else type(exc).__name__
        if el is not None:
            rec["source"] = "applied"
            rec["display_name"] = el.get("name")
            rec["params"] = [_rich_param(p) for p in el.findall("Param")]
            one_script = os.path.join(td, "only.mlx")
            solo = ET.Element("FilterScript")
            solo.append(el)
            write_text(one_script, "<!DOCTYPE FilterScript>\n" + ET.tostring(solo, encoding="unicode"))
            ids, pparams = _printed_script(one_script)
            rec["old_id"] = ids[0] if ids else None
            py = pparams[0] if pparams else []
            by_lower = {p["name"]: p for p in py}
            same_order = len(py) == len(rec["params"])
            for i, p in enumerate(rec["params"]):
                q = by_lower.get(p["mlx_name"].lower())
                if q is None and same_order:
                    q = py[i]  # e.g. MeshLab 'lambda' is python 'lambda_'
                p["python_name"] = q["name"] if q else None
                p["python_type"] = q["python_type"] if q else None
        with _capture_fd1() as box:
            pymeshlab.print_filter_parameter_list(name)
        rec["python_params"] = _parse_printed_params(box["text"])
    write_text(out_path, json.dumps(rec), overwrite=True)


def _plugin_strings() -> list[str]:
    """Printable strings (length >= 3) of pymeshlab's filter plugin libraries."""
    d = os.path.join(os.path.dirname(pymeshlab.__file__), "lib", "plugins")
    out: set[str] = set()
    for fn in sorted(os.listdir(d)):
        if fn.endswith(".so"):
            with open(os.path.join(d, fn), "rb") as f:
                data = f.read()
            for m in re.finditer(rb"[\x20-\x7e]{3,120}", data):
                out.add(m.group(0).decode("ascii"))
    return sorted(out)


def _normalise(s: str) -> str:
    return re.sub(r"_+", "_", re.sub(r"[^a-z0-9]", "_", s.lower())).strip("_")


def _display_candidates(wanted: set[str], keys: dict[str, str]) -> dict[str, list[str]]:
    """python name -> plugin strings whose pymeshlab id maps to it."""
    strings = [s for s in _plugin_strings() if "<" not in s and "&" not in s and '"' not in s]
    norm_to_new = dict(keys)
    for n in wanted:
        norm_to_new.setdefault(n, n)
    cands = [s for s in strings if norm_to_new.get(_normalise(s)) in wanted and not re.fullmatch(r"[a-z0-9_]+", s)]
    if not cands:
        return {}
    with tempfile.TemporaryDirectory() as td:
        path = os.path.join(td, "cands.mlx")
        root = ET.Element("FilterScript")
        for s in cands:
            ET.SubElement(root, "filter", name=s)
        write_text(path, "<!DOCTYPE FilterScript>\n" + ET.tostring(root, encoding="unicode"))
        ids, _ = _printed_script(path)
    out: dict[str, list[str]] = {}
    for s, i in zip(cands, ids):
        new = keys.get(i, i)
        if new in wanted:
            out.setdefault(new, []).append(s)
    return out


_PY_TO_RICH = {
    "bool": "RichBool",
    "int": "RichInt",
    "float": "RichFloat",
    "str": "RichString",
    "PercentageValue": "RichAbsPerc",
    "Color": "RichColor",
    "numpy.ndarray[numpy.float64[4, 4]]": "RichMatrix44f",
    "numpy.ndarray[numpy.float64[3]]": "RichPosition",
    "float (bounded)": "RichDynamicFloat",
}


def _run_one(args):
    name, td = args
    out = os.path.join(td, name + ".json")
    cmd = [sys.executable, os.path.abspath(__file__), "--one", name, out]
    env = dict(os.environ, OMP_NUM_THREADS="1", QT_QPA_PLATFORM="offscreen")
    work = os.path.join(td, "cwd-" + name)  # some filters write files into the working folder
    os.makedirs(work, exist_ok=True)
    try:
        r = subprocess.run(cmd, capture_output=True, timeout=120, env=env, cwd=work)
        rc = r.returncode
    except subprocess.TimeoutExpired:
        rc = "timeout"
    if os.path.exists(out):
        with open(out) as f:
            return json.load(f)
    return {"python_name": name, "crash": str(rc)}


def build(jobs: int) -> dict:
    """The whole table: every pymeshlab filter described in its own
    subprocess (``jobs`` at a time), then the inferred entries completed."""
    keys = _keys()
    names = sorted(pymeshlab.filter_list())
    with tempfile.TemporaryDirectory() as td, ThreadPoolExecutor(jobs) as pool:
        recs = list(pool.map(_run_one, [(n, td) for n in names]))
    missing = {r["python_name"] for r in recs if r.get("source") != "applied"}
    cands = _display_candidates(missing, keys)
    filters = []
    for r in recs:
        if r.get("source") != "applied":
            c = sorted(cands.get(r["python_name"], []))
            if not c:
                r["source"] = "unmapped"
                r["display_candidates"] = c
                filters.append(r)
                continue
            r["source"] = "inferred"
            r["display_name"] = c[0]
            if len(c) > 1:
                r["display_aliases"] = c[1:]
            r["old_id"] = _normalise(c[0])
            r["params"] = []
            for p in r.get("python_params", []):
                r["params"].append(
                    {
                        "mlx_name": None,
                        "python_name": p["name"],
                        "python_type": p["python_type"],
                        "rich_type": _PY_TO_RICH.get(p["python_type"]),
                        "description": "",
                        "attributes": {},
                    }
                )
        else:
            new = keys.get(r.get("old_id"), r.get("old_id"))
            if new == r["python_name"]:
                r["id_check"] = "ok"
            elif r.get("old_id") not in keys:
                r["id_check"] = "id not in keys.txt (newer filter); mapped by applying it"
            else:
                r["id_check"] = f"MISMATCH: keys.txt maps {r.get('old_id')} to {new}"
        filters.append(r)
    _infer_mlx_names(filters)
    return {
        "format": "gst-pymeshlab-filters",
        "pymeshlab_version": dist_version("pymeshlab"),
        "generated_by": "scripts/make_builtin_table.py",
        "filters": sorted(filters, key=lambda r: r["python_name"]),
    }


def _infer_mlx_names(filters: list[dict]) -> None:
    """MeshLab names of the inferred entries' parameters: the plugin string
    that equals the python name ignoring case (the CamelCase one where
    there are several; none where that is still ambiguous)."""
    by_lower: dict[str, set[str]] = {}
    for s in _plugin_strings():
        if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", s):
            by_lower.setdefault(s.lower(), set()).add(s)
    for r in filters:
        if r["source"] == "inferred":
            for p in r["params"]:
                c = sorted(by_lower.get(p["python_name"], ()))
                camel = [x for x in c if x != x.lower()] or c
                p["mlx_name"] = camel[0] if len(camel) == 1 else None
                if len(camel) > 1:
                    p["mlx_name_candidates"] = camel


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("-o", "--output", default=DEFAULT_OUT)
    ap.add_argument("-j", "--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--one", nargs=2, metavar=("NAME", "OUT"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        one(*a.one)
        return 0
    table = build(a.jobs)
    write_text(a.output, json.dumps(table, indent=1, sort_keys=True) + "\n", overwrite=True)
    counts: dict[str, int] = {}
    for r in table["filters"]:
        counts[r["source"]] = counts.get(r["source"], 0) + 1
    print(f"{a.output}: {len(table['filters'])} filters, " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
