"""Mode ``field``'s loose anchor length chosen per garment from a tuning
table (docs/method.md, "The anchor tuned on the likest styles").

The reconstruction of mode ``field`` follows the learned displacement
field at scales longer than its anchor length and keeps the garment's own
shape (its folds) below it, so the anchor length trades the style floor
against the distance floor; which way a garment leans depends on the
garment (a flared skirt keeps its folds only with a longer anchor, a loose
dress needs a shorter one to follow the field).  A model can carry, for
every training style i and every candidate ``b`` of the loose anchor length
(:data:`FIELD_TUNE_LOOSE`), the floor term of that style transferred with
``b`` by the model learned from the *other* styles, against the style's own
target drape (:func:`floor_term`; measured at learn time by
:mod:`gst_filters.transfer.tuning_measure`).  A new garment takes the
candidate of the lowest mean term over its likest training styles
(:func:`choose_loose`; the likeness is the field's own, over the whole
garment), the first candidate (the default) on a tie.  Nothing here looks
at the new garment's own target drape.

A table can also hold candidates of the tight anchor length: each candidate
is then a pair (tight, loose), tight 0 meaning the transfer's own
(:func:`tight_candidates`: the loose candidates with the transfer's own
tight length, then again with each of :data:`FIELD_TUNE_TIGHT`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gst_filters.errors import BadParameterError

__all__ = [
    "FIELD_TUNE_LOOSE",
    "FIELD_TUNE_TIGHT",
    "floor_term",
    "check_candidates",
    "check_anchors",
    "tight_candidates",
    "with_tuning",
    "without_styles",
    "likest_styles",
    "choose_loose",
]

#: the candidates of the loose anchor length (m); the first is the length
#: of a model without a table and wins ties
FIELD_TUNE_LOOSE = (0.025, 0.02, 0.03)
#: the tight anchor lengths (m) a table of :func:`tight_candidates` tries
#: beside the transfer's own (1 cm)
FIELD_TUNE_TIGHT = (0.015,)


def floor_term(
    r_ab: float, r_ab_redraped: float, surface_mean: float, pushed_surface_mean: float, inside_1mm: int
) -> float:
    """How far one transfer is from the floors (0: all met): the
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


def check_candidates(candidates) -> np.ndarray:
    """The candidates (c,) as floats, each a length > 0, or BadParameterError."""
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
        raise BadParameterError(
            f"tuning: the tight anchor lengths must be {n} lengths >= 0 (metres; 0: the "
            f"transfer's own), got {anchors!r}"
        )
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


def with_tuning(model, candidates, terms, anchors=None):
    """``model`` with the tuning table (candidates (c,), terms (k, c), the
    candidates' tight anchor lengths (c,), None or 0: the transfer's own)."""
    c = check_candidates(candidates)
    a_c = check_anchors(anchors, c.size)
    T = np.asarray(terms, dtype=np.float64)
    if T.shape != (len(model.style_names), c.size):
        raise BadParameterError(f"tuning terms must be ({len(model.style_names)}, {c.size}), got {T.shape}")
    return dataclasses.replace(model, tuning_loose=c, tuning_terms=T, tuning_anchor=a_c if (a_c > 0).any() else None)


def without_styles(model, drop):
    """A copy of ``model`` for mode ``field`` without the displacement-field
    samples of the styles ``drop`` (names): the field, the likeness and the
    tuning table of the other styles.  Its PCA part (mean, components) is
    the model's own and is not for the other modes."""
    names = [str(s) for s in model.style_names]
    drop = {str(s) for s in ([drop] if isinstance(drop, str) else drop)}
    keep = np.array([s not in drop for s in names])
    counts = np.asarray(model.field_counts, dtype=np.int64)
    per_sample = np.repeat(keep, counts)
    kw = dict(
        style_names=np.asarray(model.style_names)[keep],
        train_coefficients=np.asarray(model.train_coefficients)[keep],
        train_features=np.asarray(model.train_features)[keep],
        field_points=np.asarray(model.field_points)[per_sample],
        field_displacements=np.asarray(model.field_displacements)[per_sample],
        field_offsets=(
            np.asarray(model.field_offsets)[per_sample]
            if len(model.field_offsets) == per_sample.shape[0]
            else model.field_offsets
        ),
        field_counts=counts[keep].astype(np.int32),
    )
    if model.tuning_terms is not None:
        kw["tuning_terms"] = np.asarray(model.tuning_terms)[keep]
    out = dataclasses.replace(model, **kw)
    for cache in ("_field_trees", "_style_grids", "_field_parent"):
        out.__dict__.pop(cache, None)
    if len(model.field_offsets) == per_sample.shape[0]:
        # the field's query structures are the model's with these samples
        # left out (transfer.field.parent_view); a copy of a copy points at
        # the first model
        parent = vars(model).get("_field_parent")
        if parent is not None:
            root, root_keep, root_styles = parent
            sel = np.flatnonzero(root_keep)
            per_sample = np.zeros(root_keep.shape[0], dtype=bool)
            per_sample[sel[np.repeat(keep, counts)]] = True
            keep_styles = np.zeros(root_styles.shape[0], dtype=bool)
            keep_styles[np.flatnonzero(root_styles)[keep]] = True
            model, keep = root, keep_styles
        out.__dict__["_field_parent"] = (model, per_sample, keep)
    return out


def likest_styles(gt, model, params, *, among=None) -> list[str]:
    """The ``params.field_tune_styles`` training styles of ``model`` likest to
    the garment of ``gt`` (a :class:`~gst_filters.transfer.garment.GarmentTransfer`)
    over the whole garment (the field's likeness with radius 0 and scale 1:
    the lowest mean miss, times the likeness in looseness), ties by the
    model's order; ``among``: only those names."""
    W = gt.style_weights(model, params.replace(field_style_scale=1.0, field_style_radius=0.0))
    names = [str(s) for s in model.style_names]
    w = np.asarray(W[0], dtype=np.float64)
    order = sorted(range(len(names)), key=lambda i: (-w[i], i))
    pick = [names[i] for i in order if among is None or names[i] in among]
    return pick[: int(params.field_tune_styles)]


def choose_loose(gt, model, params):
    """``(loose anchor length, styles, tight anchor length)``: the candidate
    of the model's tuning table with the lowest mean term over the
    garment's likest training styles (:func:`likest_styles`), the first
    candidate on a tie (the tight length None where the candidate keeps the
    transfer's own); None where the model has no table or the table lacks a
    row of one of those styles (a model tuned for another garment).  Rows
    that hold only the first candidate's term, 0 in each (a table measured
    for one garment whose first candidate met every floor:
    :func:`~gst_filters.transfer.tuning_measure.tune_model`), choose it."""
    if model.tuning_terms is None or model.tuning_loose is None:
        return None
    T = np.asarray(model.tuning_terms, dtype=np.float64)
    names = [str(s) for s in model.style_names]
    sib = likest_styles(gt, model, params)
    rows = T[[names.index(s) for s in sib]]
    if np.isfinite(rows).all():
        mean = rows.mean(axis=0)
        j = int(np.flatnonzero(mean == mean.min())[0])
    elif (rows[:, 0] == 0).all():  # (terms are >= 0: the first candidate wins whatever the others)
        j = 0
    else:
        return None
    a = float(check_anchors(model.tuning_anchor, rows.shape[1])[j])
    return float(np.asarray(model.tuning_loose)[j]), sib, (a if a > 0 else None)
