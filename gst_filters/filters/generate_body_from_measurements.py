"""Filter: a body of the sample topology made to measurements (Anny)."""

from __future__ import annotations

from gst_filters.bodies.make import RANGES
from gst_filters.io.bodies import made_body
from gst_filters.layers import add_layer
from gst_filters.registry import FloatParam, StringParam, register_filter


def _range(k: str) -> str:
    lo, hi = RANGES[k]
    return f"{lo:g} to {hi:g} cm"


@register_filter(
    name="generate_body_from_measurements",
    display_name="Body from Measurements",
    description=(
        "Adds a body made with the Anny body model (the optional 'body' extra: torch and anny) whose height, "
        "bust, waist and hip, measured as the Body Measurements filter measures them, are the given ones "
        "within 1 cm. The body has the sample bodies' topology (13,348 vertices, A-pose, metres, z up, feet "
        "on z = 0, facing -y), so a model for any body transfers garments to it. Combinations the model "
        f"cannot make are refused (waist {_range('waist - bust')} from the bust, hip {_range('hip - bust')})."
    ),
    params=[
        FloatParam("height", "Height", 165.0, f"Standing height (cm, {_range('height')}).", min=1.0),
        FloatParam("bust", "Bust", 88.0, f"Bust girth (cm, {_range('bust')}).", min=1.0),
        FloatParam("waist", "Waist", 72.0, f"Natural-waist girth (cm, {_range('waist')}).", min=1.0),
        FloatParam("hip", "Hip", 94.0, f"Hip (seat) girth (cm, {_range('hip')}).", min=1.0),
        StringParam("label", "Label", "", "Layer name (default: body_H_B_W_P)."),
    ],
)
def generate_body_from_measurements(ms, *, height: float, bust: float, waist: float, hip: float, label: str) -> dict:
    fit, info = made_body({"height": height, "bust": bust, "waist": waist, "hip": hip})
    name = label or f"body_{height:g}_{bust:g}_{waist:g}_{hip:g}"
    layer = add_layer(ms, fit["V"], fit["F"], name)
    return {
        "layer": int(layer),
        "vertex_count": int(fit["V"].shape[0]),
        "max_error_cm": float(info["max_error_cm"]),
        **{k: float(v) for k, v in info["measurements_cm"].items()},
    }
