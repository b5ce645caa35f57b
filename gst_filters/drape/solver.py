"""Physically based drape of a placed sewing pattern on a body: the phases.

:func:`drape` sequences them; each substep is one implicit-Euler step of
projective dynamics (:mod:`.system`), contact acts as projections outside
its matrix (:mod:`.contact`).

0. **Set-up**: the pattern is checked (:func:`validate_pattern`), the
   welded numbering made (:func:`~.placed.weld_map`), the contact thickness
   and strain-limit passes of this mesh chosen, the sew phase's system
   factorised.
1. **Coarse start** (``coarse_start``, when the pattern carries a coarser
   triangulation of itself): that is draped first and the garment starts
   on it (:func:`~.placed.prolong`) instead of at its placement.
2. **Sew**: every seam pair ``(a, b)`` is a spring whose allowed gap
   shrinks at ``sew_speed`` until it is zero; gravity, stretch, bending and
   contact act throughout.  The phase ends when the largest seam gap is
   under ``seam_tolerance``; ``max_sew_steps`` first is a failure.
3. **Weld**: seam pairs become one vertex (the pattern's seam pairs, never
   proximity) at the mean of its copies; hinges across the seams get
   bending; the settle phase's system is factorised.
4. **Settle**: until the stopping rule holds - the largest vertex speed,
   averaged over the last ``settle_window`` substeps, under
   ``settle_speed`` for ``settle_steps`` consecutive substeps - or
   ``max_settle_steps`` pass; at the cap the long-window test
   (``settle_long_window``, ``settle_excursion``) may still find it
   settled.  The test only judges the state the cap reached.
5. **Untangle** (``untangle``, within the settle phase): crossed faces
   found when the rule is met are smoothed apart and the drape settles
   again (:mod:`.untangle`).
6. **Gates** (:mod:`.gates`): a drape that fails a gate or hits a step cap
   has ``status = "failed"`` and, unless asked otherwise, raises
   :class:`~gst_filters.errors.DrapeFailedError`.

Every sum is made serially in a fixed order (the loops that run in
parallel, over vertices, edges or triangles, only write their own rows):
the same inputs and seed give the same bytes, whatever the thread count.
docs/drape.md has the reasons and measurements.
"""

from __future__ import annotations

import hashlib
import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from gst_filters.drape import gates as drape_gates
from gst_filters.drape.contact import BodySDF, project_body, ring_csr
from gst_filters.drape.params import DrapeParams, DrapeResult
from gst_filters.drape.pd_terms import bending_matrix, deformation_singular_values, lumped_mass, rest_frames
from gst_filters.drape.placed import PlacedPattern, prolong, weld_map
from gst_filters.drape.system import PhaseSystem, set_limit_order, substep, total_energy
from gst_filters.drape.untangle import can_untangle, untangle_event
from gst_filters.errors import BadMeshError, DrapeFailedError

# DrapeParams and DrapeResult live in .params; they are named here too for
# the importers that take them with drape()
__all__ = ["DrapeParams", "DrapeResult", "drape", "validate_pattern"]


