"""Triangulating a sewing pattern: every panel meshed at one edge length,
the seams' two sides with the same vertex count, and the coarser levels of
the drape's coarse start (docs/patterns.md, docs/drape.md).
"""

from __future__ import annotations

import math

import numpy as np

from gst_filters.errors import BadParameterError
from gst_filters.patterns.spec import Pattern
from gst_filters.patterns.triangulate import resample_polyline, triangle_quality, triangulate_polygon

__all__ = [
    "PatternMesh",
    "mesh_pattern",
    "edge_length_for_vertex_count",
    "add_coarse_levels",
    "COARSE_VERTICES",
    "COARSE_RATIO",
]


# the coarse start (gst_filters.drape.placed.prolong, docs/drape.md): a pattern meshed with
# more than COARSE_MIN_FACTOR x COARSE_VERTICES vertices gets a coarser
# triangulation of about 1 / COARSE_RATIO of its vertices (never fewer than
# COARSE_VERTICES), which may get one in turn: 78k -> 9.7k -> 1.5k, 20k -> 2.5k,
# 11k -> 1.5k
COARSE_VERTICES = 1500


COARSE_RATIO = 8.0


COARSE_MIN_FACTOR = 3.0


class PatternMesh:
    """A pattern triangulated in its rest (flat) state, in cm.

    Attributes
    ----------
    uv : (n, 2) float64, cm
    faces : (m, 3) int64, counter-clockwise in uv
    panel : (n,) int64
    seam_pairs : (k, 2) int64
    edge_vertices : dict (panel name, edge name) -> (c,) int64
        the vertices of each edge in outline order, both corners included.
    quality : dict of dicts
        :func:`triangle_quality` per panel (and ``all``).
    """

    def __init__(self, uv, faces, panel, seam_pairs, edge_vertices, panel_names, quality, h):
        self.uv = uv
        self.faces = faces
        self.panel = panel
        self.seam_pairs = seam_pairs
        self.edge_vertices = edge_vertices
        self.panel_names = panel_names
        self.quality = quality
        self.edge_length_cm = h
        self.coarse = None  # a coarser PatternMesh of the same pattern (add_coarse_levels)

    def levels(self) -> list:
        """This triangulation and its coarse ones, finest first."""
        out, m = [], self
        while m is not None:
            out.append(m)
            m = m.coarse
        return out


def _edge_counts(pattern: Pattern, h: float) -> dict:
    counts = {}
    for p in pattern.panels:
        for i, e in enumerate(p.edges):
            counts[(p.name, e.name)] = max(1, int(math.ceil(p.edge_length(i) / h - 0.2)))
    for s in pattern.seams:
        n = max(counts[s.a], counts[s.b])
        counts[s.a] = counts[s.b] = n
    return counts


def mesh_pattern(pattern: Pattern, edge_length_cm: float, *, smooth_iterations: int = 20) -> PatternMesh:
    """Triangulate every panel; seam edges get equal vertex counts.

    Parameters
    ----------
    pattern : Pattern
    edge_length_cm : float
        target edge length in cm (> 0).

    Returns
    -------
    PatternMesh
    """
    h = float(edge_length_cm)
    if not (h > 0 and math.isfinite(h)):
        raise BadParameterError(f"pattern {pattern.name}: edge length must be > 0 cm, got {edge_length_cm!r}")
    counts = _edge_counts(pattern, h)
    UV, FF, PAN = [], [], []
    edge_vertices = {}
    quality = {}
    base = 0
    for pi, p in enumerate(pattern.panels):
        parts: list[np.ndarray] = []
        starts = []
        for i, e in enumerate(p.edges):
            n = counts[(p.name, e.name)]
            pts = resample_polyline(p.edge_polyline(i), n)[:-1]
            starts.append(sum(len(b) for b in parts))
            parts.append(pts)
        B = np.vstack(parts)
        nb = len(B)
        X, T = triangulate_polygon(B, h, smooth_iterations=smooth_iterations, what=f"panel {p.name}")
        for i, e in enumerate(p.edges):
            n = counts[(p.name, e.name)]
            idx = (starts[i] + np.arange(n + 1)) % nb
            edge_vertices[(p.name, e.name)] = base + idx
        quality[p.name] = triangle_quality(X, T, h)
        UV.append(X)
        FF.append(T + base)
        PAN.append(np.full(len(X), pi, dtype=np.int64))
        base += len(X)
    uv = np.vstack(UV)
    faces = np.vstack(FF).astype(np.int64)
    panel = np.concatenate(PAN)
    pairs = []
    for s in pattern.seams:
        ia = edge_vertices[s.a]
        ib = edge_vertices[s.b]
        if len(ia) != len(ib):  # pragma: no cover - counts are shared
            raise BadParameterError(f"seam {s.a} / {s.b}: vertex counts differ")
        if s.orientation == "reversed":
            ib = ib[::-1]
        pairs.append(np.stack([ia, ib], axis=1))
    seam_pairs = np.vstack(pairs) if pairs else np.zeros((0, 2), np.int64)
    quality["all"] = triangle_quality(uv, faces, h)
    return PatternMesh(uv, faces, panel, seam_pairs, edge_vertices, [p.name for p in pattern.panels], quality, h)


def edge_length_for_vertex_count(pattern: Pattern, n_vertices: int) -> float:
    """Target edge length (cm) that gives about ``n_vertices`` vertices.

    A hexagonal mesh of edge h has 2 / (sqrt(3) h^2) vertices per unit area;
    two triangulations refine the estimate (secant on log h).
    """
    if n_vertices < 50:
        raise BadParameterError(f"vertex count must be >= 50, got {n_vertices}")
    A = pattern.area()
    h = math.sqrt(2.0 * A / (math.sqrt(3.0) * n_vertices))
    for _ in range(2):
        n = len(mesh_pattern(pattern, h, smooth_iterations=0).uv)
        h *= math.sqrt(n / n_vertices)
    return h


def add_coarse_levels(
    pattern: Pattern, mesh: PatternMesh, coarse_vertices: int = COARSE_VERTICES, ratio: float = COARSE_RATIO
) -> PatternMesh:
    """Give ``mesh`` its chain of coarser triangulations for the coarse start.

    While a level has more than ``COARSE_MIN_FACTOR x coarse_vertices``
    vertices it gets a coarser one of about ``1 / ratio`` of them, never
    fewer than ``coarse_vertices`` (0: none).  Deterministic; returns
    ``mesh`` (its ``coarse`` attribute set, replacing any chain it had).
    """
    cv = int(coarse_vertices)
    if cv != coarse_vertices or cv < 0 or 0 < cv < 50:
        raise BadParameterError(f"coarse vertex count must be 0 (off) or an integer >= 50, got {coarse_vertices!r}")
    if not (ratio > 1 and math.isfinite(ratio)):
        raise BadParameterError(f"coarse ratio must be > 1, got {ratio!r}")
    mesh.coarse = None
    m = mesh
    while cv > 0 and len(m.uv) > COARSE_MIN_FACTOR * cv:
        n = max(cv, int(round(len(m.uv) / ratio)))
        m.coarse = mesh_pattern(pattern, edge_length_for_vertex_count(pattern, n))
        m = m.coarse
    return mesh
