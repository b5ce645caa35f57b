"""The training pairs of a dataset folder, ready for learning."""

from __future__ import annotations

import os

from gst_filters.dataset.read import Dataset, read_dataset
from gst_filters.errors import BadDatasetError
from gst_filters.transfer.learn import TrainingSet, build_training_set

__all__ = ["training_set_from_dataset", "any_body_family"]


def training_set_from_dataset(dataset, target_body: str, **kw) -> TrainingSet:
    """:func:`build_training_set` on a dataset folder (``docs/dataset.md``).

    Parameters
    ----------
    dataset : str, path or :class:`gst_filters.dataset.read.Dataset`
    target_body : str
        a body name of the manifest other than the standard body.
    **kw
        passed to :func:`build_training_set`.
    """
    ds = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    mpath = os.path.join(ds.root, "manifest.json")
    if target_body not in ds.bodies:
        raise BadDatasetError(f"{mpath}: no body '{target_body}'; bodies: " + ", ".join(sorted(ds.bodies)))
    if target_body == ds.standard_body:
        raise BadDatasetError(
            f"{mpath}: target body '{target_body}' is the standard body; choose another of: "
            + ", ".join(sorted(b for b in ds.bodies if b != ds.standard_body))
        )
    pairs = ds.pairs(target_body)
    if not pairs:
        raise BadDatasetError(f"{mpath}: no style has a garment on body '{target_body}'")
    Vs, F = ds.bodies[ds.standard_body]
    Vt, _ = ds.bodies[target_body]
    ts = build_training_set(Vs, Vt, F, pairs, **kw)
    return ts


def any_body_family(dataset, *, exclude=()) -> dict:
    """Every body of a dataset folder but the standard body (and ``exclude``),
    with its garment pairs: what
    :func:`~gst_filters.transfer.any_body.learn_any_body_model` learns from.

    Raises
    ------
    BadDatasetError
        no body besides the standard body (and those excluded) has a garment.
    """
    ds = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    out = {}
    for b in sorted(ds.bodies):
        if b == ds.standard_body or b in exclude:
            continue
        pairs = ds.pairs(b)
        if pairs:
            out[b] = (ds.bodies[b][0], pairs)
    if not out:
        raise BadDatasetError(
            f"{os.path.join(ds.root, 'manifest.json')}: no body besides the standard body has a garment "
            "(a model for any body learns from a family of bodies)"
        )
    return out
