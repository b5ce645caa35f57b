"""The ``gst`` command-line entry point.

Every module of :mod:`runner.commands` that defines ``COMMANDS`` (a list of
click commands) is added to the group; nothing here lists them.  The modules
are imported when a command is looked up (:class:`GstGroup`): ``gst NAME``
imports ``runner/commands/NAME.py`` and the modules ``NAME_*.py`` that add to
its group (``pose_garment`` to ``pose``), so that a command does not wait for
the imports of the others (the body commands' Anny fit, the evaluation's
renders); a name found there by no command, and ``gst --help``, import them
all.

No traceback reaches a user (:func:`error_line`): whatever a command raises
becomes one line on stderr, ``error: <message>`` (newlines in a message,
pymeshlab's among them, joined), and an exit code:

* a :class:`gst_filters.errors.GSTError` (bad input), click's usage errors
  (an unknown option, a missing or bad argument) and its other errors: the
  message, exit code 2;
* an OS error a user causes (no permission, no such file or folder, a
  folder where a file is expected or the reverse, a full disk or quota, a
  read-only file system): ``<file>: <the OS's reason>``, exit code 2;
* ``MemoryError``: ``not enough memory for gst <command> (...)``, exit code 2;
* Ctrl-C (``KeyboardInterrupt``): ``interrupted``, exit code 130;
* anything else is an internal failure: ``internal error: <type>: <message>
  (please report this)``, exit code 1.

With ``GST_DEBUG=1`` in the environment the traceback is printed before
that line.  ``--help`` (and a group called without a command) prints the
help as click does.
"""

from __future__ import annotations

import errno
import importlib
import os
import pkgutil
import sys
import traceback

import click

from gst_filters import __version__
from gst_filters.errors import GSTError, one_line
from runner import commands

#: the OS errors a user causes (and can mend): exit code 2, not an internal failure
USER_ERRNOS = frozenset(
    getattr(errno, name)
    for name in (
        "EACCES",
        "EPERM",
        "ENOENT",
        "EISDIR",
        "ENOTDIR",
        "ENOSPC",
        "EDQUOT",
        "EROFS",
        "EFBIG",
        "ENAMETOOLONG",
        "ELOOP",
        "EEXIST",
        "ENOTEMPTY",
    )
    if hasattr(errno, name)
)


class OneLineUsageError(click.UsageError):
    """A click usage error shown as one line, ``error: <message>``."""

    def show(self, file=None) -> None:
        click.echo(f"error: {one_line(self.format_message())}", file=file, err=file is None)


def _one_line(exc: click.UsageError) -> click.UsageError:
    if isinstance(exc, (OneLineUsageError, click.exceptions.NoArgsIsHelpError)):
        return exc  # (a group without a command prints its help)
    return OneLineUsageError(exc.format_message(), exc.ctx)


def error_line(exc: BaseException, command: str = "gst") -> tuple[int, str] | None:
    """The exit code and the one line (without ``error: ``) for an exception
    that ended ``command`` (``"gst run"``); None for those click handles
    itself (an exit, an abort, a closed pipe) and ``SystemExit``."""
    if isinstance(exc, (click.exceptions.Exit, click.Abort, SystemExit, GeneratorExit)):
        return None
    if isinstance(exc, GSTError):
        return 2, one_line(str(exc))
    if isinstance(exc, click.ClickException):
        return 2, one_line(exc.format_message())
    if isinstance(exc, OSError) and exc.errno == errno.EPIPE:
        return None
    if isinstance(exc, OSError) and exc.errno in USER_ERRNOS:
        reason = exc.strerror or str(exc)
        return 2, one_line(f"{exc.filename}: {reason}" if exc.filename is not None else reason)
    if isinstance(exc, MemoryError):
        detail = one_line(str(exc))
        return 2, f"not enough memory for {command}" + (f" ({detail})" if detail else "")
    if isinstance(exc, KeyboardInterrupt):
        return 130, "interrupted"
    if not isinstance(exc, Exception):
        return None
    detail = one_line(str(exc))
    return 1, f"internal error: {type(exc).__name__}" + (f": {detail}" if detail else "") + " (please report this)"


def _debug() -> bool:
    return os.environ.get("GST_DEBUG", "") not in ("", "0")


class GstGroup(click.Group):
    """A click group that turns every exception of its commands into one line
    and an exit code (:func:`error_line`), and imports the command modules
    when a command is looked up (see the module notes)."""

    def list_commands(self, ctx):
        _load_commands(_command_modules())
        return super().list_commands(ctx)

    def get_command(self, ctx, cmd_name):
        if cmd_name not in self.commands:
            stem = cmd_name.replace("-", "_")
            names = _command_modules()
            _load_commands([n for n in names if n == stem or n.startswith(stem + "_")])
            if cmd_name not in self.commands:
                _load_commands(names)
        return super().get_command(ctx, cmd_name)

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.UsageError as exc:
            raise _one_line(exc) from None

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except click.UsageError as exc:
            raise _one_line(exc) from None
        except BaseException as exc:
            found = error_line(exc, " ".join(filter(None, ("gst", ctx.invoked_subcommand))))
            if found is None:
                raise
            if _debug():
                traceback.print_exception(exc, file=sys.stderr)
            code, message = found
            click.echo(f"error: {message}", err=True)
            ctx.exit(code)


@click.group(cls=GstGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="gst")
def main() -> None:
    """Body-shape-oriented garment style transfer: filters, scripts, batch."""


def _command_modules() -> list[str]:
    """The names of the command modules, sorted (none imported)."""
    return sorted(i.name for i in pkgutil.iter_modules(commands.__path__) if not i.name.startswith("_"))


#: the command modules whose commands the group holds
_LOADED: set[str] = set()


def _load_commands(names) -> None:
    """Import the command modules ``names`` (once each) and add their commands."""
    for name in names:
        if name in _LOADED:
            continue
        mod = importlib.import_module(f"{commands.__name__}.{name}")
        _LOADED.add(name)
        for cmd in getattr(mod, "COMMANDS", ()):
            main.add_command(cmd)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
