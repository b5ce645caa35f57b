"""Leave-one-body-out: how a model for any body holds on bodies it has not seen.

Each family body of a dataset (other than the standard body) is held out
in turn: a model for any body is learned from the others
(:meth:`~gst_filters.transfer.any_body.AnyBodyModel.without`), and every
style of the family, itself left out of the model too
(:func:`~gst_filters.transfer.any_body.drop_styles`), is transferred to
the held-out body from the standard body and compared with its re-drape
there (:class:`~gst_filters.evaluation.references.Reference`: the same
metrics and fit-measure columns as ``gst evaluate``).

Rows of each (held-out body, style):

- ``any_body``: the model for any body with the chosen weights' settings
  (and ``any_body/radius=R/ridge=K`` for every setting measured);
- ``nearest_pair``: the field of the family body nearest the held-out body
  (RMS vertex distance), applied as it is: a per-pair model of today;
- ``body_transform``: mode ``body`` (the body's own transform, no model);
- ``pushed_out``: the standard garment pushed out of the held-out body;
- ``noise_floor_target``: the re-drape from a perturbed start, where the
  dataset has one (the drape's own noise on that body);
- ``any_body_rest_lengths``: the model for any body at its default weights'
  settings, then brought back to the standard garment's lengths on the
  held-out body (:func:`~gst_filters.rest_lengths.rest_lengths`, the
  Restore Rest Lengths filter's defaults).

The weights' settings are chosen on the *selection* bodies (every other
held-out body, in name order) by the lowest mean surface distance, and the
floors are reported on the others (:func:`floors`), on the row of the
transfer as a user gets it (``any_body_rest_lengths``).
"""

from __future__ import annotations

import time

import numpy as np

from gst_filters.dataset.read import Dataset, read_dataset
from gst_filters.dataset.training import any_body_family
from gst_filters.errors import BadDatasetError
from gst_filters.evaluation.references import Reference, perturbed_drape
from gst_filters.evaluation.scoring import FitMeasures
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.io.atomic import check_output_folder, staging_folder, write_json, write_text
from gst_filters.rest_lengths import rest_lengths
from gst_filters.transfer.any_body import DEFAULT_RADIUS, DEFAULT_RIDGE, AnyBodyModel, drop_styles, learn_any_body_model
from gst_filters.transfer.garment import GarmentTransfer
from gst_filters.transfer.params import TransferParams
from gst_filters.transfer.penetration import resolve_penetration

__all__ = ["evaluate_any_body", "floors", "write_any_body_evaluation", "markdown_table", "SETTINGS_GRID", "METRICS"]

#: the weights' settings measured: (radius m, ridge)
SETTINGS_GRID = ((0.0, 0.01), (0.15, 0.01), (0.15, 0.1), (0.15, 1.0), (0.3, 0.01))
#: the metrics averaged per held-out body and row
METRICS = (
    "surface_mean",
    "surface_p95",
    "vertex_mean",
    "r_ab",
    "r_ab_redraped",
    "inside_1mm",
    "ease_error",
    "hem_knee_error",
)


def _setting_name(radius: float, ridge: float) -> str:
    return f"any_body/radius={radius:g}/ridge={ridge:g}"


class _Fold:
    """One held-out body: its model, query, fit measures."""

    def __init__(self, ds: Dataset, full: AnyBodyModel, body: str, fit: FitMeasures):
        self.body = body
        self.V, self.F = ds.bodies[body]
        self.query = SurfaceQuery(self.V, self.F, what=f"body '{body}'")
        self.model = full.without([body])
        self.nearest, self.nearest_rms = self.model.nearest(self.V)
        self.fit = fit
        self.pairs: dict = {}

    def pair(self, radius: float, ridge: float, Vs, F):
        key = (radius, ridge)
        if key not in self.pairs:
            self.pairs[key] = self.model.for_body(Vs, F, self.V, radius=radius, ridge=ridge)
        return self.pairs[key]


