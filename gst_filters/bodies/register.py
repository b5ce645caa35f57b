"""Registration of the sample body topology onto a scan.

:func:`fit_body_to_scan` turns any body mesh (a scan: another topology,
holes, stray pieces, any units and up axis) into a body on the sample
bodies' topology (one vertex per vertex of theirs), so that everything made
for the sample bodies (a deformation model, a garment's correspondence, a
rig) applies to it.  It takes the *template family* as arrays: ``k`` bodies
of one topology (``(k, n, 3)`` vertices, ``(m, 3)`` shared triangles), the
three sample bodies or the body family.

Steps:

1. **The scan** is normalised (:func:`~gst_filters.bodies.scan.normalise_scan`:
   units, up axis, stray pieces, shape tests, facing, placement).  A mesh
   already on the templates' topology (the same vertex count and the same
   triangles) passes straight through: only normalised, and placed as the
   sample bodies are (``centre="vertices"``).
2. **Shape space and similarity** (:func:`fit_shape_space`).  The family's
   linear shape space (the mean body and the principal directions of the
   differences, at most ``k - 1``, each in units of its standard deviation)
   with a scale (one; or one per axis, ``axis_scale``, which stretches the
   feet and the head where only the torso differs), a rotation and a
   translation, fitted by ICP on every :data:`GLOBAL_EVERY`-th vertex:
   alternately the correspondences (below) and a few damped Gauss-Newton
   steps (an analytic Jacobian) of a small nonlinear least squares:
   point-to-plane plus a little point-to-point distance
   (:data:`POINT_TO_POINT`), with a weak prior on the shape coefficients
   (:data:`SHAPE_PRIOR`).
3. **Non-rigid refinement** (:func:`fit_nonrigid`).  Per-vertex
   displacements from step 2's body, smooth by a bi-Laplacian term
   ``lambda |L (V - V_2)|^2`` (L the uniform graph Laplacian of the
   template, each vertex weighted so that a dense region is as stiff as a
   coarse one: :func:`smoothness_matrix`) whose stiffness decreases over
   the iterations (:data:`STIFFNESS`), and point-to-point data terms in
   both directions.
   Each iteration is one sparse symmetric positive-definite solve (the same
   matrix for x, y and z; :func:`gst_filters.geometry.sparse_solve.factorize`).

Correspondences (both steps), recomputed each iteration on the current
body, each weighted by its vertex's area (so that a densely scanned region
does not count more, and the two directions count alike):

* template -> scan: each template vertex to its closest point on the scan
  (open3d's ``RaycastingScene`` through
  :class:`~gst_filters.geometry.fit_metrics.SurfaceQuery`), kept when it is
  nearer than the iteration's distance bound, the two normals are within
  60 degrees, and the closest point is not on the rim of a hole (an edge
  used by one triangle): a vertex over a hole has no data term, and the
  smoothness carries the surface across (a hole does not pull it in);
* scan -> template: each scan vertex to its closest point on the current
  body (a barycentric combination of three template vertices), with the
  same distance and normal tests; the vertices on a hole's rim are left
  out (a scanner's least certain points).

The result keeps the template's triangles: one closed two-manifold
component.  Where the caller gives a self-intersection test (it needs
pymeshlab, which this room does not use), :func:`untangle` puts any
crossing region back as step 2 had it, moved with its surroundings (the
template's sub-millimetre gaps in the nostrils and between the toes cross
where a scan does not resolve them).

Report (:func:`fit_body_to_scan`): the normalisation's facts, the fit
error in mm (mean, 95th percentile and max, area-weighted): scan -> body
(every scan vertex to the fitted surface) and body -> scan (every body
vertex whose closest scan point is not on a hole's rim, i.e. only where
the scan exists; the share of the body's area that counts), the shape
space's coefficients and scales, and the fitted body's measurements
against the family's range (how far outside it the scan is; it is fitted
anyway).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial.transform import Rotation

from gst_filters.bodies.measure import measure_body
from gst_filters.bodies.scan import boundary_edge_mask, normalise_scan, vertex_areas
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.geometry.mesh import face_normals, validate_mesh
from gst_filters.geometry.sparse_solve import factorize

__all__ = [
    "MEASUREMENTS",
    "SHAPE_PRIOR",
    "GLOBAL_BOUNDS",
    "STIFFNESS",
    "NONRIGID_BOUNDS",
    "UNTANGLE_ROUNDS",
    "UNTANGLE_RINGS",
    "ShapeSpace",
    "ScanSurface",
    "shape_space",
    "fit_shape_space",
    "smoothness_matrix",
    "fit_nonrigid",
    "untangle",
    "fit_errors",
    "family_span",
    "fit_body_to_scan",
]

#: the measurements compared with the family's range (cm)
MEASUREMENTS = ("height", "bust", "waist", "hip")
#: weight of the shape coefficients' prior (metres per standard deviation:
#: a coefficient of 1 costs as much as a 2 mm mean distance)
SHAPE_PRIOR = 0.002
#: step 2's distance bounds (metres), one ICP iteration each
GLOBAL_BOUNDS = (0.15, 0.12, 0.10, 0.08, 0.06, 0.05, 0.05, 0.04, 0.04, 0.04)
#: step 2 matches every GLOBAL_EVERY-th template and scan vertex (a few
#: thousand points for at most ``k + 8`` unknowns)
GLOBAL_EVERY = 4
#: share of point-to-point in step 2's residuals (the rest point-to-plane)
POINT_TO_POINT = 0.3
#: step 3's stiffness, one iteration each (relative to the data terms:
#: :func:`smoothness_matrix`).  On the tests' re-meshed scans, scan -> body
#: mean / p95: ending at 1e3, pear 0.24 / 0.81 mm, apple (outside the
#: banana-pear span) 0.65 / 2.1 mm; ending at 1e4, 0.6 / 2.2 and 1.6 / 6.1 mm
#: (the apple's belly held back)
STIFFNESS = tuple(float(x) for x in np.geomspace(1e5, 1e3, 12)) + (1e3,) * 4
#: step 3's distance bounds (metres), one a stiffness
NONRIGID_BOUNDS = tuple(float(x) for x in np.geomspace(0.08, 0.03, 12)) + (0.03,) * 4
#: rounds of :func:`untangle`, and the rings taken around a crossing (times
#: the round)
UNTANGLE_ROUNDS = 5
UNTANGLE_RINGS = 2
#: the largest angle between matched normals (cosine)
NORMAL_COS = 0.5
#: a closest point this near (metres) to a hole's rim is on it
RIM_TOLERANCE = 1e-5


@dataclass(frozen=True)
class ShapeSpace:
    """The family's linear shape space: ``mean + sum_j c_j sigma_j basis_j``."""

    mean: np.ndarray  # (n, 3)
    basis: np.ndarray  # (r, n, 3), orthonormal as flat vectors
    sigma: np.ndarray  # (r,) standard deviation of the family along each

    def body(self, c) -> np.ndarray:
        c = np.asarray(c, dtype=np.float64)
        if len(c) == 0:
            return self.mean.copy()
        return self.mean + np.einsum("j,jnk->nk", c * self.sigma, self.basis)


