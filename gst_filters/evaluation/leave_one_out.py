"""Leave-one-out evaluation of the garment style transfer (issue 5; METHOD.md
"Evaluation"): the seed paper's Table 1 on a dataset folder, beside
baselines and fit metrics.

For every target body (pear and apple by default) and every style that has
a garment on it, the style is held out: a model is fitted on the other
styles, the held-out standard garment ``A`` is transferred to the target
body, and the result ``X`` is compared with the held-out style's own drape
on the target body ``B`` (the "re-draped" garment) and with ``A``.

Rows ("methods")
----------------
* every *variant* of the method (:class:`Variant`): what is applied to the
  new garment (``mean``: the model's mean, beta = 0; ``predicted``: mean +
  components with beta predicted from the garment's looseness by ridge
  regression), the correspondence (``pass1`` as in the paper, or
  ``averaged``), with or without the coverage mask (``mask``:
  ``max_distance``; ``nomask``: every body triangle valid, as the paper
  does), and for ``predicted`` the number of components (a count ``x=N``
  or an explained-variance fraction ``var=F``); and ``field/pass1/nomask``,
  the variant beside the paper's (mode ``field``: the garment's own shape
  moved by the training garments' displacement field, low-passed; it uses
  neither correspondence nor mask), at its default anchor length and at
  others (``field/pass1/nomask/anchor=F``, metres: the length above which
  the garment follows the field) and at other widths of its kernel in the
  cloth's offset from the skin (``field/pass1/nomask/offset=F``, metres;
  0: nearness in space alone) and ridges on the slopes of its local-linear
  fit (``field/pass1/nomask/slope=F``; 0: the kernel mean);
* ``method``: the variant chosen on the selection body (pear) by
  :func:`floor_shortfall` (how far it is from the issue's floors on the
  garments where they are within reach; ties by :func:`selection_score`),
  reported under this name on every body, so that the default is not
  picked on the numbers it is judged by (apple);
* baselines: ``pushed_out`` (the untouched standard garment pushed out of
  the target body), ``mean_only`` (the mean deformation alone with the
  paper's correspondence and the mask: the variant ``mean/pass1/mask``),
  ``body_transform`` (the body's own per-triangle transform, Eq. 4 on the
  standard -> target body pair, carried to the garment through the
  correspondence), ``oracle_field`` (a bound, not a method: the solve of
  mode ``field`` at its default anchor length fed the re-drape's own
  displacement, so the result is ``B`` at lengths above the anchor length
  and the standard garment's own detail below it: no displacement field,
  however well learned, comes nearer to ``B`` through that solve),
  ``noise_floor`` (only where the dataset has a perturbed
  drape: the same style re-draped on the standard body from a perturbed
  start, compared with the standard drape ``A``; ``docs/dataset.md``,
  ``perturbed``), ``noise_floor_target`` (only where the dataset has a
  perturbed drape on the target body, ``gst dataset build --perturbed-on``:
  the same style re-draped on the target body from a perturbed start,
  compared with the re-drape ``B``; how near to ``B`` a garment can come
  that is as good as a re-drape: the distance floor is within reach of no
  method where this row misses it), and ``redraped`` (``B`` itself: its
  r_AB against ``A`` is the paper's second column).

Metrics per (target, style, row)
--------------------------------
``r_ab`` = r_AB(X, A) (Eq. 16; the paper's "ours"), ``r_ab_redraped`` =
r_AB(B, A) (the paper's "re-draped"), ``r_ab_vs_redraped`` = r_AB(X, B);
``inside_0mm`` .. ``inside_5mm`` (vertices of X deeper inside the target
body); ``vertex_mean/p95`` (|x_i - b_i|, same indices) and
``surface_mean/p95`` (every vertex of X to the surface of B), in mm.
Times (transfer vs re-drape) are kept apart (:attr:`Evaluation.times`),
so the results are the same bytes on every run.

Cost
----
The per-style work of learning (Eq. 4 on every garment pair, the
correspondence) is done once per (target, correspondence, mask) in
:func:`~gst_filters.transfer.model.build_training_set`; every
leave-one-out model is then :func:`fit_model` with ``exclude`` on that one
training set: the masked mean and the (k-1) x (k-1) Gram matrix of the
remaining styles, O(k^2 * 9 t_m) per fold, no correspondence or transform
is recomputed.  (With per-entry masked means the fold's centred Gram matrix
is not a sub-block of one k x k Gram matrix: excluding a style moves the
mean at every entry it covers, so it is recomputed from the stored ``D``.)
Each held-out garment is factorised once (:class:`GarmentTransfer`) and
serves every target body and row.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np

from gst_filters.errors import BadDatasetError, BadParameterError

__all__ = [
    "PAPER_TABLE1",
    "Variant",
    "DEFAULT_VARIANTS",
    "QUICK_VARIANTS",
    "BASELINES",
    "DELTA_R_BINS",
    "SIGNED_DISTANCE_BINS_MM",
    "Evaluation",
    "parse_variant",
    "paper_garment",
    "TIE_MARGIN",
    "choose_variant",
    "selection_score",
    "floor_shortfall",
    "within_reach",
    "evaluate_dataset",
]

#: the seed paper's Table 1 (standard body -> apple body)
PAPER_TABLE1 = (
    {"garment": "mid-sleeve dress", "key": "dress", "vertices": 18352, "faces": 36475,
     "body_faces": 37744, "r_ab": 0.0440, "r_ab_redraped": 0.0700},
    {"garment": "short-sleeve T-shirt", "key": "tshirt", "vertices": 11413, "faces": 22866,
     "body_faces": 37744, "r_ab": 0.0974, "r_ab_redraped": 0.2619},
    {"garment": "short-sleeve gown", "key": "gown", "vertices": 78169, "faces": 156054,
     "body_faces": 37744, "r_ab": 0.0606, "r_ab_redraped": 0.2107},
)

#: rows that are not variants of the method
BASELINES = ("pushed_out", "mean_only", "body_transform", "oracle_field", "noise_floor",
             "noise_floor_target", "redraped")
#: rows that are not transfers (no selection score)
_REFERENCE_ROWS = ("pushed_out", "redraped", "noise_floor", "noise_floor_target", "oracle_field")

#: histogram bins of the per-vertex |delta r| (Eq. 16 before the mean)
DELTA_R_BINS = tuple(float(x) for x in np.round(np.linspace(0.0, 1.0, 41), 6)) + (2.0,)
#: histogram bins (mm) of the signed distance to the target body
SIGNED_DISTANCE_BINS_MM = (-1e9,) + tuple(float(x) for x in np.arange(-10.0, 30.5, 1.0)) + (1e9,)


#: mode field's settings of a variant, in the order of its name
_FIELD_KEYS = ("anchor", "loose", "offset", "slope", "style", "radius", "looseness", "neighbours", "mirror",
               "tune")


@dataclass(frozen=True)
class Variant:
    """One variant of the method (module notes)."""

    mode: str = "mean"
    correspondence: str = "pass1"
    mask: bool = True
    components: int | None = None
    variance: float | None = None
    #: mode field: the anchor length (m) of its reconstruction; None: the
    #: transfer's default (FIELD_ANCHOR_LENGTH)
    anchor: float | None = None
    #: mode field: the anchor length (m) of a loose garment; None: the
    #: transfer's default (FIELD_ANCHOR_LOOSE); 0: ``anchor`` for every garment
    loose: float | None = None
    #: mode field: the width (m) of its kernel in the offset from the skin;
    #: None: the transfer's default (FIELD_OFFSET_SCALE); 0: space alone
    offset: float | None = None
    #: mode field: the ridge on the slopes of its local-linear fit; None: the
    #: transfer's default (FIELD_SLOPE_RIDGE); 0: the kernel mean
    slope: float | None = None
    #: mode field: the scale of the styles' likeness to the
    #: garment; None: the transfer's default (FIELD_STYLE_SCALE); 0: every style alike
    style: float | None = None
    #: mode field: the radius (m) over the garment of that likeness; None: the
    #: transfer's default (FIELD_STYLE_RADIUS); 0: one likeness per style
    radius: float | None = None
    #: mode field: the scale of the styles' likeness to the garment in
    #: looseness (on top of that likeness); None: the transfer's default
    #: (FIELD_LOOSENESS_SCALE); 0: off
    looseness: float | None = None
    #: mode field: the kernel's neighbour count; None: the transfer's
    #: default (FIELD_NEIGHBOURS)
    neighbours: float | None = None
    #: mode field: 1 or 0, the training cloth's mirror images in the field or
    #: not; None: the transfer's default (FIELD_MIRROR)
    mirror: float | None = None
    #: mode field: 1 or 0, the loose anchor tuned on the garment's likest
    #: styles or not; 2: the tight anchor tuned too (a table of
    #: :func:`gst_filters.transfer.tuning.tight_candidates`); None: the transfer's
    #: default (FIELD_TUNE), off where ``loose`` is given
    tune: float | None = None

    @property
    def name(self) -> str:
        parts = [self.mode, self.correspondence, "mask" if self.mask else "nomask"]
        if self.mode == "predicted":
            parts.append(f"x={self.components}" if self.components is not None
                         else f"var={self.variance:g}")
        if self.mode == "field":
            parts += [f"{k}={getattr(self, k):g}" for k in _FIELD_KEYS if getattr(self, k) is not None]
        return "/".join(parts)

    def to_json(self) -> dict:
        return {"name": self.name, "mode": self.mode, "correspondence": self.correspondence,
                "mask": self.mask, "components": self.components, "variance": self.variance,
                "anchor": self.anchor, "loose": self.loose, "offset": self.offset, "slope": self.slope,
                "style": self.style, "radius": self.radius, "looseness": self.looseness, "neighbours": self.neighbours, "mirror": self.mirror,
                "tune": self.tune}


def parse_variant(text: str) -> Variant:
    """``"predicted/pass1/mask/var=0.95"`` -> :class:`Variant` (the inverse of
    :attr:`Variant.name`).

    Raises
    ------
    BadParameterError
        the text is not of that form.
    """
    parts = [p.strip() for p in str(text).split("/")]
    usage = ("variant must be MODE/CORRESPONDENCE/MASK[/x=N|/var=F|/anchor=F][/loose=F][/offset=F][/slope=F][/style=F]"
             "[/radius=F][/looseness=F][/neighbours=N][/mirror=0|1][/tune=0|1|2] "
             "with MODE mean, predicted or field, CORRESPONDENCE pass1 or averaged, MASK mask or nomask, "
             "x= or var= for predicted, anchor= (metres, > 0), loose= and offset= (metres, >= 0), slope= and style= "
             "(>= 0), radius= (metres, >= 0), looseness= (>= 0), neighbours= (a whole number >= 1), mirror= (0 or 1) and tune= (0, 1, or 2: the tight anchor too), in that order, for field (e.g. mean/pass1/mask, predicted/averaged/nomask/x=3, "
             f"field/pass1/nomask/anchor=0.02, field/pass1/nomask/offset=0/slope=0.1); got '{text}'")
    if len(parts) < 3 or parts[0] not in ("mean", "predicted", "field") or \
            parts[1] not in ("pass1", "averaged") or parts[2] not in ("mask", "nomask"):
        raise BadParameterError(usage)
    mode, corr, mask = parts[0], parts[1], parts[2] == "mask"
    if len(parts) == 3 and mode in ("mean", "field"):
        return Variant(mode, corr, mask)
    if mode == "field":
        # anchor=, loose=, offset=, slope=, style=, radius= and mirror=, each at
        # most once, in that order
        order, got, last = _FIELD_KEYS, {}, -1
        for part in parts[3:]:
            k, _, val = part.partition("=")
            if k not in order or order.index(k) <= last:
                raise BadParameterError(usage)
            last = order.index(k)
            try:
                x = float(val)
            except ValueError:
                raise BadParameterError(usage) from None
            if not (np.isfinite(x) and (x > 0.0 if k == "anchor" else x >= 0.0)) or \
                    (k == "mirror" and x not in (0.0, 1.0)) or (k == "tune" and x not in (0.0, 1.0, 2.0)) or \
                    (k == "neighbours" and not (x >= 1.0 and x == int(x))):
                raise BadParameterError(usage)
            got[k] = x
        return Variant(mode, corr, mask, **got)
    if len(parts) != 4 or mode == "mean":
        raise BadParameterError(usage)
    key, _, val = parts[3].partition("=")
    try:
        if key == "x" and int(val) >= 1:
            return Variant(mode, corr, mask, components=int(val))
        if key == "var" and 0.0 < float(val) <= 1.0:
            return Variant(mode, corr, mask, variance=float(val))
    except ValueError:
        pass
    raise BadParameterError(usage)


def _grid(comp_options):
    out = []
    for corr in ("pass1", "averaged"):
        for mask in (True, False):
            out.append(Variant("mean", corr, mask))
            for c in comp_options:
                if isinstance(c, int):
                    out.append(Variant("predicted", corr, mask, components=c))
                else:
                    out.append(Variant("predicted", corr, mask, variance=c))
    return tuple(out)


#: the variant beside the paper's: the learned displacement field (mode
#: "field" of :mod:`gst_filters.transfer.garment`; it uses neither the correspondence
#: nor the mask, the name keeps the grid's shape), its loose anchor tuned on
#: the garment's likest styles (FIELD_TUNE)
FIELD_VARIANT = Variant("field", "pass1", False)
#: and with the tight anchor length tuned too (tune=2; twenty-eighth session)
FIELD_TIGHT_VARIANT = Variant("field", "pass1", False, tune=2.0)


def _untuned(**kw) -> Variant:
    """A field variant with the loose anchor as given (tune=0): the grid's
    settings are measured beside the untuned default, each tuned variant
    costing its own tuning rows (about 10 s a garment and body)."""
    return Variant("field", "pass1", False, tune=0.0, **kw)


#: its anchor lengths (of a tight garment) measured beside the default (m)
FIELD_ANCHORS = (0.02, 0.015)
#: its loose garments' anchor lengths measured beside the default (m; 0:
#: the tight garments' for every garment)
FIELD_LOOSE = (0.03, 0.02, 0.0)
#: its offset scales measured beside the default (m; 0: nearness in space alone)
FIELD_OFFSETS = (0.0, 0.02)
#: its slope ridges measured beside the default (0: the kernel mean, the
#: field until the eighteenth session)
FIELD_SLOPES = (0.1, 0.0)
#: its style scales measured beside the default (0: every training style
#: alike; the likeness of the nineteenth session, docs/method.md)
FIELD_STYLES = (0.08, 0.02, 0.0)
#: its likeness radii measured beside the default (m; 0: one likeness per
#: style for the whole garment)
FIELD_RADII = (0.5, 0.15, 0.0)
#: its looseness-likeness scales measured beside the default (0: off, the
#: field until the twenty-seventh session)
FIELD_LOOSENESS = (0.0, 1.0)
#: its kernel's neighbour counts measured beside the default (the
#: twenty-eighth session's probe: 128 tied on pear)
FIELD_NEIGHBOUR_COUNTS = (128,)
#: and these: the default untuned (the twenty-third session's); without the
#: mirrored samples; the field as it was in the seventeenth session's
#: `method` (3 cm, the kernel mean, every style alike, no mirror); the
#: anchor by looseness and the local-linear fit with every style alike and
#: no mirror; one likeness per style and no mirror (the nineteenth
#: session's steps, one at a time); and the nineteenth session's default
#: (anchor 1.5 cm, slope ridge 0.1)
FIELD_MORE = (_untuned(), _untuned(mirror=0.0),
              _untuned(anchor=0.015, slope=0.1),
              _untuned(anchor=0.03, loose=0.0, slope=0.0, style=0.0, mirror=0.0),
              _untuned(style=0.0, mirror=0.0),
              _untuned(radius=0.0, mirror=0.0))
#: the measured grid (issue 5, section 2)
DEFAULT_VARIANTS = _grid((1, 3, 0.8, 0.95)) + (FIELD_VARIANT, FIELD_TIGHT_VARIANT) + tuple(
    _untuned(anchor=a) for a in FIELD_ANCHORS) + tuple(
    _untuned(loose=b) for b in FIELD_LOOSE) + tuple(
    _untuned(offset=o) for o in FIELD_OFFSETS) + tuple(
    _untuned(slope=r) for r in FIELD_SLOPES) + tuple(
    _untuned(style=h) for h in FIELD_STYLES) + tuple(
    _untuned(radius=r) for r in FIELD_RADII) + tuple(
    _untuned(looseness=x) for x in FIELD_LOOSENESS) + tuple(
    _untuned(neighbours=float(n)) for n in FIELD_NEIGHBOUR_COUNTS) + FIELD_MORE
#: a smaller grid (tests, quick looks)
QUICK_VARIANTS = (Variant("mean", "pass1", True), Variant("mean", "pass1", False),
                  Variant("predicted", "pass1", True, variance=0.95),
                  Variant("mean", "averaged", True), FIELD_VARIANT)

_MEAN_ONLY = Variant("mean", "pass1", True)


def paper_garment(style_type) -> dict | None:
    """The row of :data:`PAPER_TABLE1` a dataset style type stands for
    (``tshirt`` / ``t_shirt``..., ``dress``, ``gown``), or None.  The pattern
    library's ``dress`` type is the paper's mid-sleeve dress."""
    t = str(style_type or "").lower().replace("-", "_")
    if "gown" in t:
        key = "gown"
    elif "tshirt" in t or "t_shirt" in t:
        key = "tshirt"
    elif "dress" in t:
        key = "dress"
    else:
        return None
    return next(dict(p) for p in PAPER_TABLE1 if p["key"] == key)


#: the margin of :func:`choose_variant`: a variant displaces the library's
#: default as the ``method`` row only where its floor shortfall is lower by
#: more than this fraction of the default's (docs/evaluation.md: on 57
#: garments a difference of a few per cent is within what one garment more
#: or less moves)
TIE_MARGIN = 0.03


def _check_tie_margin(tie_margin) -> float:
    if not (np.isfinite(tie_margin) and 0.0 <= tie_margin < 1.0):
        raise BadParameterError(f"tie_margin must be in [0, 1), got {tie_margin!r}")
    return float(tie_margin)


def choose_variant(names, shortfalls: dict, scores: dict, tie_margin: float = TIE_MARGIN,
                   default: str | None = None):
    """The ``method`` row: ``default`` (the library's default variant,
    :data:`FIELD_VARIANT`, where measured) unless another variant's floor
    shortfall is below ``(1 - tie_margin)`` times the default's; else the
    variant of the lowest shortfall, ties by the score, then by order.

    Returns ``(chosen, ties)``: ``ties`` lists the variants, other than the
    chosen one, whose shortfall is within the margin of the chosen one's
    (sorted by shortfall), so that a report shows what the pick stood
    beside."""
    tie_margin = _check_tie_margin(tie_margin)
    names = list(names)
    default = FIELD_VARIANT.name if default is None else default
    best = min(names, key=lambda n: (shortfalls[n], scores[n], names.index(n)))
    chosen = best
    if default in names and not shortfalls[best] < (1.0 - tie_margin) * shortfalls[default]:
        chosen = default
    lim = shortfalls[chosen] / (1.0 - tie_margin)
    ties = sorted((n for n in names if n != chosen and shortfalls[n] <= lim),
                  key=lambda n: (shortfalls[n], scores[n], names.index(n)))
    return chosen, ties


def selection_score(rows: list[dict], baseline_rows: dict) -> float:
    """Score of one row over the held-out garments of the selection body
    (lower is better): the mean over garments of

        surface_mean(X) / surface_mean(pushed_out)  +  r_AB(X, A) / r_AB(B, A)

    the sum of the two ratios the issue's floors bound by 0.5 each (fit:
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


