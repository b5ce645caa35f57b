"""Filter: drape a placed sewing pattern on a body layer (physical simulation)."""

from __future__ import annotations

import os

import numpy as np

from gst_filters.self_intersection import self_intersecting_faces
from gst_filters.errors import BadParameterError
from gst_filters.drape.solver import DrapeParams, drape
from gst_filters.layers import add_layer, read_layer
from gst_filters.patterns.place import COARSE_VERTICES
from gst_filters.io.placed import pattern_input
from gst_filters.registry import (
    EnumParam,
    FloatParam,
    IntParam,
    MeshParam,
    OpenFileParam,
    StringParam,
    register_filter,
)

_D = DrapeParams()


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
        "vertex speed, averaged over SettleWindow substeps, under 1 mm/s for "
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
            "pattern_file", "PatternFile", "",
            "Placed pattern (.npz from the pattern step) or sewing pattern spec (.json, placed on the body).",
            extensions=(".npz", ".json"),
        ),
        FloatParam("edge_length", "EdgeLength", 0.015,
                   "Target edge length (m) when triangulating a .json pattern spec.", min=0.002, max=0.1),
        IntParam("vertices", "Vertices", 0,
                 "Target vertex count when triangulating a .json pattern spec, instead of EdgeLength (0: "
                 "EdgeLength decides); the edge length is chosen as `gst dataset build --vertices-for` chooses "
                 "it, so the drape is the dataset's.", min=0, max=10**7),
        IntParam("coarse_vertices", "CoarseVertices", COARSE_VERTICES,
                 "Coarse start: a .json spec meshed with more than 3x this many vertices is draped first at about "
                 "1/8 of its vertices (never fewer than this) and the garment starts from it; a saved placed "
                 "pattern uses the coarse levels it was saved with (0: off; docs/drape.md).", min=0, max=10**7),
        FloatParam("thickness", "Thickness", _D.thickness,
                   "Cloth-cloth contact distance (m); a vertex moves at most half of it per substep.",
                   min=0.0005, max=0.05),
        FloatParam("thickness_per_edge", "ThicknessPerEdge", _D.thickness_per_edge,
                   "The contact distance used is at most this fraction of the garment's median rest edge "
                   "(0: Thickness on any mesh; docs/drape.md).", min=0.0, max=10.0),
        FloatParam("clearance", "Clearance", _D.clearance, "Distance kept from the skin (m).", min=0.0, max=0.05),
        FloatParam("friction", "Friction", _D.friction, "Coulomb friction coefficient against the body.",
                   min=0.0, max=2.0),
        FloatParam("cloth_friction", "ClothFriction", _D.cloth_friction,
                   "Coulomb friction coefficient of cloth on cloth (self-contact).", min=0.0, max=2.0),
        FloatParam("contact_weight", "ContactWeight", _D.contact_weight,
                   "Weight of the body-contact term in the solve, relative to mass/dt^2 (docs/drape.md).",
                   min=0.0, max=1e4),
        FloatParam("strain_limit", "StrainLimit", _D.strain_limit,
                   "Largest stretch a triangle keeps after each settle substep (0: off, else >= 1; "
                   "docs/drape.md).", min=0.0, max=2.0),
        IntParam("strain_limit_vertices", "StrainLimitVertices", _D.strain_limit_vertices,
                 "A garment with more vertices than this gets more passes of the strain limit, growing with "
                 "the square root of its vertex count (0: the same passes on any mesh; docs/drape.md).",
                 min=0, max=10**8),
        FloatParam("stretch_stiffness", "StretchStiffness", _D.stretch_stiffness,
                   "In-plane stretch/shear stiffness (N/m).", min=1.0, max=1e6),
        FloatParam("bend_stiffness", "BendStiffness", _D.bend_stiffness, "Bending stiffness (N m).",
                   min=0.0, max=1.0),
        FloatParam("density", "Density", _D.density, "Areal density of the cloth (kg/m^2).", min=0.01, max=5.0),
        IntParam("max_steps", "MaxSteps", _D.max_settle_steps,
                 "Step cap of the settle phase (reaching it is a failure unless the long-window test holds "
                 "there).", min=1, max=100000),
        IntParam("settle_window", "SettleWindow", _D.settle_window,
                 "Stopping rule: the largest vertex speed, averaged over this many substeps, stays under "
                 "1 mm/s for 10 substeps (1: the instantaneous speed; docs/drape.md).", min=1, max=1000),
        IntParam("settle_long_window", "SettleLongWindow", _D.settle_long_window,
                 "At the step cap the drape has still settled if, over this many last substeps, every vertex "
                 "netted under 1 mm/s and none swung farther than SettleExcursion (0: no such test; "
                 "docs/drape.md).", min=0, max=100000),
        FloatParam("settle_excursion", "SettleExcursion", _D.settle_excursion,
                   "The widest swing (m) that test allows.", min=1e-6, max=0.1),
        IntParam("untangle", "Untangle", _D.untangle,
                 "Most untangle events of the settle phase: faces that cross another face are smoothed apart "
                 "and the drape settles again (0: off; docs/drape.md).", min=0, max=100),
        FloatParam("perturbation", "Perturbation", 0.0,
                   "Std. deviation (m) of a random start displacement (noise floor studies; 0: none).",
                   min=0.0, max=0.05),
        IntParam("seed", "Seed", 0, "Seed of the start perturbation.", min=0, max=2**31 - 1),
        EnumParam("arm_placement", "ArmPlacement", "axis",
                  "Sleeves placed as a tube round a line fitted to the arm (axis), or each ring round the "
                  "arm's own centre at its height (centreline; a spec or library style).",
                  values=("axis", "centreline")),
        StringParam("label", "Label", "", "Layer name (default: the pattern file's name)."),
    ],
)
def generate_garment_by_cloth_drape(
    ms, *, body, pattern_file, edge_length, vertices, coarse_vertices, thickness, thickness_per_edge, clearance, friction, cloth_friction, contact_weight,
    strain_limit, strain_limit_vertices, stretch_stiffness, bend_stiffness, density, max_steps, settle_window,
    settle_long_window, settle_excursion, untangle, perturbation, seed, arm_placement, label,
) -> dict:
    name = "generate_garment_by_cloth_drape"
    if not pattern_file:
        raise BadParameterError(f"filter '{name}': parameter 'pattern_file' (PatternFile) is required")
    if 0 < vertices < 50:
        raise BadParameterError(f"filter '{name}': parameter 'vertices' (Vertices) must be 0 or >= 50, got {vertices}")
    BV, BF = read_layer(ms, body, name, "body")
    pattern = pattern_input(pattern_file, BV, BF, edge_length_m=edge_length, coarse_vertices=coarse_vertices,
                            vertices=vertices or None, arm_placement=arm_placement)
    prm = DrapeParams(
        thickness=thickness, thickness_per_edge=thickness_per_edge, clearance=clearance, friction=friction,
        cloth_friction=cloth_friction, contact_weight=contact_weight,
        strain_limit=strain_limit, strain_limit_vertices=strain_limit_vertices,
        stretch_stiffness=stretch_stiffness, bend_stiffness=bend_stiffness, density=density,
        max_settle_steps=max_steps, settle_window=settle_window, settle_long_window=settle_long_window,
        settle_excursion=settle_excursion, untangle=untangle, perturbation=perturbation,
        seed=seed, coarse_start=coarse_vertices > 0,
    )
    res = drape(pattern, BV, BF, prm, self_intersections=self_intersecting_faces)
    lab = label or os.path.splitext(os.path.basename(pattern_file))[0]
    layer = add_layer(
        ms, res.V, res.F, lab, quality=res.vertex_stretch,
        attributes={"stretch": res.vertex_stretch}, color_range=(1.0, 1.1),
    )
    out = {k: v for k, v in res.stats.items() if k not in ("params",)}
    out["layer"] = int(layer)
    out["vertex_count"] = int(res.V.shape[0])
    out["mean_stretch"] = float(np.mean(res.face_stretch))
    return out
