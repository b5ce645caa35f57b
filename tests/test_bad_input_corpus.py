"""The bad-input corpus: every kind of bad input a hostile but fair user
gives, through the real commands (click's CliRunner, in-process) and the
filters (``gst_filters.apply_filter``), and, for permissions, the ``gst``
console script run as an unprivileged user.

Each case is a row of a table: the bad input it makes, the command, and the
one line it must give, ``error: <file or thing>: <problem>``, written from
the case itself (its path, its value, the documented rule; numbers the
case computes are computed here, from the input's own arrays).  Every case
asserts that line and nothing else on the output, exit code 2, and that
nothing was written or clobbered: the whole work folder (inputs, the
current folder, the would-be outputs, hidden temporaries) is the same tree
of names and bytes afterwards.

The inputs are tiny (a synthetic dataset of 122-vertex bodies and
112-vertex garments, a model learned on it), so the corpus runs in seconds.
"""

from __future__ import annotations

import errno
import hashlib
import io
import os
import shutil
import struct
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pymeshlab
import pytest
from click.testing import CliRunner
from conftest import ascii_ply, binary_ply, grid_mesh, ply_head

import gst_filters
from gst_filters.dataset.synthetic import make_sample
from gst_filters.drape.params import DrapeParams
from gst_filters.errors import GSTError
from gst_filters.evaluation.variants import _USAGE as VARIANT_USAGE
from gst_filters.io.bodies import FAMILY_BODIES
from gst_filters.io.model_file import MODEL_VERSION, save_model
from gst_filters.patterns import STYLES, style_names
from gst_filters.settings import public_settings, settings_of
from gst_filters.transfer.learn import build_training_set, fit_model
from runner.builtins import find_builtin, supported_builtins
from runner.cli import main
from runner.mlp import load_meshes
from runner.mlx import RICH_TYPES

REPO = Path(__file__).resolve().parent.parent
GST = REPO / ".venv" / "bin" / "gst"

FOLD = "Garment Style Transfer: Fold Curvature per Vertex"
APPLY = "Garment Style Transfer: Apply Garment Style Transfer"
LEARN = "Garment Style Transfer: Learn Deformation Model"
FOLD_PY = "compute_scalar_by_fold_curvature_per_vertex"
APPLY_PY = "apply_garment_style_transfer"
LEARN_PY = "compute_deformation_model"
SCRIPT = "<!DOCTYPE FilterScript>\n<FilterScript>\n{}\n</FilterScript>\n"  # the filter on line 3
MODES = "'mean', 'predicted', 'body', 'identity', 'field'"
#: MeshLab's integers are C++ ints
INT_RANGE = f"{-(2**31)}..{2**31 - 1}"
ENOENT = os.strerror(errno.ENOENT)
EACCES = os.strerror(errno.EACCES)

# the work folder's inputs (relative to it)
DS = "ds"
B = "ds/bodies/banana.ply"  # the standard body
T = "ds/bodies/pear.ply"  # the target body
G = "ds/garments/style_00/banana.ply"  # a garment on the standard body
G1T = "ds/garments/style_01/pear.ply"  # a garment on the target body
M = "m.npz"  # a model learned on ds
S = "s.mlx"  # fold curvature of layer 2
S_ANY = "any.mlx"  # a built-in that runs on any layers


# ---------------------------------------------------------------------------
# the inputs, built once; each case gets a copy of its own
@dataclass(frozen=True)
class Facts:
    """What the cases compute their messages from: the meshes of the work
    folder's files (as written: float64, exact) and the other model's."""

    Vb: np.ndarray
    Fb: np.ndarray
    Vt: np.ndarray
    Vg: np.ndarray
    Fg: np.ndarray
    V_apple: np.ndarray
    styles: int


def _learn(smp, target: str):
    Vs, F = smp.bodies["banana"]
    Vt, _ = smp.bodies[target]
    pairs = [(n, smp.styles[n]["banana"][0], smp.styles[n][target][0], smp.styles[n]["banana"][1]) for n in smp.styles]
    return fit_model(build_training_set(Vs, Vt, F, pairs), components=1)


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """The pristine work folder and its facts."""
    root = tmp_path_factory.mktemp("corpus") / "w"
    smp = make_sample(3, n_styles=3, targets=("pear",), body_res=(12, 10), garment_res=(14, 8))
    smp.write(root / DS)
    save_model(_learn(smp, "pear"), root / M)
    other = make_sample(4, n_styles=2, targets=("apple",), body_res=(12, 10), garment_res=(14, 8))
    (root / "bad").mkdir()
    save_model(_learn(other, "apple"), root / "bad" / "other.npz")
    (root / S).write_text(
        SCRIPT.format(f' <filter name="{FOLD}">\n  <Param name="Mesh" type="RichMesh" value="2"/>\n </filter>')
    )
    (root / S_ANY).write_text(SCRIPT.format(' <filter name="Remove Duplicate Vertices"/>'))
    for d, f, text in (("mine", "notes.txt", "mine"), ("cwd", "keep.txt", "keep")):
        (root / d).mkdir()
        (root / d / f).write_text(text)
    Vg, Fg = smp.styles["style_00"]["banana"]
    facts = Facts(
        Vb=smp.bodies["banana"][0],
        Fb=smp.bodies["banana"][1],
        Vt=smp.bodies["pear"][0],
        Vg=Vg,
        Fg=Fg,
        V_apple=other.bodies["apple"][0],
        styles=len(smp.styles),
    )
    return root, facts


@pytest.fixture
def work(base, tmp_path, monkeypatch):
    """A copy of the work folder, the current folder its cwd/."""
    src, facts = base
    w = tmp_path / "w"
    shutil.copytree(src, w, symlinks=True)
    monkeypatch.chdir(w / "cwd")
    return w, facts


def snapshot(root) -> dict:
    """{relative path: bytes, or None for a folder} of everything under
    ``root``, hidden entries included."""
    out: dict = {}
    for d, dirs, files in os.walk(root):
        for n in dirs:
            out[os.path.relpath(os.path.join(d, n), root)] = None
        for n in files:
            p = os.path.join(d, n)
            with open(p, "rb") as fh:
                out[os.path.relpath(p, root)] = fh.read()
    return out


# ---------------------------------------------------------------------------
# bad meshes: writers and their problems
def _data_bytes(data: bytes) -> int:
    return len(data) - (data.index(b"end_header\n") + len(b"end_header\n"))


def diagonal(V) -> float:
    return float(np.linalg.norm(V.max(0) - V.min(0)))


def metres(x: float) -> str:
    """A length as the plausibility messages give it: 3 significant digits, whole metres from 1 km."""
    return f"{x:.3g}" if x < 1000 else f"{x:.0f}"


def _nan_at(V, i, j=1, value=np.nan):
    V = np.array(V, dtype=float)
    V[i, j] = value
    return V


@dataclass(frozen=True)
class BadMesh:
    file: str  # its name in the work folder's bad/
    write: Callable | None  # (path, facts) -> None; None: the file is absent
    problem: Callable  # (path, facts) -> the problem, after "<path>: "


def _cut(n: int):
    """The garment's binary PLY cut ``n`` bytes after its header."""

    def write(p, f):
        data = binary_ply(f.Vg, f.Fg)
        p.write_bytes(data[: data.index(b"end_header\n") + 11 + n])

    return write


def _huge_header(p, f):
    data = ascii_ply(f.Vg[:3], f.Fg[:1])
    p.write_bytes(data.replace(b"element vertex 3\n", b"element vertex 2000000000\n"))


MESHES = {
    "missing": BadMesh("missing.ply", None, lambda p, f: "no such file"),
    "empty": BadMesh("empty.ply", lambda p, f: p.write_bytes(b""), lambda p, f: "cannot read mesh (the file is empty)"),
    "garbage": BadMesh(
        "garbage.ply",
        lambda p, f: p.write_bytes(bytes(range(256)) * 8),
        lambda p, f: "cannot read mesh (not a PLY file: it does not begin with 'ply')",
    ),
    "truncated": BadMesh(
        "truncated.ply",
        _cut(20),
        lambda p, f: (
            f"its PLY header claims {len(f.Vg)} vertices and {len(f.Fg)} faces, more than its 20 bytes of data can hold"
        ),
    ),
    "cut_in_faces": BadMesh(
        "cut.ply",
        lambda p, f: p.write_bytes(binary_ply(f.Vg, f.Fg)[:-10]),
        lambda p, f: "cannot read mesh (Unexpected EOF)",  # pymeshlab's own, on one line
    ),
    "nan_binary": BadMesh(
        "nan.ply",
        lambda p, f: p.write_bytes(binary_ply(_nan_at(f.Vg, 5), f.Fg)),
        lambda p, f: "vertex 5 has a non-finite coordinate",
    ),
    "inf_ascii": BadMesh(
        "inf.ply",
        lambda p, f: p.write_bytes(ascii_ply(_nan_at(_nan_at(f.Vg, 2, 0, np.inf), 7, 2, -np.inf), f.Fg)),
        lambda p, f: "vertex 2 has a non-finite coordinate (2 have one)",
    ),
    "huge_header": BadMesh(
        "huge.ply",
        _huge_header,
        lambda p, f: (
            "its PLY header claims 2000000000 vertices and 1 face, more than its "
            f"{_data_bytes(p.read_bytes())} bytes of data can hold"
        ),
    ),
    "no_faces": BadMesh(
        "nofaces.ply", lambda p, f: p.write_bytes(ascii_ply(f.Vg[:3], [])), lambda p, f: "mesh has no faces"
    ),
    "points": BadMesh(
        "points.ply",
        lambda p, f: p.write_bytes((ply_head("ascii", 3, None) + "0 0 0\n1 0 0\n1 1 0\n").encode()),
        lambda p, f: "mesh has no faces",
    ),
    "obj_inf": BadMesh(
        "inf.obj",
        lambda p, f: p.write_text("v 0 0 0\nv 1 0 0\nv inf 1 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 5\n"),
        lambda p, f: "5 vertices in the file, 4 loaded: a non-finite coordinate or a malformed line",
    ),
    "stl_nan": BadMesh(
        "nan.stl",
        lambda p, f: p.write_text(
            "solid x\n"
            + "".join(
                "facet normal 0 0 1\nouter loop\n" + "".join(f"vertex {c}\n" for c in t) + "endloop\nendfacet\n"
                for t in (("0 0 0", "1 0 0", "1 1 0"), ("0 0 0", "1 1 0", "0 nan 0"))
            )
            + "endsolid x\n"
        ),
        lambda p, f: "triangle 1 has a non-finite coordinate",
    ),
    "off_huge": BadMesh(
        "huge.off",
        lambda p, f: p.write_text("OFF\n2000000000 1 0\n0 0 0\n1 0 0\n1 1 0\n3 0 1 2\n"),
        lambda p, f: (
            f"its OFF header claims 2000000000 vertices and 1 face, more than its {p.stat().st_size} bytes can hold"
        ),
    ),
    "bad_index": BadMesh(
        "index.ply",
        lambda p, f: p.write_bytes(ascii_ply(f.Vg[:3], [(0, 1, 7)])),
        lambda p, f: "cannot read mesh (Bad vertex index in face)",  # pymeshlab's own
    ),
    "unknown_format": BadMesh(
        "mesh.abc", lambda p, f: p.write_text("abc\n"), lambda p, f: "cannot read mesh (Unknown format for load: abc)"
    ),
    "folder": BadMesh("folder.ply", lambda p, f: p.mkdir(), lambda p, f: "is a folder, not a mesh file"),
    # where a garment on the body is needed: its units and placement
    "millimetres": BadMesh(
        "mm.ply",
        lambda p, f: p.write_bytes(binary_ply(f.Vg * 1000, f.Fg)),
        lambda p, f: _units(f, 1000, "millimetres"),
    ),
    "centimetres": BadMesh(
        "cm.ply",
        lambda p, f: p.write_bytes(binary_ply(f.Vg * 100, f.Fg)),
        lambda p, f: _units(f, 100, "centimetres"),
    ),
    "10 m away": BadMesh(
        "away.ply",
        lambda p, f: p.write_bytes(binary_ply(f.Vg + [10.0, 0, 0], f.Fg)),
        lambda p, f: f"{metres(_gap(f.Vg + [10.0, 0, 0], f.Vb))} m from the standard body: it must be placed on it",
    ),
    "moved from its place": BadMesh(
        "moved.ply",
        lambda p, f: p.write_bytes(binary_ply(f.Vg + _MOVE, f.Fg)),
        lambda p, f: (
            "it does not sit on the standard body: the median distance of its vertices to the body is "
            f"{_median_gap(f) * 1000:.0f} mm, beyond the model's coverage threshold (80 mm); is it placed on "
            "another body, or moved from its place?"
        ),
    ),
    # where a mesh of the model's topology is needed
    "quads": BadMesh(
        "quads.ply",
        lambda p, f: p.write_bytes(
            (ply_head("ascii", 4, 1) + "0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n").encode()  # (split into 2 triangles)
        ),
        lambda p, f: None,
    ),
    "another topology": BadMesh(
        "grid.ply", lambda p, f: p.write_bytes(binary_ply(*grid_mesh(6, 5))), lambda p, f: None
    ),
}


