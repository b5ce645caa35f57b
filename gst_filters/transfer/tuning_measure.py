"""Measuring a model's tuning table at learn time (:mod:`gst_filters.transfer.tuning`).

For every training style and every candidate of the anchor length, the
style is transferred by the model learned from the *other* styles and
scored against its own target drape (:func:`~gst_filters.transfer.tuning.floor_term`).
"""

from __future__ import annotations

import numpy as np

from gst_filters.errors import BadParameterError
from gst_filters.geometry.curvature import fold_curvature
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.transfer.garment import GarmentTransfer
from gst_filters.transfer.params import TransferParams
from gst_filters.transfer.penetration import resolve_penetration
from gst_filters.transfer.tuning import (
    FIELD_TUNE_LOOSE,
    check_anchors,
    check_candidates,
    floor_term,
    likest_styles,
    with_tuning,
    without_styles,
)

__all__ = ["style_reference", "style_terms", "tune_model", "tune_for_garment"]


def style_reference(gt: GarmentTransfer, VB, body_query: SurfaceQuery, *, clearance: float) -> tuple:
    """What a training style's transfers are scored against (:func:`style_terms`):
    ``(rA, rB, VB query, pushed_surface_mean)``, the fold curvature of its
    standard and target drapes, a :class:`~gst_filters.geometry.fit_metrics.SurfaceQuery`
    of the target drape, and the mean distance (mm) to it of the untouched
    garment pushed out of the target body (``body_query``)."""
    F = gt.Fg
    q = SurfaceQuery(VB, F, what="target drape")
    Vu, _, _ = resolve_penetration(gt.Vg, F, body_query, clearance=clearance, neighbours=gt.neighbours)
    return fold_curvature(gt.Vg, F), fold_curvature(VB, F), q, float(q.distance(Vu).mean()) * 1000.0


def style_terms(
    gt: GarmentTransfer,
    model_without,
    V_target_body,
    VB,
    body_query,
    candidates,
    *,
    reference=None,
    params: TransferParams | None = None,
    anchors=None,
    known: dict | None = None,
    keep: bool = False,
) -> np.ndarray:
    """The floor term (:func:`~gst_filters.transfer.tuning.floor_term`) of one
    training style transferred with each loose anchor length of
    ``candidates`` by ``model_without`` (a model without that style), against
    its target drape ``VB``; ``anchors``: each candidate's tight anchor
    length (0 or None: that of ``params``).

    ``gt``: the style's :class:`~gst_filters.transfer.garment.GarmentTransfer`;
    ``body_query``: a query structure of the target body; ``reference``:
    :func:`style_reference` (computed when None); ``params``: the other
    settings of mode field; ``known``: the terms by anchor length of this
    style and model measured before (filled in here); ``keep``: the
    transfer's caches of the model kept for more candidates (else freed)."""
    params = (params or TransferParams()).replace(mode="field", resolve_collisions=True)
    F = gt.Fg
    if reference is None:
        reference = style_reference(gt, VB, body_query, clearance=params.clearance)
    rA, rB, q, pushed_surface_mean = reference
    r_red = float(np.abs(rB - rA).mean())
    c = check_candidates(candidates)
    a_c = check_anchors(anchors, c.size)
    out = []
    # candidates that give this garment the same anchor length (every loose
    # length, for a garment as tight as the tight offset) give the same
    # transfer: measured once
    by_length: dict[float, float] = {} if known is None else known
    for b, a in zip(c, a_c):
        p = params.replace(field_anchor_loose=float(b), **({"field_anchor_length": float(a)} if a > 0 else {}))
        length = gt.field_anchor(p, float(b))
        if length not in by_length:
            res = gt.to_body(V_target_body, model=model_without, params=p, body=body_query)
            gt.drop_factors()  # (each length is transferred once: its memory free for the next)
            r = fold_curvature(res.V, F)
            by_length[length] = floor_term(
                float(np.abs(r - rA).mean()),
                r_red,
                float(q.distance(res.V).mean()) * 1000.0,
                pushed_surface_mean,
                int(res.stats.get("inside_1mm", 0)),
            )
        out.append(by_length[length])
    if not keep:
        _free(gt)
    return np.asarray(out, dtype=np.float64)


def _free(gt: GarmentTransfer) -> None:
    """Drop a transfer's caches of one model (their memory)."""
    gt._field_cache = gt._likeness_cache = gt._operator_cache = None


