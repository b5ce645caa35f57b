"""MeshLab built-in filters in scripts: the display-name table and binding.

pymeshlab has no display-name -> python-name table; ours is generated for the
pinned pymeshlab by ``python scripts/make_builtin_table.py`` and
committed as ``runner/data/pymeshlab_filters.json``.  A built-in is
*supported* when the table maps its display name to a python name (entries
``applied``: parameters, MeshLab names, Rich types and defaults measured by
running the filter; ``inferred``: the filter could not run on the generator's
test mesh, its parameters come from pymeshlab's own listing).

Binding is strict where pymeshlab is lax: an unknown parameter (wrong case
included), a Rich type that differs from the filter's, or an enum whose
values differ is an error; only the parameters the script states are passed
to ``apply_filter``, converted to pymeshlab's python types.

:func:`builtin_default_filter` gives a built-in's script form with its
defaults (``gst script export``).
"""

from __future__ import annotations

import difflib
import functools
import json
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import pymeshlab

from gst_filters.errors import BadScriptError, UnknownFilterError
from gst_filters.registry import all_filters
from runner.mlx import RICH_TYPES, AbsPerc, DynamicFloat, EnumValue, ScriptFilter, ScriptParam, rich_value

__all__ = [
    "TABLE_PATH",
    "BuiltinFilter",
    "builtin_table",
    "find_builtin",
    "supported_builtins",
    "builtin_params",
    "builtin_default_filter",
    "unknown_filter_error",
]

TABLE_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "pymeshlab_filters.json")


@dataclass(frozen=True)
class BuiltinParam:
    mlx_name: str | None
    python_name: str
    rich_type: str | None
    python_type: str | None
    default: dict
    """the Rich attributes measured on the generator's test mesh (value, enum values, ...)"""
    description: str
    python_default: str | None = None
    """pymeshlab's listed default (``print_filter_parameter_list``, on its 1x1x1 cube)"""


@dataclass(frozen=True)
class BuiltinFilter:
    python_name: str
    display_name: str
    aliases: tuple[str, ...]
    source: str
    params: tuple[BuiltinParam, ...]

    def to_json(self) -> dict:
        return {
            "name": self.python_name,
            "display_name": self.display_name,
            "kind": "pymeshlab",
            "source": self.source,
            "params": [
                {
                    "name": p.python_name,
                    "mlx_name": p.mlx_name,
                    "rich_type": p.rich_type,
                    "python_type": p.python_type,
                    "default": p.python_default,
                    "mlx_attributes": p.default,
                    "description": p.description,
                }
                for p in self.params
            ],
        }


@functools.lru_cache(maxsize=1)
def builtin_table() -> dict[str, BuiltinFilter]:
    """Display name (and alias) -> supported built-in."""
    with open(TABLE_PATH, encoding="utf-8") as f:
        data = json.load(f)
    out: dict[str, BuiltinFilter] = {}
    for r in data["filters"]:
        if r.get("source") not in ("applied", "inferred") or not r.get("display_name"):
            continue
        pydef = {q["name"]: q.get("python_default") for q in r.get("python_params", [])}
        params = []
        for p in r.get("params", []):
            py = p.get("python_name") or (p.get("mlx_name") or "").lower()
            params.append(
                BuiltinParam(
                    p.get("mlx_name"),
                    py,
                    p.get("rich_type"),
                    p.get("python_type"),
                    p.get("attributes", {}),
                    p.get("description", ""),
                    pydef.get(py),
                )
            )
        bf = BuiltinFilter(
            r["python_name"], r["display_name"], tuple(r.get("display_aliases", ())), r["source"], tuple(params)
        )
        for name in (bf.display_name,) + bf.aliases:
            out[name] = bf
    return out


def supported_builtins() -> list[BuiltinFilter]:
    """Every supported built-in once, sorted by python name."""
    seen = {b.python_name: b for b in builtin_table().values()}
    return [seen[k] for k in sorted(seen)]


def find_builtin(display_name: str) -> BuiltinFilter | None:
    return builtin_table().get(display_name)


def unknown_filter_error(where: str, name: str) -> UnknownFilterError:
    """The error for a filter that is neither ours nor a supported built-in."""
    ours = [d.display_name for d in all_filters()]
    known = ours + list(builtin_table())
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.6)
    hint = (" (did you mean " + ", ".join(repr(c) for c in close) + "?)") if close else ""
    return UnknownFilterError(
        f"{where}: unknown filter '{name}'{hint}; supported: our {len(ours)} filters and "
        f"{len(supported_builtins())} pymeshlab built-ins, listed by `gst filters`"
    )


_COMPATIBLE = {
    # inferred entries know only the python type: these Rich types fit it
    "int": {"RichInt", "RichMesh"},
    "float": {"RichFloat", "RichDynamicFloat"},
    "str": {"RichString", "RichEnum", "RichOpenFile", "RichSaveFile"},
}