def drape(
    pattern: PlacedPattern,
    body_V,
    body_F,
    params: DrapeParams | None = None,
    *,
    sdf: BodySDF | None = None,
    self_intersections=None,
    raise_on_failure: bool = True,
    progress=None,
) -> DrapeResult:
    """Sew, weld and settle a placed pattern on a body.

    Parameters
    ----------
    pattern : PlacedPattern
    body_V : (nb, 3) float, body_F : (mb, 3) int
        closed body mesh, metres, z up.
    params : DrapeParams, optional
    sdf : BodySDF, optional
        a prebuilt signed distance of this body (reused across styles).
    self_intersections : callable (V, F) -> (m,) bool, optional
        independent test of the faces that intersect another face (the
        filter room passes pymeshlab's); without it that gate is reported as
        not checked and nothing is untangled.
    raise_on_failure : bool
        raise DrapeFailedError when a step cap is hit or a gate fails
        (otherwise return the result with ``status = "failed"``).
    progress : callable (phase, step, info) -> None, optional

    Returns
    -------
    DrapeResult

    Raises
    ------
    BadMeshError, BadParameterError, DrapeFailedError
    """
    given = params or DrapeParams()  # ``params`` in the statistics; the mesh's own in ``prm``
    clock = _Clock()
    p = validate_pattern(pattern)
    with clock("body_sdf"):
        if sdf is None:
            sdf = BodySDF(body_V, body_F, spacing=given.sdf_spacing)
    with clock("factor_sew"):
        mesh, prm = _set_up(p, given)
        sys0 = _sew_system(p, mesh, prm)
    X, coarse_stats = None, None
    if prm.coarse_start and p.coarse is not None:
        with clock("coarse"):
            X, coarse_stats = _coarse_start(p, p.coarse, body_V, body_F, given, sdf, self_intersections, progress)
    X = _start_positions(p, prm, X, sdf)
    with clock("sew"):
        sew = _sew(X, sys0, prm, sdf, mesh, progress)
    with clock("factor_settle"):
        Xw, Vw, sys1, hinges = _weld(sew.X, sew.Vel, p, mesh, prm)
    with clock("settle"):
        if sew.failures:
            settle = _Settled(Xw, Vw)
        else:
            settle = _settle(Xw, Vw, sys1, prm, sdf, mesh, self_intersections, progress)
    with clock("gates"):
        gates, smax, smin, vstretch = _gates(settle.X, mesh, sdf, sew.gap, self_intersections, prm)
        failures = sew.failures + settle.failures + drape_gates.gate_failures(gates)
    times = clock.total()
    result = _result(mesh, given, prm, sew, settle, hinges, coarse_stats, gates, smax, smin, vstretch, failures, times)
    if failures and raise_on_failure:
        raise DrapeFailedError("drape failed: " + "; ".join(failures))
    return result


class _Clock:
    """Seconds of each stage of a drape (``with clock(name): ...``) and,
    from :meth:`total`, of the whole."""

    def __init__(self):
        self.start = time.perf_counter()
        self.times: dict[str, float] = {}

    @contextmanager
    def __call__(self, name: str):
        t0 = time.perf_counter()
        yield
        self.times[name] = time.perf_counter() - t0

    def total(self) -> dict[str, float]:
        self.times["total"] = time.perf_counter() - self.start
        return self.times


# --------------------------------------------------------------------------
# set-up
# --------------------------------------------------------------------------
def validate_pattern(p: PlacedPattern) -> PlacedPattern:
    """Coerce and check a PlacedPattern.

    Returns
    -------
    PlacedPattern
        the same pattern with arrays of the drape's dtypes.

    Raises
    ------
    BadMeshError
        a shape, an index out of range, a face across two panels, a seam
        pair joining a vertex to itself, a face of zero rest area, NaN/inf.
    """
    uv = np.asarray(p.rest_uv, dtype=np.float64)
    X = np.asarray(p.placed, dtype=np.float64)
    F = np.asarray(p.faces, dtype=np.int64)
    panel = np.asarray(p.panel, dtype=np.int64)
    seams = np.asarray(p.seam_pairs, dtype=np.int64).reshape(-1, 2)
    n = len(X)
    if uv.ndim != 2 or uv.shape[1] != 2 or len(uv) != n:
        raise BadMeshError(f"pattern: rest_uv must be ({n}, 2), got {uv.shape}")
    if X.ndim != 2 or X.shape[1] != 3 or n < 3:
        raise BadMeshError(f"pattern: placed must be (n, 3) with n >= 3, got {X.shape}")
    if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise BadMeshError(f"pattern: faces must be (m, 3), m >= 1, got {F.shape}")
    if F.min() < 0 or F.max() >= n:
        raise BadMeshError(f"pattern: face index out of range 0..{n - 1}")
    if len(panel) != n:
        raise BadMeshError(f"pattern: panel must have {n} entries, got {len(panel)}")
    if not (np.isfinite(uv).all() and np.isfinite(X).all()):
        raise BadMeshError("pattern: rest_uv or placed has NaN/inf")
    if len(seams) and (seams.min() < 0 or seams.max() >= n):
        raise BadMeshError(f"pattern: seam pair index out of range 0..{n - 1}")
    if len(seams) and (seams[:, 0] == seams[:, 1]).any():
        raise BadMeshError("pattern: a seam pair joins a vertex to itself")
    if (panel[F] != panel[F[:, :1]]).any():
        raise BadMeshError("pattern: a face spans two panels")
    _, area = rest_frames(uv, F)
    if (area <= 1e-14).any():
        k = int(np.flatnonzero(area <= 1e-14)[0])
        raise BadMeshError(f"pattern: face {k} has zero rest area")
    return PlacedPattern(uv, X, F, panel, seams, list(p.panel_names), dict(p.meta), coarse=getattr(p, "coarse", None))


