"""The drape's projective-dynamics system and one implicit-Euler substep.

Projective dynamics (Bouaziz et al. 2014): each substep solves
``(M/dt^2 + sum w A^T A) x = M/dt^2 y + sum w A^T p`` a few times, the
projections ``p`` (strain, seams, the body-contact target) recomputed
between solves (the local step).  The matrix is constant within a phase
and factorised once (:class:`PhaseSystem`).  Contact acts outside the
matrix, as projections after the solves (:mod:`gst_filters.drape.contact`);
no vertex moves more than half the thickness in one substep, so nothing
tunnels.  Every sum is made serially in a fixed order: the same inputs
give the same bytes, whatever the thread count.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numba import njit

from gst_filters.drape.contact import (
    BodyDistances,
    BodySDF,
    ContactCandidates,
    project_body,
    project_edges,
    self_contact,
)
from gst_filters.drape.params import DrapeParams
from gst_filters.drape.pd_terms import (
    rest_offsets,
    strain_limit,
    strain_matrix,
    strain_project,
    strain_work,
    vertex_corners,
    vertex_triangles,
)
from gst_filters.geometry.sparse_solve import factorize

__all__ = ["PhaseSystem", "set_limit_order", "substep", "cap_moves", "inelastic_velocity", "total_energy"]


class PhaseSystem:
    """One phase's constant matrix, its factorisation and the contact state
    kept between its substeps.

    Parameters
    ----------
    n : int
        vertex count of the phase (the pattern's before the weld, the
        welded count after).
    F : (m, 3) int
        triangles in that numbering.
    Dinv : (m, 2, 2) float64, area : (m,) float64
        rest frames and rest areas (:func:`~.pd_terms.rest_frames`).
    mass : (n,) float64
        lumped vertex masses.
    prm : DrapeParams
    K : (n, n) sparse
        the bending matrix.
    seam_pairs : (k, 2) int, optional
        seam springs (the sew phase).

    Attributes
    ----------
    contact_edges : (e, 2) int64 or None
        the edges of the edge-edge contact (set by the drape).
    near : (n,) float64 or None
        each vertex's distance from the triangles one ring away (set by the drape).
    """

    def __init__(self, n, F, Dinv, area, mass, prm: DrapeParams, K, seam_pairs=None):
        self.n = n
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        self.Dinv = np.ascontiguousarray(Dinv)
        self.R = rest_offsets(self.Dinv)
        self.corners = vertex_corners(n, self.F)
        self.adjacency = (self.corners[0], self.corners[1] // 3)  # vertex -> triangles
        # the strain limit's triangles, in its sweep order (set_limit_order)
        self.limit_terms = (self.F, self.Dinv, self.R)
        self.limit_adjacency = self.adjacency
        self.contact = ContactCandidates(1e-3)  # cloth-cloth candidates kept between passes
        self.body_known = BodyDistances(n)  # body distances kept between pushes
        self.wa = np.ascontiguousarray(prm.stretch_stiffness * area)
        self.strain_work = strain_work(self.F)  # strain_project's buffers
        self.mass = mass
        self.mdt2 = mass / prm.dt**2
        # proximal contact weight: every vertex is pulled towards its own
        # contact projection (itself when free), so the body's reaction
        # enters the global solve (see _global_solves)
        self.wc = prm.contact_weight * self.mdt2
        S = sp.diags(self.mdt2 + self.wc) + strain_matrix(n, F, Dinv, area, prm.stretch_stiffness) + K
        self.K = K.tocsr()
        E = np.sort(np.concatenate([self.F[:, [0, 1]], self.F[:, [1, 2]], self.F[:, [2, 0]]]), axis=1)
        self.edges = np.ascontiguousarray(np.unique(E, axis=0), dtype=np.int64)
        self.edge_contact = ContactCandidates(1e-3)  # cloth-cloth edge pairs kept between passes
        self.contact_edges: np.ndarray | None = None
        self.near: np.ndarray | None = None
        self.edge_known = BodyDistances(len(self.edges))  # the same for the edges' midpoints
        self.seams: tuple | None = None
        self.pairs: np.ndarray | None = None
        if seam_pairs is not None and len(seam_pairs):
            S = S + self._seam_springs(seam_pairs, prm.seam_stiffness)
        # SuperLU after METIS's two-way nested dissection, symmetric mode,
        # the triangular solves of the two halves in parallel (sparse_solve's
        # "splu" backend; S is SPD): 5.8-7 ms a solve of the 20k-vertex
        # T-shirt, against 12.3 ms with RCM + MMD and 29 ms with MMD alone,
        # which fills the factor to 3.6M entries in this mesher's vertex
        # order.  Never the optional CHOLMOD here: a drape's bytes must not
        # depend on which extras are installed.
        self.lu = factorize(sp.csc_matrix(S), "splu", repeated=True)

    def _seam_springs(self, seam_pairs, w: float):
        """The seam springs' matrix (weight ``w`` a pair); records the pairs."""
        n = self.n
        a, b = seam_pairs[:, 0], seam_pairs[:, 1]
        ones = np.full(len(a), w)
        Wm = sp.csc_matrix(
            (np.concatenate([ones, ones, -ones, -ones]), (np.concatenate([a, b, a, b]), np.concatenate([a, b, b, a]))),
            shape=(n, n),
        )
        self.seams = (a, b, w)
        self.pairs = np.ascontiguousarray(seam_pairs, dtype=np.int64)
        return Wm


