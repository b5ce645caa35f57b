"""``gst batch DATASET --script S.mlx -o OUT [-j N] [--resume] [--dask ADDRESS]``."""

from __future__ import annotations

import os
import sys
import time

import click

from gst_filters.errors import BadFileError
from gst_filters.io.atomic import OutputExistsError
from runner.batch import REPORT, run_batch


@click.command("batch")
@click.argument("dataset", type=click.Path(file_okay=False))
@click.option("--script", "script", required=True, type=click.Path(dir_okay=False), help="Filter script (.mlx).")
@click.option("-o", "--output", "out", required=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option(
    "-j",
    "--jobs",
    "workers",
    type=click.IntRange(min=1),
    default=None,
    help="Worker processes (default: the number of cores).",
)
@click.option("--resume", is_flag=True, help="Complete an interrupted batch: skip jobs already complete.")
@click.option(
    "--force", is_flag=True, help="Replace an existing OUT of gst batch (or an empty folder) and start again."
)
@click.option(
    "--dask",
    "dask_address",
    default=None,
    metavar="ADDRESS",
    help="Run the jobs on this Dask distributed scheduler (needs the 'dask' extra).",
)
@click.option("--quiet", is_flag=True, help="No progress bar.")
def batch_cmd(dataset, script, out, workers, resume, force, dask_address, quiet):
    """Replay SCRIPT for every style and target body of DATASET.

    Layers of each job: 0 standard body, 1 target body, 2 standard garment,
    3 target garment (where the dataset has it).  A failing job is recorded
    in OUT/batch_report.json while the others finish; the exit code is then 1.
    """
    t0 = time.monotonic()
    state = {"bar": None}

    def progress(done, total, entry):
        if quiet:
            return
        if state["bar"] is None:
            state["bar"] = click.progressbar(length=total, label="batch", show_eta=True, show_pos=True, file=sys.stderr)
            state["bar"].__enter__()
        if entry is None:
            return
        state["bar"].update(1)
        if entry["status"] != "ok":
            click.echo(f"\njob {entry['id']} failed: {entry.get('error')}", err=True)

    try:
        res = run_batch(
            dataset,
            script,
            out,
            workers=workers,
            resume=resume,
            force=force,
            dask_address=dask_address,
            progress=progress,
        )
    except OutputExistsError as exc:
        raise BadFileError(f"{exc.path}: exists; use --resume to complete it or --force to start again") from None
    finally:
        if state["bar"] is not None:
            state["bar"].__exit__(None, None, None)
    n = len(res["report"]["jobs"])
    if not quiet:
        click.echo(
            f"{n} job(s): {res['ran']} run, {res['skipped']} already complete, "
            f"{res['failed']} failed; {time.monotonic() - t0:.1f} s",
            err=True,
        )
    if res["failed"]:
        click.echo(f"error: {res['failed']} of {n} job(s) failed; see {os.path.join(out, REPORT)}", err=True)
        sys.exit(1)


COMMANDS = [batch_cmd]
