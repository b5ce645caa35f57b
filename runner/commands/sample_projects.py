"""``gst sample-projects build DATASET -o FOLDER``: regenerate the sample projects."""

from __future__ import annotations

import click


@click.group("sample-projects")
def sample_projects_group() -> None:
    """The sample MeshLab projects (T-shirt to apple, dress to pear, gown to apple)."""


@sample_projects_group.command("build")
@click.argument("dataset", type=click.Path(file_okay=False))
@click.option("-o", "--output", "output", required=True, type=click.Path(file_okay=False),
              help="Folder of the projects (must exist), e.g. sample_projects.")
@click.option("--project", "projects", multiple=True,
              help="NAME=STYLE:TARGET (repeatable; STYLE a dataset style or a garment type "
                   "tshirt/dress/gown). Default: tshirt_apple=tshirt:apple, "
                   "dress_pear=dress:pear, gown_apple=gown:apple.")
@click.option("--mode", type=click.Choice(["mean", "predicted", "body", "field"]), default=None,
              help="Transfer mode (default: the transfer filter's default).")
@click.option("--variant", type=click.Choice(["pass1", "averaged"]), default=None,
              help="Correspondence variant (default: the learning filter's default).")
@click.option("--force", is_flag=True, help="Replace existing project folders of the same names.")
def build_cmd(dataset, output, projects, mode, variant, force):
    """Write the sample projects of DATASET into OUTPUT and record their
    expected numbers by replaying each script once."""
    from runner.sample_projects import DEFAULT_PROJECTS, build_sample_projects, parse_project_spec

    specs = [parse_project_spec(p) for p in projects] if projects else list(DEFAULT_PROJECTS)
    exp = build_sample_projects(dataset, output, specs, force=force, mode=mode, variant=variant,
                                log=click.echo)
    for name in exp:
        click.echo(f"  gst run {output}/{name}/transfer.mlx --project {output}/{name}/project.mlp "
                   f"-o out/{name}")


COMMANDS = [sample_projects_group]
