"""Fit prediction: transfer a new standard garment to a target body
(section 2 (4) of the seed paper, METHOD.md step 4).

:class:`GarmentTransfer` prepares one standard garment once (its
correspondence to the standard body and its reconstruction system) and
:meth:`GarmentTransfer.to_body` transfers it to any target body of the
standard body's topology:

1. **Per-triangle targets.**  Every garment triangle k takes the transform
   ``T_k = D[b(k)]`` of its pass-2 body triangle ``b(k)`` (nearest centroid
   on the standard body, :mod:`gst_filters.geometry.correspondence`), ``D``
   (one 3x3 per body triangle) chosen by the mode
   (:data:`~gst_filters.transfer.params.MODES`): ``mean`` the model's mean
   ``Phi_bar`` (the paper's method, beta = 0); ``predicted`` ``Phi_bar +
   C_x^T beta`` with beta predicted from the garment's looseness; ``body``
   the body's own transform (Eq. 4 on standard -> target body);
   ``identity`` ``I`` (a check of the solver); ``field`` ``I``, with the
   anchors moved by the learned displacement field
   (:func:`~gst_filters.transfer.field.displacement_field`) at a short
   anchor length: the garment moves as the training garments' cloth moved
   at the same place, low-passed below that length, and keeps its own
   folds.
2. **Vertex reconstruction**: the least-squares fit of those transforms
   (:class:`~gst_filters.transfer.solver.GarmentSolver`), translation and
   drift pinned by the anchors.  The anchor of vertex v is v moved by the
   body displacement at the standard-body triangle that pass 2 gives one of
   its faces (``anchor_v = v + (c'_j - c_j)``, centroids on the standard
   and target body), or in mode ``field`` by the learned field.  For a
   global similarity ``S(x) = sRx + t`` (every T_k = sR) the result is
   within ``||I - sR||_2 * max_v |v - c_j(v)|`` of ``S(V)``.
3. **Penetration resolution** against the target body
   (:func:`~gst_filters.transfer.penetration.resolve_penetration`).
"""

from __future__ import annotations

import hashlib
import time
from typing import Any, cast

import numpy as np
from scipy.spatial import cKDTree

from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.geometry.affine import FrameInverse
from gst_filters.geometry.correspondence import face_centroids, garment_body_correspondence
from gst_filters.geometry.curvature import fold_curvature, fold_curvature_difference
from gst_filters.geometry.fit_metrics import SurfaceQuery, inside_counts
from gst_filters.geometry.mesh import check_garment_on_body, validate_mesh
from gst_filters.transfer.any_body import AnyBodyModel
from gst_filters.transfer.field import field_operator, mirror_symmetric, samples_key
from gst_filters.transfer.learn import BodyBands, face_regions, garment_features
from gst_filters.transfer.likeness import likeness_rows, likeness_weights, looseness_log, style_misses
from gst_filters.transfer.model import DeformationModel, mesh_hashes
from gst_filters.transfer.params import MODES, TransferParams
from gst_filters.transfer.penetration import resolve_penetration
from gst_filters.transfer.solver import GarmentSolver
from gst_filters.transfer.tuning import FIELD_TUNE_LOOSE, choose_loose