def shape_space(templates) -> ShapeSpace:
    """The mean and principal directions of ``k`` bodies of one topology.

    Parameters
    ----------
    templates : (k, n, 3) float
        the family (k >= 1), in the body conventions.

    Returns
    -------
    ShapeSpace
        at most ``k - 1`` directions (those of a standard deviation over
        1e-9 of the largest).
    """
    T = np.asarray(templates, dtype=np.float64)
    if T.ndim != 3 or T.shape[2] != 3 or T.shape[0] < 1 or not np.isfinite(T).all():
        raise BadParameterError(f"template bodies: expected a finite (k, n, 3) array, got shape {T.shape}")
    k, n, _ = T.shape
    mean = T.mean(axis=0)
    D = (T - mean).reshape(k, -1)
    if k < 2:
        return ShapeSpace(mean, np.zeros((0, n, 3)), np.zeros(0))
    _, s, Vt = np.linalg.svd(D, full_matrices=False)
    keep = s > 1e-9 * max(float(s[0]), 1e-300)
    # a deterministic sign: each direction's largest entry positive
    Vt = Vt[keep]
    sign = np.sign(Vt[np.arange(len(Vt)), np.argmax(np.abs(Vt), axis=1)])
    return ShapeSpace(mean, (Vt * sign[:, None]).reshape(-1, n, 3), s[keep] / np.sqrt(k))


def _vertex_normals(V, F) -> np.ndarray:
    """Area-weighted unit vertex normals."""
    C = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    N = np.stack([np.bincount(F.reshape(-1), weights=np.repeat(C[:, i], 3), minlength=V.shape[0]) for i in range(3)], 1)
    L = np.linalg.norm(N, axis=1)
    return N / np.maximum(L, 1e-300)[:, None]


