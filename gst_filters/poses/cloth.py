"""A welded garment as cloth on a moving body: the drape's simulator driven
by a motion.

The garment's rest shape is the garment itself as given (fitted on the
body in the A-pose): each triangle's rest is its own 3D shape laid flat, so
the stretch of a posed frame is measured against the fitted garment and its
seams are welded already (they cannot open).  The cloth terms, contact and
substep are the drape's (:mod:`gst_filters.drape.system`).

The motion is simulated in the frame of the body's root bone (its pelvis):
the root's travel and turn enter as the fictitious forces of that frame
(translation, Coriolis, centrifugal and Euler terms), so a walk at 1.2 m/s
costs nothing against the drape's per-substep move limit while a hard stop
still swings the skirt on and a turn still flares it.  The body's own
movement within that frame (legs, arms, torso) moves the body under the
cloth frame by frame (a new signed distance each frame); cloth lying on the
skin is carried with it (by the garment's skinning weights, fully within
``carry_near`` of the skin, fading to nothing at ``carry_far``), the rest
follows from inertia, gravity and contact.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from gst_filters.drape.contact import BodyDistances, BodySDF, ContactCandidates, project_body, ring_csr
from gst_filters.drape.params import DrapeParams
from gst_filters.drape.pd_terms import (
    bending_matrix,
    deformation_singular_values,
    lumped_mass,
    rest_frames,
    strain_limit,
    strain_matrix,
    strain_project,
    strain_work,
    vertex_corners,
)
from gst_filters.drape.system import PhaseSystem, set_limit_order, substep
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.geometry.sparse_solve import factorize
from gst_filters.poses.skinning import blended_transforms

__all__ = [
    "Cloth",
    "cloth_from_garment",
    "rotation_log",
    "fictitious",
    "carry",
    "settle",
    "push_out",
    "relax",
    "unstretch",
    "frame_gates",
]


#: :func:`unstretch`'s Chebyshev acceleration (Wang 2015, "A Chebyshev
#: semi-iterative approach for accelerating projective and position-based
#: dynamics"): the spectral radius is read from how fast the first
#: ``UNSTRETCH_PLAIN`` plain steps shrink, at most ``UNSTRETCH_RHO`` (on a
#: T-shirt with its arms raised, 50 accelerated steps leave as few
#: triangles over the stretch limit as 300 plain ones)
UNSTRETCH_PLAIN = 4
UNSTRETCH_RHO = 0.99
#: :func:`unstretch` stops once its strain energy has fallen by less than
#: this share over the last ``UNSTRETCH_WINDOW`` steps
UNSTRETCH_STALL = 0.01
UNSTRETCH_WINDOW = 10
#: how deep inside the body (m) a step of :func:`unstretch` may take a
#: vertex before the step is refused for that vertex
UNSTRETCH_DEEP = 0.004

#: how far from the skin the push at the end of a substep puts the cloth (m)
END_PUSH = 0.001
#: the skin (m) of the cloth-cloth candidate lists kept between passes
#: (:class:`~gst_filters.drape.contact.ContactCandidates`; the same pairs, in
#: the same order, whatever the skin): cloth on a moving body, or settling
#: from a skinned pose, moves millimetres a substep, which makes the drape's
#: 1 mm lists stale at every pass (the 18k dress in `dance`, `fast`: 35.4 s
#: with 1 mm, 27.7 s with 3 mm, 26.6 s with 2 mm, the same bytes)
CONTACT_SKIN = 0.003


@dataclass
class Cloth:
    """A welded garment ready to simulate.

    Attributes
    ----------
    V0 : (n, 3) the garment as given (its rest shape).
    F : (m, 3) triangles.
    Dinv, area : the triangles' rest frames and areas.
    system : PhaseSystem (factorised), or None for a rest shape only
        (:func:`unstretch`, :func:`vertex_stretch`; ``simulate=False`` of
        :func:`cloth_from_garment`).
    ring : the 1-ring CSR; cell : the cloth-cloth hash cell.
    prm : the drape parameters as run on this mesh.
    work : :func:`unstretch`'s ``(corners, strain buffers, body distances
        known)``, the system's own where there is one.
    """

    V0: np.ndarray
    F: np.ndarray
    Dinv: np.ndarray
    area: np.ndarray
    system: PhaseSystem | None
    ring: tuple
    cell: float
    prm: DrapeParams
    work: tuple = ()
    #: the factorised matrices of :func:`unstretch`, by step length
    unstretch_factors: dict = field(default_factory=dict)

    @property
    def sim(self) -> PhaseSystem:
        """The factorised system (a cloth made with ``simulate=False`` has none)."""
        if self.system is None:
            raise BadParameterError("cloth: a rest shape only (simulate=False) cannot be simulated")
        return self.system


def _flat_triangles(V, F):
    """(3m, 2) every triangle laid flat in its own plane (counter-clockwise),
    vertex ``3t + k`` the ``k``-th corner of triangle ``t``."""
    P0, P1, P2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    e1 = P1 - P0
    e2 = P2 - P0
    L1 = np.linalg.norm(e1, axis=1)
    n = np.cross(e1, e2)
    A2 = np.linalg.norm(n, axis=1)
    if np.any(L1 <= 1e-12) or np.any(A2 <= 1e-14):
        bad = int(np.flatnonzero((L1 <= 1e-12) | (A2 <= 1e-14))[0])
        raise BadMeshError(f"garment: triangle {bad} is degenerate (zero area); the cloth needs a rest shape")
    x2 = np.einsum("ij,ij->i", e2, e1) / L1
    y2 = A2 / L1
    U = np.zeros((len(F), 3, 2))
    U[:, 1, 0] = L1
    U[:, 2, 0] = x2
    U[:, 2, 1] = y2
    return U.reshape(-1, 2)


def cloth_from_garment(V, F, params: DrapeParams | None = None, *, simulate: bool = True) -> Cloth:
    """The cloth of a welded garment mesh, its rest shape its own.

    Parameters
    ----------
    V : (n, 3) float, F : (m, 3) int
        the garment (metres), every vertex on a triangle.
    params : DrapeParams, optional
        the cloth, contact and substep settings (the drape's defaults).
    simulate : bool
        False: the rest shape only, without the simulator's factorised
        system (what :func:`unstretch` reads, at a tenth of the set-up).
    """
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise BadMeshError(f"garment: expected (n,3) vertices and (m,3) faces, got {V.shape} and {F.shape}")
    n = len(V)
    if F.min() < 0 or F.max() >= n or np.bincount(F.ravel(), minlength=n).min() == 0:
        raise BadMeshError("garment: a face names a missing vertex or a vertex is on no face")
    prm = params or DrapeParams()
    U = _flat_triangles(V, F)
    F0 = np.arange(3 * len(F), dtype=np.int64).reshape(-1, 3)
    Dinv, area = rest_frames(U, F0)
    weld = F.ravel()
    edges = np.concatenate([np.linalg.norm(V[F[:, i]] - V[F[:, (i + 1) % 3]], axis=1) for i in range(3)])
    median_edge = float(np.median(edges))
    if prm.thickness_per_edge > 0 and prm.thickness_per_edge * median_edge < prm.thickness:
        prm = prm.replace(thickness=prm.thickness_per_edge * median_edge)
    if 0 < prm.strain_limit_vertices < n:
        prm = prm.replace(
            strain_limit_passes=int(np.ceil(prm.strain_limit_passes * np.sqrt(n / prm.strain_limit_vertices)))
        )
    edge_scale = np.full(n, np.inf)
    m = len(F)
    for i in range(3):
        np.minimum.at(edge_scale, F[:, i], edges[i * m : (i + 1) * m])
        np.minimum.at(edge_scale, F[:, (i + 1) % 3], edges[i * m : (i + 1) * m])
    cell = float(edges.max()) + prm.thickness
    if not simulate:
        work = (vertex_corners(n, F), strain_work(F), BodyDistances(n))
        return Cloth(V0=V, F=F, Dinv=Dinv, area=area, system=None, ring=(), cell=cell, prm=prm, work=work)
    coarse = edge_scale >= 2.0 * prm.thickness
    mass = lumped_mass(n, F, area, prm.density)
    K, _ = bending_matrix(n, U, F0, weld, prm.bend_stiffness)
    system = PhaseSystem(n, F, Dinv, area, mass, prm, K)
    system.contact = ContactCandidates(CONTACT_SKIN)
    system.edge_contact = ContactCandidates(CONTACT_SKIN)
    system.contact_edges = system.edges[coarse[system.edges].all(axis=1)]
    system.near = np.where(coarse, prm.thickness, prm.self_contact_near * prm.thickness)
    set_limit_order(system, V, prm.strain_limit_order)
    work = (system.corners, system.strain_work, system.body_known)
    return Cloth(V0=V, F=F, Dinv=Dinv, area=area, system=system, ring=ring_csr(n, F), cell=cell, prm=prm, work=work)


def rotation_log(R):
    """Axis-angle vector of a rotation matrix."""
    c = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    a = np.arccos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = np.sin(a)
    if s < 1e-9:
        return 0.5 * w
    return a / (2.0 * s) * w


def fictitious(X, Vel, R, omega, alpha, acc, gravity: float):
    """(n, 3) the acceleration besides the simulator's own gravity (along
    -z) of cloth at ``X`` moving at ``Vel`` in a frame turned by ``R``:
    the world's gravity in frame axes less the simulator's, minus the
    frame's own acceleration, Coriolis, Euler and centrifugal terms."""
    g = np.array([0.0, 0.0, -gravity])
    a = (R.T @ g - g) - acc
    out = np.broadcast_to(a, X.shape).copy()
    if np.any(omega) or np.any(alpha):
        out -= 2.0 * np.cross(omega, Vel)
        out -= np.cross(alpha, X)
        out -= np.cross(omega, np.cross(omega, X))
    return out


