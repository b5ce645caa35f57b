"""Pushing a placed pattern out of the body: along the panels' own normals
first, then along the skin's, the push spread over the panel so the cloth
stays smooth; and the check of edges that pass through the body.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from gst_filters.geometry.signed_distance import scene_signed_distance

__all__ = ["push_out", "edges_through_body"]


def _vertex_normals(P, faces):
    N = np.cross(P[faces[:, 1]] - P[faces[:, 0]], P[faces[:, 2]] - P[faces[:, 0]])
    vn = np.zeros_like(P)
    for k in range(3):
        np.add.at(vn, faces[:, k], N)
    n = np.linalg.norm(vn, axis=1)
    n[n == 0] = 1.0
    return vn / n[:, None]


def push_out(P, faces, body_V, body_F, clearance_m, iterations=12):
    """Move vertices closer than a quarter of the clearance (or inside) out
    to half the clearance, smoothing the displacement over the mesh.

    Up to ``iterations`` pushes along the panel's own normals; then, only
    where a vertex is still inside (its normal runs along the skin, so the
    push along it stalls), up to ``iterations`` pushes along the skin's
    normal.

    Parameters
    ----------
    P : (n, 3) float64, m
    faces : (m, 3) int64
    body_V : (nb, 3) float64, m
    body_F : (mb, 3) int64
    clearance_m : float

    Returns
    -------
    P : (n, 3) float64
        the moved positions.
    sd : (n,) float64
        their signed distances to the body.
    moved : int
        the number of vertex pushes.
    inside0 : (n,) bool
        the vertices inside the body before the push.
    crossing : (k, 2) int64
        the edges that still pass through the body (a point at 1/4, 1/2 or
        3/4 of the edge inside).
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(body_V.astype(np.float32)), o3d.core.Tensor(body_F.astype(np.uint32)))
    spread = _spreader(faces, len(P))
    P, moved, inside0 = _push_along_panel_normals(scene, P, faces, clearance_m, iterations, spread)
    sd = scene_signed_distance(scene, P)
    if (sd < 0).any():
        # a vertex still inside after them (its normal along the skin, so
        # the push along it stalls: dress_loose at 5k on banana and pear)
        # goes out along the skin's own normal, the neighbours after it
        P, sd, more = _push_along_skin_normals(scene, P, sd, clearance_m, iterations, spread)
        moved += more
    crossing = edges_through_body(scene, P, faces)
    if inside0 is None:
        inside0 = sd < 0
    return P, sd, moved, inside0, crossing


def _spreader(faces, n):
    """``spread(D, bad)``: the displacements ``D`` (n, 3) of the pushed
    vertices ``bad`` spread to their neighbours (8 halving averaging
    rounds), kept in full at the pushed vertices."""
    E = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    A = sp.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n)).tocsr()
    A = ((A + A.T) > 0).astype(np.float64)
    deg = np.maximum(np.asarray(A.sum(axis=1)).ravel(), 1)

    def spread(D, bad):
        for _k in range(8):
            Ds = (A @ D) / deg[:, None]
            D = np.where(bad[:, None], D, 0.5 * Ds)
        return D

    return spread


def _away_from_body(scene, P, sd):
    """Unit vectors (n, 3) from the closest body point to each vertex (out
    of the body for the vertices inside it)."""
    import open3d as o3d

    cp = scene.compute_closest_points(o3d.core.Tensor(P.astype(np.float32)))["points"].numpy().astype(np.float64)
    dirn = (P - cp) * np.sign(sd)[:, None]
    nrm = np.linalg.norm(dirn, axis=1)
    nrm[nrm == 0] = 1.0
    dirn /= nrm[:, None]
    return dirn


def _push_along_panel_normals(scene, P, faces, clearance_m, iterations, spread):
    """The first pushes: ``(P, moved, inside0)``, ``inside0`` None when
    ``iterations`` is 0."""
    moved = 0
    inside0 = None
    for _ in range(iterations):
        sd = scene_signed_distance(scene, P)
        if inside0 is None:
            inside0 = sd < 0
        bad = sd < 0.25 * clearance_m
        if not bad.any():
            break
        moved += int(bad.sum())
        dirn = _away_from_body(scene, P, sd)
        # move along the panel's own normal (towards the side away from the
        # body): a move in the panel's plane would fold its triangles
        vn = _vertex_normals(P, faces)
        cosv = (vn * dirn).sum(axis=1)
        sgn = np.where(cosv >= 0, 1.0, -1.0)
        amount = (0.5 * clearance_m - sd) / np.maximum(np.abs(cosv), 0.3)
        amount = np.minimum(amount, 2.0 * clearance_m)
        D = np.zeros_like(P)
        D[bad] = (amount * sgn)[bad, None] * vn[bad]
        P = P + spread(D, bad)
    return P, moved, inside0


def _push_along_skin_normals(scene, P, sd, clearance_m, iterations, spread):
    """The pushes along the direction to the closest body point, until no
    vertex is inside: ``(P, sd, moved)``."""
    moved = 0
    for _ in range(iterations):
        bad = sd < 0.25 * clearance_m
        dirn = _away_from_body(scene, P, sd)
        D = np.zeros_like(P)
        D[bad] = np.minimum(0.5 * clearance_m - sd, 2.0 * clearance_m)[bad, None] * dirn[bad]
        P = P + spread(D, bad)
        moved += int(bad.sum())
        sd = scene_signed_distance(scene, P)
        if not (sd < 0).any():
            break
    return P, sd, moved


def edges_through_body(scene, P, faces):
    """The mesh edges (k, 2) with a point at 1/4, 1/2 or 3/4 inside the body."""
    E = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    Eu = np.unique(np.sort(E, axis=1), axis=0)
    Q = np.concatenate([P[Eu[:, 0]] * (1 - t) + P[Eu[:, 1]] * t for t in (0.25, 0.5, 0.75)])
    de = scene_signed_distance(scene, Q)
    return Eu[de.reshape(3, -1).min(axis=0) < 0]
