"""Filter: drape a placed sewing pattern on a body layer (physical simulation)."""

from __future__ import annotations

import os

import numpy as np

from gst_filters.drape.params import DrapeParams
from gst_filters.drape.solver import drape
from gst_filters.errors import BadParameterError
from gst_filters.io.placed import pattern_input
from gst_filters.layers import add_layer, read_layer
from gst_filters.patterns.panel_mesh import COARSE_VERTICES
from gst_filters.registry import (
    EnumParam,
    FloatParam,
    IntParam,
    MeshParam,
    OpenFileParam,
    StringParam,
    params_from_settings,
    register_filter,
)
from gst_filters.self_intersection import self_intersecting_faces


@register_filter(
    name="generate_garment_by_cloth_drape",
    display_name="Cloth Drape",
    description=(
        "Step 1 of the seed paper's method: drapes a sewing pattern on the body "
        "layer by physically based simulation (projective dynamics: in-plane "
        "stretch and shear, bending, gravity, body contact with clearance and "
        "friction, cloth-cloth contact). The panels start where the pattern "
        "places them, seam springs close the seams to under 1 mm, the seams "
        "are welded by the pattern's seam pairs and the cloth settles (largest "
        "vertex speed, averaged over 20 substeps, under 1 mm/s for "
        "10 substeps). Adds the garment as a new "
        "layer with the per-vertex stretch (largest singular value of the "
        "deformation from the flat pattern) as quality and custom attribute "
        "'stretch'. Quality gates (seam gap, penetration, pymeshlab "
        "self-intersections, stretch <= 1.10, orientation) are returned; a "
        "drape that fails a gate or does not settle raises an error and adds "
        "no layer."
    ),
    params=[
        MeshParam("body", "Body", 0, "Body layer (default 0: the standard body); closed, metres, z up."),
        OpenFileParam(
            "pattern_file",
            "PatternFile",
            "",
            "Placed pattern (.npz from the pattern step) or sewing pattern spec (.json, placed on the body).",
            extensions=(".npz", ".json"),
        ),
        FloatParam(
            "edge_length",
            "EdgeLength",
            0.015,
            "Target edge length (m) when triangulating a .json pattern spec.",
            min=0.002,
            max=0.1,
        ),
        IntParam(
            "vertices",
            "Vertices",
            0,
            "Target vertex count when triangulating a .json pattern spec, instead of EdgeLength (0: "
            "EdgeLength decides); the edge length is chosen as the dataset build chooses it, so the "
            "drape is the dataset's.",
            min=0,
            max=10**7,
        ),
        IntParam(
            "coarse_vertices",
            "CoarseVertices",
            COARSE_VERTICES,
            "Coarse start: a .json spec meshed with more than 3x this many vertices is draped first at about "
            "1/8 of its vertices (never fewer than this) and the garment starts from it; a saved placed "
            "pattern uses the coarse levels it was saved with (0: off; docs/drape.md).",
            min=0,
            max=10**7,
        ),
        *params_from_settings(DrapeParams),
        EnumParam(
            "arm_placement",
            "ArmPlacement",
            "axis",
            "Sleeves placed as a tube round a line fitted to the arm (axis), or each ring round the "
            "arm's own centre at its height (centreline; a spec or library style).",
            values=("axis", "centreline"),
        ),
        StringParam("label", "Label", "", "Layer name (default: the pattern file's name)."),
    ],
)
def generate_garment_by_cloth_drape(
    ms,
    *,
    body,
    pattern_file,
    edge_length,
    vertices,
    coarse_vertices,
    arm_placement,
    label,
    **settings,
) -> dict:
    name = "generate_garment_by_cloth_drape"
    if not pattern_file:
        raise BadParameterError(f"filter '{name}': parameter 'pattern_file' (PatternFile) is required")
    if 0 < vertices < 50:
        raise BadParameterError(f"filter '{name}': parameter 'vertices' (Vertices) must be 0 or >= 50, got {vertices}")
    BV, BF = read_layer(ms, body, name, "body")
    pattern = pattern_input(
        pattern_file,
        BV,
        BF,
        edge_length_m=edge_length,
        coarse_vertices=coarse_vertices,
        vertices=vertices or None,
        arm_placement=arm_placement,
    )
    prm = DrapeParams(**settings, coarse_start=coarse_vertices > 0)
    res = drape(pattern, BV, BF, prm, self_intersections=self_intersecting_faces)
    lab = label or os.path.splitext(os.path.basename(pattern_file))[0]
    layer = add_layer(
        ms,
        res.V,
        res.F,
        lab,
        quality=res.vertex_stretch,
        attributes={"stretch": res.vertex_stretch},
        color_range=(1.0, 1.1),
    )
    out = {k: v for k, v in res.stats.items() if k not in ("params",)}
    out["layer"] = int(layer)
    out["vertex_count"] = int(res.V.shape[0])
    out["mean_stretch"] = float(np.mean(res.face_stretch))
    return out
