"""The loose garments' anchor length of mode ``field``, chosen per garment
from how its likest training styles transfer (docs/method.md, "The anchor
tuned on the likest styles").

The reconstruction of mode ``field`` follows the learned displacement
field at scales longer than its anchor length and keeps the garment's own
shape (its folds) below it, so the anchor length trades the issue's style
floor against its distance floor; which way a garment leans depends on
the garment (a flared skirt keeps its folds only with a longer anchor, a
loose dress needs a shorter one to follow the field).  A model can carry,
for every training style i and every candidate ``b`` of the loose anchor
length (``FIELD_TUNE_LOOSE``), the floor term of that style transferred
with ``b`` by the model learned from the *other* styles, against the
style's own target drape (:func:`floor_term`, the term of the evaluation's
floor shortfall): :func:`tune_model`, at learn time.  A new garment takes
the candidate of the lowest mean term over its ``FIELD_TUNE_STYLES`` likest
training styles (:func:`choose_loose`; the likeness is the field's own,
over the whole garment), the first candidate (the default) on a tie.

Nothing here looks at the new garment's own target drape: the terms are
those of the training styles, measured on their drapes, which a model has
anyway.

The table can also hold candidates of the tight anchor length (the anchor
of a garment that lies on the skin, ``FIELD_ANCHOR_LENGTH``): with
``anchors`` each candidate is a pair (tight, loose), tight 0 meaning the
transfer's own; :func:`tight_candidates` gives the loose candidates with
the transfer's own tight length and then again with each of
``FIELD_TUNE_TIGHT`` (a jumpsuit on the apple body keeps more of its folds
with 1.5 cm; docs/evaluation.md, twenty-eighth session).  Off by default
(it ties on the pear body, on which the defaults are chosen).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gst_filters.errors import BadModelError, BadParameterError

__all__ = ["FIELD_TUNE_LOOSE", "FIELD_TUNE_TIGHT", "FIELD_TUNE_STYLES", "floor_term", "tight_candidates",
           "check_anchors", "without_styles", "style_terms", "style_reference", "tune_model", "tune_for_garment", "with_tuning", "likest_styles", "choose_loose"]

#: the candidates of the loose anchor length (m); the first is the
#: library's default (FIELD_ANCHOR_LOOSE) and wins ties
FIELD_TUNE_LOOSE = (0.025, 0.02, 0.03)
#: the tight anchor lengths (m) a table of :func:`tight_candidates` tries
#: beside the transfer's own (FIELD_ANCHOR_LENGTH, 1 cm)
FIELD_TUNE_TIGHT = (0.015,)
#: the number of likest training styles whose terms choose the candidate
FIELD_TUNE_STYLES = 3


def floor_term(r_ab: float, r_ab_redraped: float, surface_mean: float, pushed_surface_mean: float,
               inside_1mm: int) -> float:
    """How far one transfer is from the issue's floors (0: all met): the
    style ratio's miss ``max(0, r_ab / (0.5 r_ab_redraped) - 1)``, the
    distance's ``max(0, surface_mean / d_floor - 1)`` with ``d_floor =
    min(10 mm, 0.5 pushed_surface_mean)`` (distances in mm), and 1 where a
    vertex is more than 1 mm inside the body."""
    t = 0.0
    d_floor = min(10.0, 0.5 * float(pushed_surface_mean))
    if d_floor > 0:
        t += max(0.0, float(surface_mean) / d_floor - 1.0)
    if r_ab_redraped > 0:
        t += max(0.0, float(r_ab) / (0.5 * float(r_ab_redraped)) - 1.0)
    return t + (1.0 if inside_1mm > 0 else 0.0)


def without_styles(model, drop):
    """A copy of ``model`` for mode ``field`` without the displacement-field
    samples of the styles ``drop`` (names): the field, the likeness and the
    tuning table of the other styles.  Its PCA part (mean, components) is
    the model's own and is not for the other modes."""
    names = [str(s) for s in model.style_names]
    drop = {str(s) for s in ([drop] if isinstance(drop, str) else drop)}
    if model.field_counts is None:
        raise BadModelError(f"model {model.source}: has no per-style field samples (format 2/3)")
    keep = np.array([s not in drop for s in names])
    counts = np.asarray(model.field_counts, dtype=np.int64)
    per_sample = np.repeat(keep, counts)
    kw = dict(
        style_names=np.asarray(model.style_names)[keep],
        train_coefficients=np.asarray(model.train_coefficients)[keep],
        train_features=np.asarray(model.train_features)[keep],
        field_points=np.asarray(model.field_points)[per_sample],
        field_displacements=np.asarray(model.field_displacements)[per_sample],
        field_offsets=(np.asarray(model.field_offsets)[per_sample]
                       if len(model.field_offsets) == per_sample.shape[0] else model.field_offsets),
        field_counts=counts[keep].astype(np.int32),
    )
    if model.tuning_terms is not None:
        kw["tuning_terms"] = np.asarray(model.tuning_terms)[keep]
    out = dataclasses.replace(model, **kw)
    for cache in ("_field_trees", "_style_trees"):
        out.__dict__.pop(cache, None)
    return out


