"""Filter: garment-industry measurements of a body layer."""

from __future__ import annotations

from gst_filters.bodies.measure import measure_body
from gst_filters.layers import layer_label, read_layer
from gst_filters.registry import MeshParam, register_filter


@register_filter(
    name="compute_body_measurements",
    display_name="Body Measurements",
    description=(
        "Height, bust, waist and hip of a standing body layer in cm (metres, z up, "
        "facing -y). A girth is the perimeter of the convex hull of the torso's "
        "horizontal cross-section (arms dropped) at its landmark height: bust at "
        "the bust point (forward-most chest slice in 0.66-0.77 of the height), "
        "waist at the narrowest slice in 0.57-0.66, hip at the widest in "
        "0.46-0.56. The mesh is not changed."
    ),
    params=[
        MeshParam("mesh", "Mesh", 0, "Body layer to measure (default 0: the standard body)."),
    ],
)
def compute_body_measurements(ms, *, mesh: int) -> dict:
    V, F = read_layer(ms, mesh, "compute_body_measurements", "mesh")
    meas = measure_body(V, F, what=layer_label(ms, mesh))
    return {k: float(v) for k, v in meas.items()}
