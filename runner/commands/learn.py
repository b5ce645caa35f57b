"""``gst learn DATASET --target BODY -o MODEL.npz``: learn a deformation model."""

from __future__ import annotations

import json

import click

from gst_filters.dataset.read import read_dataset
from gst_filters.dataset.training import any_body_family, training_set_from_dataset
from gst_filters.errors import BadFileError, BadParameterError
from gst_filters.io.any_body_file import save_any_body_model
from gst_filters.io.mesh import read_mesh
from gst_filters.io.model_file import save_model
from gst_filters.transfer.any_body import learn_any_body_model
from gst_filters.transfer.learn import fit_model
from gst_filters.transfer.params import LearnParams
from gst_filters.transfer.tuning import tight_candidates
from gst_filters.transfer.tuning_measure import tune_for_garment, tune_model
from runner.options import check_output, settings_from_options, settings_options


@click.command("learn")
@click.argument("dataset", type=click.Path(file_okay=False))
@click.option("--target", "target", default=None, help="Target body name (from the manifest).")
@click.option(
    "--any-body",
    "any_body",
    is_flag=True,
    help="Learn one model for any target body from every body of the dataset (mode field; no --target).",
)
@click.option(
    "-o", "--output", "output", required=True, type=click.Path(dir_okay=False), help="Model file to write (.npz)."
)
@settings_options(
    LearnParams, flags={"tune_field_anchor": ("--no-tune", "Learn without mode field's tuning table (faster).")}
)
@click.option(
    "--tune-for",
    "tune_for",
    type=click.Path(dir_okay=False),
    default=None,
    help="Measure the tuning table only for the styles this garment (a mesh on the standard body) "
    "reads: its 3 likest (seconds); a transfer of another garment is then not tuned.",
)
@click.option(
    "--exclude-styles",
    "exclude",
    default="",
    help="Comma-separated styles to leave out of the learning (a garment new to the model).",
)
@click.option("--force", is_flag=True, help="Replace an existing model file.")
def learn_cmd(dataset, target, any_body, output, tune_for, exclude, force, **options):
    """Learn the deformation model for TARGET from the dataset folder DATASET,
    or, with --any-body, one model for any body from the whole family."""
    if options.get("components") and options.get("variance") is not None:
        raise BadParameterError("give --components or --variance, not both")
    if any_body == (target is not None):
        raise BadParameterError("give --target BODY (a model for one body) or --any-body (one for any body)")
    prm = settings_from_options(LearnParams, options)
    check_output(output, force, inputs=[dataset, tune_for])  # (the empty name too)
    if not output.endswith(".npz"):
        raise BadFileError(f"{output}: a model file must end in .npz")
    ds = read_dataset(dataset)
    drop = _excluded(exclude, ds)
    if any_body:
        _learn_any_body(ds, output, prm, force, drop)
        return
    garment = read_mesh(tune_for) if prm.tune_field_anchor and tune_for is not None else None
    ts = training_set_from_dataset(ds, target, max_distance=prm.max_distance, variant=prm.variant)
    model = fit_model(ts, exclude=sorted(drop) or None, **prm.fit_kwargs())
    del ts  # (its per-style transforms, before the tuning's transfers)
    if prm.tune_field_anchor and len(model.style_names) >= 2:
        Vs, Fs = ds.bodies[ds.standard_body]
        pairs = [p for p in ds.pairs(target) if str(p[0]) not in drop]
        args = (model, pairs, Vs, ds.bodies[target][0], Fs)
        cand = dict(zip(("candidates", "anchors"), tight_candidates())) if prm.tune_tight_anchor else {}
        model = (
            tune_for_garment(*args, *garment, **cand)
            if garment is not None
            else tune_model(*args, log=lambda m: click.echo(m, err=True), **cand)
        )
    save_model(model, output, overwrite=force)
    s = model.summary()
    click.echo(
        f"{output}: {s['components']} components ({s['explained_variance']:.1%} of the variance) "
        f"from {len(s['styles'])} styles; {s['fallback_faces']} of {s['body_faces']} body "
        "triangles take the body transform"
    )
    click.echo(json.dumps(s, sort_keys=True))


def _excluded(exclude: str, ds) -> set[str]:
    """``--exclude-styles`` as a set of the dataset's style names."""
    names = {s.strip() for s in exclude.split(",") if s.strip()}
    unknown = sorted(names - set(ds.garments))
    if unknown:
        raise BadParameterError(f"--exclude-styles: no style {', '.join(unknown)} in {ds.root}")
    return names


def _learn_any_body(ds, output, prm: LearnParams, force: bool, drop: set[str]) -> None:
    Vs, Fs = ds.bodies[ds.standard_body]
    family = {b: (V, [p for p in pairs if str(p[0]) not in drop]) for b, (V, pairs) in any_body_family(ds).items()}
    model = learn_any_body_model(Vs, Fs, family, fit_kwargs=prm.fit_kwargs(), log=lambda m: click.echo(m, err=True))
    save_any_body_model(model, output, overwrite=force)
    s = model.summary()
    click.echo(
        f"{output}: a model for any body from {len(s['family'])} family bodies and {len(s['styles'])} styles "
        f"({s['samples']} field samples)"
    )
    click.echo(json.dumps(s, sort_keys=True))


COMMANDS = [learn_cmd]
