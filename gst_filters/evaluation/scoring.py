"""How the rows of an evaluation are judged: the floors, the floor
shortfall that chooses the ``method`` row, and its tie-break score.

The floors of a transfer X of a held-out garment, against its
re-drape B on the target body and the standard garment A:

* style: ``r_AB(X, A) <= 0.5 r_AB(B, A)`` (Eq. 16 of the seed paper);
* penetration: no vertex more than 1 mm inside the target body;
* distance: the mean point-to-surface distance of X to B at most 10 mm and
  at most half that of the untouched garment pushed out of the body.

Where a garment has a ``noise_floor_target`` row (B re-draped from a
perturbed start), the distance floor is *within reach* only where that row
meets it itself (:func:`within_reach`).

Beside the floors, every row on the target body gets the fit-measure
columns :data:`FIT_COLUMNS` (:class:`FitColumns`;
:mod:`gst_filters.bodies.fit_measures`): how far X's ease per region and
its proportions (hem to knee, sleeve end to elbow, neckline below the neck
base) are from B's on the same body, and from A's on the standard body.
They judge nothing: no floor, shortfall or score reads them.
"""

from __future__ import annotations

import numpy as np

from gst_filters.bodies.fit_measures import REGIONS, FitBody, boundary_loops
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.evaluation.references import rounded
from gst_filters.evaluation.variants import FIELD_VARIANT
from gst_filters.transfer.tuning import floor_term

__all__ = [
    "TIE_MARGIN",
    "CRITERION",
    "check_tie_margin",
    "choose_variant",
    "selection_score",
    "distance_ok",
    "within_reach",
    "floor_shortfall",
    "floors_of",
    "FIT_COLUMNS",
    "FitColumns",
    "FitMeasures",
]

#: the margin of :func:`choose_variant`: a variant displaces the library's
#: default as the ``method`` row only where its floor shortfall is lower by
#: more than this fraction of the default's (on 57 garments a difference of
#: a few per cent is within what one garment more or less moves)
TIE_MARGIN = 0.03

#: the selection rule, as ``results.json`` states it
CRITERION = (
    "floor shortfall: mean over the held-out garments within reach of "
    "max(0, surface_mean / min(10 mm, 0.5 surface_mean(pushed_out)) - 1) + "
    "max(0, r_ab / (0.5 r_ab_redraped) - 1) (+1 where inside_1mm > 0); "
    "the library's default variant unless another one's is lower by more "
    "than the tie margin (a fraction of the default's); else the lowest, "
    "ties by the score, the mean of surface_mean / surface_mean(pushed_out) "
    "+ r_ab / r_ab_redraped"
)


def check_tie_margin(tie_margin) -> float:
    """``tie_margin`` as a float in [0, 1), or BadParameterError."""
    if not (np.isfinite(tie_margin) and 0.0 <= tie_margin < 1.0):
        raise BadParameterError(f"tie_margin must be in [0, 1), got {tie_margin!r}")
    return float(tie_margin)


def choose_variant(names, shortfalls: dict, scores: dict, tie_margin: float = TIE_MARGIN, default: str | None = None):
    """The ``method`` row: ``default`` (the library's default variant,
    :data:`~gst_filters.evaluation.variants.FIELD_VARIANT`, where measured)
    unless another variant's floor shortfall is below ``(1 - tie_margin)``
    times the default's; else the variant of the lowest shortfall, ties by
    the score, then by order.

    Returns
    -------
    (chosen, ties)
        ``ties`` lists the variants, other than the chosen one, whose
        shortfall is within the margin of the chosen one's (sorted by
        shortfall), so that a report shows what the pick stood beside.

    Raises
    ------
    BadParameterError
        ``tie_margin`` is not in [0, 1).
    """
    tie_margin = check_tie_margin(tie_margin)
    names = list(names)
    default = FIELD_VARIANT.name if default is None else default
    best = min(names, key=lambda n: (shortfalls[n], scores[n], names.index(n)))
    chosen = best
    if default in names and not shortfalls[best] < (1.0 - tie_margin) * shortfalls[default]:
        chosen = default
    lim = shortfalls[chosen] / (1.0 - tie_margin)
    ties = sorted(
        (n for n in names if n != chosen and shortfalls[n] <= lim),
        key=lambda n: (shortfalls[n], scores[n], names.index(n)),
    )
    return chosen, ties


