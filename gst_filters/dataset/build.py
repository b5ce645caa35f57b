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
drape parameters, perturbation and seed), never on ``jobs``, on a Dask
cluster (``dask``) or on the order in which jobs finish: the drape is
deterministic (its parallel loops write disjoint rows, the sums are made
serially), each job writes only its own file and the manifest is assembled
in the job list's order.
Wall-clock times are the one thing that differs between runs; they go to
``times.json`` beside the manifest (read by ``gst evaluate``), not into it,
with the build's throughput (drapes an hour, and what ran them).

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
``reuse`` (:mod:`~gst_filters.dataset.reuse`) copies every drape whose
inputs match one of an earlier build's drapes (body bytes, the style's
pattern parameters and triangulation, the drape parameters, the same
gst_filters version) instead of simulating it again: the same bytes (a
recorded failure is the same failure), so adding or re-meshing one style
of a large dataset costs only that style's drapes.  The good drapes of a
style left out for a failure (their meshes are not kept) are reused as
records where that failure is reused, and draped again where it is not.

Phases
------
The inputs and ``out`` are checked before anything is written; the job
list (:mod:`~gst_filters.dataset.jobs`) is fixed; the drapes found in
earlier builds are copied; the others are run; the manifest and the times
are assembled (:mod:`~gst_filters.dataset.records`), checked with the
reader and the folder is published.  The inputs are
:class:`~gst_filters.dataset.sources.BodySource` and
:class:`~gst_filters.dataset.sources.StyleSource` lists, so the same build
drapes the library styles on the sample bodies (the command) or the
analytic skirt on revolved bodies (tests, demonstrations).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
from dataclasses import dataclass

import numpy as np

from gst_filters import __version__
from gst_filters.dataset.jobs import DrapeJob, dask_client, job_list, run_jobs
from gst_filters.dataset.read import TIMES_FILE, read_dataset
from gst_filters.dataset.records import build_record, new_manifest, new_times, style_records
from gst_filters.dataset.reuse import copy_garment, find_reusable, previous_build
from gst_filters.dataset.sources import library_style_sources, sample_body_sources
from gst_filters.drape.params import DrapeParams
from gst_filters.errors import BadParameterError, DrapeFailedError
from gst_filters.io import atomic
from gst_filters.io.atomic import staging_folder, write_bytes, write_json
from gst_filters.io.mesh import write_mesh

__all__ = [
    "build_dataset",
    "build_library_dataset",
    "check_output_folder",
    "read_reuse_folders",
    "GENERATOR",
    "TIMES_FILE",
]

#: the ``build.generator`` of the manifest; a reuse needs the same one
GENERATOR = f"gst dataset build (gst_filters {__version__})"


# ---------------------------------------------------------------------------
# the build
def _is_dataset(out: str) -> bool:
    """A folder holding a gst dataset manifest (a dataset built by this tool
    before it marked its output folders, or written by
    :mod:`~gst_filters.dataset.synthetic`)."""
    try:
        with open(os.path.join(out, "manifest.json"), encoding="utf-8") as fh:
            return json.load(fh).get("format") == "gst-dataset"
    except (OSError, ValueError, AttributeError):
        return False


def check_output_folder(out, *, force: bool = False, inputs=()) -> str:
    """``out`` as an absolute path, where a build may write it: a new
    folder, or with ``force`` an empty folder or a dataset (one marked as a
    dataset build's output, or holding a dataset manifest), as
    :func:`gst_filters.io.atomic.check_output_folder` checks it.

    ``inputs``: the build's input files and folders (the bodies' files, the
    folders it reuses drapes from, ``out`` itself excepted: a build may
    reuse the drapes of the folder it replaces).

    Raises
    ------
    BadFileError
        as :func:`gst_filters.io.atomic.check_output_folder`: its parent
        folder does not exist; ``out`` is not a folder, a folder holding
        another command's output or files this tool did not write, an input
        or a folder holding one.
    OutputExistsError
        ``out`` exists and ``force`` is False.
    """
    own = os.path.realpath(os.fspath(out)) if os.fspath(out) else None
    inputs = [p for p in inputs if p is not None and os.path.realpath(os.fspath(p)) != own]
    return atomic.check_output_folder(out, kind="dataset", inputs=inputs, force=force, ours=_is_dataset)


def _inputs(bodies: list, reuse) -> list:
    """The files and folders a build reads: the bodies' files and the
    ``reuse`` folders (one or a list)."""
    many = [] if reuse is None else list(reuse) if isinstance(reuse, (list, tuple)) else [reuse]
    return [b.file for b in bodies if getattr(b, "file", None) is not None] + many