def _convert(prm: ScriptParam, bp: BuiltinParam, base_dir: str | None) -> Any:
    v = prm.value
    t = prm.rich_type
    if t == "RichEnum":
        assert isinstance(v, EnumValue)
        want = [
            bp.default[k] for k in sorted((k for k in bp.default if k.startswith("enum_val")), key=lambda s: int(s[8:]))
        ]
        if want and list(v.values) != want:
            raise ValueError(
                "enum values "
                + ", ".join(repr(x) for x in v.values)
                + " differ from the filter's "
                + ", ".join(repr(x) for x in want)
            )
        return v.name
    if t == "RichAbsPerc":
        assert isinstance(v, AbsPerc)
        if v.absolute:
            return pymeshlab.PureValue(v.value)
        if not 0.0 <= v.percentage <= 100.0:
            # pymeshlab's PercentageValue takes 0..100 % (InvalidPercentageException)
            raise ValueError(
                f"value={v.value!r} is {v.percentage:g}% of [min, max] = [{v.min!r}, {v.max!r}]; "
                "a built-in filter's length is 0..100% of that range"
            )
        return pymeshlab.PercentageValue(v.percentage)
    if t == "RichDynamicFloat":
        assert isinstance(v, DynamicFloat)
        return float(v.value)
    if t == "RichColor":
        return pymeshlab.Color(*[int(c) for c in v])
    if t == "RichMatrix44f":
        return np.array(v, dtype=np.float64).reshape(4, 4)
    if t in ("RichPosition", "RichDirection", "RichPoint3f"):
        return np.array(v, dtype=np.float64)
    if t in ("RichOpenFile", "RichSaveFile"):
        if v and base_dir and not os.path.isabs(v):
            return os.path.join(base_dir, v)
        return v
    return v


def builtin_params(
    bf: BuiltinFilter, sf: ScriptFilter, script_path: str, base_dir: str | None = None
) -> dict[str, Any]:
    """pymeshlab keyword values for the parameters the script states."""
    out: dict[str, Any] = {}
    by_mlx = {p.mlx_name: p for p in bf.params if p.mlx_name}
    for prm in sf.params:
        loc = f"{script_path}:{prm.line}: filter '{sf.name}': parameter '{prm.name}'"
        bp = by_mlx.get(prm.name)
        if bp is None:
            names = list(by_mlx)
            hint = next(
                (f" (did you mean '{n}'? names are case-sensitive)" for n in names if n.lower() == prm.name.lower()), ""
            )
            raise BadScriptError(f"{loc}: unknown parameter{hint}; valid: " + (", ".join(names) or "(none)"))
        if bf.source == "applied":
            ok = prm.rich_type == bp.rich_type or {prm.rich_type, bp.rich_type} <= {"RichPosition", "RichPoint3f"}
        else:
            ok = prm.rich_type == bp.rich_type or prm.rich_type in _COMPATIBLE.get(bp.python_type or "", ())
        if not ok:
            raise BadScriptError(f"{loc}: type {prm.rich_type}, expected {bp.rich_type}")
        try:
            out[bp.python_name] = _convert(prm, bp, base_dir)
        except ValueError as exc:
            raise BadScriptError(f"{loc}: {exc}") from None
    return out


def _python_default(p: BuiltinParam, value: Any, diagonal: float | None = None) -> Any:
    """The default pymeshlab lists (computed on its 1x1x1 cube, not on the
    generator's test mesh, whose selection and size leak into some values)."""
    d = p.python_default
    if d is None:
        return value
    try:
        if p.rich_type == "RichBool" and d in ("True", "False"):
            return d == "True"
        if p.rich_type in ("RichInt", "RichMesh"):
            return int(d)
        if p.rich_type == "RichFloat":
            return float(d) if math.isfinite(float(d)) else value
        if p.rich_type == "RichEnum" and isinstance(value, EnumValue):
            name = d.strip("'")
            return EnumValue(value.values.index(name), value.values) if name in value.values else value
        if p.rich_type == "RichAbsPerc" and d.endswith("%"):
            pct = float(d[:-1])
            if not math.isfinite(pct):
                return value
            if diagonal:
                return AbsPerc(pct / 100.0 * diagonal, 0.0, diagonal)
            return AbsPerc(pct, 0.0, 100.0)
        if p.rich_type == "RichString" and len(d) >= 2 and d[0] == d[-1] == "'":
            return d[1:-1]
    except ValueError:
        return value
    return value


def builtin_default_filter(bf: BuiltinFilter, diagonal: float | None = None) -> ScriptFilter:
    """A built-in's script form with every parameter at its default (from the
    table); lengths as percentages, or absolute on a mesh of bounding-box
    diagonal ``diagonal``."""
    sf = ScriptFilter(bf.display_name)
    for p in bf.params:
        if not p.mlx_name or p.rich_type not in RICH_TYPES or not p.default:
            continue  # inferred entries without a known MeshLab form: left to pymeshlab's default
        try:
            value = rich_value(p.rich_type, p.default)
        except ValueError:
            continue
        if isinstance(value, AbsPerc):
            pct = value.percentage
            value = AbsPerc(pct / 100.0 * diagonal, 0.0, diagonal) if diagonal else AbsPerc(pct, 0.0, 100.0)
        value = _python_default(p, value, diagonal)
        sf.params.append(
            ScriptParam(p.mlx_name, p.rich_type, value, {"description": p.description} if p.description else {})
        )
    return sf