@dataclass
class _Mesh:
    """What the set-up derives from a pattern for both phases."""

    n0: int  # pattern vertices (before the weld)
    F0: np.ndarray  # (m, 3) the pattern's faces
    seams: np.ndarray  # (k, 2) seam pairs
    Dinv: np.ndarray  # (m, 2, 2) rest frames
    area: np.ndarray  # (m,) rest areas
    weld: np.ndarray  # (n0,) welded index of each vertex
    nw: int  # welded vertices
    Fw: np.ndarray  # (m, 3) the faces in the welded numbering
    ring: tuple  # 1-ring CSR of the welded mesh
    median_edge: float  # median rest edge (m)
    cell: float  # cloth-cloth hash cell (m)
    coarse: np.ndarray  # (nw,) bool: every rest edge at the vertex >= twice the thickness
    near: np.ndarray  # (nw,) distance kept from the triangles one ring away (m)


def _set_up(p: PlacedPattern, prm: DrapeParams) -> tuple[_Mesh, DrapeParams]:
    """The welded numbering, rest frames and contact neighbourhoods of
    ``p``, and the parameters as run on this mesh (its contact thickness,
    ``thickness_per_edge``, and strain-limit passes, ``strain_limit_vertices``)."""
    n0, F0, seams = len(p.placed), p.faces, p.seam_pairs
    Dinv, area = rest_frames(p.rest_uv, F0)
    weld = weld_map(n0, seams)
    nw = int(weld.max()) + 1
    Fw = weld[F0]
    rest_edges = np.concatenate(
        [np.linalg.norm(p.rest_uv[F0[:, i]] - p.rest_uv[F0[:, (i + 1) % 3]], axis=1) for i in range(3)]
    )
    median_edge = float(np.median(rest_edges))
    if prm.thickness_per_edge > 0 and prm.thickness_per_edge * median_edge < prm.thickness:
        prm = prm.replace(thickness=prm.thickness_per_edge * median_edge)
    # hash cells about the size of a triangle's grown box: a vertex reads
    # only its own cell, so larger cells mean more candidates to reject
    # (32 mm cells: 92 ms a pass on the 20k T-shirt; 13 mm: 27 ms), smaller
    # ones more cells per triangle.  The cell size never changes a result:
    # a vertex meets the same triangles in the same order.
    cell = float(rest_edges.max()) + prm.thickness
    # edge-edge contact where the cloth is coarse against the thickness:
    # the edges whose ends' rest edges are all at least twice the thickness
    # (on the 20k T-shirt, 6 mm edges against 4 mm, pairs two rings apart
    # keep the drape from settling: 23 mm/s after 800 steps)
    edge_scale = np.full(nw, np.inf)  # shortest rest edge at each welded vertex
    m0 = len(F0)
    for i in range(3):
        np.minimum.at(edge_scale, Fw[:, i], rest_edges[i * m0 : (i + 1) * m0])
        np.minimum.at(edge_scale, Fw[:, (i + 1) % 3], rest_edges[i * m0 : (i + 1) * m0])
    coarse = edge_scale >= 2.0 * prm.thickness
    if 0 < prm.strain_limit_vertices < nw:
        prm = prm.replace(
            strain_limit_passes=int(np.ceil(prm.strain_limit_passes * np.sqrt(nw / prm.strain_limit_vertices)))
        )
    near = np.where(coarse, prm.thickness, prm.self_contact_near * prm.thickness)
    mesh = _Mesh(
        n0=n0,
        F0=F0,
        seams=seams,
        Dinv=Dinv,
        area=area,
        weld=weld,
        nw=nw,
        Fw=Fw,
        ring=ring_csr(nw, Fw),
        median_edge=median_edge,
        cell=cell,
        coarse=coarse,
        near=near,
    )
    return mesh, prm