def read_reuse_folders(reuse, bodies: list) -> list[dict] | None:
    """:func:`~gst_filters.dataset.reuse.previous_build` of each folder of
    ``reuse`` (one or a list; None: none)."""
    if reuse is None:
        return None
    many = reuse if isinstance(reuse, (list, tuple)) else [reuse]
    return [previous_build(r, GENERATOR, bodies) for r in many] or None


def _check_bodies(bodies: list, standard_body: str | None) -> str:
    """The standard body's name; BadParameterError where the bodies are not
    uniquely named or not of one topology."""
    if not bodies:
        raise BadParameterError("no bodies to build on")
    names = [b.name for b in bodies]
    if len(set(names)) != len(names):
        raise BadParameterError("body names must be unique: " + ", ".join(names))
    std = standard_body or names[0]
    if std not in names:
        raise BadParameterError(f"standard body {std!r} is not among the bodies ({', '.join(names)})")
    b0 = next(b for b in bodies if b.name == std)
    for b in bodies:
        if b.V.shape != b0.V.shape or not np.array_equal(b.F, b0.F):
            raise BadParameterError(
                f"body {b.name!r} does not share the standard body {std!r}'s topology "
                f"({b.V.shape[0]} vs {b0.V.shape[0]} vertices)"
            )
    return std


def _check_styles(styles: list, prm: DrapeParams) -> None:
    """BadParameterError where the styles are not uniquely named or a
    style's drape overrides are not valid drape parameters."""
    if not styles:
        raise BadParameterError("no styles to build")
    snames = [s.name for s in styles]
    if len(set(snames)) != len(snames):
        raise BadParameterError("style names must be unique: " + ", ".join(snames))
    for s in styles:
        try:
            dataclasses.replace(prm, **s.drape_overrides)
        except (TypeError, BadParameterError) as exc:
            raise BadParameterError(f"style {s.name!r}: bad drape overrides ({exc})") from None


@dataclass(frozen=True)
class _Plan:
    """A build's inputs, checked, and its job list."""

    styles: list
    bodies: list
    params: DrapeParams
    standard_body: str
    perturbed: bool
    perturbation: float
    seed: int
    perturbed_bodies: list[str]
    jobs: int
    todo: list[DrapeJob]


def _checked_plan(styles, bodies, standard_body, params, perturbed, perturbation, seed, perturbed_on, jobs) -> _Plan:
    """The plan of a build, or BadParameterError for the first bad argument."""
    prm = params or DrapeParams()
    _check_styles(styles, prm)
    std = _check_bodies(bodies, standard_body)
    if int(jobs) < 1:
        raise BadParameterError(f"the number of worker processes must be >= 1, got {int(jobs)}")
    if perturbed and not perturbation > 0:
        raise BadParameterError(f"perturbation must be > 0 m, got {perturbation!r}")
    pert = _perturbed_bodies(perturbed_on, [b.name for b in bodies], std)
    order = [std] + sorted(b.name for b in bodies if b.name != std)
    todo = job_list(
        styles, order, prm, perturbed=perturbed, perturbation=perturbation, seed=seed, perturbed_bodies=pert
    )
    return _Plan(styles, bodies, prm, std, perturbed, perturbation, seed, pert, int(jobs), todo)


def _perturbed_bodies(perturbed_on, names: list[str], std: str) -> list[str]:
    """The bodies that get a perturbed drape, the standard body first and
    the others sorted (a fixed job order)."""
    if perturbed_on is None:
        return [std]
    pert = list(dict.fromkeys(perturbed_on))
    bad = [b for b in pert if b not in names]
    if bad:
        raise BadParameterError(
            "perturbed drapes on body/bodies not built: " + ", ".join(bad) + f" (bodies: {', '.join(names)})"
        )
    if not pert:
        raise BadParameterError("perturbed_on names no body (use perturbed=False for none)")
    return [b for b in [std] + sorted(n for n in names if n != std) if b in pert]


