"""``gst learn DATASET --target BODY -o MODEL.npz``: learn a deformation model."""

from __future__ import annotations

import json
import os

import click

from gst_filters.errors import BadFileError, BadParameterError


@click.command("learn")
@click.argument("dataset", type=click.Path(file_okay=False))
@click.option("--target", "target", required=True, help="Target body name (from the manifest).")
@click.option("-o", "--output", "output", required=True, type=click.Path(dir_okay=False),
              help="Model file to write (.npz).")
@click.option("--components", type=int, default=None,
              help="Keep this many principal components.")
@click.option("--variance", type=float, default=None,
              help="Keep the fewest components reaching this explained-variance fraction "
                   "(default 0.95).")
@click.option("--min-count", type=int, default=1, show_default=True,
              help="Body triangles valid in fewer styles take the body's own transform.")
@click.option("--max-distance", type=float, default=0.08, show_default=True,
              help="Coverage threshold of the garment-body correspondence (metres).")
@click.option("--variant", type=click.Choice(["pass1", "averaged"]), default="pass1",
              show_default=True, help="How a body triangle takes its garment transform.")
@click.option("--tune/--no-tune", "tune", default=True, show_default=True,
              help="Tune mode field's loose anchor length on the training styles (each transferred by the model "
                   "of the others with 2.5, 2 and 3 cm; a transfer takes the best for the garment's 3 likest "
                   "styles; docs/method.md). About 2 s a style; see --tune-for.")
@click.option("--tune-for", "tune_for", type=click.Path(dir_okay=False), default=None,
              help="With --tune: measure only the styles this garment (a mesh on the standard body) reads: "
                   "its 3 likest (seconds); a transfer of another garment is then not tuned.")
@click.option("--tune-tight/--no-tune-tight", "tune_tight", default=False, show_default=True,
              help="With --tune: tune the tight anchor length too (each loose candidate also with 1.5 cm "
                   "instead of 1 cm; twice the time): fitted jumpsuits on the apple body keep more of their "
                   "folds; off by default, as it ties on the pear body (docs/evaluation.md).")
@click.option("--force", is_flag=True, help="Overwrite an existing model file.")
def learn_cmd(dataset, target, output, components, variance, min_count, max_distance, variant,
              tune, tune_for, tune_tight, force):
    """Learn the deformation model for TARGET from the dataset folder DATASET."""
    from gst_filters.transfer.model import fit_model, training_set_from_dataset

    if components is not None and variance is not None:
        raise BadParameterError("give --components or --variance, not both")
    if not output.endswith(".npz"):
        raise BadFileError(f"{output}: a model file must end in .npz")
    if os.path.exists(output) and not force:
        raise BadFileError(f"{output}: exists; use --force to overwrite")
    from gst_filters.dataset.read import read_dataset

    garment = None
    if tune and tune_for is not None:
        from gst_filters.io.mesh import read_mesh

        garment = read_mesh(tune_for)
    ds = read_dataset(dataset)
    ts = training_set_from_dataset(ds, target, max_distance=max_distance, variant=variant)
    model = fit_model(ts, components=components, variance=variance, min_count=min_count)
    if tune and len(model.style_names) >= 2:
        from gst_filters.transfer import tuning

        Vs, Fs = ds.bodies[ds.standard_body]
        args = (model, ds.pairs(target), Vs, ds.bodies[target][0], Fs)
        cand = dict(zip(("candidates", "anchors"), tuning.tight_candidates())) if tune_tight else {}
        model = (tuning.tune_for_garment(*args, *garment, **cand) if garment is not None
                 else tuning.tune_model(*args, log=lambda m: click.echo(m, err=True), **cand))
    model.save(output, overwrite=force)
    s = model.summary()
    click.echo(
        f"{output}: {s['components']} components ({s['explained_variance']:.1%} of the variance) "
        f"from {len(s['styles'])} styles; {s['fallback_faces']} of {s['body_faces']} body "
        "triangles take the body transform"
    )
    click.echo(json.dumps(s, sort_keys=True))


COMMANDS = [learn_cmd]
