"""MeshLab filter scripts (``.mlx``): read, write, and bind to filters.

The format is the one MeshLab and pymeshlab's ``save_filter_script`` write::

    <!DOCTYPE FilterScript>
    <FilterScript>
     <filter name="DISPLAY NAME">
      <Param name="MeshLabName" type="RichInt" value="3" description=... tooltip=.../>
     </filter>
    </FilterScript>

Rich types and the attributes each one needs (attribute order never matters;
other attributes, e.g. ``description``, ``tooltip``, ``isxmlparam``, are kept
as they are):

=================  =============================================  =======================
Rich type          attributes                                     python value
=================  =============================================  =======================
RichBool           value ``true`` / ``false``                     bool
RichInt            value                                          int
RichFloat          value                                          float
RichString         value                                          str
RichEnum           value (index), enum_cardinality, enum_val0..   :class:`EnumValue`
RichAbsPerc        value, min, max                                :class:`AbsPerc`
RichDynamicFloat   value, min, max                                :class:`DynamicFloat`
RichColor          r, g, b, a (0..255)                            (r, g, b, a) ints
RichMatrix44f      val0 .. val15 (row-major)                      16 floats
RichPosition       x, y, z                                        (x, y, z) floats
RichDirection      x, y, z                                        (x, y, z) floats
RichPoint3f        x, y, z (MeshLab 2020's name of RichPosition)  (x, y, z) floats
RichMesh           value (layer index)                            int
RichOpenFile       value (path)                                   str
RichSaveFile       value (path)                                   str
=================  =============================================  =======================

Lengths (RichAbsPerc) follow pymeshlab: the value is read as the percentage
``(value - min) / (max - min)`` (MeshLab writes ``min=0 max=<bbox diagonal>``), and that
percentage is applied to the bounding-box diagonal of the filter's reference
layer, so a script saved on one mesh rescales on another exactly as
pymeshlab's ``apply_filter_script`` does (and on the mesh it was saved on,
it is the absolute value MeshLab shows).  Our writer writes a percentage
``p`` as ``value=p min=0 max=100``, or, given the diagonal ``D`` of the mesh
the script is meant for, as MeshLab does: ``value=p/100*D min=0 max=D``.  An
absolute length without a diagonal carries the extra attribute
``absolute="true"`` (read by ``gst``, which then does not rescale it;
MeshLab and pymeshlab ignore unknown attributes).

Every problem is a :class:`~gst_filters.errors.BadScriptError` whose message
starts with ``FILE:LINE:`` and names the filter and the parameter.
"""

from __future__ import annotations

import math
import os
import re
import xml.parsers.expat
from dataclasses import dataclass, field
from typing import Any
from xml.sax.saxutils import quoteattr

from gst_filters.errors import BadParameterError, BadScriptError
from gst_filters.io.atomic import write_text
from gst_filters.registry import (
    Absolute,
    BoolParam,
    ColorParam,
    EnumParam,
    FilterDescriptor,
    FloatParam,
    IntParam,
    MeshParam,
    OpenFileParam,
    Param,
    Percentage,
    PercentParam,
    SaveFileParam,
    StringParam,
    validate_params,
)

__all__ = [
    "RICH_TYPES",
    "EnumValue",
    "AbsPerc",
    "DynamicFloat",
    "ScriptParam",
    "ScriptFilter",
    "FilterScript",
    "read_script",
    "parse_script",
    "rich_value",
    "script_text",
    "write_script",
    "filter_to_mlx",
    "mlx_to_params",
    "param_to_mlx",
]


# --------------------------------------------------------------------------
# values
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class EnumValue:
    """A RichEnum: the chosen index and every value's name."""

    index: int
    values: tuple[str, ...]

    @property
    def name(self) -> str:
        return self.values[self.index]


