"""A parametric library of the paper's four garment types, sized to the bodies.

The garment types and the style parameters are
:mod:`gst_filters.patterns.drafting`'s (:class:`Style`).  The named styles
(:data:`STYLES`) are data: the package's ``styles.json`` (its format in
docs/patterns.md).

Sizing (:func:`sizing`): the panels are drafted in the coordinates of the
standard (banana) body, v being the height in cm on it; every body is
aligned to it at the bust (a body's height z maps to
``v = z - bust_z(body) + bust_z(banana)``).  At every height the garment's
girth is the largest torso girth of all the sizing bodies there plus the
ease interpolated between the bust, waist and hip lines (so ease >= the
style's ease at every height, on every body); below the hip a skirt never
narrows.  Sleeves take the largest upper-arm girth plus ``sleeve_ease``;
the sleeve cap is solved so that its seam length equals the armhole's.
:func:`garment_ease` measures the result on each body.  The sizing is an
argument of every drafting function: :func:`sizing` of the
:func:`~gst_filters.patterns.frame.body_frame` of the bodies to fit
(:func:`gst_filters.io.pattern_files.sample_sizing`: the three sample
bodies).
"""

from __future__ import annotations

import json
import math
from dataclasses import fields
from importlib import resources

import numpy as np

from gst_filters.errors import BadParameterError
from gst_filters.patterns.drafting import GARMENT_TYPES, Style, make_pattern
from gst_filters.patterns.spec import Panel, Pattern

__all__ = [
    "GARMENT_TYPES",
    "Style",
    "STYLES",
    "parse_styles",
    "style_names",
    "sizing",
    "make_pattern",
    "library_pattern",
    "garment_ease",
]


#: the style data file of the package (docs/patterns.md, "The style file")
STYLE_FILE = "styles.json"


def parse_styles(rows, source: str = "styles") -> dict:
    """Named styles from the rows of a style file.

    Parameters
    ----------
    rows : list of dict
        one a style: ``name``, every :class:`Style` field by name (numbers
        kept as given: an ``int`` stays an ``int`` in the pattern's
        ``parameters``), and an optional ``note`` (text, not used).
    source : str
        what the rows came from, the start of every error.

    Returns
    -------
    dict
        name -> :class:`Style`, in the rows' order.

    Raises
    ------
    BadParameterError
        a row that is not a style (a missing, unknown or mistyped field, an
        unknown garment type, a name given twice).
    """
    names = [f.name for f in fields(Style)]
    if not isinstance(rows, list):
        raise BadParameterError(f"{source}: expects a list of styles, got {type(rows).__name__}")
    out = {}
    for k, row in enumerate(rows):
        where = f"{source}: styles[{k}]"
        if not isinstance(row, dict) or not isinstance(row.get("name"), str):
            raise BadParameterError(f"{where}: expects an object with a 'name', got {row!r}")
        where += f" ({row['name']})"
        missing = [n for n in names if n not in row]
        extra = sorted(set(row) - set(names) - {"name", "note"})
        if missing or extra:
            what = f"missing field {missing[0]!r}" if missing else f"unknown field {extra[0]!r}"
            raise BadParameterError(f"{where}: {what}; fields: name, {', '.join(names)}, note")
        if row["garment_type"] not in GARMENT_TYPES:
            raise BadParameterError(
                f"{where}: garment_type expects one of {', '.join(GARMENT_TYPES)}, got {row['garment_type']!r}"
            )
        for n in names[1:]:
            v = row[n]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise BadParameterError(f"{where}: {n} expects a finite number, got {v!r}")
        if row["name"] in out:
            raise BadParameterError(f"{where}: style {row['name']!r} given twice")
        out[row["name"]] = Style(**{n: row[n] for n in names})
    return out


def _load_styles() -> dict:
    """The named styles of the package's :data:`STYLE_FILE`."""
    text = resources.files(__package__).joinpath(STYLE_FILE).read_text(encoding="utf-8")
    return parse_styles(json.loads(text)["styles"], STYLE_FILE)


#: the named styles (at least 5 per garment type), name -> :class:`Style`
STYLES = _load_styles()


def style_names():
    """The library's style names, sorted."""
    return sorted(STYLES)


