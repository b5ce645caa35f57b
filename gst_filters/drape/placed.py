"""The hand-over between sewing patterns and the drape.

A :class:`PlacedPattern` is a garment as the pattern step makes it and the
drape consumes it: every panel triangulated on its own (so seam vertices
exist once per side), its rest shape in the plane, and its initial placement
around the body.  The drape sews the seams, welds ``seam_pairs`` (never by
proximity) and returns the welded mesh; :func:`weld_map` is the one place
that decides the welded vertex numbering, so every body gets the same
topology from the same pattern.

A placed pattern may carry a coarser triangulation of the same pattern,
placed on the same body (``coarse``, itself possibly with a coarser one):
the drape then drapes that first and starts the fine garment from it
(:func:`prolong`: every fine vertex takes the position of its point of the
coarse draped panel), so a fine garment does its long fall and settle at
the coarse cost and only its last settling at its own (docs/drape.md,
"Coarse start").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from gst_filters.errors import BadMeshError

__all__ = ["PlacedPattern", "weld_map", "prolong"]


@dataclass
class PlacedPattern:
    """A triangulated, placed, unsewn garment.

    Attributes
    ----------
    rest_uv : (n, 2) float64
        rest (flat pattern) position of every vertex, in metres, in its panel's plane.
    placed : (n, 3) float64
        initial 3D position around the body, in metres (z up).
    faces : (m, 3) int64
        triangles, each within one panel, oriented so that normals point away
        from the body once placed.
    panel : (n,) int64
        panel index of each vertex.
    seam_pairs : (k, 2) int64
        vertex pairs (a, b) to be sewn together; both seam edges have the
        same number of vertices, paired in order along the seam.
    panel_names : list of str
    meta : dict
        pattern parameters and anything else worth recording (JSON-able).
    coarse : PlacedPattern or None
        the same pattern triangulated coarser and placed on the same body
        (same panels in the same order), for the drape's coarse start.
    """

    rest_uv: np.ndarray
    placed: np.ndarray
    faces: np.ndarray
    panel: np.ndarray
    seam_pairs: np.ndarray
    panel_names: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    coarse: "PlacedPattern | None" = None

    def levels(self) -> list:
        """This pattern and its coarse ones, finest first."""
        out: list = []
        p: PlacedPattern | None = self
        while p is not None:
            out.append(p)
            p = p.coarse
        return out


def weld_map(n_vertices: int, seam_pairs) -> np.ndarray:
    """Welded index of every vertex: seam-paired vertices share one index.

    Components of the seam-pair graph (a corner can be on several seams)
    become one vertex, numbered by the smallest original index, and the
    numbering keeps the original order.  Deterministic.

    Returns
    -------
    new_index : (n,) int64
    """
    sp_ = np.asarray(seam_pairs, dtype=np.int64).reshape(-1, 2)
    A = coo_matrix((np.ones(len(sp_)), (sp_[:, 0], sp_[:, 1])), shape=(n_vertices, n_vertices))
    _, lab = connected_components(A, directed=False)
    # representative = smallest original vertex of each component
    rep = np.full(lab.max() + 1, n_vertices, dtype=np.int64)
    np.minimum.at(rep, lab, np.arange(n_vertices))
    order = np.argsort(rep, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank[lab]


def prolong(fine: PlacedPattern, coarse: PlacedPattern, coarse_V, *, k: int = 12) -> np.ndarray:
    """Positions of ``fine``'s (unwelded) vertices on a draped ``coarse``.

    Every fine vertex is located in its panel's coarse triangulation by its
    rest position (the containing coarse triangle among the ``k`` with the
    nearest centroids; a vertex outside every one, on a curved outline
    that the coarse polygon cuts, takes the nearest and clamped
    barycentric weights) and placed at that point of the draped coarse
    triangle.  Both meshes lie in the same panel planes (the same pattern),
    so the fine garment starts on the coarse garment's surface; its seam
    pairs are within a coarse edge's chord error of each other (the drape's
    sew phase closes them).

    Parameters
    ----------
    fine, coarse : PlacedPattern
        the same pattern's panels in the same order.
    coarse_V : (nc_welded, 3) float
        the draped coarse garment (welded numbering of ``coarse``).

    Returns
    -------
    (n_fine, 3) float64
    """
    if list(fine.panel_names) != list(coarse.panel_names):
        raise BadMeshError(
            f"coarse start: the coarse pattern's panels {list(coarse.panel_names)} are not the "
            f"fine pattern's {list(fine.panel_names)}"
        )
    weld = weld_map(len(coarse.rest_uv), coarse.seam_pairs)
    coarse_V = np.asarray(coarse_V, dtype=np.float64)
    if coarse_V.shape != (int(weld.max()) + 1, 3):
        raise BadMeshError(
            f"coarse start: {coarse_V.shape[0]} coarse positions for {int(weld.max()) + 1} welded coarse vertices"
        )
    Xc = coarse_V[weld]
    out = np.zeros((len(fine.rest_uv), 3))
    fpan = np.asarray(fine.panel)
    cpan_face = np.asarray(coarse.panel)[coarse.faces[:, 0]]
    for pi in range(len(fine.panel_names)):
        fsel = np.flatnonzero(fpan == pi)
        tri = coarse.faces[cpan_face == pi]
        if len(fsel) == 0:
            continue
        if len(tri) == 0:
            raise BadMeshError(f"coarse start: panel {fine.panel_names[pi]} has no coarse triangle")
        A = coarse.rest_uv[tri]
        kk = min(int(k), len(tri))
        _, cand = cKDTree(A.mean(axis=1)).query(fine.rest_uv[fsel], k=kk)
        cand = np.asarray(cand).reshape(len(fsel), kk)
        a, b, c = A[cand, 0], A[cand, 1], A[cand, 2]
        u = fine.rest_uv[fsel][:, None, :]
        e0, e1, e2 = b - a, c - a, u - a
        d00 = np.einsum("ijk,ijk->ij", e0, e0)
        d01 = np.einsum("ijk,ijk->ij", e0, e1)
        d11 = np.einsum("ijk,ijk->ij", e1, e1)
        d20 = np.einsum("ijk,ijk->ij", e2, e0)
        d21 = np.einsum("ijk,ijk->ij", e2, e1)
        den = d00 * d11 - d01 * d01
        w1 = (d11 * d20 - d01 * d21) / den
        w2 = (d00 * d21 - d01 * d20) / den
        W = np.stack([1.0 - w1 - w2, w1, w2], axis=-1)
        best = W.min(axis=-1).argmax(axis=1)  # first of the most interior: deterministic
        r = np.arange(len(fsel))
        Wb = np.clip(W[r, best], 0.0, None)
        Wb /= Wb.sum(axis=1, keepdims=True)
        out[fsel] = np.einsum("ij,ijk->ik", Wb, Xc[tri[cand[r, best]]])
    return out
