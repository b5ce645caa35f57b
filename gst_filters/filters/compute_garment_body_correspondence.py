"""Filter: garment-body correspondence by nearest triangle centroid (section 3.2)."""

from __future__ import annotations

import numpy as np

from gst_filters.geometry.correspondence import face_to_vertex_mean, garment_body_correspondence
from gst_filters.layers import read_layer, set_vertex_fields
from gst_filters.registry import MeshParam, PercentParam, register_filter


@register_filter(
    name="compute_garment_body_correspondence",
    display_name="Garment-Body Correspondence",
    description=(
        "Nearest-centroid correspondence of section 3.2 of the seed paper (KD-tree). "
        "Pass 1: every body triangle takes its nearest garment triangle (this builds D_i, "
        "Eq. 7); pass 2: every garment triangle takes its nearest body triangle (used when "
        "a model is applied). Body triangles whose nearest garment centroid is farther than "
        "MaxDistance are not covered. Stored in place: on the garment, vertex quality and "
        "attribute 'body_distance' (pass-2 centroid distance, averaged over the vertex's "
        "triangles); on the body, quality and attribute 'garment_coverage' (fraction of the "
        "vertex's triangles covered) and attribute 'garment_distance' (pass-1 distance)."
    ),
    params=[
        MeshParam("body", "Body", 0, "The body layer (default 0: the standard body)."),
        MeshParam("garment", "Garment", 2, "The garment layer on that body (default 2)."),
        PercentParam(
            "max_distance",
            "MaxDistance",
            0.08,
            "Coverage threshold: a body triangle farther than this from every garment "
            "centroid is not covered (absolute, metres, or % of the body's bbox diagonal).",
            reference="body",
        ),
    ],
)
def compute_garment_body_correspondence(ms, *, body: int, garment: int, max_distance: float) -> dict:
    name = "compute_garment_body_correspondence"
    Vb, Fb = read_layer(ms, body, name, "body")
    Vg, Fg = read_layer(ms, garment, name, "garment")
    corr = garment_body_correspondence(Vb, Fb, Vg, Fg, max_distance=max_distance)
    gd = face_to_vertex_mean(Fg, Vg.shape[0], corr.garment_distance)
    set_vertex_fields(ms, garment, gd, "body_distance", filter_name=name)
    cov = face_to_vertex_mean(Fb, Vb.shape[0], corr.body_valid.astype(np.float64))
    bd = face_to_vertex_mean(Fb, Vb.shape[0], corr.body_distance)
    set_vertex_fields(
        ms, body, cov, "garment_coverage", filter_name=name, attributes={"garment_distance": bd}, color_range=(0.0, 1.0)
    )
    return {
        "body_faces": int(Fb.shape[0]),
        "garment_faces": int(Fg.shape[0]),
        "covered_body_faces": int(corr.body_valid.sum()),
        "uncovered_body_faces": int((~corr.body_valid).sum()),
        "max_distance": float(max_distance),
        "mean_garment_distance": float(corr.garment_distance.mean()),
        "max_garment_distance": float(corr.garment_distance.max()),
    }
