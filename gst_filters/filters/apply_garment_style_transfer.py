"""Filter: transfer a standard garment to the target body (METHOD.md step 4)."""

from __future__ import annotations

import numpy as np

from gst_filters.errors import BadParameterError
from gst_filters.transfer.model import MODES, load_model
from gst_filters.transfer.garment import (
    ANCHOR_LENGTH,
    CLEARANCE,
    FIELD_ANCHOR_LENGTH,
    FIELD_ANCHOR_LOOSE,
    FIELD_OFFSET_SCALE,
    FIELD_SLOPE_RIDGE,
    FIELD_MIRROR,
    FIELD_STYLE_RADIUS,
    FIELD_LOOSENESS_SCALE,
    FIELD_NEIGHBOURS,
    FIELD_TUNE,
    FIELD_STYLE_SCALE,
    GarmentTransfer,
    result_fields,
)
from gst_filters.layers import add_layer, layer_label, read_layer
from gst_filters.registry import (
    BoolParam,
    EnumParam,
    FloatParam,
    IntParam,
    MeshParam,
    OpenFileParam,
    PercentParam,
    register_filter,
)

NAME = "apply_garment_style_transfer"


@register_filter(
    name=NAME,
    display_name="Apply Garment Style Transfer",
    description=(
        "Transfers the standard garment to the target body with a learned deformation "
        "model. Each garment triangle takes the transform of its nearest standard-body "
        "triangle (pass 2); the vertices are the sparse least-squares fit of those "
        "transforms (factorised once per garment), translation pinned per connected "
        "component by the body displacement; then the garment is pushed out of the target "
        "body to Clearance, keeping folds. Mode says what is applied: 'mean' (the model's "
        "mean deformation), 'predicted' (mean + components with coefficients predicted from "
        "the garment's looseness), 'body' (the body's own per-triangle transform; no model "
        "needed), 'identity' (a solver check), 'field' (a documented variant beside the paper's: "
        "the garment's own shape, moved by the learned displacement field of the training "
        "garments, low-passed over FieldAnchorLength (FieldAnchorLengthLoose for a loose garment, or with FieldTuneAnchor the length the model's tuning table gives for the garment's likest styles), the training cloth weighted by how alike its offset from "
        "the skin is over FieldOffsetScale, fitted locally linear with FieldSlopeRidge > 0, styles like the garment around each vertex (over FieldStyleRadius) weighted up by FieldStyleScale and by their likeness in looseness with FieldLoosenessScale, the training cloth's mirror images added with FieldMirror where both bodies are mirror-symmetric; closer to a re-drape on the sample dataset). Adds the layer '<garment>_transferred' with "
        "vertex quality = fold curvature r (Eq. 15, red -1 to blue 1) and attributes "
        "'fold_curvature', 'fold_curvature_diff', 'displacement', 'body_signed_distance'. "
        "The bodies must be those the model was learned on."
    ),
    params=[
        OpenFileParam("model_file", "ModelFile", "",
                      "Deformation model (.npz) from 'Learn Deformation Model'; required for "
                      "modes mean, predicted and field.", extensions=(".npz",)),
        MeshParam("standard_body", "StandardBody", 0, "The standard body (layer 0)."),
        MeshParam("target_body", "TargetBody", 1, "The target body (layer 1)."),
        MeshParam("garment", "Garment", 2, "The garment on the standard body (layer 2)."),
        EnumParam("mode", "Mode", "mean", "What is applied to the garment.", values=MODES),
        BoolParam("resolve_collisions", "ResolveCollisions", True,
                  "Push the result out of the target body."),
        PercentParam("clearance", "Clearance", CLEARANCE,
                     "Gap kept between garment and target body (absolute, metres, or % of the "
                     "target body's bbox diagonal).", reference="target_body"),
        FloatParam("anchor_length", "AnchorLength", ANCHOR_LENGTH,
                   "Length (metres) above which the body displacement corrects drift.",
                   min=1e-3, max=1e3),
        FloatParam("field_anchor_length", "FieldAnchorLength", FIELD_ANCHOR_LENGTH,
                   "Mode field: length (metres) above which the garment follows the learned "
                   "displacement field; shorter detail (its own folds) is kept. For a tight garment "
                   "(median offset from the skin 1 cm or less).",
                   min=1e-3, max=1.0),
        FloatParam("field_anchor_loose", "FieldAnchorLengthLoose", FIELD_ANCHOR_LOOSE,
                   "Mode field: the same length for a loose garment (median offset from the skin 3 cm or "
                   "more; linear between), so a skirt keeps its folds (0: FieldAnchorLength for every "
                   "garment).", min=0.0, max=1.0),
        FloatParam("field_offset_scale", "FieldOffsetScale", FIELD_OFFSET_SCALE,
                   "Mode field: width (metres) of the field's kernel in the cloth's offset from the skin: "
                   "training cloth that hangs as far off the standard body as the garment's counts as near "
                   "(0: nearness in space alone).", min=0.0, max=1.0),
        FloatParam("field_slope_ridge", "FieldSlopeRidge", FIELD_SLOPE_RIDGE,
                   "Mode field: ridge on the slopes of the field's local-linear fit, in units of its kernel "
                   "width: the training cloth's displacement is fitted as an affine function of place (and "
                   "offset) around each vertex, which follows the trend where the samples lie to one side "
                   "(0: no slope term, the kernel mean; large: the kernel mean too).", min=0.0, max=1e6),
        FloatParam("field_style_scale", "FieldStyleScale", FIELD_STYLE_SCALE,
                   "Mode field: scale of the training styles' likeness to the garment: a style whose cloth "
                   "misses the garment's by D (the mean capped squared distance, in units of the field's kernel "
                   "width, from the garment to the style's nearest cloth in place and offset, 0 to 1) weighs "
                   "exp(-(D - D_min) / FieldStyleScale) (0: every style alike).",
                   min=0.0, max=1e6),
        FloatParam("field_style_radius", "FieldStyleRadius", FIELD_STYLE_RADIUS,
                   "Mode field: radius (metres) over the garment of that likeness, measured around each vertex "
                   "(a romper's legs like the other jumpsuit, its top like the T-shirts; 0: one likeness per "
                   "style for the whole garment).", min=0.0, max=1e3),
        FloatParam("field_looseness_scale", "FieldLoosenessScale", FIELD_LOOSENESS_SCALE,
                   "Mode field: scale of a second likeness of the training styles to the garment, by looseness "
                   "(the cloth's mean distance off the body per height band, in units of the styles' spread there): "
                   "a style that differs by d has its weights times exp(-d^2 / (2 FieldLoosenessScale^2)), which "
                   "tells a loose dress from a fitted one whose cloth lies in the same place (0: off).",
                   min=0.0, max=1e6),
        BoolParam("field_mirror", "FieldMirror", FIELD_MIRROR,
                  "Mode field: add the training cloth's mirror images (x -> -x) to the field where both bodies "
                  "are mirror-symmetric about x = 0 (mean mirrored distance 1 mm or less)."),
        BoolParam("field_tune", "FieldTuneAnchor", FIELD_TUNE,
                  "Mode field: where the model holds a tuning table (Learn Deformation Model with "
                  "TuneFieldAnchor), the loose anchor length is the one under which the garment's 3 likest "
                  "training styles came closest to the floors (2.5, 2 or 3 cm) instead of FieldAnchorLengthLoose "
                  "(and, in a table learned with TuneTightAnchor, the tight one too: 1 or 1.5 cm instead of "
                  "FieldAnchorLength)."),
        IntParam("field_neighbours", "FieldNeighbours", FIELD_NEIGHBOURS,
                 "Mode field: the nearest training samples each vertex's field is fitted from (the kernel's "
                 "neighbour count).", min=1),
    ],
)
def apply_garment_style_transfer(ms, *, model_file, standard_body, target_body, garment, mode,
                                 resolve_collisions, clearance, anchor_length, field_anchor_length, field_anchor_loose,
                                 field_offset_scale, field_slope_ridge, field_style_scale, field_style_radius,
                                 field_mirror, field_tune=FIELD_TUNE,
                                 field_looseness_scale=FIELD_LOOSENESS_SCALE,
                                 field_neighbours=FIELD_NEIGHBOURS) -> dict:
    Vs, Fs = read_layer(ms, standard_body, NAME, "standard_body")
    Vt, Ft = read_layer(ms, target_body, NAME, "target_body")
    Vg, Fg = read_layer(ms, garment, NAME, "garment")
    if Vs.shape != Vt.shape or not np.array_equal(Fs, Ft):
        raise BadParameterError(
            f"filter '{NAME}': standard body ({Vs.shape[0]} vertices, {Fs.shape[0]} faces) and "
            f"target body ({Vt.shape[0]} vertices, {Ft.shape[0]} faces) must share one topology"
        )
    model = None
    if mode in ("mean", "predicted", "field"):
        if not model_file:
            raise BadParameterError(
                f"filter '{NAME}': mode '{mode}' needs parameter 'model_file' (ModelFile)"
            )
        model = load_model(model_file)
    elif model_file:
        model = load_model(model_file)
        model.check_bodies(Vs, Fs, Vt, Ft)
    gt = GarmentTransfer(Vs, Fs, Vg, Fg, anchor_length=anchor_length)
    res = gt.to_body(Vt, model=model, mode=mode,
                     clearance=clearance if resolve_collisions else None,
                     field_anchor_length=field_anchor_length, field_anchor_loose=field_anchor_loose,
                     field_offset_scale=field_offset_scale,
                     field_slope_ridge=field_slope_ridge, field_style_scale=field_style_scale,
                     field_style_radius=field_style_radius, field_looseness_scale=field_looseness_scale,
                     field_mirror=field_mirror,
                     field_tune=field_tune, field_neighbours=field_neighbours)
    fields = result_fields(Vg, Fg, res)
    label = f"{layer_label(ms, garment)}_transferred"
    layer = add_layer(ms, res.V, Fg, label, quality=fields["fold_curvature"], attributes=fields,
                      color_range=(-1.0, 1.0))
    return {
        "layer": layer,
        "label": label,
        "mode": mode,
        "r_ab": float(fields["fold_curvature_diff"].mean()),
        "mean_displacement": float(fields["displacement"].mean()),
        "beta": None if res.beta is None else [float(b) for b in res.beta],
        "stats": res.stats,
        "timings": res.timings,
    }
