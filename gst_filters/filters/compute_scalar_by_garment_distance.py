"""Filter: distance of a garment to a reference garment."""

from __future__ import annotations

from gst_filters.geometry.fit_metrics import distance_summary, surface_distance, vertex_distance
from gst_filters.layers import read_layer, set_vertex_fields
from gst_filters.registry import MeshParam, register_filter

NAME = "compute_scalar_by_garment_distance"


@register_filter(
    name=NAME,
    display_name="Distance to Reference Garment",
    description=(
        "Distance of a garment to a reference garment (e.g. the transferred garment to the "
        "garment re-draped on the target body). Point-to-surface: every vertex to the "
        "nearest point of the reference surface (attribute 'surface_distance'); where both "
        "have the same vertex count (two versions of one garment), also per vertex with the "
        "same index (attribute 'vertex_distance'), which is then the vertex quality "
        "(otherwise the surface distance is). Stored in place, coloured red (0) to blue "
        "(max). Returns mean, p95 and max of each."
    ),
    params=[
        MeshParam("mesh", "Mesh", 2, "The garment to measure (e.g. the transferred garment)."),
        MeshParam("reference", "Reference", 3, "The reference garment (default 3: re-draped)."),
    ],
)
def compute_scalar_by_garment_distance(ms, *, mesh: int, reference: int) -> dict:
    V, _ = read_layer(ms, mesh, NAME, "mesh", need_faces=False)
    Vr, Fr = read_layer(ms, reference, NAME, "reference")
    sdist = surface_distance(V, Vr, Fr)
    out = distance_summary(sdist, "surface_")
    if V.shape == Vr.shape:
        vd = vertex_distance(V, Vr)
        out.update(distance_summary(vd, "vertex_"))
        set_vertex_fields(ms, mesh, vd, "vertex_distance", attributes={"surface_distance": sdist})
    else:
        set_vertex_fields(ms, mesh, sdist, "surface_distance")
    return out
