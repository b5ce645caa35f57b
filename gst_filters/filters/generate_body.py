"""Filter: load a body (sample name or mesh file) into a new layer."""

from __future__ import annotations

import os

from gst_filters.bodies.measure import measure_body
from gst_filters.io.bodies import load_body
from gst_filters.layers import add_layer
from gst_filters.registry import StringParam, register_filter


@register_filter(
    name="generate_body",
    display_name="Body",
    description=(
        "Adds a human body as a new layer: one of the baked sample bodies "
        "('banana' standard, 'pear', 'apple'; A-pose, one shared topology of "
        "26,692 triangles, made with the Anny body model) or a body mesh file "
        "(OBJ, PLY, ...). Bodies are in metres, z up, feet on z = 0, facing -y; "
        "the mesh must be one closed two-manifold component. Returns the body's "
        "height, bust, waist and hip in cm (convex-hull girths of the torso "
        "slice at landmark heights)."
    ),
    params=[
        StringParam(
            "body",
            "Body",
            "banana",
            "A sample body name (banana, pear, apple) or the path of a body mesh file.",
        ),
        StringParam("label", "Label", "", "Layer name (default: the body name or file name)."),
    ],
)
def generate_body(ms, *, body: str, label: str) -> dict:
    V, F = load_body(body)
    meas = measure_body(V, F, what=body)
    layer = add_layer(ms, V, F, label or os.path.basename(body))
    return {
        "layer": int(layer),
        "vertex_count": int(V.shape[0]),
        "face_count": int(F.shape[0]),
        **{k: float(v) for k, v in meas.items()},
    }
