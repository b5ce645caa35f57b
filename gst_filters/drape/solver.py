"""Physically based drape of a placed sewing pattern on a body.

Projective dynamics (Bouaziz et al. 2014) with implicit Euler: each substep
solves ``(M/dt^2 + sum w A^T A) x = M/dt^2 y + sum w A^T p`` a few times,
the projections ``p`` (strain, seams) recomputed between solves (local
step), the system matrix constant and factorised once per phase
(SciPy's SuperLU after a METIS nested-dissection ordering, its triangular
solves two halves in parallel).  Contact is handled outside the matrix, as
projections: the body by its signed distance (cloth kept ``clearance``
from the skin, Coulomb friction; edge midpoints kept half of it), the cloth against itself by
vertex-triangle proximity within ``thickness`` (spatial hashing,
:mod:`.collision`).  No vertex moves more than half the thickness in one
substep, so nothing tunnels.

Phases
------
0. **Coarse start** (``coarse_start``, when the pattern carries a coarser
   triangulation of itself): that is draped first, and the garment starts
   on it (:func:`~.pattern_mesh.prolong`) instead of at its placement.
1. **Sew**: the panels start where the pattern placed them; every seam
   pair ``(a, b)`` is a spring whose allowed gap shrinks at ``sew_speed``
   until it is zero; gravity, stretch, bending and contact act throughout.
   The phase ends when the largest seam gap is under ``seam_tolerance``
   (1 mm); if ``max_sew_steps`` pass first the drape has failed.
2. **Weld**: seam pairs become one vertex (the pattern's
   :func:`~gst_filters.drape.placed.weld_map`, never proximity),
   placed at the mean of its copies; hinges across the seams get bending.
3. **Settle**: simulation continues until the stopping rule holds - the
   largest vertex speed, averaged over the last ``settle_window`` (20)
   substeps (net displacement / 0.1 s), stays under ``settle_speed``
   (1 mm/s) for ``settle_steps`` (10) consecutive substeps - or
   ``max_settle_steps`` pass.  The average, because cloth resting on cloth
   chatters: on the 20k-vertex T-shirt two dozen sleeve vertices kept an
   instantaneous speed of 2-4 mm/s for thousands of substeps (a
   three-substep cycle of the contact push, 10-20 um a substep) while none
   of them moved more than 0.08 mm in 0.1 s.  At the cap one more test:
   over the last ``settle_long_window`` (300) substeps (1.5 s) the net
   displacement of every vertex is under ``settle_speed`` times that time
   (1.5 mm) and no vertex went farther than ``settle_excursion`` (2 mm)
   from where it was at the window's start - a bounded swing of cloth on
   cloth, longer than the short window (a 0.2 s swing under the arms of a
   5k T-shirt reads 5-21 mm/s over 0.1 s while it nets 0.02-0.16 mm in
   1.5 s).  That drape has settled (``settled_by`` records which rule);
   otherwise hitting the cap is a failure.  The test only judges the state
   the cap reached, so it never changes a drape's vertices.

Then the quality gates (:mod:`.drape_gates`) are computed; a drape that
fails a gate or hits a step cap has ``status = "failed"`` and, unless
asked otherwise, raises :class:`~gst_filters.errors.DrapeFailedError`.

Every sum is made serially in a fixed order (the loops that run in
parallel, over vertices, edges or triangles, only write their own rows):
the same inputs and seed give the same bytes, whatever the thread count.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np
import scipy.sparse as sp

from gst_filters.errors import BadMeshError, BadParameterError, DrapeFailedError
from gst_filters.drape import gates as drape_gates
from gst_filters.drape.contact import (
    BodyDistances,
    BodySDF,
    ContactCandidates,
    project_body,
    project_edges,
    ring_csr,
    self_contact,
)
from gst_filters.drape.placed import PlacedPattern, prolong, weld_map
from gst_filters.geometry.sparse_solve import factorize
from gst_filters.drape.pd_terms import (
    bending_matrix,
    deformation_singular_values,
    lumped_mass,
    rest_frames,
    rest_offsets,
    strain_limit,
    vertex_corners,
    vertex_triangles,
    strain_matrix,
    strain_project,
)

__all__ = ["DrapeParams", "DrapeResult", "drape", "validate_pattern"]


@dataclass(frozen=True)
class DrapeParams:
    """Parameters of :func:`drape` (SI units).

    Attributes
    ----------
    thickness : float
        cloth-cloth contact distance (m); also twice the largest move of a
        vertex in one substep.
    thickness_per_edge : float
        the cloth-cloth contact distance used is at most this fraction of
        the garment's median rest edge (0: ``thickness`` whatever the mesh).
        Where the edges are not much longer than the thickness, pairs a
        ring or two apart are within it at rest and the cloth-cloth contact
        fights the cloth's own stiffness: the 20k T-shirt (6.0 mm edges)
        at 4 mm settled with 144 crossed faces and did not settle again
        when untangled; at 0.42 x 6.0 = 2.5 mm it untangles and settles.
        The default leaves every garment with edges of 9.5 mm or more
        (the 1.5k-vertex dataset, the 5k T-shirt) at ``thickness``.
    clearance : float
        distance kept between the cloth and the skin (m).
    density : float
        areal density of the cloth (kg/m^2).
    stretch_stiffness : float
        weight of the in-plane strain (stretch and shear) term (N/m).
    bend_stiffness : float
        bending stiffness (N m).
    seam_stiffness : float
        seam spring weight (N/m per pair).
    friction : float
        Coulomb friction coefficient against the body (settle phase).
    sew_friction : float
        friction while the seams are pulled together (default 0: friction
        against the skin locks two seam edges that both rest on the body,
        and holds a sleeve on the arm while its cap is pulled to the
        armhole, stretching it); the settle phase uses ``friction``.
    contact_weight : float
        weight of the proximal contact term relative to ``M/dt^2`` (default
        100; a weak term, e.g. 1, leaves the body's push to the projection
        after the solve, which ratchets the cloth outwards - the T-shirt's
        armholes ended 26 % stretched - and keeps it from settling).
    gravity : float
        m/s^2, along -z.
    dt : float
        substep (s).
    iterations : int
        local/global iterations per substep.
    strain_limit : float
        largest stretch a triangle may keep after a substep (0: no limit):
        triangles stretched further are pulled back to it by a position
        correction after the local/global iterations
        (:func:`~.pd_terms.strain_limit`), the stiff branch of cloth's
        biphasic stretch response.
    strain_limit_passes : int
        Gauss-Seidel passes of that correction each time it is applied, on
        a garment of ``strain_limit_vertices`` vertices or fewer.
    strain_limit_vertices : int
        a garment of n > this many (welded) vertices gets
        ``ceil(strain_limit_passes * sqrt(n / strain_limit_vertices))``
        passes (0: ``strain_limit_passes`` on any mesh).  A pass carries a
        correction about one triangle across the sweep order, and the
        rows of triangles between a long skirt's hem and the shoulders
        that carry it grow with sqrt(n): 10 passes hold the 1.4k gowns'
        shoulders to 1.057 but left the 78k gown at 1.224 and the 11k
        T-shirt on banana at 1.103 (30 passes: 1.080).  The default keeps
        10 on the 1.4k dataset.
    strain_limit_order : str
        the order of the limit's Gauss-Seidel sweep: ``"height"`` from the
        highest triangle at the weld down, ``"mesh"`` the triangle order.
        A hanging garment's load comes down from the shoulders, so a sweep
        from the top carries a correction the whole way down in one pass:
        continued from the same 78k gown state for 400 steps with 73
        passes, the shoulders ended at 1.093 from the top down against
        1.133 in mesh order.
    strain_limit_rounds : int
        after the body contact projection, the limit and the projection
        are alternated this many times (the push out of the body stretches
        cloth lying on a convex part, e.g. the shoulders).
    damping : float
        velocity decay rate (1/s): ``v *= exp(-damping dt)`` each substep.
    sew_speed : float
        rate at which every seam's allowed gap shrinks (m/s).
    seam_tolerance : float
        seams count as closed below this gap (m).
    settle_speed : float
        stopping rule: speed limit (m/s) ...
    settle_window : int
        ... on the speed averaged over this many substeps (1: the
        instantaneous speed) ...
    settle_steps : int
        ... held for this many consecutive substeps.
    min_settle_steps : int
        substeps simulated after welding before the rule is tested.
    max_sew_steps, max_settle_steps : int
        step caps of the two phases (hitting one is a failure, unless the
        long-window test below holds at the settle cap).
    settle_long_window : int
        the window (substeps) of the test made at the settle cap: the
        largest net displacement over it, divided by its time, under
        ``settle_speed`` ... (0: no such test; also none when the cap is
        shorter than the window)
    settle_excursion : float
        ... and no vertex farther than this (m) from its position at the
        window's start at any substep of it: half the contact thickness
        (4 mm), and under the mean distance of a re-drape from a perturbed
        start (2.3-2.8 mm at 5k vertices, docs/evaluation.md).  Measured on
        five 5k drapes that hit the cap (docs/drape.md): 0.07-0.35 mm/s net
        and widest swings of 0.63, 1.07, 1.10, 1.43 and 2.11 mm.
    self_collision : bool
        cloth-cloth contact on (off only for experiments).
    self_collision_passes : int
        Jacobi passes of the cloth-cloth correction per substep.
    self_contact_ring1 : bool
        cloth-cloth contact skips only the triangles a vertex is a corner of
        (True, the default) instead of every triangle within one ring of it:
        around the underarm junction, where four panels meet, the wider skip
        left folded faces untested (5-14 self-intersecting faces there on
        the T-shirts at 1.5k vertices; 0 with this).
    self_contact_near : float
        the distance, as a fraction of the thickness, that a vertex keeps
        from the triangles within one ring of it where the cloth is fine
        against the thickness (a vertex whose rest edges are not all at
        least twice the thickness; elsewhere it keeps the thickness; 0:
        those pairs are not tested there).  A sharp fold (the underarm,
        where four panels meet) brings such a vertex within the thickness
        of a neighbouring triangle at rest; held at the full thickness it
        fought the cloth's stiffness (the 20k T-shirt at 2.5 mm: a
        60-substep cycle at 10 mm/s, never settled), left out the fold went
        through itself.
    contact_inelastic : bool
        the cloth-cloth push of a substep may stop a vertex, not throw it:
        along the push, a pushed vertex keeps at most the velocity it had
        away from the contact before the push, none if it was approaching
        (without it the push displacement became velocity, and a pushed
        layer bounced: the 20k T-shirt's sleeve hem, resting on its other
        layer, kept moving at 3-5 mm/s for thousands of substeps; from that
        state it settled in 65 substeps with this).
    cloth_friction : float
        Coulomb friction of cloth on cloth: a vertex the cloth-cloth
        contact pushed by ``p`` in a substep loses up to ``cloth_friction
        * p / dt`` of its velocity across the push (0: layers slide on each
        other freely, damped only by ``damping``; docs/drape.md).
    self_contact_edges : bool
        cloth-cloth contact also between pairs of edges (that share no
        vertex) whose closest points are interior to both, kept
        ``thickness`` apart after the vertex-triangle pairs: two edges of a
        fold can cross with every vertex outside the other's triangles.
        Only the edges whose ends' rest edges are all at least twice the
        thickness take part (every edge at 1.5k vertices, none on the 20k
        T-shirt: where edges are about the thickness, near pairs are
        within it at rest).  With it 26 of the 37 library styles tried
        drape through every gate on all three sample bodies, against 22
        of 33 without (docs/drape.md).
    edge_contact : bool
        body contact also at the midpoint of every cloth edge, kept half
        the clearance from the skin (so that an edge cannot straddle an arm
        with both ends outside; half, because on a convex body a resting
        edge's midpoint is closer to the skin than its ends by the sagitta),
        while sewing only: after the weld it kept vertices next to the skin
        jittering.
    untangle : int
        the most untangle events of the settle phase (0: none).  When the
        stopping rule is met and the self-intersection test (the
        ``self_intersections`` callback of :func:`drape`) finds intersecting
        faces, their vertices and one ring more are smoothed (umbrella
        operator, ``untangle_iterations`` times by half, one ring wider each
        round, up to ``untangle_rounds`` rounds until no face intersects),
        pushed out of the body, their velocity zeroed, and the settle goes
        on until the rule holds again.  Once two layers have crossed, the
        cloth-cloth contact keeps them crossed (it pushes along the side
        they were on at the start of the substep); after the untangle it
        keeps them apart.  After the last event the gate counts what is
        left.  A drape that settles with no intersecting face is not
        touched.  Only a garment coarse against the thickness it is draped
        with is untangled (median rest edge at least 1.75 times it): at a
        4 mm thickness the 11k T-shirt (8.1 mm edges) settled again and
        passed every gate, the 20k one (6.0 mm) did not settle again (6.6
        mm/s after 3000 steps); with ``thickness_per_edge`` (at most 1/2.4
        of the median edge) every garment qualifies, and the 20k T-shirt
        settles again (docs/drape.md).
    untangle_rounds, untangle_iterations : int
        see ``untangle``.
    untangle_after : int
        also untangle a drape that is still moving at every multiple of
        this many settle steps (with the default cap of 3000: once, at step
        1500; 0: only when the rule is met): crossed layers can keep
        a drape from settling (8 of the 1.5k-vertex drapes still moving at
        step 1500 had crossed faces; untangled there, 4 settled).
    coarse_start : bool
        a pattern that carries a coarser triangulation of itself
        (``PlacedPattern.coarse``, made by the placement for a garment of
        more than 4,500 vertices) is draped at the coarse level first, with
        these parameters (and its own coarse level, if any); the fine
        garment starts on the draped coarse one
        (:func:`~.pattern_mesh.prolong`), closes the seams that the
        interpolation leaves open (a few substeps), is welded and settles
        under the same stopping rule and gates.  The coarse level's own
        verdict does not decide (a coarse state that is still moving is a
        start, not a result); only a coarse level whose seams did not close
        is dropped and the fine garment sews from its placement.  The fine
        garment simulates only its last settling: the 20k T-shirt (from a
        2.5k level) drapes in 82 s instead of 303 s, 833 settle steps
        instead of 2568 (docs/drape.md, "Coarse start").  False: every
        garment sews from its placement.
    sdf_spacing : float
        grid spacing of the body's signed distance (m).
    perturbation : float
        standard deviation (m) of a random displacement of the start
        positions, drawn from ``seed`` (0: none); with a coarse start, of
        the coarsest level's start.
    seed : int
    """

    thickness: float = 0.004
    thickness_per_edge: float = 0.42
    clearance: float = 0.003
    density: float = 0.15
    stretch_stiffness: float = 2000.0
    bend_stiffness: float = 2e-6
    seam_stiffness: float = 2e4
    friction: float = 0.3
    sew_friction: float = 0.0
    contact_weight: float = 100.0
    gravity: float = 9.81
    dt: float = 0.005
    iterations: int = 6
    strain_limit: float = 1.05
    strain_limit_passes: int = 10
    strain_limit_vertices: int = 1500
    strain_limit_order: str = "height"
    strain_limit_rounds: int = 3
    damping: float = 4.0
    sew_speed: float = 0.3
    seam_tolerance: float = 1e-3
    settle_speed: float = 1e-3
    settle_window: int = 20
    settle_steps: int = 10
    min_settle_steps: int = 40
    max_sew_steps: int = 2000
    max_settle_steps: int = 3000
    settle_long_window: int = 300
    settle_excursion: float = 2e-3
    self_collision: bool = True
    self_collision_passes: int = 2
    edge_contact: bool = True
    self_contact_ring1: bool = True
    self_contact_near: float = 0.25
    contact_inelastic: bool = True
    cloth_friction: float = 0.0
    self_contact_edges: bool = True
    untangle: int = 3
    untangle_rounds: int = 4
    untangle_iterations: int = 4
    untangle_after: int = 1500
    coarse_start: bool = True
    sdf_spacing: float = 0.005
    perturbation: float = 0.0
    seed: int = 0

    def __post_init__(self):
        positive = [
            "thickness", "clearance", "density", "stretch_stiffness", "seam_stiffness",
            "gravity", "dt", "sew_speed", "seam_tolerance", "settle_speed", "sdf_spacing", "settle_excursion",
        ]
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise BadParameterError(f"drape parameter '{name}' must be > 0, got {v!r}")
        for name in ["bend_stiffness", "friction", "sew_friction", "cloth_friction", "contact_weight", "damping",
                     "perturbation",
                     "strain_limit", "self_contact_near", "thickness_per_edge"]:
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise BadParameterError(f"drape parameter '{name}' must be >= 0, got {v!r}")
        for name in ["iterations", "settle_steps", "settle_window", "max_sew_steps", "max_settle_steps", "self_collision_passes",
                     "strain_limit_passes", "strain_limit_rounds", "untangle_rounds", "untangle_iterations"]:
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise BadParameterError(f"drape parameter '{name}' must be an integer >= 1, got {v!r}")
        if self.self_contact_near > 1.0:
            raise BadParameterError(
                f"drape parameter 'self_contact_near' must be in [0, 1], got {self.self_contact_near!r}")
        if self.strain_limit_order not in ("mesh", "height"):
            raise BadParameterError(
                f"drape parameter 'strain_limit_order' must be 'mesh' or 'height', got {self.strain_limit_order!r}")
        if 0 < self.strain_limit < 1.0:
            raise BadParameterError(f"drape parameter 'strain_limit' must be 0 (off) or >= 1, got {self.strain_limit!r}")
        for name in ["min_settle_steps", "untangle", "untangle_after", "strain_limit_vertices", "settle_long_window"]:
            v = getattr(self, name)
            if int(v) != v or v < 0:
                raise BadParameterError(f"drape parameter '{name}' must be an integer >= 0, got {v!r}")

    @classmethod
    def from_dict(cls, d: dict) -> "DrapeParams":
        """Parameters from a dict; unknown keys are an error."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise BadParameterError(
                f"unknown drape parameter(s) {', '.join(unknown)}; valid: {', '.join(sorted(names))}"
            )
        return cls(**d)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class DrapeResult:
    """The welded, draped garment and its statistics.

    Attributes
    ----------
    V : (n, 3) float64
        draped vertex positions (welded numbering of :func:`weld_map`).
    F : (m, 3) int64
        triangles (the pattern's faces in the welded numbering).
    vertex_stretch : (n,) float64
        largest stretch ratio of the triangles around each vertex.
    face_stretch, face_compression : (m,) float64
        singular values of each triangle's deformation (rest_uv -> 3D).
    stats : dict
        gate figures, step counts, stage times (JSON-able).
    status : str
        ``"ok"`` or ``"failed"``.
    failures : list of str
    energy : (k,) float64
        total energy after each substep of the settle phase.
    """

    V: np.ndarray
    F: np.ndarray
    vertex_stretch: np.ndarray
    face_stretch: np.ndarray
    face_compression: np.ndarray
    stats: dict
    status: str
    failures: list = field(default_factory=list)
    energy: np.ndarray = field(default_factory=lambda: np.zeros(0))


