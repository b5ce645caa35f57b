"""``gst drape PATTERN -b BODY -o OUT.ply``: drape one sewing pattern on a body."""

from __future__ import annotations

import json
import os

import click

from gst_filters.drape.solver import DrapeParams
from gst_filters.patterns.place import COARSE_VERTICES

_D = DrapeParams()


@click.command("drape")
@click.argument("pattern", type=click.Path(dir_okay=False))
@click.option("-b", "--body", default="banana", show_default=True,
              help="Sample body name (banana, pear, apple) or a body mesh file.")
@click.option("-o", "--out", "out_path", required=True, type=click.Path(dir_okay=False),
              help="Draped garment (binary PLY, stretch as vertex quality).")
@click.option("--stats", "stats_path", type=click.Path(dir_okay=False), default=None,
              help="Statistics JSON (default: OUT with .json).")
@click.option("--edge-length", type=float, default=0.015, show_default=True,
              help="Triangulation edge length (m) for a .json pattern spec or library style.")
@click.option("--vertices", type=int, default=None,
              help="Target vertex count for a .json pattern spec or library style, instead of --edge-length; "
                   "the edge length is chosen as `gst dataset build --vertices-for` chooses it, so the drape is "
                   "the dataset's, byte for byte.")
@click.option("--coarse-vertices", type=int, default=COARSE_VERTICES, show_default=True,
              help="Coarse start: a .json spec or library style meshed with more than 3x this many vertices "
                   "is draped first at about 1/8 of its vertices (never fewer than this; a level may get one in "
                   "turn) and the garment starts from it (0: off; docs/drape.md).")
@click.option("--thickness", type=float, default=_D.thickness, show_default=True,
              help="Cloth-cloth contact distance (m); a vertex moves at most half of it per substep.")
@click.option("--arm-placement", default="axis", show_default=True, metavar="axis|centreline",
              help="Sleeves placed as a tube round a line fitted to the arm, or each ring round the arm's own "
                   "centre at its height (a spec or library style; docs/patterns.md).")
@click.option("--thickness-per-edge", type=float, default=_D.thickness_per_edge, show_default=True,
              help="The contact distance used is at most this fraction of the garment's median rest edge "
                   "(0: --thickness on any mesh; docs/drape.md).")
@click.option("--friction", type=float, default=_D.friction, show_default=True, help="Body friction coefficient.")
@click.option("--cloth-friction", type=float, default=_D.cloth_friction, show_default=True,
              help="Cloth-on-cloth Coulomb friction of the self-contact (docs/drape.md).")
@click.option("--contact-weight", type=float, default=_D.contact_weight, show_default=True,
              help="Weight of the body-contact term in the solve, relative to mass/dt^2 (docs/drape.md).")
@click.option("--strain-limit", type=float, default=_D.strain_limit, show_default=True,
              help="Largest stretch a triangle keeps after each settle substep (0: off; docs/drape.md).")
@click.option("--strain-limit-vertices", type=int, default=_D.strain_limit_vertices, show_default=True,
              help="A garment with more vertices gets more strain-limit passes, growing with the square root "
                   "of its vertex count (0: the same on any mesh; docs/drape.md).")
@click.option("--max-steps", type=int, default=_D.max_settle_steps, show_default=True,
              help="Settle step cap (reaching it is a failure unless the long-window test holds there).")
@click.option("--settle-window", type=int, default=_D.settle_window, show_default=True,
              help="Stopping rule: the largest vertex speed, averaged over this many substeps, stays under "
                   "1 mm/s for 10 substeps (1: the instantaneous speed; docs/drape.md).")
@click.option("--settle-long-window", type=int, default=_D.settle_long_window, show_default=True,
              help="At the step cap the drape has still settled if, over this many last substeps, every "
                   "vertex netted under 1 mm/s and none swung farther than --settle-excursion "
                   "(0: no such test; docs/drape.md).")