def _row(rows: list, body: str, style: str, method: str, metrics: dict, seconds: float | None = None) -> None:
    """One row; its transfer's wall-clock seconds under ``"seconds"`` (kept
    out of ``results.json``: :func:`write_any_body_evaluation` puts them in
    ``times.json``)."""
    rows.append({"body": body, "style": style, "method": method, **metrics, "seconds": seconds})


def _transfer_rows(rows, fold: _Fold, style: str, gt: GarmentTransfer, ref: Reference, Vs, F, grid, params) -> None:
    """The model rows of one (held-out body, style)."""
    for radius, ridge in grid:
        t0 = time.perf_counter()
        pair, _ = fold.pair(radius, ridge, Vs, F)
        res = gt.to_body(fold.V, model=drop_styles(pair, [style]), params=params, body=fold.query)
        sec = time.perf_counter() - t0
        _row(rows, fold.body, style, _setting_name(radius, ridge), ref.metrics(res.V, sd=res.signed_distance)[0], sec)
        if (radius, ridge) == (DEFAULT_RADIUS, DEFAULT_RIDGE):
            t0 = time.perf_counter()
            X, sd, _ = rest_lengths(
                ref.VA,
                ref.F,
                res.V,
                fold.V,
                fold.F,
                clearance=params.clearance,
                body=fold.query,
                neighbours=gt.neighbours,
            )
            sec += time.perf_counter() - t0
            _row(rows, fold.body, style, "any_body_rest_lengths", ref.metrics(X, sd=sd)[0], sec)
    near = drop_styles(fold.model.pair_model(fold.nearest, fold.V, F), [style])
    for method, model, prm in (("nearest_pair", near, params), ("body_transform", None, params.replace(mode="body"))):
        t0 = time.perf_counter()
        res = gt.to_body(fold.V, model=model, params=prm, body=fold.query)
        sec = time.perf_counter() - t0
        _row(rows, fold.body, style, method, ref.metrics(res.V, sd=res.signed_distance)[0], sec)


def _reference_rows(rows, ds: Dataset, fold: _Fold, style: str, gt: GarmentTransfer, ref: Reference, params) -> None:
    Vu, sd, _ = resolve_penetration(ref.VA, ref.F, fold.query, clearance=params.clearance, neighbours=gt.neighbours)
    _row(rows, fold.body, style, "pushed_out", ref.metrics(Vu, sd=sd)[0])
    VP = perturbed_drape(ds, style, fold.body)
    if VP is not None:
        _row(rows, fold.body, style, "noise_floor_target", ref.metrics(VP, sd=fold.query.signed_distance(VP))[0])


def evaluate_any_body(dataset, *, bodies=None, styles=None, grid=SETTINGS_GRID, log=None) -> dict:
    """Leave-one-body-out over a dataset's family (see the module notes).

    Parameters
    ----------
    dataset : str, path or Dataset
    bodies : list of str, optional
        the bodies held out (default: every body but the standard body).
    styles : list of str, optional
        the styles transferred (default: every style draped on every body).
    grid : sequence of (radius, ridge)
        the weights' settings measured.

    Returns
    -------
    dict
        ``rows`` (one per held-out body, style and method), ``summary``
        (per held-out body and method, the means of :data:`METRICS` over the
        styles draped on it),
        ``selection`` (the bodies the settings were chosen on, the chosen
        setting and each setting's score), ``floors`` (:func:`floors`).
    """
    ds = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    family = any_body_family(ds)
    held = sorted(family) if bodies is None else list(bodies)
    unknown = [b for b in held if b not in family]
    if unknown:
        raise BadDatasetError(f"{ds.root}: no family body {', '.join(unknown)} (bodies: {', '.join(sorted(family))})")
    Vs, F = ds.bodies[ds.standard_body]
    full = learn_any_body_model(Vs, F, family, log=log)
    common = [str(s) for s in full.style_names]
    todo = common if styles is None else [s for s in common if s in set(styles)]
    if log is not None and full.imputed is not None and full.imputed.any():
        log(f"imputed drapes (failed in the dataset): {full.summary()['imputed']}")
    queries = {b: SurfaceQuery(*ds.bodies[b], what=f"body '{b}'") for b in [ds.standard_body] + held}
    fitm = FitMeasures({b: ds.bodies[b] for b in queries}, queries, ds.standard_body)
    params = TransferParams()
    rows: list = []
    for s in todo:
        VA, Fg = ds.garments[s][ds.standard_body]
        gt = GarmentTransfer(Vs, F, VA, Fg)
        for b in held:
            if b not in ds.garments[s]:
                continue  # its drape failed: nothing to compare with
            fold = _fold(ds, full, b, fitm, cache=_FOLDS)
            VB = ds.garments[s][b][0]
            ref = Reference(VA, VB, Fg, fold.query, fit=fitm.for_garment(s, b, VA, VB, Fg))
            _transfer_rows(rows, fold, s, gt, ref, Vs, F, grid, params)
            _reference_rows(rows, ds, fold, s, gt, ref, params)
            if log is not None:
                log(f"{s} on {b}: done")
    _FOLDS.clear()
    return _results(rows, held, grid)


