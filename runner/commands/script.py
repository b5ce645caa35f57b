"""``gst script export FILTER... -o S.mlx``: a filter script with defaults."""

from __future__ import annotations

import click
import numpy as np

from gst_filters.errors import UnknownFilterError
from gst_filters.io.mesh import read_mesh
from gst_filters.registry import all_filters, get_filter_by_display_name
from runner.builtins import builtin_default_filter, find_builtin, supported_builtins
from runner.mlx import FilterScript, filter_to_mlx, write_script
from runner.options import check_output


@click.group("script")
def script_group():
    """Filter scripts (.mlx)."""


@script_group.command("export")
@click.argument("filters", nargs=-1, required=True)
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Script to write.")
@click.option("--force", is_flag=True, help="Overwrite an existing file.")
@click.option(
    "--mesh",
    "mesh",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write lengths as absolute values on this mesh (as MeshLab does), "
    "instead of percentages of the bounding-box diagonal.",
)
def export_cmd(filters, output, force, mesh):
    """Write a script of FILTERS (python or display names, ours or pymeshlab
    built-ins) with every parameter at its default.

    Lengths (RichAbsPerc) are written as percentages (value=p min=0 max=100),
    which gst and pymeshlab read as p % of the reference layer's bbox
    diagonal; MeshLab itself reads the value as absolute, so for scripts meant
    for MeshLab give --mesh: lengths are then absolute on that mesh with
    max = its diagonal, read alike by all three.
    """
    diagonal = None
    if mesh is not None:
        V, _ = read_mesh(mesh)
        diagonal = float(np.linalg.norm(V.max(0) - V.min(0)))
    ours = {d.name: d for d in all_filters()}
    builtin_by_py = {b.python_name: b for b in supported_builtins()}
    script = FilterScript(path=output)
    for name in filters:
        desc = ours.get(name) or get_filter_by_display_name(name)
        if desc is not None:
            script.filters.append(filter_to_mlx(desc, diagonal=diagonal))
            continue
        bf = builtin_by_py.get(name) or find_builtin(name)
        if bf is None:
            raise UnknownFilterError(
                f"unknown filter '{name}': neither one of ours nor a supported pymeshlab built-in (see `gst filters`)"
            )
        script.filters.append(builtin_default_filter(bf, diagonal))
    check_output(output, force, inputs=[mesh])
    write_script(script, output, overwrite=force)
    click.echo(f"wrote {output}: {len(script.filters)} filter(s)", err=True)


COMMANDS = [script_group]
