"""``gst transfer MODEL GARMENT ...``: transfer a standard garment to the target body."""

from __future__ import annotations

import json

import click

from gst_filters.errors import BadFileError, BadMeshError
from gst_filters.geometry.colormap import quality_to_rgba
from gst_filters.io.any_body_file import load_any_model
from gst_filters.io.mesh import read_mesh, write_mesh
from gst_filters.transfer.any_body import AnyBodyModel
from gst_filters.transfer.garment import GarmentTransfer, result_fields
from gst_filters.transfer.params import TransferParams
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
    help="The target body the model was learned on (a mesh file); with a model for any body, any body "
    "of the standard body's topology.",
)
@click.option(
    "-o", "--output", "output", required=True, type=click.Path(dir_okay=False), help="The transferred garment (.ply)."
)
@settings_options(TransferParams, flags={"resolve_collisions": ("--no-collisions", "Skip the penetration resolution.")})
@click.option("--force", is_flag=True, help="Replace an existing output file.")
def transfer_cmd(model, garment, standard_body, target_body, output, force, **options):
    """Transfer GARMENT (a mesh on the standard body) to the target body with MODEL.

    Writes a binary PLY whose vertex quality is the fold curvature r (Eq. 15)
    and whose custom attributes are fold_curvature, fold_curvature_diff,
    displacement and body_signed_distance; prints its numbers as JSON.
    """
    params = settings_from_options(TransferParams, options)
    check_output(output, force, inputs=[model, garment, standard_body, target_body])  # (the empty name too)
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
    try:
        gt = GarmentTransfer(Vs, Fs, Vg, Fg)
    except BadMeshError as exc:  # the kernel names it "garment": the user knows it by its file
        raise BadMeshError(f"{garment}: {str(exc).removeprefix('garment: ')}") from None
    res = gt.to_body(Vt, model=m, params=params)
    fields = result_fields(Vg, Fg, res)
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


COMMANDS = [transfer_cmd]
