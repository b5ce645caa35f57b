"""What every row of one (target, style) is measured against: the re-drape
``B`` of the held-out style on the target body, the standard garment ``A``,
the dataset's perturbed drapes (the noise floors) and the re-drape's time.

Metrics of a result X (:meth:`Reference.metrics`): ``r_ab`` = r_AB(X, A)
(Eq. 16 of the seed paper; its "ours"), ``r_ab_redraped`` = r_AB(B, A) (its
"re-draped"), ``r_ab_vs_redraped`` = r_AB(X, B); ``inside_0mm`` ..
``inside_5mm`` (vertices of X deeper inside the target body);
``vertex_mean/p95`` (|x_i - b_i|, same indices) and ``surface_mean/p95``
(every vertex of X to the surface of B), in mm; the fit-measure columns
against B (:data:`~gst_filters.evaluation.scoring.FIT_COLUMNS`, where the
reference is given them); and histograms of the per-vertex |delta r| and
of the signed distance to the body.
"""

from __future__ import annotations

import math
import os

import numpy as np

from gst_filters.dataset.read import Dataset, _load, _rel_file
from gst_filters.errors import BadDatasetError
from gst_filters.geometry.curvature import fold_curvature
from gst_filters.geometry.fit_metrics import SurfaceQuery, inside_counts

__all__ = [
    "BASELINES",
    "REFERENCE_ROWS",
    "DELTA_R_BINS",
    "SIGNED_DISTANCE_BINS_MM",
    "Reference",
    "rounded",
    "perturbed_drape",
    "perturbed_drapes",
    "drape_seconds",
]

#: rows that are not variants of the method
BASELINES = (
    "pushed_out",
    "mean_only",
    "body_transform",
    "oracle_field",
    "noise_floor",
    "noise_floor_target",
    "redraped",
)
#: rows that are not transfers (no selection score)
REFERENCE_ROWS = ("pushed_out", "redraped", "noise_floor", "noise_floor_target", "oracle_field")

#: histogram bins of the per-vertex |delta r| (Eq. 16 before the mean)
DELTA_R_BINS = tuple(float(x) for x in np.round(np.linspace(0.0, 1.0, 41), 6)) + (2.0,)
#: histogram bins (mm) of the signed distance to the target body
SIGNED_DISTANCE_BINS_MM = (-1e9,) + tuple(float(x) for x in np.arange(-10.0, 30.5, 1.0)) + (1e9,)


def rounded(x: float, nd: int = 6) -> float:
    """``x`` as a float rounded to ``nd`` decimals (the numbers of ``results.json``)."""
    return float(round(float(x), nd))


def _hist(x, bins) -> list[int]:
    return [int(c) for c in np.histogram(np.clip(x, bins[0], bins[-1]), bins=bins)[0]]


class Reference:
    """What every row of one (target, style) is compared with.

    Parameters
    ----------
    VA, VB : (n, 3) float64
        the standard garment and its re-drape on the target body.
    F : (m, 3) int
    body_query : SurfaceQuery
        of the target body.
    fit : optional
        what gives a result's fit-measure columns on the target body
        (:class:`~gst_filters.evaluation.scoring.FitColumns`: ``fit.columns(V,
        sd)``); None: the rows have none.
    """

    def __init__(self, VA, VB, F, body_query: SurfaceQuery, fit=None):
        self.VA, self.VB, self.F = VA, VB, F
        self.fit = fit
        self.rA = fold_curvature(VA, F)
        self.rB = fold_curvature(VB, F)
        self.body = body_query
        self.ref = SurfaceQuery(VB, F, what="re-draped garment")
        self.r_ab_redraped = float(np.abs(self.rB - self.rA).mean())

    def metrics(self, V, *, r=None, sd=None, VR=None, ref_query=None, rR=None) -> tuple[dict, dict]:
        """Scalar metrics and histograms of result ``V`` (n, 3) against B, or
        against ``VR`` / ``ref_query`` / ``rR`` (the noise floor's
        standard garment); ``r``, ``sd``: its fold curvature and signed
        distance to the body where already known.  Against B, the scalars
        include the fit-measure columns where the reference has ``fit``."""
        if r is None:
            r = fold_curvature(V, self.F)
        VR = self.VB if VR is None else VR
        rR = self.rB if rR is None else rR
        q = self.ref if ref_query is None else ref_query
        if sd is None:
            sd = self.body.signed_distance(V)
        delta = np.abs(r - self.rA)
        vd = np.linalg.norm(V - VR, axis=1)
        sdist = q.distance(V)
        m = {
            "r_ab": rounded(delta.mean()),
            "r_ab_redraped": rounded(self.r_ab_redraped),
            "r_ab_vs_redraped": rounded(np.abs(r - rR).mean()),
            **inside_counts(sd),
            "min_signed_distance": rounded(sd.min() * 1000, 4),
            "vertex_mean": rounded(vd.mean() * 1000, 4),
            "vertex_p95": rounded(np.percentile(vd, 95) * 1000, 4),
            "surface_mean": rounded(sdist.mean() * 1000, 4),
            "surface_p95": rounded(np.percentile(sdist, 95) * 1000, 4),
        }
        if self.fit is not None and VR is self.VB:
            m.update(self.fit.columns(V, sd))
        h = {"delta_r": _hist(delta, DELTA_R_BINS), "signed_distance": _hist(sd * 1000, SIGNED_DISTANCE_BINS_MM)}
        return m, h


