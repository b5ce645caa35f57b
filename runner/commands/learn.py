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
@click.option("--force", is_flag=True, help="Overwrite an existing model file.")
def learn_cmd(dataset, target, output, components, variance, min_count, max_distance, variant,
              force):
    """Learn the deformation model for TARGET from the dataset folder DATASET."""
    from gst_filters.kernels.deformation_model import fit_model, training_set_from_dataset

    if components is not None and variance is not None:
        raise BadParameterError("give --components or --variance, not both")
    if not output.endswith(".npz"):
        raise BadFileError(f"{output}: a model file must end in .npz")
    if os.path.exists(output) and not force:
        raise BadFileError(f"{output}: exists; use --force to overwrite")
    ts = training_set_from_dataset(dataset, target, max_distance=max_distance, variant=variant)
    model = fit_model(ts, components=components, variance=variance, min_count=min_count)
    model.save(output, overwrite=force)
    s = model.summary()
    click.echo(
        f"{output}: {s['components']} components ({s['explained_variance']:.1%} of the variance) "
        f"from {len(s['styles'])} styles; {s['fallback_faces']} of {s['body_faces']} body "
        "triangles take the body transform"
    )
    click.echo(json.dumps(s, sort_keys=True))


COMMANDS = [learn_cmd]
