"""``gst filters [NAME] [--json]``: list and describe our filters and the
supported pymeshlab built-ins (from the descriptors and the built-in table)."""

from __future__ import annotations

import json

import click

import gst_filters
from gst_filters.registry import all_filters, get_filter_by_display_name
from runner.builtins import find_builtin, supported_builtins, unknown_filter_error


def _describe_builtin(bf) -> str:
    lines = [
        f"{bf.python_name} ({bf.display_name})  [pymeshlab built-in, {bf.source}]",
        "",
        "Parameters: python name [MeshLab name] : Rich type = pymeshlab's default",
    ]
    for p in bf.params:
        d = p.python_default
        if d is None and p.default:
            d = p.default.get("value")
        if p.rich_type == "RichEnum" and p.default:
            n = int(p.default.get("enum_cardinality", 0))
            vals = [p.default.get(f"enum_val{i}", "?") for i in range(n)]
            d = f"{d} of {{{', '.join(vals)}}}"
        lines.append(
            f"  {p.python_name} [{p.mlx_name or '?'}] : {p.rich_type or p.python_type or '?'}"
            + (f" = {d}" if d is not None else "")
        )
        if p.description:
            lines.append(f"      {p.description}")
    if not bf.params:
        lines.append("  (none)")
    return "\n".join(lines)


@click.command("filters")
@click.argument("name", required=False)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@click.option("--ours", "only_ours", is_flag=True, help="Only our filters.")
def filters_cmd(name: str | None, as_json: bool, only_ours: bool) -> None:
    """List our filters and the supported pymeshlab built-ins, or describe
    filter NAME (python or display name)."""
    descs = all_filters()
    builtins = [] if only_ours else supported_builtins()
    if name is None:
        if as_json:
            doc = [dict(d.to_json(), kind="gst") for d in descs] + [b.to_json() for b in builtins]
            click.echo(json.dumps(doc, indent=2, sort_keys=True))
            return
        width = max([len(d.name) for d in descs] + [len(b.python_name) for b in builtins])
        click.echo(f"Our filters ({len(descs)}):")
        for d in descs:
            click.echo(f"  {d.name.ljust(width)}  {d.display_name}")
        if builtins:
            click.echo(f"Supported pymeshlab built-ins ({len(builtins)}):")
            for b in builtins:
                click.echo(f"  {b.python_name.ljust(width)}  {b.display_name}")
        return
    desc = get_filter_by_display_name(name) or next((d for d in descs if d.name == name), None)
    if desc is not None:
        if as_json:
            click.echo(json.dumps(dict(desc.to_json(), kind="gst"), indent=2, sort_keys=True))
        else:
            click.echo(gst_filters.describe_filter(desc.name))
        return
    bf = find_builtin(name) or next((b for b in supported_builtins() if b.python_name == name), None)
    if bf is None:
        raise unknown_filter_error("gst filters", name)
    if as_json:
        click.echo(json.dumps(bf.to_json(), indent=2, sort_keys=True))
    else:
        click.echo(_describe_builtin(bf))


COMMANDS = [filters_cmd]