@dataclass(frozen=True)
class AbsPerc:
    """A RichAbsPerc: ``value`` and the slider range ``[min, max]``
    (``absolute``: our extension, the value is a length, not rescaled)."""

    value: float
    min: float
    max: float
    absolute: bool = False

    @property
    def percentage(self) -> float:
        """``(value - min) / (max - min)`` in percent: pymeshlab's reading
        (measured: value 0.5 in [-1, 1] loads as 75%)."""
        if self.min == 0.0 and self.max == 100.0:
            return self.value  # exact (100 * v / 100 is not always v in floating point)
        return 100.0 * (self.value - self.min) / (self.max - self.min)


@dataclass(frozen=True)
class DynamicFloat:
    """A RichDynamicFloat: ``value`` within ``[min, max]``."""

    value: float
    min: float
    max: float


@dataclass
class ScriptParam:
    """One ``<Param>``: MeshLab name, Rich type, typed value, other attributes."""

    name: str
    rich_type: str
    value: Any
    extra: dict[str, str] = field(default_factory=dict)
    line: int = 0


@dataclass
class ScriptFilter:
    """One ``<filter name=...>`` with its parameters in file order."""

    name: str
    params: list[ScriptParam] = field(default_factory=list)
    line: int = 0

    def param(self, name: str) -> ScriptParam | None:
        for p in self.params:
            if p.name == name:
                return p
        return None


@dataclass
class FilterScript:
    """A whole ``.mlx`` file."""

    filters: list[ScriptFilter] = field(default_factory=list)
    path: str = "<script>"


# --------------------------------------------------------------------------
# Rich types: attribute <-> value
# --------------------------------------------------------------------------
class _Fail(Exception):
    """A problem with one <Param>; turned into a located BadScriptError."""


def _need(a: dict, key: str) -> str:
    if key not in a:
        raise _Fail(f"missing attribute '{key}'")
    return a.pop(key)


def _float(a: dict, key: str) -> float:
    s = _need(a, key)
    try:
        v = float(s)
    except ValueError:
        raise _Fail(f"attribute {key}={s!r} is not a number") from None
    if not math.isfinite(v):
        raise _Fail(f"attribute {key}={s!r} is not finite")
    return v


_INT = re.compile(r"^\s*[+-]?\d+\s*$")
#: MeshLab's integers (RichInt, RichMesh, RichEnum, RichColor) are C++ ints
_INT_RANGE = (-(2**31), 2**31 - 1)


def _int(a: dict, key: str) -> int:
    s = _need(a, key)
    if not _INT.match(s):
        raise _Fail(f"attribute {key}={s!r} is not an integer")
    v = int(s) if len(s.strip()) <= 20 else None  # (int() refuses more than 4300 digits)
    if v is None or not _INT_RANGE[0] <= v <= _INT_RANGE[1]:
        raise _Fail(f"attribute {key}={s!r} is outside MeshLab's integer range {_INT_RANGE[0]}..{_INT_RANGE[1]}")
    return v


def _parse_bool(a):
    s = _need(a, "value")
    if s.lower() not in ("true", "false"):
        raise _Fail(f"attribute value={s!r} is not 'true' or 'false'")
    return s.lower() == "true"


def _parse_enum(a):
    if "enum_cardinality" not in a:
        raise _Fail("incomplete RichEnum: missing attribute 'enum_cardinality'")
    n = _int(a, "enum_cardinality")
    if n < 1:
        raise _Fail(f"incomplete RichEnum: enum_cardinality={n}")
    names = []
    for i in range(n):
        if f"enum_val{i}" not in a:
            raise _Fail(f"incomplete RichEnum: missing attribute 'enum_val{i}' (enum_cardinality={n})")
        names.append(a.pop(f"enum_val{i}"))
    extra = sorted(k for k in a if re.fullmatch(r"enum_val\d+", k))
    if extra:
        raise _Fail(f"RichEnum attribute '{extra[0]}' is beyond enum_cardinality={n}")
    idx = _int(a, "value")
    if not 0 <= idx < n:
        raise _Fail(f"RichEnum value={idx} is not an index 0..{n - 1}")
    return EnumValue(idx, tuple(names))


