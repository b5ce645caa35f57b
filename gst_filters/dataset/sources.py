"""The inputs of a dataset build: the bodies and the styles to drape on them.

:class:`BodySource` and :class:`StyleSource` describe them, so one build
drapes the library styles on the sample bodies (:func:`sample_body_sources`,
:func:`library_style_sources`; ``gst dataset build``) or the analytic skirt
on revolved bodies (:func:`primitive_body_sources`,
:func:`primitive_style_source`; tests and demonstrations).  A style's
placer is called in the worker processes, so it is a picklable object
(:class:`LibraryPlacer`, :class:`SkirtPlacer`), and it places one
triangulation around every body: all garments of a style share its
topology.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gst_filters.drape.params import DrapeParams
from gst_filters.drape.primitives import revolved_body, skirt_pattern
from gst_filters.errors import BadParameterError
from gst_filters.io.bodies import FAMILY_BODIES, load_body, load_body_info, sample_body_path
from gst_filters.io.pattern_files import resolve_pattern
from gst_filters.patterns import (
    STYLES,
    add_coarse_levels,
    edge_length_for_vertex_count,
    mesh_pattern,
    place_pattern,
)
from gst_filters.patterns.panel_mesh import COARSE_VERTICES
from gst_filters.patterns.place import check_arm_placement

__all__ = [
    "BodySource",
    "StyleSource",
    "LibraryPlacer",
    "SkirtPlacer",
    "sample_body_sources",
    "library_style_sources",
    "primitive_body_sources",
    "primitive_style_source",
]


@dataclass(frozen=True)
class BodySource:
    """One body of the dataset.

    Attributes
    ----------
    name : str
    V : (n, 3) float64
    F : (m, 3) int64
        the closed body mesh (metres, z up).
    info : dict
        extra manifest keys of the body (``type``, ``measurements_cm``, ...).
    file : str or None
        a PLY to copy byte for byte into ``bodies/<name>.ply`` (the baked
        sample bodies); None writes ``V, F``.
    """

    name: str
    V: np.ndarray
    F: np.ndarray
    info: dict = field(default_factory=dict)
    file: str | None = None


@dataclass(frozen=True)
class StyleSource:
    """One style of the dataset.

    Attributes
    ----------
    name : str
    garment_type : str
    params : dict
        pattern parameters (JSON-able), recorded in the manifest.
    placer : callable (body_V, body_F, body_name) -> PlacedPattern
        must be picklable (jobs run in other processes) and give the same
        triangulation for every body.
    drape_overrides : dict
        :class:`~gst_filters.drape.params.DrapeParams` fields changed for
        this style only.
    info : dict
        extra manifest keys of the style (edge length, pattern vertices).
    perturbed : bool
        False: no perturbed drape of this style even where the build makes
        them (recorded as ``no_perturbed`` in its manifest entry).
    """

    name: str
    garment_type: str
    params: dict
    placer: object
    drape_overrides: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    perturbed: bool = True


class LibraryPlacer:
    """Places one triangulation of a library pattern around any body."""

    def __init__(self, pattern, mesh, arm_placement: str = "axis"):
        self.pattern = pattern
        self.mesh = mesh
        self.arm_placement = arm_placement

    def __call__(self, body_V, body_F, body_name):
        return place_pattern(
            self.pattern, body_V, body_F, mesh=self.mesh, what=f"body {body_name}", arm_placement=self.arm_placement
        )


class SkirtPlacer:
    """The analytic two-panel skirt of :mod:`~gst_filters.drape.primitives`
    (independent of the body; for tests and demonstrations)."""

    def __init__(self, nu: int = 9, nv: int = 7, **kw):
        self.nu, self.nv, self.kw = int(nu), int(nv), dict(kw)

    def __call__(self, body_V, body_F, body_name):
        return skirt_pattern(self.nu, self.nv, **self.kw)


def sample_body_sources(names) -> list[BodySource]:
    """Baked bodies of the family (``banana``, ``pear``, ``apple`` and the
    others of :data:`~gst_filters.io.bodies.FAMILY_BODIES`), measurements
    from their facts JSON.

    Raises
    ------
    BadParameterError
        a name is not a sample body.
    """
    out = []
    for n in names:
        if n not in FAMILY_BODIES:
            raise BadParameterError(f"unknown body {n!r}; valid: {', '.join(FAMILY_BODIES)}")
        V, F = load_body(n)
        facts = load_body_info(n)
        meas = {k: v for k, v in facts.get("measurements_cm", {}).items()}
        out.append(BodySource(n, V, F, info={"type": n, "measurements_cm": meas}, file=str(sample_body_path(n))))
    return out


def library_style_sources(
    names,
    *,
    vertices: int | None = None,
    edge_length_m: float | None = None,
    vertices_for: dict | None = None,
    coarse_vertices: int | None = None,
    arm_placement: str = "axis",
    arm_placement_for: dict | None = None,
    drape_for: dict | None = None,
    no_perturbed=(),
) -> list[StyleSource]:
    """Library styles, each triangulated once (with its coarse levels).

    Parameters
    ----------
    names : list of str
        library styles.
    vertices, edge_length_m : optional
        the edge length is, in order of precedence: ``vertices_for[style]``
        (a vertex count), ``vertices``, ``edge_length_m``, 1.5 cm.
    vertices_for : dict style -> int, optional
    coarse_vertices : int, optional
        the coarse start's smallest level
        (:func:`~gst_filters.patterns.add_coarse_levels`; default
        ``COARSE_VERTICES``, 0: none).
    arm_placement : str
        how the sleeves are placed (:func:`~gst_filters.patterns.place_pattern`),
        ``arm_placement_for[style]`` for one style; other than ``axis`` it
        is recorded in the style's manifest entry, so that a reuse of the
        build's drapes tells the two apart.
    drape_for : dict style -> dict, optional
        :class:`~gst_filters.drape.params.DrapeParams` fields changed for
        that style only (its ``drape_overrides``), recorded in the style's
        manifest entry as ``drape_overrides``.
    no_perturbed : iterable of str
        styles that get no perturbed drape (:class:`StyleSource`).

    Returns
    -------
    list of StyleSource

    Raises
    ------
    BadParameterError
        an unknown style or arm placement, or bad drape overrides (checked
        before any triangulation).
    """
    if coarse_vertices is None:
        coarse_vertices = COARSE_VERTICES
    arm_placement_for = dict(arm_placement_for or {})
    for a in [arm_placement, *arm_placement_for.values()]:
        check_arm_placement(a)
    vertices_for = dict(vertices_for or {})
    drape_for = {k: dict(v) for k, v in (drape_for or {}).items()}
    _check_drape_overrides(drape_for)  # before the (slow) triangulation
    no_perturbed = set(no_perturbed)
    out = []
    for n in names:
        if n not in STYLES:
            raise BadParameterError(f"unknown style {n!r}; valid: {', '.join(sorted(STYLES))}")
        out.append(
            _library_style(
                n,
                vertices_for.get(n, vertices),
                edge_length_m,
                coarse_vertices,
                arm_placement_for.get(n, arm_placement),
                drape_for.get(n, {}),
                perturbed=n not in no_perturbed,
            )
        )
    return out


def _check_drape_overrides(drape_for: dict) -> None:
    """Raise BadParameterError where a style's drape overrides do not make
    valid :class:`~gst_filters.drape.params.DrapeParams`."""
    for n, over in drape_for.items():
        try:
            DrapeParams.from_dict({**DrapeParams().to_dict(), **over})
        except BadParameterError as exc:
            raise BadParameterError(f"style {n!r}: bad drape overrides ({exc})") from None


def _library_style(
    name: str,
    nv: int | None,
    edge_length_m: float | None,
    coarse_vertices: int,
    arm_placement: str,
    over: dict,
    *,
    perturbed: bool,
) -> StyleSource:
    """One library style triangulated at ``nv`` target vertices (None: at
    ``edge_length_m``, default 1.5 cm), its manifest facts in ``info``."""
    pattern = resolve_pattern(name)
    if nv is not None:
        h_cm = edge_length_for_vertex_count(pattern, int(nv))
    else:
        h_cm = 100.0 * (edge_length_m if edge_length_m is not None else 0.015)
    mesh = add_coarse_levels(pattern, mesh_pattern(pattern, h_cm), coarse_vertices)
    info: dict = {"edge_length_m": round(h_cm / 100.0, 9), "pattern_vertices": int(len(mesh.uv))}
    if mesh.coarse is not None:
        info["coarse_pattern_vertices"] = [int(len(m.uv)) for m in mesh.levels()[1:]]
    if nv is not None:
        info["target_vertices"] = int(nv)
    if arm_placement != "axis":
        info["arm_placement"] = arm_placement
    if over:
        info["drape_overrides"] = {k: over[k] for k in sorted(over)}
    return StyleSource(
        name,
        STYLES[name].garment_type,
        dict(pattern.parameters),
        LibraryPlacer(pattern, mesh, arm_placement),
        drape_overrides=over,
        info=info,
        perturbed=perturbed,
    )


def primitive_body_sources(
    names=("standard", "slim"), scales=(1.0, 0.95), n_rings: int = 60, n_around: int = 48
) -> list[BodySource]:
    """Revolved bodies of one topology, radially scaled (tests)."""
    V0, F = revolved_body(n_rings, n_around)
    out = []
    for n, s in zip(names, scales, strict=False):
        V = V0.copy()
        V[:, :2] *= s
        out.append(BodySource(n, V, F, info={"type": "revolved", "radial_scale": float(s)}))
    return out


def primitive_style_source(name: str = "skirt", nu: int = 9, nv: int = 7, **drape_overrides) -> StyleSource:
    """The analytic skirt as a style (tests)."""
    return StyleSource(
        name,
        "skirt",
        {"nu": int(nu), "nv": int(nv)},
        SkirtPlacer(nu, nv),
        drape_overrides=dict(drape_overrides),
        info={"pattern_vertices": int(len(skirt_pattern(nu, nv).placed))},
    )
