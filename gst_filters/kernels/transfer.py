"""Fit prediction: apply a deformation model to a new standard garment
(section 2 (4) of the seed paper, METHOD.md step 4).

1. **Per-triangle targets.**  Every garment triangle k takes the transform
   ``T_k = D[b(k)]`` of its pass-2 body triangle ``b(k)`` (nearest centroid on
   the standard body, :mod:`.correspondence`), where ``D`` (one 3x3 per body
   triangle) is chosen by ``mode`` (:data:`MODES`):

   ``"mean"``       the model's mean ``Phi_bar`` (beta = 0);
   ``"predicted"``  ``Phi_bar + C_x^T beta`` with beta predicted from the
                    garment's looseness features (ridge regression stored in
                    the model);
   ``"body"``       the body's own transform (Eq. 4 on standard -> target body);
   ``"identity"``   ``I`` (a check of the solver: the garment only moves with
                    the translation anchors).

2. **Vertex reconstruction** (vertex-only formulation, Botsch et al. 2006's
   gradient form of Sumner & Popovic 2004's deformation transfer).  With
   ``G`` the per-triangle gradient operator of the standard garment and
   ``P_k`` the projector onto triangle k's plane, the new vertices minimise

       E(V') = sum_k a_k || grad_k(V') - T_k P_k ||_F^2
               + lam * sum_v m_v || v' - anchor_v ||^2

   (a_k triangle areas, m_v vertex areas).  The normal equations are
   ``(L + lam M) V' = G^T A (T P) + lam M anchors`` with ``L = G^T A G`` the
   cotangent Laplacian.  The matrix depends only on the standard garment:
   :class:`GarmentSolver` factorises it once (scipy ``splu``,
   ``MMD_AT_PLUS_A`` ordering, sparse throughout) and every target body is
   three back-substitutions.

3. **Translation and drift.**  Gradients fix a shape up to a translation per
   connected component.  The anchor of vertex v is v moved by the body
   displacement at its nearest standard-body triangle j (centroid c_j, its
   twin c'_j on the target body): ``anchor_v = v + (c'_j - c_j)``.  Summing
   the normal equations over one component, the Laplacian and divergence
   terms cancel, so *each component's area-weighted centroid moves exactly
   by the area-weighted mean body displacement under it*, whatever ``lam``:
   that pins translation per component.  ``lam = 1 / anchor_length^2`` sets
   the length above which the body displacement also corrects low-frequency
   drift (inconsistent transforms integrate to a slowly bending garment);
   shorter details (folds) follow the transforms.  For a global similarity
   ``S(x) = sRx + t`` (every T_k = sR) the exact minimiser of the gradient
   term is ``S(V)`` plus a constant, and the anchors differ from ``S(v)`` by
   ``(I - sR)(v - c_j)``: the result is within
   ``||I - sR||_2 * max_v |v - c_j(v)|`` of ``S(V)``.

4. **Penetration resolution** against the target body, without
   refactorising: vertices closer than ``clearance`` to the body (or
   inside) are pushed out along the outward normal at their closest body
   point by what they lack; the push spreads to neighbouring vertices with a
   geometric falloff (``spread`` rings, factor ``falloff``), so a contact
   region lifts as a whole and folds keep their shape.  A few rounds, then a
   last projection of any vertex still inside onto ``closest point +
   clearance * normal``: no vertex ends inside the body deeper than the
   float32 precision of the query.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from scipy.spatial import cKDTree

from ..errors import BadMeshError, BadParameterError
from .affine import body_transforms, degenerate_faces
from .correspondence import face_centroids, garment_body_correspondence
from .deformation_model import MODES, BodyPair, DeformationModel, garment_features
from .fit_metrics import SurfaceQuery, inside_counts
from .mesh import validate_mesh

__all__ = [
    "MODES",
    "GarmentSolver",
    "GarmentTransfer",
    "TransferResult",
    "resolve_penetration",
    "transfer_garment",
    "result_fields",
]

#: default anchor length (metres): drift above this scale follows the body
ANCHOR_LENGTH = 0.3
#: default clearance (metres) between garment and body after resolution
CLEARANCE = 0.003


def _gradient_operator(V, F, weight_mask=None):
    """Per-triangle gradient operator G (3m x n), triangle areas and unit normals."""
    m, n = F.shape[0], V.shape[0]
    p0, p1, p2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    N = np.cross(p1 - p0, p2 - p0)
    dbl = np.linalg.norm(N, axis=1)
    ok = dbl > 0 if weight_mask is None else (weight_mask & (dbl > 0))
    Nu = np.zeros_like(N)
    Nu[ok] = N[ok] / dbl[ok, None]
    inv = np.zeros(m)
    inv[ok] = 1.0 / dbl[ok]
    # grad B_i = (n x e_i) / (2 area), e_i the edge opposite vertex i (ccw)
    E = np.stack([p2 - p1, p0 - p2, p1 - p0], axis=1)  # (m, 3, 3) edge i, comp c
    gB = np.cross(Nu[:, None, :], E) * inv[:, None, None]  # (m, 3 vertices, 3 comps)
    rows = (3 * np.arange(m)[:, None, None] + np.arange(3)[None, None, :]).repeat(3, axis=1)
    cols = np.broadcast_to(F[:, :, None], (m, 3, 3))
    G = sp.csr_matrix((gB.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * m, n))
    area = np.where(ok, 0.5 * dbl, 0.0)
    return G, area, Nu, ok


class GarmentSolver:
    """The factorised reconstruction system of one standard garment.

    Parameters
    ----------
    V : (n, 3) float, F : (m, 3) int
        the standard garment.
    anchor_length : float
        ``lam = 1 / anchor_length**2`` (see the module notes, item 3).

    Attributes
    ----------
    factor_seconds : float
        time spent building and factorising.
    degenerate : (d,) int
        garment triangles left out of the energy (zero weight).
    """

    def __init__(self, V, F, *, anchor_length: float = ANCHOR_LENGTH):
        t0 = time.perf_counter()
        V, F = validate_mesh(V, F, "garment")
        if not (anchor_length > 0 and np.isfinite(anchor_length)):
            raise BadParameterError(f"anchor_length must be > 0, got {anchor_length!r}")
        self.V, self.F = V, F
        self.n, self.m = V.shape[0], F.shape[0]
        good = ~degenerate_faces(V, F)
        if not good.any():
            raise BadMeshError(f"garment: all {self.m} triangles are degenerate")
        self.degenerate = np.flatnonzero(~good)
        G, area, Nu, ok = _gradient_operator(V, F, good)
        self.G, self.area, self.normals, self.ok = G, area, Nu, ok
        self.P = np.eye(3)[None] - Nu[:, :, None] * Nu[:, None, :]
        mass = np.bincount(F.ravel(), weights=np.repeat(area / 3.0, 3), minlength=self.n)
        floor = 1e-6 * float(mass[mass > 0].mean())
        self.mass = np.maximum(mass, floor)
        self.lam = 1.0 / float(anchor_length) ** 2
        Aw = sp.diags(np.repeat(area, 3))
        self.GtA = (G.T @ Aw).tocsr()
        K = (self.GtA @ G + sp.diags(self.lam * self.mass)).tocsc()
        self._lu = splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                        options={"SymmetricMode": True})
        self.factor_seconds = time.perf_counter() - t0

    def solve(self, T, anchors) -> np.ndarray:
        """New vertex positions.

        Parameters
        ----------
        T : (m, 3, 3) float
            target transform of every garment triangle.
        anchors : (n, 3) float
            anchor position of every vertex.

        Returns
        -------
        (n, 3) float64
        """
        T = np.asarray(T, dtype=np.float64)
        if T.shape != (self.m, 3, 3):
            raise BadParameterError(f"expected ({self.m}, 3, 3) transforms, got {T.shape}")
        anchors = np.asarray(anchors, dtype=np.float64)
        if anchors.shape != (self.n, 3):
            raise BadParameterError(f"expected ({self.n}, 3) anchors, got {anchors.shape}")
        TP = T @ self.P  # (m, 3 coords, 3 grad comps)
        g = np.transpose(TP, (0, 2, 1)).reshape(3 * self.m, 3)  # rows: grad comp, cols: coord
        rhs = self.GtA @ g + (self.lam * self.mass)[:, None] * anchors
        return self._lu.solve(np.asfortranarray(rhs))


def _neighbour_operator(F, n):
    """Row-normalised vertex adjacency (n x n, csr)."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    e = np.concatenate([e, e[:, ::-1]])
    A = sp.csr_matrix((np.ones(e.shape[0]), (e[:, 0], e[:, 1])), shape=(n, n))
    A.data[:] = 1.0
    deg = np.asarray(A.sum(axis=1)).ravel()
    return (sp.diags(1.0 / np.maximum(deg, 1)) @ A).tocsr()


