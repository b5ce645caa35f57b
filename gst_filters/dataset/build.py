"""Build a dataset folder by draping every style on every body
(``gst dataset build``; layout in ``docs/dataset.md``).

What is built
-------------
For each style the pattern is triangulated **once** (one
:class:`~gst_filters.patterns.PatternMesh`), then placed around and
draped on every body, so all garments of a style share one topology (the
pattern's welded faces).  Optionally the style is draped once more on the
standard body from a randomly perturbed start (the drape's noise floor,
``styles.<s>.perturbed``), and, with ``perturbed_on``, on other bodies too
(the noise of the re-drape on a target body: how near to it any garment
can be expected to come).

Determinism
-----------
``manifest.json`` and every mesh depend only on the inputs (styles, bodies,
drape parameters, perturbation and seed), never on ``jobs`` or on the order
in which jobs finish: the drape is deterministic (its parallel loops write
disjoint rows, the sums are made serially), each job
writes only its own file and the manifest is assembled in sorted order.
Wall-clock times are the one thing that differs between runs; they go to
``times.json`` beside the manifest (read by ``gst evaluate``), not into it.

Failures
--------
A style whose placement or drape fails on any body (a step cap, a quality
gate) is either the end of the build (``keep_going=False``: a
:class:`~gst_filters.errors.DrapeFailedError`, no output folder) or left
out of ``styles`` and listed under ``failed`` with its reasons
(``keep_going=True``; there a style whose only failure is its perturbed
drape stays, without ``perturbed``, the reasons under
``perturbed_failed``).  The folder is written under a temporary name
beside ``out`` and renamed when complete.

Reuse
-----
``reuse`` (``gst dataset build --reuse DIR``) copies every drape whose
inputs match one of an earlier build's drapes (body bytes, the style's
pattern parameters and triangulation, the drape parameters, the same
gst_filters version) instead of simulating it again: the same bytes (a
recorded failure is the same failure), so adding or re-meshing one style
of a large dataset costs only that style's drapes.  The good drapes of a
style left out for a failure (their meshes are not kept) are reused as
records where that failure is reused, and draped again where it is not.

Inputs are described by :class:`BodySource` and :class:`StyleSource`, so the
same orchestration drapes the library styles on the sample bodies (the
command) or the analytic skirt on revolved bodies (tests, demonstrations).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field

import numpy as np

from gst_filters.errors import BadFileError, BadParameterError, DrapeFailedError, GSTError
from gst_filters.dataset.drape_job import write_json_atomic

__all__ = [
    "BodySource",
    "StyleSource",
    "LibraryPlacer",
    "SkirtPlacer",
    "sample_body_sources",
    "library_style_sources",
    "primitive_body_sources",
    "primitive_style_source",
    "build_dataset",
    "TIMES_FILE",
]

#: the file beside ``manifest.json`` that holds wall-clock times
TIMES_FILE = "times.json"


# ---------------------------------------------------------------------------
# inputs
@dataclass(frozen=True)
class BodySource:
    """One body of the dataset.

    Attributes
    ----------
    name : str
    V : (n, 3) float64, F : (m, 3) int64
        the closed body mesh (metres, z up).
    info : dict
        extra manifest keys of the body (``type``, ``measurements_cm``, ...).
    file : str or None
        a PLY to copy byte for byte into ``bodies/<name>.ply`` (the baked
        sample bodies); None writes ``V, F``.
    """

    name: str
    V: np.ndarray
    F: np.ndarray
    info: dict = field(default_factory=dict)
    file: str | None = None


@dataclass(frozen=True)
class StyleSource:
    """One style of the dataset.

    Attributes
    ----------
    name : str
    garment_type : str
    params : dict
        pattern parameters (JSON-able), recorded in the manifest.
    placer : callable (body_V, body_F, body_name) -> PlacedPattern
        must be picklable (jobs run in other processes) and give the same
        triangulation for every body.
    drape_overrides : dict
        :class:`~gst_filters.drape.solver.DrapeParams` fields changed for
        this style only.
    info : dict
        extra manifest keys of the style (edge length, pattern vertices).
    perturbed : bool
        False: no perturbed drape of this style even where the build makes
        them (recorded as ``no_perturbed`` in its manifest entry).
    """

    name: str
    garment_type: str
    params: dict
    placer: object
    drape_overrides: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    perturbed: bool = True


class LibraryPlacer:
    """Places one triangulation of a library pattern around any body."""

    def __init__(self, pattern, mesh, arm_placement: str = "axis"):
        self.pattern = pattern
        self.mesh = mesh
        self.arm_placement = arm_placement

    def __call__(self, body_V, body_F, body_name):
        from gst_filters.patterns import place_pattern

        return place_pattern(self.pattern, body_V, body_F, mesh=self.mesh, what=f"body {body_name}",
                             arm_placement=self.arm_placement)


class SkirtPlacer:
    """The analytic two-panel skirt of :mod:`~gst_filters.drape.primitives`
    (independent of the body; for tests and demonstrations)."""

    def __init__(self, nu: int = 9, nv: int = 7, **kw):
        self.nu, self.nv, self.kw = int(nu), int(nv), dict(kw)

    def __call__(self, body_V, body_F, body_name):
        from gst_filters.drape.primitives import skirt_pattern

        return skirt_pattern(self.nu, self.nv, **self.kw)


def sample_body_sources(names) -> list[BodySource]:
    """The baked sample bodies (``banana``, ``pear``, ``apple``), measurements
    from their facts JSON."""
    from gst_filters.io.bodies import SAMPLE_BODIES, load_body, load_body_info, sample_body_path

    out = []
    for n in names:
        if n not in SAMPLE_BODIES:
            raise BadParameterError(f"unknown body {n!r}; valid: {', '.join(SAMPLE_BODIES)}")
        V, F = load_body(n)
        facts = load_body_info(n)
        meas = {k: v for k, v in facts.get("measurements_cm", {}).items()}
        out.append(BodySource(n, V, F, info={"type": n, "measurements_cm": meas},
                              file=str(sample_body_path(n))))
    return out


def library_style_sources(names, *, vertices: int | None = None, edge_length_m: float | None = None,
                          vertices_for: dict | None = None, coarse_vertices: int | None = None,
                          arm_placement: str = "axis", arm_placement_for: dict | None = None,
                          drape_for: dict | None = None, no_perturbed=()) -> list[StyleSource]:
    """Library styles, each triangulated once (with its coarse levels).

    ``drape_for[style]``: :class:`~gst_filters.drape.solver.DrapeParams`
    fields changed for that style only (its ``drape_overrides``), recorded
    in the style's manifest entry as ``drape_overrides``.  The styles in
    ``no_perturbed`` get no perturbed drape (:class:`StyleSource`).

    ``arm_placement``: how the sleeves are placed (:func:`place_pattern`),
    ``arm_placement_for[style]`` for one style; other than ``axis`` it is
    recorded in the style's manifest entry, so that ``--reuse`` tells the
    two apart.

    The edge length is, in order of precedence: ``vertices_for[style]``
    (a vertex count), ``vertices``, ``edge_length_m``, 1.5 cm.
    ``coarse_vertices``: the coarse start's smallest level
    (:func:`~gst_filters.patterns.add_coarse_levels`; default
    ``COARSE_VERTICES``, 0: none).
    """
    from gst_filters.patterns import (
        STYLES,
        add_coarse_levels,
        edge_length_for_vertex_count,
        mesh_pattern,
        resolve_pattern,
    )
    from gst_filters.patterns.place import COARSE_VERTICES

    if coarse_vertices is None:
        coarse_vertices = COARSE_VERTICES

    from gst_filters.patterns.place import check_arm_placement

    arm_placement_for = dict(arm_placement_for or {})
    for a in [arm_placement, *arm_placement_for.values()]:
        check_arm_placement(a)
    vertices_for = dict(vertices_for or {})
    drape_for = {k: dict(v) for k, v in (drape_for or {}).items()}
    if drape_for:
        from gst_filters.drape.solver import DrapeParams

        for n, over in drape_for.items():  # before the (slow) triangulation
            try:
                DrapeParams.from_dict({**DrapeParams().to_dict(), **over})
            except BadParameterError as exc:
                raise BadParameterError(f"style {n!r}: bad drape overrides ({exc})") from None
    out = []
    for n in names:
        if n not in STYLES:
            raise BadParameterError(f"unknown style {n!r}; valid: {', '.join(sorted(STYLES))}")
        pattern = resolve_pattern(n)
        nv = vertices_for.get(n, vertices)
        if nv is not None:
            h_cm = edge_length_for_vertex_count(pattern, int(nv))
        else:
            h_cm = 100.0 * (edge_length_m if edge_length_m is not None else 0.015)
        mesh = add_coarse_levels(pattern, mesh_pattern(pattern, h_cm), coarse_vertices)
        info = {"edge_length_m": round(h_cm / 100.0, 9), "pattern_vertices": int(len(mesh.uv))}
        if mesh.coarse is not None:
            info["coarse_pattern_vertices"] = [int(len(m.uv)) for m in mesh.levels()[1:]]
        if nv is not None:
            info["target_vertices"] = int(nv)
        ap = arm_placement_for.get(n, arm_placement)
        if ap != "axis":
            info["arm_placement"] = ap
        over = drape_for.get(n, {})
        if over:
            info["drape_overrides"] = {k: over[k] for k in sorted(over)}
        out.append(StyleSource(n, STYLES[n].garment_type, dict(pattern.parameters),
                               LibraryPlacer(pattern, mesh, ap), drape_overrides=over, info=info,
                               perturbed=n not in set(no_perturbed)))
    return out


def primitive_body_sources(names=("standard", "slim"), scales=(1.0, 0.95),
                           n_rings: int = 60, n_around: int = 48) -> list[BodySource]:
    """Revolved bodies of one topology, radially scaled (tests)."""
    from gst_filters.drape.primitives import revolved_body

    V0, F = revolved_body(n_rings, n_around)
    out = []
    for n, s in zip(names, scales):
        V = V0.copy()
        V[:, :2] *= s
        out.append(BodySource(n, V, F, info={"type": "revolved", "radial_scale": float(s)}))
    return out


def primitive_style_source(name: str = "skirt", nu: int = 9, nv: int = 7, **drape_overrides) -> StyleSource:
    """The analytic skirt as a style (tests)."""
    from gst_filters.drape.primitives import skirt_pattern

    return StyleSource(name, "skirt", {"nu": int(nu), "nv": int(nv)}, SkirtPlacer(nu, nv),
                       drape_overrides=dict(drape_overrides),
                       info={"pattern_vertices": int(len(skirt_pattern(nu, nv).placed))})


# ---------------------------------------------------------------------------
# jobs (run in this process for jobs=1, in worker processes otherwise)
_BODIES: dict = {}
_SDFS: dict = {}
_SDF_SPACING: float = 0.005


def _init_worker(bodies: dict, spacing: float, threads: int | None = None) -> None:
    global _BODIES, _SDFS, _SDF_SPACING
    if threads is not None:
        # the drape's parallel loops share the cores with the other workers
        # (threads never change a drape's bytes)
        import numba

        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    _BODIES = bodies
    _SDFS = {}
    _SDF_SPACING = spacing


def _sdf_of(body: str):
    from gst_filters.drape.contact import BodySDF

    if body not in _SDFS:
        V, F = _BODIES[body]
        t0 = time.perf_counter()
        _SDFS[body] = (BodySDF(V, F, spacing=_SDF_SPACING), time.perf_counter() - t0)
    return _SDFS[body]


def _run_job(style: StyleSource, body: str, params: dict, out_path: str) -> dict:
    """Place and drape one style on one body; the garment goes to ``out_path``
    when the drape is ok.  Returns a picklable summary (never raises a
    GSTError: it becomes a failure)."""
    from gst_filters.self_intersection import self_intersecting_faces
    from gst_filters.dataset.drape_job import write_drape
    from gst_filters.drape.solver import DrapeParams, drape

    t0 = time.perf_counter()
    V, F = _BODIES[body]
    try:
        prm = DrapeParams.from_dict(params)
        placed = style.placer(V, F, body)
        sdf, sdf_seconds = _sdf_of(body)
        res = drape(placed, V, F, prm, sdf=sdf, self_intersections=self_intersecting_faces,
                    raise_on_failure=False)
    except GSTError as exc:
        return {"status": "failed", "failures": [str(exc)], "stats": None,
                "seconds": {"total": time.perf_counter() - t0}}
    stats = dict(res.stats)
    seconds = dict(stats.pop("seconds", {}))
    seconds["body_sdf_shared"] = round(sdf_seconds, 3)
    seconds["job"] = round(time.perf_counter() - t0, 3)
    faces_sha = hashlib.sha256(np.ascontiguousarray(res.F, dtype=np.int64).tobytes()).hexdigest()
    if res.status == "ok":
        write_drape(out_path, res, overwrite=False, stretch_attribute=False, single_precision=True)
    return {"status": res.status, "failures": list(res.failures), "stats": stats,
            "seconds": seconds, "faces_sha256": faces_sha}


# ---------------------------------------------------------------------------
# reuse of an earlier build's drapes
#: the keys of a manifest style entry that the build writes itself; every
#: other key came from the style's ``info``
_ENTRY_KEYS = {"type", "params", "drape", "garments", "vertices", "faces", "perturbed",
               "perturbed_drape", "perturbed_failed", "reasons", "no_perturbed"}


def _jsonable(x):
    """``x`` as the manifest holds it (tuples become lists, and so on)."""
    return json.loads(json.dumps(x))


def _previous_build(root, generator: str, bodies: list) -> dict:
    """The earlier dataset of ``build_dataset(reuse=...)``: its manifest,
    times and the bodies that are the same bytes as this build's."""
    from gst_filters.dataset.read import read_dataset, read_times
    from gst_filters.io.mesh import write_mesh

    root = os.path.abspath(os.fspath(root))
    ds = read_dataset(root)
    man = ds.manifest
    mpath = os.path.join(root, "manifest.json")
    old = (man.get("build") or {}).get("generator")
    if old != generator:
        raise BadParameterError(
            f"{mpath}: --reuse needs a dataset built by the same version ({generator}); "
            f"this one was built by {old or 'an unknown generator'}")
    same = set()
    for b in bodies:
        entry = man["bodies"].get(b.name)
        if not isinstance(entry, dict):
            continue
        with open(os.path.join(root, entry["file"]), "rb") as fh:
            have = fh.read()
        if b.file is not None:
            with open(b.file, "rb") as fh:
                want = fh.read()
        else:
            with tempfile.TemporaryDirectory() as d:
                write_mesh(os.path.join(d, "b.ply"), b.V, b.F)
                with open(os.path.join(d, "b.ply"), "rb") as fh:
                    want = fh.read()
        if have == want:
            same.add(b.name)
    try:
        times = read_times(root).get("styles", {})
    except GSTError:
        times = {}
    return {"root": root, "manifest": man, "times": times if isinstance(times, dict) else {},
            "bodies": same, "garments": ds.garments}