def _units(f, scale: float, unit: str) -> str:
    """The rule: a garment whose bounding box is over 10 times the body's is in another unit."""
    d_g, d_b = diagonal(f.Vg * scale), diagonal(f.Vb)
    return (
        f"its bounding box ({metres(d_g)} m) is {d_g / d_b:.0f} times the standard body's ({metres(d_b)} m): "
        f"is it in {unit}? this tool works in metres"
    )


#: a shift that keeps the garment's box within reach of the body's: only the distances tell
_MOVE = np.array([0.25, 0.0, 0.0])


def _median_gap(f) -> float:
    """The median distance of the moved garment's vertices to the standard body."""
    from gst_filters.geometry.fit_metrics import SurfaceQuery

    return float(np.median(SurfaceQuery(f.Vb, f.Fb).distance(f.Vg + _MOVE)))


def _gap(Vg, Vb) -> float:
    """How far the garment's bounding box lies from the body's."""
    lo_g, hi_g, lo_b, hi_b = Vg.min(0), Vg.max(0), Vb.min(0), Vb.max(0)
    return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo_g - hi_b, lo_b - hi_g))))


def _make_mesh(kind: str, where: str | None = None):
    """A ``make`` that writes bad mesh ``kind`` to bad/<its file> (or to
    ``where``, replacing the file there); returns its path."""
    bm = MESHES[kind]

    def make(w, f):
        p = w / (where or f"bad/{bm.file}")
        if p.is_file():
            p.unlink()
        if bm.write is not None:
            bm.write(p, f)
        return p

    return make


# ---------------------------------------------------------------------------
# the cases
@dataclass(frozen=True)
class Case:
    kind: str
    name: str
    argv: tuple  # gst's arguments; "{w}" is the work folder
    message: Callable | str  # the line after "error: "; a str is formatted with w
    make: Callable | None = None  # (w, facts) -> None: writes the bad input

    @property
    def id(self) -> str:
        return f"{self.kind}: {self.name}"


def _m(text: str) -> Callable:
    return lambda w, f: text.format(w=w)


TRANSFER = ("transfer", "{w}/" + M)
BODIES = ("--standard-body", "{w}/" + B, "--target-body", "{w}/" + T)
OUT_PLY = ("-o", "{w}/out.ply")


def _mesh_cases() -> list[Case]:
    out = []
    # the garment of gst transfer (its read, its units and placement)
    for kind in (
        "empty",
        "garbage",
        "truncated",
        "cut_in_faces",
        "nan_binary",
        "inf_ascii",
        "huge_header",
        "no_faces",
        "points",
        "obj_inf",
        "stl_nan",
        "off_huge",
        "bad_index",
        "unknown_format",
        "millimetres",
        "centimetres",
        "10 m away",
        "moved from its place",
    ):
        bm = MESHES[kind]
        out.append(
            Case(
                "meshes",
                f"transfer garment: {kind}",
                (*TRANSFER, "{w}/bad/" + bm.file, *BODIES, *OUT_PLY),
                lambda w, f, bm=bm: f"{w}/bad/{bm.file}: {bm.problem(w / 'bad' / bm.file, f)}",
                _make_mesh(kind),
            )
        )
    out.append(
        Case(
            "meshes",
            "transfer garment: a folder",
            (*TRANSFER, "{w}/bad/folder.ply", *BODIES, *OUT_PLY),
            "Invalid value for 'GARMENT': File '{w}/bad/folder.ply' is a directory.",
            _make_mesh("folder"),
        )
    )
    # the target body of gst transfer: read, or not the model's topology
    for kind in ("empty", "garbage", "truncated", "nan_binary", "huge_header"):
        bm = MESHES[kind]
        out.append(
            Case(
                "meshes",
                f"transfer target body: {kind}",
                (*TRANSFER, "{w}/" + G, "--standard-body", "{w}/" + B, "--target-body", "{w}/bad/" + bm.file, *OUT_PLY),
                lambda w, f, bm=bm: f"{w}/bad/{bm.file}: {bm.problem(w / 'bad' / bm.file, f)}",
                _make_mesh(kind),
            )
        )
    for kind, nv, nf in (("quads", 4, 2), ("another topology", 30, 40), ("no_faces", 3, 0)):
        bm = MESHES[kind]
        out.append(
            Case(
                "meshes",
                f"transfer target body: {kind}",
                (*TRANSFER, "{w}/" + G, "--standard-body", "{w}/" + B, "--target-body", "{w}/bad/" + bm.file, *OUT_PLY),
                lambda w, f, nv=nv, nf=nf: (
                    f"model {w}/{M} was learned on a target body with {len(f.Vt)} vertices and {len(f.Fb)} faces; "
                    f"the given target body has {nv} vertices and {nf} faces (a transfer needs the bodies the model "
                    "was learned on)"
                ),
                _make_mesh(kind),
            )
        )
    # the standard body of gst transfer
    for kind in ("nan_binary", "truncated"):
        bm = MESHES[kind]
        out.append(
            Case(
                "meshes",
                f"transfer standard body: {kind}",
                (*TRANSFER, "{w}/" + G, "--standard-body", "{w}/bad/" + bm.file, "--target-body", "{w}/" + T, *OUT_PLY),
                lambda w, f, bm=bm: f"{w}/bad/{bm.file}: {bm.problem(w / 'bad' / bm.file, f)}",
                _make_mesh(kind),
            )
        )
    out.append(
        Case(
            "meshes",
            "transfer standard body: another body of the same topology",
            (*TRANSFER, "{w}/" + G, "--standard-body", "{w}/bad/moved.ply", "--target-body", "{w}/" + T, *OUT_PLY),
            lambda w, f: (
                f"model {w}/{M} was learned on another standard body (vertex hash {_hash(f.Vb)[:12]}, given "
                f"{_hash(f.Vb + 0.01)[:12]}); a transfer needs the bodies the model was learned on"
            ),
            lambda w, f: (w / "bad" / "moved.ply").write_bytes(binary_ply(f.Vb + 0.01, f.Fb)),
        )
    )
    out += _mesh_cases_of_run() + _mesh_cases_of_datasets() + _mesh_cases_of_other_commands()
    return out


def _hash(V) -> str:
    """The model's body hash: SHA-256 of the vertices as float32 (as PLY files store them)."""
    return hashlib.sha256(np.ascontiguousarray(V, dtype="<f4").tobytes()).hexdigest()


def _mesh_cases_of_run() -> list[Case]:
    """Layer 2 of gst run -i (a fold-curvature script on it), and the layer of a project."""
    out = []
    run = ("run", "{w}/" + S, "-i", "{w}/" + B, "-i", "{w}/" + T, "-i")
    for kind in (
        "empty",
        "garbage",
        "truncated",
        "cut_in_faces",
        "nan_binary",
        "inf_ascii",
        "obj_inf",
        "stl_nan",
        "off_huge",
        "bad_index",
        "unknown_format",
    ):
        bm = MESHES[kind]
        out.append(
            Case(
                "meshes",
                f"run -i: {kind}",
                (*run, "{w}/bad/" + bm.file, "-o", "{w}/out", "--quiet"),
                lambda w, f, bm=bm: f"{w}/bad/{bm.file}: {bm.problem(w / 'bad' / bm.file, f)}",
                _make_mesh(kind),
            )
        )
    apply = _script(_one(APPLY, f'<Param name="ModelFile" type="RichOpenFile" value="{M}"/>'))
    for kind in ("millimetres", "10 m away", "moved from its place"):
        bm = MESHES[kind]
        out.append(
            Case(
                "meshes",
                f"run -i, the Apply filter: a garment {kind}",
                (
                    "run",
                    "{w}/bad.mlx",
                    "-i",
                    "{w}/" + B,
                    "-i",
                    "{w}/" + T,
                    "-i",
                    "{w}/bad/" + bm.file,
                    "-o",
                    "{w}/out",
                    "--quiet",
                ),
                lambda w, f, bm=bm: (
                    f"{w}/bad.mlx:3: filter '{APPLY}': filter '{APPLY_PY}': layer 2 ('{Path(bm.file).stem}'): "
                    f"{bm.problem(w / 'bad' / bm.file, f)}"
                ),
                _then(_make_mesh(kind), apply),
            )
        )
    for kind in ("no_faces", "points"):
        bm = MESHES[kind]
        out.append(
            Case(
                "meshes",
                f"run -i: {kind}",
                (*run, "{w}/bad/" + bm.file, "-o", "{w}/out", "--quiet"),
                lambda w, f, bm=bm: (
                    f"{w}/{S}:3: filter '{FOLD}': filter '{FOLD_PY}': layer 2 ('{Path(bm.file).stem}') has no faces"
                ),
                _make_mesh(kind),
            )
        )
    out.append(
        Case(
            "meshes",
            "run -i: a folder",
            (*run, "{w}/bad/folder.ply", "-o", "{w}/out", "--quiet"),
            "Invalid value for '-i' / '--input': File '{w}/bad/folder.ply' is a directory.",
            _make_mesh("folder"),
        )
    )
    for kind in ("empty", "garbage", "truncated", "nan_binary", "huge_header", "bad_index"):
        bm = MESHES[kind]
        out.append(
            Case(
                "meshes",
                f"a project's layer: {kind}",
                ("run", "{w}/" + S_ANY, "--project", "{w}/p.mlp", "-o", "{w}/out", "--quiet"),
                lambda w, f, bm=bm: (
                    f"{w}/p.mlp:4: layer 0 ('g'): {w}/bad/{bm.file}: {bm.problem(w / 'bad' / bm.file, f)}"
                ),
                _with_project(f"bad/{bm.file}", _make_mesh(kind)),
            )
        )
    for kind, problem in (("folder", "is a folder"), ("missing", "does not exist")):
        out.append(
            Case(
                "meshes",
                f"a project's layer: {kind}",
                ("run", "{w}/" + S_ANY, "--project", "{w}/p.mlp", "-o", "{w}/out", "--quiet"),
                lambda w, f, kind=kind, problem=problem: (
                    f"{w}/p.mlp:4: layer 0 ('g'): mesh file {w}/bad/{MESHES[kind].file} {problem}"
                ),
                _with_project(f"bad/{MESHES[kind].file}", _make_mesh(kind)),
            )
        )
    return out


