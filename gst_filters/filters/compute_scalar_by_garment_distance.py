"""Filter: distance of a garment to a reference garment."""

from __future__ import annotations

from gst_filters.geometry.fit_metrics import distance_summary, surface_distance, vertex_distance
from gst_filters.layers import read_layer, set_vertex_fields
from gst_filters.registry import BoolParam, MeshParam, register_filter

NAME = "compute_scalar_by_garment_distance"


@register_filter(
    name=NAME,
    display_name="Distance to Reference Garment",
    description=(
        "Distance of a garment to a reference garment (e.g. the transferred garment to the "
        "garment re-draped on the target body). Point-to-surface: every vertex to the "
        "nearest point of the reference surface (attribute 'surface_distance'); where both "
        "have the same vertex count (two versions of one garment), also per vertex with the "
        "same index (attribute 'vertex_distance'), which is then the main distance "
        "(otherwise the surface distance is). Stored in place on the measured garment; with "
        "SetQuality (default) the main distance also becomes its vertex quality, coloured "
        "red (0) to blue (max), as MeshLab's distance filters do; without, its quality and "
        "colours stay as they are (e.g. the fold curvature of a transferred garment). "
        "Returns mean, p95 and max of each."
    ),
    params=[
        MeshParam("mesh", "Mesh", 2, "The garment to measure (e.g. the transferred garment)."),
        MeshParam("reference", "Reference", 3, "The reference garment (default 3: re-draped)."),
        BoolParam(
            "set_quality",
            "SetQuality",
            True,
            "Make the main distance the measured garment's vertex quality and colour it; "
            "off: only the attributes are stored.",
        ),
    ],
)
def compute_scalar_by_garment_distance(ms, *, mesh: int, reference: int, set_quality: bool) -> dict:
    V, _ = read_layer(ms, mesh, NAME, "mesh", need_faces=False)
    Vr, Fr = read_layer(ms, reference, NAME, "reference")
    sdist = surface_distance(V, Vr, Fr)
    out = distance_summary(sdist, "surface_")
    if V.shape == Vr.shape:
        vd = vertex_distance(V, Vr)
        out.update(distance_summary(vd, "vertex_"))
        set_vertex_fields(
            ms,
            mesh,
            vd,
            "vertex_distance",
            filter_name=NAME,
            attributes={"surface_distance": sdist},
            set_quality=set_quality,
        )
    else:
        set_vertex_fields(ms, mesh, sdist, "surface_distance", filter_name=NAME, set_quality=set_quality)
    return out