def _same_params(recorded, params: dict) -> bool:
    """Whether a recorded drape's parameters are ``params``, compared as
    :class:`DrapeParams` (a parameter added since that build is absent from
    its record and compares at its default)."""
    from gst_filters.drape.solver import DrapeParams

    if not isinstance(recorded, dict):
        return False
    try:
        rec = DrapeParams.from_dict(recorded).to_dict()
    except (GSTError, TypeError, ValueError):
        return False
    return _jsonable(rec) == _jsonable(params)


def _reusable(previous: dict, style: StyleSource, body: str, kind: str, params: dict):
    """The earlier build's result of this job (what :func:`_run_job` returns;
    for a successful drape with ``src``, the garment file to copy), or None
    where any input differs: the body's bytes, the style's type, pattern
    parameters and triangulation facts (``info``: edge length, vertex
    counts), the drape parameters.  A failed drape is reused as a failure
    where its statistics were recorded (a step cap, a gate; not a placement
    error, which has none).  A good drape of a style left out for a failure
    on another body comes back with ``src`` None (its mesh was not kept):
    :func:`build_dataset` takes it only beside a reused failure of a drape
    of the same style on some body."""
    from gst_filters.dataset.read import _load

    if body not in previous["bodies"]:
        return None
    man = previous["manifest"]
    entry = man["styles"].get(style.name)
    if not isinstance(entry, dict):
        entry = (man.get("failed") or {}).get(style.name)
    if not isinstance(entry, dict):
        return None
    if entry.get("type") != style.garment_type or entry.get("params") != _jsonable(style.params):
        return None
    if {k: v for k, v in entry.items() if k not in _ENTRY_KEYS} != _jsonable(style.info):
        return None
    if kind == "perturbed":
        st, rel = (entry.get("perturbed_drape") or {}).get(body), (entry.get("perturbed") or {}).get(body)
    else:
        st, rel = (entry.get("drape") or {}).get(body), (entry.get("garments") or {}).get(body)
    if not isinstance(st, dict) or not _same_params(_recorded_params(st, params), params):
        return None
    stats = {k: v for k, v in st.items() if k not in ("steps", "max_stretch")}
    # what a drape records now (the parameters in full; how it settled)
    stats["params"] = dict(params)
    stats.setdefault("settled_by", "speed" if stats.get("settled") else None)
    stats.setdefault("long_window", None)
    t = (previous["times"].get(style.name) or {})
    t = (t.get("perturbed") if kind == "perturbed" else t.get("drape")) or {}
    seconds = dict(t.get(body) or {}) if isinstance(t.get(body), dict) else {}
    seconds["reused"] = True
    if st.get("status") == "failed" and isinstance(st.get("failures"), list) and st["failures"]:
        return {"status": "failed", "failures": list(st["failures"]), "stats": stats, "seconds": seconds,
                "faces_sha256": None}
    if st.get("status") == "ok" and rel is None and style.name in (man.get("failed") or {}):
        # a good drape of a style that failed on another body: its mesh was
        # not kept; the build takes it only where that failure is reused too
        # (the style is left out again, so no mesh is needed)
        return {"status": "ok", "failures": [], "stats": stats, "seconds": seconds,
                "faces_sha256": None, "src": None}
    if st.get("status") != "ok" or not isinstance(rel, str):
        return None
    src = os.path.join(previous["root"], rel)
    if kind == "perturbed":  # not among the meshes the dataset reader loaded
        try:
            V, F = _load(src)
        except GSTError:
            return None
    else:
        V, F = previous["garments"][style.name][body]
    if V.shape[0] != st.get("vertices") or F.shape[0] != st.get("faces"):
        return None
    faces_sha = hashlib.sha256(np.ascontiguousarray(F, dtype=np.int64).tobytes()).hexdigest()
    return {"status": "ok", "failures": [], "stats": stats, "seconds": seconds, "faces_sha256": faces_sha,
            "src": src}


