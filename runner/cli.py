"""The ``gst`` command-line entry point.

Every module of :mod:`runner.commands` that defines ``COMMANDS`` (a list of
click commands) is added to the group; nothing here lists them.

Errors: a :class:`gst_filters.errors.GSTError` (bad input) and click's
usage errors (an unknown option, a missing or bad argument) become one line
on stderr, ``error: <message>``, and exit code 2; any other exception is an
internal failure, exit code 1.  ``--help`` (and a group called without a
command) prints the help as click does.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import click

from gst_filters import __version__
from gst_filters.errors import GSTError
from runner import commands


class OneLineUsageError(click.UsageError):
    """A click usage error shown as one line, ``error: <message>``."""

    def show(self, file=None) -> None:
        click.echo(f"error: {self.format_message()}", file=file, err=file is None)


def _one_line(exc: click.UsageError) -> click.UsageError:
    if isinstance(exc, (OneLineUsageError, click.exceptions.NoArgsIsHelpError)):
        return exc  # (a group without a command prints its help)
    return OneLineUsageError(exc.format_message(), exc.ctx)


class GstGroup(click.Group):
    """A click group that turns GSTError and usage errors into one line and exit code 2."""

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.UsageError as exc:
            raise _one_line(exc) from None

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except GSTError as exc:
            click.echo(f"error: {exc}", err=True)
            ctx.exit(2)
        except click.UsageError as exc:
            raise _one_line(exc) from None


@click.group(cls=GstGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="gst")
def main() -> None:
    """Body-shape-oriented garment style transfer: filters, scripts, batch."""


def _load_commands() -> None:
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{commands.__name__}.{info.name}")
        for cmd in getattr(mod, "COMMANDS", ()):
            main.add_command(cmd)


_load_commands()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