class _Results:
    """The jobs' summaries as they come in, with a progress line each; a
    failure ends the build unless ``keep_going``."""

    def __init__(self, todo: list, styles: list, log, keep_going: bool, partial: bool = False):
        self.todo, self.styles, self.log, self.keep_going = todo, styles, log, keep_going
        self.partial = partial
        self.results: dict[int, dict] = {}

    def record(self, i: int, r: dict, reused: bool = False) -> None:
        self.results[i] = r
        j = self.todo[i]
        name = self.styles[j.style].name
        what = f"{name} on {j.body}" + (" (perturbed)" if j.kind == "perturbed" else "")
        head = f"[{len(self.results)}/{len(self.todo)}] {what}"
        if reused:
            self.log(
                f"{head}: reused, {r['stats']['vertices']} vertices"
                + ("" if r["status"] == "ok" else ", FAILED: " + "; ".join(r["failures"]))
            )
        elif r["status"] == "ok":
            self.log(
                f"{head}: ok, {r['stats']['vertices']} vertices, "
                f"{r['seconds'].get('job', r['seconds'].get('total', 0.0)):.1f} s"
            )
        else:
            self.log(f"{head}: FAILED: " + "; ".join(r["failures"]))
        if r["status"] != "ok" and not self.keep_going:
            raise DrapeFailedError(
                f"style {name!r} failed on body {j.body!r}"
                + (" (perturbed drape)" if j.kind == "perturbed" else "")
                + ": "
                + "; ".join(r["failures"])
                + "; no dataset written"
            )


def _reuse_drapes(previous: list[dict], todo: list, styles: list, folder: str, results: _Results) -> list[int]:
    """Copy the drapes found in earlier builds into ``folder`` and record
    them; return the indices of the jobs left to run."""
    found = find_reusable(previous, styles, todo)
    run = []
    for i, j in enumerate(todo):
        r = found.get(i)
        if r is None:
            run.append(i)
            continue
        src = r.pop("src", None)
        if src is not None:
            copy_garment(src, os.path.join(folder, j.rel))
        results.record(i, r, reused=True)
    results.log(f"reused {len(todo) - len(run)} of {len(todo)} drapes from " + ", ".join(p["root"] for p in previous))
    return run


def _make_folders(folder: str, styles: list) -> None:
    """``bodies/`` and each style's ``garments/<style>/``."""
    for sub in ["bodies"] + [os.path.join("garments", s.name) for s in styles]:
        os.makedirs(os.path.join(folder, sub))


def _write_bodies(folder: str, bodies: list, man: dict) -> None:
    """``bodies/<name>.ply`` of every body (a sample body's file copied byte
    for byte), and their manifest entries."""
    for b in bodies:
        rel = f"bodies/{b.name}.ply"
        dst = os.path.join(folder, rel)
        if b.file is not None:
            with open(b.file, "rb") as fh:
                write_bytes(dst, fh.read())
        else:
            write_mesh(dst, b.V, b.F)
        man["bodies"][b.name] = {"file": rel, "vertices": int(b.V.shape[0]), "faces": int(b.F.shape[0]), **b.info}


def _write_records(
    folder: str,
    styles: list,
    todo: list,
    results: dict,
    man: dict,
    times: dict,
    *,
    standard_body: str,
    perturbed: bool,
    partial: bool = False,
) -> dict:
    """Each style's manifest entry and times; a failed style's garments
    removed from ``folder``.  Returns the failed styles' entries."""
    failed = {}
    for si, s in enumerate(styles):
        mine = [(j, results.get(i)) for i, j in enumerate(todo) if j.style == si]
        entry, times["styles"][s.name], kept = style_records(
            s, mine, standard_body=standard_body, perturbed=perturbed, partial=partial
        )
        if kept:
            man["styles"][s.name] = entry
        else:
            failed[s.name] = entry
            shutil.rmtree(os.path.join(folder, "garments", s.name))
    if failed:
        man["failed"] = failed
    return failed


def _write_manifest(folder: str, man: dict, times: dict) -> None:
    """``manifest.json`` and ``times.json``, then the folder read back with
    the reader (what is published passes it)."""
    write_json(os.path.join(folder, "manifest.json"), man)
    write_json(os.path.join(folder, TIMES_FILE), times)
    read_dataset(folder)


def _open_dask(dask, jobs: int):
    """``(client, own)``: the Dask client of ``dask`` (an address, connected
    here and ``own``; a client, as it is; None: none).  BadParameterError
    for worker processes and a cluster together, or a cluster that cannot
    be reached or run the drapes (:func:`~gst_filters.dataset.jobs.dask_client`)."""
    if dask is None:
        return None, False
    if int(jobs) > 1:
        raise BadParameterError(
            f"worker processes ({int(jobs)}) and a Dask cluster exclude each other: "
            "the cluster's workers run the drapes"
        )
    if isinstance(dask, str):
        return dask_client(dask), True
    return dask, False