def _sew_system(p: PlacedPattern, mesh: _Mesh, prm: DrapeParams) -> PhaseSystem:
    """The sew phase's system: the pattern's own vertices, seam springs."""
    mass0 = lumped_mass(mesh.n0, mesh.F0, mesh.area, prm.density)
    K0, _ = bending_matrix(mesh.n0, p.rest_uv, mesh.F0, np.arange(mesh.n0), prm.bend_stiffness)
    sys0 = PhaseSystem(mesh.n0, mesh.F0, mesh.Dinv, mesh.area, mass0, prm, K0, seam_pairs=mesh.seams)
    sys0.contact_edges = sys0.edges[mesh.coarse[mesh.weld[sys0.edges]].all(axis=1)]
    sys0.near = mesh.near[mesh.weld]
    return sys0


def _coarse_start(
    p: PlacedPattern,
    coarse: PlacedPattern,
    body_V,
    body_F,
    given: DrapeParams,
    sdf: BodySDF,
    self_intersections,
    progress,
):
    """Drape the pattern's coarse level ``coarse`` and prolong it to ``p``.

    Returns the fine start positions (None where the coarse seams did not
    close: the garment then sews from its placement) and the coarse
    level's statistics (no times, so that a manifest stays the same bytes)."""
    cprog = None if progress is None else (lambda ph, st, info: progress("coarse " + ph, st, info))
    rc = drape(
        coarse,
        body_V,
        body_F,
        given,
        sdf=sdf,
        self_intersections=self_intersections,
        raise_on_failure=False,
        progress=cprog,
    )
    used = bool(rc.stats["sewn"])
    X = prolong(p, coarse, rc.V) if used else None
    stats = {
        "used": used,
        "vertices": rc.stats["vertices"],
        "status": rc.status,
        "failures": list(rc.failures),
        "sew_steps": rc.stats["sew_steps"],
        "settle_steps": rc.stats["settle_steps"],
        "stretch_max": rc.stats["gates"]["stretch_max"],
        "vertices_sha256": rc.stats["vertices_sha256"],
        "coarse": rc.stats.get("coarse"),
    }
    return X, stats


def _start_positions(p: PlacedPattern, prm: DrapeParams, X, sdf: BodySDF):
    """The start (the coarse level's, else the placement perturbed by
    ``prm.perturbation`` from ``prm.seed``), pushed out of the body."""
    if X is None:
        X = p.placed.copy()
        if prm.perturbation > 0:
            rng = np.random.default_rng(prm.seed)
            X += rng.normal(scale=prm.perturbation, size=X.shape)
    project_body(X, X.copy(), sdf, prm.clearance)
    return X


# --------------------------------------------------------------------------
# sew and weld
# --------------------------------------------------------------------------
@dataclass
class _Sewn:
    X: np.ndarray
    Vel: np.ndarray
    steps: int
    gap: float  # largest seam gap before the weld (m)
    failures: list


