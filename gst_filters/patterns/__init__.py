"""Sewing patterns: the JSON spec, the garment library, triangulation and
placement around a body (see docs/patterns.md).

The drape's entry points::

    from gst_filters.io.pattern_files import resolve_pattern
    from gst_filters.patterns import place_pattern
    pattern = resolve_pattern("tshirt_classic")        # or a spec .json path
    placed = place_pattern(pattern, body_V, body_F, edge_length_m=0.012)

On plain data, without files: ``library_pattern(name, sizing(frames))``
with ``frames`` the :func:`~gst_filters.patterns.frame.body_frame` of the
bodies to fit, or :func:`pattern_from_dict` of a spec.
"""

from __future__ import annotations

from gst_filters.patterns.frame import body_frame
from gst_filters.patterns.library import (
    STYLES,
    Style,
    garment_ease,
    library_pattern,
    make_pattern,
    sizing,
    style_names,
)
from gst_filters.patterns.panel_mesh import (
    PatternMesh,
    add_coarse_levels,
    edge_length_for_vertex_count,
    mesh_pattern,
)
from gst_filters.patterns.place import place_pattern
from gst_filters.patterns.spec import Pattern, pattern_from_dict, pattern_to_dict

__all__ = [
    "STYLES",
    "Style",
    "Pattern",
    "PatternMesh",
    "body_frame",
    "library_pattern",
    "make_pattern",
    "style_names",
    "sizing",
    "garment_ease",
    "mesh_pattern",
    "place_pattern",
    "edge_length_for_vertex_count",
    "add_coarse_levels",
    "pattern_from_dict",
    "pattern_to_dict",
]