def resolve_penetration(V, F, body: SurfaceQuery, *, clearance: float = CLEARANCE,
                        rounds: int = 4, spread: int = 4, falloff: float = 0.7,
                        neighbours=None) -> tuple[np.ndarray, dict]:
    """Push a garment out of a body (module notes, item 4).

    Parameters
    ----------
    V : (n, 3) float, F : (m, 3) int
        the garment.
    body : SurfaceQuery
        the (closed) body.
    clearance : float >= 0
        wanted gap between garment and body.
    rounds : int
        push rounds before the final projection.
    spread, falloff
        the push reaches ``spread`` rings of neighbours, scaled by
        ``falloff`` per ring.
    neighbours : sparse (n, n), optional
        row-normalised adjacency (reused across bodies).

    Returns
    -------
    V : (n, 3) float64
    info : dict
        ``moved`` (vertices displaced), ``projected`` (vertices that needed
        the final projection), ``max_push``.
    """
    if clearance < 0 or not np.isfinite(clearance):
        raise BadParameterError(f"clearance must be >= 0, got {clearance!r}")
    V = np.array(V, dtype=np.float64)
    n = V.shape[0]
    A = neighbours if neighbours is not None else _neighbour_operator(F, n)
    moved = np.zeros(n, dtype=bool)
    max_push = 0.0
    # first round on every vertex; later rounds only where something moved
    active = np.arange(n)
    for _ in range(int(rounds)):
        if active.size == 0:
            break
        sd, _, nrm = body.signed_distance(V[active], with_closest=True)
        need = clearance - sd
        hit = need > 1e-6 * max(clearance, 1e-3)
        if not hit.any():
            break
        push = np.zeros(n)
        push[active[hit]] = need[hit]
        direction = np.zeros((n, 3))
        direction[active[hit]] = nrm[hit]
        p = push.copy()
        d = direction.copy()
        for _ in range(int(spread)):
            p_n = falloff * (A @ p)
            d_n = A @ (d * p[:, None])
            take = p_n > p
            p = np.where(take, p_n, p)
            nd = np.linalg.norm(d_n, axis=1)
            upd = take & (nd > 0)
            d[upd] = d_n[upd] / nd[upd, None]
        sel = p > 0
        V[sel] += p[sel, None] * d[sel]
        moved |= sel
        max_push = max(max_push, float(p.max()))
        active = np.flatnonzero(sel)
    # final projection of whatever is still inside
    projected = np.zeros(n, dtype=bool)
    for _ in range(3):
        idx = np.flatnonzero(moved) if moved.any() else np.arange(n)
        sd, pts, nrm = body.signed_distance(V[idx], with_closest=True)
        bad = sd < 0
        if not bad.any():
            break
        V[idx[bad]] = pts[bad] + max(clearance, 1e-4) * nrm[bad]
        projected[idx[bad]] = True
        moved[idx[bad]] = True
    return V, {"moved": int(moved.sum()), "projected": int(projected.sum()), "max_push": max_push}


