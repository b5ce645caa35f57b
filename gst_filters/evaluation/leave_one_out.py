"""Leave-one-out evaluation of the garment style transfer
(docs/evaluation.md): the seed paper's Table 1 on a dataset folder, beside
baselines and fit metrics.

For every target body (pear and apple by default) and every style that has
a garment on it, the style is held out: a model is fitted on the other
styles, the held-out standard garment ``A`` is transferred to the target
body, and the result ``X`` is compared with the held-out style's own drape
on the target body ``B`` (the "re-draped" garment) and with ``A``
(:class:`~gst_filters.evaluation.references.Reference`).

Rows ("methods")
----------------
* every *variant* of the method (:mod:`gst_filters.evaluation.variants`);
* ``method``: the variant chosen on the selection body (pear) by its floor
  shortfall (:mod:`gst_filters.evaluation.scoring`), reported under this
  name on every body, so that the default is not picked on the numbers it
  is judged by (apple);
* baselines: ``pushed_out`` (the untouched standard garment pushed out of
  the target body), ``mean_only`` (the paper's method: the variant
  ``mean/pass1/mask``), ``body_transform`` (the body's own per-triangle
  transform, Eq. 4 on the standard -> target body pair, carried to the
  garment through the correspondence), ``oracle_field`` (a bound, not a
  method: the solve of mode ``field`` at its untuned anchor length fed the
  re-drape's own displacement, so the result is ``B`` at lengths above the
  anchor length and the standard garment's own detail below it: no
  displacement field, however well learned, comes nearer to ``B`` through
  that solve), ``noise_floor`` (only where the dataset has a perturbed
  drape: the same style re-draped on the standard body from a perturbed
  start, compared with ``A``; ``docs/dataset.md``, ``perturbed``),
  ``noise_floor_target`` (only where the dataset has a perturbed drape on
  the target body: compared with ``B``, how near to ``B`` a garment can come
  that is as good as a re-drape; the distance floor is within reach of no
  method where this row misses it), and ``redraped`` (``B`` itself: its
  r_AB against ``A`` is the paper's second column).

Times (transfer vs re-drape) are kept apart (:attr:`Evaluation.times`), so
the results are the same bytes on every run.

Cost
----
The per-style work of learning (Eq. 4 on every garment pair, the
correspondence) is done once per (target, correspondence, mask) in
:func:`~gst_filters.transfer.learn.build_training_set`; every
leave-one-out model is then :func:`~gst_filters.transfer.learn.fit_model`
with ``exclude`` on that one training set: the masked mean and the (k-1) x
(k-1) Gram matrix of the remaining styles, O(k^2 * 9 t_m) per fold, no
correspondence or transform is recomputed.  (With per-entry masked means
the fold's centred Gram matrix is not a sub-block of one k x k Gram matrix:
excluding a style moves the mean at every entry it covers, so it is
recomputed from the stored ``D``.)  Each held-out garment is prepared once
(:class:`~gst_filters.transfer.garment.GarmentTransfer`) and serves every
target body and row.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from gst_filters.dataset.read import Dataset, read_dataset, read_times
from gst_filters.errors import BadDatasetError, BadParameterError
from gst_filters.evaluation.nested_tuning import TuningCache, nested_tuning, tuning_key
from gst_filters.evaluation.paper import PAPER_TABLE1
from gst_filters.evaluation.references import (
    BASELINES,
    DELTA_R_BINS,
    REFERENCE_ROWS,
    SIGNED_DISTANCE_BINS_MM,
    Reference,
    drape_seconds,
    perturbed_drapes,
    rounded,
)
from gst_filters.evaluation.scoring import (
    CRITERION,
    TIE_MARGIN,
    FitMeasures,
    check_tie_margin,
    choose_variant,
    floor_shortfall,
    floors_of,
    selection_score,
    within_reach,
)
from gst_filters.evaluation.tables import METRIC_COLUMNS, table1_rows
from gst_filters.evaluation.variants import DEFAULT_VARIANTS, FIELD_VARIANT, MEAN_ONLY, Variant, parse_variant
from gst_filters.geometry.curvature import fold_curvature
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.transfer.garment import GarmentTransfer, TransferResult
from gst_filters.transfer.learn import build_training_set, fit_model
from gst_filters.transfer.params import LearnParams, TransferParams
from gst_filters.transfer.penetration import resolve_penetration

__all__ = ["Evaluation", "evaluate_dataset"]

#: the learning settings whose defaults the evaluation takes
_LEARN = LearnParams()


@dataclass
class Evaluation:
    """Result of :func:`evaluate_dataset`.

    Attributes
    ----------
    results : dict
        deterministic, JSON-serialisable (see :func:`evaluate_dataset`).
    times : dict
        seconds (wall clock; not deterministic).
    meshes : dict (target, style) -> dict row -> (n, 3) float32
        the result of the ``method`` row and the baselines ``pushed_out``,
        ``mean_only`` and ``body_transform`` (for renders and files).
    fold_curvature : dict (target, style) -> dict row -> (n,) float32
        r (Eq. 15) of those meshes, and of ``standard`` and ``redraped``.
    dataset : Dataset
        the dataset evaluated (bodies, garments).
    """

    results: dict
    times: dict
    meshes: dict
    fold_curvature: dict
    dataset: Any = None


def evaluate_dataset(
    dataset,
    *,
    targets=None,
    variants=None,
    selection_body: str | None = None,
    max_distance: float = _LEARN.max_distance,
    min_count: int = _LEARN.min_count,
    params: TransferParams | None = None,
    tie_margin: float = TIE_MARGIN,
    log=None,
) -> Evaluation:
    """Leave-one-out evaluation of a dataset folder (module notes).

    Parameters
    ----------
    dataset : str, path or :class:`gst_filters.dataset.read.Dataset`
    targets : sequence of str, optional
        target bodies (default: ``pear`` and ``apple`` where the dataset has
        them, else every non-standard body).
    variants : sequence of Variant or str, optional
        the variants measured (default
        :data:`~gst_filters.evaluation.variants.DEFAULT_VARIANTS`);
        ``mean/pass1/mask`` (the ``mean_only`` baseline) is always added.
    selection_body : str, optional
        the body on which the ``method`` row is chosen, one of the targets
        (default: pear where it is a target, else the first target).
    max_distance : float
        coverage threshold (metres) of the ``mask`` variants.
    min_count : int
        :func:`~gst_filters.transfer.learn.fit_model`'s ``min_count``.
    params : TransferParams, optional
        the transfer settings every variant starts from
        (:meth:`~gst_filters.evaluation.variants.Variant.transfer_params`;
        default ``TransferParams()``); its clearance is also that of the
        ``pushed_out`` and ``oracle_field`` rows.
    tie_margin : float in [0, 1)
        of :func:`~gst_filters.evaluation.scoring.choose_variant`.
    log : callable(str), optional
        progress lines.

    Returns
    -------
    Evaluation
        ``results``: the document of ``results.json`` (docs/evaluation.md);
        ``times``, ``meshes`` and ``fold_curvature`` beside it.

    Raises
    ------
    BadDatasetError
        unknown target, no style to hold out, fewer than 2 styles on a
        target, a bad perturbed drape.
    BadParameterError
        bad variant or parameter, a selection body that is not a target.
    """
    log = log or (lambda m: None)
    params = TransferParams() if params is None else params
    if not isinstance(params, TransferParams):
        raise BadParameterError(f"params must be TransferParams, got {type(params).__name__}")
    if not (max_distance > 0):
        raise BadParameterError(f"max_distance must be > 0, got {max_distance!r}")
    tie_margin = check_tie_margin(tie_margin)
    ds = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    tlist = _targets(ds, targets)
    sel_body = _selection_body(selection_body, tlist)
    run = _Run(ds, tlist, _variant_list(variants), params, float(max_distance), int(min_count))
    _training_sets(run, log)
    for si, s in enumerate(run.styles):
        _evaluate_style(run, s)
        log(
            f"[{si + 1}/{len(run.styles)}] {s}: evaluated on "
            + ", ".join(t for t in run.targets if s in run.pairs_of[t])
        )
    selection = _select(run, sel_body, tie_margin)
    _add_method_rows(run, selection["chosen"])
    return Evaluation(
        results=_results(run, selection), times=run.times, meshes=run.meshes, fold_curvature=run.curv, dataset=ds
    )


# --------------------------------------------------------------------------
# the run and its checks
# --------------------------------------------------------------------------
def _selection_body(selection_body: str | None, targets: list[str]) -> str:
    """The body the ``method`` row is chosen on: the one named, which must be
    a target; by default pear where it is one, else the first target."""
    if selection_body is None:
        return "pear" if "pear" in targets else targets[0]
    if selection_body not in targets:
        raise BadParameterError(
            f"selection body {selection_body!r} is not a target body of the evaluation; targets: " + ", ".join(targets)
        )
    return selection_body


def _targets(ds: Dataset, targets) -> list[str]:
    """The target bodies, checked (default: pear and apple, else every other body)."""
    mpath = os.path.join(ds.root, "manifest.json")
    std = ds.standard_body
    if targets is None:
        targets = [b for b in ("pear", "apple") if b in ds.bodies] or sorted(b for b in ds.bodies if b != std)
    targets = list(dict.fromkeys(targets))
    if not targets:
        raise BadDatasetError(f"{mpath}: the dataset has no body besides the standard body '{std}'")
    for t in targets:
        if t not in ds.bodies:
            raise BadDatasetError(f"{mpath}: no body '{t}'; bodies: " + ", ".join(sorted(ds.bodies)))
        if t == std:
            raise BadDatasetError(f"{mpath}: target '{t}' is the standard body")
    return targets


def _variant_list(variants) -> list[Variant]:
    """The variants measured, parsed, ``mean/pass1/mask`` first where not given, no duplicates."""
    vlist = [parse_variant(v) if isinstance(v, str) else v for v in (variants or DEFAULT_VARIANTS)]
    if MEAN_ONLY not in vlist:
        vlist.insert(0, MEAN_ONLY)
    return list(dict.fromkeys(vlist))


class _Run:
    """The state of one evaluation: its settings, training sets, and the
    rows, histograms and meshes measured so far."""

    def __init__(
        self,
        ds: Dataset,
        targets: list[str],
        variants: list[Variant],
        params: TransferParams,
        max_distance: float,
        min_count: int,
    ):
        self.ds, self.std, self.targets = ds, ds.standard_body, targets
        self.variants, self.names = variants, [v.name for v in variants]
        self.params, self.max_distance, self.min_count = params, max_distance, min_count
        self.perturbed = perturbed_drapes(ds, targets)
        self.times: dict = {"training_sets": {}, "transfer": {}, "redrape": {}, "folds": {}}
        self.tsets: dict = {}
        self.pairs_of: dict = {}
        self.queries: dict = {}
        # (set with the training sets)
        self.std_query: SurfaceQuery = None  # type: ignore[assignment]
        self.fit: FitMeasures = None  # type: ignore[assignment]
        self.rows: list[dict] = []
        self.hists: dict = {t: {} for t in targets}
        self.meshes: dict = {}
        self.curv: dict = {}
        #: (target, style, name) -> float32 result and fold curvature, kept until the selection
        self.variant_V: dict = {}
        self.variant_r: dict = {}
        self.build_times = read_times(ds.root).get("styles", {})
        self.cache = TuningCache(ds, self.queries, params.clearance)

    @property
    def styles(self) -> list[str]:
        return sorted({s for t in self.targets for s in self.pairs_of[t]})

    def add(self, g: _Garment, name: str, m: dict, h: dict) -> None:
        """A row of garment ``g`` and its histograms."""
        self.rows.append({**g.base, "method": name, **m})
        acc = self.hists[g.t].setdefault(name, {k: np.zeros(len(v), dtype=np.int64) for k, v in h.items()})
        for k, v in h.items():
            acc[k] += np.asarray(v)

    def rows_of(self, t: str, name: str) -> list[dict]:
        return [r for r in self.rows if r["target"] == t and r["method"] == name]


class _Garment:
    """One held-out garment on one target body: its reference, the fields
    of its rows, and its transfer times."""

    def __init__(self, run: _Run, gt: GarmentTransfer, s: str, t: str, prep: float):
        VA, F = run.ds.garments[s][run.std]
        self.gt, self.s, self.t, self.key = gt, s, t, (t, s)
        self.Vt = run.ds.bodies[t][0]
        self.query: SurfaceQuery = run.queries[t]
        VB = run.ds.garments[s][t][0]
        self.ref = Reference(VA, VB, F, self.query, fit=run.fit.for_garment(s, t, VA, VB, F))
        self.base = {
            "target": t,
            "style": s,
            "type": str(run.ds.manifest["styles"][s].get("type", "")),
            "vertices": int(VA.shape[0]),
            "faces": int(F.shape[0]),
            "body_faces": int(run.ds.bodies[run.std][1].shape[0]),
        }
        self.times = {"prepare": prep}
        run.meshes[self.key] = {}
        run.curv[self.key] = {"standard": self.ref.rA.astype(np.float32), "redraped": self.ref.rB.astype(np.float32)}


def _transfer_seconds(gt: GarmentTransfer, res: TransferResult) -> float:
    """One transfer's time: correspondence, its solver's factorisation, solve and collision step."""
    return (
        gt.timings["correspondence"]
        + res.timings["factorisation"]
        + res.timings["solve"]
        + res.timings.get("collision", 0.0)
    )


# --------------------------------------------------------------------------
# the phases
# --------------------------------------------------------------------------
def _training_sets(run: _Run, log) -> None:
    """Training sets once per (target, correspondence, mask), and the targets' query structures."""
    ds, std = run.ds, run.std
    mpath = os.path.join(ds.root, "manifest.json")
    Vs, Fb = ds.bodies[std]
    for t in run.targets:
        pairs = ds.pairs(t)
        if len(pairs) < 2:
            raise BadDatasetError(
                f"{mpath}: body '{t}' has {len(pairs)} style(s) draped on it; leave-one-out needs at least 2"
            )
        run.pairs_of[t] = [p[0] for p in pairs]
        body = None
        for corr, mask in sorted({(v.correspondence, v.mask) for v in run.variants}):
            t0 = time.perf_counter()
            ts = build_training_set(
                Vs,
                ds.bodies[t][0],
                Fb,
                pairs,
                max_distance=run.max_distance if mask else np.inf,
                variant=corr,
                body=body,
            )
            body = ts.body
            run.tsets[(t, corr, mask)] = ts
            run.times["training_sets"][f"{t}/{corr}/{'mask' if mask else 'nomask'}"] = time.perf_counter() - t0
        log(f"{t}: training sets of {len(pairs)} styles built")
    run.queries.update({t: SurfaceQuery(ds.bodies[t][0], Fb, what=f"body '{t}'") for t in run.targets})
    run.std_query = SurfaceQuery(Vs, Fb, what=f"body '{std}'")
    names = [std, *run.targets]
    run.fit = FitMeasures({b: ds.bodies[b] for b in names}, {**run.queries, std: run.std_query}, std)


