"""The variants of the method that ``gst evaluate`` measures, and its grid.

A variant is named ``MODE/CORRESPONDENCE/MASK[/KEY=VALUE...]``
(:attr:`Variant.name`, :func:`parse_variant`):

* ``MODE``: what is applied to the new garment, ``mean`` (the model's mean,
  beta = 0: the seed paper's method), ``predicted`` (mean + components, beta
  predicted from the garment's looseness by ridge regression; with ``x=N``
  components or the fewest that explain ``var=F`` of the variance) or
  ``field`` (the garment's own shape moved by the training garments'
  displacement field, low-passed; the library's default);
* ``CORRESPONDENCE``: ``pass1`` (the paper's) or ``averaged``, and ``MASK``:
  ``mask`` (the coverage threshold ``max_distance``) or ``nomask`` (every
  body triangle valid, as the paper does).  Mode ``field`` uses neither;
  its name keeps the grid's shape (``field/pass1/nomask``);
* mode ``field``'s settings (:data:`FIELD_KEYS`, in that order, each at most
  once; absent: the base settings' value, :meth:`Variant.transfer_params`):
  ``anchor`` (the tight anchor length, m), ``loose`` (the loose garments'
  anchor length, m; 0: the tight length for every garment), ``offset`` (the
  kernel's width in the cloth's offset from the skin, m; 0: space alone),
  ``slope`` (the ridge on the local-linear fit's slopes; 0: the kernel mean),
  ``style`` (the scale of the styles' likeness; 0: every style alike),
  ``radius`` (the likeness's radius over the garment, m; 0: one likeness per
  style), ``looseness`` (the likeness in looseness; 0: off), ``neighbours``
  (the kernel's neighbour count), ``mirror`` (1/0: the training cloth's mirror
  images in the field or not) and ``tune`` (1: the loose anchor chosen by a
  tuning table measured on the garment's likest styles; 2: the tight anchor
  too; 0: untuned).  A variant that gives ``loose=`` is untuned unless it
  says ``tune=1`` or ``tune=2``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gst_filters.errors import BadParameterError
from gst_filters.transfer.params import TransferParams

__all__ = [
    "FIELD_KEYS",
    "Variant",
    "parse_variant",
    "MEAN_ONLY",
    "FIELD_VARIANT",
    "FIELD_TIGHT_VARIANT",
    "FIELD_ANCHORS",
    "FIELD_LOOSE",
    "FIELD_OFFSETS",
    "FIELD_SLOPES",
    "FIELD_STYLES",
    "FIELD_RADII",
    "FIELD_LOOSENESS",
    "FIELD_NEIGHBOUR_COUNTS",
    "FIELD_MORE",
    "DEFAULT_VARIANTS",
    "QUICK_VARIANTS",
]

#: mode field's settings of a variant, in the order of its name
FIELD_KEYS = ("anchor", "loose", "offset", "slope", "style", "radius", "looseness", "neighbours", "mirror", "tune")
#: the :class:`~gst_filters.transfer.params.TransferParams` field each
#: plain key sets (``loose`` and ``tune`` together set the loose anchor)
_SETTING_OF = {
    "anchor": "field_anchor_length",
    "offset": "field_offset_scale",
    "slope": "field_slope_ridge",
    "style": "field_style_scale",
    "radius": "field_style_radius",
    "looseness": "field_looseness_scale",
    "neighbours": "field_neighbours",
    "mirror": "field_mirror",
}
_KIND_OF = {"neighbours": int, "mirror": bool}


@dataclass(frozen=True)
class Variant:
    """One variant of the method (module notes); the ``field`` settings
    are None where the variant leaves them to the base settings."""

    mode: str = "mean"
    correspondence: str = "pass1"
    mask: bool = True
    components: int | None = None
    variance: float | None = None
    #: the tight anchor length (m): ``field_anchor_length``
    anchor: float | None = None
    #: the loose anchor length (m); 0: ``anchor`` for every garment
    loose: float | None = None
    #: ``field_offset_scale`` (m; 0: nearness in space alone)
    offset: float | None = None
    #: ``field_slope_ridge`` (0: the kernel mean)
    slope: float | None = None
    #: ``field_style_scale`` (0: every style alike)
    style: float | None = None
    #: ``field_style_radius`` (m; 0: one likeness per style)
    radius: float | None = None
    #: ``field_looseness_scale`` (0: off)
    looseness: float | None = None
    #: ``field_neighbours`` (a whole number)
    neighbours: float | None = None
    #: ``field_mirror`` (1 or 0)
    mirror: float | None = None
    #: 1: the loose anchor tuned on the garment's likest styles; 2: the
    #: tight anchor too (a table of
    #: :func:`~gst_filters.transfer.tuning.tight_candidates`); 0: untuned;
    #: None: tuned where the base settings tune and ``loose`` is not given
    tune: float | None = None

    @property
    def name(self) -> str:
        parts = [self.mode, self.correspondence, "mask" if self.mask else "nomask"]
        if self.mode == "predicted":
            parts.append(f"x={self.components}" if self.components is not None else f"var={self.variance:g}")
        if self.mode == "field":
            parts += [f"{k}={getattr(self, k):g}" for k in FIELD_KEYS if getattr(self, k) is not None]
        return "/".join(parts)

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "mode": self.mode,
            "correspondence": self.correspondence,
            "mask": self.mask,
            "components": self.components,
            "variance": self.variance,
            "anchor": self.anchor,
            "loose": self.loose,
            "offset": self.offset,
            "slope": self.slope,
            "style": self.style,
            "radius": self.radius,
            "looseness": self.looseness,
            "neighbours": self.neighbours,
            "mirror": self.mirror,
            "tune": self.tune,
        }

    @property
    def tight_tuning(self) -> bool:
        """Whether the variant's tuning table tunes the tight anchor too (``tune=2``)."""
        return self.tune == 2.0

    def tunes(self, base: TransferParams | None = None) -> bool:
        """Whether this mode field variant takes its loose anchor from a
        tuning table: ``tune=`` where given, else where ``base`` (default
        ``TransferParams()``) leaves the loose anchor to the table and the
        variant does not give it (``loose=``, measured as given)."""
        if self.mode != "field":
            return False
        if self.tune is not None:
            return bool(self.tune)
        base = TransferParams() if base is None else base
        return self.loose is None and base.field_tune and base.field_anchor_loose == 0

    def transfer_params(self, base: TransferParams) -> TransferParams:
        """The transfer settings of this variant: ``base`` with its mode and
        the mode field settings it gives.

        The loose anchor: tuned (:meth:`tunes`), ``field_anchor_loose`` 0
        and ``field_tune`` on (the table chooses; the evaluation's table
        always holds the garment's likest styles, so a ``loose=`` given
        beside ``tune=1`` is not read); untuned, ``loose=`` as given (0: the
        tight length) or, without it, the base's length (0: 2.5 cm), with
        ``field_tune`` off.
        """
        if self.mode != "field":
            return base.replace(mode=self.mode)
        kw: dict = {"mode": "field"}
        for key, name in _SETTING_OF.items():
            value = getattr(self, key)
            if value is not None:
                kw[name] = _KIND_OF.get(key, float)(value)
        if self.tunes(base):
            kw.update(field_anchor_loose=0.0, field_tune=True)
        else:
            kw["field_tune"] = False
            if self.loose is not None:
                tight = kw.get("field_anchor_length", base.field_anchor_length)
                kw["field_anchor_loose"] = float(self.loose) if self.loose > 0 else tight
        return base.replace(**kw)


