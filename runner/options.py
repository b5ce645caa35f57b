"""Click options generated from a stage's parameter object.

A command that exposes a stage's public settings (those with an ``mlx`` name,
:mod:`gst_filters.settings`) decorates itself with :func:`settings_options`
and builds the object with :func:`settings_from_options`: the option names,
types, help texts and defaults come from the settings, so the command can
neither copy a default by hand nor disagree with the filter.
"""

from __future__ import annotations

import os
from typing import Any, Callable

import click

from gst_filters.errors import BadFileError, BadParameterError
from gst_filters.io.atomic import check_output_file
from gst_filters.settings import public_settings

__all__ = ["option_name", "settings_options", "settings_from_options", "check_output", "check_edge_length"]


def option_name(field_name: str) -> str:
    """``--field-anchor-length`` of ``field_anchor_length``."""
    return "--" + field_name.replace("_", "-")


def _help(description: str, default: Any, kind: type) -> str:
    shown = ("on" if default else "off") if kind is bool else default
    return f"{description} [default: {shown}]"


def settings_options(
    cls: type, *, names: tuple[str, ...] | None = None, flags: dict[str, tuple[str, str]] | None = None
) -> Callable:
    """Decorator: one option per public setting of ``cls`` (``names``: only
    these, in this order).  A bool setting is an on/off switch pair
    (``--x/--no-x``) unless ``flags`` maps it to a single flag that flips
    its default, with that flag's help
    (``{"resolve_collisions": ("--no-collisions", "Skip ...")}``).  Every
    option defaults to None: the setting's own default applies unless given."""
    rows = {f.name: (f, s, kind) for f, s, kind in public_settings(cls)}
    order = list(rows) if names is None else list(names)
    flags = flags or {}

    def deco(func: Callable) -> Callable:
        for name in reversed(order):
            f, s, kind = rows[name]
            text = _help(s.description, f.default, kind)
            if kind is bool and name in flags:
                flag, flag_help = flags[name]
                func = click.option(flag, name, flag_value=not f.default, default=None, help=flag_help)(func)
            elif kind is bool:
                opt = option_name(name)
                func = click.option(f"{opt}/--no-{opt[2:]}", name, default=None, help=text)(func)
            elif s.choices:
                func = click.option(
                    option_name(name), name, type=click.Choice(list(s.choices)), default=None, help=text
                )(func)
            else:
                func = click.option(option_name(name), name, type=kind, default=None, help=text)(func)
        return func

    return deco


def settings_from_options(cls: type, options: dict[str, Any], **fixed: Any) -> Any:
    """``cls`` built from the options of :func:`settings_options` that were
    given (the others keep the setting's default), plus ``fixed``; the
    options used are removed from ``options``."""
    names = {f.name for f, _, _ in public_settings(cls)}
    given = {k: options.pop(k) for k in list(options) if k in names}
    return cls(**{k: v for k, v in given.items() if v is not None}, **fixed)


def check_output(path, force: bool, inputs=()) -> str:
    """``path`` for a command's output file: never one of the command's
    ``inputs``, never a folder, in an existing folder
    (:func:`gst_filters.io.atomic.check_output_file`), and an existing file
    only with ``--force`` (the library checks again when it writes; this
    says how to go on)."""
    check_output_file(path, inputs=inputs, overwrite=True)
    if os.path.lexists(path) and not force:
        raise BadFileError(f"{path}: exists; use --force to replace it")
    return os.fspath(path)


#: the triangulation edge lengths (metres) a pattern is meshed at: below 1 mm
#: a garment has hundreds of millions of triangles, above 20 cm its panels
#: lose their outline
EDGE_LENGTH_RANGE = (0.001, 0.2)


def check_edge_length(edge_length: float) -> float:
    """``--edge-length`` in :data:`EDGE_LENGTH_RANGE` (metres)."""
    lo, hi = EDGE_LENGTH_RANGE
    if not lo <= edge_length <= hi:
        raise BadParameterError(f"--edge-length must be in [{lo:g}, {hi:g}] m, got {edge_length}")
    return edge_length
