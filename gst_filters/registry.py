"""Declarative filter descriptors, their parameter types, and the registry.

Every filter of the suite is declared once, in its own module under
``gst_filters/filters/``, with :func:`register_filter`.  The descriptor carries
everything the rest of the suite needs: the python name (pymeshlab's verb-first
snake_case), the MeshLab display name (always prefixed with
:data:`CATEGORY`), a description, and typed parameters with both their python
name and the CamelCase name a ``.mlx`` file carries.  ``apply_filter``, the
filter listings, the ``.mlx`` reader and writer and the reference docs are all
generated from it.

Parameter types mirror what a MeshLab ``.mlx`` file can carry:

============  =================  ==========================================
class         MeshLab Rich type  python value
============  =================  ==========================================
BoolParam     RichBool           bool
IntParam      RichInt            int
FloatParam    RichFloat          float
StringParam   RichString         str
EnumParam     RichEnum           str (one of ``values``) or its index
PercentParam  RichAbsPerc        float (absolute), pymeshlab.PureValue or
                                 pymeshlab.PercentageValue (of the bbox
                                 diagonal of the filter's reference layer)
MeshParam     RichMesh           int (layer index in the MeshSet)
OpenFileParam RichOpenFile       str path (must exist when applied)
SaveFileParam RichSaveFile       str path
ColorParam    RichColor          (r, g, b, a) ints in 0..255
============  =================  ==========================================

Nothing is clamped or dropped: a value outside a documented range, of the
wrong type, or a parameter name the filter does not have raises
:class:`~gst_filters.errors.BadParameterError`.
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from gst_filters.errors import BadParameterError, UnknownFilterError
from gst_filters.settings import public_settings

CATEGORY = "Garment Style Transfer"

__all__ = [
    "CATEGORY",
    "Param",
    "BoolParam",
    "IntParam",
    "FloatParam",
    "StringParam",
    "EnumParam",
    "PercentParam",
    "MeshParam",
    "OpenFileParam",
    "SaveFileParam",
    "ColorParam",
    "FilterDescriptor",
    "register_filter",
    "get_filter",
    "get_filter_by_display_name",
    "all_filters",
    "Percentage",
    "Absolute",
    "params_from_settings",
]


# --------------------------------------------------------------------------
# percentage / absolute values (pymeshlab's PercentageValue / PureValue)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Percentage:
    """A length given as a percentage of the reference layer's bbox diagonal."""

    value: float


@dataclass(frozen=True)
class Absolute:
    """A length given in absolute units (metres for our meshes)."""

    value: float


def _as_length(value: Any):
    """Map pymeshlab's PercentageValue/PureValue (or ours, or a number) to ours."""
    if isinstance(value, (Percentage, Absolute)):
        return value
    cls = type(value).__name__
    if cls == "PercentageValue":
        return Percentage(float(value.value()))
    if cls in ("PureValue", "AbsoluteValue"):
        return Absolute(float(value.value()))
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return Absolute(float(value))
    return None


# --------------------------------------------------------------------------
# parameter types
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Param:
    """Base parameter descriptor.

    Attributes
    ----------
    name : str
        python (keyword) name, snake_case.
    mlx_name : str
        name in a ``.mlx`` file, CamelCase.
    default : Any
        default value; it must validate.
    description : str
        one or more sentences for listings and docs.
    """

    name: str
    mlx_name: str
    default: Any
    description: str

    rich_type = "Rich?"
    type_name = "?"

    def _fail(self, filter_name: str, got: Any, expected: str) -> BadParameterError:
        return BadParameterError(
            f"filter '{filter_name}': parameter '{self.name}' ({self.mlx_name}) expects {expected}, got {got!r}"
        )

    def validate(self, value: Any, filter_name: str) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def describe_type(self) -> str:
        return self.type_name

    def to_json(self) -> dict:
        d = {
            "name": self.name,
            "mlx_name": self.mlx_name,
            "type": self.type_name,
            "rich_type": self.rich_type,
            "default": _jsonable(self.default),
            "description": self.description,
        }
        return d


