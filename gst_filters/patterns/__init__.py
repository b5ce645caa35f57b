"""Sewing patterns: the JSON spec, the garment library, triangulation and
placement around a body (see docs/patterns.md).

The drape's entry points::

    from gst_filters.patterns import resolve_pattern, place_pattern
    pattern = resolve_pattern("tshirt_classic")        # or a spec .json path
    placed = place_pattern(pattern, body_V, body_F, edge_length_m=0.012)
"""

from __future__ import annotations

import os

from gst_filters.errors import BadParameterError
from gst_filters.patterns.library import (
    STYLES,
    garment_ease,
    library_pattern,
    make_pattern,
    sample_sizing,
    style_names,
)
from gst_filters.patterns.place import (
    PatternMesh,
    add_coarse_levels,
    edge_length_for_vertex_count,
    mesh_pattern,
    place_pattern,
)
from gst_filters.patterns.spec import Pattern, load_pattern, pattern_from_dict, pattern_to_dict, save_pattern

__all__ = [
    "STYLES",
    "Pattern",
    "PatternMesh",
    "resolve_pattern",
    "library_pattern",
    "make_pattern",
    "style_names",
    "sample_sizing",
    "garment_ease",
    "mesh_pattern",
    "place_pattern",
    "edge_length_for_vertex_count",
    "add_coarse_levels",
    "load_pattern",
    "save_pattern",
    "pattern_from_dict",
    "pattern_to_dict",
]


def resolve_pattern(style_or_path) -> Pattern:
    """A library style name (``tshirt_classic``) or the path of a spec JSON."""
    s = os.fspath(style_or_path)
    if s in STYLES:
        return library_pattern(s)
    if s.lower().endswith(".json") or os.path.exists(s):
        return load_pattern(s)
    raise BadParameterError(
        f"unknown style {s!r}: not a library style ({', '.join(style_names())}) nor a .json spec"
    )
