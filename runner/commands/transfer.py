"""``gst transfer MODEL GARMENT ...``: transfer a standard garment to the target body."""

from __future__ import annotations

import json

import click
import numpy as np

from gst_filters.errors import BadFileError, BadMeshError, BadParameterError
from gst_filters.geometry.colormap import quality_to_rgba
from gst_filters.geometry.fit_metrics import SurfaceQuery, inside_counts
from gst_filters.io.any_body_file import load_any_model
from gst_filters.io.body_fit import closed_scan, fit_scan_arrays
from gst_filters.io.mesh import read_mesh, write_mesh
from gst_filters.rest_lengths import default_iterations, on_result
from gst_filters.transfer.any_body import AnyBodyModel
from gst_filters.transfer.garment import GarmentTransfer, result_fields
from gst_filters.transfer.mannequin import to_standard_body
from gst_filters.transfer.params import TransferParams
from gst_filters.transfer.penetration import resolve_penetration
from runner.options import check_output, settings_from_options, settings_options


@click.command("transfer")
@click.argument("model", type=click.Path(dir_okay=False))
@click.argument("garment", type=click.Path(dir_okay=False))
@click.option(
    "--standard-body",
    required=True,
    type=click.Path(dir_okay=False),
    help="The standard body the model was learned on (a mesh file).",
)
@click.option(
    "--target-body",
    required=True,
    type=click.Path(dir_okay=False),
    help="The target body the model was learned on (a mesh file); with a model for any body, any body: "
    "one of the standard body's topology, or a scan (fitted on the way, collisions against the scan too).",
)
@click.option(
    "--garment-body",
    type=click.Path(dir_okay=False),
    default=None,
    help="The body GARMENT was designed on, where that is not the standard body (a designer's own mannequin: "
    "the standard body's topology, or a scan, fitted on the way); needs a model for any body.  The garment is "
    "first brought onto the standard body: the garment the model would carry to exactly this one.",
)
@click.option(
    "-o", "--output", "output", required=True, type=click.Path(dir_okay=False), help="The transferred garment (.ply)."
)
@settings_options(TransferParams, flags={"resolve_collisions": ("--no-collisions", "Skip the penetration resolution.")})
@click.option(
    "--rest-lengths",
    type=click.IntRange(min=0),
    default=None,
    help="After the transfer, this many steps back to the garment's own lengths on the target body "
    "(the Restore Rest Lengths filter: its hem rides up on a taller body, as a re-drape's); 0: none; "
    "default: 100 with a model for any body, 0 with a per-pair model.",
)
@click.option("--force", is_flag=True, help="Replace an existing output file.")
def transfer_cmd(model, garment, standard_body, target_body, garment_body, output, force, rest_lengths, **options):
    """Transfer GARMENT (a mesh on the standard body) to the target body with MODEL.

    Writes a binary PLY whose vertex quality is the fold curvature r (Eq. 15)
    and whose custom attributes are fold_curvature, fold_curvature_diff,
    displacement and body_signed_distance; prints its numbers as JSON.
    """
    params = settings_from_options(TransferParams, options)
    inputs = [model, garment, standard_body, target_body] + ([garment_body] if garment_body is not None else [])
    check_output(output, force, inputs=inputs)  # (the empty name too)
    if not output.lower().endswith(".ply"):
        raise BadFileError(f"{output}: the output must be a .ply file")
    m = load_any_model(model) if params.needs_model else None
    Vs, Fs = read_mesh(standard_body)
    Vt, Ft = read_mesh(target_body)
    if isinstance(m, AnyBodyModel):
        m.check_standard(Vs, Fs)
    elif m is not None:
        m.check_bodies(Vs, Fs, Vt, Ft)
    Vg, Fg = read_mesh(garment)
    design, carried, mannequin = Vg, None, None  # the garment as designed; where it was on another body
    if garment_body is not None:
        mannequin, design = _garment_body(m, Vs, Fs, garment_body, Vg)
    try:
        if mannequin is not None:
            Vg, rep = to_standard_body(m, Vs, Fs, mannequin, design, Fg, params=params)
            click.echo(
                f"{garment}: designed on {garment_body}: brought onto the standard body in {rep['steps']} "
                f"step(s); the model carries it back to within {rep['residual_mean_mm']:.2f} mm mean, "
                f"{rep['residual_p95_mm']:.2f} mm p95 of the design",
                err=True,
            )
            carried = {"path": garment_body, **rep}
        gt = GarmentTransfer(Vs, Fs, Vg, Fg)
        if m is not None:  # (loaded only where the mode needs a model)
            gt.check_coverage(m)
    except BadMeshError as exc:  # the kernel names it "garment": the user knows it by its file
        raise BadMeshError(f"{garment}: {str(exc).removeprefix('garment: ')}") from None
    scan = None  # (a raw scan as the target: fitted once the garment is known to be good)
    if isinstance(m, AnyBodyModel) and (Vt.shape != Vs.shape or not np.array_equal(Ft, Fs)):
        Vt, scan = _fit_target(Vt, Ft, target_body, params.resolve_collisions)
    res = gt.to_body(Vt, model=m, params=params)
    steps = default_iterations(m) if rest_lengths is None else rest_lengths
    if steps:  # (back to the lengths of the garment as designed)
        on_result(res, design, Fg, Vt, Fs, iterations=steps, clearance=params.clearance, neighbours=gt.neighbours)
    if scan is not None:
        _push_out_of_scan(res, Fg, scan, gt, params)
    if carried is not None:
        res.stats["garment_body"] = carried
    fields = result_fields(design, Fg, res)
    r = fields["fold_curvature"]
    write_mesh(output, res.V, Fg, quality=r, colors=quality_to_rgba(r, (-1.0, 1.0)), attributes=fields, overwrite=force)
    out = {
        "output": output,
        "mode": params.mode,
        "r_ab": float(fields["fold_curvature_diff"].mean()),
        "mean_displacement": float(fields["displacement"].mean()),
        **res.stats,
        "seconds": {k: round(v, 4) for k, v in res.timings.items()},
    }
    if res.beta is not None:
        out["beta"] = [float(b) for b in res.beta]
    click.echo(
        f"{output}: {Vg.shape[0]} vertices transferred ({params.mode}), r_AB {out['r_ab']:.4f}, "
        f"{res.stats.get('inside_1mm', 'n/a')} vertices more than 1 mm inside the body"
    )
    click.echo(json.dumps(out, sort_keys=True))


