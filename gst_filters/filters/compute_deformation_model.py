"""Filter: learn the PCA deformation model (Eqs. 7-14) and write the model file."""

from __future__ import annotations

import os
import re

import numpy as np

from gst_filters.dataset.read import read_dataset
from gst_filters.dataset.training import any_body_family, training_set_from_dataset
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.io.any_body_file import save_any_body_model
from gst_filters.io.model_file import save_model
from gst_filters.layers import layer_label, read_layer
from gst_filters.registry import (
    BoolParam,
    IntParam,
    MeshParam,
    OpenFileParam,
    SaveFileParam,
    StringParam,
    params_from_settings,
    register_filter,
)
from gst_filters.transfer import tuning_measure
from gst_filters.transfer.any_body import learn_any_body_model
from gst_filters.transfer.learn import build_training_set, fit_model
from gst_filters.transfer.params import LearnParams
from gst_filters.transfer.tuning import tight_candidates

NAME = "compute_deformation_model"


def parse_layer_pairs(text: str) -> list[tuple[int, int]]:
    """``"2:3, 4:5"`` -> ``[(2, 3), (4, 5)]`` (standard:target garment layers)."""
    pairs = []
    for part in [p.strip() for p in text.split(",") if p.strip()]:
        m = re.fullmatch(r"(\d+)\s*:\s*(\d+)", part)
        if not m:
            raise BadParameterError(
                f"filter '{NAME}': parameter 'garment_layers' item '{part}' is not "
                "'<standard layer>:<target layer>' (e.g. '2:3, 4:5')"
            )
        pairs.append((int(m.group(1)), int(m.group(2))))
    return pairs


@register_filter(
    name=NAME,
    display_name="Learn Deformation Model",
    description=(
        "Learns the deformation model of the seed paper (Eqs. 7-14) from k garment pairs "
        "(style i on the standard body, A_i, and on the target body, B_i) and writes it to "
        "ModelFile (a versioned .npz). Pairs come from a dataset folder (Dataset, with "
        "TargetBodyName; see docs/dataset.md) or, when Dataset is empty, from MeshSet "
        "layers: StandardBody, TargetBody and GarmentLayers ('2:3, 4:5' = standard:target "
        "layer of each style). Per body triangle the transform of its nearest garment "
        "triangle (pass 1, or the average of the garment triangles mapped to it), a "
        "validity mask (MaxDistance), the masked mean, PCA via the k x k Gram matrix, and a "
        "ridge regression from garment looseness to PCA coefficients (alpha by "
        "leave-one-out). Body triangles valid in fewer than MinCount styles take the body's "
        "own transform. ExcludeStyles leaves the named dataset styles (or layer labels) out "
        "of the learning, e.g. the garment being transferred in a leave-one-out sample "
        "project. TuneFieldAnchor (on) also measures, for each training style transferred in mode field by "
        "the model of the other styles with each loose anchor length (2.5, 2, 3 cm), how well it keeps its "
        "folds and how close it lands to its own target drape, so that a transfer can take the best for "
        "the garment's 3 likest styles; TuneForGarment limits that to the styles one garment layer reads. Returns the "
        "model summary (and tuned_styles)."
    ),
    params=[
        SaveFileParam("model_file", "ModelFile", "", "Model file to write (.npz). Required.", extensions=(".npz",)),
        OpenFileParam("dataset", "Dataset", "", "Dataset folder to learn from; empty: learn from the MeshSet layers."),
        StringParam("target_body_name", "TargetBodyName", "", "With Dataset: the manifest's name of the target body."),
        MeshParam("standard_body", "StandardBody", 0, "Without Dataset: the standard body layer."),
        MeshParam("target_body", "TargetBody", 1, "Without Dataset: the target body layer."),
        StringParam(
            "garment_layers",
            "GarmentLayers",
            "2:3",
            "Without Dataset: comma-separated 'standard:target' layer pairs, one per style.",
        ),
        *params_from_settings(LearnParams),
        StringParam(
            "exclude_styles",
            "ExcludeStyles",
            "",
            "Comma-separated style names (dataset) or layer labels (layers) to leave "
            "out of the learning; empty: learn from all.",
        ),
        BoolParam("overwrite", "Overwrite", False, "Replace an existing model file."),
        IntParam(
            "tune_for_garment",
            "TuneForGarment",
            -1,
            "With TuneFieldAnchor: the layer of the garment to be transferred (on the standard body): "
            "only its 3 likest styles are measured; -1: every style (the model then tunes any garment).",
            min=-1,
        ),
        BoolParam(
            "any_body",
            "AnyBody",
            False,
            "With Dataset: learn one model for any target body from every body of the dataset (mode field; "
            "TargetBodyName and the tuning are not used).",
        ),
    ],
)
def compute_deformation_model(
    ms,
    *,
    model_file,
    dataset,
    target_body_name,
    standard_body,
    target_body,
    garment_layers,
    exclude_styles,
    overwrite,
    tune_for_garment,
    any_body,
    **settings,
) -> dict:
    prm = LearnParams(**settings)
    if not model_file:
        raise BadParameterError(f"filter '{NAME}': parameter 'model_file' (ModelFile) is required")
    if os.path.exists(model_file) and not overwrite:
        raise BadParameterError(f"filter '{NAME}': model file {model_file} exists; set 'overwrite' to replace it")
    if any_body:
        return _any_body(model_file, dataset, exclude_styles, overwrite, prm)
    ts, pairs, (Vs, Fs, Vt), source = _training_set(
        ms, dataset, target_body_name, standard_body, target_body, garment_layers, prm
    )
    exclude = _excluded(exclude_styles, ts.styles)
    model = fit_model(ts, exclude=exclude or None, **prm.fit_kwargs())
    degenerate = {k: int(v) for k, v in ts.degenerate.items()}
    del ts  # (its per-style transforms, before the tuning's transfers)
    tuned_styles = []
    if prm.tune_field_anchor and len(model.style_names) >= 2:  # (a style is tuned by the others)
        cand = dict(zip(("candidates", "anchors"), tight_candidates())) if prm.tune_tight_anchor else {}
        if tune_for_garment >= 0:
            Vg, Fg = read_layer(ms, tune_for_garment, NAME, "tune_for_garment")
            model = tuning_measure.tune_for_garment(model, pairs, Vs, Vt, Fs, Vg, Fg, **cand)
        else:
            model = tuning_measure.tune_model(model, pairs, Vs, Vt, Fs, **cand)
        names = [str(x) for x in model.style_names]
        tuned_styles = [names[i] for i in range(len(names)) if np.isfinite(model.tuning_terms[i, 0])]
    save_model(model, model_file, overwrite=overwrite)
    out = model.summary()
    out["tuned_styles"] = tuned_styles
    out.update(
        source=source,
        model_file=model_file,
        excluded=exclude,
        degenerate_faces=degenerate,
    )
    return out