def _evaluate_style(run: _Run, s: str) -> None:
    """Every row of held-out style ``s`` on every target that has it."""
    ds = run.ds
    Vs, Fb = ds.bodies[run.std]
    t0 = time.perf_counter()
    gt = GarmentTransfer(Vs, Fb, *ds.garments[s][run.std])
    prep = time.perf_counter() - t0
    for t in run.targets:
        if s not in run.pairs_of[t]:
            continue
        g = _Garment(run, gt, s, t, prep)
        _baselines(run, g)
        _variants(run, g)
        _oracle(run, g)
        run.times["transfer"][f"{t}/{s}"] = g.times
        run.times["redrape"][f"{t}/{s}"] = drape_seconds(ds.manifest["styles"][s], t, run.build_times.get(s))


def _baselines(run: _Run, g: _Garment) -> None:
    """The rows that need no model: pushed out, the body's transform, the
    re-drape and, where the dataset has them, the perturbed drapes."""
    ref = g.ref
    t1 = time.perf_counter()
    Vu, _, _ = resolve_penetration(ref.VA, ref.F, g.query, clearance=run.params.clearance, neighbours=g.gt.neighbours)
    g.times["pushed_out"] = time.perf_counter() - t1
    run.add(g, "pushed_out", *ref.metrics(Vu))
    run.meshes[g.key]["pushed_out"] = Vu.astype(np.float32)
    res = g.gt.to_body(g.Vt, params=run.params.replace(mode="body"), body=g.query)
    g.times["body_transform"] = _transfer_seconds(g.gt, res)
    run.add(g, "body_transform", *ref.metrics(res.V, sd=res.signed_distance))
    run.meshes[g.key]["body_transform"] = res.V.astype(np.float32)
    run.add(g, "redraped", *ref.metrics(ref.VB))
    VP = run.perturbed[(g.s, run.std)]
    if VP is not None:  # the re-drape's own noise on the standard body
        run.add(
            g,
            "noise_floor",
            *ref.metrics(
                VP,
                sd=run.std_query.signed_distance(VP),
                VR=ref.VA,
                ref_query=SurfaceQuery(ref.VA, ref.F, what="standard garment"),
                rR=ref.rA,
            ),
        )
    VPt = run.perturbed[(g.s, g.t)]
    if VPt is not None:  # and on the target body
        run.add(g, "noise_floor_target", *ref.metrics(VPt, sd=g.query.signed_distance(VPt)))


