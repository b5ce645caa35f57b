"""Filter: fit the sample body topology to a scan, as a new layer."""

from __future__ import annotations

import os

from gst_filters.io.body_fit import fit_scan_arrays, fit_scan_file
from gst_filters.layers import add_layer, layer_label, read_layer
from gst_filters.registry import EnumParam, MeshParam, OpenFileParam, StringParam, register_filter

NAME = "generate_body_by_scan_fit"


@register_filter(
    name=NAME,
    display_name="Fit Body to Scan",
    description=(
        "Fits the sample bodies' topology (13,348 vertices, 26,692 triangles) to a body scan "
        "of any topology (holes, stray pieces, m / cm / mm, z or y up: each detected unless "
        "given) and adds it as a new layer: metres, z up, feet on z = 0, facing -y, one closed "
        "two-manifold component, so that it serves as a body wherever the sample bodies do. "
        "The body family's shape space and a similarity first, then a smooth non-rigid "
        "refinement (docs/bodies.md, 'Fitting a scan'). A mesh that is not a standing body "
        "(a box, a torso without legs, two people, a body lying down) is refused. The layer's "
        "vertex quality (and attribute 'scan_distance') is each vertex's distance to the scan "
        "in metres, coloured red (0) to blue (max). Returns the fit error in mm (mean, p95, "
        "max; scan to body and body to scan where the scan exists), the detected units and up "
        "axis, the components dropped and the fitted body's measurements (cm)."
    ),
    params=[
        OpenFileParam(
            "scan_file",
            "ScanFile",
            "",
            "A scan mesh file (OBJ, PLY, STL, OFF); empty: the layer Scan.",
        ),
        MeshParam("scan", "Scan", 0, "The scan layer, when no ScanFile is given (default 0)."),
        EnumParam(
            "units", "Units", "auto", "The scan's units; auto: from its height.", values=("auto", "m", "cm", "mm")
        ),
        EnumParam("up", "Up", "auto", "The scan's up axis (y up faces +z); auto: detected.", values=("auto", "z", "y")),
        StringParam("label", "Label", "", "Layer name (default: the scan's name and ' fitted')."),
    ],
)
def generate_body_by_scan_fit(ms, *, scan_file: str, scan: int, units: str, up: str, label: str) -> dict:
    u = None if units == "auto" else units
    a = None if up == "auto" else up
    if scan_file:
        V, F, distance, rep = fit_scan_file(scan_file, units=u, up=a)
        name = os.path.basename(scan_file)
    else:
        Vs, Fs = read_layer(ms, scan, NAME, "scan")
        name = layer_label(ms, scan)
        V, F, distance, rep = fit_scan_arrays(Vs, Fs, units=u, up=a, what=f"filter '{NAME}': layer {scan} ('{name}')")
    layer = add_layer(ms, V, F, label or f"{name} fitted", quality=distance, attributes={"scan_distance": distance})
    sc, err = rep["scan"], rep["fit_error"]
    out = {
        "layer": int(layer),
        "vertex_count": int(V.shape[0]),
        "face_count": int(F.shape[0]),
        "passthrough": bool(rep["passthrough"]),
        "units": sc["units"],
        "up": sc["up"],
        "facing": sc["facing"],
        "components_dropped": int(sc["components_dropped"]),
        "dropped_area_share": float(sc["dropped_area_share"]),
        "holes": int(sc["holes"]),
        "body_area_compared": float(err["body_area_compared"]),
        "inside_family_span": bool(rep["family_span"]["inside"]),
        "self_intersecting_faces": int(rep.get("self_intersecting_faces", 0)),
    }
    for direction in ("scan_to_body", "body_to_scan"):
        for stat, value in err[direction].items():
            out[f"{direction}_{stat}"] = float(value)
    out.update({k: float(v) for k, v in rep["measurements"].items()})
    return out