def carry(X, Vel, dist, bones, weights, T_from, T_to, near: float, far: float, free_share: float = 0.0):
    """Cloth moved with the skin between two body poses, in place.

    Every vertex moves by its blended skinning transform from ``T_from`` to
    ``T_to`` (dual quaternions), times its share ``c``: 1 within ``near``
    of the skin (``dist``), fading linearly to ``free_share`` at ``far``
    and beyond.  Its velocity turns with the carry's rotation (a velocity
    relative to the moving skin stays relative to it).  Returns ``c``."""
    if far <= near:
        raise BadParameterError(f"cloth carry: far ({far}) must exceed near ({near})")
    s = np.clip((far - dist) / (far - near), 0.0, 1.0)
    c = free_share + (1.0 - free_share) * s
    sel = np.flatnonzero(c > 0)
    if len(sel) == 0:
        return c
    Ma = blended_transforms(bones[sel], weights[sel], T_from, "dqs")
    Mb = blended_transforms(bones[sel], weights[sel], T_to, "dqs")
    # back to the A-pose by Ma's inverse (rigid), then forward by Mb
    Ra, ta = Ma[:, :, :3], Ma[:, :, 3]
    rest = np.einsum("nji,nj->ni", Ra, X[sel] - ta)
    moved = np.einsum("nij,nj->ni", Mb[:, :, :3], rest) + Mb[:, :, 3]
    X[sel] += c[sel, None] * (moved - X[sel])
    turned = np.einsum("nij,nkj,nk->ni", Mb[:, :, :3], Ra, Vel[sel])
    Vel[sel] += c[sel, None] * (turned - Vel[sel])
    return c


