"""Patterns as inputs and outputs: spec files, and the library sized for
the sample bodies.

* :func:`load_pattern` / :func:`save_pattern` read and write a pattern
  spec (``.json``, docs/patterns.md);
* :func:`sample_sizing` is the library's :func:`~gst_filters.patterns.sizing`
  of the three baked sample bodies (their body frames read once a process),
  :func:`sample_pattern` a library style drafted for it;
* :func:`resolve_pattern` turns what a user names (a library style or the
  path of a spec) into a :class:`~gst_filters.patterns.spec.Pattern`.
"""

from __future__ import annotations

import json
import os
from functools import lru_cache

from gst_filters.errors import BadFileError, BadParameterError
from gst_filters.io.atomic import write_text
from gst_filters.io.bodies import SAMPLE_BODIES, load_body
from gst_filters.patterns.frame import body_frame
from gst_filters.patterns.library import STYLES, library_pattern, sizing, style_names
from gst_filters.patterns.spec import Pattern, pattern_from_dict, pattern_to_dict

__all__ = ["load_pattern", "save_pattern", "sample_frames", "sample_sizing", "sample_pattern", "resolve_pattern"]


def load_pattern(path) -> Pattern:
    """Read and validate a pattern spec file.

    Raises
    ------
    BadFileError
        the file is missing or unreadable.
    BadParameterError
        not JSON, or not a valid spec (the error names the file and the
        JSON path of the bad field).
    """
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as fh:
            d = json.load(fh)
    except FileNotFoundError:
        raise BadFileError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BadFileError(f"{path}: cannot read ({exc})") from None
    except json.JSONDecodeError as exc:
        raise BadParameterError(f"{path}: not valid JSON ({exc})") from None
    return pattern_from_dict(d, source=os.path.basename(path))


def save_pattern(p: Pattern, path, *, overwrite: bool = False) -> None:
    """Write the spec of ``p`` as JSON (keys sorted, one-space indent), atomically.

    Raises
    ------
    BadFileError
        ``path`` exists and ``overwrite`` is False, or its folder does not exist.
    """
    text = json.dumps(pattern_to_dict(p), indent=1, sort_keys=True) + "\n"
    write_text(path, text, overwrite=overwrite)


@lru_cache(maxsize=1)
def sample_frames() -> dict:
    """:func:`~gst_filters.patterns.frame.body_frame` of each sample body
    (name -> frame, cm), computed once a process."""
    return {n: body_frame(*load_body(n), what=n) for n in SAMPLE_BODIES}


def sample_sizing() -> dict:
    """The library's :func:`~gst_filters.patterns.sizing` of the three
    sample bodies (a new dict each call; the frames are cached)."""
    return sizing(sample_frames())


def sample_pattern(name: str) -> Pattern:
    """The library style ``name`` drafted for the sample bodies."""
    return library_pattern(name, sample_sizing())


def resolve_pattern(style_or_path) -> Pattern:
    """A library style name (``tshirt_classic``, drafted for the sample
    bodies) or the path of a spec JSON.

    Raises
    ------
    BadParameterError
        neither a library style nor a spec file (or a bad spec).
    BadFileError
        a spec file that cannot be read.
    """
    s = os.fspath(style_or_path)
    if s in STYLES:
        return sample_pattern(s)
    if s.lower().endswith(".json") or os.path.exists(s):
        return load_pattern(s)
    raise BadParameterError(f"unknown style {s!r}: not a library style ({', '.join(style_names())}) nor a .json spec")