def _barycentric(P, A, B, C) -> np.ndarray:
    """(k, 3) barycentric coordinates of points P on triangles (A, B, C)."""
    v0, v1, v2 = B - A, C - A, P - A
    d00 = np.einsum("ij,ij->i", v0, v0)
    d01 = np.einsum("ij,ij->i", v0, v1)
    d11 = np.einsum("ij,ij->i", v1, v1)
    d20 = np.einsum("ij,ij->i", v2, v0)
    d21 = np.einsum("ij,ij->i", v2, v1)
    den = d00 * d11 - d01 * d01
    den = np.where(np.abs(den) > 1e-30, den, 1.0)
    b1 = (d11 * d20 - d01 * d21) / den
    b2 = (d00 * d21 - d01 * d20) / den
    W = np.clip(np.stack([1.0 - b1 - b2, b1, b2], axis=1), 0.0, 1.0)  # the point is on the triangle
    return W / np.maximum(W.sum(axis=1, keepdims=True), 1e-300)


def _segment_distance(P, A, B) -> np.ndarray:
    AB = B - A
    t = np.einsum("ij,ij->i", P - A, AB) / np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-300)
    Q = A + np.clip(t, 0.0, 1.0)[:, None] * AB
    return np.linalg.norm(P - Q, axis=1)


class ScanSurface:
    """A normalised scan with what the registration asks of it: closest
    points (with whether they lie on a hole's rim), vertex normals and areas.

    Parameters
    ----------
    V : (n, 3) float, F : (m, 3) int
        the scan in the body conventions (as
        :func:`~gst_filters.bodies.scan.normalise_scan` returns it).
    oriented : bool
        its triangles are consistently oriented outward: normals are
        compared with their sign (else without).
    """

    def __init__(self, V, F, *, oriented: bool = True, what: str = "scan"):
        self.V, self.F = validate_mesh(V, F, what)
        self.what = what
        self.oriented = bool(oriented)
        self.query = SurfaceQuery(self.V, self.F, what=what)
        self.normals = _vertex_normals(self.V, self.F)
        self.face_normals = face_normals(self.V, self.F)[0]
        self.areas = vertex_areas(self.V, self.F)
        self.rim = boundary_edge_mask(self.F, self.V.shape[0])
        self.rim_vertices = np.zeros(self.V.shape[0], dtype=bool)
        self.rim_vertices[self.F[self.rim]] = True
        self.rim_vertices[self.F[np.roll(self.rim, 1, axis=1)]] = True
        self.rim_faces = self.rim_vertices[self.F].any(axis=1)

    def closest(self, P):
        """Closest points, their triangles' unit normals, and (k,) bool: on a
        hole's rim (on a rim edge, or at a rim vertex, which the closest
        point's triangle may only touch)."""
        pts, _, tri = self.query.closest(P)
        nrm = self.face_normals[tri]
        on_rim = np.zeros(len(pts), dtype=bool)
        cand = np.flatnonzero(self.rim_faces[tri])
        if len(cand):
            t, X = tri[cand], pts[cand]
            d = np.full(len(cand), np.inf)
            for i in range(3):
                corner = self.F[t, i]
                at = self.rim_vertices[corner]
                d[at] = np.minimum(d[at], np.linalg.norm(X[at] - self.V[corner[at]], axis=1))
                has = self.rim[t, i]
                a, b = self.V[corner[has]], self.V[self.F[t[has], (i + 1) % 3]]
                d[has] = np.minimum(d[has], _segment_distance(X[has], a, b))
            on_rim[cand] = d < RIM_TOLERANCE
        return pts, nrm, on_rim

    def compatible(self, n_a, n_b) -> np.ndarray:
        """Normals within 60 degrees (of each other, or of the opposite where
        the scan's orientation is not consistent)."""
        c = np.einsum("ij,ij->i", n_a, n_b)
        return (c if self.oriented else np.abs(c)) > NORMAL_COS


@dataclass
class _Matches:
    """Both directions' correspondences at one iteration."""

    vi: np.ndarray  # template vertices matched
    q: np.ndarray  # their scan points
    qn: np.ndarray  # the scan's normals there
    w: np.ndarray  # their weights (sum 1 over all template vertices)
    tri: np.ndarray  # template triangles of the matched scan vertices
    bary: np.ndarray  # barycentric coordinates there
    p: np.ndarray  # the matched scan vertices
    pn: np.ndarray  # their normals
    u: np.ndarray  # their weights (sum 1 over all scan vertices)