def validate_pattern(p: PlacedPattern) -> PlacedPattern:
    """Coerce and check a PlacedPattern; raise BadMeshError on a defect."""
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
    return PlacedPattern(uv, X, F, panel, seams, list(p.panel_names), dict(p.meta),
                         coarse=getattr(p, "coarse", None))


class _System:
    """One phase's constant matrix and its factorisation."""

    def __init__(self, n, F, Dinv, area, mass, prm: DrapeParams, K, seam_pairs=None):
        self.n = n
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        self.Dinv = np.ascontiguousarray(Dinv)
        self.R = rest_offsets(self.Dinv)
        self.corners = vertex_corners(n, self.F)
        self.adjacency = (self.corners[0], self.corners[1] // 3)  # vertex -> triangles
        # the strain limit's triangles, in its sweep order (_set_limit_order)
        self.limit_terms = (self.F, self.Dinv, self.R)
        self.limit_adjacency = self.adjacency
        self.contact = ContactCandidates(1e-3)  # cloth-cloth candidates kept between passes
        self.body_known = BodyDistances(n)  # body distances kept between pushes
        self.wa = np.ascontiguousarray(prm.stretch_stiffness * area)
        self.mass = mass
        self.mdt2 = mass / prm.dt**2
        # proximal contact weight: every vertex is pulled towards its own
        # contact projection (itself when free), so the body's reaction
        # enters the global solve (see _step)
        self.wc = prm.contact_weight * self.mdt2
        S = sp.diags(self.mdt2 + self.wc) + strain_matrix(n, F, Dinv, area, prm.stretch_stiffness) + K
        self.K = K.tocsr()
        E = np.sort(np.concatenate([self.F[:, [0, 1]], self.F[:, [1, 2]], self.F[:, [2, 0]]]), axis=1)
        self.edges = np.ascontiguousarray(np.unique(E, axis=0), dtype=np.int64)
        self.edge_contact = ContactCandidates(1e-3)  # cloth-cloth edge pairs kept between passes
        self.contact_edges = None  # the edges of the edge-edge contact (set by drape)
        self.near = None  # each vertex's distance from the triangles one ring away (set by drape)
        self.edge_known = BodyDistances(len(self.edges))  # the same for the edges' midpoints
        self.seams = None
        self.pairs = None
        if seam_pairs is not None and len(seam_pairs):
            a, b = seam_pairs[:, 0], seam_pairs[:, 1]
            w = prm.seam_stiffness
            ones = np.full(len(a), w)
            Wm = sp.csc_matrix(
                (np.concatenate([ones, ones, -ones, -ones]),
                 (np.concatenate([a, b, a, b]), np.concatenate([a, b, b, a]))),
                shape=(n, n),
            )
            S = S + Wm
            self.seams = (a, b, w)
            self.pairs = np.ascontiguousarray(seam_pairs, dtype=np.int64)
        # SuperLU after METIS's two-way nested dissection, symmetric mode,
        # the triangular solves of the two halves in parallel (sparse_solve's
        # "splu" backend; S is SPD): 5.8-7 ms a solve of the 20k-vertex
        # T-shirt, against 12.3 ms with RCM + MMD and 29 ms with MMD alone,
        # which filled the factor to 3.6M entries in this mesher's vertex
        # order.  Never the
        # optional CHOLMOD here: a drape's bytes must not depend on which
        # extras are installed.
        self.lu = factorize(sp.csc_matrix(S), "splu", repeated=True)


def _set_limit_order(sysm, X, order):
    """The strain limit's Gauss-Seidel sweep order (DrapeParams.strain_limit_order):
    ``"mesh"`` the triangle order, ``"height"`` the triangles from the
    highest centroid in ``X`` down (ties in triangle order)."""
    if order == "mesh":
        return
    z = X[sysm.F, 2].sum(axis=1)
    perm = np.argsort(-z, kind="stable")
    F = np.ascontiguousarray(sysm.F[perm])
    sysm.limit_terms = (F, np.ascontiguousarray(sysm.Dinv[perm]), np.ascontiguousarray(sysm.R[perm]))
    sysm.limit_adjacency = vertex_triangles(X.shape[0], F)


def _cap(Z, Xprev, limit, pairs=None):
    """Limit every vertex's move in the substep to ``limit`` (contact safety).

    The two vertices of a seam pair get the same (smaller) scale, so that the
    cap never pulls an almost closed seam apart again."""
    d = Z - Xprev
    L = np.sqrt(np.einsum("ij,ij->i", d, d))
    over = L > limit
    if not over.any():
        return
    sc = np.ones(len(Z))
    sc[over] = limit / L[over]
    if pairs is not None:
        for _ in range(2):  # a vertex on two seams (a corner): twice is enough
            m = np.minimum(sc[pairs[:, 0]], sc[pairs[:, 1]])
            np.minimum.at(sc, pairs[:, 0], m)
            np.minimum.at(sc, pairs[:, 1], m)
    sel = sc < 1.0
    Z[sel] = Xprev[sel] + d[sel] * sc[sel, None]


def _step(X, Vel, sysm: _System, prm: DrapeParams, sdf: BodySDF, weld, ring, cell, seam_target=None,
          self_collision=None):
    """One implicit-Euler substep; returns new X, Vel, strain energy."""
    dt = prm.dt
    Xprev = X
    Y = X + dt * Vel
    Y[:, 2] -= dt * dt * prm.gravity
    MY = sysm.mdt2[:, None] * Y
    Z = Y.copy()
    limit = 0.5 * prm.thickness
    e_strain = 0.0
    for _ in range(prm.iterations):
        # contact as a proximal term: P is the current iterate with every
        # vertex closer than the clearance pushed out along the distance
        # gradient; the solve is pulled towards P with weight wc, so the
        # body's normal reaction is part of the global step (projecting only
        # after the solve lets a stiff cloth slide down the body rigidly)
        P = Z.copy()
        if prm.edge_contact and seam_target is not None:
            # edge midpoints only while sewing: after the weld the edge term
            # kept a few vertices next to the skin jittering (dress_shift:
            # 15 mm/s after 1500 steps with it, settled after 700 without)
            project_edges(P, sysm.edges, sdf, 0.5 * prm.clearance, pairs=sysm.pairs, known=sysm.edge_known)
        project_body(P, Xprev, sdf, prm.clearance, known=sysm.body_known)
        rhs = MY + sysm.wc[:, None] * P
        e_strain = strain_project(Z, sysm.F, sysm.Dinv, sysm.wa, rhs, sysm.corners)
        if sysm.seams is not None:
            a, b, w = sysm.seams
            d = Z[a] - Z[b]
            L = np.sqrt(np.einsum("ij,ij->i", d, d))
            s = np.where(L > seam_target, seam_target / np.maximum(L, 1e-300), 1.0)
            p = d * s[:, None]
            np.add.at(rhs, a, w * p)
            np.add.at(rhs, b, -w * p)
        Z = sysm.lu.solve(rhs)
        _cap(Z, Xprev, limit, sysm.pairs)
    # strain limiting after the weld only: while sewing, the seam springs
    # must be able to stretch the cloth next to a seam (with the limit on,
    # seams stayed 1.5-4 mm open)
    limiting = prm.strain_limit > 0 and seam_target is None
    if limiting:
        strain_limit(Z, *sysm.limit_terms, prm.strain_limit, prm.strain_limit_passes, sysm.limit_adjacency)
    Zsc = None
    if prm.self_collision if self_collision is None else self_collision:
        if prm.contact_inelastic:
            Zsc = Z.copy()
        for _ in range(prm.self_collision_passes):
            if self_contact(Z, Xprev, sysm.F, weld, ring, prm.thickness, cell, prm.self_contact_ring1,
                            candidates=sysm.contact, edges=sysm.contact_edges if prm.self_contact_edges else None,
                            edge_candidates=sysm.edge_contact, near=sysm.near) == 0:
                break
        if Zsc is not None:
            push = Z - Zsc
    mu = prm.friction if seam_target is None else prm.sew_friction
    if prm.edge_contact and seam_target is not None:
        # hard edge contact while the seams drag the panels over the body
        # (where edges would otherwise be pulled through an arm); a push of
        # resting edges after the weld keeps the cloth from settling
        project_edges(Z, sysm.edges, sdf, 0.5 * prm.clearance, pairs=sysm.pairs, known=sysm.edge_known)
    project_body(Z, Xprev, sdf, prm.clearance, mu, apply_friction=mu > 0, known=sysm.body_known)
    if limiting:
        # the body's push stretches cloth that lies on a convex part (the
        # shoulders): alternate the limit and the push so that the substep
        # ends both out of the body and within the limit
        for _ in range(prm.strain_limit_rounds):
            if strain_limit(Z, *sysm.limit_terms, prm.strain_limit, prm.strain_limit_passes, sysm.limit_adjacency) == 0:
                break  # nothing was over the limit after the last push: done
            project_body(Z, Xprev, sdf, prm.clearance, known=sysm.body_known)
        # and the limit last: what it moves is a fraction of a millimetre,
        # well within the clearance (ending on the push left the heavy
        # gowns' shoulders at 1.100-1.108)
        strain_limit(Z, *sysm.limit_terms, prm.strain_limit, prm.strain_limit_passes, sysm.limit_adjacency)
    _cap(Z, Xprev, limit, sysm.pairs)
    Vel = (Z - Xprev) / dt
    if Zsc is not None:
        _inelastic(Vel, Zsc, push, Xprev, dt, prm.cloth_friction)
    Vel *= np.exp(-prm.damping * dt)
    return Z, Vel, e_strain


def _inelastic(Vel, Zsc, push, Xprev, dt, friction: float = 0.0):
    """The cloth-cloth push of a substep may stop a vertex, not throw it (in
    place): along each pushed vertex's push direction its velocity is at
    most what it had before the push (``Zsc - Xprev`` over dt), or 0 where
    that was towards the contact.  With ``friction`` mu the velocity across
    the push then loses up to ``mu |push| / dt`` (Coulomb: the push is the
    normal impulse per mass)."""
    L = np.sqrt(np.einsum("ij,ij->i", push, push))
    idx = np.flatnonzero(L > 0)
    if len(idx) == 0:
        return
    nrm = push[idx] / L[idx, None]
    free = np.einsum("ij,ij->i", Zsc[idx] - Xprev[idx], nrm) / dt
    vn = np.einsum("ij,ij->i", Vel[idx], nrm)
    over = vn - np.maximum(free, 0.0)
    sel = over > 0
    Vel[idx[sel]] -= over[sel, None] * nrm[sel]
    if friction > 0:
        v = Vel[idx]
        tang = v - np.einsum("ij,ij->i", v, nrm)[:, None] * nrm
        tl = np.sqrt(np.einsum("ij,ij->i", tang, tang))
        cut = np.minimum(1.0, friction * L[idx] / dt / np.maximum(tl, 1e-300))
        Vel[idx] -= cut[:, None] * tang


#: the untangle runs when the garment's median rest edge is at least this
#: many times the thickness used (DrapeParams.untangle): at 4 mm the 11k
#: T-shirt (8.1 mm edges, 2.0 x) settled again after it, the 20k one (6.0
#: mm, 1.5 x) did not; the thickness from the mesh (thickness_per_edge)
#: keeps every garment at 2.4 x or more
_UNTANGLE_EDGES = 1.75


def _untangle(X, Vel, F, mask, ring, find, sdf, prm: DrapeParams):
    """Smooth the crossed faces of a settled drape apart (in place).

    ``mask``: the faces that intersect another face; ``find (X, F) -> mask``
    tests again after each round.  Returns (rounds, faces left, vertices
    moved, largest move in m)."""
    rp, ri = ring
    deg = np.diff(rp).astype(np.float64) - 1.0  # the ring holds the vertex itself
    rows = np.repeat(np.arange(len(X)), np.diff(rp))
    X0 = X.copy()
    touched = np.zeros(len(X), dtype=bool)
    rounds = 0
    while mask.any() and rounds < prm.untangle_rounds:
        rounds += 1
        sel = np.zeros(len(X), dtype=bool)
        sel[F[mask].ravel()] = True
        for _ in range(rounds):  # one ring more each round
            sel = np.bincount(rows, weights=sel[ri].astype(np.float64), minlength=len(X)) > 0
        idx = np.flatnonzero(sel)
        for _ in range(prm.untangle_iterations):
            S = np.zeros_like(X)
            for k in range(3):
                S[:, k] = np.bincount(rows, weights=X[ri, k], minlength=len(X))
            avg = (S[idx] - X[idx]) / deg[idx, None]
            X[idx] = 0.5 * X[idx] + 0.5 * avg
        project_body(X, X.copy(), sdf, prm.clearance)
        touched |= sel
        mask = np.asarray(find(X, F), dtype=bool)
    Vel[touched] = 0.0
    moved = np.sqrt(np.einsum("ij,ij->i", X - X0, X - X0))
    return rounds, int(mask.sum()), int(np.count_nonzero(moved)), float(moved.max())


def _energy(X, Vel, sysm: _System, e_strain, prm: DrapeParams):
    kin = 0.5 * float(np.sum(sysm.mass * np.einsum("ij,ij->i", Vel, Vel)))
    pot = float(np.sum(sysm.mass * X[:, 2])) * prm.gravity
    bend = 0.5 * float(np.einsum("ij,ij->", X, sysm.K @ X))
    return kin + pot + bend + e_strain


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
    prm = params or DrapeParams()
    t_all = time.perf_counter()
    times = {}
    p = validate_pattern(pattern)
    if not isinstance(prm.coarse_start, (bool, np.bool_)):
        raise BadParameterError(f"drape parameter 'coarse_start' must be true or false, got {prm.coarse_start!r}")
    n0 = len(p.placed)
    F0 = p.faces
    seams = p.seam_pairs

    t0 = time.perf_counter()
    if sdf is None:
        sdf = BodySDF(body_V, body_F, spacing=prm.sdf_spacing)
    times["body_sdf"] = time.perf_counter() - t0

    # --- set-up: rest frames, welded numbering, contact neighbourhoods
    t0 = time.perf_counter()
    Dinv, area = rest_frames(p.rest_uv, F0)
    weld = weld_map(n0, seams)
    nw = int(weld.max()) + 1
    Fw = weld[F0]
    ring = ring_csr(nw, Fw)
    rest_edges = np.concatenate([
        np.linalg.norm(p.rest_uv[F0[:, i]] - p.rest_uv[F0[:, (i + 1) % 3]], axis=1) for i in range(3)
    ])
    # the contact thickness of this mesh (DrapeParams.thickness_per_edge);
    # prm is the parameters as run, ``params`` in the statistics as given
    given = prm
    median_edge = float(np.median(rest_edges))
    if prm.thickness_per_edge > 0 and prm.thickness_per_edge * median_edge < prm.thickness:
        prm = replace(prm, thickness=prm.thickness_per_edge * median_edge)
    # hash cells about the size of a triangle's grown box: a vertex reads
    # only its own cell, so larger cells mean more candidates to reject
    # (32 mm cells: 92 ms a pass on the 20k T-shirt; 13 mm: 27 ms), smaller
    # ones more cells per triangle.  The cell size never changes a result:
    # a vertex meets the same triangles in the same order.
    cell = float(rest_edges.max()) + prm.thickness
    # edge-edge contact where the cloth is coarse against the thickness:
    # the edges whose ends' rest edges are all at least twice the thickness
    # (collision.self_contact; on the 20k T-shirt, 6 mm edges against 4 mm,
    # pairs two rings apart kept the drape from settling: 23 mm/s after 800
    # steps)
    edge_scale = np.full(nw, np.inf)  # shortest rest edge at each welded vertex
    m0 = len(F0)
    for i in range(3):
        np.minimum.at(edge_scale, Fw[:, i], rest_edges[i * m0:(i + 1) * m0])
        np.minimum.at(edge_scale, Fw[:, (i + 1) % 3], rest_edges[i * m0:(i + 1) * m0])
    coarse = edge_scale >= 2.0 * prm.thickness
    # the strain limit's passes for this mesh (DrapeParams.strain_limit_vertices)
    if 0 < prm.strain_limit_vertices < nw:
        prm = replace(prm, strain_limit_passes=int(np.ceil(
            prm.strain_limit_passes * np.sqrt(nw / prm.strain_limit_vertices))))
    mass0 = lumped_mass(n0, F0, area, prm.density)
    K0, _ = bending_matrix(n0, p.rest_uv, F0, np.arange(n0), prm.bend_stiffness)
    sys0 = _System(n0, F0, Dinv, area, mass0, prm, K0, seam_pairs=seams)
    sys0.contact_edges = sys0.edges[coarse[weld[sys0.edges]].all(axis=1)]
    near = np.where(coarse, prm.thickness, prm.self_contact_near * prm.thickness)
    sys0.near = near[weld]
    times["factor_sew"] = time.perf_counter() - t0

    # --- the coarse start: the coarse level drapes first, the fine garment
    # starts on it (DrapeParams.coarse_start)
    coarse_stats = None
    X = None
    if prm.coarse_start and p.coarse is not None:
        t0 = time.perf_counter()
        cprog = None if progress is None else (lambda ph, st, info: progress("coarse " + ph, st, info))
        rc = drape(p.coarse, body_V, body_F, given, sdf=sdf, self_intersections=self_intersections,
                   raise_on_failure=False, progress=cprog)
        used = bool(rc.stats["sewn"])
        if used:
            X = prolong(p, p.coarse, rc.V)
        coarse_stats = {
            "used": used, "vertices": rc.stats["vertices"], "status": rc.status,
            "failures": list(rc.failures), "sew_steps": rc.stats["sew_steps"],
            "settle_steps": rc.stats["settle_steps"], "stretch_max": rc.stats["gates"]["stretch_max"],
            "vertices_sha256": rc.stats["vertices_sha256"], "coarse": rc.stats.get("coarse"),
        }
        times["coarse"] = time.perf_counter() - t0
    if X is None:
        X = p.placed.copy()
        if prm.perturbation > 0:
            rng = np.random.default_rng(prm.seed)
            X += rng.normal(scale=prm.perturbation, size=X.shape)
    project_body(X, X.copy(), sdf, prm.clearance)
    Vel = np.zeros_like(X)
    failures = []

    # --- phase 1: sew
    t0 = time.perf_counter()
    if len(seams):
        g0 = np.linalg.norm(X[seams[:, 0]] - X[seams[:, 1]], axis=1)
    else:
        g0 = np.zeros(0)
    sew_steps = 0
    sewn = True
    gap = float(g0.max()) if len(g0) else 0.0
    while len(seams):
        target = np.maximum(g0 - prm.sew_speed * prm.dt * (sew_steps + 1), 0.0)
        # once every target is 0, the last millimetres are closed without
        # cloth-cloth contact: the two seam allowances are pressed together
        # there, and contact with a neighbour of the partner vertex (not a
        # topological neighbour until the weld) would hold the seam open
        closing = not target.any()
        X, Vel, _ = _step(X, Vel, sys0, prm, sdf, weld, ring, cell, seam_target=target,
                          self_collision=prm.self_collision and not closing)
        sew_steps += 1
        gaps = np.linalg.norm(X[seams[:, 0]] - X[seams[:, 1]], axis=1)
        gap = float(gaps.max())
        if progress is not None and sew_steps % 50 == 0:
            progress("sew", sew_steps, {"seam_gap_m": gap})
        if not target.any() and gap < prm.seam_tolerance:
            break
        if sew_steps >= prm.max_sew_steps:
            sewn = False
            failures.append(
                f"seams did not close within {prm.max_sew_steps} sew steps (largest gap {gap * 1000:.2f} mm)"
            )
            break
    times["sew"] = time.perf_counter() - t0
    gap_before_weld = gap

    # --- phase 2: weld by the pattern's seam pairs
    t0 = time.perf_counter()
    cnt = np.bincount(weld, minlength=nw).astype(np.float64)
    Xw = np.zeros((nw, 3))
    Vw = np.zeros((nw, 3))
    np.add.at(Xw, weld, X)
    np.add.at(Vw, weld, Vel)
    Xw /= cnt[:, None]
    Vw /= cnt[:, None]
    massw = lumped_mass(nw, Fw, area, prm.density)
    Kw, hinges = bending_matrix(nw, p.rest_uv, F0, weld, prm.bend_stiffness)
    sys1 = _System(nw, Fw, Dinv, area, massw, prm, Kw)
    sys1.contact_edges = sys1.edges[coarse[sys1.edges].all(axis=1)]
    sys1.near = near
    _set_limit_order(sys1, Xw, prm.strain_limit_order)
    ident = np.arange(nw)
    times["factor_settle"] = time.perf_counter() - t0

    # --- phase 3: settle
    t0 = time.perf_counter()
    energy = []
    calm = 0
    settle_steps = 0
    settled = False
    speed = np.inf
    wspeed = np.inf
    wfast = None  # the vertex of that largest averaged speed
    X, Vel = Xw, Vw
    W = int(prm.settle_window)
    # ring buffer: slot k % W holds the positions after substep k (0: the weld)
    ring_x = np.empty((W, nw, 3))
    ring_x[0] = X
    # the long window of the test at the cap: positions at its start and
    # each vertex's largest squared distance from them since
    L = int(prm.settle_long_window)
    long_start = prm.max_settle_steps - L if 0 < L <= prm.max_settle_steps else -1
    x_long = X.copy() if long_start == 0 else None
    exc2 = np.zeros(nw) if long_start == 0 else None
    long_window = None
    settled_by = None
    untangles = []
    # untangle only a mesh coarse against the thickness (_UNTANGLE_EDGES)
    can_untangle = (self_intersections is not None
                    and median_edge >= _UNTANGLE_EDGES * prm.thickness)
    if not failures:
        while True:
            X, Vel, es = _step(X, Vel, sys1, prm, sdf, ident, ring, cell)
            settle_steps += 1
            energy.append(_energy(X, Vel, sys1, es, prm))
            speed = float(np.sqrt(np.einsum("ij,ij->i", Vel, Vel).max())) / np.exp(-prm.damping * prm.dt)
            slot = settle_steps % W
            if settle_steps >= W:
                d = X - ring_x[slot]
                dd = np.einsum("ij,ij->i", d, d)
                wfast = int(dd.argmax())
                wspeed = float(np.sqrt(dd[wfast])) / (W * prm.dt)
            ring_x[slot] = X
            if x_long is not None:
                d = X - x_long
                np.maximum(exc2, np.einsum("ij,ij->i", d, d), out=exc2)
            elif settle_steps == long_start:
                x_long = X.copy()
                exc2 = np.zeros(nw)
            calm = calm + 1 if wspeed < prm.settle_speed else 0
            if progress is not None and settle_steps % 50 == 0:
                progress("settle", settle_steps, {"max_speed_m_s": speed, "window_speed_m_s": wspeed})
            rule = settle_steps >= prm.min_settle_steps and calm >= prm.settle_steps
            stalled = (prm.untangle_after > 0 and settle_steps % prm.untangle_after == 0
                       and settle_steps < prm.max_settle_steps)
            if rule or stalled:
                if can_untangle and len(untangles) < prm.untangle:
                    mask = np.asarray(self_intersections(X, Fw), dtype=bool)
                    if mask.any():
                        faces = int(np.count_nonzero(mask))
                        rounds, left, moved, dmax = _untangle(X, Vel, Fw, mask, ring, self_intersections, sdf, prm)
                        untangles.append({"step": settle_steps, "faces": faces, "rounds": rounds,
                                          "faces_left": left, "vertices_moved": moved, "max_move_m": dmax})
                        if progress is not None:
                            progress("untangle", settle_steps, {"faces": faces, "faces_left": left,
                                                                "max_move_m": dmax})
                        calm = 0
                        continue
            if rule:
                settled, settled_by = True, "speed"
                break
            if settle_steps >= prm.max_settle_steps:
                longs = ""
                if x_long is not None:
                    d = X - x_long
                    d2 = np.einsum("ij,ij->i", d, d)
                    lfast = int(d2.argmax())
                    long_window = {
                        "substeps": L, "speed_m_s": float(np.sqrt(d2[lfast])) / (L * prm.dt),
                        "fastest_vertex": lfast, "excursion_m": float(np.sqrt(exc2.max())),
                        "widest_vertex": int(exc2.argmax()),
                    }
                    if (long_window["speed_m_s"] < prm.settle_speed
                            and long_window["excursion_m"] <= prm.settle_excursion):
                        settled, settled_by = True, "long_window"
                        break
                    longs = (f"; over the last {L}: {long_window['speed_m_s'] * 1000:.2f} mm/s net, "
                             f"{long_window['excursion_m'] * 1000:.2f} mm the widest swing")
                where = "" if wfast is None else (
                    f", at vertex {wfast}, {X[wfast, 2]:.3f} m high")
                failures.append(
                    f"did not settle within {prm.max_settle_steps} steps (max speed over the last "
                    f"{W} substeps {wspeed * 1000:.2f} mm/s{where}{longs})"
                )
                break
    times["settle"] = time.perf_counter() - t0

    # --- gates
    t0 = time.perf_counter()
    smax, smin = deformation_singular_values(X, Fw, Dinv)
    vstretch = np.zeros(nw)
    np.maximum.at(vstretch, Fw.ravel(), np.repeat(smax, 3))
    gates = drape_gates.compute_gates(
        X, Fw, smax, smin, sdf.exact_signed_distance, seam_gap_before_weld=gap_before_weld,
        seam_pairs=seams, weld=weld, self_intersections=self_intersections,
        seam_tolerance=prm.seam_tolerance,
    )
    failures += drape_gates.gate_failures(gates)
    times["gates"] = time.perf_counter() - t0
    times["total"] = time.perf_counter() - t_all

    Xc = np.ascontiguousarray(X, dtype=np.float64)
    stats = {
        "status": "failed" if failures else "ok",
        "failures": list(failures),
        "vertices": int(nw),
        "faces": int(len(Fw)),
        "pattern_vertices": int(n0),
        "seam_pairs": int(len(seams)),
        "seam_hinges": int(hinges),
        "sew_steps": int(sew_steps),
        "sewn": bool(sewn),
        "settle_steps": int(settle_steps),
        "coarse": coarse_stats,
        "settled": bool(settled),
        "settled_by": settled_by,
        "long_window": long_window,
        "untangles": untangles,
        "final_max_speed_m_s": float(speed) if np.isfinite(speed) else None,
        "final_window_speed_m_s": float(wspeed) if np.isfinite(wspeed) else None,
        "final_window_fastest_vertex": wfast,
        "gates": gates,
        "vertices_sha256": hashlib.sha256(Xc.tobytes()).hexdigest(),
        "params": given.to_dict(),
        "thickness_m": float(prm.thickness),
        "strain_limit_passes": int(prm.strain_limit_passes),
        "seconds": {k: round(v, 3) for k, v in times.items()},
    }
    result = DrapeResult(
        V=Xc, F=np.ascontiguousarray(Fw), vertex_stretch=vstretch, face_stretch=smax,
        face_compression=smin, stats=stats, status=stats["status"], failures=list(failures),
        energy=np.asarray(energy),
    )
    if failures and raise_on_failure:
        raise DrapeFailedError("drape failed: " + "; ".join(failures))
    return result