def _fold_model(run: _Run, fold: dict, g: _Garment, v: Variant):
    """The leave-one-out model of variant ``v`` for garment ``g``: one fold
    per (correspondence, mask), its models by components, and for a tuned
    variant the nested tuning table (one per :func:`tuning_key`)."""
    ts = run.tsets[(g.t, v.correspondence, v.mask)]
    models = fold.setdefault((v.correspondence, v.mask), {})
    if "all" not in models:
        models["all"] = fit_model(ts, exclude=g.s, variance=1.0, min_count=run.min_count)
    model = models["all"]
    if v.mode == "predicted":
        nz = models["all"].n_components
        ck = ("x", min(v.components, nz)) if v.components is not None else ("var", v.variance)
        if ck not in models:
            if ck[0] == "x":
                models[ck] = fit_model(ts, exclude=g.s, min_count=run.min_count, components=int(ck[1] or 0))
            else:
                models[ck] = fit_model(ts, exclude=g.s, min_count=run.min_count, variance=ck[1])
        model = models[ck]
    if v.tunes(run.params):
        tk = tuning_key(v)
        if tk not in models:
            models[tk] = nested_tuning(
                model,
                g.gt,
                v,
                v.transfer_params(run.params),
                g.t,
                run.cache,
                base=models.get(("tuned", False) + tk[2:]),
            )
        model = models[tk]
    return model