PROJECT = (
    "<!DOCTYPE MeshLabDocument>\n<MeshLabProject>\n <MeshGroup>\n"
    '  <MLMesh label="g" filename="{file}" visible="1">\n   <MLMatrix44>\n{matrix}\n</MLMatrix44>\n  </MLMesh>\n'
    " </MeshGroup>\n <RasterGroup/>\n</MeshLabProject>\n"
)  # the layer on line 4, its matrix on line 5
IDENTITY = "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1"


def _with_project(file: str, then=None, matrix: str = IDENTITY):
    def make(w, f):
        if then is not None:
            then(w, f)
        (w / "p.mlp").write_text(PROJECT.format(file=file, matrix=matrix))

    return make


def _mesh_cases_of_datasets() -> list[Case]:
    """A dataset's mesh, read by gst learn, gst evaluate, and the layout gst batch checks."""
    out = []
    learn = ("learn", "{w}/" + DS, "--target", "pear", "-o", "{w}/out.npz", "--no-tune")
    for kind in ("empty", "garbage", "truncated", "nan_binary", "huge_header"):
        bm = MESHES[kind]
        out.append(
            Case(
                "meshes",
                f"a dataset's garment (learn): {kind}",
                learn,
                lambda w, f, bm=bm: f"{w}/{G1T}: {bm.problem(w / G1T, f)}",
                _make_mesh(kind, G1T),
            )
        )
    style = "style 'style_01' on body 'pear'"
    garment_rule = "; a style's garments must share one topology"
    out += [
        Case(
            "meshes",
            "a dataset's garment (learn): a folder",
            learn,
            "{w}/" + G1T + f": {style}: is a folder, not a mesh file",
            _make_mesh("folder", G1T),
        ),
        Case(
            "meshes",
            "a dataset's garment (learn): missing",
            learn,
            "{w}/" + G1T + f": {style}: file does not exist",
            _make_mesh("missing", G1T),
        ),
        Case(
            "meshes",
            "a dataset's garment (learn): another topology",
            learn,
            lambda w, f: (
                f"{w}/{G1T}: {style} has 30 vertices and 40 faces, on the standard body it has {len(f.Vg)} and "
                f"{len(f.Fg)}{garment_rule}"
            ),
            _make_mesh("another topology", G1T),
        ),
        Case(
            "meshes",
            "a dataset's garment (learn): quads",
            learn,
            lambda w, f: (
                f"{w}/{G1T}: {style} has 4 vertices and 2 faces, on the standard body it has {len(f.Vg)} and "
                f"{len(f.Fg)}{garment_rule}"
            ),
            _make_mesh("quads", G1T),
        ),
        Case(
            "meshes",
            "a dataset's garment (learn): the same counts, other faces",
            learn,
            lambda w, f: (
                f"{w}/{G1T}: {style} has {len(f.Vg)} vertices and {len(f.Fg)} faces, on the standard body it has "
                f"{len(f.Vg)} and {len(f.Fg)} (face lists differ){garment_rule}"
            ),
            lambda w, f: (w / G1T).write_bytes(binary_ply(f.Vg, f.Fg[:, [0, 2, 1]])),
        ),
        Case(
            "meshes",
            "a dataset's target body (learn): another topology",
            learn,
            lambda w, f: (
                f"{w}/{T}: body 'pear' has 30 vertices and 40 faces, the standard body 'banana' has {len(f.Vb)} "
                f"and {len(f.Fb)}; all bodies must share one topology"
            ),
            _make_mesh("another topology", T),
        ),
        Case(
            "meshes",
            "a dataset's garment (evaluate): nan",
            ("evaluate", "{w}/" + DS, "-o", "{w}/ev", "--quick", "--no-report"),
            lambda w, f: f"{w}/{G1T}: vertex 5 has a non-finite coordinate",
            _make_mesh("nan_binary", G1T),
        ),
        Case(
            "meshes",
            "a dataset's target body (evaluate): truncated",
            ("evaluate", "{w}/" + DS, "-o", "{w}/ev", "--quick", "--no-report"),
            lambda w, f: f"{w}/{T}: {MESHES['truncated'].problem(None, f)}",
            _make_mesh("truncated", T),
        ),
        Case(
            "meshes",
            "a dataset's garment (batch layout): missing",
            ("batch", "{w}/" + DS, "--script", "{w}/" + S, "-o", "{w}/out", "--quiet"),
            "{w}/" + G1T + f": {style}: file does not exist",
            _make_mesh("missing", G1T),
        ),
        Case(
            "meshes",
            "a dataset's garment (batch layout): a folder",
            ("batch", "{w}/" + DS, "--script", "{w}/" + S, "-o", "{w}/out", "--quiet"),
            "{w}/" + G1T + f": {style}: is a folder, not a mesh file",
            _make_mesh("folder", G1T),
        ),
    ]
    return out


def _mesh_cases_of_other_commands() -> list[Case]:
    out = []
    for argv, kind in (
        (("script", "export", "Remove Duplicate Vertices", "-o", "{w}/x.mlx", "--mesh"), "empty"),
        (("script", "export", "Remove Duplicate Vertices", "-o", "{w}/x.mlx", "--mesh"), "nan_binary"),
        (("drape", "tshirt_classic", "-o", "{w}/dr.ply", "-q", "-b"), "nan_binary"),
        (("drape", "tshirt_classic", "-o", "{w}/dr.ply", "-q", "-b"), "no_faces"),
        (("body", "measure"), "garbage"),
        (("body", "check"), "truncated"),
        (("body", "fit", "-o", "{w}/fit.ply"), "garbage"),
        (("body", "fit", "-o", "{w}/fit.ply"), "no_faces"),
        (("body", "fit", "-o", "{w}/fit.ply"), "nan_binary"),
    ):
        bm = MESHES[kind]
        out.append(
            Case(
                "meshes",
                f"{' '.join(argv[:2])}: {kind}",
                (*argv, "{w}/bad/" + bm.file),
                lambda w, f, bm=bm: f"{w}/bad/{bm.file}: {bm.problem(w / 'bad' / bm.file, f)}",
                _make_mesh(kind),
            )
        )
    return out


# ---------------------------------------------------------------------------
# scripts (.mlx), run on layers 0-2: banana, pear, a garment
def _script(text: str):
    def make(w, f):
        (w / "bad.mlx").write_text(text)

    return make


def _one(filter_name: str, param: str = "") -> str:
    """A script of one filter (line 3) with ``param`` (line 4)."""
    return SCRIPT.format(
        f' <filter name="{filter_name}">\n  {param}\n </filter>' if param else f' <filter name="{filter_name}"/>'
    )


def _bomb(root: str) -> str:
    ents = '<!ENTITY l0 "lol">\n' + "".join(f'<!ENTITY l{i} "' + f"&l{i - 1};" * 10 + '">\n' for i in range(1, 10))
    return f'<?xml version="1.0"?>\n<!DOCTYPE {root} [\n{ents}]>\n'


_XXE = '<?xml version="1.0"?>\n<!DOCTYPE {root} [\n<!ENTITY x SYSTEM "file:///etc/passwd">\n]>\n'
_ENUM = (
    'enum_cardinality="5" enum_val0="mean" enum_val1="predicted" enum_val2="body" enum_val3="identity" '
    'enum_val4="field"'
)


def _hausdorff_params() -> str:
    return ", ".join(p.mlx_name for p in find_builtin("Hausdorff Distance").params if p.mlx_name)


def _unknown_filter(name: str) -> str:
    return (
        f"unknown filter '{name}'; supported: our {len(gst_filters.filter_list())} filters and "
        f"{len(supported_builtins())} pymeshlab built-ins, listed by `gst filters`"
    )


