"""The tuning table of a held-out garment's leave-one-out model, as a model
learned from the other styles would hold it (:mod:`gst_filters.transfer.tuning`).

The transfer of a held-out garment reads the tuning rows of its likest
training styles only; each row is measured here with the model learned
without that style *and* without the held-out one (the leave-one-out
model minus the style), so that nothing of the held-out garment's own
drapes enters its transfer.
"""

from __future__ import annotations

import numpy as np

from gst_filters.dataset.read import Dataset
from gst_filters.evaluation.variants import FIELD_KEYS, Variant
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.transfer.garment import GarmentTransfer
from gst_filters.transfer.params import TransferParams
from gst_filters.transfer.tuning import (
    FIELD_TUNE_LOOSE,
    likest_styles,
    tight_candidates,
    with_tuning,
    without_styles,
)
from gst_filters.transfer.tuning_measure import style_reference, style_terms

__all__ = ["TuningCache", "tuning_key", "nested_tuning"]


class TuningCache:
    """The training styles' own transfers that tune the held-out garments:
    their :class:`~gst_filters.transfer.garment.GarmentTransfer` and, per
    target body, their reference (:func:`~gst_filters.transfer.tuning_measure.style_reference`),
    made once per evaluation.

    Parameters
    ----------
    ds : Dataset
    queries : dict target -> SurfaceQuery
        the target bodies' query structures.
    clearance : float
        of the pushed-out garment of each reference (m).
    """

    def __init__(self, ds: Dataset, queries: dict, clearance: float):
        self.ds, self.queries, self.clearance = ds, queries, float(clearance)
        self._gt: dict = {}
        self._ref: dict = {}

    def transfer(self, style: str) -> GarmentTransfer:
        if style not in self._gt:
            Vs, Fb = self.ds.bodies[self.ds.standard_body]
            VA, F = self.ds.garments[style][self.ds.standard_body]
            self._gt[style] = GarmentTransfer(Vs, Fb, VA, F)
        return self._gt[style]

    def reference(self, target: str, style: str) -> tuple:
        if (target, style) not in self._ref:
            VB = self.ds.garments[style][target][0]
            self._ref[(target, style)] = style_reference(
                self.transfer(style), VB, self.queries[target], clearance=self.clearance
            )
        return self._ref[(target, style)]


def tuning_key(v: Variant) -> tuple:
    """What a variant's nested table depends on: whether it tunes the tight
    anchor and its mode field settings other than the loose anchor (the
    variants that share it share one table per garment)."""
    return ("tuned", v.tight_tuning) + tuple(getattr(v, k) for k in FIELD_KEYS if k not in ("loose", "tune"))


def _reusable(base, cand: np.ndarray, n0: int) -> bool:
    """Whether ``base`` (a loose-only table) holds the first ``n0`` columns of ``cand``."""
    return (
        base is not None
        and base.tuning_terms is not None
        and base.tuning_anchor is None
        and np.array_equal(np.asarray(base.tuning_loose), cand[:n0])
    )


def nested_tuning(
    model, gt: GarmentTransfer, v: Variant, params: TransferParams, target: str, cache: TuningCache, base=None
):
    """``model`` (learned without the held-out garment of ``gt``) with the
    tuning rows of that garment's likest styles, each measured with
    ``model`` without the style (module notes); the other rows NaN.

    Parameters
    ----------
    v : Variant
        the variant; ``tune=2`` measures the table of
        :func:`~gst_filters.transfer.tuning.tight_candidates`, else the
        loose candidates :data:`~gst_filters.transfer.tuning.FIELD_TUNE_LOOSE`.
    params : TransferParams
        the variant's transfer settings (:meth:`Variant.transfer_params`).
    target : str
        the target body.
    base : DeformationModel, optional
        the same variant's ``tune=1`` table: with ``tune=2`` its loose
        columns are taken from it (the same transfers) and only the tight
        ones measured.
    """
    if v.tight_tuning:
        cand, anchors = tight_candidates()
    else:
        cand, anchors = np.asarray(FIELD_TUNE_LOOSE, dtype=np.float64), np.zeros(len(FIELD_TUNE_LOOSE))
    n0 = len(FIELD_TUNE_LOOSE)
    reuse = v.tight_tuning and _reusable(base, cand, n0)
    ds = cache.ds
    Vt = ds.bodies[target][0]
    q_t: SurfaceQuery = cache.queries[target]
    names = [str(x) for x in model.style_names]
    T = np.full((len(names), cand.size), np.nan)
    for i in likest_styles(gt, model, params):
        gi, VB, ref = cache.transfer(i), ds.garments[i][target][0], cache.reference(target, i)
        row = np.asarray(base.tuning_terms)[names.index(i)] if reuse else None
        if row is not None and np.isfinite(row).all():
            T[names.index(i), :n0] = row
            T[names.index(i), n0:] = style_terms(
                gi, without_styles(model, i), Vt, VB, q_t, cand[n0:], reference=ref, params=params, anchors=anchors[n0:]
            )
        else:
            T[names.index(i)] = style_terms(
                gi, without_styles(model, i), Vt, VB, q_t, cand, reference=ref, params=params, anchors=anchors
            )
    return with_tuning(model, cand, T, anchors=anchors)