def _throughput(n: int, reused: int, seconds: float, ran: dict) -> dict:
    """``times.json``'s ``throughput``: the drapes run (not reused), the
    wall-clock seconds of that phase and drapes an hour, and what ran them."""
    per_hour = round(3600.0 * n / seconds, 1) if n and seconds > 0 else None
    return {"drapes": n, "reused": reused, "seconds": round(seconds, 3), "drapes_per_hour": per_hour, **ran}


def _throughput_line(t: dict) -> str:
    """The progress line of ``times.json``'s ``throughput``."""
    where = {
        "in-process": "in this process",
        "processes": f"{t['workers']} worker processes",
        "dask": f"Dask, {t['workers']} workers, {t.get('threads', t['workers'])} threads",
    }[t["runner"]]
    n = t["drapes"]
    return f"{n} drape{'s' if n != 1 else ''} in {t['seconds']:.1f} s: {t['drapes_per_hour']:.1f} drapes/hour ({where})"


def _build_into(folder: str, out: str, plan: _Plan, previous, results: _Results, t_all: float, client=None):
    """Every phase that writes, into the staging ``folder`` of ``out``: the
    reused drapes copied, the others run (on the Dask cluster of ``client``
    where given), the bodies, the manifest and the times.  Returns the
    manifest, the times and the failed styles' entries."""
    styles, todo = plan.styles, plan.todo
    _make_folders(folder, styles)
    results.log(
        f"building {out}: {len(styles)} styles x {len(plan.bodies)} bodies"
        + (" + perturbed" if plan.perturbed else "")
        + f", {len(todo)} drapes, "
        + (f"{plan.jobs} job(s)" if client is None else "on a Dask cluster")
    )
    run = list(range(len(todo))) if previous is None else _reuse_drapes(previous, todo, styles, folder, results)
    arrays = {b.name: (b.V, b.F) for b in plan.bodies}
    t_run = time.perf_counter()
    ran = run_jobs(
        todo, run, styles, arrays, plan.params.sdf_spacing, folder, results.record, jobs=plan.jobs, dask=client
    )
    throughput = _throughput(len(run), len(todo) - len(run), time.perf_counter() - t_run, ran)
    if run:
        results.log(_throughput_line(throughput))
    man, times = new_manifest(plan.standard_body), new_times()
    _write_bodies(folder, plan.bodies, man)
    failed = _write_records(
        folder,
        styles,
        todo,
        results.results,
        man,
        times,
        standard_body=plan.standard_body,
        perturbed=plan.perturbed,
        partial=results.partial,
    )
    man["build"] = build_record(
        GENERATOR,
        plan.params,
        perturbed=plan.perturbed,
        perturbation=plan.perturbation,
        seed=plan.seed,
        perturbed_bodies=plan.perturbed_bodies,
        standard_body=plan.standard_body,
        styles=[s.name for s in styles],
        bodies=[b.name for b in plan.bodies],
    )
    if results.partial:
        man["build"]["partial_styles"] = True
    times.update(total_seconds=round(time.perf_counter() - t_all, 3), jobs=plan.jobs, throughput=throughput)
    _write_manifest(folder, man, times)
    return man, times, failed


def _check_partial(partial_styles: bool, keep_going: bool) -> None:
    if partial_styles and not keep_going:
        raise BadParameterError("partial styles are kept only when the build keeps going after a failure")


