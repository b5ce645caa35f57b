"""Filter: per-triangle affine transforms between two versions of a mesh, Eqs. (1)-(4)."""

from __future__ import annotations

import numpy as np

from gst_filters.geometry.affine import affine_transforms
from gst_filters.geometry.correspondence import face_to_vertex_mean
from gst_filters.layers import read_layer, set_vertex_fields
from gst_filters.registry import MeshParam, register_filter


@register_filter(
    name="compute_affine_transforms_per_face",
    display_name="Affine Transforms per Face",
    description=(
        "Per-triangle affine map Q = Y X^-1 from mesh A onto mesh B (same topology), "
        "Eqs. (1)-(4) of the seed paper with Sumner & Popovic's fourth vertex "
        "x4 = x1 + n / sqrt(|n|). Degenerate triangles (zero area or needle-shaped, in "
        "either mesh) are excluded and reported by id. Stored in place on mesh A: vertex "
        "quality and custom attribute 'affine_deviation' = mean over the vertex's "
        "triangles of ||Q - I||_F, and 'affine_area_ratio' = mean area(B) / area(A); "
        "coloured red (0) to blue (max deviation)."
    ),
    params=[
        MeshParam("mesh_a", "MeshA", 2, "Source version, e.g. the standard garment A_i (layer 2)."),
        MeshParam("mesh_b", "MeshB", 3, "Target version, e.g. the garment B_i on the target body (layer 3)."),
    ],
)
def compute_affine_transforms_per_face(ms, *, mesh_a: int, mesh_b: int) -> dict:
    name = "compute_affine_transforms_per_face"
    VA, FA = read_layer(ms, mesh_a, name, "mesh_a")
    VB, FB = read_layer(ms, mesh_b, name, "mesh_b")
    tr = affine_transforms(VA, FA, VB, FB, what=f"filter '{name}'")
    dev = np.linalg.norm((tr.Q - np.eye(3)).reshape(-1, 9), axis=1)
    nA = np.linalg.norm(np.cross(VA[FA[:, 1]] - VA[FA[:, 0]], VA[FA[:, 2]] - VA[FA[:, 0]]), axis=1)
    nB = np.linalg.norm(np.cross(VB[FA[:, 1]] - VB[FA[:, 0]], VB[FA[:, 2]] - VB[FA[:, 0]]), axis=1)
    ratio = np.where(tr.valid, nB / np.where(nA > 0, nA, 1.0), 1.0)
    w = tr.valid.astype(np.float64)
    n = VA.shape[0]
    qv = face_to_vertex_mean(FA, n, dev, w)
    rv = face_to_vertex_mean(FA, n, ratio, w)
    set_vertex_fields(ms, mesh_a, qv, "affine_deviation", filter_name=name, attributes={"affine_area_ratio": rv})
    return {
        "face_count": int(FA.shape[0]),
        "degenerate_count": tr.degenerate_count,
        "degenerate_ids": [int(i) for i in tr.degenerate],
        "mean_deviation": float(dev[tr.valid].mean()),
        "max_deviation": float(dev[tr.valid].max()),
    }