@dataclass
class TransferResult:
    """Result of one transfer.

    Attributes
    ----------
    V : (n, 3) float64
        transferred vertices (the garment's faces are unchanged).
    V_solved : (n, 3) float64
        before penetration resolution.
    mode : str
    beta : (x,) float64 or None
        coefficients used (``"predicted"`` mode).
    signed_distance : (n,) float64 or None
        of ``V`` to the target body (when collisions were resolved).
    stats : dict
        JSON-serialisable counts (inside at 0/1/2/5 mm, moved, projected).
    timings : dict
        seconds per stage: correspondence, factorisation, solve, collision.
    """

    V: np.ndarray
    V_solved: np.ndarray
    mode: str
    beta: np.ndarray | None = None
    signed_distance: np.ndarray | None = None
    stats: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)


class GarmentTransfer:
    """One standard garment on the standard body, ready to be transferred
    to any number of target bodies: correspondence and factorisation are
    done once here; :meth:`to_body` costs one body transform, three
    back-substitutions and the collision step.

    Parameters
    ----------
    V_standard_body : (n_b, 3) float, F_body : (t_m, 3) int
    V_garment : (n, 3) float, F_garment : (m, 3) int
        the new garment on the standard body.
    anchor_length : float
        see :class:`GarmentSolver`.
    """

    def __init__(self, V_standard_body, F_body, V_garment, F_garment, *,
                 anchor_length: float = ANCHOR_LENGTH):
        t0 = time.perf_counter()
        self.Vb, self.Fb = validate_mesh(V_standard_body, F_body, "standard body")
        self.Vg, self.Fg = validate_mesh(V_garment, F_garment, "garment")
        self.cb = face_centroids(self.Vb, self.Fb)
        self.tree = cKDTree(self.cb)
        _, g2b = self.tree.query(face_centroids(self.Vg, self.Fg), k=1)
        self.garment_to_body = np.asarray(g2b, dtype=np.int64)
        _, v2b = self.tree.query(self.Vg, k=1)
        self.vertex_to_body = np.asarray(v2b, dtype=np.int64)
        self.timings = {"correspondence": time.perf_counter() - t0}
        self.solver = GarmentSolver(self.Vg, self.Fg, anchor_length=anchor_length)
        self.timings["factorisation"] = self.solver.factor_seconds
        self.neighbours = _neighbour_operator(self.Fg, self.Vg.shape[0])
        self._features = {}

    def features(self, model: DeformationModel) -> np.ndarray:
        """:func:`garment_features` with the model's regions and coverage threshold."""
        # keyed by what the features depend on (not id(model): ids of freed
        # models are reused, and models differ in regions and threshold)
        key = (np.asarray(model.region_edges, dtype=np.float64).tobytes(),
               float(model.params["max_distance"]))
        if key not in self._features:
            body = BodyPair.from_arrays(self.Vb, self.Vb, self.Fb,
                                        region_edges=model.region_edges.astype(np.float64))
            corr = garment_body_correspondence(self.Vb, self.Fb, self.Vg, self.Fg,
                                               max_distance=float(model.params["max_distance"]),
                                               body_tree=self.tree)
            self._features[key] = garment_features(body, corr, self.Vg, self.Fg)
        return self._features[key]

    def body_field(self, V_target_body, *, model: DeformationModel | None = None,
                   mode: str = "mean", body_Q=None):
        """One 3x3 per body triangle for ``mode``; returns ``(D, beta)``."""
        if mode not in MODES:
            raise BadParameterError(f"mode '{mode}' is not one of " + ", ".join(MODES))
        t = self.Fb.shape[0]
        if mode == "identity":
            return np.broadcast_to(np.eye(3), (t, 3, 3)), None
        if mode == "body":
            if body_Q is None:
                body_Q = body_transforms(self.Vb, V_target_body, self.Fb).Q
            return body_Q, None
        if model is None:
            raise BadParameterError(f"mode '{mode}' needs a deformation model")
        model.check_bodies(self.Vb, self.Fb, V_target_body, self.Fb)
        if mode == "mean":
            return model.reconstruct(None), None
        beta = model.predict_coefficients(self.features(model))
        return model.reconstruct(beta), beta

    def to_body(self, V_target_body, *, model: DeformationModel | None = None,
                mode: str = "mean", clearance: float | None = CLEARANCE,
                body: SurfaceQuery | None = None) -> TransferResult:
        """Transfer the garment to one target body.

        Parameters
        ----------
        V_target_body : (n_b, 3) float
            the target body (the standard body's topology).
        model : DeformationModel, optional
            required for ``"mean"`` and ``"predicted"``; it must have been
            learned on these two bodies (else :class:`BadModelError`).
        mode : {"mean", "predicted", "body", "identity"}
        clearance : float or None
            penetration resolution with this clearance; None skips it.
        body : SurfaceQuery, optional
            a prepared query structure of the target body.
        """
        V_t, _ = validate_mesh(V_target_body, self.Fb, "target body")
        if V_t.shape != self.Vb.shape:
            raise BadMeshError(
                f"target body has {V_t.shape[0]} vertices, the standard body {self.Vb.shape[0]}: "
                "the two bodies must share one topology"
            )
        t0 = time.perf_counter()
        BQ = body_transforms(self.Vb, V_t, self.Fb).Q
        D, beta = self.body_field(V_t, model=model, mode=mode, body_Q=BQ)
        T = D[self.garment_to_body]
        j = self.vertex_to_body
        anchors = self.Vg + (face_centroids(V_t, self.Fb) - self.cb)[j]
        Vs = self.solver.solve(T, anchors)
        timings = dict(self.timings)
        timings["solve"] = time.perf_counter() - t0
        stats = {"degenerate_garment_faces": int(self.solver.degenerate.shape[0])}
        sd = None
        V = Vs
        if clearance is not None:
            t1 = time.perf_counter()
            q = body if body is not None else SurfaceQuery(V_t, self.Fb, what="target body")
            V, info = resolve_penetration(Vs, self.Fg, q, clearance=float(clearance),
                                          neighbours=self.neighbours)
            timings["collision"] = time.perf_counter() - t1
            sd = q.signed_distance(V)
            stats.update(info)
            stats.update(inside_counts(sd))
            stats["min_signed_distance"] = float(sd.min())
        return TransferResult(V=V, V_solved=Vs, mode=mode, beta=beta, signed_distance=sd,
                              stats=stats, timings=timings)


