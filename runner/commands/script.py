"""``gst script export FILTER... -o S.mlx``: a filter script with defaults."""

from __future__ import annotations

import math

import click

from gst_filters.errors import UnknownFilterError


@click.group("script")
def script_group():
    """Filter scripts (.mlx)."""


@script_group.command("export")
@click.argument("filters", nargs=-1, required=True)
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Script to write.")
@click.option("--force", is_flag=True, help="Overwrite an existing file.")
@click.option("--mesh", "mesh", type=click.Path(dir_okay=False), default=None,
              help="Write lengths as absolute values on this mesh (as MeshLab does), "
                   "instead of percentages of the bounding-box diagonal.")
def export_cmd(filters, output, force, mesh):
    """Write a script of FILTERS (python or display names, ours or pymeshlab
    built-ins) with every parameter at its default.

    Lengths (RichAbsPerc) are written as percentages (value=p min=0 max=100),
    which gst and pymeshlab read as p % of the reference layer's bbox
    diagonal; MeshLab itself reads the value as absolute, so for scripts meant
    for MeshLab give --mesh: lengths are then absolute on that mesh with
    max = its diagonal, read alike by all three.
    """
    from runner.builtins import find_builtin, supported_builtins
    from runner.mlx import FilterScript, filter_to_mlx, write_script
    from gst_filters.registry import all_filters, get_filter_by_display_name

    diagonal = None
    if mesh is not None:
        import numpy as np

        from gst_filters.io.mesh import read_mesh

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
                f"unknown filter '{name}': neither one of ours nor a supported pymeshlab built-in "
                "(see `gst filters`)"
            )
        script.filters.append(builtin_default_filter(bf, diagonal))
    write_script(script, output, overwrite=force)
    click.echo(f"wrote {output}: {len(script.filters)} filter(s)", err=True)


def _python_default(p, value, diagonal=None):
    """The default pymeshlab lists (computed on its 1x1x1 cube, not on the
    generator's test mesh, whose selection and size leak into some values)."""
    from runner.mlx import AbsPerc, EnumValue

    d = p.python_default
    if d is None:
        return value
    try:
        if p.rich_type == "RichBool" and d in ("True", "False"):
            return d == "True"
        if p.rich_type in ("RichInt", "RichMesh"):
            return int(d)
        if p.rich_type == "RichFloat":
            return float(d) if math.isfinite(float(d)) else value
        if p.rich_type == "RichEnum" and isinstance(value, EnumValue):
            name = d.strip("'")
            return EnumValue(value.values.index(name), value.values) if name in value.values else value
        if p.rich_type == "RichAbsPerc" and d.endswith("%"):
            pct = float(d[:-1])
            if not math.isfinite(pct):
                return value
            if diagonal:
                return AbsPerc(pct / 100.0 * diagonal, 0.0, diagonal)
            return AbsPerc(pct, 0.0, 100.0)
        if p.rich_type == "RichString" and len(d) >= 2 and d[0] == d[-1] == "'":
            return d[1:-1]
    except ValueError:
        return value
    return value


def builtin_default_filter(bf, diagonal: float | None = None):
    """A built-in's script form with its defaults (from the table)."""
    from runner.mlx import RICH_TYPES, AbsPerc, ScriptFilter, ScriptParam, rich_value

    sf = ScriptFilter(bf.display_name)
    for p in bf.params:
        if not p.mlx_name or p.rich_type not in RICH_TYPES or not p.default:
            continue  # inferred entries without a known MeshLab form: left to pymeshlab's default
        try:
            value = rich_value(p.rich_type, p.default)
        except ValueError:
            continue
        if isinstance(value, AbsPerc):
            pct = value.percentage
            value = (AbsPerc(pct / 100.0 * diagonal, 0.0, diagonal) if diagonal
                     else AbsPerc(pct, 0.0, 100.0))
        value = _python_default(p, value, diagonal)
        sf.params.append(ScriptParam(p.mlx_name, p.rich_type, value,
                                     {"description": p.description} if p.description else {}))
    return sf


COMMANDS = [script_group]
