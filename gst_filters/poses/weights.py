"""Skin weights carried from a rigged body to a garment on it.

The idea of Abdrashitov et al. 2023 ("Robust skin weights transfer via
weight inpainting"): bind only the garment vertices whose closest point on
the body is a trustworthy match, and fill in every other vertex by a smooth
interpolation over the garment's own surface.

1. **Closest point.**  Every garment vertex finds its closest point on the
   body surface (open3d's ``RaycastingScene``); the body's per-vertex weights,
   as dense vectors over the bones, are interpolated there barycentrically.
2. **The match test.**  A vertex is *matched* where that point is within
   ``max_distance`` (metres) and the garment's vertex normal and the body's
   (interpolated vertex normal) agree within ``max_angle_deg``.  The garment
   normal's sign is ignored (``|cos|``): a garment's orientation towards the
   body is not known.  The distance is absolute, not a fraction of the
   garment's size: it is the ease between cloth and skin, which does not
   grow with a garment's length (a gown is twice a T-shirt's diagonal, its
   bodice is no looser).  5 cm holds a fitted or semi-fitted garment's
   body-hugging parts and refuses what hangs free: a flared skirt below the
   hips, the hem of a long dress between the legs, a loose sleeve's end.
   35 degrees refuses a fold's flanks and the cloth that bridges a hollow
   (5 cm and 35 degrees match 81 % of the semi-fitted T-shirt on the pear
   body, 67 % of the shift dress, 40 % of the A-line gown; 45 degrees
   matched more and stretched three of the four garments a little more
   under the thigh lift below).
3. **Inpainting.**  The unmatched vertices minimise the Dirichlet energy
   ``trace(W^T L W)`` of the garment (cotangent Laplacian ``L``) with the
   matched vertices' weights fixed: one sparse factorisation, one
   right-hand side per bone that occurs among the matched vertices (a bone
   no matched vertex uses cannot appear).  The solution is the harmonic
   extension: smooth, and on a free boundary (a hem) constant along the
   boundary's normal, so the unmatched lower skirt carries the weights of
   the hip band above it, not a left-or-right choice between the legs.
4. **Jumps.**  Where the garment spans a gap of the body, the closest
   point jumps from one body part to another between neighbouring garment
   vertices: across the strip of a skirt between the thighs, each side
   matched to its own leg, or under an arm, between sleeve and side.  A
   tight seam of left-leg and right-leg weights there tears the cloth as
   soon as one leg moves.  A garment edge is a jump where its ends' closest
   body points are more than ``jump_ratio`` times its length apart and the
   body's weights there differ (at least 10 % of the weight on other
   bones); the matches within ``blend_radius`` of a jump (along the
   garment's edges) are refused, so the inpainting blends the two sides
   over a band about twice that wide.  On the pear body with its left thigh
   lifted 40 degrees forward, the largest edge stretch of the 18k-vertex
   shift dress is 32 with plain closest-point weights, 2.2 with the match
   test and inpainting alone, 1.9 with the jump bands (the body's own skin:
   2.7); under a 70-degree arm raise 19.5, 6.4 and 2.1 (the body: 4.3).
   The bands take matched vertices away (the dress's matched fraction
   0.67 -> 0.50): a wider radius blends more and binds less.
5. **Clean-up.**  Clamp to [0, 1], keep the ``k`` largest weights of each
   vertex (ties to the lower bone index), renormalise.

Loose cloth is not pulled towards the pelvis: a screening term towards the
root bone's one-hot weights on the unmatched vertices, as strong as the
vertex is far from the body, made the thigh-lift stretch of that dress
worse (2.5 with a 10 cm screening length, 8.2 with 1 cm), as it puts a
second seam where the pull sets in; the harmonic extension already carries
the hip band's weights, which are mostly the pelvis's and the spine's,
down the free skirt.

A connected component of the garment with no matched vertex (a separate
pocket, a belt floating off the body) takes the closest-point weights for
all its vertices; so does a vertex whose inpainted weights all clamp to 0.
Everything is deterministic: the same meshes give the same bytes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.geometry.mesh import face_normals, validate_mesh, vertex_components
from gst_filters.geometry.sparse_solve import factorize

__all__ = [
    "MAX_DISTANCE",
    "MAX_ANGLE_DEG",
    "JUMP_RATIO",
    "BLEND_RADIUS",
    "SkinWeights",
    "transfer_skin_weights",
    "closest_point_weights",
    "cotangent_laplacian",
    "vertex_normals",
    "dense_weights",
    "sparse_top_k",
    "closest_point_jumps",
]

#: metres: farther from the body, a garment vertex's closest-point weights are refused
MAX_DISTANCE = 0.05
#: degrees: a wider angle between garment and body normals refuses the match
MAX_ANGLE_DEG = 35.0
#: a garment edge whose closest body points are farther apart than this many times its length is a jump
JUMP_RATIO = 3.0
#: metres: the band around a jump whose matches are refused and inpainted
BLEND_RADIUS = 0.10


@dataclass
class SkinWeights:
    """A garment's skinning weights.

    Attributes
    ----------
    bones : (g, k) int64
        bone indices of each garment vertex (0 where the weight is 0).
    weights : (g, k) float64
        their weights, each row in [0, 1] and summing to 1, largest first.
    matched : (g,) bool
        the vertices bound by their closest body point (the others inpainted
        or, in a component without any match, given the closest point's
        weights all the same).
    stats : dict
        ``vertices``, ``matched``, ``matched_fraction``, ``refused_at_jumps``
        (matches the jump bands refused), ``jump_edges``, ``inpainted``
        (vertex count), ``closest_filled`` (vertices of components without a
        match), ``components``, ``bones_used``, ``distance_mean`` /
        ``distance_p95`` / ``distance_max`` (metres, garment vertex to body
        surface), and the settings ``max_distance``, ``max_angle_deg``,
        ``jump_ratio``, ``blend_radius``, ``k``.
    """

    bones: np.ndarray
    weights: np.ndarray
    matched: np.ndarray
    stats: dict = field(default_factory=dict)

    def dominant(self) -> tuple[np.ndarray, np.ndarray]:
        """``(bone, weight)`` of each vertex's heaviest bone, (g,) each."""
        j = np.argmax(self.weights, axis=1)
        r = np.arange(len(j))
        return self.bones[r, j], self.weights[r, j]