def set_limit_order(sysm, X, order: str) -> None:
    """The strain limit's Gauss-Seidel sweep order (``DrapeParams.strain_limit_order``).

    ``"mesh"``: the triangle order (nothing changes); ``"height"``: the
    triangles from the highest centroid in ``X`` (n, 3) down, ties in
    triangle order (sets ``sysm.limit_terms`` and ``sysm.limit_adjacency``)."""
    if order == "mesh":
        return
    z = X[sysm.F, 2].sum(axis=1)
    perm = np.argsort(-z, kind="stable")
    F = np.ascontiguousarray(sysm.F[perm])
    sysm.limit_terms = (F, np.ascontiguousarray(sysm.Dinv[perm]), np.ascontiguousarray(sysm.R[perm]))
    sysm.limit_adjacency = vertex_triangles(X.shape[0], F)


def cap_moves(Z, Xprev, limit: float, pairs=None) -> None:
    """Limit every vertex's move in the substep to ``limit`` (contact safety), in place.

    The two vertices of a seam pair (``pairs`` (k, 2)) get the same
    (smaller) scale, so that the cap never pulls an almost closed seam
    apart again."""
    sc = np.empty(len(Z))
    if _move_scales(Z, Xprev, float(limit), sc) == 0:
        return
    if pairs is not None:
        for _ in range(2):  # a vertex on two seams (a corner): twice is enough
            m = np.minimum(sc[pairs[:, 0]], sc[pairs[:, 1]])
            np.minimum.at(sc, pairs[:, 0], m)
            np.minimum.at(sc, pairs[:, 1], m)
    _scale_moves(Z, Xprev, sc)


@njit(cache=True)
def _move_scales(Z, Xprev, limit, sc):
    # each vertex's scale: limit over the length of its move where that is
    # longer, else 1; returns how many are capped.  The squared length is
    # summed as numpy's einsum sums three terms, (x^2 + z^2) + y^2.
    k = 0
    for i in range(Z.shape[0]):
        d0 = Z[i, 0] - Xprev[i, 0]
        d1 = Z[i, 1] - Xprev[i, 1]
        d2 = Z[i, 2] - Xprev[i, 2]
        L = np.sqrt((d0 * d0 + d2 * d2) + d1 * d1)
        if L > limit:
            sc[i] = limit / L
            k += 1
        else:
            sc[i] = 1.0
    return k


@njit(cache=True)
def _scale_moves(Z, Xprev, sc):
    # Z = Xprev + (Z - Xprev) sc where the scale is under 1
    for i in range(Z.shape[0]):
        s = sc[i]
        if s < 1.0:
            for c in range(3):
                Z[i, c] = Xprev[i, c] + (Z[i, c] - Xprev[i, c]) * s