def _variants(run: _Run, g: _Garment) -> None:
    """A row of every variant for garment ``g`` (its result kept until the selection)."""
    t2 = time.perf_counter()
    fold: dict = {}
    for v in run.variants:
        model = _fold_model(run, fold, g, v)
        res = g.gt.to_body(g.Vt, model=model, params=v.transfer_params(run.params), body=g.query)
        g.times[v.name] = _transfer_seconds(g.gt, res)
        r = fold_curvature(res.V, g.ref.F)
        m, h = g.ref.metrics(res.V, r=r, sd=res.signed_distance)
        m["components"] = int(model.n_components) if v.mode == "predicted" else 0
        m["pre_collision_inside_1mm"] = int(np.sum(g.query.signed_distance(res.V_solved) < -0.001))
        run.add(g, v.name, m, h)
        run.variant_V[(g.t, g.s, v.name)] = res.V.astype(np.float32)
        run.variant_r[(g.t, g.s, v.name)] = r.astype(np.float32)
        if v == MEAN_ONLY:
            run.add(g, "mean_only", dict(m), h)
            run.meshes[g.key]["mean_only"] = res.V.astype(np.float32)
            run.curv[g.key]["mean_only"] = r.astype(np.float32)
    run.times["folds"][f"{g.t}/{g.s}"] = time.perf_counter() - t2


