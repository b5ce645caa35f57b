"""Garment-to-body correspondence by nearest triangle centroid (section 3.2
of the seed paper).

Pass 1: for every body triangle j, the garment triangle k whose centroid is
nearest to j's centroid; the pairs ``[j, k]`` carry one garment transform
to each body triangle and so build ``D_i`` (Eq. 7).

Pass 2: for every garment triangle k, the body triangle whose centroid is
nearest; this is what maps a (new) garment's triangles onto the body when a
model is applied.  (The paper lets only the garment triangles unmatched in
pass 1 take their nearest body triangle; taking the nearest body triangle for
every garment triangle gives the same result for those, and for the matched
ones picks the body triangle nearest to them rather than an arbitrary one of
the body triangles that chose them.)

Validity (silent in the paper): a body triangle whose nearest garment
centroid is farther than ``max_distance`` (the head under a T-shirt) is not
covered by the garment; its entry of ``D_i`` is marked missing.

Both passes use :class:`scipy.spatial.cKDTree` on triangle centroids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from gst_filters.errors import BadParameterError
from gst_filters.geometry.mesh import validate_mesh

__all__ = [
    "Correspondence",
    "face_centroids",
    "garment_body_correspondence",
    "body_transform_field",
    "VARIANTS",
    "face_to_vertex_mean",
]

#: how a body triangle's transform is taken from the garment's (see
#: :func:`body_transform_field`)
VARIANTS = ("pass1", "averaged")
#: cKDTree options (measured fastest for centroids of surface meshes)
TREE_OPTIONS = {"leafsize": 32, "balanced_tree": False, "compact_nodes": False}


def face_centroids(V, F) -> np.ndarray:
    """Triangle centroids, (m, 3) float64 (the same bits as
    ``V[F].mean(axis=1)``, in less than half the time)."""
    return (V[F[:, 0]] + V[F[:, 1]] + V[F[:, 2]]) / 3.0


@dataclass
class Correspondence:
    """Result of :func:`garment_body_correspondence`.

    Attributes
    ----------
    body_to_garment : (t_b,) int64
        pass 1: nearest garment triangle of each body triangle (-1 beyond
        ``max_distance`` in a bounded search).
    body_distance : (t_b,) float64
        centroid distance of each pass-1 pair.
    garment_to_body : (t_g,) int64
        pass 2: nearest body triangle of each garment triangle.
    garment_distance : (t_g,) float64
        centroid distance of each pass-2 pair.
    body_valid : (t_b,) bool
        ``body_distance <= max_distance``: the body triangle is covered.
    max_distance : float
    """

    body_to_garment: np.ndarray
    body_distance: np.ndarray
    garment_to_body: np.ndarray
    garment_distance: np.ndarray
    body_valid: np.ndarray
    max_distance: float

    @property
    def covered_count(self) -> np.ndarray:
        """(t_b,) int: number of garment triangles mapped to each body
        triangle by pass 2."""
        return np.bincount(self.garment_to_body, minlength=self.body_to_garment.shape[0])


def garment_body_correspondence(
    V_body,
    F_body,
    V_garment,
    F_garment,
    *,
    max_distance: float = 0.08,
    body_tree=None,
    bounded: bool = False,
    pass2=None,
) -> Correspondence:
    """Both passes of the nearest-centroid correspondence.

    Parameters
    ----------
    V_body : (n_b, 3) float, F_body : (t_b, 3) int
        the standard body.
    V_garment : (n_g, 3) float, F_garment : (t_g, 3) int
        the standard garment (A_i, or a new garment).
    max_distance : float
        body triangles whose nearest garment centroid is farther are not
        covered (``body_valid`` False).  Metres for our meshes.
    body_tree : cKDTree, optional
        a tree on the body's centroids, to reuse across garments.
    bounded : bool
        search pass 1 only within ``max_distance`` (faster): body triangles
        beyond get ``body_to_garment = -1`` and ``body_distance = inf``
        (they are not covered either way).
    pass2 : (garment_to_body, garment_distance), optional
        pass 2 where it is known already (the query of the garment's
        centroids in ``body_tree``).

    Returns
    -------
    Correspondence
    """
    V_body, F_body = validate_mesh(V_body, F_body, "correspondence, body")
    V_garment, F_garment = validate_mesh(V_garment, F_garment, "correspondence, garment")
    cb = face_centroids(V_body, F_body)
    cg = face_centroids(V_garment, F_garment)
    tree_b = body_tree if body_tree is not None else cKDTree(cb, **TREE_OPTIONS)
    tree_g = cKDTree(cg, **TREE_OPTIONS)
    if bounded:
        # far body triangles are invalid anyway: skip their (slow) exact search
        d1, k1 = tree_g.query(cb, k=1, distance_upper_bound=float(max_distance) * (1 + 1e-12), workers=-1)
        far = ~np.isfinite(d1)
        k1 = np.where(far, -1, k1)
    else:
        d1, k1 = tree_g.query(cb, k=1, workers=-1)
    if pass2 is None:
        d2, k2 = tree_b.query(cg, k=1, workers=-1)
    else:
        k2, d2 = pass2
    return Correspondence(
        body_to_garment=np.asarray(k1, dtype=np.int64),
        body_distance=np.asarray(d1, dtype=np.float64),
        garment_to_body=np.asarray(k2, dtype=np.int64),
        garment_distance=np.asarray(d2, dtype=np.float64),
        body_valid=np.asarray(d1 <= max_distance),
        max_distance=float(max_distance),
    )


def body_transform_field(corr: Correspondence, Q, Q_valid=None, *, variant: str = "pass1"):
    """One garment transform per body triangle: the entries ``q_ji`` of
    ``D_i`` (Eq. 7) and their validity.

    Parameters
    ----------
    corr : Correspondence
        of the standard body and the standard garment A_i.
    Q : (t_g, 3, 3) float
        per-garment-triangle transforms A_i -> B_i (:func:`affine_transforms`).
    Q_valid : (t_g,) bool, optional
        False for degenerate garment triangles.
    variant : {"pass1", "averaged"}
        ``"pass1"``: body triangle j takes the transform of its pass-1
        garment triangle (the paper).  ``"averaged"``: the mean transform of
        all valid garment triangles that pass 2 maps onto j; where none
        maps there, the pass-1 transform.

    Returns
    -------
    D : (t_b, 3, 3) float64
    valid : (t_b,) bool
        covered (``corr.body_valid``) and taken from a non-degenerate triangle.
    """
    if variant not in VARIANTS:
        raise BadParameterError(f"correspondence variant '{variant}' is not one of " + ", ".join(VARIANTS))
    Q = np.asarray(Q, dtype=np.float64)
    tg = Q.shape[0]
    Qv = np.ones(tg, dtype=bool) if Q_valid is None else np.asarray(Q_valid, dtype=bool)
    k1 = corr.body_to_garment
    far = k1 < 0
    k1 = np.where(far, 0, k1)
    D = Q[k1].copy()
    D[far] = np.eye(3)
    valid = corr.body_valid & Qv[k1] & ~far
    if variant == "averaged":
        tb = k1.shape[0]
        rows = corr.garment_to_body[Qv]
        cols = np.flatnonzero(Qv)
        S = sp.csr_matrix((np.ones(rows.shape[0]), (rows, cols)), shape=(tb, tg))
        cnt = np.asarray(S.sum(axis=1)).ravel()
        has = cnt > 0
        avg = (S @ Q.reshape(tg, 9)).reshape(tb, 3, 3)
        D[has] = avg[has] / cnt[has, None, None]
        D[far & ~has] = np.eye(3)
        valid = corr.body_valid & (has | (Qv[k1] & ~far))
    return D, valid


def face_to_vertex_mean(F, n_vertices: int, values, weights=None) -> np.ndarray:
    """Mean of a per-face scalar over the faces around each vertex, (n,)
    float64 (0 for isolated vertices or where all weights are 0)."""
    values = np.asarray(values, dtype=np.float64)
    w = np.ones(F.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    idx = F.reshape(-1)
    num = np.bincount(idx, weights=np.repeat(values * w, 3), minlength=n_vertices)
    den = np.bincount(idx, weights=np.repeat(w, 3), minlength=n_vertices)
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
