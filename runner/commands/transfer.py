"""``gst transfer MODEL ...``: transfer a standard garment to the target body."""

from __future__ import annotations

import json
import os

import click

from gst_filters.errors import BadFileError


#: mode field's options: (option, the kernel's check of its value, help);
#: each is passed to ``GarmentTransfer.to_body`` under its own name, None
#: leaving the kernel's default
_FIELD_OPTIONS = (
    ("--field-anchor-length", "check_field_anchor",
     "Mode field: length (metres) above which the garment follows the learned displacement field; shorter "
     "detail, its own folds, is kept, for a tight garment (default: 0.01, chosen by the evaluation, "
     "docs/method.md)."),
    ("--field-anchor-loose", "check_field_loose",
     "Mode field: the anchor length (metres) of a loose garment (median offset from the skin 3 cm or more; "
     "linear from --field-anchor-length at 1 cm); 0: --field-anchor-length for every garment (default: 0.025, "
     "chosen by the evaluation, docs/method.md)."),
    ("--field-offset-scale", "check_field_offset",
     "Mode field: width (metres) of the field's kernel in the cloth's offset from the skin; 0: nearness in "
     "space alone (default: 0.01, chosen by the evaluation, docs/method.md)."),
    ("--field-slope-ridge", "check_field_slope",
     "Mode field: ridge on the slopes of the field's local-linear fit (in units of its kernel width); 0: no "
     "slope term, the kernel mean (default: 0.03, chosen by the evaluation, docs/method.md)."),
    ("--field-style-scale", "check_field_style",
     "Mode field: scale of the training styles' likeness to the garment: a style whose cloth misses the "
     "garment's by D (0 to 1, docs/method.md) weighs exp(-(D - D_min) / scale); 0: every style alike (default: "
     "0.04, chosen by the evaluation, docs/method.md)."),
    ("--field-style-radius", "check_field_radius",
     "Mode field: radius (metres) over the garment of that likeness, measured around each vertex; 0: one "
     "likeness per style for the whole garment (default: 0.3, chosen by the evaluation, docs/method.md)."),
    ("--field-looseness-scale", "check_field_looseness",
     "Mode field: scale of a second likeness of the training styles to the garment, by their looseness (the "
     "cloth's mean distance off the body per height band, in units of the styles' spread): a style that differs "
     "by d has its weights times exp(-d^2 / (2 scale^2)); 0: off (default: 0.5, chosen by the evaluation, "
     "docs/method.md)."),
)


def _field_options(f):
    f = click.option("--field-tune/--no-field-tune", "field_tune", default=None,
                     help="Mode field: where the model holds a tuning table (gst learn --tune), the loose anchor "
                          "length is the table's choice for the garment instead of --field-anchor-loose (and, in a "
                          "table of gst learn --tune-tight, the tight one instead of --field-anchor-length; default: "
                          "on, off where --field-anchor-loose is given; docs/method.md).")(f)
    f = click.option("--field-mirror/--no-field-mirror", "field_mirror", default=None,
                     help="Mode field: add the training cloth's mirror images (x -> -x) to the field where both "
                          "bodies are mirror-symmetric about x = 0 (default: on, docs/method.md).")(f)
    f = click.option("--field-neighbours", "field_neighbours", type=int, default=None,
                     help="Mode field: the nearest training samples each vertex's field is fitted from (the "
                          "kernel's neighbour count; 128 tied on the pear body) (default: 64, docs/method.md).")(f)
    for opt, _, text in reversed(_FIELD_OPTIONS):
        f = click.option(opt, type=float, default=None, help=text)(f)
    return f


@click.command("transfer")
@click.argument("model", type=click.Path(dir_okay=False))
@click.option("--standard-body", required=True, type=click.Path(dir_okay=False),
              help="The standard body the model was learned on.")
@click.option("--target-body", required=True, type=click.Path(dir_okay=False),
              help="The target body the model was learned on.")
@click.option("--garment", required=True, type=click.Path(dir_okay=False),
              help="The new garment on the standard body.")
@click.option("-o", "--output", "output", required=True, type=click.Path(dir_okay=False),
              help="Transferred garment (.ply).")
@click.option("--mode", type=click.Choice(["mean", "predicted", "body", "identity", "field"]),
              default="mean", show_default=True, help="What is applied to the garment.")
@click.option("--clearance", type=float, default=0.003, show_default=True,
              help="Gap kept between garment and target body (metres).")
@click.option("--no-collisions", is_flag=True, help="Skip penetration resolution.")
@click.option("--anchor-length", type=float, default=0.3, show_default=True,
              help="Length (metres) above which the body displacement corrects drift.")
@_field_options
@click.option("--force", is_flag=True, help="Overwrite an existing output file.")
def transfer_cmd(model, standard_body, target_body, garment, output, mode, clearance,
                 no_collisions, anchor_length, force, **field):
    """Transfer GARMENT from the standard body to the target body with MODEL.

    Writes a binary PLY whose vertex quality is the fold curvature r (Eq. 15)
    and whose custom attributes are fold_curvature, fold_curvature_diff,
    displacement and body_signed_distance.
    """
    from gst_filters.geometry.colormap import quality_to_rgba
    from gst_filters.transfer.model import load_model
    from gst_filters.transfer import garment as kernel
    from gst_filters.transfer.garment import GarmentTransfer, result_fields
    from gst_filters.io.mesh import read_mesh, write_mesh

    if not output.lower().endswith(".ply"):
        raise BadFileError(f"{output}: the output must be a .ply file")
    if os.path.exists(output) and not force:
        raise BadFileError(f"{output}: exists; use --force to overwrite")
    for opt, check, _ in _FIELD_OPTIONS:
        value = field[opt[2:].replace("-", "_")]
        if value is not None:
            getattr(kernel, check)(value)
    if field["field_neighbours"] is not None:
        kernel.check_field_neighbours(field["field_neighbours"])
    if field["field_anchor_loose"] is not None and field["field_tune"] is None:
        field["field_tune"] = False  # the loose anchor given is the one used
    m = load_model(model)
    Vs, Fs = read_mesh(standard_body)
    Vt, Ft = read_mesh(target_body)
    m.check_bodies(Vs, Fs, Vt, Ft)
    Vg, Fg = read_mesh(garment)
    gt = GarmentTransfer(Vs, Fs, Vg, Fg, anchor_length=anchor_length)
    res = gt.to_body(Vt, model=m, mode=mode, clearance=None if no_collisions else clearance,
                     **field)
    fields = result_fields(Vg, Fg, res)
    r = fields["fold_curvature"]
    write_mesh(output, res.V, Fg, quality=r, colors=quality_to_rgba(r, (-1.0, 1.0)),
               attributes=fields, overwrite=force)
    out = {"output": output, "mode": mode, "r_ab": float(fields["fold_curvature_diff"].mean()),
           "mean_displacement": float(fields["displacement"].mean()), **res.stats,
           "seconds": {k: round(v, 4) for k, v in res.timings.items()}}
    if res.beta is not None:
        out["beta"] = [float(b) for b in res.beta]
    click.echo(f"{output}: {Vg.shape[0]} vertices transferred ({mode}), r_AB {out['r_ab']:.4f}, "
               f"{res.stats.get('inside_1mm', 'n/a')} vertices more than 1 mm inside the body")
    click.echo(json.dumps(out, sort_keys=True))


COMMANDS = [transfer_cmd]