SCRIPTS = [
    # (name, text, line and problem after "bad.mlx:")
    ("not XML", "this is not a script\n", "1: not well-formed XML (syntax error)"),
    ("an empty file", "", "1: not well-formed XML (no element found)"),
    (
        "an XML bomb",
        _bomb("FilterScript") + '<FilterScript><filter name="&l9;"/></FilterScript>\n',
        "3: declares the XML entity 'l0'; a filter script declares none",
    ),
    (
        "an external entity in an attribute",
        _XXE.format(root="FilterScript") + '<FilterScript><filter name="&x;"/></FilterScript>\n',
        "3: declares the XML entity 'x'; a filter script declares none",
    ),
    (
        "an external entity in the text",
        _XXE.format(root="FilterScript") + "<FilterScript>&x;</FilterScript>\n",
        "3: declares the XML entity 'x'; a filter script declares none",
    ),
    ("an undeclared entity", "<FilterScript>\n&x;</FilterScript>\n", "2: not well-formed XML (undefined entity)"),
    (
        "the wrong root",
        "<FilterScripts>\n</FilterScripts>\n",
        "1: root element is <FilterScripts>, expected <FilterScript>",
    ),
    (
        "the wrong DOCTYPE",
        "<!DOCTYPE MeshLabDocument>\n<FilterScript/>\n",
        "1: DOCTYPE is MeshLabDocument, expected FilterScript",
    ),
    ("an unknown filter", _one("Zzyzx Qqq"), f"3: {_unknown_filter('Zzyzx Qqq')}"),
    (
        "an old XML filter",
        SCRIPT.format(' <xmlfilter name="x"/>'),
        "3: <xmlfilter> elements (MeshLab's old XML plugin filters) are not supported; use <filter>",
    ),
    ("a filter without a name", SCRIPT.format(" <filter/>"), "3: <filter> without a name"),
    ("text in the script", SCRIPT.format(" hello"), "3: unexpected text 'hello'"),
    (
        "a parameter without a name",
        _one(FOLD, '<Param type="RichMesh" value="2"/>'),
        f"4: filter '{FOLD}': <Param> without a name",
    ),
    (
        "a parameter without a type",
        _one(FOLD, '<Param name="Mesh" value="2"/>'),
        f"4: filter '{FOLD}': parameter 'Mesh': missing attribute 'type'",
    ),
    (
        "an unknown Rich type",
        _one(FOLD, '<Param name="Mesh" type="RichThing" value="2"/>'),
        f"4: filter '{FOLD}': parameter 'Mesh': unknown type 'RichThing'; known: " + ", ".join(RICH_TYPES),
    ),
    (
        "a parameter given twice",
        _one(FOLD, '<Param name="Mesh" type="RichMesh" value="2"/>\n  <Param name="Mesh" type="RichMesh" value="2"/>'),
        f"5: filter '{FOLD}': parameter 'Mesh': given twice",
    ),
    (
        "a wrong-case parameter",
        _one(FOLD, '<Param name="mesh" type="RichMesh" value="2"/>'),
        f"4: filter '{FOLD}': parameter 'mesh': unknown parameter (did you mean 'Mesh'? names are case-sensitive); "
        "valid: Mesh",
    ),
    (
        "an unknown parameter",
        _one(FOLD, '<Param name="Bogus" type="RichMesh" value="2"/>'),
        f"4: filter '{FOLD}': parameter 'Bogus': unknown parameter; valid: Mesh",
    ),
    (
        "an ill-typed parameter",
        _one(FOLD, '<Param name="Mesh" type="RichFloat" value="2"/>'),
        f"4: filter '{FOLD}': parameter 'Mesh': type RichFloat, expected RichMesh",
    ),
    (
        "a layer that is not a number",
        _one(FOLD, '<Param name="Mesh" type="RichMesh" value="two"/>'),
        f"4: filter '{FOLD}': parameter 'Mesh': attribute value='two' is not an integer",
    ),
    (
        "RichMesh 99999999999999999999",
        _one(FOLD, '<Param name="Mesh" type="RichMesh" value="99999999999999999999"/>'),
        f"4: filter '{FOLD}': parameter 'Mesh': attribute value='99999999999999999999' is outside MeshLab's integer "
        f"range {INT_RANGE}",
    ),
    (
        "RichMesh -1",
        _one(FOLD, '<Param name="Mesh" type="RichMesh" value="-1"/>'),
        f"4: filter '{FOLD}': parameter 'Mesh': RichMesh value=-1 is not a layer index >= 0",
    ),
    (
        "a layer the MeshSet lacks",
        _one(FOLD, '<Param name="Mesh" type="RichMesh" value="7"/>'),
        f"3: filter '{FOLD}': filter '{FOLD_PY}': parameter 'mesh' = 7 is not a layer; the MeshSet has 3 layer(s), "
        "ids 0..2",
    ),
    (
        "a built-in percentage of -5",
        _one("Hausdorff Distance", '<Param name="MaxDist" type="RichAbsPerc" value="-5" min="0" max="100"/>'),
        "4: filter 'Hausdorff Distance': parameter 'MaxDist': value=-5.0 is -5% of [min, max] = [0.0, 100.0]; "
        "a built-in filter's length is 0..100% of that range",
    ),
    (
        "a built-in length of 150% of its range",
        _one("Hausdorff Distance", '<Param name="MaxDist" type="RichAbsPerc" value="3" min="0" max="2"/>'),
        "4: filter 'Hausdorff Distance': parameter 'MaxDist': value=3.0 is 150% of [min, max] = [0.0, 2.0]; "
        "a built-in filter's length is 0..100% of that range",
    ),
    (
        "a built-in's wrong-case parameter",
        _one("Hausdorff Distance", '<Param name="maxdist" type="RichAbsPerc" value="3" min="0" max="100"/>'),
        "4: filter 'Hausdorff Distance': parameter 'maxdist': unknown parameter (did you mean 'MaxDist'? names are "
        f"case-sensitive); valid: {_hausdorff_params()}",
    ),
    (
        "a length without range",
        _one(APPLY, '<Param name="Clearance" type="RichAbsPerc" value="5" min="5" max="5"/>'),
        f"4: filter '{APPLY}': parameter 'Clearance': RichAbsPerc needs max > min, got min=5.0 max=5.0",
    ),
    (
        "Clearance 10 m",
        _one(APPLY, '<Param name="Clearance" type="RichAbsPerc" value="10" min="0" max="100" absolute="true"/>'),
        f"4: filter '{APPLY}': parameter 'Clearance': filter '{APPLY_PY}': parameter 'clearance' (Clearance) = 10.0 "
        "is out of range, "
        "valid: in [0.0, 0.05]",
    ),
    (
        "FieldAnchorLength 0",
        _one(APPLY, '<Param name="FieldAnchorLength" type="RichFloat" value="0"/>'),
        f"4: filter '{APPLY}': parameter 'FieldAnchorLength': filter '{APPLY_PY}': parameter 'field_anchor_length' "
        "(FieldAnchorLength) = 0.0 is out of range, valid: in [0.001, 1.0]",
    ),
    (
        "FieldAnchorLength nan",
        _one(APPLY, '<Param name="FieldAnchorLength" type="RichFloat" value="nan"/>'),
        f"4: filter '{APPLY}': parameter 'FieldAnchorLength': attribute value='nan' is not finite",
    ),
    (
        "Mode 9 of 5",
        _one(APPLY, f'<Param name="Mode" type="RichEnum" value="9" {_ENUM}/>'),
        f"4: filter '{APPLY}': parameter 'Mode': RichEnum value=9 is not an index 0..4",
    ),
    (
        "Mode of other values",
        _one(APPLY, '<Param name="Mode" type="RichEnum" value="0" enum_cardinality="2" enum_val0="a" enum_val1="b"/>'),
        f"4: filter '{APPLY}': parameter 'Mode': enum values 'a', 'b' differ from the filter's {MODES}",
    ),
    (
        "a RichEnum without cardinality",
        _one(APPLY, '<Param name="Mode" type="RichEnum" value="0"/>'),
        f"4: filter '{APPLY}': parameter 'Mode': incomplete RichEnum: missing attribute 'enum_cardinality'",
    ),
    (
        "a bool 'yes'",
        _one(APPLY, '<Param name="ResolveCollisions" type="RichBool" value="yes"/>'),
        f"4: filter '{APPLY}': parameter 'ResolveCollisions': attribute value='yes' is not 'true' or 'false'",
    ),
    (
        "mode mean without a model",
        _one(APPLY, f'<Param name="Mode" type="RichEnum" value="0" {_ENUM}/>'),
        f"3: filter '{APPLY}': filter '{APPLY_PY}': mode 'mean' needs parameter 'model_file' (ModelFile)",
    ),
    (
        "a model file that is not there",
        _one(APPLY, '<Param name="ModelFile" type="RichOpenFile" value="none.npz"/>'),
        f"3: filter '{APPLY}': {{w}}/none.npz: no such model file",
    ),
    (
        "a model to save that is not .npz",
        _one(LEARN, '<Param name="ModelFile" type="RichSaveFile" value="model.txt"/>'),
        f"4: filter '{LEARN}': parameter 'ModelFile': filter '{LEARN_PY}': parameter 'model_file' (ModelFile) "
        "expects a path "
        "ending in .npz, got 'model.txt'",
    ),
]


def _script_cases() -> list[Case]:
    run = ("run", "{w}/bad.mlx", "-i", "{w}/" + B, "-i", "{w}/" + T, "-i", "{w}/" + G, "-o", "{w}/out", "--quiet")
    out = [Case("scripts", name, run, "{w}/bad.mlx:" + problem, _script(text)) for name, text, problem in SCRIPTS]
    out += [
        Case(
            "scripts",
            "Clearance 500 %",
            run,
            lambda w, f: (
                f"{w}/bad.mlx:3: filter '{APPLY}': filter '{APPLY_PY}': parameter 'clearance' (Clearance) = 500% of "
                f"layer 1's bounding-box diagonal ({diagonal(f.Vt):.4g} m) is {5 * diagonal(f.Vt):.4g} m, out of "
                "range, valid: >= 0 and <= 0.05 m"
            ),
            _script(_one(APPLY, '<Param name="Clearance" type="RichAbsPerc" value="500" min="0" max="100"/>')),
        ),
        Case(
            "scripts",
            "a script that is a folder",
            ("run", "{w}/bad", "-i", "{w}/" + B, "-o", "{w}/out"),
            "Invalid value for 'SCRIPT': File '{w}/bad' is a directory.",
        ),
        Case(
            "scripts",
            "a script that is not there",
            ("run", "{w}/none.mlx", "-i", "{w}/" + B, "-o", "{w}/out"),
            "{w}/none.mlx: cannot read script (" + ENOENT + ")",
        ),
    ]
    batch = ("batch", "{w}/" + DS, "--script", "{w}/bad.mlx", "-o", "{w}/out", "--quiet")
    for name, text, problem in SCRIPTS[2:5] + SCRIPTS[8:9] + SCRIPTS[20:21]:
        out.append(Case("scripts", f"batch: {name}", batch, "{w}/bad.mlx:" + problem, _script(text)))
    return out


# ---------------------------------------------------------------------------
# projects (.mlp)
def _project_text(text: str):
    def make(w, f):
        (w / "p.mlp").write_text(text)

    return make


def _project_cases() -> list[Case]:
    run = ("run", "{w}/" + S_ANY, "--project", "{w}/p.mlp", "-o", "{w}/out", "--quiet")
    layer = "{w}/p.mlp:5: layer 0 ('g'): "
    out = [
        Case("projects", name, run, layer + problem, _with_project(G, matrix=matrix))
        for name, matrix, problem in (
            ("a matrix with nan", "nan 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1", "MLMatrix44 is not finite"),
            ("a matrix of 15 numbers", "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0", "MLMatrix44 has 15 numbers, expected 16"),
            (
                "a matrix with a word",
                "one 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1",
                "MLMatrix44 has a value that is not a number",
            ),
            (
                "a matrix moving the mesh 2000 km",
                "1 0 0 2e6\n0 1 0 0\n0 0 1 0\n0 0 0 1",
                "MLMatrix44 has an entry of 2e+06, beyond 1000000 (not a mesh's placement)",
            ),
            (
                "a matrix scaling by -5e7",
                "-5e7 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1",
                "MLMatrix44 has an entry of 5e+07, beyond 1000000 (not a mesh's placement)",
            ),
            (
                "a matrix of last row 0",
                "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 0",
                "MLMatrix44 is singular (it flattens the mesh)",
            ),
            (
                "a matrix of scale 1e-12",
                "1 0 0 0\n0 1 0 0\n0 0 1e-12 0\n0 0 0 1",
                "MLMatrix44 is singular (it flattens the mesh)",
            ),
        )
    ]
    group = "<!DOCTYPE MeshLabDocument>\n<MeshLabProject>\n <MeshGroup>\n  {}\n </MeshGroup>\n</MeshLabProject>\n"
    for name, text, problem in (
        (
            "the wrong root",
            "<MeshLabProjects>\n</MeshLabProjects>\n",
            ": root element is <MeshLabProjects>, expected <MeshLabProject>",
        ),
        ("not XML", "a project\n", ":1: not well-formed XML"),
        ("an empty file", "", ":1: not well-formed XML"),
        (
            "an XML bomb",
            _bomb("MeshLabDocument")
            + '<MeshLabProject><MeshGroup><MLMesh label="&l9;"/></MeshGroup></MeshLabProject>\n',
            ":3: declares the XML entity 'l0'; a MeshLab project declares none",
        ),
        (
            "an external entity",
            _XXE.format(root="MeshLabDocument")
            + '<MeshLabProject><MeshGroup><MLMesh label="&x;"/></MeshGroup></MeshLabProject>\n',
            ":3: declares the XML entity 'x'; a MeshLab project declares none",
        ),
        (
            "two mesh groups",
            "<MeshLabProject>\n<MeshGroup/>\n<MeshGroup/>\n</MeshLabProject>\n",
            ": more than one <MeshGroup>",
        ),
        (
            "a layer without a file",
            group.format('<MLMesh label="g"/>'),
            ":4: layer 0 ('g'): no filename (the mesh was never saved)",
        ),
        (
            "a layer visible=2",
            group.format(f'<MLMesh label="g" filename="{G}" visible="2"/>'),
            ":4: layer 0 ('g'): visible='2', expected 0 or 1",
        ),
    ):
        out.append(Case("projects", name, run, "{w}/p.mlp" + problem, _project_text(text)))
    out += [
        Case(
            "projects",
            "a layer's PLY property MeshLab cannot name",
            run,
            "{w}/p.mlp:4: layer 0 ('g'): vertex property 'a-b' is not a name MeshLab can use (letters, digits and _, "
            "not starting with a digit)",
            _with_project(
                "bad/prop.ply",
                lambda w, f: (w / "bad" / "prop.ply").write_bytes(
                    (
                        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                        "property float z\n"
                        "property float a-b\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                        "0 0 0 1\n1 0 0 1\n1 1 0 1\n3 0 1 2\n"
                    ).encode()
                ),
            ),
        ),
        Case("projects", "a project that is not there", run, "{w}/p.mlp: cannot read project (" + ENOENT + ")"),
        Case(
            "projects",
            "a project that is a folder",
            ("run", "{w}/" + S_ANY, "--project", "{w}/bad", "-o", "{w}/out"),
            "Invalid value for '--project': File '{w}/bad' is a directory.",
        ),
        Case(
            "projects",
            "a project and meshes",
            ("run", "{w}/" + S_ANY, "--project", "{w}/p.mlp", "-i", "{w}/" + B, "-o", "{w}/out"),
            "give either --project P.mlp or one or more -i MESH",
            _with_project(G),
        ),
    ]
    return out