def settle(cloth: Cloth, X, Vel, sdf: BodySDF, steps: int, accel=None):
    """``steps`` substeps of the cloth on the body ``sdf``; ``accel(X,
    Vel) -> (n, 3)``: an acceleration besides gravity, optional.  Returns
    X, Vel.

    Each substep ends with one more push out of the body, to
    :data:`END_PUSH` from the skin: the drape's substep ends on its strain
    limit, which on a body at rest moves a fraction of a millimetre, but
    pulls cloth that a moving limb stretches back into that limb.  (A push
    to the whole clearance would stretch the cloth taut over a shoulder
    again.)"""
    sysm, prm = cloth.sim, cloth.prm
    ident = np.arange(len(X))
    for _ in range(steps):
        acc = None if accel is None else accel(X, Vel)
        X, Vel, _ = substep(X, Vel, sysm, prm, sdf, ident, cloth.ring, cloth.cell, accel=acc)
        project_body(X, X.copy(), sdf, min(prm.clearance, END_PUSH), known=sysm.body_known)
    return X, Vel


def push_out(X, sdf: BodySDF, clearance: float, rounds: int = 8, count: bool = True) -> int | None:
    """Every vertex closer than ``clearance`` pushed out, repeated until none
    is (or ``rounds``), in place; returns the vertices still inside (exact
    distances; None without ``count``)."""
    for _ in range(rounds):
        if project_body(X, X.copy(), sdf, clearance) == 0:
            break
    if not count:
        return None
    d = sdf.exact_signed_distance(X)
    return int((np.asarray(d) < 0).sum())