def _jsonable(v: Any) -> Any:
    if isinstance(v, Percentage):
        return {"percentage": v.value}
    if isinstance(v, Absolute):
        return {"absolute": v.value}
    if isinstance(v, tuple):
        return list(v)
    return v


@dataclass(frozen=True)
class BoolParam(Param):
    rich_type = "RichBool"
    type_name = "bool"

    def validate(self, value, filter_name):
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        raise self._fail(filter_name, value, "a bool (True or False)")


@dataclass(frozen=True)
class IntParam(Param):
    min: int | None = None
    max: int | None = None
    rich_type = "RichInt"
    type_name = "int"

    def validate(self, value, filter_name):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise self._fail(filter_name, value, f"an int{_range_text(self.min, self.max)}")
        value = int(value)
        _check_range(self, value, filter_name)
        return value

    def describe_type(self):
        return "int" + _range_text(self.min, self.max)

    def to_json(self):
        d = super().to_json()
        d.update(min=self.min, max=self.max)
        return d


@dataclass(frozen=True)
class FloatParam(Param):
    min: float | None = None
    max: float | None = None
    rich_type = "RichFloat"
    type_name = "float"

    def validate(self, value, filter_name):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self._fail(filter_name, value, f"a float{_range_text(self.min, self.max)}")
        value = float(value)
        if not math.isfinite(value):
            raise self._fail(filter_name, value, "a finite float")
        _check_range(self, value, filter_name)
        return value

    def describe_type(self):
        return "float" + _range_text(self.min, self.max)

    def to_json(self):
        d = super().to_json()
        d.update(min=self.min, max=self.max)
        return d


@dataclass(frozen=True)
class StringParam(Param):
    rich_type = "RichString"
    type_name = "str"

    def validate(self, value, filter_name):
        if not isinstance(value, str):
            raise self._fail(filter_name, value, "a string")
        return value


@dataclass(frozen=True)
class EnumParam(Param):
    values: tuple[str, ...] = ()
    rich_type = "RichEnum"
    type_name = "enum"

    def validate(self, value, filter_name):
        valid = ", ".join(repr(v) for v in self.values)
        if isinstance(value, str):
            if value in self.values:
                return value
            raise self._fail(filter_name, value, f"one of {valid}")
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            if 0 <= int(value) < len(self.values):
                return self.values[int(value)]
            raise self._fail(filter_name, value, f"an index 0..{len(self.values) - 1} or one of {valid}")
        raise self._fail(filter_name, value, f"one of {valid}")

    def describe_type(self):
        return "enum {" + ", ".join(self.values) + "}"

    def to_json(self):
        d = super().to_json()
        d["values"] = list(self.values)
        return d


@dataclass(frozen=True)
class PercentParam(Param):
    """A length: absolute, or a percentage of the reference layer's bbox diagonal.

    ``reference`` names the :class:`MeshParam` of the same filter whose layer
    gives the bounding-box diagonal; the filter receives the absolute value.
    """

    reference: str = ""
    min: float | None = 0.0
    max: float | None = None
    rich_type = "RichAbsPerc"
    type_name = "abs_perc"

    def validate(self, value, filter_name):
        v = _as_length(value)
        if v is None:
            raise self._fail(
                filter_name,
                value,
                "a float (absolute), PureValue(x) or PercentageValue(x)",
            )
        if not math.isfinite(v.value):
            raise self._fail(filter_name, value, "a finite length")
        if isinstance(v, Percentage) and v.value < 0:
            raise self._fail(filter_name, value, "a percentage >= 0")
        if isinstance(v, Absolute):
            _check_range(self, v.value, filter_name)
        return v

    def describe_type(self):
        return f"abs_perc (absolute or % of bbox diagonal of '{self.reference}')"

    def to_json(self):
        d = super().to_json()
        d.update(reference=self.reference, min=self.min, max=self.max)
        return d


@dataclass(frozen=True)
class MeshParam(Param):
    rich_type = "RichMesh"
    type_name = "mesh"

    def validate(self, value, filter_name):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
            raise self._fail(filter_name, value, "a mesh layer index (int >= 0)")
        return int(value)