def _match(V, faces, scan: ScanSurface, bound: float, every: int = 1) -> _Matches:
    """Both directions' correspondences on the current body (module notes),
    of every ``every``-th template and scan vertex."""
    ti = np.arange(0, V.shape[0], every)
    si = np.arange(0, scan.V.shape[0], every)
    nv = _vertex_normals(V, faces)[ti]
    area = vertex_areas(V, faces)[ti]
    q, qn, on_rim = scan.closest(V[ti])
    d = np.linalg.norm(V[ti] - q, axis=1)
    ok = ~on_rim & (d < bound) & scan.compatible(nv, qn)
    k = np.flatnonzero(ok)
    body = SurfaceQuery(V, faces, what="fitted body")
    P = scan.V[si]
    pts, _, tri = body.closest(P)
    fnrm = face_normals(V, faces)[0][tri]
    d2 = np.linalg.norm(P - pts, axis=1)
    ok2 = ~scan.rim_vertices[si] & (d2 < bound) & scan.compatible(scan.normals[si], fnrm)
    j = np.flatnonzero(ok2)
    tri = tri[j]
    bary = _barycentric(pts[j], V[faces[tri, 0]], V[faces[tri, 1]], V[faces[tri, 2]])
    scan_area = scan.areas[si]
    return _Matches(
        vi=ti[k],
        q=q[k],
        qn=qn[k],
        w=area[k] / area.sum(),
        tri=faces[tri],
        bary=bary,
        p=P[j],
        pn=scan.normals[si[j]],
        u=scan_area[j] / scan_area.sum(),
    )


@dataclass
class _Pose:
    """Step 2's unknowns: shape coefficients, log scale per axis, rotation
    (about the mean body's centroid ``g``), translation."""

    c: np.ndarray
    logs: np.ndarray
    R: np.ndarray
    t: np.ndarray

    def body(self, space: ShapeSpace, g) -> np.ndarray:
        return ((space.body(self.c) - g) * np.exp(self.logs)) @ self.R.T + g + self.t

    def jacobian(self, space: ShapeSpace, g) -> np.ndarray:
        """(n, 3, r + 9): d body / d (c, log scale, rotation increment
        ``exp([w]x) R``, translation)."""
        r = len(self.c)
        s = np.exp(self.logs)
        RS = self.R * s  # R @ diag(s)
        Y = space.body(self.c) - g
        Z = (Y * s) @ self.R.T
        n = Y.shape[0]
        G = np.zeros((n, 3, r + 9))
        if r:
            G[:, :, :r] = np.einsum("jnk,ik->nij", space.basis * space.sigma[:, None, None], RS)
        G[:, :, r : r + 3] = RS[None, :, :] * Y[:, None, :]
        skew = np.zeros((n, 3, 3))
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -Z[:, 2], Z[:, 1], -Z[:, 0]
        skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = Z[:, 2], -Z[:, 1], Z[:, 0]
        G[:, :, r + 3 : r + 6] = -skew
        G[:, :, r + 6 :] = np.eye(3)
        return G

    def step(self, delta) -> "_Pose":
        r = len(self.c)
        dR = Rotation.from_rotvec(delta[r + 3 : r + 6]).as_matrix()
        return _Pose(self.c + delta[:r], self.logs + delta[r : r + 3], dR @ self.R, self.t + delta[r + 6 :])


def _global_terms(pose: _Pose, space: ShapeSpace, g, m: _Matches):
    """Step 2's distances at ``pose``: for each direction the weights, the
    offsets (k, 3) and the normals (k, 3) they are projected on."""
    V = pose.body(space, g)
    d1 = V[m.vi] - m.q
    d2 = np.einsum("kb,kbi->ki", m.bary, V[m.tri]) - m.p
    return V, ((m.w, d1, m.qn), (m.u, d2, m.pn))


def _global_cost(pose: _Pose, space: ShapeSpace, g, m: _Matches) -> float:
    """Step 2's least-squares cost (module notes)."""
    _, terms = _global_terms(pose, space, g, m)
    cost = SHAPE_PRIOR**2 * float(pose.c @ pose.c)
    for w, d, nrm in terms:
        along = np.einsum("ij,ij->i", d, nrm)
        cost += float(w @ along**2) + POINT_TO_POINT**2 * float(w @ np.einsum("ij,ij->i", d, d))
    return cost


