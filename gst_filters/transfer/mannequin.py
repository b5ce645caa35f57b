"""A garment designed on a body other than the standard body (a designer's
own mannequin), brought onto the standard body so that a model can
transfer it (docs/method.md, "A garment designed on another body").

A model for any body (:mod:`~gst_filters.transfer.any_body`) maps a garment
on the standard body S to any body B of its topology: ``G_B = T_B(G_S)``.
A designer whose garment ``G_M`` was made on her own mannequin M needs the
garment ``G_S`` that the model would carry to exactly ``G_M``: the inverse
of ``T_M``.  It is found by fixed-point steps

    G_S <- G_S + (G_M - T_M(G_S))

(pushed out of S after each step), from the garment carried by the bodies'
own per-triangle transforms (mode ``body``, M -> S).  ``T_M`` is the
model's own map (mode field, no rest-length steps), so the garment then
goes to the customer's body by the same model that defines it; what the
inverse cannot reproduce stays as the residual ``G_M - T_M(G_S)``, reported.
"""

from __future__ import annotations

import numpy as np

from gst_filters.errors import BadParameterError
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.geometry.mesh import check_garment_on_body
from gst_filters.transfer.any_body import AnyBodyModel
from gst_filters.transfer.garment import GarmentTransfer
from gst_filters.transfer.params import TransferParams
from gst_filters.transfer.penetration import resolve_penetration

__all__ = ["MANNEQUIN_STEPS", "MANNEQUIN_TOLERANCE", "to_standard_body"]

#: the most fixed-point steps of the inverse
MANNEQUIN_STEPS = 4
#: ... which stop once the residual's mean is below this (m)
MANNEQUIN_TOLERANCE = 0.0005


def to_standard_body(
    model: AnyBodyModel,
    V_standard,
    F_body,
    V_mannequin,
    V_garment,
    F_garment,
    *,
    params: TransferParams | None = None,
    steps: int = MANNEQUIN_STEPS,
    tolerance: float = MANNEQUIN_TOLERANCE,
) -> tuple[np.ndarray, dict]:
    """``(G_S, report)``: the garment ``V_garment`` designed on
    ``V_mannequin`` (the standard body's topology) brought onto the
    standard body ``V_standard`` as the inverse of the model's map to the
    mannequin (module notes).

    ``report``: ``steps`` taken, ``start_mean_mm`` (the residual of the
    body-transform start), ``residual_mean_mm`` / ``residual_p95_mm`` /
    ``residual_max_mm`` (``|G_M - T_M(G_S)|`` per vertex at the end) and
    ``inside_standard_1mm`` (vertices of ``G_S`` more than 1 mm inside the
    standard body)."""
    if not isinstance(model, AnyBodyModel):
        raise BadParameterError(
            "a garment designed on another body than the standard body needs a model for any body "
            "(gst learn --any-body)"
        )
    if steps < 0 or not (np.isfinite(tolerance) and tolerance >= 0):
        raise BadParameterError(f"mannequin: steps must be >= 0 and the tolerance >= 0 m, got {steps}, {tolerance}")
    prm = (params or TransferParams()).replace(mode="field", resolve_collisions=True)
    Vs = np.asarray(V_standard, dtype=np.float64)
    Vm = np.asarray(V_mannequin, dtype=np.float64)
    G = np.asarray(V_garment, dtype=np.float64)
    Fg = np.asarray(F_garment, dtype=np.int64)
    check_garment_on_body(Vm, G, body="body it was designed on")
    pair, _ = model.for_body(Vs, F_body, Vm)
    standard = SurfaceQuery(Vs, F_body, what="standard body")
    X = GarmentTransfer(Vm, F_body, G, Fg).to_body(Vs, mode="body", params=prm, body=standard).V
    mannequin = SurfaceQuery(Vm, F_body, what="mannequin")
    best: tuple | None = None  # (residual mean, X, report) of the best step
    for k in range(steps + 1):
        gt = GarmentTransfer(Vs, F_body, X, Fg)
        R = G - gt.to_body(Vm, model=pair, params=prm, body=mannequin).V
        r = np.linalg.norm(R, axis=1)
        if k == 0:
            start = float(r.mean()) * 1000.0
        if best is None or r.mean() < best[0]:
            best = (float(r.mean()), X, {"steps": k, "start_mean_mm": start, **_residual(r)})
        if k == steps or r.mean() < tolerance:
            break
        X, _, _ = resolve_penetration(X + R, Fg, standard, clearance=prm.clearance, neighbours=gt.neighbours)
    _, X, report = best  # type: ignore[misc]
    sd = standard.signed_distance(X)
    report["inside_standard_1mm"] = int((np.asarray(sd) < -0.001).sum())
    return X, report


def _residual(r) -> dict:
    """The residual's figures (mm) from its per-vertex lengths (m)."""
    return {
        "residual_mean_mm": float(r.mean()) * 1000.0,
        "residual_p95_mm": float(np.percentile(r, 95)) * 1000.0,
        "residual_max_mm": float(r.max()) * 1000.0,
    }
