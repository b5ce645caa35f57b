"""``gst demo -o OUT``: the synthetic end-to-end job."""

from __future__ import annotations

import os

import click


@click.command("demo")
@click.option("-o", "--output", "output", required=True, type=click.Path(),
              help="Output folder (created).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the synthetic sample.")
@click.option("--force", is_flag=True, help="Replace the demo output already in OUT.")
def demo_cmd(output, seed, force):
    """Synthetic sample -> model -> transfer of a held-out garment -> layers.

    Generates a banana (standard), pear and apple body and 8 garment styles,
    learns a model per target body from 7 styles, transfers the held-out one,
    and writes PLY layers (vertex quality + colours) and summary.json.
    """
    from gst_filters.demo import run_demo

    summary = run_demo(output, seed=seed, force=force, log=click.echo)
    out = os.path.abspath(output)
    click.echo(f"done in {summary['seconds']} s; summary: {os.path.join(out, 'summary.json')}")
    click.echo("open in MeshLab (layers in project order, quality = fold curvature):")
    for tb in summary["targets"]:
        click.echo(f"  meshlab {os.path.join(out, 'layers', tb)}/*.ply")
    click.echo("learn and transfer yourself:")
    click.echo(f"  gst learn {os.path.join(out, 'dataset')} --target pear -o pear.npz")
    held = summary["held_out_style"]
    click.echo(
        f"  gst transfer pear.npz --standard-body {os.path.join(out, 'dataset', 'bodies', 'banana.ply')}"
        f" --target-body {os.path.join(out, 'dataset', 'bodies', 'pear.ply')}"
        f" --garment {os.path.join(out, 'heldout', f'{held}_banana.ply')} -o {held}_pear.ply"
    )


COMMANDS = [demo_cmd]
