"""Filter: skinning weights carried from a rigged body to the garment on it."""

from __future__ import annotations

import os

import numpy as np

from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.io.skin_weights import load_body_rig, save_skin_weights, skin_weight_attributes
from gst_filters.layers import read_layer, set_vertex_fields
from gst_filters.poses.weights import BLEND_RADIUS, JUMP_RATIO, MAX_ANGLE_DEG, MAX_DISTANCE, transfer_skin_weights
from gst_filters.registry import (
    BoolParam,
    EnumParam,
    FloatParam,
    IntParam,
    MeshParam,
    PercentParam,
    SaveFileParam,
    StringParam,
    register_filter,
)

NAME = "compute_skin_weights_transfer"
QUALITIES = ("dominant_weight", "matched")


@register_filter(
    name=NAME,
    display_name="Skin Weights Transfer",
    description=(
        "Carries the skinning weights of a rigged body (the sample topology: a sample body's rig, "
        "or a NAME_rig.npz file) to the garment on it, so that the garment can be posed with the "
        "body. Each garment vertex takes the body's weights at its closest body point where that "
        "point is within MaxDistance and the garment's normal (either side) and the body's agree "
        "within MaxAngle; near a jump of the closest point between body parts (a skirt between the "
        "legs, under an arm) the matches within BlendRadius are refused; every other vertex is "
        "inpainted smoothly over the garment (harmonic weights, after Abdrashitov et al. 2023). "
        "Stored in place on the garment as attributes skin_bone_0.. and skin_weight_0.. (heaviest "
        "first) and skin_matched (1 matched, 0 inpainted); the vertex quality is the dominant bone's "
        "weight (1: the vertex follows one bone rigidly; low where bones blend, where a pose "
        "stretches the cloth) or the matched flag. WeightsFile also writes them as an .npz. "
        "Returns the matched fraction, the inpainted count and the garment-body distances."
    ),
    params=[
        MeshParam("body", "Body", 0, "The body layer the garment is on (default 0: the standard body)."),
        MeshParam("garment", "Garment", 2, "The garment layer (default 2)."),
        StringParam(
            "rig",
            "Rig",
            "banana",
            "The body's rig: a sample body name (the sample bodies share one topology and one set of "
            "per-vertex weights) or the path of a NAME_rig.npz file.",
        ),
        PercentParam(
            "max_distance",
            "MaxDistance",
            MAX_DISTANCE,
            "A garment vertex farther than this from the body is inpainted (absolute, metres, or % of "
            "the garment's bbox diagonal).",
            reference="garment",
        ),
        FloatParam(
            "max_angle",
            "MaxAngle",
            MAX_ANGLE_DEG,
            "Degrees: a wider angle between the garment's and the body's normals is inpainted.",
            min=0.0,
            max=90.0,
        ),
        FloatParam(
            "jump_ratio",
            "JumpRatio",
            JUMP_RATIO,
            "A garment edge whose two closest body points are this many times its length apart is a jump.",
            min=1.0,
        ),
        PercentParam(
            "blend_radius",
            "BlendRadius",
            BLEND_RADIUS,
            "The band around a jump that is inpainted (absolute, metres, or % of the garment's bbox diagonal).",
            reference="garment",
        ),
        IntParam("bones_per_vertex", "BonesPerVertex", 9, "Bones kept per garment vertex.", min=1, max=32),
        EnumParam(
            "quality",
            "Quality",
            "dominant_weight",
            "The vertex quality: the dominant bone's weight, or 1 matched / 0 inpainted.",
            values=QUALITIES,
        ),
        SaveFileParam(
            "weights_file",
            "WeightsFile",
            "",
            "Also write the weights to this .npz (empty: none).",
            extensions=(".npz",),
        ),
        BoolParam("overwrite", "Overwrite", False, "Replace an existing WeightsFile."),
    ],
)
def compute_skin_weights_transfer(
    ms,
    *,
    body: int,
    garment: int,
    rig: str,
    max_distance: float,
    max_angle: float,
    jump_ratio: float,
    blend_radius: float,
    bones_per_vertex: int,
    quality: str,
    weights_file: str,
    overwrite: bool,
) -> dict:
    if weights_file and os.path.exists(weights_file) and not overwrite:
        raise BadParameterError(f"filter '{NAME}': weights file {weights_file} exists; set 'overwrite' to replace it")
    Vb, Fb = read_layer(ms, body, NAME, "body")
    Vg, Fg = read_layer(ms, garment, NAME, "garment")
    arrays = load_body_rig(rig)
    if arrays["vertex_bone_indices"].shape[0] != Vb.shape[0]:
        raise BadMeshError(
            f"filter '{NAME}': the body layer has {Vb.shape[0]} vertices but the rig {rig!r} weights "
            f"{arrays['vertex_bone_indices'].shape[0]} (the body must have the rig's topology)"
        )
    sw = transfer_skin_weights(
        Vb,
        Fb,
        arrays["vertex_bone_indices"],
        arrays["vertex_bone_weights"],
        Vg,
        Fg,
        max_distance=max_distance,
        max_angle_deg=max_angle,
        jump_ratio=jump_ratio,
        blend_radius=blend_radius,
        k=bones_per_vertex,
    )
    attrs = skin_weight_attributes(sw)
    _, dominant = sw.dominant()
    if quality == "matched":
        q, qname = attrs.pop("skin_matched"), "skin_matched"
        attrs["skin_dominant_weight"] = dominant
    else:
        q, qname = dominant, "skin_dominant_weight"
    set_vertex_fields(ms, garment, q, qname, filter_name=NAME, attributes=attrs, color_range=(0.0, 1.0))
    if weights_file:
        save_skin_weights(weights_file, sw, arrays["bone_labels"])
    bones, _ = sw.dominant()
    labels = [str(s) for s in np.asarray(arrays["bone_labels"]).tolist()]
    counts = np.bincount(bones, minlength=len(labels))
    top = [labels[i] for i in np.argsort(-counts, kind="stable")[:5] if counts[i] > 0]
    return {**sw.stats, "dominant_bones": top, "weights_file": weights_file}
