"""``gst dataset build OUT``: drape library styles on the sample bodies into a
dataset folder (layout: docs/dataset.md)."""

from __future__ import annotations

import dataclasses

import click

from gst_filters.dataset.build import build_library_dataset
from gst_filters.drape.params import DrapeParams
from gst_filters.errors import BadFileError, BadParameterError
from gst_filters.io.atomic import OutputExistsError
from gst_filters.patterns import STYLES
from gst_filters.patterns.place import ARM_PLACEMENTS, check_arm_placement
from runner.options import check_edge_length


def _csv(value: str | None) -> list[str]:
    return [v.strip() for v in (value or "").split(",") if v.strip()]


def _drape_for(items, names) -> dict:
    """``--drape-for STYLE:NAME=VALUE`` items as {style: {name: value}}, each
    value of its DrapeParams field's type."""
    kinds = {f.name: type(getattr(DrapeParams(), f.name)) for f in dataclasses.fields(DrapeParams)}
    out: dict = {}
    for item in items:
        s, sep, rest = item.partition(":")
        name, sep2, value = rest.partition("=")
        s, name, value = s.strip(), name.strip(), value.strip()
        if not sep or not sep2 or not s or not name or not value:
            raise BadParameterError(f"--drape-for {item!r}: expected STYLE:NAME=VALUE")
        if s not in names:
            raise BadParameterError(f"--drape-for {item!r}: style {s!r} is not among the styles built")
        if name in ("perturbation", "seed"):
            raise BadParameterError(
                f"--drape-for {item!r}: the perturbed drape's {name} is the build's "
                f"(--perturbation, --seed), not a style's"
            )
        if name not in kinds:
            raise BadParameterError(
                f"--drape-for {item!r}: unknown drape parameter {name!r}; valid: {', '.join(sorted(kinds))}"
            )
        kind = kinds[name]
        try:
            if kind is bool:
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(value)
                v = value.lower() in ("true", "1")
            else:
                v = kind(value)
        except ValueError:
            raise BadParameterError(
                f"--drape-for {item!r}: {name} must be "
                + {bool: "true or false", int: "an integer", float: "a number"}.get(kind, "a " + kind.__name__)
            ) from None
        if name in out.get(s, {}):
            raise BadParameterError(f"--drape-for {item!r}: {s}:{name} is given twice")
        out.setdefault(s, {})[name] = v
    for s, over in out.items():  # a bad value before the (slow) triangulation
        try:
            DrapeParams.from_dict({**DrapeParams().to_dict(), **over})
        except BadParameterError as exc:
            raise BadParameterError(f"--drape-for: style {s!r}: {exc}") from None
    return out


def _style_names(styles: str) -> list[str]:
    """``--styles``: library styles, or ``all``."""
    names = sorted(STYLES) if styles.strip() == "all" else _csv(styles)
    if not names:
        raise BadParameterError("--styles: no style given")
    bad = [s for s in names if s not in STYLES]
    if bad:
        raise BadParameterError(
            f"--styles: unknown style(s) {', '.join(bad)}; valid: {', '.join(sorted(STYLES))} or 'all'"
        )
    if len(set(names)) != len(names):
        raise BadParameterError("--styles: a style is named twice")
    return names


def _check_numbers(vertices, edge_length, jobs, coarse_vertices) -> None:
    """``--vertices``, ``--edge-length`` (one or neither), ``--jobs``, ``--coarse-vertices``."""
    if vertices is not None and edge_length is not None:
        raise BadParameterError("--vertices and --edge-length exclude each other")
    if vertices is not None and vertices < 50:
        raise BadParameterError(f"--vertices must be >= 50, got {vertices}")
    if edge_length is not None:
        check_edge_length(edge_length)
    if jobs < 1:
        raise BadParameterError(f"--jobs must be >= 1, got {jobs}")
    if coarse_vertices is not None and coarse_vertices < 0:
        raise BadParameterError(f"--coarse-vertices must be >= 0, got {coarse_vertices}")


def _vertices_for(items, names) -> dict:
    """``--vertices-for STYLE=N`` items as {style: N}."""
    per = {}
    for item in items:
        s, sep, nv = item.partition("=")
        s = s.strip()
        try:
            nv = int(nv)
        except ValueError:
            nv = None
        if not sep or nv is None:
            raise BadParameterError(f"--vertices-for {item!r}: expected STYLE=N (N an integer)")
        if s not in names:
            raise BadParameterError(f"--vertices-for {item!r}: style {s!r} is not among the styles built")
        if nv < 50:
            raise BadParameterError(f"--vertices-for {item!r}: vertex count must be >= 50")
        per[s] = nv
    return per