def _oracle(run: _Run, g: _Garment) -> None:
    """The bound of every displacement field: the field solve at the
    garment's untuned anchor length fed the re-drape's own displacement
    (anchors = B), so the result is B above the anchor length and the
    standard garment's detail below it, then the collision step."""
    F = g.ref.F
    solver = g.gt.solver_for(g.gt.field_anchor(run.params))
    Vo = solver.solve(np.broadcast_to(np.eye(3), (F.shape[0], 3, 3)), g.ref.VB)
    Vo, sdo, _ = resolve_penetration(Vo, F, g.query, clearance=run.params.clearance, neighbours=g.gt.neighbours)
    run.add(g, "oracle_field", *g.ref.metrics(Vo, sd=sdo))


def _select(run: _Run, sel_body: str, tie_margin: float) -> dict:
    """The ``selection`` of ``results.json``: every variant's floor
    shortfall and score on the selection body, and the one chosen."""
    push = {r["style"]: r for r in run.rows_of(sel_body, "pushed_out")}
    noise = {r["style"]: r for r in run.rows_of(sel_body, "noise_floor_target")}
    scores = {n: rounded(selection_score(run.rows_of(sel_body, n), push)) for n in run.names}
    shortfalls = {n: rounded(floor_shortfall(run.rows_of(sel_body, n), push, noise)) for n in run.names}
    chosen, ties = choose_variant(run.names, shortfalls, scores, tie_margin)
    return {
        "body": sel_body,
        "chosen": chosen,
        "shortfalls": shortfalls,
        "scores": scores,
        "default": FIELD_VARIANT.name,
        "tie_margin": rounded(tie_margin),
        "ties": ties,
        "within_reach": sorted(within_reach(push, noise)),
        "criterion": CRITERION,
    }


