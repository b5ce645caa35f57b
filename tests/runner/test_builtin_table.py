"""runner/data/pymeshlab_filters.json: the display-name table of pymeshlab's
built-ins, checked against the installed pymeshlab and its generator
(scripts/make_builtin_table.py)."""

import json
import os
import subprocess
import sys
from importlib.metadata import version

import pymeshlab
import pytest

from runner.builtins import TABLE_PATH, builtin_default_filter, builtin_table, supported_builtins
from runner.engine import bind_script
from runner.mlx import RICH_TYPES, FilterScript, write_script

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
GENERATOR = os.path.join(REPO, "scripts", "make_builtin_table.py")

with open(TABLE_PATH) as f:
    TABLE = json.load(f)
BY_PY = {r["python_name"]: r for r in TABLE["filters"]}


def test_table_is_for_the_installed_pymeshlab():
    assert TABLE["format"] == "gst-pymeshlab-filters"
    assert TABLE["pymeshlab_version"] == version("pymeshlab")
    assert TABLE["generated_by"] == "scripts/make_builtin_table.py" and os.path.isfile(GENERATOR)
    assert sorted(BY_PY) == sorted(pymeshlab.filter_list())


def test_supported_entries_are_complete():
    sup = supported_builtins()
    assert len(sup) >= 250
    keys_path = os.path.join(os.path.dirname(pymeshlab.__file__), "keys.txt")
    keys = dict(line.split() for line in open(keys_path) if len(line.split()) == 2)
    for r in TABLE["filters"]:
        if r["source"] == "applied":
            # the old id pymeshlab gives the display name maps to this python name,
            # unless the filter is newer than keys.txt
            assert r["id_check"] == "ok" or r["old_id"] not in keys, r["python_name"]
            for p in r["params"]:
                assert p["mlx_name"] and p["python_name"] and p["rich_type"], (r["python_name"], p)
        if r["source"] in ("applied", "inferred"):
            assert builtin_table()[r["display_name"]].python_name == r["python_name"]
    known = set(RICH_TYPES) | {"RichShotf"}  # camera shots: not in scripts we accept
    assert {p["rich_type"] for r in TABLE["filters"] for p in r.get("params", [])} - {None} <= known


@pytest.mark.parametrize(
    "name", ["compute_scalar_by_discrete_curvature_per_vertex", "meshing_close_holes", "apply_coord_taubin_smoothing"]
)
def test_generator_reproduces_committed_entries(name, tmp_path):
    out = tmp_path / "one.json"
    subprocess.run(
        [sys.executable, GENERATOR, "--one", name, str(out)],
        cwd=str(tmp_path),
        env=dict(os.environ, PYTHONPATH=REPO),
        check=True,
        capture_output=True,
        timeout=120,
    )
    got = json.loads(out.read_text())
    want = BY_PY[name]
    assert got["display_name"] == want["display_name"]
    assert [(p["mlx_name"], p["python_name"], p["rich_type"], p["attributes"]) for p in got["params"]] == [
        (p["mlx_name"], p["python_name"], p["rich_type"], p["attributes"]) for p in want["params"]
    ]


def test_every_supported_builtin_exports_and_binds(tmp_path):
    """`gst script export` of each supported built-in gives a script that gst
    binds back to the same python name, with pymeshlab-typed values."""
    sup = supported_builtins()
    script = FilterScript([builtin_default_filter(b) for b in sup])
    path = tmp_path / "all.mlx"
    write_script(script, path)
    steps = bind_script(str(path))
    assert [s.python_name for s in steps] == [b.python_name for b in sup]
    assert all(s.kind == "pymeshlab" for s in steps)
    n_params = sum(len(s.params) for s in steps)
    assert n_params > 500
