"""``gst filters [NAME] [--json]``: list and describe the filters."""

from __future__ import annotations

import json

import click

import gst_filters
from gst_filters.registry import all_filters, get_filter


@click.command("filters")
@click.argument("name", required=False)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def filters_cmd(name: str | None, as_json: bool) -> None:
    """List our filters, or describe filter NAME (python or display name)."""
    if name is None:
        descs = all_filters()
        if as_json:
            click.echo(json.dumps([d.to_json() for d in descs], indent=2, sort_keys=True))
            return
        width = max(len(d.name) for d in descs)
        for d in descs:
            click.echo(f"{d.name.ljust(width)}  {d.display_name}")
        return
    from gst_filters.registry import get_filter_by_display_name

    desc = get_filter_by_display_name(name) or get_filter(name)
    if as_json:
        click.echo(json.dumps(desc.to_json(), indent=2, sort_keys=True))
    else:
        click.echo(gst_filters.describe_filter(desc.name))


COMMANDS = [filters_cmd]
