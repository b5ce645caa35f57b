"""Untangling a settled drape: crossed faces smoothed apart.

Once two layers of cloth have gone through each other, the cloth-cloth
contact keeps them crossed (it pushes a pair along the side it was on at
the start of the substep).  When the drape's stopping rule is met (or the
drape is still moving at ``DrapeParams.untangle_after`` steps), the faces
that an independent test finds intersecting are smoothed apart here, and
the drape settles again; after the untangle the contact keeps the layers
apart (docs/drape.md, "Untangle").
"""

from __future__ import annotations

import numpy as np

from gst_filters.drape.contact import BodySDF, project_body
from gst_filters.drape.params import DrapeParams

__all__ = ["UNTANGLE_EDGES", "can_untangle", "untangle", "untangle_event"]

#: the untangle runs when the garment's median rest edge is at least this
#: many times the thickness used: at a 4 mm thickness the 11k T-shirt (8.1
#: mm edges, 2.0 x) settles again after it, the 20k one (6.0 mm, 1.5 x)
#: does not; the thickness from the mesh (``thickness_per_edge``) keeps
#: every garment at 2.4 x or more
UNTANGLE_EDGES = 1.75


def can_untangle(median_edge: float, thickness: float) -> bool:
    """Whether a garment with this median rest edge (m) is coarse enough
    against the contact ``thickness`` (m) to be untangled (:data:`UNTANGLE_EDGES`)."""
    return median_edge >= UNTANGLE_EDGES * thickness


def untangle_event(X, Vel, F, ring, find, sdf: BodySDF, prm: DrapeParams, step: int, progress=None):
    """Test a drape state for crossed faces and untangle them (in place).

    Parameters
    ----------
    X, Vel : (n, 3) float64, modified in place
    F : (m, 3) int64
    ring : (indptr, indices)
        1-ring CSR of the mesh (including each vertex).
    find : callable (V, F) -> (m,) bool
        the independent self-intersection test.
    sdf : BodySDF
    prm : DrapeParams
    step : int
        the settle step (recorded).
    progress : callable (phase, step, info) -> None, optional

    Returns
    -------
    dict or None
        the event's record (step, faces, rounds, faces_left,
        vertices_moved, max_move_m), or None where no face crosses
        (nothing is touched).
    """
    mask = np.asarray(find(X, F), dtype=bool)
    if not mask.any():
        return None
    faces = int(np.count_nonzero(mask))
    rounds, left, moved, dmax = untangle(X, Vel, F, mask, ring, find, sdf, prm)
    if progress is not None:
        progress("untangle", step, {"faces": faces, "faces_left": left, "max_move_m": dmax})
    return {
        "step": step,
        "faces": faces,
        "rounds": rounds,
        "faces_left": left,
        "vertices_moved": moved,
        "max_move_m": dmax,
    }


def untangle(X, Vel, F, mask, ring, find, sdf: BodySDF, prm: DrapeParams):
    """Smooth the crossed faces of a settled drape apart (in place).

    The vertices of the crossed faces and one ring more are smoothed
    (umbrella operator, ``prm.untangle_iterations`` times by half), pushed
    out of the body, and tested again; each further round takes one ring
    more, up to ``prm.untangle_rounds`` rounds or until no face crosses.
    Every vertex touched has its velocity zeroed.

    Parameters
    ----------
    X, Vel : (n, 3) float64, modified in place
    F : (m, 3) int64
    mask : (m,) bool
        the faces that intersect another face.
    ring : (indptr, indices)
        1-ring CSR (including each vertex).
    find : callable (V, F) -> (m,) bool
        tests again after each round.
    sdf : BodySDF
    prm : DrapeParams

    Returns
    -------
    rounds : int, faces_left : int, vertices_moved : int, max_move_m : float
    """
    rp, ri = ring
    deg = np.diff(rp).astype(np.float64) - 1.0  # the ring holds the vertex itself
    rows = np.repeat(np.arange(len(X)), np.diff(rp))
    X0 = X.copy()
    touched = np.zeros(len(X), dtype=bool)
    rounds = 0
    while mask.any() and rounds < prm.untangle_rounds:
        rounds += 1
        sel = np.zeros(len(X), dtype=bool)
        sel[F[mask].ravel()] = True
        for _ in range(rounds):  # one ring more each round
            sel = np.bincount(rows, weights=sel[ri].astype(np.float64), minlength=len(X)) > 0
        idx = np.flatnonzero(sel)
        for _ in range(prm.untangle_iterations):
            S = np.zeros_like(X)
            for k in range(3):
                S[:, k] = np.bincount(rows, weights=X[ri, k], minlength=len(X))
            avg = (S[idx] - X[idx]) / deg[idx, None]
            X[idx] = 0.5 * X[idx] + 0.5 * avg
        project_body(X, X.copy(), sdf, prm.clearance)
        touched |= sel
        mask = np.asarray(find(X, F), dtype=bool)
    Vel[touched] = 0.0
    moved = np.sqrt(np.einsum("ij,ij->i", X - X0, X - X0))
    return rounds, int(mask.sum()), int(np.count_nonzero(moved)), float(moved.max())