def _distance_ok(r: dict, pushed: dict) -> bool:
    """The issue's distance floor: within 10 mm of the re-drape and at most
    half the pushed-out garment's distance."""
    return bool(r["surface_mean"] <= 10.0 and r["surface_mean"] <= 0.5 * pushed["surface_mean"])


def within_reach(baseline_rows: dict, noise_rows: dict) -> set:
    """Styles on which the distance floor is within reach: those whose
    ``noise_floor_target`` row (``noise_rows``, style -> row) meets it, and
    those with no such row (not known to be out of reach)."""
    return {s for s, b in baseline_rows.items()
            if s not in noise_rows or _distance_ok(noise_rows[s], b)}


def floor_shortfall(rows: list[dict], baseline_rows: dict, noise_rows: dict | None = None) -> float:
    """How far one row is from the issue's floors over the held-out garments
    of the selection body (lower is better, 0: every floor met): the mean
    over garments of

        max(0, surface_mean(X) / d_floor - 1) + max(0, r_AB(X, A) / (0.5 r_AB(B, A)) - 1)
        + (1 where a vertex is more than 1 mm inside the body)

    with ``d_floor = min(10 mm, 0.5 surface_mean(pushed_out))``: each floor's
    miss relative to it, nothing for doing better than a floor.  The mean
    runs over the garments on which the distance floor is within reach
    (:func:`within_reach`, from ``noise_rows``, style -> its
    ``noise_floor_target`` row): where a re-drape from a perturbed start
    misses it itself, no method can be told apart by it; where no garment
    is within reach, over all.  A zero denominator adds nothing."""
    reach = within_reach(baseline_rows, noise_rows or {})
    use = [r for r in rows if r["style"] in reach] or list(rows)
    terms = []
    for r in use:
        b = baseline_rows[r["style"]]
        d_floor = min(10.0, 0.5 * b["surface_mean"])
        t = 0.0
        if d_floor > 0:
            t += max(0.0, r["surface_mean"] / d_floor - 1.0)
        if r["r_ab_redraped"] > 0:
            t += max(0.0, r["r_ab"] / (0.5 * r["r_ab_redraped"]) - 1.0)
        t += 1.0 if r.get("inside_1mm", 0) > 0 else 0.0
        terms.append(t)
    return float(np.mean(terms)) if terms else float("inf")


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
    dataset: object = None