def _range3(a, cls):
    v, lo, hi = _float(a, "value"), _float(a, "min"), _float(a, "max")
    if not hi > lo:
        raise _Fail(
            f"{'RichDynamicFloat' if cls is DynamicFloat else 'RichAbsPerc'} needs max > min, got min={lo!r} max={hi!r}"
        )
    # RichAbsPerc: min/max are the slider's range; the value may lie beyond it
    # (a percentage over 100); a RichDynamicFloat must lie within its range.
    if cls is DynamicFloat and not lo <= v <= hi:
        raise _Fail(f"value={v!r} is outside [min, max] = [{lo!r}, {hi!r}]")
    return v, lo, hi


def _parse_absperc(a):
    v, lo, hi = _range3(a, AbsPerc)
    absolute = False
    if "absolute" in a:
        s = a.pop("absolute")
        if s not in ("true", "false"):
            raise _Fail(f"attribute absolute={s!r} is not 'true' or 'false'")
        absolute = s == "true"
    return AbsPerc(v, lo, hi, absolute)


def _parse_dynfloat(a):
    v, lo, hi = _range3(a, DynamicFloat)
    return DynamicFloat(v, lo, hi)


def _parse_color(a):
    out = []
    for k in "rgba":
        c = _int(a, k)
        if not 0 <= c <= 255:
            raise _Fail(f"colour component {k}={c} is not in 0..255")
        out.append(c)
    return tuple(out)


def _parse_mesh(a):
    v = _int(a, "value")
    if v < 0:
        raise _Fail(f"RichMesh value={v} is not a layer index >= 0")
    return v


_PARSERS = {
    "RichBool": _parse_bool,
    "RichInt": lambda a: _int(a, "value"),
    "RichFloat": lambda a: _float(a, "value"),
    "RichString": lambda a: _need(a, "value"),
    "RichEnum": _parse_enum,
    "RichAbsPerc": _parse_absperc,
    "RichDynamicFloat": _parse_dynfloat,
    "RichColor": _parse_color,
    "RichMatrix44f": lambda a: tuple(_float(a, f"val{i}") for i in range(16)),
    "RichPosition": lambda a: tuple(_float(a, k) for k in "xyz"),
    "RichDirection": lambda a: tuple(_float(a, k) for k in "xyz"),
    "RichPoint3f": lambda a: tuple(_float(a, k) for k in "xyz"),
    "RichMesh": _parse_mesh,
    "RichOpenFile": lambda a: _need(a, "value"),
    "RichSaveFile": lambda a: _need(a, "value"),
}

#: every Rich type the reader and writer know
RICH_TYPES = tuple(_PARSERS)


def rich_value(rich_type: str, attributes: dict[str, str]):
    """The typed value of a Rich parameter from its attributes (as in a
    ``<Param>``, without name and type); raises ValueError."""
    if rich_type not in _PARSERS:
        raise ValueError(f"unknown type '{rich_type}'")
    try:
        return _PARSERS[rich_type](dict(attributes))
    except _Fail as exc:
        raise ValueError(str(exc)) from None


def _fmt_float(v: float) -> str:
    v = float(v)
    if v == int(v) and abs(v) < 1e15:
        return str(int(v))
    return repr(v)


def _value_attrs(rich_type: str, value: Any) -> dict[str, str]:
    """The value attributes of a Rich type (inverse of the parsers)."""
    t = rich_type
    if t == "RichBool":
        return {"value": "true" if value else "false"}
    if t in ("RichInt", "RichMesh"):
        return {"value": str(int(value))}
    if t == "RichFloat":
        return {"value": _fmt_float(value)}
    if t in ("RichString", "RichOpenFile", "RichSaveFile"):
        return {"value": str(value)}
    if t == "RichEnum":
        d = {"value": str(value.index), "enum_cardinality": str(len(value.values))}
        d.update({f"enum_val{i}": v for i, v in enumerate(value.values)})
        return d
    if t in ("RichAbsPerc", "RichDynamicFloat"):
        d = {"value": _fmt_float(value.value), "min": _fmt_float(value.min), "max": _fmt_float(value.max)}
        if t == "RichAbsPerc" and value.absolute:
            d["absolute"] = "true"
        return d
    if t == "RichColor":
        return dict(zip("rgba", (str(int(c)) for c in value)))
    if t == "RichMatrix44f":
        return {f"val{i}": _fmt_float(v) for i, v in enumerate(value)}
    if t in ("RichPosition", "RichDirection", "RichPoint3f"):
        return dict(zip("xyz", (_fmt_float(v) for v in value)))
    raise ValueError(f"unknown Rich type {t!r}")


