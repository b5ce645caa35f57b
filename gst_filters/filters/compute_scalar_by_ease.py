"""Filter: per-vertex ease of a garment on a body, per-region ease and the
garment's proportions (gst_filters/bodies/fit_measures.py)."""

from __future__ import annotations

import numpy as np

from gst_filters.bodies.fit_measures import LANDMARK_KEYS, REGIONS, FitBody, ease_difference, ease_field
from gst_filters.errors import BadParameterError
from gst_filters.layers import read_layer, set_vertex_fields
from gst_filters.registry import BoolParam, IntParam, MeshParam, register_filter

NAME = "compute_scalar_by_ease"


def _fit_body(mesh, layer: int, param: str) -> FitBody:
    return FitBody(*mesh, what=f"filter '{NAME}': {param} layer {layer}")


@register_filter(
    name=NAME,
    display_name="Ease and Proportion",
    description=(
        "Fit measures of garment makers (after Brouet et al. 2012): the garment's ease, its "
        "clearance to the body (per vertex the signed distance to the body, positive outside; "
        "attribute 'ease', metres, and 'ease_region', the index of the body region nearest to "
        "the vertex: " + ", ".join(f"{i} {r}" for i, r in enumerate(REGIONS)) + "), and where a "
        "reference garment is given, the difference from its ease (measured on ReferenceBody, "
        "by default the same body): per region always, per vertex where the two have the same "
        "vertex count (attribute 'ease_difference' = ease - reference ease, then the main "
        "field; otherwise the ease is). Body landmarks (knee, elbow, neck base, ...) and regions "
        "come from horizontal slices of the body, so any standing body in A-pose works. "
        "Returns the ease per region (mm; area-weighted mean, null where the region holds "
        "under 2 % of the garment), the proportions (cm: hem height and hem minus knee, sleeve "
        "end along the arm from the elbow, neckline depth below the neck base, and fractions "
        "between landmarks) and the landmark heights (cm above the body's lowest point). "
        "Stored in place on the garment; with SetQuality (default) the main field also becomes "
        "its vertex quality, coloured on a range symmetric about 0; without, its quality and "
        "colours stay as they are."
    ),
    params=[
        MeshParam("mesh", "Mesh", 2, "The garment layer to measure (default 2: the standard garment)."),
        MeshParam("body", "Body", 0, "The body the garment is on (default 0: the standard body)."),
        IntParam(
            "reference",
            "Reference",
            -1,
            "A reference garment layer to compare with (e.g. 3, the re-draped garment); -1: none.",
            min=-1,
        ),
        IntParam(
            "reference_body",
            "ReferenceBody",
            -1,
            "The body the reference garment is on (e.g. 0 for the standard garment); -1: the Body layer.",
            min=-1,
        ),
        BoolParam(
            "set_quality",
            "SetQuality",
            True,
            "Make the main field the garment's vertex quality and colour it; off: only the attributes are stored.",
        ),
    ],
)
def compute_scalar_by_ease(ms, *, mesh: int, body: int, reference: int, reference_body: int, set_quality: bool) -> dict:
    if reference < 0 and reference_body >= 0:
        raise BadParameterError(
            f"filter '{NAME}': parameter 'reference_body' = {reference_body} needs a reference garment "
            "(parameter 'reference' is -1)"
        )
    # every layer read (and checked) before the work
    V, F = read_layer(ms, mesh, NAME, "mesh")
    body_mesh = read_layer(ms, body, NAME, "body")
    ref = read_layer(ms, reference, NAME, "reference") if reference >= 0 else None
    own = reference_body >= 0 and reference_body != body
    ref_body = read_layer(ms, reference_body, NAME, "reference_body") if own else None
    fit = _fit_body(body_mesh, body, "body")
    rfit = fit if ref_body is None else _fit_body(ref_body, reference_body, "reference_body")
    same = ref is not None and ref[0].shape == V.shape
    field = ease_field(V, fit, ref[0] if ref is not None and same else None, rfit)
    ease, region, diff = field["ease"], field["region"], field["difference"]
    by_region = fit.ease_by_region(V, F, signed_distance=ease)
    out: dict = {
        "ease_mm": by_region,
        "mean_ease_mm": float(1000.0 * ease.mean()),
        "proportions": fit.proportions(V, F),
        "landmarks": {k: fit.landmarks[k] for k in LANDMARK_KEYS},
        "vertex_count": int(V.shape[0]),
    }
    main, name, attrs = ease, "ease", {"ease_region": region.astype(np.float64)}
    if ref is not None:
        Vr, Fr = ref
        ref_region = rfit.ease_by_region(Vr, Fr, signed_distance=field["reference_ease"])
        out["reference_ease_mm"] = ref_region
        out["ease_difference_mm"] = ease_difference(by_region, ref_region)
        out["reference_proportions"] = rfit.proportions(Vr, Fr)
    if diff is not None:
        out["mean_abs_ease_difference_mm"] = float(1000.0 * np.abs(diff).mean())
        attrs["ease"] = ease
        main, name = diff, "ease_difference"
    r = float(np.abs(main).max()) or 1.0
    set_vertex_fields(
        ms, mesh, main, name, filter_name=NAME, attributes=attrs, color_range=(-r, r), set_quality=set_quality
    )
    return out
