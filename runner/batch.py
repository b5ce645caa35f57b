"""``gst batch``: one script replay per style and target body of a dataset.

Layout of ``OUT``::

    OUT/
      .gst-output                the marker of a batch output folder
      batch_report.json          one entry per job: ok / failed (+ message)
      batch_timings.json         seconds per job (apart, so reports compare)
      <style>/<body>/            a job's output folder, as ``gst run`` writes it
        project.mlp, NN_<label>.ply, results.json, timings.json
        COMPLETE                 the completion marker, written last

Each job's MeshSet has the layers, in this order: 0 the standard body, 1 the
target body, 2 the garment of the style on the standard body, 3 the garment
of the style draped on the target body (only where the dataset has it).

``OUT`` is checked as every output folder is
(:func:`gst_filters.io.atomic.check_output_folder`: never an input or a
folder holding one, never a folder of other files), and created with its
marker.  A job's folder is built under a temporary name beside it and
renamed into place (:func:`gst_filters.io.atomic.staging_folder`); the
completion marker is written after the rename.  Every run on ``OUT``
removes what a killed run left (temporary folders beside and inside
``OUT``, job folders without completion marker), so no partial or
duplicate output survives; resuming (``resume=True``) skips the jobs with a
completion marker.

Jobs run in worker processes (``spawn``; BLAS/OpenMP threads pinned to 1 a
worker; each dies with the batch process, SIGKILL included:
:func:`_die_with_parent`) or, with ``dask_address``, on a Dask distributed
cluster.

pymeshlab is not thread-safe (two filters running at once in one process
crash it: measured with a threaded Dask worker), so jobs that share a
process take turns (a process-wide lock); parallelism comes from processes:
Dask workers started with one thread each and several worker processes.
"""

from __future__ import annotations

import ctypes
import glob
import json
import multiprocessing
import os
import shutil
import signal
import sys
import threading
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Callable

import pymeshlab

from gst_filters.errors import BadFileError, BadParameterError, GSTError, one_line
from gst_filters.io.atomic import (
    check_output_folder,
    dump_json,
    output_kind,
    remove_stale_temporaries,
    staging_folder,
    write_text,
)
from runner.engine import bind_script, run_steps, script_inputs, write_outputs
from runner.manifest import Job, check_job_layers, read_jobs
from runner.mlp import load_meshes

__all__ = ["MARKER", "REPORT", "TIMINGS", "run_batch", "run_job"]

MARKER = "COMPLETE"
REPORT = "batch_report.json"
TIMINGS = "batch_timings.json"
_PIN = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMBA_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


def _job_dir(out: str, job: Job) -> str:
    return os.path.join(out, job.style, job.body)


def _is_complete(out: str, job: Job) -> bool:
    return os.path.isfile(os.path.join(_job_dir(out, job), MARKER))


_PYMESHLAB_LOCK = threading.Lock()


def run_job(job: Job, script_path: str, out: str) -> dict:
    """Run one job (in a worker); never raises: returns its report entry.

    Jobs in one process run one at a time (pymeshlab is not thread-safe).
    """
    with _PYMESHLAB_LOCK:
        return _run_job(job, script_path, out)


def _run_job(job: Job, script_path: str, out: str) -> dict:
    t0 = time.perf_counter()
    final = _job_dir(out, job)
    try:
        os.makedirs(os.path.dirname(final), exist_ok=True)
        steps = bind_script(script_path)
        ms = pymeshlab.MeshSet()
        ids = load_meshes(ms, [p for _, p in job.layers], labels=[lab for lab, _ in job.layers])
        check_job_layers(ms, ids, job)
        with staging_folder(final, replace=True) as tmp:
            results, times = run_steps(
                ms,
                steps,
                os.path.basename(script_path),
                save_dir=tmp,
                script_dir=os.path.dirname(os.path.abspath(script_path)),
            )
            write_outputs(
                tmp,
                ms,
                steps,
                results,
                times,
                script_name=os.path.basename(script_path),
                inputs=[os.path.relpath(p, job.root).replace(os.sep, "/") for _, p in job.layers],
            )
        write_text(os.path.join(final, MARKER), dump_json({"job": job.id, "status": "complete"}), overwrite=True)
        return {"id": job.id, "style": job.style, "body": job.body, "status": "ok", "seconds": time.perf_counter() - t0}
    except GSTError as exc:
        err = one_line(str(exc))
    except Exception as exc:  # noqa: BLE001 - a job's internal failure is recorded, others go on
        err = one_line(f"internal error: {type(exc).__name__}: {exc}")
        traceback.print_exc(file=sys.stderr)
    return {
        "id": job.id,
        "style": job.style,
        "body": job.body,
        "status": "failed",
        "error": err,
        "seconds": time.perf_counter() - t0,
    }