def transfer_garment(V_standard_body, V_target_body, F_body, V_garment, F_garment, *,
                     model: DeformationModel | None = None, mode: str = "mean",
                     clearance: float | None = CLEARANCE,
                     anchor_length: float = ANCHOR_LENGTH) -> TransferResult:
    """Transfer one garment to one target body in a single call (a
    :class:`GarmentTransfer` used once).  See :meth:`GarmentTransfer.to_body`."""
    if mode not in MODES:
        raise BadParameterError(f"mode '{mode}' is not one of " + ", ".join(MODES))
    if mode in ("mean", "predicted") and model is None:
        raise BadParameterError(f"mode '{mode}' needs a deformation model")
    if model is not None:
        Vb = np.asarray(V_standard_body)
        model.check_bodies(Vb, F_body, V_target_body, F_body)
    gt = GarmentTransfer(V_standard_body, F_body, V_garment, F_garment, anchor_length=anchor_length)
    return gt.to_body(V_target_body, model=model, mode=mode, clearance=clearance)


def result_fields(V_garment, F_garment, result: TransferResult) -> dict:
    """Per-vertex fields of a transferred garment, as stored on its layer or PLY.

    Returns
    -------
    dict name -> (n,) float64:
    ``fold_curvature`` (r of Eq. 15 on the transferred garment; the main
    quality), ``fold_curvature_diff`` (|r - r_standard|, Eq. 16 per vertex),
    ``displacement`` (|v' - v|), and, when collisions were resolved,
    ``body_signed_distance`` (to the target body, positive outside).
    """
    from .curvature import fold_curvature, fold_curvature_difference

    r = fold_curvature(result.V, F_garment)
    delta, _ = fold_curvature_difference(V_garment, F_garment, result.V, F_garment)
    out = {"fold_curvature": r, "fold_curvature_diff": delta,
           "displacement": np.linalg.norm(result.V - np.asarray(V_garment), axis=1)}
    if result.signed_distance is not None:
        out["body_signed_distance"] = result.signed_distance
    return out