def relax(cloth: Cloth, X, sdf: BodySDF, rounds: int, passes: int = 50) -> None:
    """The skinned garment made wearable before it settles, in place:
    ``rounds`` alternations of the strain limit (``passes`` Gauss-Seidel
    passes back to the cloth's limit, :func:`~gst_filters.drape.pd_terms.strain_limit`)
    and the push out of the body.  Skinning stretches cloth where the
    body's own skin stretches (a bent back, a raised arm); the limit is the
    cloth's stiff branch, so this is where the settle would take it, at a
    fraction of the substeps' cost."""
    sysm, prm = cloth.sim, cloth.prm
    limit = prm.strain_limit if prm.strain_limit > 0 else 1.05
    for _ in range(rounds):
        strain_limit(X, *sysm.limit_terms, limit, passes, sysm.limit_adjacency)
        project_body(X, X.copy(), sdf, prm.clearance, known=sysm.body_known)


def unstretch(cloth: Cloth, X, sdf: BodySDF, iterations: int, length: float) -> int:
    """The skinned garment brought back towards its rest shape as a whole,
    in place: ``iterations`` proximal as-rigid-as-possible steps, each the
    global solve of ``sum_t A_t |F_t - R_t|^2 + sum_i a_i |x_i - x_i'|^2 /
    length^2`` (``R_t`` the rotation nearest triangle t's deformation
    gradient, ``x'`` the previous step's positions, ``a_i`` the vertex's
    area), then the push out of the body.

    Raised arms stretch the cloth between the sleeve and the body by up
    to 90 %; the shirt must ride up to free it, a move of centimetres
    spread over the whole garment, which the strain limit's local
    Gauss-Seidel sweeps (:func:`relax`) spread only a ring a pass.  The
    global step moves every vertex at once; the proximal term (``length``)
    bounds each step, so that the push out keeps the cloth on its side of
    the body, and vanishes at convergence (no pull back to the skinned
    shape).  The steps are Chebyshev-accelerated (:data:`UNSTRETCH_RHO`),
    the acceleration started again wherever the strain energy rises; they
    stop early once the energy has fallen by less than
    :data:`UNSTRETCH_STALL` over :data:`UNSTRETCH_WINDOW` steps.  One
    factorisation per garment and length.  Returns the steps taken."""
    if iterations <= 0:
        return 0
    if length <= 0:
        raise BadParameterError(f"unstretch: the step length must be > 0 (m), got {length}")
    n = len(X)
    got = cloth.unstretch_factors.get(length)
    if got is None:
        w = lumped_mass(n, cloth.F, cloth.area, 1.0) / length**2  # each vertex's area / length^2
        A = strain_matrix(n, cloth.F, cloth.Dinv, cloth.area, 1.0) + sp.diags(w)
        got = cloth.unstretch_factors[length] = (factorize(sp.csc_matrix(A), "splu", repeated=True), w)
    lu, w = got
    corners, work, known = cloth.work
    wa = np.ascontiguousarray(cloth.area, dtype=np.float64)
    before = X.copy()  # the iterate before X (Chebyshev's)
    omega, last, rho = 1.0, np.inf, 0.0
    steps: list[float] = []
    history: list[float] = []
    for k in range(iterations):
        rhs = w[:, None] * X
        energy = strain_project(X, cloth.F, cloth.Dinv, wa, rhs, corners, work)
        Xn = lu.solve(rhs)
        if k < UNSTRETCH_PLAIN:  # plain steps: how fast they shrink
            steps.append(float(np.linalg.norm(Xn - X)))
            if k == UNSTRETCH_PLAIN - 1 and steps[-3] > 0:
                rho = min(UNSTRETCH_RHO, float(np.sqrt(steps[-1] / steps[-3])))
        elif energy > last:  # the acceleration overshot: start it again from here
            omega = 1.0
        else:
            omega = 2.0 / (2.0 - rho**2) if omega == 1.0 else 4.0 / (4.0 - rho**2 * omega)
        if omega != 1.0:
            Xn = omega * (Xn - before) + before
        last = energy
        history.append(energy)
        if len(history) > UNSTRETCH_WINDOW and energy >= (1.0 - UNSTRETCH_STALL) * history[-1 - UNSTRETCH_WINDOW]:
            return k + 1  # (converged: the energy no longer falls)
        before[:] = X
        X[:] = Xn
        # a vertex that the step took deep into the body may have passed
        # through a limb (a skirt between the legs): it stays where it was
        deep = sdf.query(X)[0] < -UNSTRETCH_DEEP
        X[deep] = before[deep]
        project_body(X, before, sdf, cloth.prm.clearance, known=known)
    return iterations