def _r(x: float, nd: int = 6) -> float:
    return float(round(float(x), nd))


def _hist(x, bins) -> list[int]:
    return [int(c) for c in np.histogram(np.clip(x, bins[0], bins[-1]), bins=bins)[0]]


def _tunes(v: Variant) -> bool:
    """Whether mode field's variant ``v`` tunes the loose anchor: ``tune=``
    where given, else the transfer's default (FIELD_TUNE) unless the
    variant sets the loose anchor itself (``loose=``, measured as given)."""
    from gst_filters.transfer.garment import FIELD_TUNE

    if v.tune is not None:
        return bool(v.tune)
    return FIELD_TUNE and v.loose is None


def _nested_tuning(model, gt, v: Variant, t: str, held_out: str, sib: dict, base=None):
    """``model`` (learned without the held-out style) with the tuning rows
    of the held-out garment's likest styles (:mod:`gst_filters.transfer.tuning`), each
    measured with the model learned without it *and* the held-out style:
    what a model learned from the other styles would hold (and the only
    rows the transfer reads).  ``sib`` caches the styles' transfers.
    ``tune=2``: the table of :func:`gst_filters.transfer.tuning.tight_candidates`, its
    loose columns taken from ``base`` (the same variant's tune=1 table)
    where given."""
    from gst_filters.transfer.garment import GarmentTransfer
    from gst_filters.transfer.tuning import (
        FIELD_TUNE_LOOSE,
        likest_styles,
        style_reference,
        style_terms,
        tight_candidates,
        with_tuning,
        without_styles,
    )

    if v.tune == 2.0:
        cand, anchors = tight_candidates()
    else:
        cand, anchors = np.asarray(FIELD_TUNE_LOOSE, dtype=np.float64), np.zeros(len(FIELD_TUNE_LOOSE))
    n0 = len(FIELD_TUNE_LOOSE)
    reuse = base is not None and v.tune == 2.0 and base.tuning_terms is not None and \
        np.array_equal(np.asarray(base.tuning_loose), cand[:n0]) and base.tuning_anchor is None

    ds, std, q_t = sib["ds"], sib["std"], sib["queries"][t]
    Vs, Fb = ds.bodies[std]
    Vt = ds.bodies[t][0]
    kw = dict(field_anchor_length=v.anchor, field_offset_scale=v.offset, field_slope_ridge=v.slope,
              field_style_scale=v.style, field_style_radius=v.radius, field_looseness_scale=v.looseness,
              field_neighbours=None if v.neighbours is None else int(v.neighbours),
              field_mirror=None if v.mirror is None else bool(v.mirror))
    names = [str(x) for x in model.style_names]
    T = np.full((len(names), cand.size), np.nan)
    for i in likest_styles(gt, model, offset_scale=v.offset, looseness_scale=v.looseness):
        if i not in sib["gt"]:
            VA, F = ds.garments[i][std]
            sib["gt"][i] = GarmentTransfer(Vs, Fb, VA, F)
        gi = sib["gt"][i]
        VB = ds.garments[i][t][0]
        if (t, i) not in sib["ref"]:
            sib["ref"][(t, i)] = style_reference(gi, VB, q_t, clearance=sib["clearance"])
        row = np.asarray(base.tuning_terms)[names.index(i)] if reuse else None
        if row is not None and np.isfinite(row).all():  # (the same transfers as the base table's)
            T[names.index(i), :n0] = row
            T[names.index(i), n0:] = style_terms(gi, without_styles(model, i), Vt, VB, q_t, cand[n0:],
                                                 reference=sib["ref"][(t, i)], field_kw=kw,
                                                 clearance=sib["clearance"], anchors=anchors[n0:])
        else:
            T[names.index(i)] = style_terms(gi, without_styles(model, i), Vt, VB, q_t, cand,
                                            reference=sib["ref"][(t, i)], field_kw=kw, clearance=sib["clearance"],
                                            anchors=anchors)
    return with_tuning(model, cand, T, anchors=anchors)


