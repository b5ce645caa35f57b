"""The ``gst`` command-line entry point.

Every module of :mod:`runner.commands` that defines ``COMMANDS`` (a list of
click commands) is added to the group; nothing here lists them.

Errors: a :class:`gst_filters.errors.GSTError` (bad input) becomes one line
on stderr, ``error: <message>``, and exit code 2; click's usage errors also
exit 2; any other exception is an internal failure, exit code 1.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import click

from gst_filters import __version__
from gst_filters.errors import GSTError


class GstGroup(click.Group):
    """A click group that turns GSTError into one line and exit code 2."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except GSTError as exc:
            click.echo(f"error: {exc}", err=True)
            ctx.exit(2)


@click.group(cls=GstGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="gst")
def main() -> None:
    """Body-shape-oriented garment style transfer: filters, scripts, batch."""


def _load_commands() -> None:
    from runner import commands

    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{commands.__name__}.{info.name}")
        for cmd in getattr(mod, "COMMANDS", ()):
            main.add_command(cmd)


_load_commands()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
