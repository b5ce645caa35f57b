"""Filter: transfer a standard garment to the target body (METHOD.md step 4)."""

from __future__ import annotations

import numpy as np

from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.io.any_body_file import load_any_model
from gst_filters.layers import add_layer, layer_label, read_layer
from gst_filters.registry import IntParam, MeshParam, OpenFileParam, params_from_settings, register_filter
from gst_filters.rest_lengths import default_iterations, on_result
from gst_filters.transfer.any_body import AnyBodyModel
from gst_filters.transfer.garment import GarmentTransfer, result_fields
from gst_filters.transfer.mannequin import to_standard_body
from gst_filters.transfer.params import TransferParams

NAME = "apply_garment_style_transfer"


@register_filter(
    name=NAME,
    display_name="Apply Garment Style Transfer",
    description=(
        "Transfers the standard garment to the target body with a learned deformation model. "
        "Mode 'field' (the default, the closest to a re-drape): the garment keeps its own shape and folds "
        "and moves as the training garments' cloth moved at the same place (the learned displacement "
        "field), followed above FieldAnchorLength (FieldAnchorLengthLoose for a loose garment, by default "
        "the length the model's tuning table gives for it). Mode 'mean', the paper's method: each garment "
        "triangle takes the model's mean transform of its nearest standard-body triangle and the vertices "
        "are the least-squares fit of those transforms. Then the garment is pushed out of the target body "
        "to Clearance, keeping its folds. Adds the layer '<garment>_transferred' with vertex quality = "
        "fold curvature r (Eq. 15, red -1 to blue 1) and the attributes 'fold_curvature', "
        "'fold_curvature_diff', 'displacement', 'body_signed_distance'. The bodies must be those the "
        "model was learned on; a model for any body (gst learn --any-body) takes any target body of the "
        "standard body's topology (mode field), and its transfer is then brought back to the garment's own "
        "lengths on the target body (RestLengths; the Restore Rest Lengths filter)."
    ),
    params=[
        OpenFileParam(
            "model_file",
            "ModelFile",
            "",
            "Deformation model (.npz) from 'Learn Deformation Model', or a model for any body; required for modes "
            "field, mean and predicted.",
            extensions=(".npz",),
        ),
        MeshParam("standard_body", "StandardBody", 0, "The standard body (layer 0)."),
        MeshParam("target_body", "TargetBody", 1, "The target body (layer 1)."),
        MeshParam("garment", "Garment", 2, "The garment on the standard body (layer 2)."),
        *params_from_settings(TransferParams),
        IntParam(
            "rest_lengths",
            "RestLengths",
            -1,
            "After the transfer, steps back to the garment's own lengths on the target body (the Restore Rest "
            "Lengths filter's); 0: none; -1: 100 with a model for any body, 0 with a per-pair model",
            min=-1,
        ),
        IntParam(
            "garment_body",
            "GarmentBody",
            -1,
            "The layer of the body the garment was designed on, where that is not the standard body (a "
            "designer's own mannequin, the standard body's topology; a model for any body): the garment is "
            "first brought onto the standard body, as the garment the model would carry to exactly this one; "
            "-1: the garment is on the standard body",
            min=-1,
        ),
    ],
)
def apply_garment_style_transfer(
    ms, *, model_file, standard_body, target_body, garment, rest_lengths: int = -1, garment_body: int = -1, **settings
) -> dict:
    params = TransferParams(**settings)
    Vs, Fs = read_layer(ms, standard_body, NAME, "standard_body")
    Vt, Ft = read_layer(ms, target_body, NAME, "target_body")
    Vg, Fg = read_layer(ms, garment, NAME, "garment")
    if Vs.shape != Vt.shape or not np.array_equal(Fs, Ft):
        raise BadParameterError(
            f"filter '{NAME}': standard body ({Vs.shape[0]} vertices, {Fs.shape[0]} faces) and "
            f"target body ({Vt.shape[0]} vertices, {Ft.shape[0]} faces) must share one topology"
        )
    if params.needs_model and not model_file:
        raise BadParameterError(f"filter '{NAME}': mode '{params.mode}' needs parameter 'model_file' (ModelFile)")
    model = load_any_model(model_file) if model_file else None
    if isinstance(model, AnyBodyModel):
        model.check_standard(Vs, Fs)
    elif model is not None:
        model.check_bodies(Vs, Fs, Vt, Ft)
    design, carried = Vg, None  # the garment as designed; and its report where it was on another body
    try:
        if garment_body >= 0:
            Vm, Fm = read_layer(ms, garment_body, NAME, "garment_body")
            if not isinstance(model, AnyBodyModel):
                raise BadParameterError(
                    f"filter '{NAME}': GarmentBody needs a model for any body (gst learn --any-body)"
                )
            if Vm.shape != Vs.shape or not np.array_equal(Fm, Fs):
                raise BadParameterError(
                    f"filter '{NAME}': the garment's body (layer {garment_body}) must share the standard body's "
                    "topology (fit a scan first: Fit Body to Scan)"
                )
            Vg, carried = to_standard_body(model, Vs, Fs, Vm, Vg, Fg, params=params)
        gt = GarmentTransfer(Vs, Fs, Vg, Fg)
        if model is not None and params.needs_model:
            gt.check_coverage(model)
    except BadMeshError as exc:  # the kernel names it "garment": the user knows it by its layer
        where = f"filter '{NAME}': layer {garment} ('{layer_label(ms, garment)}')"
        raise BadMeshError(f"{where}: {str(exc).removeprefix('garment: ')}") from None
    res = gt.to_body(Vt, model=model, params=params)
    steps = default_iterations(model) if rest_lengths < 0 else rest_lengths
    if steps:  # (back to the lengths of the garment as designed)
        on_result(res, design, Fg, Vt, Ft, iterations=steps, clearance=params.clearance, neighbours=gt.neighbours)
    if carried is not None:
        res.stats["garment_body"] = carried
    fields = result_fields(design, Fg, res)
    label = f"{layer_label(ms, garment)}_transferred"
    layer = add_layer(
        ms, res.V, Fg, label, quality=fields["fold_curvature"], attributes=fields, color_range=(-1.0, 1.0)
    )
    return {
        "layer": layer,
        "label": label,
        "mode": params.mode,
        "r_ab": float(fields["fold_curvature_diff"].mean()),
        "mean_displacement": float(fields["displacement"].mean()),
        "beta": None if res.beta is None else [float(b) for b in res.beta],
        "stats": res.stats,
        "timings": res.timings,
    }
