"""Quality gates of a drape (computed and returned with every drape).

=====================  ==============================================  =========
gate                    figure                                          limit
=====================  ==============================================  =========
seams                   largest seam gap before welding                 < 1 mm
                        largest gap between welded seam copies          0
penetration             deepest vertex inside the body (exact signed   <= 1 mm
                        distance to the body's triangles, open3d)
self-intersection       faces that intersect another face, counted by  0
                        an independent tool (pymeshlab's
                        compute_selection_by_self_intersections_per_face)
stretch                 largest singular value of each triangle's      <= 1.10
                        deformation rest_uv -> 3D: max (gated), p99
compression             smallest singular value: min, p1               reported
surface                 edge-manifold, consistently oriented, normals  required
                        mostly pointing away from the body
=====================  ==============================================  =========

The rerun gate (same bytes for the same inputs and seed) is the
``vertices_sha256`` of the drape's statistics, compared by the tests and by
``gst dataset build --verify``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["LIMITS", "compute_gates", "gate_failures", "surface_check"]

LIMITS = {
    "seam_gap_before_weld_m": 1e-3,
    "seam_gap_after_weld_m": 0.0,
    "penetration_max_m": 1e-3,
    "self_intersecting_faces": 0,
    "stretch_max": 1.10,
}


def surface_check(F):
    """Edge-manifold and orientation test of a triangle mesh.

    Returns
    -------
    dict with ``edge_manifold`` (no edge in more than two faces),
    ``oriented`` (every interior edge is traversed once each way) and
    ``boundary_edges``.
    """
    F = np.asarray(F, dtype=np.int64)
    a = F.ravel()
    b = F[:, [1, 2, 0]].ravel()
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    n = int(F.max()) + 1
    key = lo * n + hi
    uk, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    manifold = bool((cnt <= 2).all())
    # direction of each half-edge relative to (lo, hi)
    fwd = (a < b).astype(np.int64)
    nfwd = np.bincount(inv, weights=fwd, minlength=len(uk))
    interior = cnt == 2
    oriented = bool(np.all(nfwd[interior] == 1))
    return {"edge_manifold": manifold, "oriented": oriented, "boundary_edges": int((cnt == 1).sum())}


def compute_gates(
    V,
    F,
    smax,
    smin,
    signed_distance,
    *,
    seam_gap_before_weld: float,
    seam_pairs,
    weld,
    self_intersections=None,
    seam_tolerance: float = 1e-3,
) -> dict:
    """Every gate figure of a welded drape.

    Parameters
    ----------
    V : (n, 3) float64, F : (m, 3) int64
        the welded garment.
    smax, smin : (m,) float64
        singular values of each triangle's deformation.
    signed_distance : callable (k, 3) -> (k,)
        exact signed distance to the body (positive outside).
    seam_gap_before_weld : float
        largest seam gap when the seams were welded (m).
    seam_pairs : (k, 2) int, weld : (n0,) int
        the pattern's seam pairs (unwelded ids) and the welded numbering.
    self_intersections : callable (V, F) -> (m,) bool mask of the faces that intersect another, optional
    seam_tolerance : float
        the "closed before welding" limit.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    sp_ = np.asarray(seam_pairs, dtype=np.int64).reshape(-1, 2)
    weld = np.asarray(weld, dtype=np.int64)
    after = float(np.linalg.norm(V[weld[sp_[:, 0]]] - V[weld[sp_[:, 1]]], axis=1).max()) if len(sp_) else 0.0
    sd = np.asarray(signed_distance(V), dtype=np.float64)
    # normals away from the body: the face normal against the direction from
    # the nearest skin (finite difference of the signed distance)
    e1 = V[F[:, 1]] - V[F[:, 0]]
    e2 = V[F[:, 2]] - V[F[:, 0]]
    nrm = np.cross(e1, e2)
    area2 = np.linalg.norm(nrm, axis=1)
    c = V[F].mean(axis=1)
    h = 1e-3
    grad = np.stack(
        [
            (
                np.asarray(signed_distance(c + h * np.eye(3)[k]), dtype=np.float64)
                - np.asarray(signed_distance(c - h * np.eye(3)[k]), dtype=np.float64)
            )
            / (2 * h)
            for k in range(3)
        ],
        axis=1,
    )
    outward = np.einsum("ij,ij->i", nrm, grad) > 0
    surf = surface_check(F)
    g = {
        "seam_gap_before_weld_m": float(seam_gap_before_weld),
        "seam_gap_after_weld_m": after,
        "seam_tolerance_m": float(seam_tolerance),
        "penetration_max_m": float(max(0.0, -sd.min())),
        "vertices_inside_body": int((sd < 0).sum()),
        "min_body_distance_m": float(sd.min()),
        "stretch_max": float(smax.max()),
        "stretch_p99": float(np.percentile(smax, 99)),
        "compression_min": float(smin.min()),
        "compression_p1": float(np.percentile(smin, 1)),
        "outward_area_fraction": float(area2[outward].sum() / max(area2.sum(), 1e-300)),
        "degenerate_faces": int((area2 <= 1e-14).sum()),
        **surf,
        "self_intersecting_faces": (
            None if self_intersections is None else int(np.count_nonzero(self_intersections(V, F)))
        ),
    }
    return g


def gate_failures(g: dict) -> list[str]:
    """Human-readable list of the gates that ``g`` fails (empty: all pass)."""
    out = []
    tol = g.get("seam_tolerance_m", LIMITS["seam_gap_before_weld_m"])
    if not g["seam_gap_before_weld_m"] < tol:
        out.append(f"seam gap before welding {g['seam_gap_before_weld_m'] * 1000:.3f} mm >= {tol * 1000:g} mm")
    if g["seam_gap_after_weld_m"] != 0.0:
        out.append(f"seam gap after welding {g['seam_gap_after_weld_m']:.3g} m != 0")
    if g["penetration_max_m"] > LIMITS["penetration_max_m"]:
        out.append(
            f"{g['vertices_inside_body']} vertices inside the body, deepest "
            f"{g['penetration_max_m'] * 1000:.2f} mm > 1 mm"
        )
    if g["self_intersecting_faces"] is not None and g["self_intersecting_faces"] > 0:
        out.append(f"{g['self_intersecting_faces']} self-intersecting faces")
    if g["stretch_max"] > LIMITS["stretch_max"]:
        out.append(f"max stretch {g['stretch_max']:.3f} > {LIMITS['stretch_max']}")
    if not g["edge_manifold"]:
        out.append("garment is not edge-manifold")
    if not g["oriented"]:
        out.append("garment faces are not consistently oriented")
    if g["outward_area_fraction"] < 0.5:
        out.append(f"normals point into the body ({g['outward_area_fraction']:.2f} of the area outward)")
    if g["degenerate_faces"]:
        out.append(f"{g['degenerate_faces']} degenerate (zero-area) faces")
    return out
