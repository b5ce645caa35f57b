"""The package's one exception hierarchy.

Every error a user can cause derives from :class:`GSTError`; the CLI turns it
into a single line on stderr and exit code 2.  Anything else escaping a
command is an internal failure (exit code 1).  :func:`one_line` makes any
message one line (pymeshlab's and the OS's embed newlines).
"""

from __future__ import annotations

__all__ = [
    "GSTError",
    "BadMeshError",
    "BadParameterError",
    "UnknownFilterError",
    "BadScriptError",
    "BadProjectError",
    "BadModelError",
    "BadDatasetError",
    "BadFileError",
    "DrapeFailedError",
    "one_line",
]


def one_line(text: str) -> str:
    """``text`` on one line: its lines stripped, blank ones dropped, joined by ``"; "``.

    pymeshlab's load errors run over five lines (the file, the loader, the
    details); a terminal and a batch report get them as one.
    """
    return "; ".join(part.strip() for part in str(text).splitlines() if part.strip())


class GSTError(Exception):
    """Base class of every error the package raises on bad input."""


class BadMeshError(GSTError):
    """A mesh is empty, non-finite, degenerate or of the wrong topology."""


class BadParameterError(GSTError):
    """A filter parameter is unknown, ill-typed or out of range."""


class UnknownFilterError(GSTError):
    """A filter name is not in the registry (or the built-in table)."""


class BadScriptError(GSTError):
    """A .mlx filter script cannot be read or names something invalid."""


class BadProjectError(GSTError):
    """A .mlp project cannot be read or names something invalid."""


class BadModelError(GSTError):
    """A deformation-model file is unreadable or does not fit its inputs."""


class BadDatasetError(GSTError):
    """A dataset folder does not follow the documented layout."""


class BadFileError(GSTError):
    """An input or output file cannot be read or written."""


class DrapeFailedError(GSTError):
    """A cloth drape did not settle or failed a quality gate."""
