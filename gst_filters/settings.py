"""Parameter objects: one frozen dataclass per stage, declared with :func:`setting`.

A stage's settings (the transfer's :class:`~gst_filters.transfer.params.TransferParams`,
the drape's :class:`~gst_filters.drape.params.DrapeParams`, ...) are the
single source of their defaults, ranges and one-line descriptions::

    @dataclass(frozen=True)
    class SolveParams(Settings):
        anchor_length: float = setting(0.3, "Length (m) above which ...", gt=0, mlx="AnchorLength")
        mirror: bool = setting(True, "Add the mirror images ...")

Construction validates and coerces every field (:meth:`Settings.__post_init__`):
a wrong type or a value out of range is a
:class:`~gst_filters.errors.BadParameterError` naming the stage, the field,
what it expects and what it got; nothing is clamped.

A setting with an ``mlx`` name is **public**: the filter's parameters
(:func:`gst_filters.registry.params_from_settings`) and the command's
options (``runner/options.py``) are generated from it.  The others are
research settings: the Python API and the evaluation's variant grid reach
them; a user of the filters and commands does not.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import typing
from dataclasses import dataclass
from typing import Any

from gst_filters.errors import BadParameterError

__all__ = ["Setting", "Settings", "setting", "settings_of", "public_settings"]


@dataclass(frozen=True)
class Setting:
    """What :func:`setting` records about one field.

    Attributes
    ----------
    description : str
        one sentence for listings, ``--help`` and the filter's descriptor.
    mlx : str or None
        the CamelCase name in a ``.mlx`` script; None: not public.
    ge, gt, le : float or None
        inclusive lower, exclusive lower and inclusive upper bounds (numbers).
    choices : tuple of str or None
        the valid values of a string setting.
    zero_ok : bool
        with ``gt``: 0 is valid too (an "off" value).
    optional : bool
        None is a valid value (its meaning is in the description).
    length : str or None
        a length that a filter may also take as a percentage of the bounding
        box of the mesh parameter of this name (MeshLab's RichAbsPerc).
    """

    description: str
    mlx: str | None = None
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    choices: tuple[str, ...] | None = None
    zero_ok: bool = False
    optional: bool = False
    length: str | None = None

    @property
    def public(self) -> bool:
        return self.mlx is not None

    def range_text(self) -> str:
        parts = []
        if self.gt is not None:
            parts.append(f"> {self.gt:g}" + (" or 0" if self.zero_ok else ""))
        if self.ge is not None:
            parts.append(f">= {self.ge:g}")
        if self.le is not None:
            parts.append(f"<= {self.le:g}")
        return " and ".join(parts)


def setting(
    default: Any,
    description: str,
    *,
    mlx: str | None = None,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    choices: tuple[str, ...] | None = None,
    zero_ok: bool = False,
    optional: bool = False,
    length: str | None = None,
) -> Any:
    """A dataclass field with its :class:`Setting` (see the module notes)."""
    meta = Setting(
        description=description,
        mlx=mlx,
        ge=ge,
        gt=gt,
        le=le,
        choices=None if choices is None else tuple(choices),
        zero_ok=zero_ok,
        optional=optional or default is None,
        length=length,
    )
    if isinstance(default, (list, dict, set)):
        raise TypeError("a setting's default must be immutable")
    return dataclasses.field(default=default, metadata={"setting": meta})


def _base_type(hint: Any) -> type:
    """``float`` of ``float``, ``float | None``, ``Optional[float]``."""
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if args:
        hint = args[0]
    origin = typing.get_origin(hint)
    return origin if origin is not None else hint


def _coerce(kind: type, value: Any, s: Setting, where: str) -> Any:
    def fail(expected: str) -> BadParameterError:
        return BadParameterError(f"{where} expects {expected}, got {value!r}")

    if kind is bool:
        if isinstance(value, bool) or type(value).__name__ == "bool_":
            return bool(value)
        raise fail("true or false")
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise fail("a whole number")
        f = float(value)
        if not (math.isfinite(f) and f == int(f)):
            raise fail("a whole number")
        return int(f)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
            raise fail("a finite number")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise fail("a string")
        if s.choices is not None and value not in s.choices:
            raise fail("one of " + ", ".join(repr(c) for c in s.choices))
        return value
    if kind is tuple:
        try:
            items = tuple(float(x) for x in value)
        except (TypeError, ValueError):
            raise fail("a sequence of numbers") from None
        if not all(math.isfinite(x) for x in items):
            raise fail("a sequence of finite numbers")
        return items
    return value


def _check_range(value: Any, s: Setting, where: str) -> None:
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if isinstance(v, str) or isinstance(v, bool):
            continue
        ok = True
        if s.gt is not None and not (v > s.gt or (s.zero_ok and v == 0)):
            ok = False
        if s.ge is not None and v < s.ge:
            ok = False
        if s.le is not None and v > s.le:
            ok = False
        if not ok:
            raise BadParameterError(f"{where} must be {s.range_text()}, got {value!r}")


class Settings:
    """Base of the parameter objects (a frozen dataclass subclasses it):
    validation at construction, and the helpers every stage shares."""

    #: the name used in error messages ("transfer", "drape", ...)
    STAGE = "settings"

    def __post_init__(self) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            s = f.metadata.get("setting")
            if s is None:
                continue
            value = getattr(self, f.name)
            where = f"{self.STAGE} setting '{f.name}'"
            if value is None:
                if not s.optional:
                    raise BadParameterError(f"{where} needs a value, got None")
                continue
            value = _coerce(_base_type(hints[f.name]), value, s, where)
            _check_range(value, s, where)
            object.__setattr__(self, f.name, value)

    @classmethod
    def from_dict(cls, d: dict) -> Any:
        """Settings from a dict; an unknown key is an error that lists the valid ones."""
        names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(d) - names)
        if unknown:
            raise BadParameterError(
                f"unknown {cls.STAGE} setting(s) {', '.join(unknown)}; valid: " + ", ".join(sorted(names))
            )
        return cls(**d)

    def to_dict(self) -> dict:
        """Every field by name (JSON-serialisable)."""
        return {
            f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
            for f in dataclasses.fields(self)  # type: ignore[arg-type]
        }

    def replace(self, **changes: Any) -> Any:
        """A copy with ``changes`` (validated; an unknown name is an error)."""
        names = {f.name for f in dataclasses.fields(self)}  # type: ignore[arg-type]
        unknown = sorted(set(changes) - names)
        if unknown:
            raise BadParameterError(
                f"unknown {self.STAGE} setting(s) {', '.join(unknown)}; valid: " + ", ".join(sorted(names))
            )
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


def settings_of(cls: type) -> list[tuple[dataclasses.Field, Setting, type]]:
    """``(field, setting, base type)`` of every declared setting of ``cls``, in order."""
    hints = typing.get_type_hints(cls)
    return [
        (f, f.metadata["setting"], _base_type(hints[f.name]))
        for f in dataclasses.fields(cls)
        if "setting" in f.metadata
    ]


def public_settings(cls: type) -> list[tuple[dataclasses.Field, Setting, type]]:
    """The public ones (those with an ``mlx`` name) of :func:`settings_of`."""
    return [t for t in settings_of(cls) if t[1].public]