def style_reference(gt, VB, body_query, *, clearance=None) -> tuple:
    """What a training style's transfers are scored against (:func:`style_terms`):
    ``(rA, rB, VB query, pushed_surface_mean)``, the fold curvature of its
    standard and target drapes, a :class:`~.fit_metrics.SurfaceQuery` of the
    target drape, and the mean distance (mm) to it of the untouched garment
    pushed out of the target body (``body_query``)."""
    from gst_filters.geometry.curvature import fold_curvature
    from gst_filters.geometry.fit_metrics import SurfaceQuery
    from gst_filters.transfer.garment import CLEARANCE, resolve_penetration

    clearance = CLEARANCE if clearance is None else float(clearance)
    F = gt.Fg
    q = SurfaceQuery(VB, F, what="target drape")
    Vu, _, _ = resolve_penetration(gt.Vg, F, body_query, clearance=clearance, neighbours=gt.neighbours)
    return fold_curvature(gt.Vg, F), fold_curvature(VB, F), q, float(q.distance(Vu).mean()) * 1000.0


def style_terms(gt, model_without, V_target_body, VB, body_query, candidates, *,
                reference=None, field_kw=None, clearance=None, anchors=None) -> np.ndarray:
    """The floor term (:func:`floor_term`) of one training style transferred
    with each loose anchor length of ``candidates`` by ``model_without``
    (a model without that style), against its target drape ``VB``;
    ``anchors``: each candidate's tight anchor length (0 or None: that of
    ``field_kw``, the transfer's own).

    ``gt``: the style's :class:`~.transfer.GarmentTransfer`;
    ``body_query``: a :class:`~.fit_metrics.SurfaceQuery` of the target
    body; ``reference``: :func:`style_reference` (computed when None);
    ``field_kw``: the other settings of mode field."""
    from gst_filters.geometry.curvature import fold_curvature
    from gst_filters.transfer.garment import CLEARANCE

    F = gt.Fg
    clearance = CLEARANCE if clearance is None else float(clearance)
    if reference is None:
        reference = style_reference(gt, VB, body_query, clearance=clearance)
    rA, rB, q, pushed_surface_mean = reference
    r_red = float(np.abs(rB - rA).mean())
    c = check_candidates(candidates)
    a_c = check_anchors(anchors, c.size)
    out = []
    for b, a in zip(c, a_c):
        kw = dict(field_kw or {})
        if a > 0:
            kw["field_anchor_length"] = float(a)
        res = gt.to_body(V_target_body, model=model_without, mode="field", body=body_query, clearance=clearance,
                         field_anchor_loose=float(b), field_tune=False, **kw)
        r = fold_curvature(res.V, F)
        out.append(floor_term(float(np.abs(r - rA).mean()), r_red, float(q.distance(res.V).mean()) * 1000.0,
                              pushed_surface_mean, int(res.stats.get("inside_1mm", 0))))
    gt._field_cache = gt._likeness_cache = None  # (they hold the model)
    return np.asarray(out, dtype=np.float64)


def check_candidates(candidates) -> np.ndarray:
    c = np.asarray(candidates, dtype=np.float64).reshape(-1)
    if c.size == 0 or not (np.isfinite(c).all() and (c > 0).all()):
        raise BadParameterError(f"tuning candidates must be loose anchor lengths > 0 (metres), got {candidates!r}")
    return c


def check_anchors(anchors, n: int) -> np.ndarray:
    """The candidates' tight anchor lengths (n,) (None: 0, the transfer's own)."""
    if anchors is None:
        return np.zeros(n)
    a = np.asarray(anchors, dtype=np.float64).reshape(-1)
    if a.size != n or not (np.isfinite(a).all() and (a >= 0).all()):
        raise BadParameterError(f"tuning: the tight anchor lengths must be {n} lengths >= 0 (metres; 0: the "
                                f"transfer's own), got {anchors!r}")
    return a


def tight_candidates(loose=FIELD_TUNE_LOOSE, tight=FIELD_TUNE_TIGHT) -> tuple:
    """``(candidates, anchors)`` of a table that tunes the tight anchor
    length too: the loose candidates with the transfer's own tight length
    (anchor 0; the first wins ties, as without), then with each of ``tight``."""
    c = check_candidates(loose)
    t = check_anchors(tight, len(tight))
    if not (t > 0).all():
        raise BadParameterError(f"tuning: tight anchor lengths must be > 0 (metres), got {tight!r}")
    return np.tile(c, 1 + t.size), np.concatenate([np.zeros(c.size)] + [np.full(c.size, x) for x in t])


