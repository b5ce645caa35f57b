"""Filter: fold curvature r(v), Eq. (15), as vertex quality."""

from __future__ import annotations

from gst_filters.geometry.curvature import fold_curvature
from gst_filters.layers import read_layer, set_vertex_fields
from gst_filters.registry import MeshParam, register_filter


@register_filter(
    name="compute_scalar_by_fold_curvature_per_vertex",
    display_name="Fold Curvature per Vertex",
    description=(
        "Per-vertex fold curvature of the seed paper, Eq. (15): the smallest "
        "dot product between the unit normals of any two triangles around the "
        "vertex (the cosine of the sharpest fold; 1 on a flat patch). Stored in "
        "place on the layer as vertex quality and as the custom attribute "
        "'fold_curvature'; vertices coloured red (sharp fold, r = -1) to blue "
        "(flat, r = 1). Vertices with fewer than two triangles get r = 1."
    ),
    params=[
        MeshParam("mesh", "Mesh", 2, "Layer to measure (default 2: the standard garment)."),
    ],
)
def compute_scalar_by_fold_curvature_per_vertex(ms, *, mesh: int) -> dict:
    name = "compute_scalar_by_fold_curvature_per_vertex"
    V, F = read_layer(ms, mesh, name, "mesh")
    r = fold_curvature(V, F)
    set_vertex_fields(ms, mesh, r, "fold_curvature", filter_name=name, color_range=(-1.0, 1.0))
    return {
        "mean_r": float(r.mean()),
        "min_r": float(r.min()),
        "vertex_count": int(r.shape[0]),
    }