def _global_normal_equations(pose: _Pose, space: ShapeSpace, g, m: _Matches):
    """``J^T J`` and ``J^T r`` of step 2's least squares at ``pose``, summed
    term by term (plain ``einsum`` loops: a BLAS product of the tall
    Jacobian was over ten times slower on a busy 2-core machine, its
    threads waiting for each other)."""
    G = pose.jacobian(space, g)
    _, terms = _global_terms(pose, space, g, m)
    G_terms = (G[m.vi], np.einsum("kb,kbip->kip", m.bary, G[m.tri]))
    p = G.shape[2]
    JtJ, Jtr = np.zeros((p, p)), np.zeros(p)
    for (w, d, nrm), Gk in zip(terms, G_terms):
        sw = np.sqrt(w)
        A = np.einsum("ki,kip->kp", nrm, Gk) * sw[:, None]
        along = np.einsum("ij,ij->i", d, nrm) * sw
        B = (Gk * (POINT_TO_POINT * sw)[:, None, None]).reshape(-1, p)
        b = (d * (POINT_TO_POINT * sw)[:, None]).reshape(-1)
        JtJ += np.einsum("kp,kq->pq", A, A) + np.einsum("kp,kq->pq", B, B)
        Jtr += np.einsum("kp,k->p", A, along) + np.einsum("kp,k->p", B, b)
    r = len(pose.c)
    JtJ[:r, :r] += SHAPE_PRIOR**2 * np.eye(r)
    Jtr[:r] += SHAPE_PRIOR**2 * pose.c
    return JtJ, Jtr


def _gauss_newton(pose: _Pose, space: ShapeSpace, g, m: _Matches, steps: int, P) -> _Pose:
    """A few damped Gauss-Newton steps on fixed correspondences (a step
    that does not lower the cost is retried with ten times the damping);
    ``P`` maps the free parameters to the pose's (one scale or three)."""
    cost, mu = _global_cost(pose, space, g, m), 1e-6
    for _ in range(steps):
        JtJ, Jtr = _global_normal_equations(pose, space, g, m)
        JtJ, Jtr = P.T @ JtJ @ P, P.T @ Jtr
        for _ in range(8):
            delta = P @ np.linalg.solve(JtJ + mu * np.diag(np.diag(JtJ) + 1e-12), -Jtr)
            trial = pose.step(delta)
            c_t = _global_cost(trial, space, g, m)
            if c_t < cost:
                pose, cost, mu = trial, c_t, mu * 0.3
                break
            mu *= 10.0
        else:
            break
    return pose


def fit_shape_space(
    space: ShapeSpace, faces, scan: ScanSurface, *, bounds=GLOBAL_BOUNDS, steps: int = 3, axis_scale: bool = False
):
    """Step 2 (module notes): the shape space's body, scaled, rotated and
    moved onto the scan.

    Parameters
    ----------
    bounds : sequence of float
        the distance bound (metres) of each ICP iteration.
    steps : int
        Gauss-Newton steps an iteration.
    axis_scale : bool
        a scale per axis instead of one.

    Returns
    -------
    V : (n, 3) float64
    params : dict
        ``coefficients`` (r, in standard deviations), ``scale`` (3: x, y, z),
        ``rotation_deg`` (the rotation's angle), ``translation`` (3, metres).
    """
    r = space.basis.shape[0]
    g = space.mean.mean(axis=0)
    H_mean = float(np.ptp(space.mean[:, 2]))
    s0 = float(np.ptp(scan.V[:, 2])) / H_mean if H_mean > 0 else 1.0
    # the same height, the feet on the scan's floor
    t0 = np.array([0.0, 0.0, scan.V[:, 2].min() - g[2] - s0 * (space.mean[:, 2].min() - g[2])])
    pose = _Pose(np.zeros(r), np.full(3, np.log(s0)), np.eye(3), t0)
    P = np.eye(r + 9)
    if not axis_scale:
        P = np.delete(P, [r + 1, r + 2], axis=1)
        P[r : r + 3, r] = 1.0
    for bound in bounds:
        m = _match(pose.body(space, g), faces, scan, bound, GLOBAL_EVERY)
        if len(m.vi) < 3 or len(m.p) < 3:
            raise BadMeshError(f"{scan.what}: the template body finds no match on it (is it a standing body?)")
        pose = _gauss_newton(pose, space, g, m, steps, P)
    params = {
        "coefficients": [float(x) for x in pose.c],
        "scale": [float(x) for x in np.exp(pose.logs)],
        "rotation_deg": float(np.degrees(np.linalg.norm(Rotation.from_matrix(pose.R).as_rotvec()))),
        "translation": [float(x) for x in pose.t],
    }
    return pose.body(space, g), params