#: the folds of the evaluation running (one per held-out body, built once)
_FOLDS: dict = {}


def _fold(ds, full, body, fitm, *, cache: dict) -> _Fold:
    if body not in cache:
        cache[body] = _Fold(ds, full, body, fitm)
    return cache[body]


def _summary(rows: list) -> dict:
    out: dict = {}
    for r in rows:
        out.setdefault(r["body"], {}).setdefault(r["method"], []).append(r)
    summ: dict = {}
    for b, per in out.items():
        summ[b] = {}
        for m, rs in per.items():
            summ[b][m] = {"garments": len(rs)}
            for k in METRICS:
                vals = [r[k] for r in rs if r.get(k) is not None]
                summ[b][m][k] = round(float(np.mean(vals)), 4) if vals else None
    return summ


def _results(rows: list, held: list, grid) -> dict:
    summ = _summary(rows)
    selection = held[0::2]
    report = [b for b in held if b not in selection] or selection
    scores = {}
    for radius, ridge in grid:
        name = _setting_name(radius, ridge)
        scores[name] = round(float(np.mean([summ[b][name]["surface_mean"] for b in selection])), 4)
    chosen = min(scores, key=lambda k: (scores[k], k))
    for r in [r for r in rows if r["method"] == chosen]:
        rows.append({**r, "method": "any_body"})
    summ = _summary(rows)
    return {
        "rows": rows,
        "summary": summ,
        "selection": {"bodies": selection, "report_bodies": report, "chosen": chosen, "scores": scores},
        "floors": floors(summ, report),
    }


def floors(summary: dict, bodies) -> dict:
    """The issue's floors per held-out body (means over its garments of
    ``any_body_rest_lengths``, the transfer as `gst transfer` and the Apply
    filter make it with a model for any body; ``any_body`` without it):
    surface distance <= 1.5x the noise floor's and <= 0.5x mode body's,
    r_AB <= 0.5x the re-drape's, no vertex more than 1 mm inside, ease
    error <= 5 mm, hem-to-knee error <= 1 cm."""
    out = {}
    for b in bodies:
        s = summary[b]
        # (the transfer as `gst transfer` makes it: with its rest lengths where measured)
        a = s.get("any_body_rest_lengths", s["any_body"])
        body, noise = s["body_transform"], s.get("noise_floor_target")
        f = {
            "distance_vs_noise": None
            if noise is None or not noise["surface_mean"]
            else round(a["surface_mean"] / noise["surface_mean"], 3),
            "distance_vs_body": round(a["surface_mean"] / body["surface_mean"], 3) if body["surface_mean"] else None,
            "r_ab_vs_redraped": round(a["r_ab"] / a["r_ab_redraped"], 3) if a["r_ab_redraped"] else None,
            "inside_1mm": a["inside_1mm"],
            "ease_error_mm": a["ease_error"],
            "hem_knee_error_cm": a["hem_knee_error"],
        }
        f["passed"] = {
            "distance_vs_noise": f["distance_vs_noise"] is not None and f["distance_vs_noise"] <= 1.5,
            "distance_vs_body": f["distance_vs_body"] is not None and f["distance_vs_body"] <= 0.5,
            "style": f["r_ab_vs_redraped"] is not None and f["r_ab_vs_redraped"] <= 0.5,
            "penetration": f["inside_1mm"] == 0,
            "ease": f["ease_error_mm"] is not None and f["ease_error_mm"] <= 5.0,
            "hem": f["hem_knee_error_cm"] is None or f["hem_knee_error_cm"] <= 1.0,
        }
        out[b] = f
    return out