def _arm_placement_for(arm_placement: str, items, names) -> dict:
    """``--arm-placement`` checked, and ``--arm-placement-for STYLE=A`` items as {style: A}."""
    check_arm_placement(arm_placement)
    arms = {}
    for item in items:
        s, sep, a = item.partition("=")
        s, a = s.strip(), a.strip()
        if not sep or a not in ARM_PLACEMENTS:
            raise BadParameterError(f"--arm-placement-for {item!r}: expected STYLE={'|'.join(ARM_PLACEMENTS)}")
        if s not in names:
            raise BadParameterError(f"--arm-placement-for {item!r}: style {s!r} is not among the styles built")
        arms[s] = a
    return arms


def _perturbed_on(perturbed_on: str | None, perturbed: bool, body_names: list[str]) -> list[str] | None:
    """``--perturbed-on``: bodies among ``--bodies``, or ``all``; None: not given."""
    if perturbed_on is None:
        return None
    if not perturbed:
        raise BadParameterError("--perturbed-on needs --perturbed")
    pert_on = list(body_names) if perturbed_on.strip() == "all" else _csv(perturbed_on)
    if not pert_on:
        raise BadParameterError("--perturbed-on: no body given")
    bad = [b for b in pert_on if b not in body_names]
    if bad:
        raise BadParameterError(
            f"--perturbed-on: body/bodies {', '.join(bad)} not among --bodies ({', '.join(body_names)})"
        )
    return pert_on


@click.group("dataset")
def dataset_group() -> None:
    """Dataset folders (docs/dataset.md)."""