def _drape_seconds(entry: dict, body: str, timed: dict | None = None):
    """Re-drape time of a style on a body: from the dataset's ``times.json``
    (``timed``: its entry of this style), else from the manifest (``drape``
    or ``build_times``), or None."""
    if isinstance(timed, dict) and isinstance(timed.get("drape"), dict):
        s = timed["drape"].get(body)
        if isinstance(s, dict):
            s = s.get("seconds", s.get("total"))
        if isinstance(s, (int, float)) and math.isfinite(s):
            return float(s)
    d = entry.get("drape")
    if isinstance(d, dict) and isinstance(d.get(body), dict):
        s = d[body].get("seconds")
        if isinstance(s, (int, float)) and math.isfinite(s):
            return float(s)
    bt = entry.get("build_times")
    if isinstance(bt, dict):
        s = bt.get(body)
        if isinstance(s, dict):
            s = s.get("seconds")
        if isinstance(s, (int, float)) and math.isfinite(s):
            return float(s)
    return None


def _perturbed(ds, style: str, body: str | None = None):
    """The drape of ``style`` on ``body`` (default the standard body) from a
    perturbed start (``docs/dataset.md``, ``perturbed``), or None where the
    dataset has none."""
    from gst_filters.dataset.read import _load, _rel_file

    body = ds.standard_body if body is None else body
    entry = ds.manifest["styles"][style]
    p = entry.get("perturbed")
    if p is None:
        return None
    mpath = os.path.join(ds.root, "manifest.json")
    if not isinstance(p, dict) or not p or not all(isinstance(k, str) and k in ds.bodies for k in p):
        raise BadDatasetError(
            f"{mpath}: style '{style}': 'perturbed' must be an object naming a file per body "
            "(bodies of the dataset)"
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


class _Reference:
    """What every row of one (target, style) is compared with."""

    def __init__(self, VA, VB, F, body_query):
        from gst_filters.geometry.curvature import fold_curvature
        from gst_filters.geometry.fit_metrics import SurfaceQuery

        self.VA, self.VB, self.F = VA, VB, F
        self.rA = fold_curvature(VA, F)
        self.rB = fold_curvature(VB, F)
        self.body = body_query
        self.ref = SurfaceQuery(VB, F, what="re-draped garment")
        self.r_ab_redraped = float(np.abs(self.rB - self.rA).mean())

    def metrics(self, V, *, r=None, sd=None, VR=None, ref_query=None, rR=None) -> tuple[dict, dict]:
        """Scalar metrics and histograms of result V (against B, or against
        ``VR``/``ref_query``/``rR`` for the noise floor)."""
        from gst_filters.geometry.curvature import fold_curvature
        from gst_filters.geometry.fit_metrics import inside_counts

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
            "r_ab": _r(delta.mean()),
            "r_ab_redraped": _r(self.r_ab_redraped),
            "r_ab_vs_redraped": _r(np.abs(r - rR).mean()),
            **inside_counts(sd),
            "min_signed_distance": _r(sd.min() * 1000, 4),
            "vertex_mean": _r(vd.mean() * 1000, 4),
            "vertex_p95": _r(np.percentile(vd, 95) * 1000, 4),
            "surface_mean": _r(sdist.mean() * 1000, 4),
            "surface_p95": _r(np.percentile(sdist, 95) * 1000, 4),
        }
        h = {"delta_r": _hist(delta, DELTA_R_BINS),
             "signed_distance": _hist(sd * 1000, SIGNED_DISTANCE_BINS_MM)}
        return m, h