def _times(rows: list) -> dict:
    """Per held-out body and method, the mean seconds of a transfer."""
    out: dict = {}
    for r in rows:
        if r.get("seconds") is not None:
            out.setdefault(r["body"], {}).setdefault(r["method"], []).append(r["seconds"])
    return {b: {m: round(float(np.mean(v)), 3) for m, v in sorted(per.items())} for b, per in sorted(out.items())}


def _fmt(v, nd: int = 2) -> str:
    return "n/a" if v is None else f"{v:.{nd}f}"


def markdown_table(results: dict) -> str:
    """The summary and the floors as Markdown."""
    order = ["any_body", "nearest_pair", "body_transform", "pushed_out", "noise_floor_target"]
    lines = [
        "# Leave-one-body-out",
        "",
        f"Weights chosen on {', '.join(results['selection']['bodies'])}: `{results['selection']['chosen']}`; "
        f"floors reported on {', '.join(results['selection']['report_bodies'])}.",
        "",
        "| held-out body | row | surface mean (mm) | p95 (mm) | r_AB | r_AB re-draped | inside 1 mm "
        "| ease error (mm) | hem-knee error (cm) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for b, per in sorted(results["summary"].items()):
        for m in order + sorted(k for k in per if k not in order):
            if m not in per:
                continue
            v = per[m]
            lines.append(
                f"| {b} | {m} | {_fmt(v['surface_mean'])} | {_fmt(v['surface_p95'])} | {_fmt(v['r_ab'], 4)} "
                f"| {_fmt(v['r_ab_redraped'], 4)} | {_fmt(v['inside_1mm'], 1)} | {_fmt(v['ease_error'])} "
                f"| {_fmt(v['hem_knee_error'])} |"
            )
    lines += [
        "",
        "## Floors (report bodies)",
        "",
        "| body | distance / noise floor (<= 1.5) | distance / mode body (<= 0.5) | r_AB / re-drape (<= 0.5) "
        "| inside 1 mm (0) | ease error mm (<= 5) | hem-knee cm (<= 1) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    cols = (
        ("distance_vs_noise", "distance_vs_noise", 3),
        ("distance_vs_body", "distance_vs_body", 3),
        ("r_ab_vs_redraped", "style", 3),
        ("inside_1mm", "penetration", 1),
        ("ease_error_mm", "ease", 2),
        ("hem_knee_error_cm", "hem", 2),
    )
    for b, f in sorted(results["floors"].items()):
        cells = [f"{_fmt(f[k], nd)} {'pass' if f['passed'][pk] else 'FAIL'}" for k, pk, nd in cols]
        lines.append(f"| {b} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_any_body_evaluation(out, results: dict, *, force: bool = False, inputs=()) -> list[str]:
    """``results.json`` (deterministic: no times), ``table.md`` and
    ``times.json`` into the folder ``out``, published at once."""
    out = check_output_folder(out, kind="evaluation", inputs=inputs, force=force, into=True)
    rows = [{k: v for k, v in r.items() if k != "seconds"} for r in results["rows"]]
    clean = dict(results, rows=rows)
    names = ("results.json", "table.md", "times.json")
    with staging_folder(out, merge=True, marker="evaluation") as tmp:
        write_json(f"{tmp}/results.json", clean)
        write_text(f"{tmp}/table.md", markdown_table(results))
        write_json(
            f"{tmp}/times.json", {"note": "wall-clock seconds of a transfer", "seconds": _times(results["rows"])}
        )
    return [f"{out}/{n}" for n in names]