_USAGE = (
    "variant must be MODE/CORRESPONDENCE/MASK[/x=N|/var=F|/anchor=F][/loose=F][/offset=F][/slope=F][/style=F]"
    "[/radius=F][/looseness=F][/neighbours=N][/mirror=0|1][/tune=0|1|2] "
    "with MODE mean, predicted or field, CORRESPONDENCE pass1 or averaged, MASK mask or nomask, "
    "x= or var= for predicted, anchor= (metres, > 0), loose= and offset= (metres, >= 0), slope= and style= "
    "(>= 0), radius= (metres, >= 0), looseness= (>= 0), neighbours= (a whole number >= 1), mirror= (0 or 1) "
    "and tune= (0, 1, or 2: the tight anchor too), in that order, for field (e.g. mean/pass1/mask, "
    "predicted/averaged/nomask/x=3, field/pass1/nomask/anchor=0.02, field/pass1/nomask/offset=0/slope=0.1); "
    "got '{text}'"
)


def _field_value(key: str, val: str, text: str) -> float:
    """One ``KEY=VALUE`` of a mode field variant, checked."""
    try:
        x = float(val)
    except ValueError:
        raise BadParameterError(_USAGE.format(text=text)) from None
    if (
        not (np.isfinite(x) and (x > 0.0 if key == "anchor" else x >= 0.0))
        or (key == "mirror" and x not in (0.0, 1.0))
        or (key == "tune" and x not in (0.0, 1.0, 2.0))
        or (key == "neighbours" and not (x >= 1.0 and x == int(x)))
    ):
        raise BadParameterError(_USAGE.format(text=text))
    return x


def parse_variant(text: str) -> Variant:
    """``"predicted/pass1/mask/var=0.95"`` -> :class:`Variant` (the inverse of
    :attr:`Variant.name`).

    Raises
    ------
    BadParameterError
        the text is not of that form.
    """
    parts = [p.strip() for p in str(text).split("/")]
    if (
        len(parts) < 3
        or parts[0] not in ("mean", "predicted", "field")
        or parts[1] not in ("pass1", "averaged")
        or parts[2] not in ("mask", "nomask")
    ):
        raise BadParameterError(_USAGE.format(text=text))
    mode, corr, mask = parts[0], parts[1], parts[2] == "mask"
    if len(parts) == 3 and mode in ("mean", "field"):
        return Variant(mode, corr, mask)
    if mode == "field":
        got: dict[str, Any] = {}
        last = -1
        for part in parts[3:]:
            k, _, val = part.partition("=")
            if k not in FIELD_KEYS or FIELD_KEYS.index(k) <= last:
                raise BadParameterError(_USAGE.format(text=text))
            last = FIELD_KEYS.index(k)
            got[k] = _field_value(k, val, text)
        return Variant(mode, corr, mask, **got)
    if len(parts) != 4 or mode == "mean":
        raise BadParameterError(_USAGE.format(text=text))
    key, _, val = parts[3].partition("=")
    try:
        if key == "x" and int(val) >= 1:
            return Variant(mode, corr, mask, components=int(val))
        if key == "var" and 0.0 < float(val) <= 1.0:
            return Variant(mode, corr, mask, variance=float(val))
    except ValueError:
        pass
    raise BadParameterError(_USAGE.format(text=text))