def smoothness_matrix(V, faces) -> sp.csr_matrix:
    """``L^T W L``: the bi-Laplacian smoothness of displacements on the
    template (module notes, 3).

    L is the uniform graph Laplacian ``I - D^-1 A``; ``(L d)_i`` is about
    ``h_i^2`` times the Laplacian of a displacement field d where the
    edges around vertex i are ``h_i`` long, so each vertex is weighted by
    its share of the area times ``(h / h_i)^4`` (h: the mean edge length):
    the energy is then about ``h^4 / A`` times the integral of ``|Laplacian d|^2``
    over the surface, the same stiffness in a dense region (the fingers,
    the toes, the face) as in a coarse one.
    """
    n = V.shape[0]
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    A = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    A = ((A + A.T) > 0).astype(np.float64).tocoo()
    length = np.linalg.norm(V[A.row] - V[A.col], axis=1)
    deg = np.bincount(A.row, minlength=n).astype(np.float64)
    h_i = np.bincount(A.row, weights=length, minlength=n) / np.maximum(deg, 1.0)
    h = float(length.mean())
    L = (sp.identity(n, format="csr") - sp.diags(1.0 / np.maximum(deg, 1.0)) @ A.tocsr()).tocsr()
    a = vertex_areas(V, faces)
    w = (a / a.sum()) * (h / np.maximum(h_i, 1e-12 * h)) ** 4
    return (L.T @ sp.diags(w) @ L).tocsr()


def fit_nonrigid(V0, faces, scan: ScanSurface, *, stiffness=STIFFNESS, bounds=NONRIGID_BOUNDS) -> np.ndarray:
    """Step 3 (module notes): smooth per-vertex displacements from V0.

    Parameters
    ----------
    V0 : (n, 3) float
        step 2's body (the displacements are measured from it).
    stiffness, bounds : sequences of float, one per iteration
        the smoothness weight (relative to the data terms, whose weights
        sum to 1 in each direction; :func:`smoothness_matrix`) and the
        distance bound (metres).

    Returns
    -------
    V : (n, 3) float64
    """
    V0 = np.asarray(V0, dtype=np.float64)
    n = V0.shape[0]
    LtL = smoothness_matrix(V0, faces)
    smooth_rhs = LtL @ V0
    V = V0.copy()
    for lam, bound in zip(stiffness, bounds):
        m = _match(V, faces, scan, bound)
        rows = np.repeat(np.arange(len(m.p)), 3)
        S = sp.csr_matrix((m.bary.ravel(), (rows, m.tri.ravel())), shape=(len(m.p), n))
        Wt = sp.csr_matrix((m.w, (m.vi, m.vi)), shape=(n, n))
        SU = S.T @ sp.diags(m.u)
        K = Wt + SU @ S + lam * LtL
        rhs = np.zeros((n, 3))
        rhs[m.vi] += m.w[:, None] * m.q
        rhs += SU @ m.p + lam * smooth_rhs
        V = factorize(K.tocsc()).solve(rhs)
    return V


def _grow(F, v, rings: int) -> np.ndarray:
    """(n,) bool: the vertices ``v`` and ``rings`` rings of neighbours."""
    v = v.copy()
    for _ in range(rings):
        v[F[v[F].any(axis=1)].reshape(-1)] = True
    return v


def _similarity(A, B):
    """Scale s, rotation R, translation t of the least-squares ``B ~ s R A + t``
    (Umeyama)."""
    ca, cb = A.mean(axis=0), B.mean(axis=0)
    X, Y = A - ca, B - cb
    U, S, Wt = np.linalg.svd(Y.T @ X)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Wt))])
    R = U @ D @ Wt
    var = float((X * X).sum())
    s = float(np.trace(np.diag(S) @ D)) / var if var > 0 else 1.0
    return s, R, cb - s * R @ ca