# --------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------
def read_script(path) -> FilterScript:
    """Parse the ``.mlx`` file ``path``; raise BadScriptError on any problem."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise BadScriptError(f"{path}: cannot read script ({exc.strerror or exc})") from None
    return parse_script(data, path)


class _ScriptReader:
    """The expat handlers of :func:`parse_script`, one element at a time:
    ``<FilterScript>`` (depth 0), ``<filter>`` (1), ``<Param>`` (2)."""

    def __init__(self, path: str):
        self.path = path
        self.script = FilterScript(path=path)
        self.stack: list[str] = []
        self.doctype: str | None = None
        self.root = False
        self.parser = xml.parsers.expat.ParserCreate()
        self.parser.StartDoctypeDeclHandler = self.on_doctype
        self.parser.EntityDeclHandler = self.on_entity
        self.parser.StartElementHandler = self.on_start
        self.parser.EndElementHandler = self.on_end
        self.parser.CharacterDataHandler = self.on_text

    def where(self, line: int | None = None) -> str:
        return f"{self.path}:{line if line is not None else self.parser.CurrentLineNumber}"

    def on_doctype(self, name, *_):
        self.doctype = name

    def on_entity(self, name, *_):
        # an entity expands (a "billion laughs" to gigabytes) or reads
        # another file (an external entity); MeshLab's scripts declare none
        raise BadScriptError(f"{self.where()}: declares the XML entity '{name}'; a filter script declares none")

    def on_start(self, tag, attrs):
        line = self.parser.CurrentLineNumber
        depth = len(self.stack)
        self.stack.append(tag)
        if depth == 0:
            if tag != "FilterScript":
                raise BadScriptError(f"{self.where(line)}: root element is <{tag}>, expected <FilterScript>")
            self.root = True
        elif depth == 1:
            self._start_filter(tag, attrs, line)
        elif depth == 2 and tag == "Param":
            self._start_param(attrs, line)
        else:
            raise BadScriptError(
                f"{self.where(line)}: filter '{self.script.filters[-1].name}': unexpected element <{tag}>"
            )

    def _start_filter(self, tag, attrs, line):
        if tag == "xmlfilter":
            raise BadScriptError(
                f"{self.where(line)}: <xmlfilter> elements (MeshLab's old XML plugin filters) "
                "are not supported; use <filter>"
            )
        if tag != "filter":
            raise BadScriptError(f"{self.where(line)}: unexpected element <{tag}> in <FilterScript>")
        if "name" not in attrs or not attrs["name"].strip():
            raise BadScriptError(f"{self.where(line)}: <filter> without a name")
        self.script.filters.append(ScriptFilter(attrs["name"], [], line))

    def _start_param(self, attrs, line):
        flt = self.script.filters[-1]
        a = dict(attrs)
        name = a.pop("name", None)
        if not name:
            raise BadScriptError(f"{self.where(line)}: filter '{flt.name}': <Param> without a name")
        loc = f"{self.where(line)}: filter '{flt.name}': parameter '{name}'"
        if flt.param(name) is not None:
            raise BadScriptError(f"{loc}: given twice")
        rt = a.pop("type", None)
        if rt is None:
            raise BadScriptError(f"{loc}: missing attribute 'type'")
        if rt not in _PARSERS:
            raise BadScriptError(f"{loc}: unknown type '{rt}'; known: " + ", ".join(RICH_TYPES))
        try:
            value = _PARSERS[rt](a)
        except _Fail as exc:
            raise BadScriptError(f"{loc}: {exc}") from None
        flt.params.append(ScriptParam(name, rt, value, dict(sorted(a.items())), line))

    def on_end(self, tag):
        self.stack.pop()

    def on_text(self, text):
        if text.strip():
            raise BadScriptError(f"{self.where()}: unexpected text {text.strip()[:40]!r}")


def parse_script(data: bytes | str, path: str = "<script>") -> FilterScript:
    """Parse ``.mlx`` text; ``path`` is used in messages.

    Raises
    ------
    BadScriptError
        not well-formed XML, an XML entity declaration, an unexpected
        element or text, or a ``<Param>`` whose attributes do not fit its
        Rich type; the message starts with ``FILE:LINE:``.
    """
    if isinstance(data, str):
        data = data.encode("utf-8")
    reader = _ScriptReader(path)
    try:
        reader.parser.Parse(data, True)
    except xml.parsers.expat.ExpatError as exc:
        raise BadScriptError(
            f"{path}:{exc.lineno}: not well-formed XML ({xml.parsers.expat.ErrorString(exc.code)})"
        ) from None
    if not reader.root:
        raise BadScriptError(f"{path}:1: no <FilterScript> element")
    if reader.doctype not in (None, "FilterScript"):
        raise BadScriptError(f"{path}:1: DOCTYPE is {reader.doctype}, expected FilterScript")
    return reader.script


# --------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------
def script_text(script: FilterScript) -> str:
    """The ``.mlx`` text of ``script`` (fixed attribute order, so deterministic)."""
    lines = ["<!DOCTYPE FilterScript>", "<FilterScript>"]
    for f in script.filters:
        if not f.params:
            lines.append(f" <filter name={quoteattr(f.name)}/>")
            continue
        lines.append(f" <filter name={quoteattr(f.name)}>")
        for prm in f.params:
            attrs = {"name": prm.name, "type": prm.rich_type}
            attrs.update(_value_attrs(prm.rich_type, prm.value))
            for k, v in sorted(prm.extra.items()):
                attrs.setdefault(k, v)
            body = " ".join(f"{k}={quoteattr(str(v))}" for k, v in attrs.items())
            lines.append(f"  <Param {body}/>")
        lines.append(" </filter>")
    lines.append("</FilterScript>")
    return "\n".join(lines) + "\n"


def write_script(script: FilterScript, path, *, overwrite: bool = False) -> None:
    """Write ``script`` to ``path`` atomically (:func:`gst_filters.io.atomic.write_text`).

    Raises
    ------
    BadFileError
        ``path`` exists and ``overwrite`` is False, or its folder does not exist.
    """
    write_text(path, script_text(script), overwrite=overwrite)


# --------------------------------------------------------------------------
# our descriptors <-> script filters
# --------------------------------------------------------------------------
def param_to_mlx(p: Param, value: Any, diagonal: float | None = None) -> ScriptParam:
    """Script form of our parameter ``p`` with (validated) ``value``.

    ``diagonal``: the reference layer's bbox diagonal, for absolute lengths.
    """
    # MeshLab shows ``description`` beside the parameter and ``tooltip`` over
    # it: both get the whole description (cut at a full stop, "(e.g. ...)"
    # would be shown as "(e.g")
    extra = {"description": p.description, "tooltip": p.description}
    if isinstance(p, BoolParam):
        return ScriptParam(p.mlx_name, "RichBool", bool(value), extra)
    if isinstance(p, IntParam):
        return ScriptParam(p.mlx_name, "RichInt", int(value), extra)
    if isinstance(p, FloatParam):
        return ScriptParam(p.mlx_name, "RichFloat", float(value), extra)
    if isinstance(p, EnumParam):
        idx = p.values.index(value) if isinstance(value, str) else int(value)
        return ScriptParam(p.mlx_name, "RichEnum", EnumValue(idx, tuple(p.values)), extra)
    if isinstance(p, PercentParam):
        x = float(value.value)
        if diagonal is not None and diagonal > 0:
            D = float(diagonal)
            if isinstance(value, Percentage):
                v = AbsPerc(x / 100.0 * D, 0.0, D)
            else:
                v = AbsPerc(x, 0.0, D)
        elif isinstance(value, Percentage):
            v = AbsPerc(x, 0.0, 100.0)
        else:
            v = AbsPerc(x, 0.0, 100.0, absolute=True)
        return ScriptParam(p.mlx_name, "RichAbsPerc", v, extra)
    if isinstance(p, MeshParam):
        return ScriptParam(p.mlx_name, "RichMesh", int(value), extra)
    if isinstance(p, SaveFileParam):
        return ScriptParam(p.mlx_name, "RichSaveFile", str(value), extra)
    if isinstance(p, OpenFileParam):
        return ScriptParam(p.mlx_name, "RichOpenFile", str(value), extra)
    if isinstance(p, ColorParam):
        return ScriptParam(p.mlx_name, "RichColor", tuple(int(c) for c in value), extra)
    if isinstance(p, StringParam):
        return ScriptParam(p.mlx_name, "RichString", str(value), extra)
    raise TypeError(f"no Rich form for parameter type {type(p).__name__}")


def filter_to_mlx(desc: FilterDescriptor, values: dict | None = None, diagonal: float | None = None) -> ScriptFilter:
    """Script form of our filter ``desc``: every parameter, defaults unless
    ``values`` (python names) says otherwise.

    ``diagonal``: bounding-box diagonal of the mesh the script is meant for;
    lengths are then written as MeshLab writes them (absolute value,
    ``min=0 max=diagonal``), which MeshLab, pymeshlab and gst all read alike.
    """
    vals = validate_params(desc, values or {})
    return ScriptFilter(desc.display_name, [param_to_mlx(p, vals[p.name], diagonal) for p in desc.params])


def _loc(script_path: str, f: ScriptFilter, prm: ScriptParam | None = None) -> str:
    if prm is None:
        return f"{script_path}:{f.line}: filter '{f.name}'"
    return f"{script_path}:{prm.line}: filter '{f.name}': parameter '{prm.name}'"


def _value_for(p: Param, prm: ScriptParam) -> Any:
    """Python value for our parameter ``p`` from script parameter ``prm`` (or _Fail)."""
    v = prm.value
    if isinstance(p, EnumParam):
        # a script written before values were appended to the enum (its list
        # a prefix of ours: every index means the same) is accepted
        if tuple(p.values[: len(v.values)]) != v.values:
            raise _Fail(
                "enum values "
                + ", ".join(repr(x) for x in v.values)
                + " differ from the filter's "
                + ", ".join(repr(x) for x in p.values)
            )
        return v.name
    if isinstance(p, PercentParam):
        return Absolute(v.value) if v.absolute else Percentage(v.percentage)
    return v


def mlx_to_params(
    desc: FilterDescriptor, sf: ScriptFilter, script_path: str = "<script>", *, base_dir: str | None = None
) -> dict:
    """Validated python keyword values of our filter ``desc`` from the stated
    parameters of script filter ``sf`` (unstated ones are left out).

    Relative file paths are taken relative to ``base_dir`` (the script's folder).
    """
    out: dict[str, Any] = {}
    for prm in sf.params:
        loc = _loc(script_path, sf, prm)
        try:
            p = desc.param_by_mlx_name(prm.name)
        except BadParameterError:
            names = [q.mlx_name for q in desc.params]
            hint = next(
                (f" (did you mean '{n}'? names are case-sensitive)" for n in names if n.lower() == prm.name.lower()),
                "",
            )
            raise BadScriptError(f"{loc}: unknown parameter{hint}; valid: " + (", ".join(names) or "(none)")) from None
        if prm.rich_type != p.rich_type:
            raise BadScriptError(f"{loc}: type {prm.rich_type}, expected {p.rich_type}")
        try:
            value = _value_for(p, prm)
            if isinstance(p, OpenFileParam) and value and base_dir and not os.path.isabs(value):
                value = os.path.join(base_dir, value)
            out[p.name] = p.validate(value, desc.name)
        except _Fail as exc:
            raise BadScriptError(f"{loc}: {exc}") from None
        except BadParameterError as exc:
            raise BadScriptError(f"{loc}: {exc}") from None
    return out