def _add_method_rows(run: _Run, chosen: str) -> None:
    """The chosen variant's rows, histograms, meshes and times again as ``method``."""
    for t in run.targets:
        for r in run.rows_of(t, chosen):
            run.rows.append({**r, "method": "method"})
        run.hists[t]["method"] = {k: v.copy() for k, v in run.hists[t][chosen].items()}
        for s in run.pairs_of[t]:
            run.meshes[(t, s)]["method"] = run.variant_V[(t, s, chosen)]
            run.curv[(t, s)]["method"] = run.variant_r[(t, s, chosen)]
            run.times["transfer"][f"{t}/{s}"]["method"] = run.times["transfer"][f"{t}/{s}"][chosen]


def _summary(run: _Run, t: str, order: list[str]) -> dict:
    """Per row of target ``t``: the means over its garments (inside: totals;
    the minimum signed distance), and a transfer's shortfall and score."""
    push = {r["style"]: r for r in run.rows_of(t, "pushed_out")}
    noise = {r["style"]: r for r in run.rows_of(t, "noise_floor_target")}
    out = {}
    for n in order:
        rs = run.rows_of(t, n)
        if not rs:
            continue
        d: dict[str, Any] = {"garments": len(rs)}
        for c in METRIC_COLUMNS:
            vals = [r[c] for r in rs]
            d[c] = (
                int(sum(vals))
                if c.startswith("inside")
                else (rounded(min(vals), 4) if c == "min_signed_distance" else rounded(np.mean(vals), 6))
            )
        if n not in REFERENCE_ROWS:
            d["shortfall"] = rounded(floor_shortfall(rs, push, noise))
            d["score"] = rounded(selection_score(rs, push))
        out[n] = d
    return out


def _results(run: _Run, selection: dict) -> dict:
    """``results.json``: the rows in order, the summaries, floors, Table 1 and distributions."""
    order = ["method", *BASELINES, *run.names]
    rank = {n: i for i, n in enumerate(order)}
    run.rows.sort(key=lambda r: (run.targets.index(r["target"]), r["style"], rank[r["method"]]))
    of = {t: [r for r in run.rows if r["target"] == t] for t in run.targets}
    return {
        "format": "gst-evaluation",
        "version": 1,
        "dataset": os.path.abspath(run.ds.root),
        "standard_body": run.std,
        "targets": run.targets,
        "styles": {t: run.pairs_of[t] for t in run.targets},
        "variants": [v.to_json() for v in run.variants],
        "selection": selection,
        "rows": run.rows,
        "summary": {t: _summary(run, t, order) for t in run.targets},
        "floors": {t: floors_of(of[t]) for t in run.targets},
        "table1": {t: table1_rows(of[t]) for t in run.targets},
        "distributions": {
            t: {
                n: {k: [int(x) for x in v] for k, v in h.items()}
                for n, h in sorted(run.hists[t].items(), key=lambda kv: rank[kv[0]])
            }
            for t in run.targets
        },
        "bins": {"delta_r": list(DELTA_R_BINS), "signed_distance_mm": list(SIGNED_DISTANCE_BINS_MM)},
        "paper": [dict(p) for p in PAPER_TABLE1],
        "params": {
            "max_distance": run.max_distance,
            "min_count": run.min_count,
            "clearance": run.params.clearance,
            "anchor_length": run.params.anchor_length,
        },
    }
