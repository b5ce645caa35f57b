"""The package's one exception hierarchy.

Every error a user can cause derives from :class:`GSTError`; the CLI turns it
into a single line on stderr and exit code 2.  Anything else escaping a
command is an internal failure (exit code 1).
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
]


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