def evaluate_dataset(dataset, *, targets=None, variants=None, selection_body: str = "pear",
                     max_distance: float = 0.08, min_count: int = 1, clearance: float | None = None,
                     anchor_length: float | None = None, tie_margin: float = TIE_MARGIN,
                     log=None) -> Evaluation:
    """Leave-one-out evaluation of a dataset folder (module notes).

    Parameters
    ----------
    dataset : str, path or :class:`gst_filters.dataset.read.Dataset`
    targets : sequence of str, optional
        target bodies (default: ``pear`` and ``apple`` where the dataset has
        them, else every non-standard body).
    variants : sequence of Variant or str, optional
        the variants measured (default :data:`DEFAULT_VARIANTS`);
        ``mean/pass1/mask`` (the ``mean_only`` baseline) is always added.
    selection_body : str
        the body on which the ``method`` row is chosen (default pear; the
        first target when the dataset has no such body).
    max_distance : float
        coverage threshold (metres) of the ``mask`` variants.
    min_count : int
        :func:`fit_model`'s ``min_count``.
    clearance, anchor_length : float, optional
        of the transfer (defaults: the transfer kernel's).
    log : callable(str), optional
        progress lines.

    Returns
    -------
    Evaluation
        ``results`` holds ``dataset``, ``standard_body``, ``targets``,
        ``variants``, ``selection`` (``body``, ``scores`` per variant,
        ``chosen``), ``rows`` (one dict per target, style and row),
        ``summary`` (per target and row: the means over garments),
        ``table1`` (per target: the paper-shaped rows), ``floors``,
        ``distributions`` (histograms per target and row, summed over
        garments), ``bins``, ``paper`` and ``params``.

    Raises
    ------
    BadDatasetError
        unknown target, no style to hold out, fewer than 2 styles on a target.
    BadParameterError
        bad variant or parameter.
    """
    from gst_filters.dataset.read import Dataset, read_dataset
    from gst_filters.transfer.model import build_training_set, fit_model
    from gst_filters.geometry.fit_metrics import SurfaceQuery
    from gst_filters.transfer.garment import ANCHOR_LENGTH, CLEARANCE, GarmentTransfer, resolve_penetration

    log = log or (lambda m: None)
    clearance = CLEARANCE if clearance is None else float(clearance)
    anchor_length = ANCHOR_LENGTH if anchor_length is None else float(anchor_length)
    if not (max_distance > 0):
        raise BadParameterError(f"max_distance must be > 0, got {max_distance!r}")
    tie_margin = _check_tie_margin(tie_margin)
    ds = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    mpath = os.path.join(ds.root, "manifest.json")
    std = ds.standard_body
    others = sorted(b for b in ds.bodies if b != std)
    if targets is None:
        targets = [b for b in ("pear", "apple") if b in ds.bodies] or others
    targets = list(dict.fromkeys(targets))
    if not targets:
        raise BadDatasetError(f"{mpath}: the dataset has no body besides the standard body '{std}'")
    for t in targets:
        if t not in ds.bodies:
            raise BadDatasetError(f"{mpath}: no body '{t}'; bodies: " + ", ".join(sorted(ds.bodies)))
        if t == std:
            raise BadDatasetError(f"{mpath}: target '{t}' is the standard body")
    sel_body = selection_body if selection_body in targets else targets[0]
    vlist = [parse_variant(v) if isinstance(v, str) else v for v in (variants or DEFAULT_VARIANTS)]
    if _MEAN_ONLY not in vlist:
        vlist.insert(0, _MEAN_ONLY)
    vlist = list(dict.fromkeys(vlist))
    names = [v.name for v in vlist]

    # every perturbed drape read (and checked) before any work, so that a bad
    # one is reported at once
    perturbed = {(s, b): _perturbed(ds, s, b) for s in ds.styles for b in [std, *targets]}
    Vs, Fb = ds.bodies[std]
    times = {"training_sets": {}, "transfer": {}, "redrape": {}, "folds": {}}
    # ---- training sets: once per (target, correspondence, mask) ------------
    tsets = {}
    pairs_of = {}
    for t in targets:
        pairs = ds.pairs(t)
        if len(pairs) < 2:
            raise BadDatasetError(
                f"{mpath}: body '{t}' has {len(pairs)} style(s) draped on it; leave-one-out "
                "needs at least 2"
            )
        pairs_of[t] = [p[0] for p in pairs]
        body = None
        for corr, mask in sorted({(v.correspondence, v.mask) for v in vlist}):
            t0 = time.perf_counter()
            ts = build_training_set(Vs, ds.bodies[t][0], Fb, pairs,
                                    max_distance=max_distance if mask else np.inf,
                                    variant=corr, body=body)
            body = ts.body
            tsets[(t, corr, mask)] = ts
            times["training_sets"][f"{t}/{corr}/{'mask' if mask else 'nomask'}"] = \
                time.perf_counter() - t0
        log(f"{t}: training sets of {len(pairs)} styles built")
    queries = {t: SurfaceQuery(ds.bodies[t][0], Fb, what=f"body '{t}'") for t in targets}
    std_query = SurfaceQuery(Vs, Fb, what=f"body '{std}'")

    rows: list[dict] = []
    hists: dict = {t: {} for t in targets}
    meshes: dict = {}
    curv: dict = {}
    variant_V: dict = {}  # (target, style, name) -> float32 result, kept until selection
    variant_r: dict = {}
    styles = sorted({s for t in targets for s in pairs_of[t]})
    # the training styles' own transfers that tune a garment's anchor
    # (_nested_tuning): their GarmentTransfer, reference and pushed-out
    # distance, made once
    sib = {"ds": ds, "std": std, "queries": queries, "clearance": clearance, "gt": {}, "ref": {}}
    from gst_filters.dataset.read import read_times

    build_times = read_times(ds.root).get("styles", {})
    for si, s in enumerate(styles):
        VA, F = ds.garments[s][std]
        t0 = time.perf_counter()
        gt = GarmentTransfer(Vs, Fb, VA, F, anchor_length=anchor_length)
        prep = time.perf_counter() - t0
        VP = perturbed[(s, std)]
        entry = ds.manifest["styles"][s]
        for t in targets:
            if s not in pairs_of[t]:
                continue
            VB = ds.garments[s][t][0]
            ref = _Reference(VA, VB, F, queries[t])
            Vt = ds.bodies[t][0]
            key = (t, s)
            meshes[key], curv[key] = {}, {"standard": ref.rA.astype(np.float32),
                                          "redraped": ref.rB.astype(np.float32)}
            tt = {"prepare": prep}
            base = {"target": t, "style": s, "type": str(entry.get("type", "")),
                    "vertices": int(VA.shape[0]), "faces": int(F.shape[0]),
                    "body_faces": int(Fb.shape[0])}

            def add(row_name, m, h):
                rows.append({**base, "method": row_name, **m})
                acc = hists[t].setdefault(row_name, {k: np.zeros(len(v), dtype=np.int64)
                                                     for k, v in h.items()})
                for k, v in h.items():
                    acc[k] += np.asarray(v)

            # baselines that need no model
            t1 = time.perf_counter()
            Vu, _, _ = resolve_penetration(VA, F, queries[t], clearance=clearance,
                                        neighbours=gt.neighbours)
            tt["pushed_out"] = time.perf_counter() - t1
            m, h = ref.metrics(Vu)
            add("pushed_out", m, h)
            meshes[key]["pushed_out"] = Vu.astype(np.float32)
            res = gt.to_body(Vt, mode="body", clearance=clearance, body=queries[t])
            tt["body_transform"] = prep + res.timings["solve"] + res.timings.get("collision", 0.0)
            m, h = ref.metrics(res.V, sd=res.signed_distance)
            add("body_transform", m, h)
            meshes[key]["body_transform"] = res.V.astype(np.float32)
            m, h = ref.metrics(VB)
            add("redraped", m, h)
            if VP is not None:
                m, h = ref.metrics(VP, sd=std_query.signed_distance(VP), VR=VA,
                                   ref_query=SurfaceQuery(VA, F, what="standard garment"),
                                   rR=ref.rA)
                add("noise_floor", m, h)
            VPt = perturbed[(s, t)]
            if VPt is not None:  # the re-drape's own noise on the target body
                m, h = ref.metrics(VPt, sd=queries[t].signed_distance(VPt))
                add("noise_floor_target", m, h)
            # variants: one LOO fold per (correspondence, mask), models by components
            t2 = time.perf_counter()
            fold = {}
            for v in vlist:
                ts = tsets[(t, v.correspondence, v.mask)]
                fk = (v.correspondence, v.mask)
                if fk not in fold:
                    base_model = fit_model(ts, exclude=s, variance=1.0, min_count=min_count)
                    fold[fk] = {"all": base_model}
                if v.mode in ("mean", "field"):
                    model = fold[fk]["all"]
                else:
                    nz = fold[fk]["all"].n_components
                    ck = ("x", min(v.components, nz)) if v.components is not None \
                        else ("var", v.variance)
                    if ck not in fold[fk]:
                        if ck[0] == "x":
                            fold[fk][ck] = fit_model(ts, exclude=s, components=ck[1],
                                                     min_count=min_count)
                        else:
                            fold[fk][ck] = fit_model(ts, exclude=s, variance=ck[1],
                                                     min_count=min_count)
                    model = fold[fk][ck]
                if v.mode == "field" and _tunes(v):
                    rest = tuple(getattr(v, k) for k in _FIELD_KEYS if k not in ("loose", "tune"))
                    tk = ("tuned", v.tune == 2.0) + rest
                    if tk not in fold[fk]:
                        fold[fk][tk] = _nested_tuning(model, gt, v, t, s, sib,
                                                      base=fold[fk].get(("tuned", False) + rest))
                    model = fold[fk][tk]
                res = gt.to_body(Vt, model=model, mode=v.mode, clearance=clearance,
                                 body=queries[t], field_anchor_length=v.anchor, field_anchor_loose=v.loose,
                                 field_offset_scale=v.offset, field_slope_ridge=v.slope,
                                 field_style_scale=v.style, field_style_radius=v.radius,
                                 field_looseness_scale=v.looseness,
                                 field_neighbours=None if v.neighbours is None else int(v.neighbours),
                                 field_mirror=None if v.mirror is None else bool(v.mirror),
                                 field_tune=_tunes(v) if v.mode == "field" else None)
                tt[v.name] = prep + res.timings["solve"] + res.timings.get("collision", 0.0)
                if v.mode == "field":  # its own factorisation instead of the default one
                    tt[v.name] += res.timings["factorisation"] - gt.timings["factorisation"]
                from gst_filters.geometry.curvature import fold_curvature

                r = fold_curvature(res.V, F)
                m, h = ref.metrics(res.V, r=r, sd=res.signed_distance)
                m["components"] = int(model.n_components) if v.mode == "predicted" else 0
                m["pre_collision_inside_1mm"] = int(np.sum(
                    queries[t].signed_distance(res.V_solved) < -0.001))
                add(v.name, m, h)
                variant_V[(t, s, v.name)] = res.V.astype(np.float32)
                variant_r[(t, s, v.name)] = r.astype(np.float32)
                if v == _MEAN_ONLY:
                    m2 = dict(m)
                    add("mean_only", m2, h)
                    meshes[key]["mean_only"] = res.V.astype(np.float32)
                    curv[key]["mean_only"] = r.astype(np.float32)
            times["folds"][f"{t}/{s}"] = time.perf_counter() - t2
            # the bound of every displacement field: the field solve fed the
            # re-drape's own displacement (anchors = B), so the result is B
            # above the anchor length and the standard garment's detail below
            # it, then the collision step
            Vo = gt.field_solver().solve(np.broadcast_to(np.eye(3), (F.shape[0], 3, 3)), VB)
            Vo, sdo, _ = resolve_penetration(Vo, F, queries[t], clearance=clearance,
                                             neighbours=gt.neighbours)
            m, h = ref.metrics(Vo, sd=sdo)
            add("oracle_field", m, h)
            times["transfer"][f"{t}/{s}"] = tt
            times["redrape"][f"{t}/{s}"] = _drape_seconds(entry, t, build_times.get(s))
        log(f"[{si + 1}/{len(styles)}] {s}: evaluated on " +
            ", ".join(t for t in targets if s in pairs_of[t]))

    # ---- selection on the selection body ---------------------------------
    def rows_of(t, name):
        return [r for r in rows if r["target"] == t and r["method"] == name]

    push = {r["style"]: r for r in rows_of(sel_body, "pushed_out")}
    noise_sel = {r["style"]: r for r in rows_of(sel_body, "noise_floor_target")}
    scores = {n: _r(selection_score(rows_of(sel_body, n), push)) for n in names}
    shortfalls = {n: _r(floor_shortfall(rows_of(sel_body, n), push, noise_sel)) for n in names}
    chosen, ties = choose_variant(names, shortfalls, scores, tie_margin)
    for t in targets:
        for r in rows_of(t, chosen):
            rows.append({**r, "method": "method"})
        hists[t]["method"] = {k: v.copy() for k, v in hists[t][chosen].items()}
        for s in pairs_of[t]:
            meshes[(t, s)]["method"] = variant_V[(t, s, chosen)]
            curv[(t, s)]["method"] = variant_r[(t, s, chosen)]
    for t in targets:
        for s in pairs_of[t]:
            times["transfer"][f"{t}/{s}"]["method"] = times["transfer"][f"{t}/{s}"][chosen]

    # ---- order rows, summaries, floors, table 1 ---------------------------
    order = ["method", *[b for b in BASELINES], *names]
    rank = {n: i for i, n in enumerate(order)}
    rows.sort(key=lambda r: (targets.index(r["target"]), r["style"], rank[r["method"]]))
    summary = {}
    scalar = ["r_ab", "r_ab_redraped", "r_ab_vs_redraped", "inside_0mm", "inside_1mm", "inside_2mm",
              "inside_5mm", "min_signed_distance", "vertex_mean", "vertex_p95", "surface_mean",
              "surface_p95"]
    for t in targets:
        summary[t] = {}
        push_t = {r["style"]: r for r in rows_of(t, "pushed_out")}
        noise_t = {r["style"]: r for r in rows_of(t, "noise_floor_target")}
        for n in order:
            rs = rows_of(t, n)
            if not rs:
                continue
            d = {"garments": len(rs)}
            for c in scalar:
                vals = [r[c] for r in rs]
                d[c] = int(sum(vals)) if c.startswith("inside") else \
                    (_r(min(vals), 4) if c == "min_signed_distance" else _r(np.mean(vals), 6))
            if n not in _REFERENCE_ROWS:
                d["shortfall"] = _r(floor_shortfall(rs, push_t, noise_t))
                d["score"] = _r(selection_score(rs, push_t))
            summary[t][n] = d
    floors = {t: _floors([r for r in rows if r["target"] == t]) for t in targets}
    table1 = {t: _table1([r for r in rows if r["target"] == t], ds) for t in targets}
    results = {
        "format": "gst-evaluation", "version": 1,
        "dataset": os.path.abspath(ds.root),
        "standard_body": std,
        "targets": targets,
        "styles": {t: pairs_of[t] for t in targets},
        "variants": [v.to_json() for v in vlist],
        "selection": {"body": sel_body, "chosen": chosen, "shortfalls": shortfalls, "scores": scores,
                      "default": FIELD_VARIANT.name, "tie_margin": _r(tie_margin), "ties": ties,
                      "within_reach": sorted(within_reach(push, noise_sel)),
                      "criterion": "floor shortfall: mean over the held-out garments within reach of "
                                   "max(0, surface_mean / min(10 mm, 0.5 surface_mean(pushed_out)) - 1) + "
                                   "max(0, r_ab / (0.5 r_ab_redraped) - 1) (+1 where inside_1mm > 0); "
                                   "the library's default variant unless another one's is lower by more "
                                   "than the tie margin (a fraction of the default's); else the lowest, "
                                   "ties by the score, the mean of surface_mean / surface_mean(pushed_out) "
                                   "+ r_ab / r_ab_redraped"},
        "rows": rows,
        "summary": summary,
        "floors": floors,
        "table1": table1,
        "distributions": {t: {n: {k: [int(x) for x in v] for k, v in h.items()}
                              for n, h in sorted(hists[t].items(), key=lambda kv: rank[kv[0]])}
                          for t in targets},
        "bins": {"delta_r": list(DELTA_R_BINS), "signed_distance_mm": list(SIGNED_DISTANCE_BINS_MM)},
        "paper": [dict(p) for p in PAPER_TABLE1],
        "params": {"max_distance": float(max_distance), "min_count": int(min_count),
                   "clearance": clearance, "anchor_length": anchor_length},
    }
    return Evaluation(results=results, times=times, meshes=meshes, fold_curvature=curv, dataset=ds)


