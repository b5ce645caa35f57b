"""``gst drape PATTERN -b BODY -o OUT.ply``: drape one sewing pattern on a body."""

from __future__ import annotations

import json
import os

import click

from gst_filters.dataset.drape_job import drape_files
from gst_filters.drape.params import DrapeParams
from gst_filters.errors import BadParameterError
from gst_filters.patterns.panel_mesh import COARSE_VERTICES
from gst_filters.settings import public_settings, settings_of
from runner.options import check_edge_length, settings_from_options, settings_options


@click.command("drape")
@click.argument("pattern", type=click.Path(dir_okay=False))
@click.option(
    "-b",
    "--body",
    default="banana",
    show_default=True,
    help="Sample body name (banana, pear, apple) or a body mesh file.",
)
@click.option(
    "-o",
    "--out",
    "out_path",
    required=True,
    type=click.Path(dir_okay=False),
    help="Draped garment (binary PLY, stretch as vertex quality); its statistics go to OUT with .json.",
)
@click.option(
    "--vertices",
    type=int,
    default=None,
    help="Target vertex count for a .json pattern spec or library style, instead of --edge-length; "
    "the edge length is chosen as `gst dataset build --vertices-for` chooses it, so the drape is "
    "the dataset's, byte for byte.",
)
@click.option(
    "--edge-length",
    type=float,
    default=0.015,
    show_default=True,
    help="Triangulation edge length (m) for a .json pattern spec or library style.",
)
@click.option(
    "--coarse-vertices",
    type=int,
    default=COARSE_VERTICES,
    show_default=True,
    help="Coarse start: a .json spec or library style meshed with more than 3x this many vertices "
    "is draped first at about 1/8 of its vertices (never fewer than this; a level may get one in "
    "turn) and the garment starts from it (0: off; docs/drape.md).",
)
@click.option(
    "--arm-placement",
    default="axis",
    show_default=True,
    metavar="axis|centreline",
    help="Sleeves placed as a tube round a line fitted to the arm, or each ring round the arm's own "
    "centre at its height (a spec or library style; docs/patterns.md).",
)
@settings_options(DrapeParams)
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="NAME=VALUE",
    help="A research setting of the drape (repeatable; NAME a DrapeParams field, e.g. "
    "contact_weight=30 or max_settle_steps=4500; docs/drape.md lists them).",
)
@click.option("--force", is_flag=True, help="Replace existing output files.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
def drape_cmd(
    pattern, body, out_path, vertices, edge_length, coarse_vertices, arm_placement, overrides, force, quiet, **settings
) -> None:
    """Drape PATTERN (.npz placed pattern, .json pattern spec or a library
    style name from `gst pattern list`) on a body.

    Writes the garment PLY and a statistics JSON (gates, steps, times). A
    drape that does not settle or fails a quality gate writes no PLY, only
    its statistics, and exits with status 2.
    """
    if vertices is not None:
        if click.get_current_context().get_parameter_source("edge_length") is not click.core.ParameterSource.DEFAULT:
            raise BadParameterError("--vertices and --edge-length exclude each other")
        if vertices < 50:
            raise BadParameterError(f"--vertices must be >= 50, got {vertices}")
    check_edge_length(edge_length)
    if coarse_vertices < 0:
        raise BadParameterError(f"--coarse-vertices must be >= 0, got {coarse_vertices}")
    research = _research_settings(overrides)
    research.setdefault("coarse_start", coarse_vertices > 0)
    prm = settings_from_options(DrapeParams, settings, **research)

    def progress(phase, step, info):
        if not quiet:
            click.echo(f"{phase} step {step}: " + ", ".join(f"{k} {v:.4g}" for k, v in info.items()), err=True)

    stats = drape_files(
        pattern,
        body,
        out_path,
        stats_path=os.path.splitext(out_path)[0] + ".json",
        params=prm,
        edge_length_m=edge_length,
        coarse_vertices=coarse_vertices,
        vertices=vertices,
        arm_placement=arm_placement,
        overwrite=force,
        progress=progress,
    )
    click.echo(json.dumps(_summary(out_path, stats), sort_keys=True))


def _research_settings(items) -> dict:
    """``--set NAME=VALUE`` items as {name: value}, each value of its
    DrapeParams field's type (the range is checked by DrapeParams)."""
    kinds = {f.name: kind for f, _, kind in settings_of(DrapeParams)}
    public = {f.name for f, _, _ in public_settings(DrapeParams)}
    out: dict = {}
    for item in items:
        name, sep, value = (x.strip() for x in item.partition("="))
        if not sep or not name or not value:
            raise BadParameterError(f"--set {item!r}: expected NAME=VALUE")
        if name in public:
            raise BadParameterError(f"--set {item!r}: {name} has its own option, --{name.replace('_', '-')}")
        if name not in kinds:
            raise BadParameterError(
                f"--set {item!r}: unknown drape setting {name!r}; valid: " + ", ".join(sorted(set(kinds) - public))
            )
        if name in out:
            raise BadParameterError(f"--set {item!r}: {name} is given twice")
        out[name] = _typed(item, name, value, kinds[name])
    return out


def _typed(item: str, name: str, value: str, kind: type):
    """``value`` as a ``kind`` (bool, int, float or str)."""
    try:
        if kind is bool:
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError(value)
            return value.lower() in ("true", "1")
        return kind(value)
    except ValueError:
        expected = {bool: "true or false", int: "an integer", float: "a number"}.get(kind, "a " + kind.__name__)
        raise BadParameterError(f"--set {item!r}: {name} must be {expected}") from None


def _summary(out_path, stats) -> dict:
    """The one-line JSON summary of a drape's statistics."""
    g = stats["gates"]
    return {
        "out": out_path,
        "vertices": stats["vertices"],
        "status": stats["status"],
        "seam_gap_before_weld_mm": round(g["seam_gap_before_weld_m"] * 1000, 4),
        "penetration_max_mm": round(g["penetration_max_m"] * 1000, 4),
        "self_intersecting_faces": g["self_intersecting_faces"],
        "untangles": len(stats["untangles"]),
        "settle_steps": stats["settle_steps"],
        "settled_by": stats["settled_by"],
        "thickness_mm": round(stats["thickness_m"] * 1000, 4),
        "strain_limit_passes": stats["strain_limit_passes"],
        "stretch_max": round(g["stretch_max"], 4),
        "stretch_p99": round(g["stretch_p99"], 4),
        "coarse_vertices": [] if not stats.get("coarse") else _coarse_chain(stats["coarse"]),
        "seconds": stats["seconds"]["total"],
    }


def _coarse_chain(c):
    out = []
    while c:
        out.append(c["vertices"])
        c = c.get("coarse")
    return out


COMMANDS = [drape_cmd]