@dataset_group.command("build")
@click.argument("out", type=click.Path(file_okay=False))
@click.option("--styles", default="all", show_default=True, help="Comma-separated library styles, or 'all'.")
@click.option(
    "--bodies",
    default="banana,pear,apple",
    show_default=True,
    help="Comma-separated bodies of the family (gst body list); the first is the standard body.",
)
@click.option(
    "--vertices", type=int, default=None, help="Target vertex count of every pattern (sets the edge length per style)."
)
@click.option(
    "--edge-length", type=float, default=None, help="Triangulation edge length (m) of every pattern [default: 0.015]."
)
@click.option(
    "--vertices-for",
    "vertices_for",
    multiple=True,
    metavar="STYLE=N",
    help="Target vertex count of one style (repeatable; overrides --vertices/--edge-length).",
)
@click.option(
    "--coarse-vertices",
    type=int,
    default=None,
    help="Coarse start: a style meshed with more than 3x this many vertices is draped first at about "
    "1/8 of its vertices, never fewer than this (0: off; docs/drape.md) [default: 1500].",
)
@click.option(
    "--arm-placement",
    default="axis",
    show_default=True,
    metavar="axis|centreline",
    help="Sleeves placed as a tube round a line fitted to the arm, or each ring round the arm's own "
    "centre at its height (recorded per style when not 'axis'; docs/patterns.md).",
)
@click.option(
    "--arm-placement-for",
    "arm_placement_for",
    multiple=True,
    metavar="STYLE=axis|centreline",
    help="The arm placement of one style (repeatable; overrides --arm-placement).",
)
@click.option(
    "--drape-for",
    "drape_for",
    multiple=True,
    metavar="STYLE:NAME=VALUE",
    help="A drape parameter of one style (repeatable; NAME as in DrapeParams, e.g. "
    "gown_column:cloth_friction=1; recorded per style; docs/dataset.md).",
)
@click.option(
    "--perturbed/--no-perturbed",
    default=True,
    show_default=True,
    help="Also drape each style on the standard body from a perturbed start (noise floor).",
)
@click.option(
    "--no-perturbed-for",
    "no_perturbed_for",
    multiple=True,
    metavar="STYLE",
    help="No perturbed drape of this style (repeatable; recorded as no_perturbed).",
)
@click.option(
    "--perturbed-on",
    "perturbed_on",
    default=None,
    metavar="BODIES",
    help="Comma-separated bodies that get the perturbed drape, or 'all' [default: the standard "
    "body]; on a target body it measures how far the re-drape itself moves from a perturbed "
    "start (gst evaluate's noise_floor_target row).",
)
@click.option(
    "--perturbation", type=float, default=0.002, show_default=True, help="Std. deviation (m) of the perturbed start."
)
@click.option("--seed", type=int, default=1, show_default=True, help="Seed of the perturbation.")
@click.option(
    "-j", "--jobs", type=int, default=1, show_default=True, help="Worker processes (the output does not depend on it)."
)
@click.option(
    "--dask",
    "dask_address",
    default=None,
    metavar="ADDRESS",
    help="Run the drapes on this Dask distributed scheduler instead (needs the 'dask' extra; not with "
    "--jobs > 1; workers of the same gst_filters version, no shared filesystem needed): the same bytes.",
)
@click.option("--force", is_flag=True, help="Replace an existing dataset folder OUT.")
@click.option(
    "--keep-going", is_flag=True, help="Leave styles whose drape fails out (listed under 'failed') instead of stopping."
)
@click.option(
    "--partial-styles",
    is_flag=True,
    help="With --keep-going: a style whose drape fails on bodies other than the standard body keeps its other "
    "drapes (the failures under the style's failed_bodies), for a body family a pattern does not fit everywhere.",
)
@click.option(
    "--reuse",
    type=click.Path(file_okay=False),
    multiple=True,
    metavar="DIR",
    help="Copy each drape whose inputs (body, pattern, triangulation, drape parameters) match a "
    "drape of the dataset folder DIR (OUT itself allowed; built by this version) instead of "
    "draping it again: the same bytes (a recorded failure stays the same failure). "
    "Repeatable: the first folder that has a drape gives it.",
)
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
def build_cmd(
    out,
    styles,
    bodies,
    vertices,
    edge_length,
    vertices_for,
    coarse_vertices,
    arm_placement,
    arm_placement_for,
    drape_for,
    perturbed,
    no_perturbed_for,
    perturbed_on,
    perturbation,
    seed,
    jobs,
    dask_address,
    force,
    keep_going,
    partial_styles,
    reuse,
    quiet,
) -> None:
    """Drape every style on every body and write the dataset folder OUT.

    One triangulation per style (same topology on every body). OUT is
    written under a temporary name and renamed when complete; a failing
    style stops the build (exit 2, nothing written) unless --keep-going.
    manifest.json and the meshes are the same bytes for the same options,
    whatever --jobs or --dask; wall-clock times go to OUT/times.json, with
    the drapes an hour (also on stderr at the end, unless --quiet).
    """
    names = _style_names(styles)
    body_names = _csv(bodies)
    if not body_names:
        raise BadParameterError("--bodies: no body given")
    _check_numbers(vertices, edge_length, jobs, coarse_vertices)
    if partial_styles and not keep_going:
        raise BadParameterError("--partial-styles needs --keep-going")
    if dask_address is not None and jobs > 1:
        raise BadParameterError(
            f"--dask and --jobs {jobs} exclude each other: "
            "the Dask cluster's workers run the drapes (leave --jobs at 1)"
        )
    per = _vertices_for(vertices_for, names)
    arms = _arm_placement_for(arm_placement, arm_placement_for, names)
    overrides = _drape_for(drape_for, names)
    pert_on = _perturbed_on(perturbed_on, perturbed, body_names)
    for s in no_perturbed_for:
        if s not in names:
            raise BadParameterError(f"--no-perturbed-for {s!r}: not among the styles built")
    log = (lambda msg: None) if quiet else (lambda msg: click.echo(msg, err=True))
    try:
        res = build_library_dataset(
            out,
            names,
            body_names,
            vertices=vertices,
            edge_length_m=edge_length,
            vertices_for=per,
            coarse_vertices=coarse_vertices,
            arm_placement=arm_placement,
            arm_placement_for=arms,
            drape_for=overrides,
            no_perturbed=no_perturbed_for,
            perturbed=perturbed,
            perturbation=perturbation,
            seed=seed,
            perturbed_on=pert_on,
            jobs=jobs,
            dask=dask_address,
            force=force,
            keep_going=keep_going,
            partial_styles=partial_styles,
            reuse=list(reuse) or None,
            log=log,
        )
    except OutputExistsError as exc:  # (refused before the slow triangulation)
        raise BadFileError(f"{exc.path}: exists; refusing to overwrite (use --force)") from None
    man = res["manifest"]
    click.echo(
        f"{out}: {len(man['styles'])} styles on {len(man['bodies'])} bodies"
        + (f"; failed: {', '.join(sorted(man['failed']))}" if man.get("failed") else "")
    )


COMMANDS = [dataset_group]