def _floors(rows: list[dict]) -> dict:
    """The issue's floors for the ``method`` row of every garment of one target.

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
        style_ok = r["r_ab"] <= 0.5 * r["r_ab_redraped"]
        pen_ok = r["inside_1mm"] == 0
        nz = noise.get(r["style"])
        per[r["style"]] = {
            "style": bool(style_ok), "penetration": bool(pen_ok), "distance": _distance_ok(r, p),
            "r_ab_ratio": _r(r["r_ab"] / r["r_ab_redraped"]) if r["r_ab_redraped"] > 0 else None,
            "surface_ratio_to_pushed_out": _r(r["surface_mean"] / p["surface_mean"])
            if p["surface_mean"] > 0 else None,
            "distance_reachable": None if nz is None else _distance_ok(nz, p),
            "noise_surface_ratio_to_pushed_out": None if nz is None or not p["surface_mean"] > 0
            else _r(nz["surface_mean"] / p["surface_mean"]),
        }
    n = len(per)
    known = [v for v in per.values() if v["distance_reachable"] is not None]
    return {"garments": per,
            "passed": {k: int(sum(v[k] for v in per.values())) for k in ("style", "penetration", "distance")},
            "of": n,
            "distance_reachable": {"garments": len(known),
                                   "reachable": int(sum(v["distance_reachable"] for v in known)),
                                   "passed_where_reachable": int(sum(v["distance"] for v in known
                                                                     if v["distance_reachable"])),
                                   "passed_where_not": int(sum(v["distance"] for v in known
                                                               if not v["distance_reachable"]))},
            "rules": {"style": "r_ab <= 0.5 * r_ab_redraped",
                      "penetration": "inside_1mm == 0",
                      "distance": "surface_mean <= 10 mm and <= 0.5 * surface_mean(pushed_out)",
                      "distance_reachable": "noise_floor_target meets the distance rule"}}


def _table1(rows: list[dict], ds) -> list[dict]:
    """Rows shaped like the paper's Table 1 (the ``method`` row per garment)."""
    push = {r["style"]: r for r in rows if r["method"] == "pushed_out"}
    noise = {r["style"]: r for r in rows if r["method"] == "noise_floor_target"}
    out = []
    for r in rows:
        if r["method"] != "method":
            continue
        pg = paper_garment(r["type"])
        nz = noise.get(r["style"])
        out.append({
            "garment": r["style"], "type": r["type"], "vertices": r["vertices"], "faces": r["faces"],
            "body_faces": r["body_faces"], "r_ab": r["r_ab"], "r_ab_redraped": r["r_ab_redraped"],
            "ratio": _r(r["r_ab"] / r["r_ab_redraped"]) if r["r_ab_redraped"] > 0 else None,
            "inside_1mm": r["inside_1mm"], "surface_mean": r["surface_mean"],
            "surface_p95": r["surface_p95"], "vertex_mean": r["vertex_mean"],
            "pushed_out_surface_mean": push[r["style"]]["surface_mean"],
            "noise_target_surface_mean": None if nz is None else nz["surface_mean"],
            "paper": pg,
        })
    return out


