"""``gst body ...``: bake the sample bodies, measure and check a body mesh."""

from __future__ import annotations

import json
import os

import click

from gst_filters.bodies.measure import measure_body
from gst_filters.errors import BadMeshError
from gst_filters.io.bodies import SAMPLE_BODIES, SAMPLE_BODY_DIR, build_sample_bodies, load_body, sample_body_path
from runner.options import check_output


@click.group("body")
def body_group() -> None:
    """Human bodies: sample bodies, measurements, checks."""


def _refuse_existing(folder, names) -> None:
    """An existing output file, in the command's words (the library refuses
    it too, without saying how to go on)."""
    for name in names:
        if name not in SAMPLE_BODIES:
            continue  # the library names the unknown preset
        for kind in ("ply", "npz", "json"):
            path = os.path.join(folder, sample_body_path(name, kind).name)
            if os.path.lexists(path):
                check_output(path, force=False)


@body_group.command("build-samples")
@click.option(
    "-o",
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Output folder (default: sample_projects/bodies of the checkout).",
)
@click.option("--name", "names", multiple=True, help="Only these presets (repeatable).")
@click.option("--force", is_flag=True, help="Replace existing files.")
def build_samples_cmd(out_dir, names, force) -> None:
    """Fit the banana, pear and apple bodies with Anny and bake them (needs the
    'body' extra: torch and anny)."""
    names = tuple(names) or SAMPLE_BODIES
    if not force:
        _refuse_existing(out_dir if out_dir is not None else SAMPLE_BODY_DIR, names)
    facts = build_sample_bodies(out_dir, names=names, overwrite=force)
    for name, info in facts.items():
        m = info["measurements_cm"]
        click.echo(
            f"{name}: {info['topology']['faces']} triangles, height {m['height']:.2f} "
            f"bust {m['bust']:.2f} waist {m['waist']:.2f} hip {m['hip']:.2f} cm "
            f"(max error {info['max_error_cm']:.3f} cm)"
        )


@body_group.command("measure")
@click.argument("body")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def measure_cmd(body, as_json) -> None:
    """Height, bust, waist, hip (cm) of BODY (a sample name or a mesh file)."""
    V, F = load_body(body)
    m = measure_body(V, F, what=body)
    if as_json:
        click.echo(json.dumps(m, indent=2, sort_keys=True))
    else:
        for k in ("height", "bust", "waist", "hip"):
            extra = f"  (at {m[k + '_z']:.1f} cm)" if k != "height" else ""
            click.echo(f"{k:6s} {m[k]:7.2f} cm{extra}")


@body_group.command("check")
@click.argument("body")
def check_cmd(body) -> None:
    """Topology of BODY: components, closed, two-manifold, oriented (exit 2 if
    it cannot serve as a body)."""
    rep: dict = {}
    load_body(body, require_closed=False, report=rep)
    for k in (
        "vertices",
        "faces",
        "components",
        "boundary_edges",
        "non_manifold_edges",
        "non_manifold_vertices",
        "closed",
        "two_manifold",
        "oriented",
    ):
        click.echo(f"{k:22s} {rep[k]}")
    if rep["problems"]:
        raise BadMeshError(f"{body}: body is not usable: " + "; ".join(rep["problems"]))


COMMANDS = [body_group]