#: the body's signed-distance grid of :func:`restore_rest_lengths`: its
#: spacing (m) and its reach beyond the garment's box
REST_SDF_SPACING = 0.005
REST_SDF_MARGIN = 0.08
#: ... and how far inside and outside the skin it is exact (m): the steps
#: keep the cloth within a few millimetres of the skin
REST_SDF_BAND = (0.01, 0.02)


def restore_rest_lengths(V_rest, F, X, body_V, body_F, *, iterations: int, length: float, clearance: float):
    """A garment ``X`` (n, 3) on a body brought back to the lengths of its
    rest shape ``V_rest`` (the same topology): :func:`unstretch` against the
    rest shape's triangles, then a push out of the body (its signed
    distance on a grid around the garment).  Returns ``(X', steps, cloth)``.

    The first step of :func:`gst_filters.rest_lengths.rest_lengths`."""
    cloth = cloth_from_garment(V_rest, F, simulate=False)
    Y = np.array(X, dtype=np.float64)
    if Y.shape != cloth.V0.shape:
        raise BadMeshError(f"rest lengths: a garment of {len(Y)} vertices for a rest shape of {len(cloth.V0)}")
    box = (Y.min(axis=0) - REST_SDF_MARGIN, Y.max(axis=0) + REST_SDF_MARGIN)
    sdf = BodySDF(body_V, body_F, spacing=REST_SDF_SPACING, box=box, band=REST_SDF_BAND)
    steps = unstretch(cloth, Y, sdf, iterations, length)
    push_out(Y, sdf, clearance, count=False)
    return Y, steps, cloth


def vertex_stretch(cloth: Cloth, X) -> np.ndarray:
    """(n,) the largest stretch of the triangles around each vertex of the
    garment at ``X`` (against its rest: 1 none)."""
    smax, _ = deformation_singular_values(X, cloth.F, cloth.Dinv)
    out = np.zeros(len(X))
    np.maximum.at(out, cloth.F.ravel(), np.repeat(smax, 3))
    return out


def frame_gates(cloth: Cloth, X, sdf, self_intersections=None) -> dict:
    """A frame's figures: the deepest vertex inside the body (exact
    distance), the stretch (largest singular value against the rest) and,
    given the test, the self-intersecting faces."""
    d = np.asarray(sdf.exact_signed_distance(X), dtype=np.float64)
    smax, smin = deformation_singular_values(X, cloth.F, cloth.Dinv)
    out = {
        "penetration_max_m": float(max(0.0, -d.min())),
        "vertices_inside_body": int((d < 0).sum()),
        "vertices_over_1mm_inside": int((d < -1e-3).sum()),
        "stretch_max": float(smax.max()),
        # where on the garment as given (its A-pose place, m)
        "stretch_max_at_m": [round(float(c), 4) for c in cloth.V0[cloth.F[int(np.argmax(smax))]].mean(axis=0)],
        "stretch_p99": float(np.percentile(smax, 99)),
        "compression_min": float(smin.min()),
        "self_intersecting_faces": None,
    }
    if self_intersections is not None:
        out["self_intersecting_faces"] = int(np.count_nonzero(self_intersections(X, cloth.F)))
    return out