def _paper_grid(comp_options) -> tuple:
    """The paper's modes on every correspondence and mask: the mean, and the
    predicted components at each of ``comp_options`` (a count or a variance)."""
    out = []
    for corr in ("pass1", "averaged"):
        for mask in (True, False):
            out.append(Variant("mean", corr, mask))
            for c in comp_options:
                if isinstance(c, int):
                    out.append(Variant("predicted", corr, mask, components=c))
                else:
                    out.append(Variant("predicted", corr, mask, variance=c))
    return tuple(out)


def _untuned(**kw) -> Variant:
    """A mode field variant with the loose anchor as given (``tune=0``): the
    grid's settings are measured beside the untuned default, since each
    tuned variant costs its own tuning rows (about 10 s a garment and body)."""
    return Variant("field", "pass1", False, tune=0.0, **kw)


#: the paper's method, the ``mean_only`` baseline (always measured)
MEAN_ONLY = Variant("mean", "pass1", True)
#: the library's default: mode field, its loose anchor tuned on the
#: garment's likest styles
FIELD_VARIANT = Variant("field", "pass1", False)
#: the default with the tight anchor length tuned too
FIELD_TIGHT_VARIANT = Variant("field", "pass1", False, tune=2.0)
#: tight anchor lengths (m) measured beside the default ``field_anchor_length``
FIELD_ANCHORS = (0.02, 0.015)
#: loose anchor lengths (m) measured beside the untuned default (2.5 cm;
#: 0: the tight length for every garment)
FIELD_LOOSE = (0.03, 0.02, 0.0)
#: offset scales (m) measured beside the default ``field_offset_scale``
#: (0: nearness in space alone)
FIELD_OFFSETS = (0.0, 0.02)
#: slope ridges measured beside the default ``field_slope_ridge`` (0: the
#: kernel mean)
FIELD_SLOPES = (0.1, 0.0)
#: style scales measured beside the default ``field_style_scale`` (0:
#: every style alike)
FIELD_STYLES = (0.08, 0.02, 0.0)
#: likeness radii (m) measured beside the default ``field_style_radius``
#: (0: one likeness per style for the whole garment)
FIELD_RADII = (0.5, 0.15, 0.0)
#: looseness-likeness scales measured beside the default
#: ``field_looseness_scale`` (0: off)
FIELD_LOOSENESS = (0.0, 1.0)
#: kernel neighbour counts measured beside the default ``field_neighbours``
FIELD_NEIGHBOUR_COUNTS = (128,)
#: and these: the default untuned (2.5 cm for a loose garment); without the
#: mirrored samples; a 1.5 cm tight anchor with slope ridge 0.1; the bare
#: field (one 3 cm anchor for every garment, the kernel mean, every style
#: alike, no mirror); the anchor by looseness and the local-linear fit with
#: every style alike and no mirror; one likeness per style and no mirror
FIELD_MORE = (
    _untuned(),
    _untuned(mirror=0.0),
    _untuned(anchor=0.015, slope=0.1),
    _untuned(anchor=0.03, loose=0.0, slope=0.0, style=0.0, mirror=0.0),
    _untuned(style=0.0, mirror=0.0),
    _untuned(radius=0.0, mirror=0.0),
)
#: the measured grid (46 variants, docs/evaluation.md)
DEFAULT_VARIANTS = (
    _paper_grid((1, 3, 0.8, 0.95))
    + (FIELD_VARIANT, FIELD_TIGHT_VARIANT)
    + tuple(_untuned(anchor=a) for a in FIELD_ANCHORS)
    + tuple(_untuned(loose=b) for b in FIELD_LOOSE)
    + tuple(_untuned(offset=o) for o in FIELD_OFFSETS)
    + tuple(_untuned(slope=r) for r in FIELD_SLOPES)
    + tuple(_untuned(style=h) for h in FIELD_STYLES)
    + tuple(_untuned(radius=r) for r in FIELD_RADII)
    + tuple(_untuned(looseness=x) for x in FIELD_LOOSENESS)
    + tuple(_untuned(neighbours=float(n)) for n in FIELD_NEIGHBOUR_COUNTS)
    + FIELD_MORE
)
#: a smaller grid (tests, quick looks)
QUICK_VARIANTS = (
    MEAN_ONLY,
    Variant("mean", "pass1", False),
    Variant("predicted", "pass1", True, variance=0.95),
    Variant("mean", "averaged", True),
    FIELD_VARIANT,
)