def selection_score(rows: list[dict], baseline_rows: dict) -> float:
    """Score of one row over the held-out garments of the selection body
    (lower is better): the mean over garments of

        surface_mean(X) / surface_mean(pushed_out)  +  r_AB(X, A) / r_AB(B, A)

    the sum of the two ratios the floors bound by 0.5 each (fit:
    point-to-surface distance to the re-draped garment against the
    untouched-and-pushed-out garment; style: against re-draping).  A
    garment whose reference ratio has a zero denominator adds only the
    other term.  ``baseline_rows`` maps style -> its ``pushed_out`` row.
    """
    terms = []
    for r in rows:
        b = baseline_rows[r["style"]]
        t = 0.0
        if b["surface_mean"] > 0:
            t += r["surface_mean"] / b["surface_mean"]
        if r["r_ab_redraped"] > 0:
            t += r["r_ab"] / r["r_ab_redraped"]
        terms.append(t)
    return float(np.mean(terms)) if terms else float("inf")


def distance_ok(r: dict, pushed: dict) -> bool:
    """The distance floor: within 10 mm of the re-drape and at most half the
    pushed-out garment's distance (``pushed``: its ``pushed_out`` row)."""
    return bool(r["surface_mean"] <= 10.0 and r["surface_mean"] <= 0.5 * pushed["surface_mean"])


def within_reach(baseline_rows: dict, noise_rows: dict) -> set:
    """Styles on which the distance floor is within reach: those whose
    ``noise_floor_target`` row (``noise_rows``, style -> row) meets it, and
    those with no such row (not known to be out of reach)."""
    return {s for s, b in baseline_rows.items() if s not in noise_rows or distance_ok(noise_rows[s], b)}


def floor_shortfall(rows: list[dict], baseline_rows: dict, noise_rows: dict | None = None) -> float:
    """How far one row is from the floors over the held-out garments of the
    selection body (lower is better, 0: every floor met): the mean over
    garments of

        max(0, surface_mean(X) / d_floor - 1) + max(0, r_AB(X, A) / (0.5 r_AB(B, A)) - 1)
        + (1 where a vertex is more than 1 mm inside the body)

    with ``d_floor = min(10 mm, 0.5 surface_mean(pushed_out))``
    (:func:`~gst_filters.transfer.tuning.floor_term`): each floor's miss
    relative to it, nothing for doing better than a floor.  The mean runs
    over the garments on which the distance floor is within reach
    (:func:`within_reach`, from ``noise_rows``, style -> its
    ``noise_floor_target`` row): where a re-drape from a perturbed start
    misses it itself, no method can be told apart by it; where no garment
    is within reach, over all.  A zero denominator adds nothing."""
    reach = within_reach(baseline_rows, noise_rows or {})
    use = [r for r in rows if r["style"] in reach] or list(rows)
    terms = [
        floor_term(
            r["r_ab"],
            r["r_ab_redraped"],
            r["surface_mean"],
            baseline_rows[r["style"]]["surface_mean"],
            r.get("inside_1mm", 0),
        )
        for r in use
    ]
    return float(np.mean(terms)) if terms else float("inf")


def floors_of(rows: list[dict]) -> dict:
    """The floors met by the ``method`` row of every garment of one target
    (``rows``: that target's rows).

    Where the garment has a ``noise_floor_target`` row, ``distance_reachable``
    says whether that row (a re-drape from a perturbed start, as good a
    garment as the re-drape) meets the distance floor itself; where it does
    not, no method can be expected to."""
    push = {r["style"]: r for r in rows if r["method"] == "pushed_out"}
    noise = {r["style"]: r for r in rows if r["method"] == "noise_floor_target"}
    per = {}
    for r in rows:
        if r["method"] != "method":
            continue
        p = push[r["style"]]
        nz = noise.get(r["style"])
        per[r["style"]] = {
            "style": bool(r["r_ab"] <= 0.5 * r["r_ab_redraped"]),
            "penetration": bool(r["inside_1mm"] == 0),
            "distance": distance_ok(r, p),
            "r_ab_ratio": rounded(r["r_ab"] / r["r_ab_redraped"]) if r["r_ab_redraped"] > 0 else None,
            "surface_ratio_to_pushed_out": rounded(r["surface_mean"] / p["surface_mean"])
            if p["surface_mean"] > 0
            else None,
            "distance_reachable": None if nz is None else distance_ok(nz, p),
            "noise_surface_ratio_to_pushed_out": None
            if nz is None or not p["surface_mean"] > 0
            else rounded(nz["surface_mean"] / p["surface_mean"]),
        }
    known = [v for v in per.values() if v["distance_reachable"] is not None]
    return {
        "garments": per,
        "passed": {k: int(sum(bool(v[k]) for v in per.values())) for k in ("style", "penetration", "distance")},
        "of": len(per),
        "distance_reachable": {
            "garments": len(known),
            "reachable": int(sum(bool(v["distance_reachable"]) for v in known)),
            "passed_where_reachable": int(sum(bool(v["distance"]) for v in known if v["distance_reachable"])),
            "passed_where_not": int(sum(bool(v["distance"]) for v in known if not v["distance_reachable"])),
        },
        "rules": {
            "style": "r_ab <= 0.5 * r_ab_redraped",
            "penetration": "inside_1mm == 0",
            "distance": "surface_mean <= 10 mm and <= 0.5 * surface_mean(pushed_out)",
            "distance_reachable": "noise_floor_target meets the distance rule",
        },
    }