def _carry(V0, V, faces, region) -> np.ndarray:
    """Each connected part of ``region`` replaced by its shape in V0, moved
    by the similarity that best takes the two rings around it from V0 to V."""
    n = V.shape[0]
    e = faces[region[faces].all(axis=1)]
    e = np.concatenate([e[:, [0, 1]], e[:, [1, 2]], e[:, [2, 0]]])
    G = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, lab = connected_components(G, directed=False)
    V = V.copy()
    for part in np.unique(lab[region]):
        inside = region & (lab == part)
        ring = _grow(faces, inside, 2) & ~region
        if ring.sum() < 3:
            continue
        s, R, t = _similarity(V0[ring], V[ring])
        V[inside] = s * V0[inside] @ R.T + t
    return V


def untangle(V0, V, faces, self_intersections, *, rounds: int = UNTANGLE_ROUNDS):
    """Where the fitted body crosses itself, step 2's shape of that region,
    moved with its surroundings.

    ``self_intersections(V, F) -> (m,) bool`` marks the faces that cross
    another (a callback: the check needs pymeshlab, which this room does
    not use).  The template has gaps of under a millimetre (in the
    nostrils, between the toes): a scan that does not resolve them pulls
    their sides together, and displacements varying by a tenth of a
    millimetre across such a gap make it cross.  Each round takes the
    crossing faces' vertices and :data:`UNTANGLE_RINGS` rings around them
    (more each round), and puts each connected part of them back as step
    2's body V0 had it (which does not cross itself), moved by the
    similarity (scale, rotation, translation) that best takes the two
    rings around the part from V0 to the fitted body: its gaps are kept,
    the seam is where the surfaces are not close.

    Returns
    -------
    V : (n, 3) float64
    facts : dict
        ``self_intersecting_faces`` (after), ``self_intersecting_faces_before``,
        ``untangle_rounds``, ``untangled_vertices``.
    """
    bad = np.asarray(self_intersections(V, faces), dtype=bool)
    before = int(bad.sum())
    region = np.zeros(V.shape[0], dtype=bool)
    done = 0
    while bad.any() and done < rounds:
        done += 1
        hit = np.zeros(V.shape[0], dtype=bool)
        hit[faces[bad].reshape(-1)] = True
        region |= _grow(faces, hit, UNTANGLE_RINGS * done)
        V = _carry(V0, V, faces, region)
        bad = np.asarray(self_intersections(V, faces), dtype=bool)
    facts = {
        "self_intersecting_faces": int(bad.sum()),
        "self_intersecting_faces_before": before,
        "untangle_rounds": done,
        "untangled_vertices": int(region.sum()),
    }
    return V, facts