def substep(
    X,
    Vel,
    sysm: PhaseSystem,
    prm: DrapeParams,
    sdf: BodySDF,
    weld,
    ring,
    cell: float,
    seam_target=None,
    self_collision: bool | None = None,
    accel=None,
):
    """One implicit-Euler substep.

    Parameters
    ----------
    X, Vel : (n, 3) float64
        positions and velocities at the start of the substep (not modified).
    sysm : PhaseSystem
    prm : DrapeParams
        the parameters as run (the thickness and passes of this mesh).
    sdf : BodySDF
    weld : (n,) int64
        welded index of each vertex (identity after the weld).
    ring : (indptr, indices)
        1-ring CSR of the welded mesh.
    cell : float
        cloth-cloth hash cell size.
    seam_target : (k,) float64, optional
        each seam pair's allowed gap (the sew phase); None after the weld.
    self_collision : bool, optional
        cloth-cloth contact this substep (default ``prm.self_collision``).
    accel : (n, 3) float64, optional
        acceleration besides gravity (m/s^2): the fictitious forces of a
        moving frame (:mod:`gst_filters.poses.cloth`).

    Returns
    -------
    Z : (n, 3) float64, Vel : (n, 3) float64, e_strain : float
        new positions, velocities and the strain energy of the last local step.
    """
    Xprev = X
    limit = 0.5 * prm.thickness
    Z, e_strain = _global_solves(X, Vel, sysm, prm, sdf, seam_target, limit, accel)
    # strain limiting after the weld only: while sewing, the seam springs
    # must be able to stretch the cloth next to a seam (with the limit on,
    # seams stay 1.5-4 mm open)
    limiting = prm.strain_limit > 0 and seam_target is None
    if limiting:
        strain_limit(Z, *sysm.limit_terms, prm.strain_limit, prm.strain_limit_passes, sysm.limit_adjacency)
    Zsc, push = None, None
    if prm.self_collision if self_collision is None else self_collision:
        Zsc, push = _cloth_contact(Z, Xprev, sysm, prm, weld, ring, cell)
    _body_push(Z, Xprev, sysm, prm, sdf, seam_target, limiting)
    cap_moves(Z, Xprev, limit, sysm.pairs)
    dt = prm.dt
    Vel = (Z - Xprev) / dt
    if Zsc is not None:
        inelastic_velocity(Vel, Zsc, push, Xprev, dt, prm.cloth_friction)
    Vel *= np.exp(-prm.damping * dt)
    return Z, Vel, e_strain


def _global_solves(X, Vel, sysm: PhaseSystem, prm: DrapeParams, sdf: BodySDF, seam_target, limit: float, accel=None):
    """The substep's local/global iterations from the inertial prediction;
    returns the positions (n, 3) and the last strain energy."""
    dt = prm.dt
    Xprev = X
    Y = X + dt * Vel
    Y[:, 2] -= dt * dt * prm.gravity
    if accel is not None:
        Y += dt * dt * accel
    MY = sysm.mdt2[:, None] * Y
    Z = Y.copy()
    P = np.empty_like(Z)
    rhs = np.empty_like(Z)
    wc = sysm.wc[:, None]
    e_strain = 0.0
    for _ in range(prm.iterations):
        # contact as a proximal term: P is the current iterate with every
        # vertex closer than the clearance pushed out along the distance
        # gradient; the solve is pulled towards P with weight wc, so the
        # body's normal reaction is part of the global step (projecting only
        # after the solve lets a stiff cloth slide down the body rigidly)
        np.copyto(P, Z)
        if prm.edge_contact and seam_target is not None:
            # edge midpoints only while sewing: after the weld the edge term
            # keeps a few vertices next to the skin jittering (dress_shift:
            # 15 mm/s after 1500 steps with it, settled after 700 without)
            project_edges(P, sysm.edges, sdf, 0.5 * prm.clearance, pairs=sysm.pairs, known=sysm.edge_known)
        project_body(P, Xprev, sdf, prm.clearance, known=sysm.body_known)
        np.add(MY, np.multiply(wc, P, out=rhs), out=rhs)  # MY + wc P
        e_strain = strain_project(Z, sysm.F, sysm.Dinv, sysm.wa, rhs, sysm.corners, sysm.strain_work)
        if sysm.seams is not None:
            _add_seam_projections(Z, sysm.seams, seam_target, rhs)
        Z = sysm.lu.solve(rhs)
        cap_moves(Z, Xprev, limit, sysm.pairs)
    return Z, e_strain


