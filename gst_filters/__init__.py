"""Garment style transfer as a pymeshlab-style filter suite.

The public API mirrors pymeshlab's::

    import pymeshlab, gst_filters
    ms = pymeshlab.MeshSet()
    ...
    out = gst_filters.apply_filter(ms, "compute_scalar_by_fold_curvature_per_vertex", garment=2)
    gst_filters.filter_list()
    gst_filters.print_filter_parameter_list("apply_garment_style_transfer")
    gst_filters.filter_parameter_values("apply_garment_style_transfer", ms)

Layer convention of our projects and batch jobs (the defaults of every mesh
parameter): 0 standard body, 1 target body, 2 standard garment, 3 re-draped
target garment (where there is one).
"""

from __future__ import annotations

from typing import Any

from gst_filters.errors import (
    BadDatasetError,
    BadFileError,
    BadMeshError,
    BadModelError,
    BadParameterError,
    BadProjectError,
    BadScriptError,
    DrapeFailedError,
    GSTError,
    UnknownFilterError,
)
from gst_filters.layers import read_layer
from gst_filters.numba_cache import ensure_cache_dir, prefer_openmp
from gst_filters.registry import (
    Absolute,
    Percentage,
    PercentParam,
    all_filters,
    get_filter,
    validate_params,
)

__version__ = "0.1.0"

ensure_cache_dir()  # before any kernel module imports numba
prefer_openmp()

__all__ = [
    "apply_filter",
    "filter_list",
    "print_filter_parameter_list",
    "filter_parameter_values",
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


def _resolve_lengths(desc, values: dict, ms) -> dict:
    """Turn Percentage values into absolute lengths on the reference layer
    (checked against the parameter's range, :func:`_check_length`)."""
    out = dict(values)
    for p in desc.params:
        if isinstance(p, PercentParam):
            v = out[p.name]
            if isinstance(v, Percentage):
                V, _ = read_layer(ms, out[p.reference], desc.name, p.reference, need_faces=False)
                diag = float(((V.max(0) - V.min(0)) ** 2).sum() ** 0.5)
                out[p.name] = v.value / 100.0 * diag
                _check_length(desc, p, v.value, out[p.reference], diag, out[p.name])
            else:
                out[p.name] = v.value
    return out


def _check_length(desc, p, percent: float, layer: int, diagonal: float, length: float) -> None:
    """BadParameterError where ``percent`` % of a layer's bounding-box
    diagonal is a length outside ``p``'s range, said in the terms the user
    gave it (``Clearance`` 500 %: 8.6 m, not a clearance)."""
    if (p.min is None or length >= p.min) and (p.max is None or length <= p.max):
        return
    valid = " and ".join(
        t for t in (None if p.min is None else f">= {p.min:g}", None if p.max is None else f"<= {p.max:g}") if t
    )
    raise BadParameterError(
        f"filter '{desc.name}': parameter '{p.name}' ({p.mlx_name}) = {percent:g}% of layer {layer}'s "
        f"bounding-box diagonal ({diagonal:.4g} m) is {length:.4g} m, out of range, valid: {valid} m"
    )


def apply_filter(ms, name: str, **params: Any) -> dict:
    """Apply filter ``name`` to MeshSet ``ms``; return its values as a dict.

    Raises
    ------
    UnknownFilterError
        ``name`` is not one of ours.
    BadParameterError
        a parameter is unknown (case matters), ill-typed or out of range.
    BadMeshError, BadModelError, ...
        the layers or files do not fit the filter.
    """
    desc = get_filter(name)
    values = validate_params(desc, params)
    values = _resolve_lengths(desc, values, ms)
    result = desc.func(ms, **values)
    return {} if result is None else result


def filter_list() -> list[str]:
    """Python names of all our filters, sorted."""
    return [d.name for d in all_filters()]


def print_filter_parameter_list(name: str) -> None:
    """Print a filter's description and parameters (as pymeshlab does)."""
    print(describe_filter(name))


def describe_filter(name: str) -> str:
    """The text that :func:`print_filter_parameter_list` prints."""
    d = get_filter(name)
    lines = [f"{d.name} ({d.display_name})", "", d.description, "", "Parameters:"]
    for p in d.params:
        lines.append(f"  {p.name} [{p.mlx_name}] : {p.describe_type()} = {p.to_json()['default']!r}")
        lines.append(f"      {p.description}")
    if not d.params:
        lines.append("  (none)")
    return "\n".join(lines)


def filter_parameter_values(name: str, ms=None) -> dict:
    """Default parameter values of filter ``name``.

    With a MeshSet, percentages are given as absolute lengths on the
    reference layer (as pymeshlab does for the current mesh).
    """
    desc = get_filter(name)
    values = validate_params(desc, {})
    if ms is None:
        return values
    out = dict(values)
    for p in desc.params:
        if isinstance(p, PercentParam) and isinstance(values[p.name], Percentage):
            ref = values[p.reference]
            if ms.mesh_id_exists(ref):
                out[p.name] = Absolute(_resolve_lengths(desc, values, ms)[p.name])
    return out
