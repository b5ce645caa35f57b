"""The hand-over between sewing patterns and the drape.

A :class:`PlacedPattern` is a garment as the pattern step makes it and the
drape consumes it: every panel triangulated on its own (so seam vertices
exist once per side), its rest shape in the plane, and its initial placement
around the body.  The drape sews the seams, welds ``seam_pairs`` (never by
proximity) and returns the welded mesh; :func:`weld_map` is the one place
that decides the welded vertex numbering, so every body gets the same
topology from the same pattern.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["PlacedPattern", "weld_map"]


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
    """

    rest_uv: np.ndarray
    placed: np.ndarray
    faces: np.ndarray
    panel: np.ndarray
    seam_pairs: np.ndarray
    panel_names: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)


def weld_map(n_vertices: int, seam_pairs) -> np.ndarray:
    """Welded index of every vertex: seam-paired vertices share one index.

    Components of the seam-pair graph (a corner can be on several seams)
    become one vertex, numbered by the smallest original index, and the
    numbering keeps the original order.  Deterministic.

    Returns
    -------
    new_index : (n,) int64
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    sp_ = np.asarray(seam_pairs, dtype=np.int64).reshape(-1, 2)
    A = coo_matrix(
        (np.ones(len(sp_)), (sp_[:, 0], sp_[:, 1])), shape=(n_vertices, n_vertices)
    )
    _, lab = connected_components(A, directed=False)
    # representative = smallest original vertex of each component
    rep = np.full(lab.max() + 1, n_vertices, dtype=np.int64)
    np.minimum.at(rep, lab, np.arange(n_vertices))
    order = np.argsort(rep, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank[lab]
