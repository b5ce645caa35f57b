"""A transferred garment brought back to its own lengths on the target body.

A transfer moves the garment with the body under it: on a body taller than
the standard the cloth stretches with it and the hem stays at the same
height against the knee, while a drape's fabric keeps its lengths and its
hem rides up.  :func:`rest_lengths` takes the transfer there in three steps:

1. the global as-rigid-as-possible steps of the pose settle against the
   rest shape's triangles, each bounded and followed by a push out of the
   body (:func:`~gst_filters.poses.cloth.restore_rest_lengths`);
2. the correction they made kept only at scales longer than ``smooth``
   (the transfer's own reconstruction, with the identity on every triangle
   and the corrected garment as its anchors,
   :class:`~gst_filters.transfer.solver.GarmentSolver`): the steps have no
   bending term, and cloth that a shorter body gives too much length
   buckles at the triangles' scale; the transfer's folds, shorter than
   ``smooth``, stay as they were;
3. the transfer's collision step.

Measured on the body family's leave-one-body-out (docs/evaluation.md,
"Rest lengths").
"""

from __future__ import annotations

import numpy as np

from gst_filters.geometry.fit_metrics import SurfaceQuery, inside_counts
from gst_filters.poses.cloth import restore_rest_lengths, vertex_stretch
from gst_filters.transfer.any_body import AnyBodyModel
from gst_filters.transfer.penetration import resolve_penetration
from gst_filters.transfer.solver import GarmentSolver

__all__ = ["REST_ITERATIONS", "REST_STEP", "REST_SMOOTH", "rest_lengths", "default_iterations", "on_result"]

#: the steps, their bound (m) and the shortest scale of their correction (m)
REST_ITERATIONS = 100
REST_STEP = 0.05
REST_SMOOTH = 0.02


def rest_lengths(
    V_rest,
    F,
    V,
    body_V,
    body_F,
    *,
    iterations: int = REST_ITERATIONS,
    length: float = REST_STEP,
    smooth: float = REST_SMOOTH,
    clearance: float = 0.003,
    body: SurfaceQuery | None = None,
    neighbours=None,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """The garment ``V`` (n, 3; a transfer of ``V_rest``, the same faces
    ``F``) on the body, back to the rest shape's lengths (module notes).

    ``smooth`` 0 keeps the steps' whole correction; ``body``: a prepared
    query structure of the body, ``neighbours``: the garment's adjacency
    of the collision step (:attr:`GarmentTransfer.neighbours`).  Returns
    ``(V', signed distance, info)``, ``info`` the steps taken, the largest
    stretch against the rest shape before and after and the stretch at
    every vertex after (``stretch_field``)."""
    X, steps, cloth = restore_rest_lengths(
        V_rest, F, V, body_V, body_F, iterations=iterations, length=length, clearance=clearance
    )
    V = np.asarray(V, dtype=np.float64)
    if smooth > 0:
        X = GarmentSolver(V, F, anchor_length=smooth).solve(np.broadcast_to(np.eye(3), (len(F), 3, 3)), X)
    q = body if body is not None else SurfaceQuery(body_V, body_F, what="body")
    X, sd, _ = resolve_penetration(X, F, q, clearance=clearance, neighbours=neighbours)
    stretch = vertex_stretch(cloth, X)
    info = {
        "steps": int(steps),
        "stretch_max_before": float(vertex_stretch(cloth, V).max()),
        "stretch_max": float(stretch.max()),
        "stretch_field": stretch,
    }
    return X, sd, info


def default_iterations(model) -> int:
    """The steps a transfer with ``model`` takes by default:
    :data:`REST_ITERATIONS` with a model for any body (measured on the body
    family: docs/evaluation.md, "Rest lengths"), none with a per-pair
    model or none (not measured there)."""
    return REST_ITERATIONS if isinstance(model, AnyBodyModel) else 0


def on_result(res, V_garment, F, body_V, body_F, *, iterations: int, clearance: float, neighbours=None) -> None:
    """:func:`rest_lengths` on a transfer's result (a
    :class:`~gst_filters.transfer.garment.TransferResult` of ``V_garment``),
    in place: its vertices, signed distance and inside counts, and
    ``stats["rest_length_steps"]``."""
    V, sd, info = rest_lengths(
        V_garment, F, res.V, body_V, body_F, iterations=iterations, clearance=clearance, neighbours=neighbours
    )
    res.V, res.signed_distance = V, sd
    res.stats.update(inside_counts(sd), min_signed_distance=float(sd.min()), rest_length_steps=info["steps"])