@click.option("--settle-excursion", type=float, default=_D.settle_excursion, show_default=True,
              help="The widest swing (m) that test allows.")
@click.option("--untangle", type=int, default=_D.untangle, show_default=True,
              help="Most untangle events of the settle phase: faces that cross another face are smoothed "
                   "apart and the drape settles again (0: off; docs/drape.md).")
@click.option("--perturbation", type=float, default=0.0, show_default=True,
              help="Std. deviation (m) of a random start displacement.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the perturbation.")
@click.option("--force", is_flag=True, help="Replace existing output files.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
def drape_cmd(pattern, body, out_path, stats_path, edge_length, vertices, coarse_vertices, thickness, arm_placement,
              thickness_per_edge, friction, cloth_friction,
              contact_weight, strain_limit, strain_limit_vertices, max_steps, settle_window, settle_long_window,
              settle_excursion, untangle, perturbation, seed, force, quiet) -> None:
    """Drape PATTERN (.npz placed pattern, .json pattern spec or a library
    style name from `gst pattern list`) on a body.

    Writes the garment PLY and a statistics JSON (gates, steps, times). A
    drape that does not settle or fails a quality gate writes no PLY, only
    its statistics, and exits with status 2.
    """
    from gst_filters.dataset.drape_job import drape_files
    from gst_filters.errors import BadParameterError

    if vertices is not None:
        if click.get_current_context().get_parameter_source("edge_length") is not click.core.ParameterSource.DEFAULT:
            raise BadParameterError("--vertices and --edge-length exclude each other")
        if vertices < 50:
            raise BadParameterError(f"--vertices must be >= 50, got {vertices}")
    if coarse_vertices < 0:
        raise BadParameterError(f"--coarse-vertices must be >= 0, got {coarse_vertices}")
    if stats_path is None:
        stats_path = os.path.splitext(out_path)[0] + ".json"
    prm = DrapeParams(thickness=thickness, thickness_per_edge=thickness_per_edge, friction=friction,
                      cloth_friction=cloth_friction, contact_weight=contact_weight,
                      strain_limit=strain_limit, strain_limit_vertices=strain_limit_vertices,
                      max_settle_steps=max_steps,
                      settle_window=settle_window, settle_long_window=settle_long_window,
                      settle_excursion=settle_excursion, untangle=untangle, perturbation=perturbation, seed=seed,
                      coarse_start=coarse_vertices > 0)

    def progress(phase, step, info):
        if not quiet:
            click.echo(f"{phase} step {step}: " + ", ".join(f"{k} {v:.4g}" for k, v in info.items()), err=True)

    stats = drape_files(pattern, body, out_path, stats_path=stats_path, params=prm,
                        edge_length_m=edge_length, coarse_vertices=coarse_vertices, vertices=vertices,
                        arm_placement=arm_placement, overwrite=force,
                        progress=progress)
    g = stats["gates"]
    click.echo(json.dumps({
        "out": out_path, "vertices": stats["vertices"], "status": stats["status"],
        "seam_gap_before_weld_mm": round(g["seam_gap_before_weld_m"] * 1000, 4),
        "penetration_max_mm": round(g["penetration_max_m"] * 1000, 4),
        "self_intersecting_faces": g["self_intersecting_faces"], "untangles": len(stats["untangles"]),
        "settle_steps": stats["settle_steps"], "settled_by": stats["settled_by"],
        "thickness_mm": round(stats["thickness_m"] * 1000, 4),
        "strain_limit_passes": stats["strain_limit_passes"],
        "stretch_max": round(g["stretch_max"], 4), "stretch_p99": round(g["stretch_p99"], 4),
        "coarse_vertices": [] if not stats.get("coarse") else _coarse_chain(stats["coarse"]),
        "seconds": stats["seconds"]["total"],
    }, sort_keys=True))


def _coarse_chain(c):
    out = []
    while c:
        out.append(c["vertices"])
        c = c.get("coarse")
    return out


COMMANDS = [drape_cmd]
