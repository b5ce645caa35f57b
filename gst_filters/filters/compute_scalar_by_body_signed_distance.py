"""Filter: per-vertex signed distance to a body, with inside counts."""

from __future__ import annotations

import numpy as np

from gst_filters.geometry.fit_metrics import SurfaceQuery, inside_counts
from gst_filters.layers import read_layer, set_vertex_fields
from gst_filters.registry import BoolParam, MeshParam, register_filter

NAME = "compute_scalar_by_body_signed_distance"


@register_filter(
    name=NAME,
    display_name="Signed Distance to Body",
    description=(
        "Per-vertex signed distance from a garment to a closed body surface (positive "
        "outside, negative inside; open3d RaycastingScene, sign by ray parity). Stored in "
        "place on the garment as attribute 'body_signed_distance'; with SetQuality "
        "(default) also as its vertex quality, coloured on a range symmetric about 0 (red "
        "inside, green on the surface, blue outside), as MeshLab's distance filters do; "
        "without, its quality and colours stay as they are. Returns the counts of vertices "
        "inside deeper than 0, 1, 2 and 5 mm, and the min and mean distance."
    ),
    params=[
        MeshParam("mesh", "Mesh", 2, "The garment layer to measure (default 2)."),
        MeshParam("body", "Body", 1, "The body layer (default 1: the target body)."),
        BoolParam(
            "set_quality",
            "SetQuality",
            True,
            "Make the signed distance the garment's vertex quality and colour it; off: only the attribute is stored.",
        ),
    ],
)
def compute_scalar_by_body_signed_distance(ms, *, mesh: int, body: int, set_quality: bool) -> dict:
    V, _ = read_layer(ms, mesh, NAME, "mesh", need_faces=False)
    Vb, Fb = read_layer(ms, body, NAME, "body")
    sd = SurfaceQuery(Vb, Fb, what=f"filter '{NAME}': body").signed_distance(V)
    r = float(np.abs(sd).max()) or 1.0
    set_vertex_fields(
        ms, mesh, sd, "body_signed_distance", filter_name=NAME, color_range=(-r, r), set_quality=set_quality
    )
    return {
        **inside_counts(sd),
        "min_signed_distance": float(sd.min()),
        "mean_signed_distance": float(sd.mean()),
        "vertex_count": int(sd.shape[0]),
    }