def _dask_client(address: str):
    try:
        from dask.distributed import Client
    except ImportError:
        raise BadFileError(
            "running jobs on a Dask cluster needs dask.distributed: pip install 'garment-style-transfer[dask]'"
        ) from None
    try:
        return Client(address, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise BadParameterError(
            f"{address}: cannot connect to the Dask scheduler ({type(exc).__name__}: {exc})"
        ) from None


_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _die_with_parent(parent: int) -> None:
    """Worker initializer: the worker ends when the batch process ``parent``
    does, however it ends (SIGKILL included), instead of running jobs no one
    collects.

    On Linux the kernel sends the worker SIGKILL when its parent dies
    (``prctl(PR_SET_PDEATHSIG)``); elsewhere a thread checks the parent
    every second.  A worker that starts after its parent died (it has
    another parent by then) exits at once.
    """
    armed = False
    if sys.platform.startswith("linux"):
        try:
            armed = ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent:
        os._exit(1)
    if not armed:

        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(1.0)
            os._exit(1)

        threading.Thread(target=watch, name="gst-parent-watch", daemon=True).start()


def _run_pool(jobs, job_fn, script, out, n, ctx, finish) -> list:
    """Run ``jobs`` in a pool of ``n`` spawned workers (each dies with this
    process: :func:`_die_with_parent`); return the jobs lost to a dead
    worker (BrokenProcessPool)."""
    lost = []
    with ProcessPoolExecutor(
        max_workers=n, mp_context=ctx, initializer=_die_with_parent, initargs=(os.getpid(),)
    ) as pool:
        futs = {pool.submit(job_fn, j, script, out): j for j in jobs}
        for fut in as_completed(futs):
            try:
                e = fut.result()
            except BrokenProcessPool:
                lost.append(futs[fut])
                continue
            finish(e)
    return sorted(lost, key=lambda j: j.id)


def _clean_leftovers(out: str, jobs: list[Job]) -> int:
    """Remove what a killed run left in ``out`` (the temporary folders and
    files of its writes, job folders without completion marker) and beside
    it (:func:`gst_filters.io.atomic.remove_stale_temporaries`); return how
    many."""
    n = len(remove_stale_temporaries(out))
    for pat in (os.path.join(out, "*", ".*.tmp-*"), os.path.join(out, "*", ".*.old-*"), os.path.join(out, ".*.tmp*")):
        for p in glob.glob(pat):
            shutil.rmtree(p, ignore_errors=True) if os.path.isdir(p) else os.unlink(p)
            n += 1
    for j in jobs:
        d = _job_dir(out, j)
        if os.path.isdir(d) and not _is_complete(out, j):
            shutil.rmtree(d)
            n += 1
    return n


def _report(jobs: list[Job], entries: dict[str, dict], dataset: str, script: str) -> str:
    rows = []
    counts: dict[str, int] = {}
    for j in jobs:
        e = entries.get(j.id)
        status = e["status"] if e else "pending"
        counts[status] = counts.get(status, 0) + 1
        row = {"id": j.id, "style": j.style, "body": j.body, "status": status, "layers": [lab for lab, _ in j.layers]}
        if e and e.get("error"):
            row["error"] = e["error"]
        rows.append(row)
    return dump_json(
        {
            "format": "gst-batch-report",
            "version": 1,
            "dataset": os.path.basename(os.path.normpath(os.path.abspath(dataset))),
            "script": os.path.basename(script),
            "counts": counts,
            "jobs": rows,
        }
    )


def run_batch(
    dataset: str,
    script: str,
    out: str,
    *,
    workers: int | None = None,
    resume: bool = False,
    force: bool = False,
    dask_address: str | None = None,
    progress: Callable[[int, int, dict | None], None] | None = None,
    job_fn: Callable[[Job, str, str], dict] = run_job,
) -> dict:
    """Run every job; return {"report": dict, "failed": int, "skipped": int, "ran": int}.

    ``progress(done, total, entry)`` is called once with ``done=0`` before
    the first job, then after each job with its report entry.
    ``job_fn`` is what runs a job (default :func:`run_job`; a module-level
    function, since it is sent to worker processes).

    Raises GSTError before any job runs when the dataset's layout or the
    script is bad (a bad mesh fails the jobs that use it),
    or ``out`` may not be written (:func:`gst_filters.io.atomic.check_output_folder`:
    e.g. the dataset, a folder holding an input, a folder of other files or
    of another command's output; ``OutputExistsError``: it exists, without
    ``resume`` or ``force``).
    """
    jobs = read_jobs(dataset)
    steps = bind_script(script)  # a bad script fails here, before any job
    script = os.path.abspath(script)
    inputs = [dataset, script, *script_inputs(steps, os.path.dirname(script))]
    inputs += sorted({p for j in jobs for _, p in j.layers})
    out = check_output_folder(out, kind="batch", inputs=inputs, force=force, into=resume)
    client = _dask_client(dask_address) if dask_address else None  # before OUT is touched
    try:
        return _run_all(
            jobs,
            script,
            out,
            dataset,
            resume=resume,
            force=force,
            workers=workers,
            client=client,
            progress=progress,
            job_fn=job_fn,
        )
    finally:
        if client is not None:
            client.close()


def _prepare_out(out: str, jobs: list[Job], *, resume: bool, force: bool) -> dict[str, float]:
    """Make ``out`` ready for the jobs: created with its marker, replaced by
    a new one (``force``) or kept (``resume``), cleaned of what a killed run
    left; return the job timings kept."""
    if not os.path.lexists(out) or (force and not resume) or output_kind(out) != "batch":  # (or an empty folder)
        with staging_folder(out, replace=True, marker="batch"):
            pass
    _clean_leftovers(out, jobs)
    timings: dict[str, float] = {}
    old_timings = os.path.join(out, TIMINGS)
    if resume and os.path.isfile(old_timings):
        try:
            with open(old_timings) as f:
                timings.update(json.load(f).get("jobs", {}))
        except (OSError, ValueError):
            pass
    return timings


def _run_on_dask(client, todo: list[Job], job_fn, script: str, out: str, finish) -> None:
    """Run ``todo`` on the Dask cluster of ``client``; a job lost with its
    worker (e.g. KilledWorker) is recorded as failed."""
    from dask.distributed import as_completed as dask_completed

    futs = [client.submit(job_fn, j, script, out, pure=False, key=f"gst-job-{j.id}") for j in todo]
    jobs_by_key = {f.key: j for f, j in zip(futs, todo)}
    for fut in dask_completed(futs):
        try:
            e = fut.result()
        except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: record, go on
            j = jobs_by_key[fut.key]
            e = {
                "id": j.id,
                "style": j.style,
                "body": j.body,
                "status": "failed",
                "error": f"dask: {type(exc).__name__}: {exc}",
                "seconds": 0.0,
            }
        finish(e)


def _run_local(todo: list[Job], job_fn, script: str, out: str, workers: int | None, finish) -> None:
    """Run ``todo`` in spawned worker processes, BLAS/OpenMP threads pinned to 1."""
    n = workers or os.cpu_count() or 1
    saved = {k: os.environ.get(k) for k in _PIN}
    os.environ.update({k: "1" for k in _PIN})  # spawned workers inherit this
    ctx = multiprocessing.get_context("spawn")
    try:
        crashed = _run_pool(todo, job_fn, script, out, min(n, len(todo)), ctx, finish)
        # a worker died (a pymeshlab filter can abort the interpreter): every job
        # still pending in that pool failed with it; run those one per fresh
        # worker, so the job that crashes is the only one recorded as failed
        for j in crashed:
            again = _run_pool([j], job_fn, script, out, 1, ctx, finish)
            if again:
                finish(
                    {
                        "id": j.id,
                        "style": j.style,
                        "body": j.body,
                        "status": "failed",
                        "error": "the worker process died while running this job (a filter crashed the interpreter)",
                        "seconds": 0.0,
                    }
                )
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _run_all(jobs, script, out, dataset, *, resume, force, workers, client, progress, job_fn) -> dict:
    timings = _prepare_out(out, jobs, resume=resume, force=force)
    entries: dict[str, dict] = {j.id: {"status": "ok"} for j in jobs if _is_complete(out, j)}
    todo = [j for j in jobs if j.id not in entries]
    skipped = len(jobs) - len(todo)
    report_path = os.path.join(out, REPORT)
    write_text(report_path, _report(jobs, entries, dataset, script), overwrite=True)
    done = 0
    if progress and todo:
        progress(0, len(todo), None)

    def finish(e):
        nonlocal done
        done += 1
        entries[e["id"]] = e
        timings[e["id"]] = round(e.get("seconds", 0.0), 6)
        write_text(report_path, _report(jobs, entries, dataset, script), overwrite=True)
        if progress:
            progress(done, len(todo), e)

    if todo and client is not None:
        _run_on_dask(client, todo, job_fn, script, out, finish)
    elif todo:
        _run_local(todo, job_fn, script, out, workers, finish)
    write_text(os.path.join(out, TIMINGS), dump_json({"jobs": dict(sorted(timings.items()))}), overwrite=True)
    with open(report_path) as f:
        report = json.load(f)
    failed = sum(1 for e in entries.values() if e["status"] == "failed")
    return {"report": report, "failed": failed, "skipped": skipped, "ran": len(todo)}