# --------------------------------------------------------------------------
# output files
# --------------------------------------------------------------------------
#: files :func:`write_evaluation` writes into its folder
OUTPUT_FILES = ("results.json", "results.csv", "table.md", "times.json", "times.md", "meshes",
                "report.html", "report")

CSV_COLUMNS = ("target", "style", "type", "method", "vertices", "faces", "body_faces", "r_ab",
               "r_ab_redraped", "r_ab_vs_redraped", "inside_0mm", "inside_1mm", "inside_2mm",
               "inside_5mm", "min_signed_distance", "vertex_mean", "vertex_p95", "surface_mean",
               "surface_p95", "components", "pre_collision_inside_1mm")


def _fmt(v, nd=4):
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}"
    return f"{v:.{nd}f}"


def csv_text(results: dict) -> str:
    """One line per (target, style, row), columns :data:`CSV_COLUMNS`; lengths in mm."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in results["rows"]:
        w.writerow(["" if r.get(c) is None else r.get(c) for c in CSV_COLUMNS])
    return buf.getvalue()


def markdown_text(results: dict) -> str:
    """The tables of ``table.md``: per target the paper-shaped Table 1 with
    the fit columns and the floors, then the whole comparison (means over
    the held-out garments), then the paper's own Table 1."""
    sel = results["selection"]
    L = ["# Leave-one-out evaluation", "",
         f"Dataset `{results['dataset']}`, standard body `{results['standard_body']}`; "
         f"each style held out in turn, the model learned from the others.", "",
         f"`method` = variant **{sel['chosen']}**, chosen on the **{sel['body']}** body by "
         f"the {sel['criterion']} (lower is better; 0: every floor met).",
         *([f"Within the tie margin ({sel['tie_margin']:.0%}) of its shortfall: "
            + ", ".join(f"{n} ({sel['shortfalls'][n]:.4f})" for n in sel["ties"]) + "."]
           if sel.get("ties") else []),
         "", "Lengths in mm. r_AB is Eq. (16) of the seed paper: `ours` = r_AB(transferred, "
         "standard), `re-draped` = r_AB(re-draped, standard).", ""]
    for t in results["targets"]:
        L += [f"## {results['standard_body']} -> {t}" +
              (" (selection body)" if t == sel["body"] else ""), "",
              "### Table 1 (the paper's shape, plus fit)", "",
              "| garment | vertices | faces | body faces | r_AB ours | r_AB re-draped | ratio | "
              "inside > 1 mm | surface mean | surface p95 | pushed-out surface mean | "
              "re-drape noise surface mean | vertex mean | floors (style/pen./dist.) |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
        fl = results["floors"][t]["garments"]
        for r in results["table1"][t]:
            f = fl[r["garment"]]
            ok = "/".join("pass" if f[k] else "FAIL" for k in ("style", "penetration", "distance"))
            if f.get("distance_reachable") is False:
                ok += " (out of reach)"
            L.append(f"| {r['garment']} | {_fmt(r['vertices'])} | {_fmt(r['faces'])} | "
                     f"{_fmt(r['body_faces'])} | {_fmt(r['r_ab'])} | {_fmt(r['r_ab_redraped'])} | "
                     f"{_fmt(r['ratio'], 2)} | {_fmt(r['inside_1mm'])} | {_fmt(r['surface_mean'], 2)} | "
                     f"{_fmt(r['surface_p95'], 2)} | {_fmt(r['pushed_out_surface_mean'], 2)} | "
                     f"{_fmt(r.get('noise_target_surface_mean'), 2)} | {_fmt(r['vertex_mean'], 2)} | {ok} |")
            if r["paper"]:
                p = r["paper"]
                L.append(f"| *paper: {p['garment']}* | {_fmt(p['vertices'])} | {_fmt(p['faces'])} | "
                         f"{_fmt(p['body_faces'])} | {_fmt(p['r_ab'])} | {_fmt(p['r_ab_redraped'])} | "
                         f"{_fmt(p['r_ab'] / p['r_ab_redraped'], 2)} | | | | | | | |")
        fp = results["floors"][t]
        L += ["", f"Floors passed by `method` on {fp['of']} held-out garments: style "
              f"{fp['passed']['style']}, penetration {fp['passed']['penetration']}, distance "
              f"{fp['passed']['distance']}.", ""]
        dr = fp.get("distance_reachable") or {}
        if dr.get("garments"):
            miss = sorted(g for g, v in fl.items() if v["distance_reachable"] is False)
            L += [f"The re-drape's own noise on this body (`noise_floor_target`, {dr['garments']} "
                  f"garments): the distance floor is within its reach on {dr['reachable']}, and `method` "
                  f"meets it on {dr['passed_where_reachable']} of those; on {len(miss)} a re-drape from "
                  "a perturbed start is itself farther from the re-drape than the floor allows"
                  + (f" ({', '.join(miss)})" if miss else "") + ".", ""]
        L += [
              "### All rows (means over the held-out garments; inside: totals)", "",
              "| row | r_AB ours | r_AB re-draped | r_AB vs re-draped | inside 0/1/2/5 mm | "
              "vertex mean | vertex p95 | surface mean | surface p95 | shortfall | score |",
              "|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|"]
        for n, d in results["summary"][t].items():
            ins = "/".join(str(d[f"inside_{k}mm"]) for k in (0, 1, 2, 5))
            L.append(f"| {n} | {_fmt(d['r_ab'])} | {_fmt(d['r_ab_redraped'])} | "
                     f"{_fmt(d['r_ab_vs_redraped'])} | {ins} | {_fmt(d['vertex_mean'], 2)} | "
                     f"{_fmt(d['vertex_p95'], 2)} | {_fmt(d['surface_mean'], 2)} | "
                     f"{_fmt(d['surface_p95'], 2)} | {_fmt(d.get('shortfall'), 4)} | "
                     f"{_fmt(d.get('score'), 3)} |")
        L.append("")
    L += ["## The seed paper's Table 1 (standard -> apple body)", "",
          "| garment | vertices | faces | body faces | ours | re-draped | ratio |",
          "|---|---:|---:|---:|---:|---:|---:|"]
    for p in results["paper"]:
        L.append(f"| {p['garment']} | {_fmt(p['vertices'])} | {_fmt(p['faces'])} | "
                 f"{_fmt(p['body_faces'])} | {_fmt(p['r_ab'])} | {_fmt(p['r_ab_redraped'])} | "
                 f"{_fmt(p['r_ab'] / p['r_ab_redraped'], 2)} |")
    matched = {r["paper"]["key"] for t in results["targets"] for r in results["table1"][t] if r["paper"]}
    if not matched:
        L += ["", "No style of this dataset has the type of one of the paper's three garments "
              "(tshirt, sleeved dress, gown), so no row is set beside them."]
    return "\n".join(L) + "\n"


def times_markdown(results: dict, times: dict) -> str:
    """Transfer vs re-drape time per garment (the wall-clock part, not deterministic)."""
    chosen = results["selection"]["chosen"]
    L = ["# Times (seconds, wall clock)", "",
         f"Transfer = correspondence + factorisation + solve + collision of one transfer by "
         f"`method` ({chosen}); re-drape from the dataset's `times.json` (`gst dataset build`) or its manifest "
         "(`drape.<body>.seconds` or `build_times`), n/a where neither has it.", "",
         "| target | garment | transfer | re-drape | speed-up |", "|---|---|---:|---:|---:|"]
    for t in results["targets"]:
        for s in results["styles"][t]:
            tr = times["transfer"][f"{t}/{s}"]["method"]
            rd = times["redrape"][f"{t}/{s}"]
            L.append(f"| {t} | {s} | {tr:.3f} | {_fmt(rd, 1)} | "
                     f"{'n/a' if rd is None else f'{rd / tr:.0f}x'} |")
    return "\n".join(L) + "\n"


def write_evaluation(out, ev: Evaluation, *, force: bool = False, report: bool = True,
                     renders: int = 3, log=None) -> list[str]:
    """Write an evaluation into folder ``out`` (atomically: a temporary
    folder beside it, moved into place at the end).

    Files: ``results.json`` (deterministic), ``results.csv``, ``table.md``,
    ``times.json`` and ``times.md`` (wall clock), ``meshes/<target>/<style>.ply``
    (the ``method`` result with fold-curvature quality and attributes),
    and with ``report`` ``report.html`` + ``report/*.png``
    (:func:`gst_filters.evaluation.report.write_report`; ``renders`` garments rendered
    per target).

    Raises
    ------
    BadFileError
        ``out`` holds evaluation output and not ``force``; ``out`` is a
        file; its parent folder does not exist.
    """
    import json
    import shutil
    import tempfile

    from gst_filters.geometry.colormap import quality_to_rgba
    from gst_filters.errors import BadFileError
    from gst_filters.io.mesh import write_mesh

    out = os.path.abspath(os.fspath(out))
    if os.path.exists(out) and not os.path.isdir(out):
        raise BadFileError(f"{out}: exists and is not a folder")
    clash = [f for f in OUTPUT_FILES if os.path.exists(os.path.join(out, f))]
    if clash and not force:
        raise BadFileError(f"{out}: already holds evaluation output ({', '.join(clash)}); "
                           "use --force to replace it")
    parent = os.path.dirname(out)
    if not os.path.isdir(parent):
        raise BadFileError(f"{out}: folder {parent} does not exist")
    res = ev.results
    tmp = tempfile.mkdtemp(prefix=f".{os.path.basename(out)}.", dir=parent)
    try:
        def text(name, s):
            with open(os.path.join(tmp, name), "w", encoding="utf-8") as fh:
                fh.write(s)

        text("results.json", json.dumps(res, indent=2, sort_keys=True, allow_nan=False) + "\n")
        text("results.csv", csv_text(res))
        text("table.md", markdown_text(res))
        text("times.json", json.dumps(ev.times, indent=2, sort_keys=True) + "\n")
        text("times.md", times_markdown(res, ev.times))
        for (t, s), m in sorted(ev.meshes.items()):
            d = os.path.join(tmp, "meshes", t)
            os.makedirs(d, exist_ok=True)
            F = ev.dataset.garments[s][ev.dataset.standard_body][1]
            r = ev.fold_curvature[(t, s)]["method"].astype(np.float64)
            write_mesh(os.path.join(d, f"{s}.ply"), m["method"].astype(np.float64), F,
                       quality=r, colors=quality_to_rgba(r, (-1.0, 1.0)),
                       attributes={"fold_curvature": r,
                                   "fold_curvature_diff": np.abs(
                                       r - ev.fold_curvature[(t, s)]["standard"])})
        if report:
            from gst_filters.evaluation.report import write_report

            write_report(tmp, ev, renders=renders, log=log)
        os.makedirs(out, exist_ok=True)
        for name in sorted(os.listdir(tmp)):
            dst = os.path.join(out, name)
            if os.path.isdir(dst) and not os.path.islink(dst):
                shutil.rmtree(dst)
            elif os.path.lexists(dst):
                os.unlink(dst)
            os.replace(os.path.join(tmp, name), dst)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return [os.path.join(out, f) for f in OUTPUT_FILES if os.path.exists(os.path.join(out, f))]