def _recorded_params(st: dict, params: dict):
    """A recorded drape's parameters to compare with ``params``.  One made
    before the test at the settle cap existed (no ``settle_long_window`` in
    its record) was made without it, which gives the same drape whatever
    the test's settings, except where the drape hit the cap: there the
    record is one without the test (window 0), which it may pass now."""
    rec = st.get("params")
    if not isinstance(rec, dict) or "settle_long_window" in rec:
        return rec
    rec = dict(rec)
    for name in ("settle_long_window", "settle_excursion"):
        if name in params:
            rec[name] = params[name]
    if _capped(st):
        rec["settle_long_window"] = 0
    return rec


def _capped(st) -> bool:
    """Whether a recorded drape, or a coarse level it started from, hit the
    settle phase's step cap."""
    while isinstance(st, dict):
        if any(str(f).startswith("did not settle within") for f in st.get("failures") or []):
            return True
        st = st.get("coarse")
    return False


def _copy_garment(src: str, dst: str) -> None:
    """A reused garment written as a build writes it now (an earlier build
    may have kept more vertex attributes, or doubles): positions, faces and
    the stretch quality read back and rounded to floats as a fresh drape's
    are, so the bytes are those of a fresh drape."""
    from gst_filters.io.mesh import read_mesh, read_vertex_attributes, write_mesh

    V, F = read_mesh(src)
    q = read_vertex_attributes(src).get("quality")
    if q is None:
        raise BadFileError(f"{src}: a dataset garment without its stretch quality")
    write_mesh(dst, V, F, quality=q, single_precision=True)