# ---------------------------------------------------------------------------
# model files
def _arrays(w) -> dict:
    with np.load(w / M) as z:
        return {k: z[k] for k in z.files}


def _model(name: str, **changes):
    """A make writing bad/<name>: the good model's arrays with ``changes``
    (a value None: the array left out)."""

    def make(w, f):
        a = _arrays(w)
        for k, v in changes.items():
            if v is None:
                del a[k]
            else:
                a[k] = v(a) if callable(v) else v
        np.savez_compressed(w / "bad" / name, **a)

    return make


def _npy(a) -> bytes:
    b = io.BytesIO()
    np.save(b, a, allow_pickle=False)
    return b.getvalue()


def _npy_header_only(header: str) -> bytes:
    """An .npy member of format 1.0 with ``header`` and 64 bytes of data."""
    header += " " * (63 - (len(header) + 10) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + bytes(64)


_HUGE_MEMBER = _npy_header_only("{'descr': '<f4', 'fortran_order': False, 'shape': (8000000000000,), }")


def _huge_member(w, f):
    """A model whose mean.npy's header claims 8e12 float32s (32 TB)."""
    with zipfile.ZipFile(w / "bad" / "huge.npz", "w") as zf:
        for k, v in _arrays(w).items():
            zf.writestr(f"{k}.npy", _HUGE_MEMBER if k == "mean" else _npy(v))


def _huge_directory(w, f):
    """A model whose zip directory claims a member of 4 GiB."""
    data = bytearray((w / M).read_bytes())
    entry = data.find(b"PK\x01\x02")  # the first central-directory entry: its uncompressed size at +24
    struct.pack_into("<I", data, entry + 24, 0xFFFFFFF0)
    (w / "bad" / "zip.npz").write_bytes(bytes(data))


def _unpacked_gib(w) -> str:
    with zipfile.ZipFile(w / "bad" / "zip.npz") as zf:
        return f"{sum(i.file_size for i in zf.infolist()) / 2**30:.0f}"


def _npy_renamed(w, f):
    with open(w / "bad" / "npy.npz", "wb") as fh:
        fh.write(_npy(_arrays(w)["mean"]))


MODELS = [
    # (name, file in bad/, make, problem(w, f) after "<file>: ")
    (
        "a text file",
        "text.npz",
        lambda w, f: (w / "bad" / "text.npz").write_text("a model"),
        lambda w, f: "not a readable model file (File is not a zip file)",
    ),
    (
        "an empty file",
        "empty.npz",
        lambda w, f: (w / "bad" / "empty.npz").write_bytes(b""),
        lambda w, f: "not a readable model file (File is not a zip file)",
    ),
    ("a .npy renamed .npz", "npy.npz", _npy_renamed, lambda w, f: "not a readable model file (File is not a zip file)"),
    (
        "format version 6",
        "v6.npz",
        _model("v6.npz", format_version=np.array(6, dtype=np.int32)),
        lambda w, f: (
            f"model format version 6; this program reads version {MODEL_VERSION}: learn the model again "
            "(gst learn, or the Learn Deformation Model filter)"
        ),
    ),
    (
        "another format",
        "fmt.npz",
        _model("fmt.npz", format=np.array("another-model")),
        lambda w, f: "not a gst-deformation-model or gst-any-body-model file",
    ),
    ("no mean", "lack.npz", _model("lack.npz", mean=None), lambda w, f: "model file lacks mean"),
    (
        "a mean of the wrong shape",
        "shape.npz",
        _model("shape.npz", mean=lambda a: a["mean"][:-1]),
        lambda w, f: f"array body_transform has shape ({len(f.Fb)}, 9), expected ({len(f.Fb) - 1}, 9)",
    ),
    (
        "component triangles off the body",
        "tri.npz",
        _model("tri.npz", component_triangles=lambda a: a["component_triangles"] + 10**6),
        lambda w, f: f"component_triangles are not increasing indices of its {len(f.Fb)} body triangles",
    ),
    (
        "components not of their triangles",
        "ctri.npz",
        _model("ctri.npz", component_triangles=lambda a: a["component_triangles"][:-1]),
        lambda w, f: (lambda u: f"array components has shape (1, {9 * (u + 1)}), expected (1, {9 * u})")(
            np.load(w / "bad" / "ctri.npz")["component_triangles"].size
        ),
    ),
    (
        "components of nan",
        "nan.npz",
        _model("nan.npz", components=lambda a: np.full_like(a["components"], np.nan)),
        lambda w, f: "array components is not finite floats",
    ),
    (
        "a mean with inf",
        "inf.npz",
        _model("inf.npz", mean=lambda a: np.where(np.eye(*a["mean"].shape) > 0, np.inf, a["mean"])),
        lambda w, f: "array mean is not finite floats",
    ),
    (
        "a mean of integers",
        "int.npz",
        _model("int.npz", mean=lambda a: a["mean"].astype(np.int32)),
        lambda w, f: "array mean is not finite floats",
    ),
    (
        "a member claiming 32 TB",
        "huge.npz",
        _huge_member,
        lambda w, f: (
            f"not a model file (member mean.npy claims an array of {8_000_000_000_000 * 4} bytes in "
            f"{len(_HUGE_MEMBER)} bytes)"
        ),
    ),
    (
        "a zip claiming 4 GiB",
        "zip.npz",
        _huge_directory,
        lambda w, f: f"not a model file (it unpacks to {_unpacked_gib(w)} GiB)",
    ),
    (
        "a pickle",
        "pickle.npz",
        lambda w, f: np.savez(
            w / "bad" / "pickle.npz", **{**_arrays(w), "style_names": np.array([{"a": 1}], dtype=object)}
        ),
        lambda w, f: "not a model file (member style_names.npy holds Python objects)",
    ),
    (
        "fallback of floats",
        "fallback.npz",
        _model("fallback.npz", fallback=lambda a: a["fallback"] + 0.5),
        lambda w, f: "fallback is of type float64, expected booleans",
    ),
    (
        "field counts that do not add up",
        "counts.npz",
        _model("counts.npz", field_counts=lambda a: a["field_counts"] + 1),
        lambda w, f: (
            f"field_counts do not give the {len(_arrays(w)['field_points'])} field samples of the {f.styles} styles"
        ),
    ),
]


def _model_cases() -> list[Case]:
    out = [
        Case(
            "models",
            f"transfer: {name}",
            ("transfer", "{w}/bad/" + file, "{w}/" + G, *BODIES, *OUT_PLY),
            lambda w, f, file=file, problem=problem: f"{w}/bad/{file}: {problem(w, f)}",
            make,
        )
        for name, file, make, problem in MODELS
    ]

    def other(w, f, where=""):
        return (
            f"{where}model {w}/bad/other.npz was learned on another target body (vertex hash "
            f"{_hash(f.V_apple)[:12]}, given {_hash(f.Vt)[:12]}); a transfer needs the bodies the model was learned on"
        )

    out += [
        Case(
            "models",
            "transfer: learned on other bodies",
            ("transfer", "{w}/bad/other.npz", "{w}/" + G, *BODIES, *OUT_PLY),
            other,
        ),
        Case(
            "models",
            "transfer: a folder",
            ("transfer", "{w}/bad", "{w}/" + G, *BODIES, *OUT_PLY),
            "Invalid value for 'MODEL': File '{w}/bad' is a directory.",
        ),
    ]
    # the Apply filter's ModelFile in a script
    run = ("run", "{w}/bad.mlx", "-i", "{w}/" + B, "-i", "{w}/" + T, "-i", "{w}/" + G, "-o", "{w}/out", "--quiet")
    for name, file, make, problem in [MODELS[i] for i in (2, 3, 7, 10)]:
        out.append(
            Case(
                "models",
                f"a script's ModelFile: {name}",
                run,
                lambda w, f, file=file, problem=problem: (
                    f"{w}/bad.mlx:3: filter '{APPLY}': {w}/bad/{file}: {problem(w, f)}"
                ),
                _then(make, _script(_one(APPLY, f'<Param name="ModelFile" type="RichOpenFile" value="bad/{file}"/>'))),
            )
        )
    out.append(
        Case(
            "models",
            "a script's ModelFile: learned on other bodies",
            run,
            lambda w, f: other(w, f, f"{w}/bad.mlx:3: filter '{APPLY}': "),
            _script(_one(APPLY, '<Param name="ModelFile" type="RichOpenFile" value="bad/other.npz"/>')),
        )
    )
    return out


def _then(*makes):
    def make(w, f):
        for m in makes:
            m(w, f)

    return make


# ---------------------------------------------------------------------------
# options out of range, every command
def _rule(cls, name: str) -> str:
    """A setting's documented range, from its declaration (``>= 0 and <= 0.05``)."""
    s = next(s for f, s, _ in settings_of(cls) if f.name == name)
    parts = [f"> {s.gt:g}" + (" or 0" if s.zero_ok else "")] if s.gt is not None else []
    parts += [f">= {s.ge:g}"] if s.ge is not None else []
    parts += [f"<= {s.le:g}"] if s.le is not None else []
    return " and ".join(parts)


def _setting(stage: str, name: str, rule: str, got: str) -> str:
    return f"{stage} setting '{name}' must be {rule}, got {got}"


def _research_drape_settings() -> str:
    public = {f.name for f, _, _ in public_settings(DrapeParams)}
    return ", ".join(sorted({f.name for f, _, _ in settings_of(DrapeParams)} - public))


def _option_cases() -> list[Case]:
    transfer = (*TRANSFER, "{w}/" + G, *BODIES, *OUT_PLY)
    learn = ("learn", "{w}/" + DS, "--target", "pear", "-o", "{w}/out.npz", "--no-tune")
    build = ("dataset", "build", "{w}/db", "--styles", "tshirt_classic", "--bodies", "banana", "-q")
    drape = ("drape", "tshirt_classic", "-o", "{w}/dr.ply", "-q")
    evaluate = ("evaluate", "{w}/" + DS, "-o", "{w}/ev", "--no-report")
    batch = ("batch", "{w}/" + DS, "--script", "{w}/" + S, "-o", "{w}/out", "--quiet")
    from gst_filters.transfer.params import LearnParams, TransferParams

    rows = [
        # transfer
        (
            transfer,
            ("--clearance", "-1"),
            _setting("transfer", "clearance", _rule(TransferParams, "clearance"), "-1.0"),
        ),
        (transfer, ("--clearance", "inf"), "transfer setting 'clearance' expects a finite number, got inf"),
        (transfer, ("--clearance", "500%"), "Invalid value for '--clearance': '500%' is not a valid float."),
        (
            transfer,
            ("--field-anchor-length", "0"),
            _setting("transfer", "field_anchor_length", _rule(TransferParams, "field_anchor_length"), "0.0"),
        ),
        (
            transfer,
            ("--field-anchor-length", "2"),
            _setting("transfer", "field_anchor_length", _rule(TransferParams, "field_anchor_length"), "2.0"),
        ),
        (
            transfer,
            ("--field-anchor-loose", "-1"),
            _setting("transfer", "field_anchor_loose", _rule(TransferParams, "field_anchor_loose"), "-1.0"),
        ),
        (transfer, ("--mode", "bogus"), f"Invalid value for '--mode': 'bogus' is not one of {MODES}."),
        # (the neighbour count is a research setting: no option, so none of 1e9)
        (
            transfer,
            ("--field-neighbours", "1000000000"),
            "No such option '--field-neighbours'. (Did you mean one of: '--field-anchor-length', "
            "'--field-anchor-loose'?)",
        ),
        (
            ("transfer", "{w}/" + M, "{w}/" + G, "--standard-body", "{w}/" + B, *OUT_PLY),
            (),
            "Missing option '--target-body'.",
        ),
        (transfer, ("extra",), "Got unexpected extra argument (extra)"),
        # learn
        (learn, ("--components", "-1"), _setting("learn", "components", _rule(LearnParams, "components"), "-1")),
        (learn, ("--components", "1.5"), "Invalid value for '--components': '1.5' is not a valid integer."),
        (
            learn,
            ("--components", "1000"),
            f"components = 1000 but the 3 training styles give only {3 - 1} non-zero components",
        ),
        (learn, ("--variance", "0"), _setting("learn", "variance", _rule(LearnParams, "variance"), "0.0")),
        (learn, ("--variance", "1.5"), _setting("learn", "variance", _rule(LearnParams, "variance"), "1.5")),
        (learn, ("--min-count", "0"), _setting("learn", "min_count", _rule(LearnParams, "min_count"), "0")),
        (learn, ("--max-distance", "nan"), "learn setting 'max_distance' expects a finite number, got nan"),
        (learn, ("--variant", "bogus"), "Invalid value for '--variant': 'bogus' is not one of 'pass1', 'averaged'."),
        (learn, ("--components", "2", "--variance", "0.5"), "give --components or --variance, not both"),
        (
            ("learn", "{w}/" + DS, "--target", "nobody", "-o", "{w}/out.npz", "--no-tune"),
            (),
            "{w}/ds/manifest.json: no body 'nobody'; bodies: banana, pear",
        ),
        # batch
        (batch, ("-j", "0"), "Invalid value for '-j' / '--jobs': 0 is not in the range x>=1."),
        (batch, ("--jobs", "-4"), "Invalid value for '-j' / '--jobs': -4 is not in the range x>=1."),
        (batch, ("-j", "many"), "Invalid value for '-j' / '--jobs': 'many' is not a valid integer range."),
        (("batch", "{w}/" + DS, "-o", "{w}/out"), (), "Missing option '--script'."),
        # dataset build (refused before the triangulation)
        (build, ("--vertices", "0"), "--vertices must be >= 50, got 0"),
        (build, ("--vertices", "49"), "--vertices must be >= 50, got 49"),
        (build, ("--jobs", "0"), "--jobs must be >= 1, got 0"),
        (build, ("--edge-length", "0"), "--edge-length must be in [0.001, 0.2] m, got 0.0"),
        (build, ("--edge-length", "5"), "--edge-length must be in [0.001, 0.2] m, got 5.0"),
        (build, ("--vertices", "500", "--edge-length", "0.02"), "--vertices and --edge-length exclude each other"),
        (build, ("--coarse-vertices", "-1"), "--coarse-vertices must be >= 0, got -1"),
        (
            build,
            ("--styles", "bogus"),
            f"--styles: unknown style(s) bogus; valid: {', '.join(sorted(STYLES))} or 'all'",
        ),
        (build, ("--styles", " , "), "--styles: no style given"),
        (build, ("--styles", "tshirt_classic,tshirt_classic"), "--styles: a style is named twice"),
        (build, ("--bodies", "nobody"), f"unknown body 'nobody'; valid: {', '.join(FAMILY_BODIES)}"),
        (build, ("--bodies", ","), "--bodies: no body given"),
        (build, ("--arm-placement", "sideways"), "arm placement must be one of axis, centreline, got 'sideways'"),
        (
            build,
            ("--drape-for", "tshirt_classic:cloth_friction=-1"),
            "--drape-for: style 'tshirt_classic': "
            + _setting("drape", "cloth_friction", _rule(DrapeParams, "cloth_friction"), "-1.0"),
        ),
        (build, ("--drape-for", "friction"), "--drape-for 'friction': expected STYLE:NAME=VALUE"),
        (
            build,
            ("--drape-for", "gown_column:cloth_friction=1"),
            "--drape-for 'gown_column:cloth_friction=1': style 'gown_column' is not among the styles built",
        ),
        (
            build,
            ("--drape-for", "tshirt_classic:seed=2"),
            "--drape-for 'tshirt_classic:seed=2': the perturbed drape's seed is the build's (--perturbation, --seed), "
            "not a style's",
        ),
        (
            build,
            ("--vertices-for", "tshirt_classic=10"),
            "--vertices-for 'tshirt_classic=10': vertex count must be >= 50",
        ),
        (
            build,
            ("--vertices-for", "tshirt_classic"),
            "--vertices-for 'tshirt_classic': expected STYLE=N (N an integer)",
        ),
        (
            build,
            ("--arm-placement-for", "tshirt_classic=up"),
            "--arm-placement-for 'tshirt_classic=up': expected STYLE=axis|centreline",
        ),
        (build, ("--no-perturbed", "--perturbed-on", "banana"), "--perturbed-on needs --perturbed"),
        (build, ("--perturbed-on", "pear"), "--perturbed-on: body/bodies pear not among --bodies (banana)"),
        (build, ("--no-perturbed-for", "gown_column"), "--no-perturbed-for 'gown_column': not among the styles built"),
        # drape (refused before the drape)
        (drape, ("--vertices", "0"), "--vertices must be >= 50, got 0"),
        (drape, ("--vertices", "100", "--edge-length", "0.02"), "--vertices and --edge-length exclude each other"),
        (drape, ("--edge-length", "0"), "--edge-length must be in [0.001, 0.2] m, got 0.0"),
        (drape, ("--edge-length", "-1"), "--edge-length must be in [0.001, 0.2] m, got -1.0"),
        (drape, ("--edge-length", "1e308"), "--edge-length must be in [0.001, 0.2] m, got 1e+308"),
        (drape, ("--edge-length", "0.0001"), "--edge-length must be in [0.001, 0.2] m, got 0.0001"),
        (drape, ("--coarse-vertices", "-1"), "--coarse-vertices must be >= 0, got -1"),
        (
            drape,
            ("--perturbation", "-1"),
            _setting("drape", "perturbation", _rule(DrapeParams, "perturbation"), "-1.0"),
        ),
        (drape, ("--seed", "-1"), _setting("drape", "seed", _rule(DrapeParams, "seed"), "-1")),
        (
            drape,
            ("--set", "bogus=1"),
            f"--set 'bogus=1': unknown drape setting 'bogus'; valid: {_research_drape_settings()}",
        ),
        (drape, ("--set", "contact_weight=abc"), "--set 'contact_weight=abc': contact_weight must be a number"),
        (
            drape,
            ("--set", "contact_weight=-1"),
            _setting("drape", "contact_weight", _rule(DrapeParams, "contact_weight"), "-1.0"),
        ),
        (drape, ("--set", "nonsense"), "--set 'nonsense': expected NAME=VALUE"),
        (
            drape,
            ("--set", "perturbation=0.1"),
            "--set 'perturbation=0.1': perturbation has its own option, --perturbation",
        ),
        (
            drape,
            ("--set", "contact_weight=1", "--set", "contact_weight=2"),
            "--set 'contact_weight=2': contact_weight is given twice",
        ),
        (drape, ("-b", "nobody"), f"unknown sample body 'nobody'; valid: {', '.join(FAMILY_BODIES)} or a mesh file"),
        (drape, ("--arm-placement", "sideways"), "arm placement must be one of axis, centreline, got 'sideways'"),
        (
            ("drape", "nostyle", "-o", "{w}/dr.ply", "-q"),
            (),
            "nostyle: not a placed pattern (.npz), a pattern spec (.json) nor a library style "
            f"({', '.join(style_names())})",
        ),
        # evaluate (refused before the evaluation)
        (evaluate, ("--tie-margin", "-1"), "--tie-margin must be in [0, 1), got -1.0"),
        (evaluate, ("--tie-margin", "1"), "--tie-margin must be in [0, 1), got 1.0"),
        (evaluate, ("--max-distance", "-1"), "max_distance must be > 0, got -1.0"),
        (evaluate, ("--max-distance", "0"), "max_distance must be > 0, got 0.0"),
        (evaluate, ("--renders", "-1"), "--renders must be >= 0, got -1"),
        (evaluate, ("--quick", "--variant", "mean/pass1/mask"), "give --quick or --variant, not both"),
        (evaluate, ("--variant", "bogus"), VARIANT_USAGE.format(text="bogus")),
        (
            evaluate,
            ("--variant", "field/pass1/mask/neighbours=0"),
            VARIANT_USAGE.format(text="field/pass1/mask/neighbours=0"),
        ),
        (evaluate, ("--targets", "banana"), "{w}/ds/manifest.json: target 'banana' is the standard body"),
        (evaluate, ("--targets", "nobody"), "{w}/ds/manifest.json: no body 'nobody'; bodies: banana, pear"),
        (
            evaluate,
            ("--quick", "--selection-body", "apple"),
            "selection body 'apple' is not a target body of the evaluation; targets: pear",
        ),
        # pattern, script, filters
        (
            ("pattern", "mesh", "tshirt_classic", "-o", "{w}/p.ply"),
            ("--edge-length", "0"),
            "--edge-length must be in [0.001, 0.2] m, got 0.0",
        ),
        (
            ("pattern", "mesh", "tshirt_classic", "-o", "{w}/p.ply"),
            ("--edge-length", "5"),
            "--edge-length must be in [0.001, 0.2] m, got 5.0",
        ),
        (
            ("pattern", "mesh", "nostyle", "-o", "{w}/p.ply"),
            (),
            f"unknown style 'nostyle': not a library style ({', '.join(style_names())}) nor a .json spec",
        ),
        (
            ("pattern", "export", "nostyle", "-o", "{w}/p.json"),
            (),
            f"unknown style 'nostyle'; valid: {', '.join(style_names())}",
        ),
        (
            ("script", "export", "Zzyzx Qqq", "-o", "{w}/x.mlx"),
            (),
            "unknown filter 'Zzyzx Qqq': neither one of ours nor a supported pymeshlab built-in (see `gst filters`)",
        ),
        (("filters", "zzyzx"), (), f"gst filters: {_unknown_filter('zzyzx')}"),
        (("nocommand",), (), "No such command 'nocommand'."),
    ]
    return [
        Case("options", " ".join(a for a in (*base, *more) if "{w}" not in a), (*base, *more), msg)
        for base, more, msg in rows
    ]


# ---------------------------------------------------------------------------
# outputs: never '', never the current folder, never an input, never a
# folder the tool did not write, never where nothing can be written
def _output_cases() -> list[Case]:
    transfer = (*TRANSFER, "{w}/" + G, *BODIES, "-o")
    learn = ("learn", "{w}/" + DS, "--target", "pear", "--no-tune", "-o")
    export = ("script", "export", "Remove Duplicate Vertices", "-o")
    drape = ("drape", "tshirt_classic", "-q", "-o")
    run = ("run", "{w}/" + S, "-i", "{w}/" + B, "-i", "{w}/" + T, "-i", "{w}/" + G, "--quiet", "-o")
    batch = ("batch", "{w}/" + DS, "--script", "{w}/" + S, "--quiet", "-o")
    evaluate = ("evaluate", "{w}/" + DS, "--quick", "--no-report", "-o")
    build = ("dataset", "build", "--styles", "tshirt_classic", "--bodies", "banana", "-q")
    empty_file = "'': an empty name is not a file name"
    proc_file = "cannot write beside it (" + ENOENT + ")"  # (no file can be made in /proc)
    proc_folder = "cannot create a folder beside it (" + ENOENT + ")"
    rows = [
        (transfer, ("",), empty_file),
        (transfer, (".",), "Invalid value for '-o' / '--output': File '.' is a directory."),
        (transfer, ("/proc/x.ply",), "/proc/x.ply: " + proc_file),
        (transfer, ("{w}/mine/notes.txt",), "{w}/mine/notes.txt: exists; use --force to replace it"),
        (transfer, ("{w}/mine/notes.txt", "--force"), "{w}/mine/notes.txt: the output must be a .ply file"),
        (transfer, ("{w}/no/out.ply",), "{w}/no/out.ply: folder {w}/no does not exist"),
        (transfer, ("{w}/" + M, "--force"), "{w}/" + M + ": is an input of this command; refusing to overwrite it"),
        (learn, ("",), empty_file),
        (learn, ("/proc/x.npz",), "/proc/x.npz: " + proc_file),
        (learn, ("{w}/" + M,), "{w}/" + M + ": exists; use --force to replace it"),
        (learn, ("{w}/out.txt",), "{w}/out.txt: a model file must end in .npz"),
        (learn, ("{w}/" + DS,), "Invalid value for '-o' / '--output': File '{w}/ds' is a directory."),
        (export, ("",), empty_file),
        (export, ("/proc/x.mlx",), "/proc/x.mlx: " + proc_file),
        (export, ("{w}/" + S,), "{w}/" + S + ": exists; use --force to replace it"),
        (drape, ("",), empty_file),
        (drape, ("/proc/x.ply",), "/proc/x.ply: " + proc_file),
        (drape, ("{w}/" + S,), "{w}/" + S + ": exists; refusing to overwrite"),
        (("pattern", "export", "tshirt_classic", "-o"), ("/proc/x.json",), "/proc/x.json: " + proc_file),
        (("pattern", "export", "tshirt_classic", "-o"), ("{w}/" + S,), "{w}/" + S + ": exists; refusing to overwrite"),
        (("pattern", "mesh", "tshirt_classic", "-o"), ("",), empty_file),
        (("pattern", "mesh", "tshirt_classic", "-o"), ("/proc/x.ply",), "/proc/x.ply: " + proc_file),
        (run, ("/proc/x",), "/proc/x: " + proc_folder),
        (run, ("{w}/" + S,), "Invalid value for '-o' / '--output': Directory '{w}/" + S + "' is a file."),
        (batch, ("/proc/x",), "/proc/x: " + proc_folder),
        (batch, ("{w}/" + S, "--force"), "Invalid value for '-o' / '--output': Directory '{w}/" + S + "' is a file."),
        (batch, ("{w}",), "{w}: holds the current folder ({w}/cwd); refusing to write there"),
        (evaluate, ("/proc/x",), "/proc/x: " + proc_folder),
        (evaluate, ("{w}/" + S,), "{w}/" + S + ": exists and is not a folder; refusing to replace it"),
        (evaluate, ("{w}/mine",), "{w}/mine: holds files this tool did not write; refusing to write into it"),
        (build, ("/proc/x",), "/proc/x: " + proc_folder),
        (build, ("{w}/" + S, "--force"), "Invalid value for 'OUT': Directory '{w}/" + S + "' is a file."),
        (build, ("{w}/mine", "--force"), "{w}/mine: holds files this tool did not write; refusing to replace it"),
    ]
    return [
        Case(
            "outputs",
            " ".join(a for a in base if "{w}" not in a) + " " + " ".join(a.replace("{w}/", "") or "''" for a in more),
            (*base, *more),
            msg,
        )
        for base, more, msg in rows
    ]


# ---------------------------------------------------------------------------
# the filters, called as pymeshlab's are (layers 0-2: banana, pear, a garment)
@dataclass(frozen=True)
class FilterCase:
    name: str
    filter: str
    params: Callable  # (w) -> keyword values
    message: Callable  # (w, facts) -> the exception's message
    make: Callable | None = None

    @property
    def id(self) -> str:
        return f"filters: {self.name}"


_NAMES = (
    "model_file, standard_body, target_body, garment, mode, resolve_collisions, clearance, field_anchor_length, "
    "field_anchor_loose, rest_lengths, garment_body"
)


def _filter_cases() -> list[FilterCase]:
    a, lrn = APPLY_PY, LEARN_PY

    def apply(**kw):
        return lambda w: {"model_file": str(w / M), **kw}

    def learn(**kw):
        return lambda w: {"model_file": str(w / "out.npz"), "garment_layers": "2:2", **kw}

    def fixed(text):
        return lambda w, f: text.format(w=w)

    return [
        FilterCase(
            "clearance 1e308",
            a,
            apply(clearance=1e308),
            fixed(f"filter '{a}': parameter 'clearance' (Clearance) = 1e+308 is out of range, valid: in [0.0, 0.05]"),
        ),
        FilterCase(
            "clearance 500 %",
            a,
            apply(clearance=gst_filters.Percentage(500)),
            lambda w, f: (
                f"filter '{a}': parameter 'clearance' (Clearance) = 500% of layer 1's bounding-box diagonal "
                f"({diagonal(f.Vt):.4g} m) is {5 * diagonal(f.Vt):.4g} m, out of range, valid: >= 0 and <= 0.05 m"
            ),
        ),
        FilterCase(
            "a wrong-case parameter",
            a,
            apply(Clearance=0.01),
            fixed(
                f"filter '{a}' has no parameter 'Clearance' (did you mean 'clearance'? names are case-sensitive); "
                f"valid: {_NAMES}"
            ),
        ),
        FilterCase(
            "an unknown parameter", a, apply(bogus=1), fixed(f"filter '{a}' has no parameter 'bogus'; valid: {_NAMES}")
        ),
        FilterCase(
            "an unknown mode",
            a,
            apply(mode="bogus"),
            fixed(f"filter '{a}': parameter 'mode' (Mode) expects one of {MODES}, got 'bogus'"),
        ),
        FilterCase(
            "a layer the MeshSet lacks",
            a,
            apply(garment=9),
            fixed(f"filter '{a}': parameter 'garment' = 9 is not a layer; the MeshSet has 3 layer(s), ids 0..2"),
        ),
        FilterCase(
            "layer -1",
            a,
            apply(garment=-1),
            fixed(f"filter '{a}': parameter 'garment' (Garment) expects a mesh layer index (int >= 0), got -1"),
        ),
        FilterCase(
            "layer True",
            a,
            apply(garment=True),
            fixed(f"filter '{a}': parameter 'garment' (Garment) expects a mesh layer index (int >= 0), got True"),
        ),
        FilterCase(
            "layer 1.5",
            a,
            apply(garment=1.5),
            fixed(f"filter '{a}': parameter 'garment' (Garment) expects a mesh layer index (int >= 0), got 1.5"),
        ),
        FilterCase(
            "no model for mode field",
            a,
            lambda w: {"model_file": ""},
            fixed(f"filter '{a}': mode 'field' needs parameter 'model_file' (ModelFile)"),
        ),
        FilterCase(
            "a .npy renamed .npz",
            a,
            lambda w: {"model_file": str(w / "bad" / "npy.npz")},
            fixed("{w}/bad/npy.npz: not a readable model file (File is not a zip file)"),
            _npy_renamed,
        ),
        FilterCase(
            "bodies of two topologies",
            a,
            apply(standard_body=2),
            lambda w, f: (
                f"filter '{a}': standard body ({len(f.Vg)} vertices, {len(f.Fg)} faces) and target body "
                f"({len(f.Vt)} vertices, {len(f.Fb)} faces) must share one topology"
            ),
        ),
        FilterCase(
            "an unknown filter",
            "no_such_filter",
            lambda w: {},
            fixed("unknown filter 'no_such_filter'; valid: " + ", ".join(gst_filters.filter_list())),
        ),
        FilterCase(
            "learn: a garment pair of two topologies",
            lrn,
            learn(garment_layers="2:1"),
            lambda w, f: (
                f"filter '{lrn}': parameter 'garment_layers' pair 2:1: layer 2 ('banana', {len(f.Vg)} "
                f"vertices, {len(f.Fg)} faces) and layer 1 ('pear', {len(f.Vt)} vertices, {len(f.Fb)} faces) must "
                "share one topology"
            ),
        ),
        FilterCase(
            "learn: no model file",
            lrn,
            learn(model_file=""),
            fixed(f"filter '{lrn}': parameter 'model_file' (ModelFile) is required"),
        ),
        FilterCase(
            "learn: a model file not .npz",
            lrn,
            learn(model_file="m.txt"),
            fixed(f"filter '{lrn}': parameter 'model_file' (ModelFile) expects a path ending in .npz, got 'm.txt'"),
        ),
        FilterCase(
            "learn: an existing model file",
            lrn,
            lambda w: {"model_file": str(w / M)},
            fixed(f"filter '{lrn}': model file {{w}}/{M} exists; set 'overwrite' to replace it"),
        ),
        FilterCase(
            "learn: garment layers 'x'",
            lrn,
            learn(garment_layers="x"),
            fixed(
                f"filter '{lrn}': parameter 'garment_layers' item 'x' is not '<standard layer>:<target layer>' "
                "(e.g. '2:3, 4:5')"
            ),
        ),
        FilterCase(
            "learn: a garment layer the MeshSet lacks",
            lrn,
            learn(garment_layers="2:9"),
            fixed(
                f"filter '{lrn}': parameter 'garment_layers' = 9 is not a layer; the MeshSet has 3 layer(s), ids 0..2"
            ),
        ),
        FilterCase(
            "learn: components -1",
            lrn,
            learn(components=-1),
            fixed(f"filter '{lrn}': parameter 'components' (Components) = -1 is out of range, valid: >= 0"),
        ),
        FilterCase(
            "learn: a dataset that is not there",
            lrn,
            learn(dataset="/nonexistent/ds", target_body_name="pear"),
            fixed("/nonexistent/ds: dataset folder does not exist"),
        ),
        FilterCase(
            "learn: a dataset without a target body",
            lrn,
            lambda w: {"model_file": str(w / "out.npz"), "dataset": str(w / DS)},
            fixed(f"filter '{lrn}': with 'dataset', parameter 'target_body_name' is required"),
        ),
        FilterCase(
            "fold curvature of layer 5",
            FOLD_PY,
            lambda w: {"mesh": 5},
            fixed(f"filter '{FOLD_PY}': parameter 'mesh' = 5 is not a layer; the MeshSet has 3 layer(s), ids 0..2"),
        ),
        FilterCase(
            "a body preset that is not one",
            "generate_body",
            lambda w: {"body": "bogus"},
            fixed(f"unknown sample body 'bogus'; valid: {', '.join(FAMILY_BODIES)} or a mesh file"),
        ),
    ]


# ---------------------------------------------------------------------------
# permissions: the gst console script run as an unprivileged user (root
# reads and writes anything, so these run as "nobody" where the system
# lets the test switch to it)
@dataclass(frozen=True)
class PermissionCase:
    name: str
    argv: tuple
    message: str  # formatted with w
    lock: tuple = ()  # paths (relative to w) made unreadable (files) or unwritable (folders)

    @property
    def id(self) -> str:
        return f"permissions: {self.name}"


def _unreadable_model_script(w):
    (w / "bad.mlx").write_text(_one(APPLY, '<Param name="ModelFile" type="RichOpenFile" value="bad/locked.npz"/>'))


PERMISSION_CASES = [
    PermissionCase(
        "an unreadable mesh given to gst run",
        ("run", "{w}/" + S, "-i", "{w}/" + B, "-i", "{w}/" + T, "-i", "{w}/bad/locked.ply", "-o", "{w}/out", "--quiet"),
        "Invalid value for '-i' / '--input': File '{w}/bad/locked.ply' is not readable.",
        ("bad/locked.ply",),
    ),
    PermissionCase(
        "an unreadable script",
        ("run", "{w}/" + S, "-i", "{w}/" + B, "-o", "{w}/out", "--quiet"),
        "Invalid value for 'SCRIPT': File '{w}/" + S + "' is not readable.",
        (S,),
    ),
    PermissionCase(
        "an unreadable mesh of a project",
        ("run", "{w}/" + S_ANY, "--project", "{w}/p.mlp", "-o", "{w}/out", "--quiet"),
        "{w}/p.mlp:4: layer 0 ('g'): {w}/bad/locked.ply: cannot read (" + EACCES + ")",
        ("bad/locked.ply",),
    ),
    PermissionCase(
        "an unreadable garment of a dataset",
        ("learn", "{w}/" + DS, "--target", "pear", "-o", "{w}/out.npz", "--no-tune"),
        "{w}/" + G1T + ": cannot read (" + EACCES + ")",
        (G1T,),
    ),
    PermissionCase(
        "an unreadable manifest",
        ("learn", "{w}/" + DS, "--target", "pear", "-o", "{w}/out.npz", "--no-tune"),
        "{w}/ds/manifest.json: cannot read manifest (" + EACCES + ")",
        ("ds/manifest.json",),
    ),
    PermissionCase(
        "an unreadable model in a script",
        ("run", "{w}/bad.mlx", "-i", "{w}/" + B, "-i", "{w}/" + T, "-i", "{w}/" + G, "-o", "{w}/out", "--quiet"),
        "{w}/bad.mlx:3: filter '" + APPLY + "': {w}/bad/locked.npz: not a readable model file (" + EACCES + ")",
        ("bad/locked.npz",),
    ),
    PermissionCase(
        "gst run into a folder without write permission",
        ("run", "{w}/" + S, "-i", "{w}/" + B, "-i", "{w}/" + T, "-i", "{w}/" + G, "-o", "{w}/locked/out", "--quiet"),
        "{w}/locked/out: cannot create a folder beside it (" + EACCES + ")",
        ("locked",),
    ),
    PermissionCase(
        "gst run replacing a folder without write permission",
        (
            "run",
            "{w}/" + S,
            "-i",
            "{w}/" + B,
            "-i",
            "{w}/" + T,
            "-i",
            "{w}/" + G,
            "-o",
            "{w}/locked",
            "--quiet",
            "--force",
        ),
        "{w}/locked: cannot replace it (" + EACCES + ")",
        ("locked",),
    ),
    PermissionCase(
        "gst transfer into a folder without write permission",
        (*TRANSFER, "{w}/" + G, *BODIES, "-o", "{w}/locked/out.ply"),
        "{w}/locked/out.ply: cannot write beside it (" + EACCES + ")",
        ("locked",),
    ),
    PermissionCase(
        "gst evaluate into a folder without write permission (refused before the evaluation)",
        ("evaluate", "{w}/" + DS, "--quick", "--no-report", "-o", "{w}/locked"),
        "{w}/locked: cannot write into it (" + EACCES + ")",
        ("locked",),
    ),
    PermissionCase(
        "gst batch into a folder without write permission",
        ("batch", "{w}/" + DS, "--script", "{w}/" + S, "--quiet", "-o", "{w}/locked/out"),
        "{w}/locked/out: cannot create a folder beside it (" + EACCES + ")",
        ("locked",),
    ),
    PermissionCase(
        "gst script export into a folder without write permission",
        ("script", "export", "Remove Duplicate Vertices", "-o", "{w}/locked/x.mlx"),
        "{w}/locked/x.mlx: cannot write beside it (" + EACCES + ")",
        ("locked",),
    ),
]


@pytest.fixture(scope="module")
def as_nobody():
    """The command prefix that runs the gst console script as user nobody
    (65534), checked to start; the test is skipped where the system does
    not allow it."""
    if os.geteuid() != 0:
        prefix: list[str] = []  # (already unprivileged)
    elif shutil.which("setpriv"):
        prefix = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
    elif shutil.which("runuser"):
        prefix = ["runuser", "-u", "nobody", "--"]
    else:
        pytest.skip("neither setpriv nor runuser: cannot run gst as an unprivileged user")
    if not GST.is_file():
        pytest.skip(f"no console script {GST}")
    try:
        r = subprocess.run([*prefix, str(GST), "--version"], capture_output=True, text=True, timeout=120, cwd="/")
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"cannot run {GST} as an unprivileged user: {exc}")
    if r.returncode != 0:
        pytest.skip(f"{GST} does not run as an unprivileged user: {r.stderr.strip()[-300:]}")
    assert r.stderr == "", r.stderr  # (no traceback: numba finds a cache folder without a writable home)
    return prefix


