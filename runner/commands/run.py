"""``gst run SCRIPT.mlx (--project P.mlp | -i MESH ...) -o OUTDIR``."""

from __future__ import annotations

import os
import shutil
import time

import click

from gst_filters.errors import BadFileError

from runner.engine import (
    bind_script,
    prepare_output_dir,
    publish_dir,
    run_steps,
    temp_dir_beside,
    write_outputs,
)


def run_script_to_folder(script_path: str, outdir: str, *, project_path: str | None = None,
                         meshes: tuple[str, ...] = (), force: bool = False,
                         on_step=None) -> dict:
    """Replay ``script_path`` on the project or meshes; write ``outdir`` atomically.

    Returns the results document.
    """
    import pymeshlab

    from runner.mlp import load_meshes, load_project

    if bool(project_path) == bool(meshes):
        raise BadFileError("give either --project P.mlp or one or more -i MESH")
    prepare_output_dir(outdir, force)
    steps = bind_script(script_path)
    t0 = time.perf_counter()
    project = None
    if project_path:
        ms, project = load_project(project_path)
        inputs = [os.path.basename(project_path)]
    else:
        ms = pymeshlab.MeshSet()
        load_meshes(ms, meshes)
        inputs = [os.path.basename(m) for m in meshes]
    load_s = time.perf_counter() - t0
    tmp = temp_dir_beside(outdir)
    try:
        # files the script saves under relative names go into the output folder
        results, times = run_steps(ms, steps, script_path, on_step, save_dir=tmp)
        doc = write_outputs(tmp, ms, steps, results, times, project=project,
                            script_name=os.path.basename(script_path), inputs=inputs,
                            extra_timings={"load_seconds": round(load_s, 6),
                                           "total_seconds": round(time.perf_counter() - t0, 6)})
        publish_dir(tmp, outdir, force)
    finally:
        if os.path.exists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
    return doc


@click.command("run")
@click.argument("script", type=click.Path(dir_okay=False))
@click.option("--project", "project", type=click.Path(dir_okay=False), help="MeshLab project (.mlp) to start from.")
@click.option("-i", "--input", "meshes", multiple=True, type=click.Path(dir_okay=False),
              help="Mesh file, one layer each, in order (repeatable).")
@click.option("-o", "--output", "outdir", required=True, type=click.Path(file_okay=False),
              help="Output folder (created; must not exist unless --force).")
@click.option("--force", is_flag=True, help="Replace an existing output folder.")
@click.option("--quiet", is_flag=True, help="No progress display.")
@click.option("--json", "as_json", is_flag=True, help="Print results.json to stdout.")
def run_cmd(script, project, meshes, outdir, force, quiet, as_json):
    """Replay filter script SCRIPT (.mlx) and write OUTDIR.

    OUTDIR gets project.mlp (opens in MeshLab), every layer as binary PLY
    with quality, colour and custom attributes, results.json (each filter's
    values; the same bytes on every run) and timings.json.  Exit 0 on
    success, 2 on bad input, 1 on an internal failure.
    """
    from runner.engine import dump_json

    show = not quiet and not as_json
    open_line = [False]

    def on_step(step, phase, seconds):
        if not show:
            return
        if phase == "start":
            click.echo(f"[{step.index + 1}/{step.total}] {step.display_name} ...", err=True, nl=False)
            open_line[0] = True
        else:
            click.echo(f" {seconds:.2f} s", err=True)
            open_line[0] = False

    try:
        doc = run_script_to_folder(script, outdir, project_path=project, meshes=meshes, force=force,
                                   on_step=on_step)
    finally:
        if open_line[0]:
            click.echo("", err=True)  # end the progress line before the error line
    if as_json:
        click.echo(dump_json(doc), nl=False)
    elif show:
        click.echo(f"wrote {outdir}: {len(doc['layers'])} layer(s), {len(doc['filters'])} filter(s)", err=True)


COMMANDS = [run_cmd]