@dataclass(frozen=True)
class OpenFileParam(Param):
    """A path read by the filter; it must exist when the filter is applied.

    An empty default means "no file"; a filter that requires one says so.
    """

    extensions: tuple[str, ...] = ()
    rich_type = "RichOpenFile"
    type_name = "open_file"

    def validate(self, value, filter_name):
        if isinstance(value, os.PathLike):
            value = os.fspath(value)
        if not isinstance(value, str):
            raise self._fail(filter_name, value, "a file path (str)")
        if value and self.extensions and not value.lower().endswith(self.extensions):
            raise self._fail(filter_name, value, "a path ending in " + " or ".join(self.extensions))
        return value


@dataclass(frozen=True)
class SaveFileParam(OpenFileParam):
    rich_type = "RichSaveFile"
    type_name = "save_file"


@dataclass(frozen=True)
class ColorParam(Param):
    rich_type = "RichColor"
    type_name = "color"

    def validate(self, value, filter_name):
        try:
            vals = tuple(value)
        except TypeError:
            raise self._fail(filter_name, value, "an (r, g, b, a) tuple of ints 0..255") from None
        if len(vals) == 3:
            vals = vals + (255,)
        if len(vals) != 4 or not all(
            isinstance(c, numbers.Integral) and not isinstance(c, bool) and 0 <= c <= 255 for c in vals
        ):
            raise self._fail(filter_name, value, "an (r, g, b, a) tuple of ints 0..255")
        return tuple(int(c) for c in vals)


def _range_text(lo, hi) -> str:
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f" >= {lo}"
    if lo is None:
        return f" <= {hi}"
    return f" in [{lo}, {hi}]"


def _check_range(p: Param, value: float, filter_name: str) -> None:
    lo, hi = getattr(p, "min", None), getattr(p, "max", None)
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise BadParameterError(
            f"filter '{filter_name}': parameter '{p.name}' ({p.mlx_name}) = {value!r} "
            f"is out of range, valid:{_range_text(lo, hi)}"
        )


# --------------------------------------------------------------------------
# filter descriptors and the registry
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class FilterDescriptor:
    """One filter: names, description, parameters and implementation.

    ``func(ms, **params) -> dict`` receives validated parameters (percentages
    already resolved to absolute floats, enum values as strings) and returns
    JSON-serialisable values.
    """

    name: str
    display_name: str
    description: str
    params: tuple[Param, ...]
    func: Callable[..., dict] = field(repr=False, compare=False)
    module: str = ""

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise BadParameterError(self._unknown_param_text(name))

    def param_by_mlx_name(self, mlx_name: str) -> Param:
        for p in self.params:
            if p.mlx_name == mlx_name:
                return p
        raise BadParameterError(self._unknown_param_text(mlx_name, mlx=True))

    def _unknown_param_text(self, name: str, mlx: bool = False) -> str:
        names = [p.mlx_name if mlx else p.name for p in self.params]
        hint = ""
        for n in names:
            if n.lower() == name.lower():
                hint = f" (did you mean '{n}'? names are case-sensitive)"
        return f"filter '{self.name}' has no parameter '{name}'{hint}; valid: " + (
            ", ".join(names) if names else "(none)"
        )

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "display_name": self.display_name,
            "description": self.description,
            "params": [p.to_json() for p in self.params],
        }


_REGISTRY: dict[str, FilterDescriptor] = {}
_BY_DISPLAY: dict[str, FilterDescriptor] = {}