# ---------------------------------------------------------------------------
# the build
def _is_replaceable(out: str) -> bool:
    """An empty folder or one holding a gst dataset manifest."""
    if not os.listdir(out):
        return True
    try:
        with open(os.path.join(out, "manifest.json"), encoding="utf-8") as fh:
            return json.load(fh).get("format") == "gst-dataset"
    except (OSError, ValueError, AttributeError):
        return False


def _drape_entry(r: dict) -> dict:
    s = dict(r["stats"])
    s["steps"] = int(s.get("sew_steps", 0)) + int(s.get("settle_steps", 0))
    s["max_stretch"] = s.get("gates", {}).get("stretch_max")
    return s


def build_dataset(out, styles: list, bodies: list, *, standard_body: str | None = None,
                  params=None, perturbed: bool = True, perturbation: float = 0.002, seed: int = 1,
                  perturbed_on=None, jobs: int = 1, force: bool = False, keep_going: bool = False, reuse=None,
                  log=None) -> dict:
    """Drape every style on every body and write the dataset folder ``out``.

    Parameters
    ----------
    out : str or path
        the dataset folder to create (its parent must exist).
    styles : list of StyleSource
    bodies : list of BodySource
        all of one topology; ``standard_body`` (default the first) is the
        standard body.
    params : DrapeParams, optional
        the drape parameters of every job (a style's ``drape_overrides`` on top).
    perturbed : bool
        also drape each style on the standard body from a start perturbed by
        ``perturbation`` metres (std. dev.), seed ``seed``.
    perturbed_on : list of str, optional
        the bodies that get the perturbed drape (default: the standard body
        alone); each must be among ``bodies``.  Every drape from a perturbed
        start uses the same perturbation and seed.
    jobs : int
        worker processes (1: everything in this process). Output bytes do
        not depend on it.
    force : bool
        replace an existing ``out`` (only an empty folder or a dataset).
    keep_going : bool
        leave failing styles out (listed under ``failed``) instead of stopping.
    reuse : str or path, or a list of them, optional
        earlier dataset folders (``out`` itself is allowed): a drape whose
        inputs match one of their drapes is copied from the first folder
        that has it instead of simulated (:func:`_reusable`; the same
        bytes, as the drape is deterministic; a recorded failure is reused
        as that failure, and beside it the records of the failed style's
        good drapes).  It
        trusts that the drape code is the same as the one that built that
        folder (the generator's version must match).
    log : callable (str) -> None, optional
        progress lines.

    Returns
    -------
    dict
        ``manifest`` (what manifest.json holds) and ``times``.

    Raises
    ------
    BadParameterError, BadFileError
        bad arguments, ``out`` exists (without ``force``) or cannot be written,
        ``reuse`` is not a readable dataset; nothing is written.
    DrapeFailedError
        a style failed and ``keep_going`` is False; nothing is written.
    """
    from gst_filters import __version__
    from gst_filters.dataset.read import FORMAT, VERSION
    from gst_filters.drape.solver import DrapeParams
    from gst_filters.io.mesh import write_mesh

    log = log or (lambda msg: None)
    out = os.path.abspath(os.fspath(out))
    prm = params or DrapeParams()
    if not styles:
        raise BadParameterError("no styles to build")
    if not bodies:
        raise BadParameterError("no bodies to build on")
    names = [b.name for b in bodies]
    if len(set(names)) != len(names):
        raise BadParameterError("body names must be unique: " + ", ".join(names))
    snames = [s.name for s in styles]
    if len(set(snames)) != len(snames):
        raise BadParameterError("style names must be unique: " + ", ".join(snames))
    std = standard_body or names[0]
    if std not in names:
        raise BadParameterError(f"standard body {std!r} is not among the bodies ({', '.join(names)})")
    b0 = next(b for b in bodies if b.name == std)
    for b in bodies:
        if b.V.shape != b0.V.shape or not np.array_equal(b.F, b0.F):
            raise BadParameterError(
                f"body {b.name!r} does not share the standard body {std!r}'s topology "
                f"({b.V.shape[0]} vs {b0.V.shape[0]} vertices)")
    jobs = int(jobs)
    if jobs < 1:
        raise BadParameterError(f"--jobs must be >= 1, got {jobs}")
    if perturbed and not perturbation > 0:
        raise BadParameterError(f"perturbation must be > 0 m, got {perturbation!r}")
    if perturbed_on is None:
        pert_bodies = [std]
    else:
        pert_bodies = list(dict.fromkeys(perturbed_on))
        bad = [b for b in pert_bodies if b not in names]
        if bad:
            raise BadParameterError("perturbed drapes on body/bodies not built: " + ", ".join(bad)
                                    + f" (bodies: {', '.join(names)})")
        if not pert_bodies:
            raise BadParameterError("perturbed_on names no body (use perturbed=False for none)")
        # the standard body first, the others sorted (a fixed job order)
        pert_bodies = [b for b in [std] + sorted(n for n in names if n != std) if b in pert_bodies]
    for s in styles:
        try:
            dataclasses.replace(prm, **s.drape_overrides)
        except (TypeError, BadParameterError) as exc:
            raise BadParameterError(f"style {s.name!r}: bad drape overrides ({exc})") from None

    parent = os.path.dirname(out)
    if not os.path.isdir(parent):
        raise BadFileError(f"{out}: parent folder {parent} does not exist")
    if os.path.lexists(out):
        if not force:
            raise BadFileError(f"{out}: exists; refusing to overwrite (use --force)")
        if not os.path.isdir(out) or os.path.islink(out):
            raise BadFileError(f"{out}: exists and is not a folder; refusing to replace it")
        if not _is_replaceable(out):
            raise BadFileError(f"{out}: not empty and not a dataset folder; refusing to replace it")

    generator = f"gst dataset build (gst_filters {__version__})"
    if reuse is None:
        previous = None
    else:
        many = reuse if isinstance(reuse, (list, tuple)) else [reuse]
        previous = [_previous_build(r, generator, bodies) for r in many] or None

    t_all = time.perf_counter()
    base = os.path.basename(out)
    try:
        tmp = tempfile.mkdtemp(prefix=f".{base}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise BadFileError(f"{out}: cannot create a folder beside it ({exc})") from None
    try:
        # mkdtemp makes the folder private (0700); give it an ordinary folder's mode
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        os.makedirs(os.path.join(tmp, "bodies"))
        for s in styles:
            os.makedirs(os.path.join(tmp, "garments", s.name))

        # the job list, in a fixed order
        todo = []  # (style index, body, kind, params dict, relative path)
        for si, s in enumerate(styles):
            p_style = dataclasses.replace(prm, **s.drape_overrides)
            for b in [std] + sorted(n for n in names if n != std):
                todo.append((si, b, "drape", p_style.to_dict(), f"garments/{s.name}/{b}.ply"))
            if perturbed and s.perturbed:
                pp = dataclasses.replace(p_style, perturbation=float(perturbation), seed=int(seed))
                for b in pert_bodies:
                    todo.append((si, b, "perturbed", pp.to_dict(), f"garments/{s.name}/{b}_perturbed.ply"))

        body_arrays = {b.name: (b.V, b.F) for b in bodies}
        results = {}
        failed_styles = set()
        n = len(todo)
        done = 0

        def record(i, r, reused=False):
            nonlocal done
            done += 1
            si, b, kind, _, rel = todo[i]
            s = styles[si]
            results[i] = r
            what = f"{s.name} on {b}" + (" (perturbed)" if kind == "perturbed" else "")
            if reused:
                log(f"[{done}/{n}] {what}: reused, {r['stats']['vertices']} vertices"
                    + ("" if r["status"] == "ok" else ", FAILED: " + "; ".join(r["failures"])))
            elif r["status"] == "ok":
                log(f"[{done}/{n}] {what}: ok, {r['stats']['vertices']} vertices, "
                    f"{r['seconds'].get('job', r['seconds'].get('total', 0.0)):.1f} s")
            else:
                log(f"[{done}/{n}] {what}: FAILED: " + "; ".join(r["failures"]))
            if r["status"] != "ok":
                failed_styles.add(si)
            if r["status"] != "ok" and not keep_going:
                raise DrapeFailedError(
                    f"style {s.name!r} failed on body {b!r}"
                    + (" (perturbed drape)" if kind == "perturbed" else "") + ": "
                    + "; ".join(r["failures"]) + "; no dataset written (--keep-going leaves failing styles out)"
                )

        log(f"building {out}: {len(styles)} styles x {len(bodies)} bodies"
            + (" + perturbed" if perturbed else "") + f", {n} drapes, {jobs} job(s)")
        run = list(range(n))
        if previous is not None:
            run = []
            found = {}
            for i, (si, b, kind, pd, rel) in enumerate(todo):
                r = None
                for prev in previous:  # the first folder that has it
                    r = _reusable(prev, styles[si], b, kind, pd)
                    if r is not None:
                        break
                if r is not None:
                    found[i] = r
            # the styles left out again whatever is draped: a drape (not the
            # perturbed one, whose failure leaves the style in) reused as a
            # failure, as the drape is deterministic
            out_again = {todo[i][0] for i, r in found.items() if r["status"] != "ok" and todo[i][2] == "drape"}
            for i, (si, b, kind, pd, rel) in enumerate(todo):
                r = found.get(i)
                if r is not None and r["status"] == "ok" and r["src"] is None and si not in out_again:
                    r = None  # its mesh is needed now and was not kept
                if r is None:
                    run.append(i)
                    continue
                src = r.pop("src", None)
                if src is not None:
                    _copy_garment(src, os.path.join(tmp, rel))
                record(i, r, reused=True)
            log(f"reused {n - len(run)} of {n} drapes from " + ", ".join(p["root"] for p in previous))
        if run and jobs == 1:
            g = globals()
            saved = {k: g[k] for k in ("_BODIES", "_SDFS", "_SDF_SPACING")}
            _init_worker(body_arrays, prm.sdf_spacing)
            try:
                for i in run:
                    si, b, kind, pd, rel = todo[i]
                    record(i, _run_job(styles[si], b, pd, os.path.join(tmp, rel)))
            finally:
                g.update(saved)
        elif run:
            import multiprocessing as mp

            ctx = mp.get_context("spawn")
            with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                                     initargs=(body_arrays, prm.sdf_spacing,
                                               max(1, (os.cpu_count() or 1) // jobs))) as ex:
                futs = {}
                # the largest garments first, so that no long drape starts
                # last and runs alone (each result is kept at its place in
                # the job list whatever the order it comes back in)
                size = [int((styles[si].info or {}).get("pattern_vertices", 0)) for si, *_ in todo]
                order = sorted(run, key=lambda i: -size[i])
                try:
                    for i in order:
                        si, b, kind, pd, rel = todo[i]
                        futs[ex.submit(_run_job, styles[si], b, pd, os.path.join(tmp, rel))] = i
                    pending = set(futs)
                    while pending:
                        fin, pending = wait(pending, return_when=FIRST_COMPLETED)
                        for f in sorted(fin, key=lambda f: futs[f]):
                            record(futs[f], f.result())
                except BaseException:
                    for f in futs:
                        f.cancel()
                    raise

        # ---- the manifest (deterministic) and the times
        man = {"format": FORMAT, "version": VERSION, "standard_body": std, "bodies": {},
               "styles": {}}
        times = {"format": "gst-dataset-times", "version": 1,
                 "note": "wall-clock seconds; differ from run to run (manifest.json does not)",
                 "styles": {}}
        for b in bodies:
            rel = f"bodies/{b.name}.ply"
            dst = os.path.join(tmp, rel)
            if b.file is not None:
                shutil.copyfile(b.file, dst)
            else:
                write_mesh(dst, b.V, b.F)
            man["bodies"][b.name] = {"file": rel, "vertices": int(b.V.shape[0]),
                                     "faces": int(b.F.shape[0]), **b.info}
        failed = {}
        for si, s in enumerate(styles):
            mine = [(i, todo[i]) for i in range(n) if todo[i][0] == si]
            entry = {"type": s.garment_type, "params": s.params, **s.info}
            if perturbed and not s.perturbed:
                entry["no_perturbed"] = True
            tentry = {"drape": {}}
            reasons = []
            pert_reasons = []
            drape_stats = {}
            garments = {}
            pert = {}
            shas = set()
            for i, (_, b, kind, _, rel) in mine:
                r = results.get(i)
                if r is None:
                    continue
                if r["status"] != "ok" and kind == "perturbed":
                    # only the noise-floor drape failed: the style stays,
                    # without its perturbed drape (the evaluation then has no
                    # noise-floor row for it); the reasons are kept
                    pert_reasons += [f"{b} (perturbed): {m}" for m in r["failures"]]
                elif r["status"] != "ok":
                    reasons += [f"{b}: {m}" for m in r["failures"]]
                if r["stats"] is not None:
                    if r.get("faces_sha256"):  # None: a failure reused (no mesh kept)
                        shas.add(r["faces_sha256"])
                    st = _drape_entry(r)
                    if kind == "perturbed":
                        entry.setdefault("perturbed_drape", {})[b] = st
                    else:
                        drape_stats[b] = st
                if kind == "perturbed":
                    tentry.setdefault("perturbed", {})[b] = r["seconds"]
                else:
                    tentry["drape"][b] = r["seconds"]
                if r["status"] == "ok":
                    (pert if kind == "perturbed" else garments)[b] = rel
            if not reasons and len(shas) > 1:
                reasons.append("the drapes on different bodies do not share one topology")
            entry["drape"] = drape_stats
            times["styles"][s.name] = tentry
            if reasons:
                entry["reasons"] = reasons + pert_reasons
                failed[s.name] = entry
                shutil.rmtree(os.path.join(tmp, "garments", s.name))
                continue
            st0 = drape_stats[std]
            entry.update(garments=garments, vertices=int(st0["vertices"]), faces=int(st0["faces"]))
            if pert:
                entry["perturbed"] = pert
            if pert_reasons:
                entry["perturbed_failed"] = pert_reasons
            man["styles"][s.name] = entry
        if failed:
            man["failed"] = failed
        man["build"] = {
            "generator": generator,
            "drape_params": prm.to_dict(),
            "perturbed": bool(perturbed),
            "perturbation_m": float(perturbation) if perturbed else None,
            "seed": int(seed) if perturbed else None,
            **({"perturbed_bodies": pert_bodies} if perturbed and pert_bodies != [std] else {}),
            "styles": snames,
            "bodies": names,
            "times_file": TIMES_FILE,
        }
        times["total_seconds"] = round(time.perf_counter() - t_all, 3)
        times["jobs"] = jobs
        write_json_atomic(os.path.join(tmp, "manifest.json"), man)
        write_json_atomic(os.path.join(tmp, TIMES_FILE), times)

        # check what we wrote with the reader, then move it into place
        from gst_filters.dataset.read import read_dataset

        read_dataset(tmp)
        if os.path.lexists(out):
            old = tempfile.mkdtemp(prefix=f".{base}.", suffix=".old", dir=parent)
            os.rmdir(old)
            os.rename(out, old)
            os.rename(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out)
        tmp = None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    log(f"wrote {out}: {len(man['styles'])} styles" + (f", {len(failed)} failed" if failed else "")
        + f", {times['total_seconds']:.1f} s")
    return {"manifest": man, "times": times}