def _any_body(model_file, dataset, exclude_styles, overwrite, prm: LearnParams) -> dict:
    """The model for any body from a dataset's family, with ``exclude_styles`` left out."""
    if not dataset:
        raise BadParameterError(f"filter '{NAME}': 'any_body' learns from a dataset folder: set 'dataset'")
    ds = read_dataset(dataset)
    family = any_body_family(ds)
    styles = sorted({str(p[0]) for _, pairs in family.values() for p in pairs})
    drop = set(_excluded(exclude_styles, styles))
    family = {b: (V, [p for p in pairs if str(p[0]) not in drop]) for b, (V, pairs) in family.items()}
    Vs, Fs = ds.bodies[ds.standard_body]
    model = learn_any_body_model(Vs, Fs, family, fit_kwargs=prm.fit_kwargs())
    save_any_body_model(model, model_file, overwrite=overwrite)
    return {**model.summary(), "source": {"dataset": dataset}, "model_file": model_file, "excluded": sorted(drop)}


def _training_set(ms, dataset, target_body_name, standard_body, target_body, garment_layers, prm: LearnParams):
    """``(training set, pairs, (V standard body, F body, V target body), source)``
    from the dataset folder or from the MeshSet's layers."""
    if dataset:
        if not target_body_name:
            raise BadParameterError(f"filter '{NAME}': with 'dataset', parameter 'target_body_name' is required")
        ds = read_dataset(dataset)
        ts = training_set_from_dataset(ds, target_body_name, max_distance=prm.max_distance, variant=prm.variant)
        Vs, Fs = ds.bodies[ds.standard_body]
        return (
            ts,
            ds.pairs(target_body_name),
            (Vs, Fs, ds.bodies[target_body_name][0]),
            {"dataset": dataset, "target_body": target_body_name},
        )
    Vs, Fs = read_layer(ms, standard_body, NAME, "standard_body")
    Vt, Ft = read_layer(ms, target_body, NAME, "target_body")
    pairs = []
    for a, b in parse_layer_pairs(garment_layers):
        VA, FA = read_layer(ms, a, NAME, "garment_layers")
        VB, FB = read_layer(ms, b, NAME, "garment_layers")
        if VA.shape != VB.shape or not np.array_equal(FA, FB):
            raise BadMeshError(
                f"filter '{NAME}': parameter 'garment_layers' pair {a}:{b}: layer {a} ('{layer_label(ms, a)}', "
                f"{VA.shape[0]} vertices, {FA.shape[0]} faces) and layer {b} ('{layer_label(ms, b)}', "
                f"{VB.shape[0]} vertices, {FB.shape[0]} faces) must share one topology"
            )
        pairs.append((layer_label(ms, a), VA, VB, FA))
    if not pairs:
        raise BadParameterError(f"filter '{NAME}': 'garment_layers' names no layer pair")
    if Vs.shape != Vt.shape or Fs.shape != Ft.shape:
        raise BadParameterError(
            f"filter '{NAME}': standard body ({Vs.shape[0]} vertices) and target body "
            f"({Vt.shape[0]} vertices) differ in topology"
        )
    ts = build_training_set(Vs, Vt, Fs, pairs, max_distance=prm.max_distance, variant=prm.variant)
    return ts, pairs, (Vs, Fs, Vt), {"layers": garment_layers}


def _excluded(exclude_styles: str, styles: list) -> list[str]:
    """The styles named by ExcludeStyles, checked."""
    exclude = [x.strip() for x in exclude_styles.split(",") if x.strip()]
    unknown = [x for x in exclude if x not in styles]
    if unknown:
        raise BadParameterError(
            f"filter '{NAME}': parameter 'exclude_styles' names unknown style(s) "
            + ", ".join(unknown)
            + "; styles: "
            + ", ".join(styles)
        )
    if len(exclude) >= len(styles):
        raise BadParameterError(f"filter '{NAME}': parameter 'exclude_styles' leaves no style to learn from")
    return exclude