def register_filter(
    *,
    name: str,
    display_name: str,
    description: str,
    params: list[Param] | tuple[Param, ...] = (),
) -> Callable[[Callable[..., dict]], Callable[..., dict]]:
    """Decorator declaring a filter.

    The display name gets :data:`CATEGORY` as its prefix; defaults are
    validated at declaration time, so a bad default fails at import.
    """

    def deco(func: Callable[..., dict]) -> Callable[..., dict]:
        full_display = f"{CATEGORY}: {display_name}"
        if name in _REGISTRY:
            raise RuntimeError(f"filter '{name}' is declared twice")
        if full_display in _BY_DISPLAY:
            raise RuntimeError(f"display name '{full_display}' is declared twice")
        seen_py: set[str] = set()
        seen_mlx: set[str] = set()
        for p in params:
            if p.name in seen_py or p.mlx_name in seen_mlx:
                raise RuntimeError(f"filter '{name}': parameter '{p.name}' declared twice")
            seen_py.add(p.name)
            seen_mlx.add(p.mlx_name)
            p.validate(p.default, name)
            if isinstance(p, PercentParam) and p.reference not in {q.name for q in params if isinstance(q, MeshParam)}:
                raise RuntimeError(f"filter '{name}': '{p.name}' has no mesh reference")
        desc = FilterDescriptor(
            name=name,
            display_name=full_display,
            description=description,
            params=tuple(params),
            func=func,
            module=func.__module__,
        )
        _REGISTRY[name] = desc
        _BY_DISPLAY[full_display] = desc
        func.descriptor = desc  # type: ignore[attr-defined]
        return func

    return deco


def _ensure_loaded() -> None:
    from gst_filters import filters  # noqa: F401  (imports every filter module once)

    filters.load_all()


def get_filter(name: str) -> FilterDescriptor:
    """The descriptor of filter ``name``; raises UnknownFilterError."""
    _ensure_loaded()
    try:
        return _REGISTRY[name]
    except KeyError:
        close = [n for n in _REGISTRY if n.lower() == str(name).lower()]
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise UnknownFilterError(f"unknown filter '{name}'{hint}; valid: " + ", ".join(sorted(_REGISTRY))) from None


def get_filter_by_display_name(display_name: str) -> FilterDescriptor | None:
    """The descriptor with this MeshLab display name, or None."""
    _ensure_loaded()
    return _BY_DISPLAY.get(display_name)


def all_filters() -> list[FilterDescriptor]:
    """Every registered filter, sorted by python name."""
    _ensure_loaded()
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]


def validate_params(desc: FilterDescriptor, given: Mapping[str, Any]) -> dict[str, Any]:
    """Validate ``given`` keyword values against ``desc``; fill in defaults.

    Percentages are returned as :class:`Percentage` (resolved later, once the
    MeshSet is known).
    """
    out: dict[str, Any] = {}
    for key, value in given.items():
        p = desc.param(key)
        out[key] = p.validate(value, desc.name)
    for p in desc.params:
        if p.name not in out:
            out[p.name] = p.validate(p.default, desc.name)
    return out


# --------------------------------------------------------------------------
# filter parameters from a stage's parameter object
# --------------------------------------------------------------------------
def params_from_settings(cls: type, *, names: tuple[str, ...] | None = None) -> list[Param]:
    """The filter parameters of the public settings of ``cls`` (a
    :class:`gst_filters.settings.Settings` dataclass; ``names``: only these,
    in this order), with the setting's default, range and description: the
    descriptor and the parameter object cannot disagree.

    A ``bool`` setting becomes a :class:`BoolParam`, ``int`` an
    :class:`IntParam`, ``float`` a :class:`FloatParam` (a
    :class:`PercentParam` where the setting is a ``length`` of a mesh
    parameter), ``str`` with choices an :class:`EnumParam`.
    """
    rows = {f.name: (f, s, kind) for f, s, kind in public_settings(cls)}
    order = list(rows) if names is None else list(names)
    out: list[Param] = []
    for name in order:
        if name not in rows:
            raise RuntimeError(f"{cls.__name__} has no public setting '{name}'")
        f, s, kind = rows[name]
        lo = s.ge if s.ge is not None else s.gt
        common: dict[str, Any] = dict(name=f.name, mlx_name=s.mlx, default=f.default, description=s.description)
        if kind is bool:
            out.append(BoolParam(**common))
        elif kind is int:
            out.append(IntParam(**common, min=None if lo is None else int(lo), max=None if s.le is None else int(s.le)))
        elif kind is float and s.length:
            out.append(PercentParam(**common, reference=s.length, min=lo, max=s.le))
        elif kind is float:
            out.append(FloatParam(**common, min=lo, max=s.le))
        elif kind is str and s.choices:
            out.append(EnumParam(**common, values=s.choices))
        else:
            raise RuntimeError(f"{cls.__name__}.{name}: no filter parameter type for {kind!r}")
    return out