# ---------------------------------------------------------------------------
# sizing
# ---------------------------------------------------------------------------
def sizing(frames: dict, standard: str | None = None) -> dict:
    """Combine the :func:`~gst_filters.patterns.frame.body_frame` of several
    bodies into drafting sizes (the ``S`` of :func:`make_pattern`).

    Parameters
    ----------
    frames : dict name -> body_frame dict (cm)
    standard : str
        the body whose landmark heights the pattern is drafted on (default:
        ``banana`` if present, else the first).

    Returns
    -------
    dict (cm): the standard's landmark heights (``shoulder_z``,
    ``armpit_z``, ``bust_z``, ``waist_z``, ``hip_z``, ``crotch_z``),
    ``shoulder_half_width``, ``neck_half_width``, ``arm_girth`` (max),
    ``v`` grid with ``girth`` and ``leg_girth`` (max over the bodies, at
    pattern heights), ``leg_x``, the lowest mapped crotch ``crotch_v``, and
    per body the mapped landmark heights ``landmarks_v``.
    """
    if not frames:
        raise BadParameterError("sizing needs at least one body")
    std = standard or ("banana" if "banana" in frames else next(iter(frames)))
    fs = frames[std]
    vb = fs["bust_z"]
    v = np.arange(0.0, fs["shoulder_z"] + 10.0, 1.0)
    G = np.zeros_like(v)
    LG = np.zeros_like(v)
    LX = np.zeros_like(v)
    lms = {}
    crotch_v = np.inf
    for name, f in frames.items():
        shift = vb - f["bust_z"]
        T = f["table"]
        zv = T["z"] + shift
        ok = T["z"] < f["armpit_z"] - 0.5
        G = np.maximum(G, np.interp(v, zv[ok], T["girth"][ok], left=0.0, right=0.0))
        LG = np.maximum(LG, np.interp(v, zv, T["leg_girth"], left=0.0, right=0.0))
        LX = np.maximum(LX, np.interp(v, zv, T["leg_x"], left=0.0, right=0.0))
        crotch_v = min(crotch_v, f["crotch_z"] + shift)
        lms[name] = {k: f[k + "_z"] + shift for k in ("bust", "waist", "hip", "armpit", "crotch", "shoulder")} | {
            "floor": shift,
            "bust_girth": f["bust"],
            "waist_girth": f["waist"],
            "hip_girth": f["hip"],
            "arm_girth": f["arm_girth"],
        }
    # robust: max over +-2 cm
    G = np.maximum.reduce([np.roll(G, k) for k in range(-2, 3)])
    return {
        "standard": std,
        **{k: fs[k] for k in ("shoulder_z", "armpit_z", "bust_z", "waist_z", "hip_z", "crotch_z")},
        "shoulder_half_width": max(f["shoulder_half_width"] for f in frames.values()),
        "neck_half_width": max(f["neck_half_width"] for f in frames.values()),
        "arm_girth": max(f["arm_girth"] for f in frames.values()),
        "waist_v": max(l["waist"] for l in lms.values()),
        "hip_v": max(l["hip"] for l in lms.values()),
        "v": v,
        "girth": G,
        "leg_girth": LG,
        "leg_x": LX,
        "crotch_v": crotch_v,
        "landmarks_v": lms,
    }


def library_pattern(name: str, S: dict) -> Pattern:
    """The pattern of a named library style (see :data:`STYLES`) for the
    sizing ``S`` (:func:`sizing`).

    Raises
    ------
    BadParameterError
        ``name`` is not a library style.
    """
    if name not in STYLES:
        raise BadParameterError(f"unknown style {name!r}; valid: {', '.join(style_names())}")
    return make_pattern(name, STYLES[name], S)


# ---------------------------------------------------------------------------
# ease check
# ---------------------------------------------------------------------------
def _width_at(panel: Panel, v: float) -> float:
    """Total length of the panel's horizontal cross-section at height v."""
    P = panel.outline()
    A = P
    B = np.roll(P, -1, axis=0)
    cond = (A[:, 1] > v) != (B[:, 1] > v)
    if not cond.any():
        return 0.0
    t = (v - A[cond, 1]) / (B[cond, 1] - A[cond, 1])
    x = np.sort(A[cond, 0] + t * (B[cond, 0] - A[cond, 0]))
    return float((x[1::2] - x[0::2]).sum())


def garment_ease(pattern: Pattern, S: dict) -> dict:
    """Ease (cm, garment girth minus body girth) of a pattern on each body.

    The garment girth at a body's bust, waist or hip line is the sum of the
    widths of the torso panels at that (bust-aligned) pattern height; a line
    the garment does not reach is left out.  The sleeve ease is the sleeve's
    width at its underarm line minus the body's upper-arm girth.

    Parameters
    ----------
    pattern : Pattern
    S : dict
        the :func:`sizing` of the bodies (their ``landmarks_v``).

    Returns
    -------
    dict body -> {"bust", "waist", "hip", "arm"} (only those covered).
    """
    torso = [p for p in pattern.panels if p.placement["kind"] == "torso"]
    arms = [p for p in pattern.panels if p.placement["kind"] == "arm"]
    out = {}
    for name, lm in S["landmarks_v"].items():
        e = {}
        for k in ("bust", "waist", "hip"):
            v = lm[k]
            w = sum(_width_at(p, v) for p in torso)
            lo = min(p.outline()[:, 1].min() for p in torso)
            hi = max(p.outline()[:, 1].max() for p in torso)
            if lo < v < hi and w > 0:
                e[k] = w - lm[f"{k}_girth"]
        if arms:
            e["arm"] = min(_width_at(p, p.placement["anchor_v"] - 1e-6) for p in arms) - lm["arm_girth"]
        out[name] = e
    return out
