"""Filter: per-vertex |delta r| between two versions of a garment, Eq. (16)."""

from __future__ import annotations

from gst_filters.geometry.curvature import fold_curvature_difference
from gst_filters.layers import add_layer, layer_label, read_layer
from gst_filters.registry import MeshParam, register_filter


@register_filter(
    name="compute_scalar_by_fold_curvature_difference",
    display_name="Fold Curvature Difference",
    description=(
        "Style change between two same-topology versions of a garment, Eq. (16) "
        "of the seed paper: r_AB = mean over vertices of |r(A_i) - r(B_i)|, with "
        "r the fold curvature of Eq. (15). Adds a layer '<A>_curvature_diff' "
        "(A's geometry) whose vertex quality is |delta r| (also the custom "
        "attribute 'fold_curvature_diff'), coloured red (0) to blue (max); "
        "returns r_AB."
    ),
    params=[
        MeshParam("mesh_a", "MeshA", 2, "First version, e.g. the standard garment (layer 2)."),
        MeshParam("mesh_b", "MeshB", 4, "Second version, e.g. the transferred garment."),
    ],
)
def compute_scalar_by_fold_curvature_difference(ms, *, mesh_a: int, mesh_b: int) -> dict:
    name = "compute_scalar_by_fold_curvature_difference"
    VA, FA = read_layer(ms, mesh_a, name, "mesh_a")
    VB, FB = read_layer(ms, mesh_b, name, "mesh_b")
    delta, r_ab = fold_curvature_difference(VA, FA, VB, FB)
    label = f"{layer_label(ms, mesh_a)}_curvature_diff"
    layer = add_layer(ms, VA, FA, label, quality=delta, attributes={"fold_curvature_diff": delta})
    return {"r_ab": r_ab, "max_delta": float(delta.max()), "layer": layer, "label": label}
