"""The sewing-pattern JSON spec: parsing, validation, outline geometry.

The spec is documented in ``docs/patterns.md``.  In short: a pattern has
``panels`` (2D outlines in cm, counter-clockwise seen from outside the
garment, made of named edges that are lines, polylines, quadratic or cubic
Bezier segments), ``seams`` (pairs of panel edges sewn together, with an
orientation), and a ``placement`` per panel (how it is wrapped around the
body before the drape).

Every error is a :class:`~gst_filters.errors.BadParameterError` naming the
source (a file name or ``"pattern"``) and the JSON path of the bad field,
for example ``tee.json: panels.front.edges[3].points: expects 3 points
(start and 2 controls) for a cubic edge, got 2``.

Spec files are read and written by :mod:`gst_filters.io.pattern_files`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gst_filters.errors import BadParameterError

__all__ = [
    "SPEC_VERSION",
    "EDGE_KINDS",
    "Edge",
    "Panel",
    "Seam",
    "Pattern",
    "pattern_from_dict",
    "pattern_to_dict",
    "polygon_area",
]

SPEC_VERSION = 1

#: number of control points after the start point, per edge kind
EDGE_KINDS = {"line": 0, "quadratic": 1, "cubic": 2, "polyline": None}

PLACEMENT_KINDS = ("torso", "arm")
FACINGS = {"front": -90.0, "back": 90.0, "left": 0.0, "right": 180.0}
LANDMARKS = ("floor", "hip", "waist", "bust", "armpit", "shoulder")
SIDES = ("left", "right")
ORIENTATIONS = ("reversed", "same")

#: samples per curved edge for lengths, areas and resampling
_CURVE_SAMPLES = 200


@dataclass
class Edge:
    """One edge of a panel outline, from ``points[0]`` to the next edge's start.

    ``kind`` is ``line`` (points = [start]), ``quadratic`` ([start, control]),
    ``cubic`` ([start, control1, control2]) or ``polyline`` ([start, p1, ...]).
    """

    name: str
    kind: str
    points: np.ndarray  # (k, 2) cm

    def dense(self, end, samples: int = _CURVE_SAMPLES) -> np.ndarray:
        """Points along the edge from its start to ``end`` (both included)."""
        P = np.vstack([self.points, np.asarray(end, dtype=np.float64)[None]])
        if self.kind in ("line", "polyline"):
            return P
        t = np.linspace(0.0, 1.0, samples + 1)[:, None]
        if self.kind == "quadratic":
            p0, c, p1 = P
            return (1 - t) ** 2 * p0 + 2 * (1 - t) * t * c + t**2 * p1
        p0, c1, c2, p1 = P
        return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * c1 + 3 * (1 - t) * t**2 * c2 + t**3 * p1


@dataclass
class Panel:
    name: str
    edges: list  # list of Edge, counter-clockwise
    placement: dict

    def edge_index(self, name: str) -> int:
        for i, e in enumerate(self.edges):
            if e.name == name:
                return i
        raise KeyError(name)

    def edge_end(self, i: int) -> np.ndarray:
        return self.edges[(i + 1) % len(self.edges)].points[0]

    def edge_polyline(self, i: int) -> np.ndarray:
        """Dense polyline of edge ``i`` (start and end included), cm."""
        return self.edges[i].dense(self.edge_end(i))

    def outline(self) -> np.ndarray:
        """Dense closed outline (last point not repeated), cm, counter-clockwise."""
        return np.vstack([self.edge_polyline(i)[:-1] for i in range(len(self.edges))])

    def edge_length(self, i: int) -> float:
        p = self.edge_polyline(i)
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())

    def area(self) -> float:
        """Area enclosed by the outline, cm^2 (positive: counter-clockwise)."""
        return polygon_area(self.outline())


@dataclass
class Seam:
    a: tuple  # (panel name, edge name)
    b: tuple
    orientation: str = "reversed"


@dataclass
class Pattern:
    name: str
    panels: list
    seams: list
    garment_type: str = ""
    parameters: dict = field(default_factory=dict)

    def panel(self, name: str) -> Panel:
        for p in self.panels:
            if p.name == name:
                return p
        raise KeyError(name)

    def area(self) -> float:
        return float(sum(p.area() for p in self.panels))


def polygon_area(P) -> float:
    """Signed shoelace area of a closed polygon (n, 2)."""
    P = np.asarray(P, dtype=np.float64)
    x, y = P[:, 0], P[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _segments_intersect(P):
    """True if any two non-adjacent segments of the closed polygon cross."""
    A = P
    B = np.roll(P, -1, axis=0)
    n = len(P)
    d = B - A
    # pairwise orientation tests (n is a few thousand at most: fine in blocks)
    for s in range(0, n, 512):
        a, b = A[s : s + 512, None], B[s : s + 512, None]
        da = d[s : s + 512, None]

        def cross(u, v):
            return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

        o1 = cross(da, A[None] - a)
        o2 = cross(da, B[None] - a)
        o3 = cross(d[None], a - A[None])
        o4 = cross(d[None], b - A[None])
        hit = (o1 * o2 < 0) & (o3 * o4 < 0)
        i = np.arange(s, min(s + 512, n))[:, None]
        j = np.arange(n)[None]
        adj = (np.abs(i - j) <= 1) | (np.abs(i - j) == n - 1)
        if (hit & ~adj).any():
            return True
    return False


class _Ctx:
    def __init__(self, source):
        self.source = source

    def fail(self, path, msg):
        return BadParameterError(f"{self.source}: {path}: {msg}")

    def get(self, d, key, path, types, required=True, default=None):
        if not isinstance(d, dict):
            raise self.fail(path, f"expects an object, got {type(d).__name__}")
        if key not in d:
            if required:
                raise self.fail(f"{path}.{key}" if path else key, "missing")
            return default
        v = d[key]
        allowed = types if isinstance(types, tuple) else (types,)
        if not isinstance(v, allowed) or (isinstance(v, bool) and bool not in allowed):
            tn = types.__name__ if isinstance(types, type) else " or ".join(t.__name__ for t in types)
            raise self.fail(f"{path}.{key}" if path else key, f"expects {tn}, got {v!r}")
        return v

    def number(self, d, key, path, required=True, default=None, lo=None, hi=None):
        v = self.get(d, key, path, (int, float), required, default)
        if v is None:
            return None
        p = f"{path}.{key}"
        if not math.isfinite(v):
            raise self.fail(p, f"expects a finite number, got {v!r}")
        if lo is not None and v < lo:
            raise self.fail(p, f"expects a number >= {lo}, got {v!r}")
        if hi is not None and v > hi:
            raise self.fail(p, f"expects a number <= {hi}, got {v!r}")
        return float(v)

    def unknown(self, d, allowed, path):
        extra = sorted(set(d) - set(allowed))
        if extra:
            raise self.fail(
                path or "pattern",
                f"unknown field {extra[0]!r}; valid fields: {', '.join(sorted(allowed))}",
            )


def _parse_points(ctx, pts, path, kind):
    if not isinstance(pts, list):
        raise ctx.fail(path, f"expects a list of [x, y] points, got {pts!r}")
    arr = []
    for k, p in enumerate(pts):
        if (
            not isinstance(p, (list, tuple))
            or len(p) != 2
            or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in p)
            or not all(math.isfinite(c) for c in p)
        ):
            raise ctx.fail(f"{path}[{k}]", f"expects a point [x, y] of two finite numbers, got {p!r}")
        arr.append([float(p[0]), float(p[1])])
    need = EDGE_KINDS[kind]
    if need is None:
        if len(arr) < 1:
            raise ctx.fail(path, "expects at least 1 point (the start) for a polyline edge")
    elif len(arr) != need + 1:
        what = {0: "the start", 1: "start and 1 control", 2: "start and 2 controls"}[need]
        raise ctx.fail(
            path, f"expects {need + 1} point{'s' if need else ''} ({what}) for a {kind} edge, got {len(arr)}"
        )
    return np.array(arr, dtype=np.float64)


def _parse_placement(ctx, d, path):
    kind = ctx.get(d, "kind", path, str)
    if kind not in PLACEMENT_KINDS:
        raise ctx.fail(f"{path}.kind", f"expects one of {', '.join(PLACEMENT_KINDS)}, got {kind!r}")
    out = {"kind": kind}
    out["anchor_v"] = ctx.number(d, "anchor_v", path)
    out["clearance"] = ctx.number(d, "clearance", path, required=False, default=2.0, lo=0.1, hi=30.0)
    if kind == "torso":
        ctx.unknown(d, {"kind", "facing", "anchor_u", "anchor_v", "landmark", "offset", "clearance", "radius"}, path)
        out["anchor_u"] = ctx.number(d, "anchor_u", path, required=False, default=0.0)
        facing = ctx.get(d, "facing", path, (str, int, float))
        if isinstance(facing, str):
            if facing not in FACINGS:
                raise ctx.fail(
                    f"{path}.facing",
                    f"expects one of {', '.join(FACINGS)} or an angle in degrees, got {facing!r}",
                )
        out["facing"] = facing
        lm = ctx.get(d, "landmark", path, str)
        if lm not in LANDMARKS:
            raise ctx.fail(f"{path}.landmark", f"expects one of {', '.join(LANDMARKS)}, got {lm!r}")
        out["landmark"] = lm
        out["offset"] = ctx.number(d, "offset", path, required=False, default=0.0)
        out["radius"] = ctx.number(d, "radius", path, required=False, default=None, lo=1.0)
    else:
        ctx.unknown(d, {"kind", "side", "anchor_v", "clearance", "radius"}, path)
        side = ctx.get(d, "side", path, str)
        if side not in SIDES:
            raise ctx.fail(f"{path}.side", f"expects one of {', '.join(SIDES)}, got {side!r}")
        out["side"] = side
        out["radius"] = ctx.number(d, "radius", path, required=False, default=None, lo=1.0)
    return out


def pattern_from_dict(d, source: str = "pattern") -> Pattern:
    """Parse and validate a pattern spec (a dict as read from JSON).

    Parameters
    ----------
    d : dict
        the spec (docs/patterns.md).
    source : str
        what the spec came from (a file name), the start of every error.

    Returns
    -------
    Pattern

    Raises
    ------
    BadParameterError
        naming ``source`` and the JSON path of the first bad field.
    """
    ctx = _Ctx(source)
    if not isinstance(d, dict):
        raise ctx.fail("pattern", f"expects a JSON object, got {type(d).__name__}")
    ctx.unknown(d, {"spec_version", "name", "garment_type", "units", "parameters", "panels", "seams"}, "")
    ver = ctx.get(d, "spec_version", "", int)
    if ver != SPEC_VERSION:
        raise ctx.fail("spec_version", f"expects {SPEC_VERSION}, got {ver!r}")
    units = ctx.get(d, "units", "", str, required=False, default="cm")
    if units != "cm":
        raise ctx.fail("units", f"expects 'cm', got {units!r}")
    name = ctx.get(d, "name", "", str)
    gtype = ctx.get(d, "garment_type", "", str, required=False, default="")
    params = ctx.get(d, "parameters", "", dict, required=False, default={})
    panels_d = ctx.get(d, "panels", "", dict)
    if not panels_d:
        raise ctx.fail("panels", "expects at least one panel")
    panels = [_parse_panel(ctx, pname, pd) for pname, pd in panels_d.items()]
    seams = _parse_seams(ctx, ctx.get(d, "seams", "", list), {p.name: p for p in panels})
    return Pattern(name=name, panels=panels, seams=seams, garment_type=gtype, parameters=params)


def _parse_panel(ctx, pname, pd) -> Panel:
    """One panel: its edges, its placement, and the checks of its outline
    (no zero-length edge, counter-clockwise, not crossing itself)."""
    path = f"panels.{pname}"
    if not isinstance(pd, dict):
        raise ctx.fail(path, f"expects an object, got {pd!r}")
    ctx.unknown(pd, {"edges", "placement"}, path)
    edges = _parse_edges(ctx, ctx.get(pd, "edges", path, list), path, pname)
    placement = _parse_placement(ctx, ctx.get(pd, "placement", path, dict), f"{path}.placement")
    panel = Panel(pname, edges, placement)
    for i in range(len(edges)):
        if panel.edge_length(i) <= 1e-6:
            raise ctx.fail(f"{path}.edges[{i}]", f"edge {edges[i].name!r} has zero length")
    outline = panel.outline()
    a = polygon_area(outline)
    if a <= 0:
        raise ctx.fail(
            f"{path}.edges",
            f"outline must run counter-clockwise (seen from outside the garment); its signed area is {a:.3g} cm^2",
        )
    if _segments_intersect(outline):
        raise ctx.fail(f"{path}.edges", "outline crosses itself")
    return panel


def _parse_edges(ctx, edges_d, path, pname) -> list:
    """The edges of panel ``pname`` (at least 3, names unique)."""
    if len(edges_d) < 3:
        raise ctx.fail(f"{path}.edges", f"expects at least 3 edges, got {len(edges_d)}")
    edges = []
    seen = set()
    for i, ed in enumerate(edges_d):
        ep = f"{path}.edges[{i}]"
        if not isinstance(ed, dict):
            raise ctx.fail(ep, f"expects an object, got {ed!r}")
        ctx.unknown(ed, {"name", "kind", "points"}, ep)
        en = ctx.get(ed, "name", ep, str)
        if en in seen:
            raise ctx.fail(f"{ep}.name", f"duplicate edge name {en!r} in panel {pname!r}")
        seen.add(en)
        kind = ctx.get(ed, "kind", ep, str)
        if kind not in EDGE_KINDS:
            raise ctx.fail(f"{ep}.kind", f"expects one of {', '.join(EDGE_KINDS)}, got {kind!r}")
        pts = _parse_points(ctx, ctx.get(ed, "points", ep, list), f"{ep}.points", kind)
        edges.append(Edge(en, kind, pts))
    return edges


def _parse_seams(ctx, seams_d, by_name) -> list:
    """The seams, each joining two different edges, each edge on one seam at most."""
    seams = []
    used: dict = {}
    for k, sd in enumerate(seams_d):
        sp_ = f"seams[{k}]"
        if not isinstance(sd, dict):
            raise ctx.fail(sp_, f"expects an object, got {sd!r}")
        ctx.unknown(sd, {"a", "b", "orientation"}, sp_)
        ends = []
        for side in ("a", "b"):
            key = _parse_seam_end(ctx, ctx.get(sd, side, sp_, list), f"{sp_}.{side}", by_name)
            if key in used:
                raise ctx.fail(f"{sp_}.{side}", f"edge {key[0]}.{key[1]} is already sewn in seams[{used[key]}]")
            used[key] = k
            ends.append(key)
        if ends[0] == ends[1]:
            raise ctx.fail(sp_, "a seam joins two different edges")
        ori = ctx.get(sd, "orientation", sp_, str, required=False, default="reversed")
        if ori not in ORIENTATIONS:
            raise ctx.fail(f"{sp_}.orientation", f"expects one of {', '.join(ORIENTATIONS)}, got {ori!r}")
        seams.append(Seam(ends[0], ends[1], ori))
    return seams


def _parse_seam_end(ctx, v, path, by_name) -> tuple:
    """``(panel, edge)`` of one end of a seam, both names checked."""
    if len(v) != 2 or not all(isinstance(s, str) for s in v):
        raise ctx.fail(path, f"expects [panel, edge], got {v!r}")
    pn, en = v
    if pn not in by_name:
        raise ctx.fail(path, f"unknown panel {pn!r}; panels: {', '.join(by_name)}")
    try:
        by_name[pn].edge_index(en)
    except KeyError:
        names = ", ".join(e.name for e in by_name[pn].edges)
        raise ctx.fail(path, f"panel {pn!r} has no edge {en!r}; edges: {names}") from None
    return (pn, en)


def pattern_to_dict(p: Pattern) -> dict:
    """The JSON-able spec of a pattern (inverse of :func:`pattern_from_dict`)."""

    def r(x):
        return [round(float(x[0]), 6), round(float(x[1]), 6)]

    panels = {}
    for pn in p.panels:
        pl = {k: v for k, v in pn.placement.items() if v is not None}
        panels[pn.name] = {
            "edges": [{"name": e.name, "kind": e.kind, "points": [r(q) for q in e.points]} for e in pn.edges],
            "placement": pl,
        }
    return {
        "spec_version": SPEC_VERSION,
        "name": p.name,
        "garment_type": p.garment_type,
        "units": "cm",
        "parameters": p.parameters,
        "panels": panels,
        "seams": [{"a": list(s.a), "b": list(s.b), "orientation": s.orientation} for s in p.seams],
    }