def perturbed_drape(ds: Dataset, style: str, body: str | None = None):
    """The drape (n, 3) of ``style`` on ``body`` (default the standard body)
    from a perturbed start (``docs/dataset.md``, ``perturbed``), or None
    where the dataset has none.

    Raises
    ------
    BadDatasetError
        the manifest's ``perturbed`` entry is not an object naming a file
        per body, or the drape is not of the style's topology.
    """
    body = ds.standard_body if body is None else body
    entry = ds.manifest["styles"][style]
    p = entry.get("perturbed")
    if p is None:
        return None
    mpath = os.path.join(ds.root, "manifest.json")
    if not isinstance(p, dict) or not p or not all(isinstance(k, str) and k in ds.bodies for k in p):
        raise BadDatasetError(
            f"{mpath}: style '{style}': 'perturbed' must be an object naming a file per body (bodies of the dataset)"
        )
    if body not in p:
        return None
    path = _rel_file(ds.root, mpath, p[body], f"style '{style}' perturbed drape on '{body}'")
    V, F = _load(path)
    V0, F0 = ds.garments[style][ds.standard_body]
    if V.shape[0] != V0.shape[0] or not np.array_equal(F, F0):
        raise BadDatasetError(
            f"{path}: the perturbed drape of style '{style}' on '{body}' must have the style's "
            f"topology ({V0.shape[0]} vertices, {F0.shape[0]} faces), it has {V.shape[0]} vertices "
            f"and {F.shape[0]} faces"
        )
    return V


def perturbed_drapes(ds: Dataset, targets) -> dict:
    """Every perturbed drape of the dataset on the standard body and on
    ``targets``, ``(style, body) -> (n, 3) or None``, read (and checked)
    at once, so that a bad one is reported before any work."""
    return {(s, b): perturbed_drape(ds, s, b) for s in ds.styles for b in [ds.standard_body, *targets]}


def _seconds(s):
    return float(s) if isinstance(s, (int, float)) and math.isfinite(s) else None


def drape_seconds(entry: dict, body: str, timed: dict | None = None):
    """Re-drape time of a style on a body: from the dataset's ``times.json``
    (``timed``: its entry of this style), else from the manifest entry
    ``entry`` (``drape`` or ``build_times``), or None."""
    if isinstance(timed, dict) and isinstance(timed.get("drape"), dict):
        s = timed["drape"].get(body)
        if isinstance(s, dict):
            s = s.get("seconds", s.get("total"))
        if _seconds(s) is not None:
            return _seconds(s)
    d = entry.get("drape")
    if isinstance(d, dict) and isinstance(d.get(body), dict):
        s = d[body].get("seconds")
        if _seconds(s) is not None:
            return _seconds(s)
    bt = entry.get("build_times")
    if isinstance(bt, dict):
        s = bt.get(body)
        if isinstance(s, dict):
            s = s.get("seconds")
        return _seconds(s)
    return None