def _add_seam_projections(Z, seams, seam_target, rhs) -> None:
    """Each seam spring's projection onto its allowed gap, added to ``rhs``."""
    a, b, w = seams
    d = Z[a] - Z[b]
    L = np.sqrt(np.einsum("ij,ij->i", d, d))
    s = np.where(L > seam_target, seam_target / np.maximum(L, 1e-300), 1.0)
    p = d * s[:, None]
    np.add.at(rhs, a, w * p)
    np.add.at(rhs, b, -w * p)


def _cloth_contact(Z, Xprev, sysm: PhaseSystem, prm: DrapeParams, weld, ring, cell: float):
    """The cloth-cloth passes, in place; returns the positions before them
    and the push (both None without ``prm.contact_inelastic``)."""
    Zsc = Z.copy() if prm.contact_inelastic else None
    for _ in range(prm.self_collision_passes):
        if (
            self_contact(
                Z,
                Xprev,
                sysm.F,
                weld,
                ring,
                prm.thickness,
                cell,
                prm.self_contact_ring1,
                candidates=sysm.contact,
                edges=sysm.contact_edges if prm.self_contact_edges else None,
                edge_candidates=sysm.edge_contact,
                near=sysm.near,
            )
            == 0
        ):
            break
    return Zsc, (None if Zsc is None else Z - Zsc)


def _body_push(Z, Xprev, sysm: PhaseSystem, prm: DrapeParams, sdf: BodySDF, seam_target, limiting: bool) -> None:
    """The body contact after the solves (with friction), alternated with
    the strain limit where it is on; in place."""
    mu = prm.friction if seam_target is None else prm.sew_friction
    if prm.edge_contact and seam_target is not None:
        # hard edge contact while the seams drag the panels over the body
        # (where edges would otherwise be pulled through an arm); a push of
        # resting edges after the weld keeps the cloth from settling
        project_edges(Z, sysm.edges, sdf, 0.5 * prm.clearance, pairs=sysm.pairs, known=sysm.edge_known)
    project_body(Z, Xprev, sdf, prm.clearance, mu, apply_friction=mu > 0, known=sysm.body_known)
    if not limiting:
        return
    # the body's push stretches cloth that lies on a convex part (the
    # shoulders): alternate the limit and the push so that the substep
    # ends both out of the body and within the limit
    for _ in range(prm.strain_limit_rounds):
        if strain_limit(Z, *sysm.limit_terms, prm.strain_limit, prm.strain_limit_passes, sysm.limit_adjacency) == 0:
            break  # nothing was over the limit after the last push: done
        project_body(Z, Xprev, sdf, prm.clearance, known=sysm.body_known)
    # and the limit last: what it moves is a fraction of a millimetre,
    # well within the clearance (ending on the push leaves the heavy
    # gowns' shoulders at 1.100-1.108)
    strain_limit(Z, *sysm.limit_terms, prm.strain_limit, prm.strain_limit_passes, sysm.limit_adjacency)


def inelastic_velocity(Vel, Zsc, push, Xprev, dt: float, friction: float = 0.0) -> None:
    """The cloth-cloth push of a substep may stop a vertex, not throw it (in place).

    Along each pushed vertex's push direction its velocity is at most what
    it had before the push (``Zsc - Xprev`` over dt), or 0 where that was
    towards the contact.  With ``friction`` mu the velocity across the push
    then loses up to ``mu |push| / dt`` (Coulomb: the push is the normal
    impulse per mass).

    Parameters
    ----------
    Vel : (n, 3) float64, modified in place
    Zsc : (n, 3) float64
        positions before the cloth-cloth push.
    push : (n, 3) float64
        the push of each vertex.
    Xprev : (n, 3) float64
        positions at the start of the substep.
    """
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


def total_energy(X, Vel, sysm: PhaseSystem, e_strain: float, prm: DrapeParams) -> float:
    """Kinetic + gravity + bending + strain energy of a state (J)."""
    kin = 0.5 * float(np.sum(sysm.mass * np.einsum("ij,ij->i", Vel, Vel)))
    pot = float(np.sum(sysm.mass * X[:, 2])) * prm.gravity
    bend = 0.5 * float(np.einsum("ij,ij->", X, sysm.K @ X))
    return kin + pot + bend + e_strain