def tune_model(
    model,
    pairs,
    V_standard_body,
    V_target_body,
    F_body,
    *,
    candidates=FIELD_TUNE_LOOSE,
    styles=None,
    log=None,
    params: TransferParams | None = None,
    anchors=None,
    first_settles: bool = False,
):
    """``model`` with its tuning table: for each style of ``styles`` (default
    all of the model's) the terms of :func:`style_terms` with the model
    learned from the others (:func:`~gst_filters.transfer.tuning.without_styles`);
    the rows of the other styles NaN (a table of a few rows serves the
    garments whose likest styles they are).

    ``first_settles`` (a table for one garment, whose likest styles are
    ``styles``): the first candidate is measured for every style first,
    and where each of its terms is 0 the other candidates are not measured
    (NaN): a term is never below 0, so the first candidate, which wins
    ties, is the choice whatever they would be
    (:func:`~gst_filters.transfer.tuning.choose_loose`).

    ``pairs``: ``(name, V_standard_garment, V_target_garment, F)`` of the
    training styles (those of the model; others are ignored); ``anchors``:
    each candidate's tight anchor length
    (:func:`~gst_filters.transfer.tuning.tight_candidates`; None: the
    transfer's own for every candidate); ``log``: called with a line per style."""
    c = check_candidates(candidates)
    a_c = check_anchors(anchors, c.size)
    names = [str(s) for s in model.style_names]
    want = names if styles is None else [str(s) for s in styles]
    by_name = {str(p[0]): p for p in pairs}
    missing = [s for s in want if s not in by_name]
    if missing:
        raise BadParameterError("tuning: no drapes of the style(s) " + ", ".join(missing))
    unknown = [s for s in want if s not in names]
    if unknown:
        raise BadParameterError("tuning: style(s) not in the model: " + ", ".join(unknown))
    T = np.full((len(names), c.size), np.nan)
    if (
        model.tuning_terms is not None
        and model.tuning_loose is not None
        and np.array_equal(np.asarray(model.tuning_loose), c)
        and np.array_equal(check_anchors(model.tuning_anchor, c.size), a_c)
    ):
        T[:] = np.asarray(model.tuning_terms)
    q = SurfaceQuery(V_target_body, F_body, what="target body")
    ps = (params or TransferParams()).replace(mode="field", resolve_collisions=True)
    if first_settles and c.size > 1:
        firsts = [
            _first_term(s, by_name[s], model, V_standard_body, V_target_body, F_body, q, c, a_c, ps) for s in want
        ]
        if all(f[0] == 0 for f in firsts):
            for f in firsts:
                _free(f[1])
            for j, s in enumerate(want):
                T[names.index(s), 0] = 0.0
                if log:
                    log(f"tuning: {s} ({j + 1}/{len(want)}; its first candidate meets every floor)")
            return with_tuning(model, c, T, anchors=a_c)
    kept: dict[str, tuple] = {s: f[1:] for s, f in zip(want, firsts)} if first_settles and c.size > 1 else {}
    for j, s in enumerate(want):
        _, VA, VB, F = by_name[s]
        if s in kept:
            gt, ref, known, others = kept[s]
        else:
            gt, ref, known = GarmentTransfer(V_standard_body, F_body, VA, F), None, None
            others = without_styles(model, s)
        T[names.index(s)] = style_terms(
            gt, others, V_target_body, VB, q, c, params=ps, anchors=a_c, reference=ref, known=known
        )
        if log:
            log(f"tuning: {s} ({j + 1}/{len(want)})")
    return with_tuning(model, c, T, anchors=a_c)


def _first_term(name, pair, model, V_standard_body, V_target_body, F_body, q, c, a_c, params):
    """``(term, transfer, reference, known, model without it)`` of style
    ``name``'s first candidate (:func:`tune_model`'s ``first_settles``),
    what the other candidates would reuse kept (the transfer's caches too)."""
    _, VA, VB, F = pair
    gt = GarmentTransfer(V_standard_body, F_body, VA, F)
    ref = style_reference(gt, VB, q, clearance=params.clearance)
    known: dict[float, float] = {}
    others = without_styles(model, name)
    t = style_terms(
        gt, others, V_target_body, VB, q, c[:1], params=params, anchors=a_c[:1], reference=ref, known=known, keep=True
    )
    return float(t[0]), gt, ref, known, others


def tune_for_garment(
    model,
    pairs,
    V_standard_body,
    V_target_body,
    F_body,
    V_garment,
    F_garment,
    *,
    candidates=FIELD_TUNE_LOOSE,
    log=None,
    params: TransferParams | None = None,
    anchors=None,
):
    """:func:`tune_model` for the rows one garment reads: those of its
    likest styles (seconds instead of minutes; a transfer of another garment
    whose likest styles differ is not tuned)."""
    params = params or TransferParams()
    gt = GarmentTransfer(V_standard_body, F_body, V_garment, F_garment)
    return tune_model(
        model,
        pairs,
        V_standard_body,
        V_target_body,
        F_body,
        candidates=candidates,
        styles=likest_styles(gt, model, params),
        log=log,
        params=params,
        anchors=anchors,
        first_settles=True,
    )