@pytest.fixture
def shared_work(base, as_nobody):
    """A copy of the work folder the unprivileged user can read (and write
    at its top), outside the test's private tmp_path."""
    src, facts = base
    top = Path(tempfile.mkdtemp(prefix="gst-corpus-"))
    w = top / "w"
    shutil.copytree(src, w)
    for d, _, files in os.walk(top):
        os.chmod(d, 0o755)
        for n in files:
            os.chmod(os.path.join(d, n), 0o644)
    os.chmod(w, 0o777)
    try:
        yield w, facts
    finally:
        for d, _, _ in os.walk(top):
            os.chmod(d, 0o755)
        shutil.rmtree(top)


@pytest.mark.parametrize("case", PERMISSION_CASES, ids=lambda c: c.id)
def test_no_permission_is_one_line_exit_2_nothing_written(shared_work, as_nobody, case):
    w, facts = shared_work
    shutil.copy(w / G, w / "bad" / "locked.ply")
    shutil.copy(w / M, w / "bad" / "locked.npz")
    _with_project("bad/locked.ply")(w, facts)
    _unreadable_model_script(w)
    (w / "locked").mkdir()
    for rel in case.lock:
        os.chmod(w / rel, 0o555 if (w / rel).is_dir() else 0o600)
    before = snapshot(w)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    r = subprocess.run(
        [*as_nobody, str(GST), *(a.format(w=w) for a in case.argv)],
        capture_output=True,
        text=True,
        cwd=w / "cwd",
        env=env,
        timeout=300,
    )
    assert (r.returncode, r.stderr, r.stdout) == (2, f"error: {case.message.format(w=w)}\n", "")
    assert snapshot(w) == before


