"""``gst run SCRIPT.mlx (--project P.mlp | -i MESH ...) -o OUTDIR``."""

from __future__ import annotations

import click

from gst_filters.errors import BadFileError
from gst_filters.io.atomic import OutputExistsError, dump_json
from runner.engine import run_script_to_folder


@click.command("run")
@click.argument("script", type=click.Path(dir_okay=False))
@click.option("--project", "project", type=click.Path(dir_okay=False), help="MeshLab project (.mlp) to start from.")
@click.option(
    "-i",
    "--input",
    "meshes",
    multiple=True,
    type=click.Path(dir_okay=False),
    help="Mesh file, one layer each, in order (repeatable).",
)
@click.option(
    "-o",
    "--output",
    "outdir",
    required=True,
    type=click.Path(file_okay=False),
    help="Output folder (created; must not exist unless --force).",
)
@click.option("--force", is_flag=True, help="Replace an existing output folder of gst run (or an empty folder).")
@click.option("--quiet", is_flag=True, help="No progress display.")
@click.option("--json", "as_json", is_flag=True, help="Print results.json to stdout.")
def run_cmd(script, project, meshes, outdir, force, quiet, as_json):
    """Replay filter script SCRIPT (.mlx) and write OUTDIR.

    OUTDIR gets project.mlp (opens in MeshLab), every layer as binary PLY
    with quality, colour and custom attributes, results.json (each filter's
    values; the same bytes on every run) and timings.json.  Exit 0 on
    success, 2 on bad input, 1 on an internal failure.
    """
    if bool(project) == bool(meshes):
        raise BadFileError("give either --project P.mlp or one or more -i MESH")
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
        doc = run_script_to_folder(script, outdir, project_path=project, meshes=meshes, force=force, on_step=on_step)
    except OutputExistsError as exc:
        raise BadFileError(f"{exc.path}: exists; use --force to replace it") from None
    finally:
        if open_line[0]:
            click.echo("", err=True)  # end the progress line before the error line
    if as_json:
        click.echo(dump_json(doc), nl=False)
    elif show:
        click.echo(f"wrote {outdir}: {len(doc['layers'])} layer(s), {len(doc['filters'])} filter(s)", err=True)


COMMANDS = [run_cmd]
