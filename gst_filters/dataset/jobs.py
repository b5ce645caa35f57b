"""The drapes of a dataset build: the job list and running the jobs.

A job places and drapes one style on one body (:func:`run_job`), in this
process (``jobs=1``), in worker processes or on a Dask distributed cluster
(:func:`dask_client`); either way each job writes (or, on Dask, sends back)
only its own garment file and returns a picklable summary, and the summary
is kept at the job's place in the list, so the build's output does not
depend on where the jobs ran, on the number of workers or on the order in
which jobs finish.  Each process builds a body's signed distance field once
and shares it among the jobs on that body.
"""

from __future__ import annotations

import dataclasses
import hashlib
import multiprocessing as mp
import os
import tempfile
import threading
import time
import uuid
from collections import OrderedDict
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass

import numpy as np
import scipy

from gst_filters import __version__
from gst_filters.dataset.drape_job import write_drape
from gst_filters.drape.contact import BodySDF
from gst_filters.drape.params import DrapeParams
from gst_filters.drape.solver import drape
from gst_filters.errors import BadFileError, BadParameterError, DrapeFailedError, GSTError, one_line
from gst_filters.io.atomic import write_bytes
from gst_filters.self_intersection import self_intersecting_faces

__all__ = ["DrapeJob", "body_key", "dask_client", "job_list", "run_job", "run_jobs"]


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
    V, F = _BODIES[body]

    def write(res) -> None:
        write_drape(out_path, res, overwrite=False, stretch_attribute=False, single_precision=True)

    return _drape_job(style, body, V, F, lambda: _sdf_of(body), params, write)


def _drape_job(style, body: str, V, F, sdf_of, params: dict, write) -> dict:
    """:func:`run_job` on the body ``(V, F)``: ``sdf_of()`` gives its SDF and
    the seconds it took, ``write(result)`` keeps a drape that is ok."""
    t0 = time.perf_counter()
    try:
        prm = DrapeParams.from_dict(params)
        placed = style.placer(V, F, body)
        sdf, sdf_seconds = sdf_of()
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
        write(res)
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
    dask=None,
) -> dict:
    """Run the jobs ``todo[i]`` for ``i`` in ``run``, each writing into
    ``folder``, and pass each summary to ``record(i, summary)``.

    Parameters
    ----------
    bodies : dict name -> (V (n, 3) float64, F (m, 3) int64)
    jobs : int
        1: in this process, in list order; more: that many worker
        processes, the largest garments first (so that no long drape starts
        last and runs alone), each summary recorded as it comes back.
    dask : dask.distributed.Client, optional
        run the jobs on its cluster instead (:func:`dask_client`; ``jobs``
        must be 1): the largest first, each summary recorded as it comes
        back, each garment written into ``folder`` by this process.

    Returns
    -------
    dict
        what ran them: ``runner`` (``in-process``, ``processes`` or
        ``dask``) and ``workers`` (processes; for Dask the cluster's
        workers, with their ``threads``), for ``times.json``.
    """
    if dask is not None:
        return _run_on_dask(dask, todo, run, styles, bodies, sdf_spacing, folder, record)
    if jobs == 1:
        if run:
            _run_here(todo, run, styles, bodies, sdf_spacing, folder, record)
        return {"runner": "in-process", "workers": 1}
    if run:
        _run_pool(todo, run, styles, bodies, sdf_spacing, folder, record, jobs)
    return {"runner": "processes", "workers": int(jobs)}


def _run_here(todo, run, styles, bodies, sdf_spacing, folder, record) -> None:
    """The jobs in this process, in list order."""
    g = globals()
    saved = {k: g[k] for k in ("_BODIES", "_SDFS", "_SDF_SPACING")}
    _init_worker(bodies, sdf_spacing)
    try:
        for i in run:
            j = todo[i]
            record(i, run_job(styles[j.style], j.body, j.params, os.path.join(folder, j.rel)))
    finally:
        g.update(saved)


def _largest_first(todo: list[DrapeJob], run: list[int], styles: list) -> list[int]:
    """``run`` ordered by the style's pattern vertices, the largest first (a
    stable sort: list order among equals)."""
    size = [int((styles[j.style].info or {}).get("pattern_vertices", 0)) for j in todo]
    return sorted(run, key=lambda i: -size[i])