def _garment_body(m, Vs, Fs, garment_body: str, Vg):
    """``(body, garment)``: the body the garment was designed on, on the
    standard body's topology (a scan fitted, the garment then taken into
    the fitted body's frame by the scan's own normalisation: metres, z up,
    feet on z = 0)."""
    if not isinstance(m, AnyBodyModel):
        raise BadParameterError(
            "--garment-body: a garment designed on another body needs a model for any body (gst learn --any-body)"
        )
    Vm, Fm = read_mesh(garment_body)
    if Vm.shape == Vs.shape and np.array_equal(Fm, Fs):
        return Vm, Vg
    Vm, fit = _fitted_scan(Vm, Fm, garment_body, "the garment goes into the fitted body's frame")
    A = np.asarray(fit["scan"]["transform"], dtype=np.float64)
    return Vm, Vg @ A[:3, :3].T + A[:3, 3]


def _fitted_scan(V, F, path: str, frame: str):
    """``(fitted body, fit report)`` of a body on another topology (a scan),
    its fit error said on stderr with ``frame`` (where the garment is)."""
    V_fit, _, _, rep = fit_scan_arrays(V, F, what=path)
    e = rep["fit_error"]["scan_to_body"]
    click.echo(
        f"{path}: not on the standard body's topology: fitted as a scan (scan -> body mean "
        f"{e['mean_mm']:.2f} mm, p95 {e['p95_mm']:.2f} mm); {frame}",
        err=True,
    )
    return V_fit, rep


def _fit_target(V, F, path: str, collisions: bool):
    """A target body on another topology (a scan), fitted on the way: the
    fitted body and, for the collision step, the scan itself with its holes
    closed (None where it cannot be closed, or without collisions)."""
    V_fit, _ = _fitted_scan(V, F, path, "the garment is in the fitted body's frame (metres, z up, feet on z = 0)")
    if not collisions:
        return V_fit, None
    Vc, Fc, info = closed_scan(V, F, what=path)
    if Vc is None:
        click.echo(
            f"{path}: its holes do not close into one surface: collisions against the fitted body only", err=True
        )
        return V_fit, None
    return V_fit, (Vc, Fc, info)


def _push_out_of_scan(res, Fg, scan, gt, params) -> None:
    """The collision step against the scan itself, after the fitted body's."""
    Vc, Fc, info = scan
    q = SurfaceQuery(Vc, Fc, what="scan")
    V, sd, moved = resolve_penetration(res.V, Fg, q, clearance=params.clearance, neighbours=gt.neighbours)
    res.V, res.signed_distance = V, sd
    res.stats.update({f"scan_{k}": v for k, v in inside_counts(sd).items()})
    res.stats["collision_against"] = f"the fitted body, then the scan ({info['holes']} holes closed)"
    res.stats["scan_moved"] = int(moved.get("moved", 0))


COMMANDS = [transfer_cmd]
