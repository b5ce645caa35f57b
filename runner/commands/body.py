"""``gst body ...``: bake the sample bodies, measure and check a body mesh."""

from __future__ import annotations

import json
import os
import time

import click

from gst_filters.bodies.measure import measure_body
from gst_filters.errors import BadFileError, BadMeshError
from gst_filters.io.bodies import (
    FAMILY_BODIES,
    SAMPLE_BODY_DIR,
    build_sample_bodies,
    load_body,
    load_body_info,
    make_body_files,
    sample_body_path,
)
from gst_filters.io.body_fit import default_report_path, fit_scan_file, write_fitted_body
from runner.options import check_output


@click.group("body")
def body_group() -> None:
    """Human bodies: sample bodies, measurements, checks."""


def _refuse_existing(folder, names) -> None:
    """An existing output file, in the command's words (the library refuses
    it too, without saying how to go on)."""
    for name in names:
        if name not in FAMILY_BODIES:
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
@click.option("--name", "names", multiple=True, help="Only these family bodies (repeatable).")
@click.option("--force", is_flag=True, help="Replace existing files.")
def build_samples_cmd(out_dir, names, force) -> None:
    """Fit the body family (banana, pear, apple and the others of `gst body
    list`) with Anny and bake them (needs the 'body' extra: torch and anny)."""
    names = tuple(names) or FAMILY_BODIES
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


@body_group.command("make")
@click.option("--height", type=float, required=True, help="Standing height (cm).")
@click.option("--bust", type=float, required=True, help="Bust girth (cm).")
@click.option("--waist", type=float, required=True, help="Natural-waist girth (cm).")
@click.option("--hip", type=float, required=True, help="Hip (seat) girth (cm).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="The body (.ply).")
@click.option("--rig", type=click.Path(dir_okay=False), default=None, help="Also write its rig (.npz) here.")
@click.option(
    "--facts",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also write its facts (.json): measurements, Anny parameters.",
)
@click.option("--force", is_flag=True, help="Replace existing files.")
def make_cmd(height, bust, waist, hip, output, rig, facts, force) -> None:
    """A body of the sample topology with these measurements, made with the
    Anny body model (needs the 'body' extra: torch and anny); each within
    1 cm as `gst body measure` measures it."""
    for path, ext in ((output, ".ply"), (rig, ".npz"), (facts, ".json")):
        if path is not None:
            check_output(path, force)
            if not path.lower().endswith(ext):
                raise BadFileError(f"{path}: must be a {ext} file")
    info = make_body_files(
        {"height": height, "bust": bust, "waist": waist, "hip": hip}, output, rig=rig, facts=facts, overwrite=force
    )
    m = info["measurements_cm"]
    click.echo(
        f"{output}: height {m['height']:.2f} bust {m['bust']:.2f} waist {m['waist']:.2f} hip {m['hip']:.2f} cm "
        f"(max error {info['max_error_cm']:.2f} cm)"
    )


@body_group.command("list")
def list_cmd() -> None:
    """The body family: every baked body a name reaches, with its measurements (cm)."""
    click.echo(f"{'name':14s} {'height':>7s} {'bust':>7s} {'waist':>7s} {'hip':>7s}  description")
    for name in FAMILY_BODIES:
        info = load_body_info(name)
        m = info["measurements_cm"]
        click.echo(
            f"{name:14s} {m['height']:7.1f} {m['bust']:7.1f} {m['waist']:7.1f} {m['hip']:7.1f}  {info['description']}"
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


def _fit_lines(rep: dict) -> list[str]:
    """What `gst body fit` prints: the scan's facts, the fit error, the span."""
    sc = rep["scan"]

    def how(detected: bool) -> str:
        return "detected" if detected else "given"

    lines = [
        f"scan: units {sc['units']} ({how(sc['units_detected'])}), up {sc['up']} ({how(sc['up_detected'])}), "
        f"facing {sc['facing']}{' (turned)' if sc['turned'] else ''}; "
        f"{sc['components_dropped']} of {sc['components']} components dropped "
        f"({100 * sc['dropped_area_share']:.2f} % of the area); {sc['holes']} holes; height {sc['height_m']:.3f} m"
    ]
    if rep["passthrough"]:
        lines.append("already on the sample topology: units, up axis and placement normalised only")
    e = rep["fit_error"]
    sb, bs = e["scan_to_body"], e["body_to_scan"]
    lines.append(
        f"fit error: scan -> body mean {sb['mean_mm']:.2f} mm, p95 {sb['p95_mm']:.2f} mm; body -> scan mean "
        f"{bs['mean_mm']:.2f} mm, p95 {bs['p95_mm']:.2f} mm ({100 * e['body_area_compared']:.1f} % of the body "
        "over the scan)"
    )
    span = rep["family_span"]
    out = [
        f"{k} {m['value']:.1f} cm ({m['family_min']:.1f}-{m['family_max']:.1f})"
        for k, m in span.items()
        if k != "inside" and m["outside_cm"] > 0
    ]
    lines.append(
        f"family of {rep['templates']} bodies: "
        + ("within its range" if span["inside"] else "outside its range: " + ", ".join(out) + " (fitted anyway)")
    )
    if "self_intersecting_faces" in rep:
        lines.append(f"self-intersecting faces: {rep['self_intersecting_faces']}")
    return lines


@body_group.command("fit")
@click.argument("scan")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="The fitted body (.ply).")
@click.option(
    "--units", type=click.Choice(["m", "cm", "mm"]), default=None, help="The scan's units [default: from its height]."
)
@click.option("--up", type=click.Choice(["z", "y"]), default=None, help="The scan's up axis [default: detected].")
@click.option(
    "--report",
    "report_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="The fit report (.json) [default: BODY.fit.json beside the body].",
)
@click.option("--force", is_flag=True, help="Replace existing files.")
def fit_cmd(scan, output, units, up, report_path, force) -> None:
    """Fit the sample topology to SCAN, a body mesh of any topology (a scan:
    holes, stray pieces, m / cm / mm, z or y up), and write it as a body of
    the family's topology (binary PLY, metres; vertex quality: distance to
    the scan, m) with its fit report (docs/bodies.md, "Fitting a scan")."""
    report_path = report_path if report_path is not None else default_report_path(output)
    if os.path.abspath(report_path) == os.path.abspath(output):
        raise BadFileError(f"{report_path}: the report and the body must be two files")
    for path, ext in ((output, ".ply"), (report_path, ".json")):
        check_output(path, force, inputs=(scan,))
        if not path.lower().endswith(ext):
            raise BadFileError(f"{path}: must be a {ext} file")
    t0 = time.perf_counter()
    V, F, distance, rep = fit_scan_file(scan, units=units, up=up)
    write_fitted_body(output, V, F, distance, rep, report_path, overwrite=force)
    for line in _fit_lines(rep):
        click.echo(line)
    click.echo(
        f"wrote {output} ({V.shape[0]} vertices, {F.shape[0]} triangles) and {report_path} in "
        f"{time.perf_counter() - t0:.1f} s"
    )


COMMANDS = [body_group]
