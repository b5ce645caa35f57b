"""Filter: the garment on a body, through a motion (its key poses as layers)."""

from __future__ import annotations

from gst_filters.errors import GSTError
from gst_filters.io.pose_files import load_motion, rig_for_body
from gst_filters.io.skin_weights import skin_weights_from_attributes
from gst_filters.layers import add_layer, layer_label, read_layer, vertex_attribute_names
from gst_filters.poses.cloth import vertex_stretch
from gst_filters.poses.garment import QUALITIES, PoseClothParams, garment_in_motion
from gst_filters.registry import EnumParam, MeshParam, StringParam, params_from_settings, register_filter
from gst_filters.self_intersection import self_intersecting_faces

NAME = "generate_posed_garment"


def _stored_weights(ms, garment: int, n_bones: int):
    """The Skin Weights Transfer filter's weights on the garment layer, or None."""
    names = vertex_attribute_names(ms, garment)
    if "skin_bone_0" not in names:
        return None
    m = ms.mesh(int(garment))
    attrs = {n: m.vertex_custom_scalar_attribute_array(n) for n in names if n.startswith("skin_")}
    return skin_weights_from_attributes(attrs, f"layer {garment}", n_bones=n_bones)


@register_filter(
    name=NAME,
    display_name="Posed Garment",
    description=(
        "Puts the garment layer, fitted on the body layer in the A-pose, through a motion (a name of "
        "`gst pose list` or a motion file) and adds two layers for each of the motion's key poses: the "
        "posed body and the garment (vertex quality = stretch against the garment as given; 1: none). "
        "Quality 'full' simulates the cloth through the whole motion on the moving body (the skirt "
        "swings after a hard stop, flares in a turn); 'fast' skins the garment to each key pose with "
        "the skin weights carried from the body (the Skin Weights Transfer filter's, where the garment "
        "layer has them), pushes it out of the body and settles it for SettleSteps substeps. The body "
        "must have the sample topology; its rig is the Rig file, a sample body's own or one regressed "
        "from the body family. Returns every key pose's deepest vertex inside the body, largest stretch "
        "and self-intersecting faces."
    ),
    params=[
        MeshParam("body", "Body", 1, "The body layer the garment is fitted on (default 1: the target body)."),
        MeshParam("garment", "Garment", 4, "The garment layer (default 4: a transfer script's transferred garment)."),
        StringParam(
            "motion",
            "Motion",
            "dance",
            "A motion of the library (gst pose list), a motion file (.json) or motion capture (.bvh).",
        ),
        EnumParam(
            "quality",
            "Quality",
            "fast",
            "full: the cloth simulated; fast: skinned, pushed out, settled.",
            values=QUALITIES,
        ),
        StringParam("rig", "Rig", "", "The body's rig file (.npz; empty: a sample body's own or regressed)."),
        *params_from_settings(PoseClothParams),
    ],
)
def generate_posed_garment(ms, *, body: int, garment: int, motion: str, quality: str, rig: str, **settings) -> dict:
    Vb, Fb = read_layer(ms, body, NAME, "body")
    Vg, Fg = read_layer(ms, garment, NAME, "garment")
    info: dict = {}
    try:
        r = rig_for_body(Vb, Fb, f"layer {body}", rig or None, info)
        mo = load_motion(motion, rig=r, body=Vb)
    except GSTError as exc:
        raise type(exc)(f"filter '{NAME}': {exc}") from None
    sw = _stored_weights(ms, garment, r.n_bones)
    gm = garment_in_motion(
        Vg,
        Fg,
        Vb,
        Fb,
        r,
        mo,
        quality,
        PoseClothParams(**settings),
        weights=sw,
        self_intersections=self_intersecting_faces,
    )
    fr = gm.frames
    label = layer_label(ms, garment)
    layers = {}
    for name, k in sorted(fr.key.items(), key=lambda kv: (kv[1], kv[0])):
        add_layer(ms, fr.body[k], Fb, f"{name}_body")
        q = vertex_stretch(gm.cloth, fr.V[k])
        layers[name] = add_layer(ms, fr.V[k], Fg, f"{label}_{name}", quality=q, color_range=(1.0, 1.1))
    return {
        "motion": mo.name,
        "quality": quality,
        "rig": info.get("rig"),
        "weights": "layer" if sw is not None else "transferred",
        "key_pose_layers": {k: int(v) for k, v in layers.items()},
        "key_poses": {name: fr.gates[k] for name, k in fr.key.items()},
        **{k: v for k, v in fr.stats.items() if k not in ("params", "key_poses")},
    }