def _run_pool(todo, run, styles, bodies, sdf_spacing, folder, record, jobs: int) -> None:
    """The jobs in ``jobs`` spawned worker processes, the largest first."""
    ctx = mp.get_context("spawn")
    threads = max(1, (os.cpu_count() or 1) // jobs)
    with ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, initializer=_init_worker, initargs=(bodies, sdf_spacing, threads)
    ) as ex:
        futs = {}
        try:
            for i in _largest_first(todo, run, styles):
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


# ---------------------------------------------------------------------------
# on a Dask distributed cluster
#
# The bodies and the styles are scattered to the cluster once; Dask copies
# each to a worker the first time a job there needs it and keeps it.  Each
# worker process keeps the body SDFs it built (:data:`_SDF_CACHE`, keyed by
# the body's bytes and the spacing), so a long-lived cluster builds each
# body's SDF once per process, across builds too.  A job sends back its
# summary and the garment's PLY bytes, and this process writes them into
# the staging folder: the workers need no access to the output folder (no
# shared filesystem), every write stays an atomic write of the build's own
# process, and a worker lost mid-write leaves nothing behind.  A PLY is
# about 40 bytes a vertex (faces included), little beside the drape's seconds.

#: the drapes of one process take turns: pymeshlab (the self-intersection
#: gate) is not thread-safe, so a Dask worker with several threads runs one
#: drape at a time; parallelism comes from worker processes
_TURN = threading.Lock()
#: a Dask worker process's body SDFs: (body key, spacing) -> (BodySDF, seconds)
_SDF_CACHE: OrderedDict = OrderedDict()
_SDF_CACHE_SIZE = 8