def _weighted_stats(d, w) -> dict:
    """Area-weighted mean, 95th percentile and max, in mm."""
    d = np.asarray(d, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    if d.size == 0 or w.sum() <= 0:
        return {"mean_mm": 0.0, "p95_mm": 0.0, "max_mm": 0.0}
    order = np.argsort(d, kind="stable")
    cw = np.cumsum(w[order]) / w.sum()
    p95 = d[order][min(int(np.searchsorted(cw, 0.95)), d.size - 1)]
    return {
        "mean_mm": 1000.0 * float(np.sum(w * d) / w.sum()),
        "p95_mm": 1000.0 * float(p95),
        "max_mm": 1000.0 * float(d.max()),
    }


def fit_errors(V, faces, scan: ScanSurface):
    """The fit error (module notes) and each body vertex's distance to the
    scan (metres; over a hole, to its rim).

    Returns
    -------
    errors : dict
        ``scan_to_body`` and ``body_to_scan`` (``mean_mm``, ``p95_mm``,
        ``max_mm``), ``body_area_compared`` (share of the body's area whose
        closest scan point is not on a hole's rim).
    distance : (n,) float64
    """
    body = SurfaceQuery(V, faces, what="fitted body")
    d_scan = body.distance(scan.V)
    q, _, on_rim = scan.closest(V)
    d_body = np.linalg.norm(V - q, axis=1)
    a = vertex_areas(V, faces)
    seen = ~on_rim
    errors = {
        "scan_to_body": _weighted_stats(d_scan, scan.areas),
        "body_to_scan": _weighted_stats(d_body[seen], a[seen]),
        "body_area_compared": float(a[seen].sum() / a.sum()),
    }
    return errors, d_body


def family_span(measured: dict, family: list[dict]) -> dict:
    """Each of :data:`MEASUREMENTS` (cm) of a body against the family's range.

    Returns
    -------
    dict
        per measurement ``value``, ``family_min``, ``family_max`` and
        ``outside_cm`` (how far outside the range, 0 inside); and
        ``inside`` (every measurement within the range).
    """
    out: dict = {}
    for key in MEASUREMENTS:
        vals = [float(f[key]) for f in family]
        v = float(measured[key])
        lo, hi = min(vals), max(vals)
        out[key] = {"value": v, "family_min": lo, "family_max": hi, "outside_cm": max(0.0, lo - v, v - hi)}
    out["inside"] = all(out[k]["outside_cm"] == 0.0 for k in MEASUREMENTS)
    return out


def _check_templates(templates, faces):
    T = np.asarray(templates, dtype=np.float64)
    if T.ndim != 3 or T.shape[0] < 1 or T.shape[2] != 3:
        raise BadParameterError(f"template bodies: expected a (k, n, 3) array, got shape {T.shape}")
    _, F = validate_mesh(T[0], faces, "template bodies")
    return T, F


def fit_body_to_scan(
    V,
    F,
    templates,
    faces,
    *,
    units=None,
    up=None,
    template_measurements: list[dict] | None = None,
    self_intersections=None,
    what: str = "scan",
):
    """A body on the templates' topology fitted to a scan (module notes).

    Parameters
    ----------
    V : (n_s, 3) float, F : (m_s, 3) int
        the scan as read.
    templates : (k, n, 3) float
        the family, in the body conventions; ``faces`` (m, 3) int their
        triangles.
    units, up : str or None
        the scan's units (``m``, ``cm``, ``mm``) and up axis (``z``, ``y``);
        None: detected.
    template_measurements : list of dict, optional
        the family's :func:`~gst_filters.bodies.measure.measure_body`
        values, one a template (measured here when not given).
    self_intersections : callable, optional
        ``(V, F) -> (m,) bool``, the faces crossing another: the fitted body
        is checked and untangled (:func:`untangle`).
    what : str
        the scan's name in messages.

    Returns
    -------
    V_fit : (n, 3) float64
        the fitted body (metres, z up, feet near z = 0, facing -y); its
        triangles are ``faces``.
    distance : (n,) float64
        each vertex's distance to the scan (metres).
    report : dict
        ``scan`` (:func:`~gst_filters.bodies.scan.normalise_scan`'s facts),
        ``passthrough`` (the scan was on the templates' topology),
        ``templates`` (k), ``fit_error`` (:func:`fit_errors`),
        ``shape_space`` (:func:`fit_shape_space`'s parameters; absent on a
        pass-through), ``measurements`` (cm, of the fitted body),
        ``family_span`` (:func:`family_span`) and, with
        ``self_intersections``, :func:`untangle`'s facts.
    """
    T, faces = _check_templates(templates, faces)
    V, F = validate_mesh(V, F, what)
    same = V.shape[0] == T.shape[1] and F.shape == faces.shape and np.array_equal(F, faces)
    Vs, Fs, scan_facts = normalise_scan(V, F, units=units, up=up, centre="vertices" if same else "area", what=what)
    same = same and Vs.shape == T.shape[1:] and np.array_equal(Fs, faces)  # (not turned inside out)
    scan = ScanSurface(Vs, Fs, oriented=scan_facts["consistently_oriented"], what=what)
    report: dict = {"scan": scan_facts, "passthrough": bool(same), "templates": int(T.shape[0])}
    if same:
        V_fit = Vs
        if self_intersections is not None:
            report["self_intersecting_faces"] = int(np.count_nonzero(self_intersections(V_fit, faces)))
    else:
        space = shape_space(T)
        V_glob, params = fit_shape_space(space, faces, scan)
        V_fit = fit_nonrigid(V_glob, faces, scan)
        report["shape_space"] = params
        if self_intersections is not None:
            V_fit, facts = untangle(V_glob, V_fit, faces, self_intersections)
            report.update(facts)
    errors, distance = fit_errors(V_fit, faces, scan)
    report["fit_error"] = errors
    meas = measure_body(V_fit, faces, what=f"{what}: fitted body")
    report["measurements"] = {k: float(meas[k]) for k in MEASUREMENTS}
    family = (
        template_measurements
        if template_measurements is not None
        else [measure_body(t, faces, what="template body") for t in T]
    )
    report["family_span"] = family_span(meas, family)
    return V_fit, distance, report
