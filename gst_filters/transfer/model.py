"""The learned deformation model (Eqs. (7)-(14) of the seed paper, METHOD.md step 3).

A :class:`DeformationModel` holds what :func:`~gst_filters.transfer.learn.fit_model`
learns from k garment pairs: the per-body-triangle mean transform
``Phi_bar`` and the principal components ``C_x`` (the paper's PCA), the
ridge regression from a garment's looseness to the components'
coefficients, the displacement-field samples of mode ``field``, the
hashes of the two bodies it was learned on, and optionally the tuning table
of mode field's loose anchor (:mod:`gst_filters.transfer.tuning`).  The
reconstruction that is applied is ``Phi_bar + C_x^T beta`` (Eq. 13 with the
mean the printed equation omits).  The model file is
:mod:`gst_filters.io.model_file`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from gst_filters.errors import BadModelError

__all__ = ["DeformationModel", "mesh_hashes", "spread_components", "FLOAT_ARRAYS"]


def mesh_hashes(V, F) -> tuple[str, str]:
    """SHA-256 of the vertices (rounded to float32, as PLY files store them)
    and of the faces (int64): ``(vertices_hash, faces_hash)``."""
    V = np.ascontiguousarray(V, dtype="<f4")
    F = np.ascontiguousarray(F, dtype="<i8")
    return hashlib.sha256(V.tobytes()).hexdigest(), hashlib.sha256(F.tobytes()).hexdigest()


def spread_components(C, triangles, t: int) -> np.ndarray:
    """Components over the body triangles ``triangles`` (x, 9 u) as float32
    over all t body triangles (x, 9 t), zeros elsewhere."""
    out = np.zeros((C.shape[0], t, 9), dtype=np.float32)
    out[:, triangles] = np.asarray(C).reshape(C.shape[0], len(triangles), 9)
    return out.reshape(C.shape[0], t * 9)


#: the model's float arrays (stored as float32)
FLOAT_ARRAYS = (
    "mean",
    "components",
    "singular_values",
    "explained_variance_ratio",
    "train_coefficients",
    "train_features",
    "feature_mean",
    "feature_scale",
    "ridge_weights",
    "ridge_intercept",
    "body_transform",
    "region_edges",
    "field_points",
    "field_displacements",
    "field_offsets",
)


@dataclass
class DeformationModel:
    """A learned deformation model (all float arrays float32).

    Attributes
    ----------
    mean : (t_m, 9)
        ``Phi_bar`` with the body transform where ``fallback``.
    components : (x, t_m * 9)
        ``C_x`` (rows are unit vectors).
    singular_values : (x,)
    explained_variance_ratio : (r,)
        of every non-zero component, not just the x kept.
    train_coefficients : (k, x)
        ``beta_i`` of each training style (Eq. 14).
    style_names : (k,) str
    train_features : (k, p)
        :func:`garment_features` of each training style.
    feature_mean, feature_scale : (p,)
        standardisation of the features for the ridge regression.
    ridge_weights : (p, x), ridge_intercept : (x,), ridge_alpha : float
        ``beta = ((f - feature_mean) / feature_scale) @ ridge_weights + ridge_intercept``.
    valid_count : (t_m,) int32
        styles valid per body triangle.
    fallback : (t_m,) bool
        body triangles that take the body transform.
    body_transform : (t_m, 9)
    region_edges : (R + 1,)
        height bands of the looseness features.
    field_points, field_displacements : (N, 3)
        every training style's standard-drape vertices and their
        displacement to its target drape: the samples of the displacement
        field of mode ``field`` (:func:`displacement_field`).
    field_offsets : (N,)
        each sample's distance to the standard body (empty in a model file
    field_counts : (k,) int32
        how many of the samples each training style gave, in the order of
        ``style_names`` (the samples are concatenated in that order).
    tuning_loose : (c,) float64 or None
        the candidates of the loose anchor length of mode ``field`` (m)
        whose floor terms the tuning table holds (:mod:`.tuning`).
    tuning_terms : (k, c) float64 or None
        per training style and candidate, the floor term of the style
        transferred by the model learned from the other styles (NaN: not
        measured); None: no table (format version 4 and before, or learned
        without tuning), the transfer uses the loose anchor it is given.
    tuning_anchor : (c,) float64 or None
        with the table, each candidate's tight anchor length (m; 0: the
        transfer's own, ``field_anchor_length``); None: 0 for every
        candidate (format version 5, a table of loose anchor lengths only).
    bodies : dict
        ``standard_vertices``, ``standard_faces_hash``, ``standard_vertices_hash``,
        ``standard_faces``, and the same for ``target``
        (counts and SHA-256 hex strings).
    params : dict
        ``max_distance``, ``min_count``, ``variant``, ``components``, ``variance``.
    """

    mean: np.ndarray
    components: np.ndarray
    singular_values: np.ndarray
    explained_variance_ratio: np.ndarray
    train_coefficients: np.ndarray
    style_names: np.ndarray
    train_features: np.ndarray
    feature_mean: np.ndarray
    feature_scale: np.ndarray
    ridge_weights: np.ndarray
    ridge_intercept: np.ndarray
    ridge_alpha: float
    valid_count: np.ndarray
    fallback: np.ndarray
    body_transform: np.ndarray
    region_edges: np.ndarray
    field_points: np.ndarray
    field_displacements: np.ndarray
    field_offsets: np.ndarray
    bodies: dict
    params: dict
    source: str = "<memory>"
    field_counts: np.ndarray | None = None
    tuning_loose: np.ndarray | None = None
    tuning_terms: np.ndarray | None = None
    tuning_anchor: np.ndarray | None = None

    # -- sizes --------------------------------------------------------------
    @property
    def n_body_faces(self) -> int:
        return int(self.mean.shape[0])

    @property
    def n_components(self) -> int:
        return int(self.components.shape[0])

    # -- checks -------------------------------------------------------------
    def check_bodies(self, V_standard, F_standard, V_target, F_target=None, *, standard_hashes=None) -> None:
        """Raise :class:`BadModelError` unless these are the bodies the model
        was learned on (same vertex and face counts, same faces, same
        vertices to float32 precision).  ``standard_hashes``: the
        :func:`mesh_hashes` of the standard body, when the caller has them
        (a transfer to many bodies hashes its standard body once); they are
        also the target's faces hash when ``F_target is F_standard``."""
        same_faces = F_target is None or F_target is F_standard
        if F_target is None:
            F_target = F_standard
        for role, V, F in (("standard", V_standard, F_standard), ("target", V_target, F_target)):
            V = np.asarray(V)
            F = np.asarray(F)
            nv, nf = self.bodies[f"{role}_vertices"], self.bodies[f"{role}_faces"]
            if V.shape[0] != nv or F.shape[0] != nf:
                raise BadModelError(
                    f"model {self.source} was learned on a {role} body with {nv} vertices and "
                    f"{nf} faces; the given {role} body has {V.shape[0]} vertices and "
                    f"{F.shape[0]} faces (a transfer needs the bodies the model was learned on)"
                )
            if standard_hashes is not None and role == "standard":
                vh, fh = standard_hashes
            elif standard_hashes is not None and same_faces:
                vh = hashlib.sha256(np.ascontiguousarray(V, dtype="<f4").tobytes()).hexdigest()
                fh = standard_hashes[1]
            else:
                vh, fh = mesh_hashes(V, F)
            if fh != self.bodies[f"{role}_faces_hash"]:
                raise BadModelError(
                    f"model {self.source}: the given {role} body has the model's vertex and face "
                    "counts but other faces (another topology)"
                )
            if vh != self.bodies[f"{role}_vertices_hash"]:
                raise BadModelError(
                    f"model {self.source} was learned on another {role} body (vertex hash "
                    f"{self.bodies[f'{role}_vertices_hash'][:12]}, given "
                    f"{vh[:12]}); a transfer needs the bodies the model was learned on"
                )

    # -- application --------------------------------------------------------
    def predict_coefficients(self, features) -> np.ndarray:
        """Ridge prediction of beta from :func:`garment_features`; (x,) float64."""
        f = np.asarray(features, dtype=np.float64).reshape(-1)
        p = self.feature_mean.shape[0]
        if f.shape[0] != p:
            raise BadModelError(f"model {self.source}: expects {p} garment features, got {f.shape[0]}")
        z = (f - self.feature_mean) / self.feature_scale
        return z @ self.ridge_weights.astype(np.float64) + self.ridge_intercept.astype(np.float64)

    def reconstruct(self, beta=None) -> np.ndarray:
        """``Phi_bar + C_x^T beta`` (Eq. 13 with the mean), (t_m, 3, 3) float64."""
        D = self.mean.astype(np.float64)
        if beta is not None and self.n_components:
            beta = np.asarray(beta, dtype=np.float64).reshape(-1)
            if beta.shape[0] != self.n_components:
                raise BadModelError(
                    f"model {self.source}: has {self.n_components} components, got {beta.shape[0]} coefficients"
                )
            D = D + (beta @ self.components.astype(np.float64)).reshape(-1, 9)
        return D.reshape(-1, 3, 3)

    # -- file ---------------------------------------------------------------
    def summary(self) -> dict:
        """JSON-serialisable description."""
        alpha = float(self.ridge_alpha)
        return {
            "params": {k: (v.item() if isinstance(v, np.generic) else v) for k, v in self.params.items()},
            "styles": [str(s) for s in self.style_names],
            "components": self.n_components,
            "explained_variance": float(np.sum(self.explained_variance_ratio[: self.n_components])),
            "body_faces": self.n_body_faces,
            "fallback_faces": int(self.fallback.sum()),
            "ridge_alpha": alpha if np.isfinite(alpha) else None,
        }
