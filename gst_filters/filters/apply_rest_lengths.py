"""Filter: a transferred garment brought back to its rest lengths on the target body."""

from __future__ import annotations

import numpy as np

from gst_filters.errors import BadMeshError
from gst_filters.geometry.fit_metrics import inside_counts
from gst_filters.layers import add_layer, layer_label, read_layer
from gst_filters.registry import FloatParam, IntParam, MeshParam, register_filter
from gst_filters.rest_lengths import REST_ITERATIONS, REST_SMOOTH, REST_STEP, rest_lengths

NAME = "apply_rest_lengths"


@register_filter(
    name=NAME,
    display_name="Restore Rest Lengths",
    description=(
        "Brings a transferred garment back to the lengths of its rest shape (the garment on the "
        "standard body, the same topology) while it stays on the target body: Iterations global "
        "as-rigid-as-possible steps against the rest shape's triangles, each bounded by StepLength "
        "and followed by a push out of the body (the steps of the Posed Garment filter's fast "
        "quality), their correction kept at scales longer than Smooth (the transfer's folds, "
        "shorter, stay), then the collision step with Clearance. Fabric does not stretch with the body "
        "under it: on a body taller than the standard the hem rides up, on a shorter one it hangs "
        "lower, as a re-drape does. Adds a layer "
        "'<garment>_rest_lengths' whose vertex quality is the stretch against the rest shape (1: "
        "none; also the attribute 'stretch'). Returns the steps taken, the largest stretch before "
        "and after, how far the vertices moved and the inside counts."
    ),
    params=[
        MeshParam("garment", "Garment", 4, "The transferred garment (default 4: a transfer script's)."),
        MeshParam("rest", "Rest", 2, "Its rest shape: the garment on the standard body (default 2)."),
        MeshParam("body", "Body", 1, "The body it is on (default 1: the target body)."),
        IntParam(
            "iterations",
            "Iterations",
            REST_ITERATIONS,
            "Global steps (at most; they stop once the energy stalls).",
            min=1,
        ),
        FloatParam("step_length", "StepLength", REST_STEP, "The bound on each step (metres).", min=1e-4),
        FloatParam(
            "smooth",
            "Smooth",
            REST_SMOOTH,
            "The shortest scale (metres) of the correction kept; 0: all of it.",
            min=0.0,
        ),
        FloatParam("clearance", "Clearance", 0.003, "Gap (metres) kept between the garment and the body.", min=0.0),
    ],
)
def apply_rest_lengths(
    ms, *, garment: int, rest: int, body: int, iterations: int, step_length: float, smooth: float, clearance: float
) -> dict:
    Vg, Fg = read_layer(ms, garment, NAME, "garment")
    Vr, Fr = read_layer(ms, rest, NAME, "rest")
    Vb, Fb = read_layer(ms, body, NAME, "body")
    if Vg.shape != Vr.shape or not np.array_equal(Fg, Fr):
        raise BadMeshError(
            f"filter '{NAME}': the garment (layer {garment}, {len(Vg)} vertices, {len(Fg)} faces) and its rest "
            f"shape (layer {rest}, {len(Vr)} vertices, {len(Fr)} faces) must share one topology"
        )
    X, sd, info = rest_lengths(
        Vr, Fr, Vg, Vb, Fb, iterations=iterations, length=step_length, smooth=smooth, clearance=clearance
    )
    stretch = info.pop("stretch_field")
    moved = np.linalg.norm(X - Vg, axis=1)
    label = f"{layer_label(ms, garment)}_rest_lengths"
    layer = add_layer(ms, X, Fg, label, quality=stretch, attributes={"stretch": stretch})
    return {
        **info,
        "moved_mean_mm": float(moved.mean() * 1000.0),
        "moved_max_mm": float(moved.max() * 1000.0),
        **inside_counts(sd),
        "min_signed_distance": float(sd.min()),
        "layer": layer,
        "label": label,
    }