def dense_weights(bones, weights, n_bones: int) -> np.ndarray:
    """(n, n_bones) float64 dense weights of ``(n, k)`` bone indices and weights."""
    bones = np.asarray(bones, dtype=np.int64)
    weights = np.asarray(weights, dtype=np.float64)
    W = np.zeros((bones.shape[0], int(n_bones)))
    np.add.at(W, (np.repeat(np.arange(bones.shape[0]), bones.shape[1]), bones.reshape(-1)), weights.reshape(-1))
    return W


def sparse_top_k(W, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` largest entries of each row of a dense ``(n, b)`` matrix:
    ``(bones (n, k) int64, weights (n, k) float64)``, largest first, ties to
    the lower bone index; zero entries get bone 0."""
    W = np.asarray(W, dtype=np.float64)
    k = int(k)
    order = np.argsort(-W, axis=1, kind="stable")[:, :k]
    vals = np.take_along_axis(W, order, axis=1)
    if vals.shape[1] < k:  # fewer bones than k
        pad = k - vals.shape[1]
        order = np.pad(order, ((0, 0), (0, pad)))
        vals = np.pad(vals, ((0, 0), (0, pad)))
    order = np.where(vals > 0, order, 0)
    return order.astype(np.int64), vals


def vertex_normals(V, F) -> np.ndarray:
    """(n, 3) area-weighted unit vertex normals (zero for a vertex of no
    face or of zero-area faces only)."""
    N, norms = face_normals(V, F)
    C = N * norms[:, None]  # twice the area times the unit normal
    out = np.zeros_like(V)
    for j in range(3):
        np.add.at(out, F[:, j], C)
    ln = np.linalg.norm(out, axis=1)
    ok = ln > 0
    out[ok] /= ln[ok, None]
    return out


def cotangent_laplacian(V, F) -> sp.csr_matrix:
    """The cotangent Laplacian ``L`` (symmetric, positive semi-definite:
    positive diagonal, ``(cot a + cot b) / 2`` off it, negated).

    A triangle of (near) zero area adds no cotangent weights, which would
    cut its vertices off; a uniform graph Laplacian over all edges, scaled
    by 1e-8, keeps every edge a (weak) link, so that the Dirichlet problem
    of a connected component with a fixed vertex is positive definite."""
    n = V.shape[0]
    i, j, m = F[:, 0], F[:, 1], F[:, 2]
    e_i, e_j, e_m = V[m] - V[j], V[i] - V[m], V[j] - V[i]  # edge opposite each corner
    dbl = np.linalg.norm(np.cross(e_j, e_m), axis=1)  # twice the area
    scale = np.maximum.reduce([np.einsum("ij,ij->i", e, e) for e in (e_i, e_j, e_m)])
    ok = dbl > 1e-12 * np.maximum(scale, 1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, dbl, 1.0), 0.0)
    cots = [
        -np.einsum("ij,ij->i", e_j, e_m) * inv,  # angle at i, opposite edge (j, m)
        -np.einsum("ij,ij->i", e_m, e_i) * inv,  # at j, opposite (m, i)
        -np.einsum("ij,ij->i", e_i, e_j) * inv,  # at m, opposite (i, j)
    ]
    a = np.concatenate([j, m, i])
    b = np.concatenate([m, i, j])
    w = 0.5 * np.concatenate(cots) + 1e-8
    rows, cols = np.concatenate([a, b]), np.concatenate([b, a])
    W = sp.csr_matrix((np.concatenate([w, w]), (rows, cols)), shape=(n, n))
    return (sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W).tocsr()


def _barycentric(P, A, B, C) -> np.ndarray:
    """(k, 3) barycentric coordinates of points ``P`` (on their triangles)
    clipped to the triangle."""
    v0, v1, v2 = B - A, C - A, P - A
    d00 = np.einsum("ij,ij->i", v0, v0)
    d01 = np.einsum("ij,ij->i", v0, v1)
    d11 = np.einsum("ij,ij->i", v1, v1)
    d20 = np.einsum("ij,ij->i", v2, v0)
    d21 = np.einsum("ij,ij->i", v2, v1)
    den = d00 * d11 - d01 * d01
    safe = np.where(np.abs(den) > 0, den, 1.0)
    v = np.where(np.abs(den) > 0, (d11 * d20 - d01 * d21) / safe, 0.0)
    w = np.where(np.abs(den) > 0, (d00 * d21 - d01 * d20) / safe, 0.0)
    bc = np.clip(np.stack([1.0 - v - w, v, w], axis=1), 0.0, None)
    s = bc.sum(axis=1, keepdims=True)
    return np.where(s > 0, bc / np.where(s > 0, s, 1.0), 1.0 / 3.0)


def closest_point_weights(body_V, body_F, W_body, P):
    """The body's dense weights at the closest body point of each of ``P``.

    Returns
    -------
    W : (k, b) float64
        barycentric interpolation of ``W_body`` (n, b).
    points : (k, 3) float64
        the closest points.
    distance : (k,) float64
    normal : (k, 3) float64
        the body's interpolated unit vertex normal there.
    """
    query = SurfaceQuery(body_V, body_F, what="skin weights: body")
    pts, _, tri = query.closest(P)
    corners = body_F[tri]
    bc = _barycentric(pts, body_V[corners[:, 0]], body_V[corners[:, 1]], body_V[corners[:, 2]])
    W = np.einsum("kj,kjb->kb", bc, W_body[corners])
    Nb = vertex_normals(body_V, body_F)
    nrm = np.einsum("kj,kjc->kc", bc, Nb[corners])
    ln = np.linalg.norm(nrm, axis=1)
    nrm /= np.where(ln > 0, ln, 1.0)[:, None]
    return W, pts, np.linalg.norm(np.asarray(P, dtype=np.float64) - pts, axis=1), nrm


def _check_inputs(body_V, body_F, body_bones, body_weights, garment_V, garment_F, k, max_distance, max_angle_deg):
    body_V, body_F = validate_mesh(body_V, body_F, "skin weights: body")
    garment_V, garment_F = validate_mesh(garment_V, garment_F, "skin weights: garment")
    body_bones = np.asarray(body_bones)
    body_weights = np.asarray(body_weights, dtype=np.float64)
    if body_bones.ndim != 2 or body_bones.shape != body_weights.shape or len(body_bones) != len(body_V):
        raise BadMeshError(
            f"skin weights: the body has {len(body_V)} vertices but bone indices {body_bones.shape} "
            f"and weights {body_weights.shape} (one row of each per body vertex)"
        )
    if not np.issubdtype(body_bones.dtype, np.integer) or (body_bones.size and body_bones.min() < 0):
        raise BadMeshError("skin weights: the body's bone indices must be integers >= 0")
    if not np.isfinite(body_weights).all() or (body_weights < 0).any():
        raise BadMeshError("skin weights: the body's weights must be finite and >= 0")
    if int(k) < 1:
        raise BadParameterError(f"skin weights: k (bones per vertex) must be >= 1, got {k}")
    if not max_distance >= 0:
        raise BadParameterError(f"skin weights: max_distance must be >= 0 metres, got {max_distance}")
    if not 0 <= max_angle_deg <= 90:
        raise BadParameterError(f"skin weights: max_angle_deg must be in [0, 90], got {max_angle_deg}")
    return body_V, body_F, body_bones.astype(np.int64), body_weights, garment_V, garment_F


def _inpaint(L, W, known, cols):
    """Harmonic extension of ``W[known][:, cols]`` to the other vertices:
    the (u, len(cols)) weights of the unknown vertices, in index order."""
    free = np.flatnonzero(~known)
    fixed = np.flatnonzero(known)
    Lf = L[free]
    rhs = -(Lf[:, fixed] @ W[np.ix_(fixed, cols)])
    return factorize(Lf[:, free].tocsc()).solve(np.ascontiguousarray(rhs))


def _edges(F) -> np.ndarray:
    """(e, 2) the unique undirected edges of the faces, sorted."""
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    n = np.int64(F.max()) + 1
    key = np.unique(e[:, 0] * n + e[:, 1])
    return np.stack([key // n, key % n], axis=1)


def closest_point_jumps(V, E, points, W, *, ratio: float, min_change: float = 0.1) -> np.ndarray:
    """(e,) bool: the garment edges across which the closest-point map
    jumps: their ends' closest body points are more than ``ratio`` times
    the edge's length apart (the garment spans a gap of the body, between
    the legs, under an arm) and the body's weights there differ (half their
    L1 distance, the share of the weight on other bones, over ``min_change``)."""
    length = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    gap = np.linalg.norm(points[E[:, 0]] - points[E[:, 1]], axis=1)
    change = 0.5 * np.abs(W[E[:, 0]] - W[E[:, 1]]).sum(axis=1)
    return (gap > ratio * length) & (change > min_change)


def _band(V, E, seeds, radius: float) -> np.ndarray:
    """(n,) bool: the vertices within ``radius`` (metres along the edges) of a seed."""
    n = V.shape[0]
    out = np.zeros(n, dtype=bool)
    out[seeds] = True
    if radius <= 0 or not seeds.size:
        return out
    # (a zero length would read as no edge)
    length = np.maximum(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1), 1e-12)
    G = sp.csr_matrix((length, (E[:, 0], E[:, 1])), shape=(n, n))
    d = dijkstra(G, directed=False, indices=seeds, limit=radius, min_only=True)
    return out | np.isfinite(d)


def _solve(L, W_close, comp, matched):
    """``(W (g, b), solved (g,) bool, closest_filled (g,) bool)``: the
    matched vertices' closest-point weights, the others' inpainted, the
    closest point's throughout a component without a match."""
    has_match = np.zeros(comp.max() + 1, dtype=bool)
    has_match[comp[matched]] = True
    closest_filled = ~has_match[comp]
    W = W_close.copy()
    solve = ~matched & ~closest_filled
    if solve.any():
        cols = np.flatnonzero(W_close[matched].max(axis=0) > 0)
        W[solve] = 0.0
        W[np.ix_(np.flatnonzero(solve), cols)] = np.clip(_inpaint(L, W, ~solve, cols), 0.0, 1.0)
    return W, solve, closest_filled


def _refuse_jumps(V, E, jump, matched, comp, radius: float) -> np.ndarray:
    """The matched set without the vertices within ``radius`` of a jump
    edge (a component keeps its matches where the band would take them all)."""
    if not jump.any():
        return matched
    out = matched & ~_band(V, E, np.unique(E[jump]), radius)
    kept = np.zeros(comp.max() + 1, dtype=bool)
    kept[comp[out]] = True
    return np.where(kept[comp], out, matched)


def transfer_skin_weights(
    body_V,
    body_F,
    body_bones,
    body_weights,
    garment_V,
    garment_F,
    *,
    max_distance: float = MAX_DISTANCE,
    max_angle_deg: float = MAX_ANGLE_DEG,
    k: int = 9,
    jump_ratio: float = JUMP_RATIO,
    blend_radius: float = BLEND_RADIUS,
) -> SkinWeights:
    """Skin weights for a garment on a rigged body (module notes).

    Parameters
    ----------
    body_V : (n, 3) float, body_F : (m, 3) int
        the body in the pose its weights belong to (the A-pose), metres.
    body_bones : (n, j) int, body_weights : (n, j) float
        each body vertex's bones and weights.
    garment_V : (g, 3) float, garment_F : (f, 3) int
        the garment on that body (any number of components, open or closed,
        either orientation).
    max_distance : float
        metres: farther closest points are refused (``np.inf``: none is).
    max_angle_deg : float
        the largest angle between the garment's vertex normal (either sign)
        and the body's normal at the closest point (90: none is refused).
    k : int
        bones kept per garment vertex.
    jump_ratio : float
        a garment edge whose ends' closest body points are more than this
        many times its length apart is a jump (``np.inf``: none is).
    blend_radius : float
        metres along the garment's edges: the band around a jump whose
        matches are refused (0: only the jump's own vertices).

    Returns
    -------
    SkinWeights

    Raises
    ------
    BadMeshError
        a bad mesh, or body weights that do not match the body.
    BadParameterError
        a setting out of range.
    """
    body_V, body_F, body_bones, body_weights, garment_V, garment_F = _check_inputs(
        body_V, body_F, body_bones, body_weights, garment_V, garment_F, k, max_distance, max_angle_deg
    )
    if not (jump_ratio >= 1 and blend_radius >= 0):
        raise BadParameterError(
            f"skin weights: jump_ratio must be >= 1 and blend_radius >= 0, got {jump_ratio} and {blend_radius}"
        )
    W_body = dense_weights(body_bones, body_weights, int(body_bones.max()) + 1)
    W_close, pts, dist, nb = closest_point_weights(body_V, body_F, W_body, garment_V)
    cos = np.abs(np.einsum("ij,ij->i", vertex_normals(garment_V, garment_F), nb))
    matched = (dist <= max_distance) & (cos >= np.cos(np.deg2rad(max_angle_deg)) - 1e-12)
    first = int(matched.sum())
    comp = vertex_components(garment_F, garment_V.shape[0])
    E = _edges(garment_F)
    # the jumps where the garment is near the body (a far hem's closest
    # points jump too, but it has no matches to refuse)
    jump = closest_point_jumps(garment_V, E, pts, W_close, ratio=jump_ratio)
    jump &= dist[E].min(axis=1) <= max_distance
    matched = _refuse_jumps(garment_V, E, jump, matched, comp, blend_radius)
    W, solve, closest_filled = _solve(cotangent_laplacian(garment_V, garment_F), W_close, comp, matched)
    bones, weights = _finish(W, W_close, k)
    stats = _stats(matched, first, jump, solve, closest_filled, comp, bones, weights, dist)
    stats.update(
        max_distance=float(max_distance),
        max_angle_deg=float(max_angle_deg),
        jump_ratio=float(jump_ratio),
        blend_radius=float(blend_radius),
        k=int(k),
    )
    return SkinWeights(bones=bones, weights=weights, matched=matched, stats=stats)


def _stats(matched, first, jump, solve, closest_filled, comp, bones, weights, dist) -> dict:
    return {
        "vertices": int(matched.size),
        "matched": int(matched.sum()),
        "matched_fraction": float(matched.mean()),
        "refused_at_jumps": first - int(matched.sum()),
        "jump_edges": int(jump.sum()),
        "inpainted": int(solve.sum()),
        "closest_filled": int(closest_filled.sum()),
        "components": int(comp.max() + 1),
        "bones_used": int(np.unique(bones[weights > 0]).size),
        "distance_mean": float(dist.mean()),
        "distance_p95": float(np.percentile(dist, 95)),
        "distance_max": float(dist.max()),
    }


def _finish(W, W_close, k: int):
    """The ``k`` largest of each row, renormalised (a row with nothing
    left takes the closest point's weights)."""
    bones, weights = sparse_top_k(W, k)
    s = weights.sum(axis=1)
    empty = s <= 1e-12
    if empty.any():
        bones[empty], weights[empty] = sparse_top_k(W_close[empty], k)
        s = weights.sum(axis=1)
    return bones, weights / s[:, None]