#: the fit-measure columns of a row: ease errors in mm, proportion errors in cm
FIT_COLUMNS = (
    "ease_error",
    "ease_error_standard",
    *(f"ease_error_{r}" for r in REGIONS),
    "hem_knee_error",
    "hem_knee_error_standard",
    "sleeve_elbow_error",
    "sleeve_elbow_error_standard",
    "neckline_error",
    "neckline_error_standard",
)
#: (column stem, key of :func:`~gst_filters.bodies.fit_measures.proportions`)
_PROPORTION_COLUMNS = (("hem_knee", "hem_to_knee"), ("sleeve_elbow", "sleeve_to_elbow"), ("neckline", "neckline_depth"))


def _abs_diff(a, b):
    return None if a is None or b is None else abs(a - b)


def _mean_or_none(vals):
    vals = [v for v in vals if v is not None]
    return float(np.mean(vals)) if vals else None


class FitColumns:
    """The fit-measure columns of the rows of one held-out garment on one
    target body, against its re-drape B there and, where given, the
    standard garment A on the standard body.

    Parameters
    ----------
    target : FitBody
        the target body.
    VB : (n, 3) float64, F : (m, 3) int
        the re-drape.
    standard : (ease, proportions), optional
        A's :meth:`~gst_filters.bodies.fit_measures.FitBody.ease_by_region`
        and :meth:`~gst_filters.bodies.fit_measures.FitBody.proportions` on
        the standard body.
    """

    def __init__(self, target: FitBody, VB, F, standard: tuple[dict, dict] | None = None):
        self.target, self.F = target, F
        self.loops = boundary_loops(F)
        self.ease_B = target.ease_by_region(VB, F)
        self.prop_B = target.proportions(VB, F, loops=self.loops)
        self.standard = standard

    def columns(self, V, signed_distance=None) -> dict:
        """:data:`FIT_COLUMNS` of result ``V`` (n, 3) on the target body
        (``signed_distance``: to that body, where known): per region
        |ease(X) - ease(B)| (mm; None where either has too little of its
        area there), ``ease_error`` their mean, ``ease_error_standard`` the
        mean of |ease(X) - ease(A on the standard body)|; per proportion
        |p(X) - p(B)| and |p(X) - p(A)| (cm)."""
        ease = self.target.ease_by_region(V, self.F, signed_distance=signed_distance)
        prop = self.target.proportions(V, self.F, loops=self.loops)
        per = {r: _abs_diff(ease[r], self.ease_B[r]) for r in REGIONS}
        out = {"ease_error": _mean_or_none(per.values()), "ease_error_standard": None}
        out.update({f"ease_error_{r}": per[r] for r in REGIONS})
        if self.standard is not None:
            out["ease_error_standard"] = _mean_or_none(_abs_diff(ease[r], self.standard[0][r]) for r in REGIONS)
        for col, key in _PROPORTION_COLUMNS:
            out[f"{col}_error"] = _abs_diff(prop[key], self.prop_B[key])
            out[f"{col}_error_standard"] = (
                None if self.standard is None else _abs_diff(prop[key], self.standard[1][key])
            )
        return {k: None if (v := out[k]) is None else rounded(float(v), 4) for k in FIT_COLUMNS}


class FitMeasures:
    """The prepared bodies of an evaluation for its fit-measure columns.

    Parameters
    ----------
    bodies : dict name -> (V, F)
        the standard body and the targets.
    queries : dict name -> SurfaceQuery
        of those bodies (reused).
    standard : str
        the standard body's name.

    A body on which the landmarks cannot be found (not a standing figure)
    gets no fit columns; its rows are measured as before.
    """

    def __init__(self, bodies: dict, queries: dict, standard: str):
        self.standard = standard
        self.bodies: dict = {}
        for name, (V, F) in bodies.items():
            try:
                self.bodies[name] = FitBody(V, F, query=queries[name], what=f"body '{name}'")
            except BadMeshError:
                self.bodies[name] = None
        self._std: dict = {}

    def for_garment(self, style: str, target: str, VA, VB, F) -> FitColumns | None:
        """The :class:`FitColumns` of ``style`` on ``target`` (None where the
        target body has no landmarks)."""
        fit = self.bodies.get(target)
        if fit is None:
            return None
        std = self.bodies.get(self.standard)
        if std is not None and style not in self._std:
            self._std[style] = (std.ease_by_region(VA, F), std.proportions(VA, F))
        return FitColumns(fit, VB, F, self._std.get(style))