def tune_model(model, pairs, V_standard_body, V_target_body, F_body, *, candidates=FIELD_TUNE_LOOSE,
               styles=None, log=None, field_kw=None, anchors=None):
    """``model`` with its tuning table: for each style of ``styles`` (default
    all of the model's) the terms of :func:`style_terms` with the model
    learned from the others (:func:`without_styles`); the rows of the other
    styles NaN (a table of a few rows serves the garments whose likest
    styles they are; the evaluation fills only those).

    ``pairs``: ``(name, V_standard_garment, V_target_garment, F)`` of the
    training styles (those of the model; others are ignored); ``anchors``:
    each candidate's tight anchor length (:func:`tight_candidates`; None:
    the transfer's own for every candidate)."""
    from gst_filters.geometry.fit_metrics import SurfaceQuery
    from gst_filters.transfer.garment import GarmentTransfer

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
    if model.tuning_terms is not None and model.tuning_loose is not None and \
            np.array_equal(np.asarray(model.tuning_loose), c) and \
            np.array_equal(check_anchors(model.tuning_anchor, c.size), a_c):
        T[:] = np.asarray(model.tuning_terms)
    q = SurfaceQuery(V_target_body, F_body, what="target body")
    for j, s in enumerate(want):
        _, VA, VB, F = by_name[s]
        gt = GarmentTransfer(V_standard_body, F_body, VA, F)
        T[names.index(s)] = style_terms(gt, without_styles(model, s), V_target_body, VB, q, c,
                                        field_kw=field_kw, anchors=a_c)
        if log:
            log(f"tuning: {s} ({j + 1}/{len(want)})")
    return with_tuning(model, c, T, anchors=a_c)


def with_tuning(model, candidates, terms, anchors=None):
    """``model`` with the tuning table (candidates (c,), terms (k, c), the
    candidates' tight anchor lengths (c,), None or 0: the transfer's own)."""
    c = check_candidates(candidates)
    a_c = check_anchors(anchors, c.size)
    T = np.asarray(terms, dtype=np.float64)
    if T.shape != (len(model.style_names), c.size):
        raise BadParameterError(f"tuning terms must be ({len(model.style_names)}, {c.size}), got {T.shape}")
    return dataclasses.replace(model, tuning_loose=c, tuning_terms=T,
                               tuning_anchor=a_c if (a_c > 0).any() else None)


def likest_styles(gt, model, k: int = FIELD_TUNE_STYLES, *, offset_scale=None, looseness_scale=None,
                  among=None) -> list[str]:
    """The ``k`` training styles of ``model`` likest to the garment of
    ``gt`` over the whole garment (the field's likeness,
    :meth:`~.transfer.GarmentTransfer.style_weights` with radius 0 and
    scale 1: the lowest mean miss, times the likeness in looseness where
    ``looseness_scale`` > 0, default the field's), ties by the model's
    order; ``among``: only those names."""
    W = gt.style_weights(model, 1.0, 0.0, offset_scale, looseness_scale)
    if W is None:
        raise BadModelError(f"model {model.source}: has no per-style field samples (format 2/3)")
    names = [str(s) for s in model.style_names]
    w = np.asarray(W[0], dtype=np.float64)
    order = sorted(range(len(names)), key=lambda i: (-w[i], i))
    pick = [names[i] for i in order if among is None or names[i] in among]
    return pick[:int(k)]


def choose_loose(gt, model, k: int = FIELD_TUNE_STYLES, *, offset_scale=None, looseness_scale=None):
    """``(loose anchor length, styles, tight anchor length)``: the candidate
    of the model's tuning table with the lowest mean term over the
    garment's ``k`` likest training styles (:func:`likest_styles`), the
    first candidate on a tie (the tight length None where the candidate
    keeps the transfer's own); None where the model has no table or the
    table lacks a row of one of those styles (a model tuned for another
    garment)."""
    if model.tuning_terms is None or model.tuning_loose is None:
        return None
    T = np.asarray(model.tuning_terms, dtype=np.float64)
    names = [str(s) for s in model.style_names]
    sib = likest_styles(gt, model, k, offset_scale=offset_scale, looseness_scale=looseness_scale)
    rows = T[[names.index(s) for s in sib]]
    if not np.isfinite(rows).all():
        return None
    mean = rows.mean(axis=0)
    j = int(np.flatnonzero(mean == mean.min())[0])
    a = float(check_anchors(model.tuning_anchor, mean.size)[j])
    return float(np.asarray(model.tuning_loose)[j]), sib, (a if a > 0 else None)


def tune_for_garment(model, pairs, V_standard_body, V_target_body, F_body, V_garment, F_garment, *,
                     k: int = FIELD_TUNE_STYLES, candidates=FIELD_TUNE_LOOSE, log=None, field_kw=None,
                     anchors=None):
    """:func:`tune_model` for the rows one garment reads: those of its
    ``k`` likest styles (seconds instead of minutes; a transfer of another
    garment whose likest styles differ is not tuned)."""
    from gst_filters.transfer.garment import GarmentTransfer

    gt = GarmentTransfer(V_standard_body, F_body, V_garment, F_garment)
    tau = None if not field_kw else field_kw.get("field_offset_scale")
    s_loose = None if not field_kw else field_kw.get("field_looseness_scale")
    return tune_model(model, pairs, V_standard_body, V_target_body, F_body, candidates=candidates,
                      styles=likest_styles(gt, model, k, offset_scale=tau, looseness_scale=s_loose), log=log,
                      field_kw=field_kw, anchors=anchors)