def _sew(X, sys0: PhaseSystem, prm: DrapeParams, sdf: BodySDF, mesh: _Mesh, progress) -> _Sewn:
    """Close the seams: each pair's allowed gap shrinks at ``sew_speed``
    until every gap is under ``seam_tolerance`` (or ``max_sew_steps``)."""
    seams = mesh.seams
    Vel = np.zeros_like(X)
    g0 = np.linalg.norm(X[seams[:, 0]] - X[seams[:, 1]], axis=1) if len(seams) else np.zeros(0)
    steps = 0
    failures = []
    gap = float(g0.max()) if len(g0) else 0.0
    while len(seams):
        target = np.maximum(g0 - prm.sew_speed * prm.dt * (steps + 1), 0.0)
        # once every target is 0, the last millimetres are closed without
        # cloth-cloth contact: the two seam allowances are pressed together
        # there, and contact with a neighbour of the partner vertex (not a
        # topological neighbour until the weld) would hold the seam open
        closing = not target.any()
        X, Vel, _ = substep(
            X,
            Vel,
            sys0,
            prm,
            sdf,
            mesh.weld,
            mesh.ring,
            mesh.cell,
            seam_target=target,
            self_collision=prm.self_collision and not closing,
        )
        steps += 1
        gap = float(np.linalg.norm(X[seams[:, 0]] - X[seams[:, 1]], axis=1).max())
        if progress is not None and steps % 50 == 0:
            progress("sew", steps, {"seam_gap_m": gap})
        if not target.any() and gap < prm.seam_tolerance:
            break
        if steps >= prm.max_sew_steps:
            failures.append(
                f"seams did not close within {prm.max_sew_steps} sew steps (largest gap {gap * 1000:.2f} mm)"
            )
            break
    return _Sewn(X, Vel, steps, gap, failures)


def _weld(X, Vel, p: PlacedPattern, mesh: _Mesh, prm: DrapeParams):
    """Weld by the pattern's seam pairs: each welded vertex at the mean of
    its copies (their mean velocity); the settle phase's system.

    Returns the welded positions and velocities, the system and the number
    of bending hinges across the seams."""
    weld, nw = mesh.weld, mesh.nw
    cnt = np.bincount(weld, minlength=nw).astype(np.float64)
    Xw = np.zeros((nw, 3))
    Vw = np.zeros((nw, 3))
    np.add.at(Xw, weld, X)
    np.add.at(Vw, weld, Vel)
    Xw /= cnt[:, None]
    Vw /= cnt[:, None]
    massw = lumped_mass(nw, mesh.Fw, mesh.area, prm.density)
    Kw, hinges = bending_matrix(nw, p.rest_uv, mesh.F0, weld, prm.bend_stiffness)
    sys1 = PhaseSystem(nw, mesh.Fw, mesh.Dinv, mesh.area, massw, prm, Kw)
    sys1.contact_edges = sys1.edges[mesh.coarse[sys1.edges].all(axis=1)]
    sys1.near = mesh.near
    set_limit_order(sys1, Xw, prm.strain_limit_order)
    return Xw, Vw, sys1, hinges