def body_key(V, F) -> str:
    """The SHA-256 of a body's vertices and faces (the key of its SDF on a
    Dask worker)."""
    h = hashlib.sha256(np.ascontiguousarray(V, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(F, dtype=np.int64).tobytes())
    return h.hexdigest()


def _cached_sdf(key: str, V, F, spacing: float):
    """The SDF of the body ``key`` at ``spacing`` and the seconds it took to
    build, built once per process (the last :data:`_SDF_CACHE_SIZE` kept)."""
    k = (key, float(spacing))
    hit = _SDF_CACHE.get(k)
    if hit is None:
        t0 = time.perf_counter()
        hit = _SDF_CACHE[k] = (BodySDF(V, F, spacing=spacing), time.perf_counter() - t0)
        while len(_SDF_CACHE) > _SDF_CACHE_SIZE:
            _SDF_CACHE.popitem(last=False)
    else:
        _SDF_CACHE.move_to_end(k)
    return hit


def _set_threads_for_host(workers_by_host: dict) -> None:
    """The drape's numba threads on a Dask worker: the host's cores shared
    among the cluster's workers on it (threads never change a drape's bytes)."""
    import numba
    from distributed import get_worker

    try:
        n = int(workers_by_host.get(get_worker().ip, 1))
    except ValueError:  # not on a worker
        n = 1
    threads = max(1, (os.cpu_count() or 1) // max(1, n))
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]


def _dask_job(style, body: str, arrays, key: str, spacing: float, params: dict, workers_by_host: dict):
    """One job on a Dask worker: its summary (as :func:`run_job`) and the
    garment's PLY bytes (None where the drape failed)."""
    V, F = arrays
    kept: dict = {}

    def write(res) -> None:
        with tempfile.TemporaryDirectory(prefix="gst-drape-") as d:
            path = os.path.join(d, "garment.ply")
            write_drape(path, res, overwrite=False, stretch_attribute=False, single_precision=True)
            with open(path, "rb") as fh:
                kept["ply"] = fh.read()

    with _TURN:
        _set_threads_for_host(workers_by_host)
        summary = _drape_job(style, body, V, F, lambda: _cached_sdf(key, V, F, spacing), params, write)
    return summary, kept.get("ply")


def _versions() -> dict:
    """What a drape's bytes depend on besides its inputs (compared between
    this process and the Dask workers)."""
    import numba

    return {"gst_filters": __version__, "numpy": np.__version__, "scipy": scipy.__version__, "numba": numba.__version__}


def _check_workers(client, address: str, timeout: float) -> None:
    """BadParameterError where the cluster has no worker (after ``timeout``
    seconds) or a worker cannot run gst_filters or runs other versions of it
    or of the packages its drapes depend on."""
    try:
        client.wait_for_workers(1, timeout=timeout)
    except TimeoutError:
        raise BadParameterError(f"{address}: the Dask cluster has no workers") from None
    try:
        theirs = client.run(_versions)
    except Exception as exc:  # noqa: BLE001 - whatever a worker raises: one line
        raise BadParameterError(
            f"{address}: the Dask workers cannot run gst_filters ({type(exc).__name__}: {exc})"
        ) from None
    ours = _versions()
    for worker, v in sorted(theirs.items()):
        diff = [f"{k} {v.get(k)} (here {ours[k]})" for k in ours if v.get(k) != ours[k]]
        if diff:
            raise BadParameterError(
                f"{address}: Dask worker {worker} runs " + ", ".join(diff) + "; its drapes would not be the same bytes"
            )


def dask_client(address: str, *, timeout: str = "20s"):
    """A :class:`dask.distributed.Client` of the scheduler at ``address``,
    its workers checked (one at least, the same versions of gst_filters,
    numpy, scipy and numba as this process).  ``timeout`` (a Dask duration)
    bounds the wait for the scheduler, and then for a first worker.

    Raises
    ------
    BadFileError
        dask.distributed is not installed.
    BadParameterError
        no scheduler answers at ``address`` within ``timeout``, or the
        cluster's workers cannot run the drapes (as above).
    """
    try:
        from dask.distributed import Client
        from dask.utils import parse_timedelta
    except ImportError:
        raise BadFileError(
            "running jobs on a Dask cluster needs dask.distributed: pip install 'garment-style-transfer[dask]'"
        ) from None
    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise BadParameterError(
            f"{address}: cannot connect to the Dask scheduler ({type(exc).__name__}: {exc})"
        ) from None
    try:
        _check_workers(client, address, float(parse_timedelta(timeout)))
    except BaseException:
        client.close()
        raise
    return client


def _submit_all(client, todo, run, styles, bodies, sdf_spacing) -> dict:
    """Scatter the bodies and styles the jobs need, submit the jobs (the
    largest first) and return {future: job index}."""
    used_bodies = sorted({todo[i].body for i in run})
    used_styles = sorted({todo[i].style for i in run})
    body_data = dict(zip(used_bodies, client.scatter([bodies[b] for b in used_bodies], hash=False), strict=True))
    style_data = dict(zip(used_styles, client.scatter([styles[s] for s in used_styles], hash=False), strict=True))
    keys = {b: body_key(*bodies[b]) for b in used_bodies}
    workers = client.scheduler_info()["workers"].values()
    by_host: dict = {}
    for w in workers:
        by_host[w["host"]] = by_host.get(w["host"], 0) + 1
    order = _largest_first(todo, run, styles)
    tag = uuid.uuid4().hex[:8]
    futs = {}
    for rank, i in enumerate(order):
        j = todo[i]
        f = client.submit(
            _dask_job,
            style_data[j.style],
            j.body,
            body_data[j.body],
            keys[j.body],
            sdf_spacing,
            j.params,
            by_host,
            pure=False,
            key=f"gst-drape-{tag}-{i}",
            priority=len(order) - rank,
        )
        futs[f] = i
    return futs


def _run_on_dask(client, todo, run, styles, bodies, sdf_spacing, folder, record) -> dict:
    """The jobs on the cluster of ``client``; each garment written into
    ``folder`` here, each summary recorded as it comes back.  A job lost
    with its worker (or the scheduler) ends the build: a
    DrapeFailedError naming it."""
    from dask.distributed import CancelledError, KilledWorker, as_completed

    workers = client.scheduler_info()["workers"]
    facts = {"runner": "dask", "workers": len(workers), "threads": sum(int(w["nthreads"]) for w in workers.values())}
    if not run:
        return facts
    futs = _submit_all(client, todo, run, styles, bodies, sdf_spacing)
    try:
        for f in as_completed(list(futs)):
            i, j = futs[f], todo[futs[f]]
            try:
                summary, ply = f.result()
            except (KilledWorker, CancelledError, OSError) as exc:
                raise DrapeFailedError(
                    f"style {styles[j.style].name!r} on body {j.body!r}: the Dask cluster lost the job "
                    f"({type(exc).__name__}: {one_line(str(exc))}); no dataset written"
                ) from None
            if ply is not None:
                write_bytes(os.path.join(folder, j.rel), ply)
            record(i, summary)
    except BaseException:
        client.cancel(list(futs))
        raise
    return facts
