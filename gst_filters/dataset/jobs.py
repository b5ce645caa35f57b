"""The drapes of a dataset build: the job list and running the jobs.

A job places and drapes one style on one body (:func:`run_job`), in this
process (``jobs=1``) or in worker processes; either way each job writes
only its own garment file and returns a picklable summary, and the summary
is kept at the job's place in the list, so the build's output does not
depend on the number of workers or on the order in which jobs finish.
Each process builds a body's signed distance field once and shares it
among the jobs on that body.
"""

from __future__ import annotations

import dataclasses
import hashlib
import multiprocessing as mp
import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass

import numpy as np

from gst_filters.dataset.drape_job import write_drape
from gst_filters.drape.contact import BodySDF
from gst_filters.drape.params import DrapeParams
from gst_filters.drape.solver import drape
from gst_filters.errors import GSTError
from gst_filters.self_intersection import self_intersecting_faces

__all__ = ["DrapeJob", "job_list", "run_job", "run_jobs"]


@dataclass(frozen=True)
class DrapeJob:
    """One drape of a build.

    Attributes
    ----------
    style : int
        the index of the style in the build's list.
    body : str
    kind : str
        ``drape`` or ``perturbed`` (from a perturbed start).
    params : dict
        the :class:`~gst_filters.drape.params.DrapeParams` of the drape, as
        ``to_dict`` gives them.
    rel : str
        the garment file, relative to the dataset folder.
    """

    style: int
    body: str
    kind: str
    params: dict
    rel: str


def job_list(
    styles: list,
    body_order: list[str],
    params: DrapeParams,
    *,
    perturbed: bool,
    perturbation: float,
    seed: int,
    perturbed_bodies: list[str],
) -> list[DrapeJob]:
    """Every drape of a build, in a fixed order: per style its drape on each
    body of ``body_order`` (the standard body first), then, with
    ``perturbed`` and where the style has one, its drapes from a perturbed
    start on ``perturbed_bodies``."""
    todo = []
    for si, s in enumerate(styles):
        p_style = dataclasses.replace(params, **s.drape_overrides)
        for b in body_order:
            todo.append(DrapeJob(si, b, "drape", p_style.to_dict(), f"garments/{s.name}/{b}.ply"))
        if perturbed and s.perturbed:
            pp = dataclasses.replace(p_style, perturbation=float(perturbation), seed=int(seed))
            for b in perturbed_bodies:
                todo.append(DrapeJob(si, b, "perturbed", pp.to_dict(), f"garments/{s.name}/{b}_perturbed.ply"))
    return todo


# the state of a process that runs jobs: the bodies, their SDFs as built
_BODIES: dict = {}
_SDFS: dict = {}
_SDF_SPACING: float = 0.005


def _init_worker(bodies: dict, spacing: float, threads: int | None = None) -> None:
    global _BODIES, _SDFS, _SDF_SPACING
    if threads is not None:
        # the drape's parallel loops share the cores with the other workers
        # (threads never change a drape's bytes)
        import numba

        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    _BODIES = bodies
    _SDFS = {}
    _SDF_SPACING = spacing


def _sdf_of(body: str):
    if body not in _SDFS:
        V, F = _BODIES[body]
        t0 = time.perf_counter()
        _SDFS[body] = (BodySDF(V, F, spacing=_SDF_SPACING), time.perf_counter() - t0)
    return _SDFS[body]


def run_job(style, body: str, params: dict, out_path: str) -> dict:
    """Place and drape one style on one body; the garment goes to ``out_path``
    when the drape is ok.

    Returns
    -------
    dict
        a picklable summary: ``status``, ``failures``, ``stats`` (None where
        the placement or the drape raised), ``seconds``, ``faces_sha256``.
        A :class:`~gst_filters.errors.GSTError` is never raised: it becomes
        a failure.
    """
    t0 = time.perf_counter()
    V, F = _BODIES[body]
    try:
        prm = DrapeParams.from_dict(params)
        placed = style.placer(V, F, body)
        sdf, sdf_seconds = _sdf_of(body)
        res = drape(placed, V, F, prm, sdf=sdf, self_intersections=self_intersecting_faces, raise_on_failure=False)
    except GSTError as exc:
        return {
            "status": "failed",
            "failures": [str(exc)],
            "stats": None,
            "seconds": {"total": time.perf_counter() - t0},
        }
    stats = dict(res.stats)
    seconds = dict(stats.pop("seconds", {}))
    seconds["body_sdf_shared"] = round(sdf_seconds, 3)
    seconds["job"] = round(time.perf_counter() - t0, 3)
    faces_sha = hashlib.sha256(np.ascontiguousarray(res.F, dtype=np.int64).tobytes()).hexdigest()
    if res.status == "ok":
        write_drape(out_path, res, overwrite=False, stretch_attribute=False, single_precision=True)
    return {
        "status": res.status,
        "failures": list(res.failures),
        "stats": stats,
        "seconds": seconds,
        "faces_sha256": faces_sha,
    }


def run_jobs(
    todo: list[DrapeJob],
    run: list[int],
    styles: list,
    bodies: dict,
    sdf_spacing: float,
    folder: str,
    record,
    *,
    jobs: int = 1,
) -> None:
    """Run the jobs ``todo[i]`` for ``i`` in ``run``, each writing into
    ``folder``, and pass each summary to ``record(i, summary)``.

    Parameters
    ----------
    bodies : dict name -> (V (n, 3) float64, F (m, 3) int64)
    jobs : int
        1: in this process, in list order; more: that many worker
        processes, the largest garments first (so that no long drape starts
        last and runs alone), each summary recorded as it comes back.
    """
    if not run:
        return
    if jobs == 1:
        g = globals()
        saved = {k: g[k] for k in ("_BODIES", "_SDFS", "_SDF_SPACING")}
        _init_worker(bodies, sdf_spacing)
        try:
            for i in run:
                j = todo[i]
                record(i, run_job(styles[j.style], j.body, j.params, os.path.join(folder, j.rel)))
        finally:
            g.update(saved)
        return
    ctx = mp.get_context("spawn")
    threads = max(1, (os.cpu_count() or 1) // jobs)
    with ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, initializer=_init_worker, initargs=(bodies, sdf_spacing, threads)
    ) as ex:
        size = [int((styles[j.style].info or {}).get("pattern_vertices", 0)) for j in todo]
        futs = {}
        try:
            for i in sorted(run, key=lambda i: -size[i]):
                j = todo[i]
                futs[ex.submit(run_job, styles[j.style], j.body, j.params, os.path.join(folder, j.rel))] = i
            pending = set(futs)
            while pending:
                fin, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in sorted(fin, key=lambda f: futs[f]):
                    record(futs[f], f.result())
        except BaseException:
            for f in futs:
                f.cancel()
            raise