# ---------------------------------------------------------------------------
# the tests
CASES = _mesh_cases() + _script_cases() + _project_cases() + _model_cases() + _option_cases() + _output_cases()
FILTER_CASES = _filter_cases()


def test_the_corpus_is_large_and_names_each_case_once():
    ids = [c.id for c in CASES] + [c.id for c in FILTER_CASES] + [c.id for c in PERMISSION_CASES]
    assert len(ids) == len(set(ids)), sorted(i for i in ids if ids.count(i) > 1)
    assert len(ids) >= 200
    kinds = {c.kind for c in CASES} | {"filters", "permissions"}
    assert kinds == {"meshes", "scripts", "projects", "models", "options", "outputs", "filters", "permissions"}


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_bad_input_is_one_line_exit_2_nothing_written(work, case):
    w, facts = work
    if case.make is not None:
        case.make(w, facts)
    before = snapshot(w)
    r = CliRunner().invoke(main, [a.format(w=w) for a in case.argv])
    message = case.message(w, facts) if callable(case.message) else case.message.format(w=w)
    assert (r.exit_code, r.output) == (2, f"error: {message}\n"), r.output
    assert r.stdout == "", "the line goes to stderr"
    assert snapshot(w) == before


@pytest.mark.parametrize("case", FILTER_CASES, ids=lambda c: c.id)
def test_bad_filter_input_is_one_line_and_changes_nothing(work, case):
    w, facts = work
    if case.make is not None:
        case.make(w, facts)
    ms = pymeshlab.MeshSet()
    load_meshes(ms, [w / B, w / T, w / G])
    layers = [(ms.mesh(i).label(), ms.mesh(i).vertex_number()) for i in range(ms.mesh_number())]
    before = snapshot(w)
    with pytest.raises(GSTError) as ei:
        gst_filters.apply_filter(ms, case.filter, **case.params(w))
    assert str(ei.value) == case.message(w, facts)
    assert [(ms.mesh(i).label(), ms.mesh(i).vertex_number()) for i in range(ms.mesh_number())] == layers
    assert snapshot(w) == before