__all__ = ["GarmentTransfer", "TransferResult", "transfer_garment", "result_fields"]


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

    ``signed_distance`` of the vertices that the collision step's grid bound
    found far outside the body (not queried there) is computed, exactly, on
    first access (``fill_signed_distance``, called once with the array that
    has NaN there); so is ``stats["min_signed_distance"]`` when no vertex is
    within the contact distance (``lazy_min_signed_distance``).  The values
    are those of a full query.
    """

    def __init__(
        self,
        V,
        V_solved,
        mode,
        beta=None,
        signed_distance=None,
        stats=None,
        timings=None,
        *,
        fill_signed_distance=None,
        lazy_min_signed_distance=False,
    ):
        self.V, self.V_solved, self.mode, self.beta = V, V_solved, mode, beta
        self._sd = signed_distance
        self._fill = fill_signed_distance
        self._stats = {} if stats is None else stats
        self._lazy_min = bool(lazy_min_signed_distance)
        self.timings = {} if timings is None else timings

    @property
    def stats(self) -> dict:
        if self._lazy_min:
            self._lazy_min = False
            sd = self.signed_distance
            if sd is not None:
                self._stats["min_signed_distance"] = float(sd.min())
        return self._stats

    @stats.setter
    def stats(self, value):
        self._stats, self._lazy_min = value, False

    @property
    def signed_distance(self) -> np.ndarray | None:
        if self._fill is not None:
            self._sd = self._fill(self._sd)
            self._fill = None
        return self._sd

    @signed_distance.setter
    def signed_distance(self, value):
        self._sd, self._fill = value, None

    def __repr__(self):
        return f"TransferResult(mode={self.mode!r}, vertices={np.shape(self.V)[0]}, stats={self.stats!r})"


class GarmentTransfer:
    """One standard garment on the standard body, ready to be transferred
    to any number of target bodies: the correspondence is computed and the
    reconstruction system assembled once here; :meth:`to_body` costs one
    body transform (or field), one factorisation per anchor length (kept),
    three back-substitutions and the collision step.

    Parameters
    ----------
    V_standard_body : (n_b, 3) float, F_body : (t_m, 3) int
    V_garment : (n, 3) float, F_garment : (m, 3) int
        the new garment on the standard body.
    backend : str, optional
        sparse factorisation (see :class:`~gst_filters.transfer.solver.GarmentSolver`).

    Raises
    ------
    BadMeshError
        a mesh is malformed (:func:`~gst_filters.geometry.mesh.validate_mesh`),
        or the garment is in another unit than the body or not on it
        (:func:`~gst_filters.geometry.mesh.check_garment_on_body`).
    """

    def __init__(self, V_standard_body, F_body, V_garment, F_garment, *, backend: str | None = None):
        self.Vb, self.Fb = validate_mesh(V_standard_body, F_body, "standard body")
        self.Vg, self.Fg = validate_mesh(V_garment, F_garment, "garment")
        check_garment_on_body(self.Vb, self.Vg)
        self._backend = backend
        self._body_frames: FrameInverse | None = None
        self._body_hashes: tuple[str, str] | None = None
        self._features: dict = {}
        self._solvers: dict[float, GarmentSolver] = {}
        self._offsets: np.ndarray | None = None
        self._std_query: SurfaceQuery | None = None
        self._symmetric: dict[str, bool] = {}
        #: (model, settings, displacement) of the last field evaluated (the
        #: model held, so that `is` identifies it)
        self._field_cache: tuple | None = None
        #: (samples key, kappa, cell), likeness points, misses of the last likeness measured
        self._likeness_cache: tuple | None = None
        #: (samples key and settings, FieldOperator) of the last field's queries and fits
        self._operator_cache: tuple | None = None
        t_corr = self._correspond()
        # the system at the default anchor length: its matrix's pattern gives
        # the vertex adjacency of the collision step (every anchor length's
        # has the same pattern), and it serves the modes other than field
        self.solver = self.solver_for(TransferParams().anchor_length)
        self.timings = {"correspondence": t_corr, "assembly": self.solver.factor_seconds}
        self.neighbours = self.solver.neighbours()

    def _correspond(self) -> float:
        """Pass 2 for the garment's triangles and vertices; returns seconds."""
        t0 = time.perf_counter()
        self.cb = face_centroids(self.Vb, self.Fb)
        self.tree = cKDTree(self.cb, leafsize=32, balanced_tree=False, compact_nodes=False)
        d2, g2b = self.tree.query(face_centroids(self.Vg, self.Fg), k=1, workers=-1)
        self.garment_to_body = np.asarray(g2b, dtype=np.int64)
        self._garment_distance = np.asarray(d2, dtype=np.float64)
        # a vertex takes the body triangle of one of its faces (any: they are
        # neighbours); isolated vertices query the tree
        n, m = self.Vg.shape[0], self.Fg.shape[0]
        vface = np.full(n, -1, dtype=np.int64)
        vface[self.Fg.ravel()] = np.repeat(np.arange(m), 3)
        v2b = np.where(vface >= 0, self.garment_to_body[np.maximum(vface, 0)], -1)
        lone = np.flatnonzero(vface < 0)
        if lone.size:
            v2b[lone] = self.tree.query(self.Vg[lone], k=1)[1]
        self.vertex_to_body = v2b
        return time.perf_counter() - t0

    # -- what the garment carries to every transfer --------------------------
    def solver_for(self, anchor_length: float) -> GarmentSolver:
        """The reconstruction system at this anchor length (assembled on
        first use and kept; factorised on its first solve)."""
        a = float(anchor_length)
        if a not in self._solvers:
            if self._solvers:  # (the operators of the first one serve every length)
                self._solvers[a] = next(iter(self._solvers.values())).with_anchor_length(a)
            else:
                self._solvers[a] = GarmentSolver(self.Vg, self.Fg, anchor_length=a, backend=self._backend)
        return self._solvers[a]

    def drop_factors(self) -> None:
        """Free every anchor length's factorisation (kept otherwise for the
        next transfer at that length; the tuning uses each length once)."""
        for solver in self._solvers.values():
            solver.drop_factor()

    @property
    def body_frames(self) -> FrameInverse:
        """Frame inverses of the standard body (for the body transform), built once."""
        if self._body_frames is None:
            self._body_frames = FrameInverse(self.Vb, self.Fb)
        return self._body_frames

    def features(self, model: DeformationModel) -> np.ndarray:
        """:func:`~gst_filters.transfer.learn.garment_features` with the
        model's regions and coverage threshold."""
        # keyed by what the features depend on (not id(model): ids of freed
        # models are reused, and models differ in regions and threshold)
        key = (np.asarray(model.region_edges, dtype=np.float64).tobytes(), float(model.params["max_distance"]))
        if key not in self._features:
            # (the bands alone: the features read no body transform)
            edges = np.asarray(model.region_edges, dtype=np.float64)
            body = BodyBands(face_regions(self.cb, edges), edges.shape[0] - 1)
            corr = garment_body_correspondence(
                self.Vb,
                self.Fb,
                self.Vg,
                self.Fg,
                max_distance=float(model.params["max_distance"]),
                body_tree=self.tree,
                bounded=True,  # (the features read the covered triangles only)
                pass2=(self.garment_to_body, self._garment_distance),
            )
            self._features[key] = garment_features(body, corr, self.Vg, self.Fg)
        return self._features[key]

    @property
    def standard_query(self) -> SurfaceQuery:
        """A query structure of the standard body, made once."""
        if self._std_query is None:
            self._std_query = SurfaceQuery(self.Vb, self.Fb, what="standard body")
        return self._std_query

    def offsets(self) -> np.ndarray:
        """Each garment vertex's distance to the standard body (n,), measured once."""
        if self._offsets is None:
            self._offsets = self.standard_query.distance(self.Vg)
        return self._offsets

    def check_model(self, model: DeformationModel | None, V_target_body, mode: str) -> DeformationModel:
        """``model``, or :class:`BadParameterError` where it is missing,
        :class:`BadModelError` where it was learned on other bodies, and
        :class:`BadMeshError` where the garment does not sit on the standard
        body (:meth:`check_coverage`)."""
        if model is None:
            raise BadParameterError(f"mode '{mode}' needs a deformation model")
        if self._body_hashes is None:
            self._body_hashes = mesh_hashes(self.Vb, self.Fb)
        model.check_bodies(self.Vb, self.Fb, V_target_body, self.Fb, standard_hashes=self._body_hashes)
        self.check_coverage(model)
        return model

    def check_coverage(self, model: DeformationModel | AnyBodyModel) -> None:
        """Refuse a garment that does not sit on the standard body: the
        median distance of its vertices to the body beyond the model's
        coverage threshold (``max_distance``, 8 cm by default; the sample
        datasets' drapes: at most 4.2 cm, the long A-line gowns), where the
        model learned nothing (a garment moved from its place, or placed on
        another body).  The distances are mode field's offsets, kept; they
        are measured only where a bound does not settle it: each vertex's
        distance to the centroid of its body triangle (a point of the body)
        is at least its distance to the body, so a median of those within
        the threshold passes the garment without a query."""
        base = model.base if isinstance(model, AnyBodyModel) else model
        reach = float(base.params["max_distance"])
        if self._offsets is None:
            bound = np.linalg.norm(self.Vg - self.cb[self.vertex_to_body], axis=1)
            if float(np.median(bound)) <= reach:
                return
        med = float(np.median(self.offsets()))
        if med > reach:
            raise BadMeshError(
                f"garment: it does not sit on the standard body: the median distance of its vertices to the "
                f"body is {med * 1000:.0f} mm, beyond the model's coverage threshold ({reach * 1000:.0f} mm); "
                "is it placed on another body, or moved from its place?"
            )

    # -- mode field's pieces --------------------------------------------------
    def field_anchor(self, params: TransferParams, loose: float | None = None, tight: float | None = None) -> float:
        """This garment's anchor length (m) in mode ``field``: the tight
        length where the median of its vertices' distances to the standard
        body is the first of ``params.field_anchor_offsets`` or less, the
        loose length where it is the second or more, linear between;
        ``loose`` / ``tight`` (the tuning's choice) default to the settings
        (a loose setting of 0: the first tuning candidate, 2.5 cm)."""
        a = params.field_anchor_length if tight is None else float(tight)
        b = loose if loose is not None else (params.field_anchor_loose or FIELD_TUNE_LOOSE[0])
        if b == a:
            return a
        o0, o1 = params.field_anchor_offsets
        t = min(1.0, max(0.0, (float(np.median(self.offsets())) - o0) / (o1 - o0)))
        return float(a + (b - a) * t)

    def looseness_likeness(self, model: DeformationModel, scale: float) -> np.ndarray:
        """Each training style's likeness to this garment in looseness, (k,)
        in the order of ``model.style_names``
        (:func:`~gst_filters.transfer.likeness.looseness_log`; 1 for scale 0)."""
        return np.exp(looseness_log(model.train_features, self.features(model), float(scale)))

    def style_weights(self, model: DeformationModel, params: TransferParams, *, as_rows: bool = False):
        """The likeness of each training style to this garment around each
        of its vertices, (n, k) in the order of ``model.style_names``
        (:mod:`gst_filters.transfer.likeness`), or None where the field
        weighs every style alike (``field_style_scale`` 0); ``as_rows``:
        as ``(rows, index)``, vertex v's weights ``rows[index[v]]``
        (:func:`~gst_filters.transfer.likeness.likeness_rows`)."""
        if params.field_style_scale == 0:
            return None
        tau = params.field_offset_scale
        kap = params.field_sigma / tau if tau > 0 else 0.0
        # the misses depend on the model and the offset scale only: the
        # tuning's whole-garment likeness and the field's local one share them
        cached = self._likeness_cache
        lkey = (samples_key(model), kap, params.field_likeness_cell)
        if cached is not None and cached[0] == lkey:
            sub, C = cached[1], cached[2]
        else:
            sub, C = style_misses(
                model,
                self.Vg,
                self.Fg,
                self.offsets(),
                np.asarray(model.field_offsets),
                sigma=params.field_sigma,
                kap=kap,
                cell=params.field_likeness_cell,
            )
            self._likeness_cache = (lkey, sub, C)
        s = params.field_looseness_scale
        log_like = looseness_log(model.train_features, self.features(model), s) if s > 0 else None
        return (likeness_rows if as_rows else likeness_weights)(
            self.Vg,
            sub,
            C,
            style_scale=params.field_style_scale,
            style_radius=params.field_style_radius,
            log_like=log_like,
        )

    def mirror_ok(self, V_target_body, params: TransferParams, query: SurfaceQuery | None = None) -> bool:
        """Whether both bodies are mirror-symmetric about x = 0
        (:func:`~gst_filters.transfer.field.mirror_symmetric`; each body's
        answer kept, ``query`` a prepared query structure of the target body)."""
        tol = params.field_mirror_tolerance
        V = np.ascontiguousarray(V_target_body, dtype=np.float64)
        std = f"standard/{tol!r}"
        if std not in self._symmetric:
            self._symmetric[std] = mirror_symmetric(self.Vb, self.Fb, tolerance=tol, query=self.standard_query)
        key = f"{hashlib.sha1(V.tobytes()).hexdigest()}/{tol!r}"
        if key not in self._symmetric:
            self._symmetric[key] = mirror_symmetric(V, self.Fb, tolerance=tol, query=query)
        return self._symmetric[std] and self._symmetric[key]

    def field_displacement(
        self,
        model: DeformationModel,
        V_target_body,
        params: TransferParams,
        fallback,
        query: SurfaceQuery | None = None,
    ) -> tuple[np.ndarray, bool]:
        """The learned displacement at every garment vertex (n, 3) and
        whether the mirror images took part; the last one is kept (transfers
        that differ only in the anchor length, the tuning's candidates,
        evaluate it once)."""
        mirrored = params.field_mirror and self.mirror_ok(V_target_body, params, query)
        V_t = np.ascontiguousarray(V_target_body, dtype=np.float64)
        key = (
            params.field_sigma,
            params.field_offset_scale,
            params.field_slope_ridge,
            params.field_style_scale,
            params.field_style_radius,
            params.field_looseness_scale,
            params.field_likeness_cell,
            mirrored,
            params.field_neighbours,
            params.field_cell,
            hashlib.sha1(V_t.tobytes()).hexdigest(),
        )
        cached = self._field_cache
        if cached is not None and cached[0] is model and cached[1] == key:
            return cached[2], mirrored
        # the queries and fits depend on the training garments on the
        # standard body only: models with the same ones (one per target
        # body of a size run) share them
        okey = (samples_key(model),) + key[:-1]
        if self._operator_cache is None or self._operator_cache[0] != okey:
            tau = params.field_offset_scale
            off: dict[str, Any] = {}
            if tau > 0:
                off = dict(offsets=self.offsets(), offset_scale=tau)
            self._operator_cache = None  # (its memory free before the next one is made)
            op = field_operator(
                model,
                self.Vg,
                with_fallback=True,
                sigma=params.field_sigma,
                slope_ridge=params.field_slope_ridge,
                mirror=mirrored,
                neighbours=params.field_neighbours,
                style_weights=self.style_weights(model, params, as_rows=True),
                cell=params.field_cell,
                **off,
            )
            self._operator_cache = (okey, op)
        disp = self._operator_cache[1].apply(model.field_displacements, fallback)
        self._field_cache = (model, key, disp)
        return disp, mirrored

    # -- the transfer ------------------------------------------------------------
    def body_field(self, V_target_body, *, model: DeformationModel | None = None, mode: str = "mean", body_Q=None):
        """One 3x3 per body triangle for ``mode``; returns ``(D, beta)``."""
        if mode not in MODES:
            raise BadParameterError(f"mode '{mode}' is not one of " + ", ".join(MODES))
        t = self.Fb.shape[0]
        if mode in ("identity", "field"):
            if mode == "field":
                self.check_model(model, V_target_body, mode)
            return np.broadcast_to(np.eye(3), (t, 3, 3)), None
        if mode == "body":
            if body_Q is None:
                body_Q = self.body_frames.transforms(V_target_body).Q
            return body_Q, None
        model = self.check_model(model, V_target_body, mode)
        if mode == "mean":
            return model.reconstruct(None), None
        beta = model.predict_coefficients(self.features(model))
        return model.reconstruct(beta), beta

    def to_body(
        self,
        V_target_body,
        *,
        model: DeformationModel | AnyBodyModel | None = None,
        params: TransferParams | None = None,
        body: SurfaceQuery | None = None,
        **settings,
    ) -> TransferResult:
        """Transfer the garment to one target body.

        Parameters
        ----------
        V_target_body : (n_b, 3) float
            the target body (the standard body's topology).
        model : DeformationModel or AnyBodyModel, optional
            required for modes ``field``, ``mean`` and ``predicted``; a
            per-pair model must have been learned on these two bodies (else
            :class:`BadModelError`), a model for any body
            (:mod:`~gst_filters.transfer.any_body`) on this standard body, and
            serves mode ``field`` for any target body of its topology.
        params : TransferParams, optional
            the settings (default: ``TransferParams()``, mode ``field``).
        body : SurfaceQuery, optional
            a prepared query structure of the target body.
        **settings
            changes to ``params`` by name (``mode="mean"``,
            ``resolve_collisions=False``, ...).

        Returns
        -------
        TransferResult
            ``stats`` says, in mode field, the anchor length used and whether
            the model's tuning table chose it (``field_anchor_loose``,
            ``field_tuned_on``) and whether the mirror images took part.
        """
        params = (params or TransferParams()).replace(**settings) if settings else (params or TransferParams())
        V_t, _ = validate_mesh(V_target_body, self.Fb, "target body")
        if V_t.shape != self.Vb.shape:
            raise BadMeshError(
                f"target body has {V_t.shape[0]} vertices, the standard body {self.Vb.shape[0]}: "
                "the two bodies must share one topology"
            )
        t0 = time.perf_counter()
        stats: dict = {"degenerate_garment_faces": int(self.solver.degenerate.shape[0])}
        if isinstance(model, AnyBodyModel):
            model = self._for_body(model, V_t, params, stats)
        D, beta = self.body_field(V_t, model=model, mode=params.mode)
        T = D[self.garment_to_body]
        anchors = self._body_anchors(V_t)
        if params.mode == "field":
            t_f = time.perf_counter()
            if body is None:  # (one query structure for the mirror test and the collision step)
                body = SurfaceQuery(V_t, self.Fb, what="target body")
            model = cast(DeformationModel, model)  # (body_field checked it)
            solver, a_len, tuned = self._field_solver(model, params)
            solver.factor  # noqa: B018 (factorised here: its time is not the solve's)
            t0 += time.perf_counter() - t_f
            disp, mirrored = self.field_displacement(model, V_t, params, anchors - self.Vg, body)
            anchors = self.Vg + disp
            stats.update(field_mirrored=bool(mirrored), field_anchor_length=a_len, **tuned)
        else:
            t_f = time.perf_counter()
            solver = self.solver_for(params.anchor_length)
            solver.factor  # noqa: B018
            t0 += time.perf_counter() - t_f
        Vs = solver.solve(T, anchors)
        timings = dict(self.timings, factorisation=solver.factor_seconds, solve=time.perf_counter() - t0)
        if not params.resolve_collisions:
            return TransferResult(V=Vs, V_solved=Vs, mode=params.mode, beta=beta, stats=stats, timings=timings)
        return self._resolve(Vs, V_t, params, body, beta, stats, timings)

    def _for_body(self, model: AnyBodyModel, V_t, params: TransferParams, stats: dict) -> DeformationModel | None:
        """A model for any body made into this pair's (the weights it used go
        to ``stats["any_body"]``); None for the modes that need no model."""
        if params.mode in ("body", "identity"):
            return None
        if params.mode != "field":
            raise BadParameterError(
                f"mode '{params.mode}' is not conditioned on the body: a model for any body serves mode field "
                "(and the modes that need no model: body, identity)"
            )
        model.check_standard(self.Vb, self.Fb)
        pair, info = model.for_body(self.Vb, self.Fb, V_t)
        stats["any_body"] = info
        return pair

    def _body_anchors(self, V_t) -> np.ndarray:
        """Every vertex moved by the body displacement at its body triangle
        (only the centroids used: the same bits as face_centroids(V_t)[j])."""
        j = self.vertex_to_body
        Fj = self.Fb[j]
        return self.Vg + ((V_t[Fj[:, 0]] + V_t[Fj[:, 1]] + V_t[Fj[:, 2]]) / 3.0 - self.cb[j])

    def _field_solver(self, model: DeformationModel, params: TransferParams):
        """``(solver, anchor length, stats)`` of mode field: the loose (and
        tight) anchor lengths from the model's tuning table where the
        settings leave them to it (:func:`~gst_filters.transfer.tuning.choose_loose`)."""
        stats: dict = {}
        loose = tight = None
        if params.field_anchor_loose == 0 and params.field_tune and model.tuning_terms is not None:
            tuned = choose_loose(self, model, params)
            if tuned is not None:
                loose, styles, tight = tuned
                stats["field_anchor_loose"] = loose
                if tight is not None:
                    stats["field_anchor_tight"] = tight
                stats["field_tuned_on"] = list(styles)
            else:
                stats["field_untuned"] = "the model's tuning table lacks this garment's likest styles"
        a_len = self.field_anchor(params, loose, tight)
        return self.solver_for(a_len), a_len, stats

    def _resolve(self, Vs, V_t, params: TransferParams, body, beta, stats: dict, timings: dict) -> TransferResult:
        """The collision step and the result (the signed distance of the
        vertices far from the body left to the result's first read)."""
        t1 = time.perf_counter()
        q = body if body is not None else SurfaceQuery(V_t, self.Fb, what="target body")
        V, sd, info = resolve_penetration(
            Vs, self.Fg, q, clearance=params.clearance, neighbours=self.neighbours, exact_far=False
        )
        far = np.flatnonzero(np.isnan(sd))
        known = sd[np.isfinite(sd)]
        bound = info.pop("unqueried_bound")
        fill = None
        if far.size:

            def fill(sd_, V_=V, far_=far, q_=q):
                sd_ = sd_.copy()
                sd_[far_] = q_.signed_distance(V_[far_])
                return sd_

        stats.update(info)
        stats.update(inside_counts(sd))  # far vertices (NaN) are outside
        # exact when some queried vertex is nearer than every unqueried one
        # can be; else left to the first read of ``stats``
        lazy_min = bool(far.size) and not (known.size and known.min() <= bound)
        if not lazy_min:
            stats["min_signed_distance"] = float(np.nanmin(sd))
        timings["collision"] = time.perf_counter() - t1
        return TransferResult(
            V=V,
            V_solved=Vs,
            mode=params.mode,
            beta=beta,
            signed_distance=sd,
            stats=stats,
            timings=timings,
            fill_signed_distance=fill,
            lazy_min_signed_distance=lazy_min,
        )


def transfer_garment(
    V_standard_body,
    V_target_body,
    F_body,
    V_garment,
    F_garment,
    *,
    model: DeformationModel | None = None,
    params: TransferParams | None = None,
    **settings,
) -> TransferResult:
    """Transfer one garment to one target body in a single call (a
    :class:`GarmentTransfer` used once; see :meth:`GarmentTransfer.to_body`)."""
    params = (params or TransferParams()).replace(**settings) if settings else (params or TransferParams())
    if params.needs_model and model is None:
        raise BadParameterError(f"mode '{params.mode}' needs a deformation model")
    if model is not None:
        model.check_bodies(V_standard_body, F_body, V_target_body, F_body)
    gt = GarmentTransfer(V_standard_body, F_body, V_garment, F_garment)
    return gt.to_body(V_target_body, model=model, params=params)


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
    r = fold_curvature(result.V, F_garment)
    delta, _ = fold_curvature_difference(V_garment, F_garment, result.V, F_garment)
    out = {
        "fold_curvature": r,
        "fold_curvature_diff": delta,
        "displacement": np.linalg.norm(result.V - np.asarray(V_garment), axis=1),
    }
    if result.signed_distance is not None:
        out["body_signed_distance"] = result.signed_distance
    return out