# --------------------------------------------------------------------------
# settle
# --------------------------------------------------------------------------
class _SettleWatch:
    """The stopping rule's windows over the settle phase: the ring buffer
    of the last ``settle_window`` states, the count of calm substeps and
    the long window of the test at the cap."""

    def __init__(self, X, prm: DrapeParams):
        nw = len(X)
        self.W = int(prm.settle_window)
        # slot k % W holds the positions after substep k (0: the weld)
        self.ring_x = np.empty((self.W, nw, 3))
        self.ring_x[0] = X
        # the long window: positions at its start and each vertex's largest
        # squared distance from them since
        self.L = int(prm.settle_long_window)
        self.long_start = prm.max_settle_steps - self.L if 0 < self.L <= prm.max_settle_steps else -1
        self.x_long = X.copy() if self.long_start == 0 else None
        self.exc2 = np.zeros(nw)
        self.speed = np.inf  # the largest instantaneous speed
        self.wspeed = np.inf  # the largest speed averaged over the window
        self.wfast: int | None = None  # the vertex of that
        self.calm = 0

    def record(self, X, Vel, step: int, prm: DrapeParams) -> None:
        """Take the state after settle substep ``step``."""
        self.speed = float(np.sqrt(np.einsum("ij,ij->i", Vel, Vel).max())) / np.exp(-prm.damping * prm.dt)
        slot = step % self.W
        if step >= self.W:
            d = X - self.ring_x[slot]
            dd = np.einsum("ij,ij->i", d, d)
            self.wfast = int(dd.argmax())
            self.wspeed = float(np.sqrt(dd[self.wfast])) / (self.W * prm.dt)
        self.ring_x[slot] = X
        if self.x_long is not None:
            d = X - self.x_long
            np.maximum(self.exc2, np.einsum("ij,ij->i", d, d), out=self.exc2)
        elif step == self.long_start:
            self.x_long = X.copy()
            self.exc2 = np.zeros(len(X))
        self.calm = self.calm + 1 if self.wspeed < prm.settle_speed else 0

    def long_window(self, X, prm: DrapeParams) -> dict | None:
        """The long window's figures at the cap (None: no such window)."""
        if self.x_long is None:
            return None
        d = X - self.x_long
        d2 = np.einsum("ij,ij->i", d, d)
        lfast = int(d2.argmax())
        return {
            "substeps": self.L,
            "speed_m_s": float(np.sqrt(d2[lfast])) / (self.L * prm.dt),
            "fastest_vertex": lfast,
            "excursion_m": float(np.sqrt(self.exc2.max())),
            "widest_vertex": int(self.exc2.argmax()),
        }


@dataclass
class _Settled:
    X: np.ndarray
    Vel: np.ndarray
    steps: int = 0
    energy: list = field(default_factory=list)
    untangles: list = field(default_factory=list)
    settled_by: str | None = None  # "speed", "long_window" or None (not settled)
    long_window: dict | None = None
    failures: list = field(default_factory=list)
    speed: float = np.inf
    wspeed: float = np.inf
    wfast: int | None = None


def _settle(
    X, Vel, sys1: PhaseSystem, prm: DrapeParams, sdf: BodySDF, mesh: _Mesh, self_intersections, progress
) -> _Settled:
    """Simulate the welded garment until the stopping rule holds or the
    cap, untangling crossed faces where the rule is met (``untangle``)."""
    watch = _SettleWatch(X, prm)
    out = _Settled(X, Vel)
    ident = np.arange(mesh.nw)
    # untangle only a mesh coarse against the thickness (untangle.UNTANGLE_EDGES)
    untangling = self_intersections is not None and can_untangle(mesh.median_edge, prm.thickness)
    steps = 0
    while True:
        X, Vel, es = substep(X, Vel, sys1, prm, sdf, ident, mesh.ring, mesh.cell)
        steps += 1
        out.energy.append(total_energy(X, Vel, sys1, es, prm))
        watch.record(X, Vel, steps, prm)
        if progress is not None and steps % 50 == 0:
            progress("settle", steps, {"max_speed_m_s": watch.speed, "window_speed_m_s": watch.wspeed})
        rule = steps >= prm.min_settle_steps and watch.calm >= prm.settle_steps
        stalled = prm.untangle_after > 0 and steps % prm.untangle_after == 0 and steps < prm.max_settle_steps
        if (rule or stalled) and untangling and len(out.untangles) < prm.untangle:
            event = untangle_event(X, Vel, mesh.Fw, mesh.ring, self_intersections, sdf, prm, steps, progress)
            if event is not None:
                out.untangles.append(event)
                watch.calm = 0
                continue
        if rule:
            out.settled_by = "speed"
            break
        if steps >= prm.max_settle_steps:
            out.settled_by, out.long_window, failure = _verdict_at_cap(X, watch, prm)
            out.failures += [failure] if failure else []
            break
    out.X, out.Vel, out.steps = X, Vel, steps
    out.speed, out.wspeed, out.wfast = watch.speed, watch.wspeed, watch.wfast
    return out


