"""Filter: triangulate a sewing pattern and place it around a body layer."""

from __future__ import annotations

import numpy as np

from gst_filters.io.pattern_files import resolve_pattern
from gst_filters.layers import add_layer, layer_label, read_layer
from gst_filters.patterns import place_pattern
from gst_filters.registry import EnumParam, FloatParam, MeshParam, StringParam, register_filter


@register_filter(
    name="generate_placed_pattern",
    display_name="Placed Sewing Pattern",
    description=(
        "Triangulates a sewing pattern (a library style such as 'tshirt_classic', "
        "or the path of a pattern spec .json) at a target edge length, with both "
        "edges of every seam given the same number of vertices, and wraps its panels "
        "around the body layer at their clearance (no vertex inside the body, normals "
        "pointing away from it). Adds the unsewn panels as a new layer; the vertex "
        "quality and the custom attribute 'panel' hold each vertex's panel index."
    ),
    params=[
        StringParam(
            "pattern",
            "Pattern",
            "tshirt_classic",
            "A library style name (gst pattern list) or a pattern spec .json path.",
        ),
        MeshParam("body", "Body", 0, "Body layer to place the panels around (default 0)."),
        FloatParam("edge_length", "EdgeLength", 0.015, "Target triangle edge length in metres.", min=0.002, max=0.1),
        EnumParam(
            "arm_placement",
            "ArmPlacement",
            "axis",
            "Sleeves placed as a tube round a line fitted to the arm (axis), or each ring round the "
            "arm's own centre at its height (centreline).",
            values=("axis", "centreline"),
        ),
        StringParam("label", "Label", "", "Layer name (default: the pattern name)."),
    ],
)
def generate_placed_pattern(ms, *, pattern: str, body: int, edge_length: float, arm_placement: str, label: str) -> dict:
    V, F = read_layer(ms, body, "generate_placed_pattern", "body")
    pat = resolve_pattern(pattern)
    pp = place_pattern(pat, V, F, edge_length_m=edge_length, what=layer_label(ms, body), arm_placement=arm_placement)
    q = pp.panel.astype(np.float64)
    layer = add_layer(ms, pp.placed, pp.faces, label or pat.name, quality=q, attributes={"panel": q})
    qa = pp.meta["quality"]["all"]
    return {
        "layer": int(layer),
        "vertex_count": int(len(pp.placed)),
        "face_count": int(len(pp.faces)),
        "panel_count": len(pp.panel_names),
        "seam_pair_count": int(len(pp.seam_pairs)),
        "min_angle_deg": float(qa["min_angle_deg"]),
        "min_body_distance_m": float(pp.meta["placement_min_distance_m"]),
    }