def build_dataset(
    out,
    styles: list,
    bodies: list,
    *,
    standard_body: str | None = None,
    params=None,
    perturbed: bool = True,
    perturbation: float = 0.002,
    seed: int = 1,
    perturbed_on=None,
    jobs: int = 1,
    dask=None,
    force: bool = False,
    keep_going: bool = False,
    partial_styles: bool = False,
    reuse=None,
    log=None,
) -> dict:
    """Drape every style on every body and write the dataset folder ``out``.

    Parameters
    ----------
    out : str or path
        the dataset folder to create (its parent must exist).
    styles : list of StyleSource, bodies : list of BodySource
        all of one topology; ``standard_body`` (default the first) is the
        standard body.
    params : DrapeParams, optional
        the drape parameters of every job (a style's ``drape_overrides`` on top).
    perturbed : bool
        also drape each style on the standard body from a start perturbed by
        ``perturbation`` metres (std. dev.), seed ``seed``.
    perturbed_on : list of str, optional
        the bodies that get the perturbed drape (default: the standard body).
    jobs : int
        worker processes (1: everything in this process); the output bytes
        do not depend on it.
    dask : str or dask.distributed.Client, optional
        run the drapes on this Dask cluster (an address, connected before
        anything is written, or a client; ``jobs`` 1): the same bytes; the
        workers need no access to ``out`` (:mod:`~gst_filters.dataset.jobs`).
    force : bool
        replace an existing ``out`` (only an empty folder or a dataset).
    keep_going : bool
        leave failing styles out (listed under ``failed``) instead of stopping.
    partial_styles : bool
        with ``keep_going``: a failure off the standard body drops that body
        from the style (under its ``failed_bodies``), not the style.
    reuse : str or path, or a list of them, optional
        earlier dataset folders (``out`` itself allowed) of this version: a
        drape whose inputs match one of theirs is copied from the first that
        has it (:mod:`~gst_filters.dataset.reuse`).
    log : callable (str) -> None, optional
        progress lines.

    Returns
    -------
    dict
        ``manifest`` (what manifest.json holds) and ``times``.

    Raises
    ------
    BadParameterError, BadFileError, BadDatasetError
        bad arguments, ``out`` exists (without ``force``) or cannot be written,
        ``reuse`` is not a dataset of this version, the Dask cluster cannot
        be reached; nothing is written.
    DrapeFailedError
        a style failed and ``keep_going`` is False; nothing is written.
    """
    log = log or (lambda msg: None)
    _check_partial(partial_styles, keep_going)
    plan = _checked_plan(styles, bodies, standard_body, params, perturbed, perturbation, seed, perturbed_on, jobs)
    out = check_output_folder(out, force=force, inputs=_inputs(bodies, reuse))
    previous = read_reuse_folders(reuse, bodies)
    client, own = _open_dask(dask, plan.jobs)  # before anything is written
    t_all = time.perf_counter()
    try:
        with staging_folder(out, replace=force, marker="dataset") as tmp:
            results = _Results(plan.todo, styles, log, keep_going, partial_styles)
            man, times, failed = _build_into(tmp, out, plan, previous, results, t_all, client)
    finally:
        if own:
            client.close()
    log(
        f"wrote {out}: {len(man['styles'])} styles"
        + (f", {len(failed)} failed" if failed else "")
        + f", {times['total_seconds']:.1f} s"
    )
    return {"manifest": man, "times": times}


def build_library_dataset(
    out,
    styles: list[str],
    bodies: list[str],
    *,
    vertices: int | None = None,
    edge_length_m: float | None = None,
    vertices_for: dict | None = None,
    coarse_vertices: int | None = None,
    arm_placement: str = "axis",
    arm_placement_for: dict | None = None,
    drape_for: dict | None = None,
    no_perturbed=(),
    force: bool = False,
    reuse=None,
    log=None,
    **build,
) -> dict:
    """Library styles draped on sample bodies (``gst dataset build``).

    ``out`` and the ``reuse`` folders are checked before the (slow)
    triangulation; then the styles are triangulated
    (:func:`~gst_filters.dataset.sources.library_style_sources`, whose
    keywords these are) and :func:`build_dataset` drapes them.

    Parameters
    ----------
    out : str or path
    styles : list of str
        library styles.
    bodies : list of str
        sample bodies; the first is the standard body.
    force, reuse, log
        as in :func:`build_dataset`.
    **build
        the other keywords of :func:`build_dataset` (``perturbed``,
        ``perturbation``, ``seed``, ``perturbed_on``, ``jobs``, ``dask``
        (an address is connected to before the triangulation),
        ``keep_going``, ``params``).

    Returns
    -------
    dict
        what :func:`build_dataset` returns.
    """
    log = log or (lambda msg: None)
    if not bodies:
        raise BadParameterError("no bodies to build on")
    reuse = None if reuse is None else list(reuse) if isinstance(reuse, (list, tuple)) else [reuse]
    body_src = sample_body_sources(bodies)
    check_output_folder(out, force=force, inputs=_inputs(body_src, reuse))
    for r in reuse or ():
        read_dataset(r)  # a bad folder is reported before the triangulation
    client, own = _open_dask(build.pop("dask", None), build.get("jobs", 1))  # before the triangulation
    try:
        log(f"triangulating {len(styles)} patterns")
        style_src = library_style_sources(
            styles,
            vertices=vertices,
            edge_length_m=edge_length_m,
            vertices_for=vertices_for,
            coarse_vertices=coarse_vertices,
            arm_placement=arm_placement,
            arm_placement_for=arm_placement_for,
            drape_for=drape_for,
            no_perturbed=no_perturbed,
        )
        return build_dataset(
            out,
            style_src,
            body_src,
            standard_body=bodies[0],
            force=force,
            reuse=reuse or None,
            log=log,
            dask=client,
            **build,
        )
    finally:
        if own:
            client.close()
