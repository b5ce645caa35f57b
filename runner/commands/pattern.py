"""``gst pattern ...``: list the library styles, export a spec, mesh and place one."""

from __future__ import annotations

import os

import click

from gst_filters.io.atomic import check_output_file
from gst_filters.io.bodies import load_body
from gst_filters.io.mesh import write_mesh
from gst_filters.io.pattern_files import resolve_pattern, sample_pattern, sample_sizing, save_pattern
from gst_filters.patterns import STYLES, library_pattern, place_pattern, style_names
from runner.options import check_edge_length


@click.group("pattern")
def pattern_group() -> None:
    """Sewing patterns: the style library, JSON specs, placed panel meshes."""


@pattern_group.command("list")
def list_cmd() -> None:
    """The library's styles: name, garment type, panels, seams, area."""

    S = sample_sizing()
    for name in style_names():
        p = library_pattern(name, S)
        st = STYLES[name]
        click.echo(
            f"{name:18s} {st.garment_type:9s} {len(p.panels)} panels {len(p.seams):2d} seams {p.area() / 1e4:5.2f} m2"
        )


@pattern_group.command("export")
@click.argument("style")
@click.option("-o", "--out", "out", required=True, type=click.Path(dir_okay=False), help="Output .json spec.")
@click.option("--force", is_flag=True, help="Replace an existing file.")
def export_cmd(style, out, force) -> None:
    """Write the JSON spec of library STYLE (sized for the sample bodies)."""

    save_pattern(sample_pattern(style), out, overwrite=force)
    click.echo(f"wrote {out}")


@pattern_group.command("mesh")
@click.argument("style")
@click.option("--body", default="banana", show_default=True, help="Sample body name or a body mesh file.")
@click.option(
    "--edge-length", "edge_length", type=float, default=0.015, show_default=True, help="Target edge length in metres."
)
@click.option(
    "--arm-placement",
    default="axis",
    show_default=True,
    metavar="axis|centreline",
    help="Sleeves placed as a tube round a line fitted to the arm, or each ring round the arm's own "
    "centre at its height (docs/patterns.md).",
)
@click.option(
    "-o",
    "--out",
    "out",
    required=True,
    type=click.Path(dir_okay=False),
    help="Output PLY of the placed, unsewn panels.",
)
@click.option("--force", is_flag=True, help="Replace an existing file.")
def mesh_cmd(style, body, edge_length, arm_placement, out, force) -> None:
    """Triangulate STYLE (a library style or a spec .json) and place it around
    BODY; writes a PLY (vertex quality and attribute 'panel' = panel index)."""

    # before the placement, which takes seconds; never the spec or the body read
    check_output_file(out, inputs=[p for p in (style, body) if os.path.isfile(p)], overwrite=force)
    check_edge_length(edge_length)
    pattern = resolve_pattern(style)
    V, F = load_body(body)
    pp = place_pattern(pattern, V, F, edge_length_m=edge_length, what=body, arm_placement=arm_placement)
    q = pp.panel.astype(float)
    write_mesh(out, pp.placed, pp.faces, quality=q, attributes={"panel": q}, overwrite=force)
    qa = pp.meta["quality"]["all"]
    click.echo(
        f"{pattern.name}: {len(pp.placed)} vertices, {len(pp.faces)} triangles, "
        f"{len(pp.panel_names)} panels, {len(pp.seam_pairs)} seam pairs, min angle "
        f"{qa['min_angle_deg']:.1f} deg, closest to body {1000 * pp.meta['placement_min_distance_m']:.1f} mm"
    )


COMMANDS = [pattern_group]
