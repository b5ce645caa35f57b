"""A body-conditioned model: mode ``field`` for a body it was not learned on.

A per-pair model (:class:`~gst_filters.transfer.model.DeformationModel`)
holds, for every training style, how its cloth moved from the standard to
one target body: the displacement field's samples.  An
:class:`AnyBodyModel` holds those samples for every body of a *family*
(the same styles, the same samples on the standard body: each style's
standard drape), and makes the field of any other body of the standard
body's topology from them (:meth:`AnyBodyModel.for_body`):

1. **How the new body differs, in the family's terms.**  With ``U_b`` the
   displacement of family body b from the standard body (per vertex; one
   topology) and ``U_T`` the new body's, weights ``alpha_b(x)`` are fitted
   around each place x of the standard body by ridge-regularised weighted
   least squares, ``U_T(y) ~ sum_b alpha_b(x) U_b(y)`` over the body
   vertices y near x (Gaussian weights of width ``radius``; ``radius`` 0:
   one set of weights for the whole body).  Locally a pear's hip and an
   apple's waist combine into a body that is neither.
2. **The cloth moves as the family's cloth moved, beyond the body.**  At
   each sample p (on the standard drape) with ``u_b(p)`` the displacement
   of the body under it (its standard-body triangle's centroid),
   ``d_T(p) = u_T(p) + sum_b alpha_b(p) (d_b(p) - u_b(p))``: the new body's
   own displacement under the cloth plus the family's cloth-beyond-body
   motion, weighted.  For a family body (``alpha = e_b``) this is ``d_b``;
   where the family cannot express the new body (beyond its span), the
   part it cannot express still moves the cloth as the body moves.

The result is a per-pair model for (standard, new body): the field
transfer, its anchors, the solve and the collision step run unchanged.
Nothing is draped.  Only the modes that use the field (``field``) or no
model (``body``, ``identity``) apply: the per-triangle PCA of modes
``mean`` and ``predicted`` is not conditioned on the body.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from gst_filters.errors import BadModelError, BadParameterError
from gst_filters.geometry.correspondence import face_centroids
from gst_filters.transfer.field import samples_key
from gst_filters.transfer.learn import build_training_set, field_sample_indices, fit_model
from gst_filters.transfer.model import DeformationModel, mesh_hashes

__all__ = ["AnyBodyModel", "body_weights", "learn_any_body_model", "drop_styles", "DEFAULT_RADIUS", "DEFAULT_RIDGE"]

#: width (m) of the neighbourhood the family weights are fitted over
DEFAULT_RADIUS = 0.3
#: ridge of the weights' fit, relative to the mean diagonal of its Gram matrix
DEFAULT_RIDGE = 0.01
#: spacing (m) of the places where the weights are fitted (interpolated between)
_CENTRE_CELL = 0.04
#: spacing (m) of the body vertices each place's fit reads
_READ_CELL = 0.02
#: body differences well under this (m) do not set the weights
_FLOOR_M = 0.0003


def _grid_subsample(P: np.ndarray, cell: float) -> np.ndarray:
    """Indices of one point per cube of side ``cell`` (the lowest index), ascending."""
    key = np.floor(P / cell).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    return np.sort(first)


def body_weights(U_family, U_target, V_standard, *, radius: float, ridge: float):
    """The family weights around places of the standard body.

    Parameters
    ----------
    U_family : (B, n, 3) float
        each family body's displacement from the standard body.
    U_target : (n, 3) float
        the new body's.
    V_standard : (n, 3) float
    radius : float
        Gaussian width (m) of the neighbourhood; 0: one set of weights.
    ridge : float
        ridge, relative to the mean diagonal of each place's Gram matrix.

    Returns
    -------
    centres : (c, 3) float64
        the places (standard-body vertices).
    alpha : (c, B) float64
    residual : float
        the share of the new body's displacement the weights leave
        unexplained (0: within the family's span; 1: none of it).
    """
    U = np.asarray(U_family, dtype=np.float64)
    Ut = np.asarray(U_target, dtype=np.float64)
    Vs = np.asarray(V_standard, dtype=np.float64)
    B = U.shape[0]
    if radius <= 0:
        idx = np.arange(Vs.shape[0])
        centres = Vs.mean(axis=0, keepdims=True)
        groups = [(idx, np.ones(idx.size))]
    else:
        centres = Vs[_grid_subsample(Vs, _CENTRE_CELL)]
        read = _grid_subsample(Vs, _READ_CELL)
        near = cKDTree(Vs[read]).query_ball_point(centres, r=2.5 * radius)
        groups = []
        for c, nb in zip(centres, near):
            nb = read[np.sort(np.asarray(nb, dtype=np.int64))]
            w = np.exp(-np.sum((Vs[nb] - c) ** 2, axis=1) / (2.0 * radius**2))
            groups.append((nb, w))
    alpha = np.zeros((len(groups), B))
    for i, (nb, w) in enumerate(groups):
        Ub = U[:, nb, :].reshape(B, -1)  # (B, 3 m)
        w3 = np.repeat(w, 3)
        G = (Ub * w3) @ Ub.T
        h = (Ub * w3) @ Ut[nb].reshape(-1)
        # relative, and absolute: where every body differs from the standard
        # by well under a third of a millimetre the weights go to 0, not to noise
        lam = ridge * float(np.trace(G)) / B + _FLOOR_M**2 * float(w3.sum())
        alpha[i] = np.linalg.solve(G + lam * np.eye(B), h)
    explained = np.einsum("cb,bnx->cnx", alpha, U) if radius <= 0 else None
    if explained is None:
        # residual at every vertex, with the weights of its nearest place
        _, ni = cKDTree(centres).query(Vs, k=1)
        explained = np.einsum("nb,bnx->nx", alpha[ni], U)
    else:
        explained = explained[0]
    tot = float(np.sum(Ut**2))
    res = float(np.sum((Ut - explained) ** 2) / tot) if tot > 0 else 0.0
    return centres, alpha, res


@dataclass
class AnyBodyModel:
    """Mode field's samples for every body of a family.

    Attributes
    ----------
    base : DeformationModel
        the samples (points on the standard drapes, offsets, counts per
        style), the styles' features, and the standard body's facts; its
        own displacements are those of ``names[0]``.
    names : (B,) str
        the family bodies other than the standard body.
    bodies : (B, n_b, 3) float32
        their vertices (the standard body's topology).
    displacements : (B, N, 3) float32
        each sample's displacement to that body's drape of its style.
    sample_triangles : (N,) int32
        the standard-body triangle nearest each sample (its centroid).
    radius, ridge : float
        the weights' settings (:func:`body_weights`).
    imputed : (B, k) bool, optional
        the (body, style) whose drape failed: their displacements are the
        nearest body's cloth-beyond-body motion (:func:`learn_any_body_model`).
    """

    base: DeformationModel
    names: np.ndarray
    bodies: np.ndarray
    displacements: np.ndarray
    sample_triangles: np.ndarray
    radius: float = DEFAULT_RADIUS
    ridge: float = DEFAULT_RIDGE
    source: str = "<memory>"
    imputed: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._cache: dict = {}

    @property
    def style_names(self):
        return self.base.style_names

    def summary(self) -> dict:
        return {
            "kind": "any body",
            "family": [str(n) for n in self.names],
            "styles": [str(s) for s in self.base.style_names],
            "samples": int(self.displacements.shape[1]),
            "imputed": {
                str(n): [str(st) for st, m in zip(self.base.style_names, row) if m]
                for n, row in zip(self.names, self.imputed if self.imputed is not None else [])
                if row.any()
            },
            "radius": float(self.radius),
            "ridge": float(self.ridge),
        }

    def without(self, bodies=()) -> "AnyBodyModel":
        """The model learned from the family less ``bodies`` (a held-out body)."""
        keep = np.array([str(n) not in set(bodies) for n in self.names], dtype=bool)
        if not keep.any():
            raise BadParameterError("no family body left to learn from")
        return dataclasses.replace(
            self,
            names=self.names[keep],
            bodies=self.bodies[keep],
            displacements=self.displacements[keep],
            imputed=None if self.imputed is None else self.imputed[keep],
        )

    def pair_model(self, name: str, V_target, F) -> DeformationModel:
        """Family body ``name``'s own per-pair field, applied to ``V_target``
        as it is (no weights: the nearest-family-body baseline)."""
        i = [str(n) for n in self.names].index(name)
        vh, fh = mesh_hashes(V_target, F)
        return dataclasses.replace(
            self.base,
            field_displacements=self.displacements[i],
            bodies=dict(self.base.bodies, target_vertices_hash=vh, target_faces_hash=fh),
            tuning_loose=None,
            tuning_terms=None,
            tuning_anchor=None,
        )

    def nearest(self, V_target) -> tuple[str, float]:
        """The family body nearest ``V_target`` (RMS vertex distance, m)."""
        Vt = np.asarray(V_target, dtype=np.float64)
        dist = np.sqrt(np.mean(np.sum((self.bodies.astype(np.float64) - Vt[None]) ** 2, axis=2), axis=1))
        i = int(np.argmin(dist))
        return str(self.names[i]), float(dist[i])

    def check_standard(self, V_standard, F) -> None:
        """:class:`BadModelError` unless this is the standard body the model was learned on."""
        b = self.base.bodies
        V = np.asarray(V_standard)
        if V.shape[0] != b["standard_vertices"] or np.asarray(F).shape[0] != b["standard_faces"]:
            raise BadModelError(
                f"model {self.source} was learned on a standard body with {b['standard_vertices']} vertices "
                f"and {b['standard_faces']} faces; the given one has {V.shape[0]} and {np.asarray(F).shape[0]}"
            )
        vh, fh = mesh_hashes(V, F)
        if fh != b["standard_faces_hash"]:
            raise BadModelError(f"model {self.source}: the given standard body has another topology")
        if vh != b["standard_vertices_hash"]:
            raise BadModelError(
                f"model {self.source} was learned on another standard body (vertex hash "
                f"{b['standard_vertices_hash'][:12]}, given {vh[:12]})"
            )

    def for_body(self, V_standard, F, V_target, *, radius: float | None = None, ridge: float | None = None):
        """The per-pair model for (standard, ``V_target``) and what it is made of.

        Returns
        -------
        model : DeformationModel
            mode field's model for this pair (no tuning table).
        info : dict
            ``family_weights`` (each family body's mean weight),
            ``nearest_family_body``, ``outside_span`` (the share of the new
            body's displacement the family does not express, 0..1).
        """
        radius = self.radius if radius is None else float(radius)
        ridge = self.ridge if ridge is None else float(ridge)
        if radius < 0 or ridge < 0:
            raise BadParameterError(f"any-body weights: radius and ridge must be >= 0, got {radius}, {ridge}")
        Vt = np.ascontiguousarray(V_target, dtype=np.float64)
        key = (hashlib.sha1(Vt.tobytes()).hexdigest(), radius, ridge)
        if key in self._cache:
            return self._cache[key]
        self.check_standard(V_standard, F)
        Vs = np.asarray(V_standard, dtype=np.float64)
        F = np.asarray(F, dtype=np.int64)
        if Vt.shape != Vs.shape:
            raise BadModelError(
                f"model {self.source}: the target body has {Vt.shape[0]} vertices, the standard body "
                f"{Vs.shape[0]}: a body of the standard body's topology is needed (fit it first)"
            )
        U = self.bodies.astype(np.float64) - Vs[None]
        Ut = Vt - Vs
        centres, alpha, residual = body_weights(U, Ut, Vs, radius=radius, ridge=ridge)
        d = self._displacements(F, U, Ut, centres, alpha, Vs)
        base = self.base
        vh, fh = mesh_hashes(Vt, F)
        bodies = dict(base.bodies, target_vertices_hash=vh, target_faces_hash=fh)
        model = dataclasses.replace(
            base,
            field_displacements=d.astype(np.float32),
            bodies=bodies,
            tuning_loose=None,
            tuning_terms=None,
            tuning_anchor=None,
            source=f"{self.source} (for this body)",
        )
        # the samples are the base's (only their displacements differ): its
        # query structures and the key of its samples serve every body
        for cache in ("_field_trees", "_style_grids"):
            vars(model)[cache] = vars(base).setdefault(cache, {})
        vars(model)["_samples_key"] = samples_key(base)
        mean_alpha = alpha.mean(axis=0)
        near, dist = self.nearest(Vt)
        info = {
            "family_weights": {str(n): round(float(a), 4) for n, a in zip(self.names, mean_alpha)},
            "nearest_family_body": near,
            "nearest_family_rms_mm": round(dist * 1000.0, 2),
            "outside_span": round(residual, 4),
        }
        if len(self._cache) > 8:
            self._cache.clear()
        self._cache[key] = (model, info)
        return model, info

    def _displacements(self, F, U, Ut, centres, alpha, Vs) -> np.ndarray:
        """``d_T`` at every sample (step 2 of the module notes): the weights
        and the bodies' displacements per body triangle under a sample (many
        samples share one), the family's sum over the samples."""
        tri_u, inv = np.unique(np.asarray(self.sample_triangles, dtype=np.int64), return_inverse=True)
        c = face_centroids(Vs, F)[tri_u]
        if alpha.shape[0] == 1:
            a = np.broadcast_to(alpha[0], (tri_u.size, alpha.shape[1]))
        else:
            k = min(8, centres.shape[0])
            dist, ni = cKDTree(centres).query(c, k=k)
            dist = dist.reshape(tri_u.size, k)
            ni = ni.reshape(tri_u.size, k)
            w = np.exp(-((dist / _CENTRE_CELL) ** 2))
            w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
            a = np.einsum("nk,nkb->nb", w, alpha[ni])
        Ft = F[tri_u]
        u_t = Ut[Ft].mean(axis=1)  # (t_u, 3)
        u_b = U[:, Ft, :].mean(axis=2)  # (B, t_u, 3)
        body = u_t - np.einsum("nb,bnx->nx", a, u_b)  # u_T - sum_b a_b u_b, per triangle
        a_s = a[inv]
        fam = np.zeros((inv.size, 3))
        for b in range(self.displacements.shape[0]):
            fam += a_s[:, b : b + 1] * self.displacements[b]
        return body[inv] + fam


def learn_any_body_model(V_standard, F, family: dict, *, fit_kwargs: dict | None = None, log=None) -> AnyBodyModel:
    """Learn an :class:`AnyBodyModel` from a family's garment pairs.

    Parameters
    ----------
    V_standard : (n, 3) float
    F : (t, 3) int
        the standard body.
    family : dict name -> (V_body (n, 3), pairs)
        every family body other than the standard body, with its garment
        pairs (style, V_standard_drape, V_body_drape, faces) as
        :func:`~gst_filters.transfer.learn.build_training_set` takes them.
        Every style any body has is learned from; where a body lacks a
        style (its drape failed), that style's cloth-beyond-body motion
        there is the nearest body's that has it (RMS vertex distance), and
        ``imputed`` says so.
    fit_kwargs : dict, optional
        passed to :func:`~gst_filters.transfer.learn.fit_model` (the base
        model: the standard body to itself, whose samples, offsets and
        style features the field reads).

    Raises
    ------
    BadParameterError
        no family body, or no style.
    """
    if not family:
        raise BadParameterError("a model for any body needs at least one family body besides the standard body")
    names = sorted(family)
    Vs = np.asarray(V_standard, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    std: dict = {}
    for n in names:
        for p in family[n][1]:
            std.setdefault(str(p[0]), (np.asarray(p[1], dtype=np.float64), np.asarray(p[3], dtype=np.int64)))
    styles = sorted(std)
    if not styles:
        raise BadParameterError("no style is draped on a family body")
    # the base: every style's standard drape to itself (the samples, their
    # offsets, the styles' features; displacements 0)
    ts = build_training_set(Vs, Vs, F, [(s, std[s][0], std[s][0], std[s][1]) for s in styles])
    base = fit_model(ts, **(fit_kwargs or {}))
    keep = [field_sample_indices(*std[s]) for s in styles]
    bodies = np.stack([np.asarray(family[n][0], dtype=np.float64) for n in names])
    disp, have = _family_displacements(names, family, styles, std, keep)
    _, tri = cKDTree(face_centroids(Vs, F)).query(base.field_points.astype(np.float64), k=1)
    tri = np.asarray(tri, dtype=np.int64)
    _impute(disp, have, bodies, Vs, F, tri, np.asarray(base.field_counts, dtype=np.int64))
    if log is not None:
        for i, n in enumerate(names):
            miss = [s for s, h in zip(styles, have[i]) if not h]
            log(
                f"family body {n}: {len(styles) - len(miss)} styles"
                + (f" (imputed: {', '.join(miss)})" if miss else "")
            )
    return AnyBodyModel(
        base=base,
        names=np.array(names, dtype=str),
        bodies=bodies.astype(np.float32),
        displacements=disp.astype(np.float32),
        sample_triangles=tri.astype(np.int32),
        imputed=~have,
    )


def _family_displacements(names, family, styles, std, keep):
    """Each family body's sample displacements (B, N, 3) (NaN where the body
    lacks the style) and which (body, style) it has (B, k)."""
    counts = [k.size for k in keep]
    disp = np.full((len(names), int(sum(counts)), 3), np.nan)
    have = np.zeros((len(names), len(styles)), dtype=bool)
    offs = np.concatenate([[0], np.cumsum(counts)])
    for i, n in enumerate(names):
        by_style = {str(p[0]): p for p in family[n][1]}
        for j, s in enumerate(styles):
            if s not in by_style:
                continue
            VA, F_s = std[s]
            VB = np.asarray(by_style[s][2], dtype=np.float64)
            if VB.shape != VA.shape or not np.array_equal(np.asarray(by_style[s][3]), F_s):
                raise BadParameterError(
                    f"family body {n}: style {s}'s drape has another topology than its standard drape"
                )
            disp[i, offs[j] : offs[j + 1]] = VB[keep[j]] - VA[keep[j]]
            have[i, j] = True
    return disp, have


def _impute(disp, have, bodies, Vs, F, tri, counts) -> None:
    """Fill a missing (body, style) with the nearest body's cloth-beyond-body
    motion that has it, added to the body's own displacement under the
    cloth (in place)."""
    offs = np.concatenate([[0], np.cumsum(counts)])
    U = bodies - Vs[None]
    u = U[:, F[tri], :].mean(axis=2)  # (B, N, 3)
    rms = np.sqrt(np.mean(np.sum((bodies[:, None] - bodies[None]) ** 2, axis=3), axis=2))
    for j in range(have.shape[1]):
        sl = slice(offs[j], offs[j + 1])
        donors = np.flatnonzero(have[:, j])
        for i in np.flatnonzero(~have[:, j]):
            if donors.size == 0:
                disp[i, sl] = u[i, sl]  # no body has it: the cloth moves with the body
                continue
            d = donors[np.argmin(rms[i, donors])]
            disp[i, sl] = u[i, sl] + (disp[d, sl] - u[d, sl])


def drop_styles(model: DeformationModel, styles) -> DeformationModel:
    """``model`` without the training styles ``styles`` in mode field's
    parts (its samples, their counts, the styles' features): the model a
    held-out style is transferred with.  The per-triangle PCA is left as
    it is (mode field does not read it)."""
    drop = {str(s) for s in styles}
    names = [str(s) for s in model.style_names]
    keep = np.array([n not in drop for n in names], dtype=bool)
    if keep.all():
        return model
    if not keep.any():
        raise BadParameterError("no training style left to learn from")
    counts = np.asarray(model.field_counts, dtype=np.int64)
    per_sample = np.repeat(keep, counts)
    return dataclasses.replace(
        model,
        style_names=np.asarray(model.style_names)[keep],
        train_features=model.train_features[keep],
        train_coefficients=model.train_coefficients[keep],
        field_points=model.field_points[per_sample],
        field_displacements=model.field_displacements[per_sample],
        field_offsets=model.field_offsets[per_sample] if model.field_offsets.size else model.field_offsets,
        field_counts=np.asarray(model.field_counts)[keep].astype(np.int32),
        tuning_loose=None,
        tuning_terms=None,
        tuning_anchor=None,
    )