def _verdict_at_cap(X, watch: _SettleWatch, prm: DrapeParams):
    """At the settle cap: settled by the long window (``"long_window"``,
    the window, None) or not (None, the window or None, the failure)."""
    long_window = watch.long_window(X, prm)
    longs = ""
    if long_window is not None:
        if long_window["speed_m_s"] < prm.settle_speed and long_window["excursion_m"] <= prm.settle_excursion:
            return "long_window", long_window, None
        longs = (
            f"; over the last {watch.L}: {long_window['speed_m_s'] * 1000:.2f} mm/s net, "
            f"{long_window['excursion_m'] * 1000:.2f} mm the widest swing"
        )
    where = "" if watch.wfast is None else f", at vertex {watch.wfast}, {X[watch.wfast, 2]:.3f} m high"
    return (
        None,
        long_window,
        (
            f"did not settle within {prm.max_settle_steps} steps (max speed over the last "
            f"{watch.W} substeps {watch.wspeed * 1000:.2f} mm/s{where}{longs})"
        ),
    )


# --------------------------------------------------------------------------
# gates and result
# --------------------------------------------------------------------------
def _gates(X, mesh: _Mesh, sdf: BodySDF, gap_before_weld: float, self_intersections, prm: DrapeParams):
    """The quality gates of the draped garment, the singular values of
    each face's deformation and each vertex's largest stretch."""
    smax, smin = deformation_singular_values(X, mesh.Fw, mesh.Dinv)
    vstretch = np.zeros(mesh.nw)
    np.maximum.at(vstretch, mesh.Fw.ravel(), np.repeat(smax, 3))
    gates = drape_gates.compute_gates(
        X,
        mesh.Fw,
        smax,
        smin,
        sdf.exact_signed_distance,
        seam_gap_before_weld=gap_before_weld,
        seam_pairs=mesh.seams,
        weld=mesh.weld,
        self_intersections=self_intersections,
        seam_tolerance=prm.seam_tolerance,
    )
    return gates, smax, smin, vstretch


def _result(
    mesh: _Mesh,
    given: DrapeParams,
    prm: DrapeParams,
    sew: _Sewn,
    settle: _Settled,
    hinges: int,
    coarse_stats,
    gates,
    smax,
    smin,
    vstretch,
    failures,
    times,
) -> DrapeResult:
    """The garment and its statistics (JSON-able; every figure but the
    times is the same on a rerun)."""
    Xc = np.ascontiguousarray(settle.X, dtype=np.float64)
    stats = {
        "status": "failed" if failures else "ok",
        "failures": list(failures),
        "vertices": int(mesh.nw),
        "faces": int(len(mesh.Fw)),
        "pattern_vertices": int(mesh.n0),
        "seam_pairs": int(len(mesh.seams)),
        "seam_hinges": int(hinges),
        "sew_steps": int(sew.steps),
        "sewn": not sew.failures,
        "settle_steps": int(settle.steps),
        "coarse": coarse_stats,
        "settled": settle.settled_by is not None,
        "settled_by": settle.settled_by,
        "long_window": settle.long_window,
        "untangles": settle.untangles,
        "final_max_speed_m_s": float(settle.speed) if np.isfinite(settle.speed) else None,
        "final_window_speed_m_s": float(settle.wspeed) if np.isfinite(settle.wspeed) else None,
        "final_window_fastest_vertex": settle.wfast,
        "gates": gates,
        "vertices_sha256": hashlib.sha256(Xc.tobytes()).hexdigest(),
        "params": given.to_dict(),
        "thickness_m": float(prm.thickness),
        "strain_limit_passes": int(prm.strain_limit_passes),
        "seconds": {k: round(v, 3) for k, v in times.items()},
    }
    return DrapeResult(
        V=Xc,
        F=np.ascontiguousarray(mesh.Fw),
        vertex_stretch=vstretch,
        face_stretch=smax,
        face_compression=smin,
        stats=stats,
        status=stats["status"],
        failures=list(failures),
        energy=np.asarray(settle.energy),
    )
