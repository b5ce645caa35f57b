"""Fuzzing the .mlx and .mlp readers: any mutation of a valid script or
project is either read (and bound to its filters) or refused with a
GSTError, one line; nothing else escapes.

A few thousand examples here (``GST_FUZZ_EXAMPLES``, default 1500 a
reader); ``scripts/fuzz`` runs as many as it is asked for.
"""

from __future__ import annotations

import os

import numpy as np
import pymeshlab
import pytest
from conftest import grid_mesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gst_filters.errors import GSTError
from gst_filters.io.mesh import write_mesh
from gst_filters.registry import all_filters
from runner.builtins import builtin_default_filter, find_builtin
from runner.engine import bind_script, run_steps
from runner.mlp import ProjectLayer, load_project, project_text
from runner.mlx import FilterScript, filter_to_mlx, parse_script, script_text

EXAMPLES = int(os.environ.get("GST_FUZZ_EXAMPLES", "1500"))
CHECKOUT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

#: values a mutation puts into an attribute
VALUES = (
    "",
    "-1",
    "0",
    "1.5",
    "1e400",
    "-1e400",
    "nan",
    "inf",
    "99999999999999999999",
    "true",
    "x",
    "../x.npz",
    "/abs/x.npz",
    "2:3",
    "RichMesh",
    "RichEnum",
    "\u00e9\u4e2d",
    "0x10",
    " 3 ",
    "1,2",
)
#: text a mutation inserts
TOKENS = (
    "<",
    ">",
    '"',
    "'",
    "&amp;",
    "&#0;",
    "&x;",
    '<filter name="X">',
    "</filter>",
    "<Param/>",
    "</Param>",
    '<Param name="Mesh" type="RichMesh" value="7"/>',
    "<!ENTITY e 'y'>",
    "<![CDATA[x]]>",
    "\x00",
    "\n",
    '<MLMesh label="x" filename="nope.ply"/>',
    "<MLMatrix44>1 0 0</MLMatrix44>",
    "</MeshGroup>",
    " ",
)
MUTATIONS = ("value", "delete", "insert", "duplicate", "truncate", "swap")


def _mutate(text: str, ops) -> str:
    for kind, at, pick in ops:
        if not text:
            break
        i = at % len(text)
        if kind == "value":
            q = text.find('"', i)
            r = text.find('"', q + 1) if q >= 0 else -1
            if r > q >= 0:
                text = text[: q + 1] + VALUES[pick % len(VALUES)] + text[r:]
        elif kind == "delete":
            text = text[:i] + text[i + 1 + pick % 40 :]
        elif kind == "insert":
            text = text[:i] + TOKENS[pick % len(TOKENS)] + text[i:]
        elif kind == "truncate":
            text = text[:i]
        else:
            lines = text.split("\n")
            a, b = i % len(lines), pick % len(lines)
            if kind == "duplicate":
                lines.insert(a, lines[b])
            else:
                lines[a], lines[b] = lines[b], lines[a]
            text = "\n".join(lines)
    return text


_ops = st.lists(
    st.tuples(st.sampled_from(MUTATIONS), st.integers(0, 10**6), st.integers(0, 10**4)), min_size=1, max_size=4
)


def _seed_scripts() -> list[str]:
    out = [script_text(FilterScript([filter_to_mlx(d)], "s.mlx")) for d in all_filters()]
    for name in ("tshirt_apple", "dress_pear", "gown_apple"):
        p = os.path.join(CHECKOUT, "sample_projects", name, "transfer.mlx")
        if os.path.isfile(p):
            out.append(open(p, encoding="utf-8").read())
    out.append(
        '<!DOCTYPE FilterScript>\n<FilterScript>\n <filter name="Discrete Curvatures">\n'
        '  <Param value="0" type="RichEnum" enum_val0="Mean Curvature" enum_val1="Gaussian Curvature" '
        'name="CurvatureType" enum_val3="ABS Curvature" enum_val2="RMS Curvature" enum_cardinality="4"/>\n'
        " </filter>\n</FilterScript>\n"
    )
    return out


SEED_SCRIPTS = _seed_scripts()


@pytest.mark.slow
@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, len(SEED_SCRIPTS) - 1), _ops)
def test_mutated_scripts_are_read_or_refused(seed, ops):
    text = _mutate(SEED_SCRIPTS[seed], ops)
    try:
        bind_script(parse_script(text, "fuzz.mlx"))
    except GSTError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, repr(msg)


@pytest.fixture(scope="module")
def project_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz_mlp")
    V, F = grid_mesh(5, 4)
    layers = []
    for i in range(2):
        p = os.path.join(d, f"{i}_m.ply")
        write_mesh(p, V + i, F)
        layers.append(ProjectLayer(f"m{i}", p))
    return str(d), project_text(layers, str(d))


@pytest.mark.slow
@settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(_ops)
def test_mutated_projects_are_read_or_refused(project_dir, ops):
    d, text = project_dir
    path = os.path.join(d, "fuzz.mlp")
    with open(path, "w", encoding="utf-8", errors="surrogatepass") as fh:
        fh.write(_mutate(text, ops))
    try:
        ms, _ = load_project(path, pymeshlab.MeshSet())
        for i in range(ms.mesh_number()):
            assert np.isfinite(ms.mesh(i).vertex_matrix()).all()
    except GSTError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, repr(msg)


#: cheap built-ins whose parameters include lengths (percentages): their
#: mutated scripts are also applied, to a small mesh
BUILTINS = (
    "Laplacian Smooth",
    "Merge Close Vertices",
    "Remove Isolated pieces (wrt Diameter)",
    "Simplification: Clustering Decimation",
    "Random Vertex Displacement",
    "Subdivision Surfaces: Midpoint",
    "Close Holes",
    "Discrete Curvatures",
)
SEED_BUILTINS = [
    script_text(FilterScript([builtin_default_filter(find_builtin(n))], "b.mlx"))
    for n in BUILTINS
    if find_builtin(n) is not None
]


@pytest.mark.slow
@settings(max_examples=max(EXAMPLES // 5, 50), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, len(SEED_BUILTINS) - 1), _ops)
def test_mutated_builtin_scripts_are_applied_or_refused(seed, ops):
    text = _mutate(SEED_BUILTINS[seed], ops)
    V, F = grid_mesh(8, 8)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F), "g")
    try:
        run_steps(ms, bind_script(parse_script(text, "fuzz.mlx")), "fuzz.mlx")
    except GSTError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, repr(msg)


def test_the_seeds_run_and_the_mutations_change_them():
    # (not vacuous: every seed binds, every built-in seed applies, and each
    # kind of mutation changes a seed)
    assert len(SEED_BUILTINS) == len(BUILTINS) and len(SEED_SCRIPTS) > len(all_filters())
    for text in SEED_SCRIPTS:
        assert bind_script(parse_script(text, "seed.mlx"))
    V, F = grid_mesh(8, 8)
    for text in SEED_BUILTINS:
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F), "g")
        results, _ = run_steps(ms, bind_script(parse_script(text, "seed.mlx")), "seed.mlx")
        assert len(results) == 1
    seed = SEED_SCRIPTS[0]
    for kind in MUTATIONS:
        assert _mutate(seed, [(kind, 40, 3)]) != seed, kind
