"""The drape's shortcuts give the bytes of the plain computations they replace.

* the strain limit looks only at the triangles that can be over the limit;
  a plain Gauss-Seidel sweep over every triangle in every pass (written
  here in Python) must give the same positions and the same count;
* cloth-cloth contact from kept candidate lists (rebuilt, reused, patched
  for a few fast vertices, or skipped after a wasted build) must give the
  same positions and pair counts as hashing every triangle afresh.
"""

import math

import numpy as np
import pytest

from gst_filters.drape.contact import ContactCandidates, ring_csr, self_contact
from gst_filters.drape.pd_terms import rest_frames, rest_offsets, strain_limit, vertex_triangles


def _sheet(k=18, seed=0):
    # a k x k grid sheet, 5 mm spacing, its triangles in a shuffled order
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.arange(k) * 0.005, np.arange(k) * 0.005, indexing="ij")
    uv = np.column_stack([u.ravel(), v.ravel()])
    idx = np.arange(k * k).reshape(k, k)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return uv, np.ascontiguousarray(F[rng.permutation(len(F))], dtype=np.int64)


def _reference_strain_limit(X, F, Dinv, R, limit, passes):
    # every triangle in every pass, in triangle order (the plain sweep)
    over = 0
    for _ in range(passes):
        over = 0
        for t in range(len(F)):
            i0, i1, i2 = (int(i) for i in F[t])
            e1 = [X[i1, c] - X[i0, c] for c in range(3)]
            e2 = [X[i2, c] - X[i0, c] for c in range(3)]
            d00, d01, d10, d11 = Dinv[t, 0, 0], Dinv[t, 0, 1], Dinv[t, 1, 0], Dinv[t, 1, 1]
            f0 = [e1[c] * d00 + e2[c] * d10 for c in range(3)]
            f1 = [e1[c] * d01 + e2[c] * d11 for c in range(3)]
            a = f0[0] * f0[0] + f0[1] * f0[1] + f0[2] * f0[2]
            b = f0[0] * f1[0] + f0[1] * f1[1] + f0[2] * f1[2]
            c_ = f1[0] * f1[0] + f1[1] * f1[1] + f1[2] * f1[2]
            h = 0.5 * (a + c_)
            disc = math.sqrt(max(0.25 * (a - c_) * (a - c_) + b * b, 0.0))
            l1 = h + disc
            if l1 <= limit * limit:
                continue
            over += 1
            l2 = max(h - disc, 0.0)
            if a >= c_:
                v0, v1 = b, l1 - a
                if abs(v0) + abs(v1) < 1e-300:
                    v0, v1 = 1.0, 0.0
            else:
                v0, v1 = l1 - c_, b
                if abs(v0) + abs(v1) < 1e-300:
                    v0, v1 = 0.0, 1.0
            vl = math.sqrt(v0 * v0 + v1 * v1)
            v0 /= vl
            v1 /= vl
            k1 = limit / math.sqrt(l1) - 1.0
            k2 = limit / math.sqrt(l2) - 1.0 if l2 > limit * limit else 0.0
            M00 = k1 * v0 * v0 + k2 * v1 * v1
            M01 = k1 * v0 * v1 - k2 * v0 * v1
            M11 = k1 * v1 * v1 + k2 * v0 * v0
            for k in range(3):
                r0, r1 = R[t, k, 0], R[t, k, 1]
                q0 = M00 * r0 + M01 * r1
                q1 = M01 * r0 + M11 * r1
                vi = int(F[t, k])
                for c in range(3):
                    X[vi, c] += f0[c] * q0 + f1[c] * q1
        if over == 0:
            break
    return over


def test_strain_limit_gives_the_plain_sweeps_bytes():
    uv, F = _sheet()
    Dinv, _ = rest_frames(uv, F)
    R = rest_offsets(Dinv)
    adj = vertex_triangles(len(uv), F)
    rng = np.random.default_rng(3)
    base = np.column_stack([uv * 1.02, np.zeros(len(uv))])
    seen_partial = False
    for noise, passes in [(0.0, 10), (2e-4, 1), (2e-4, 10), (6e-4, 3), (6e-4, 40), (2e-3, 10)]:
        X0 = base + rng.normal(scale=noise, size=base.shape)
        # a local bump: most triangles within the limit, a patch over it
        X0[:, 2] += 0.004 * np.exp(-((uv - 0.04) ** 2).sum(1) / 1e-4)
        A, B = X0.copy(), X0.copy()
        ra = _reference_strain_limit(A, F, Dinv, R, 1.05, passes)
        rb = strain_limit(B, F, Dinv, R, 1.05, passes, adj)
        assert ra == rb
        assert A.tobytes() == B.tobytes()
        C = X0.copy()  # the adjacency made on the spot
        assert strain_limit(C, F, Dinv, R, 1.05, passes) == ra and C.tobytes() == A.tobytes()
        seen_partial |= 0 < ra < len(F) // 2
    assert seen_partial  # the cases include a limit that leaves most triangles alone


def _folded_sheet(k=24, r=0.0019):
    # one sheet folded over itself (a hairpin, 2 r = 3.8 mm between the
    # layers), so that vertices lie within the thickness of far-away
    # triangles
    u, v = np.meshgrid(np.linspace(0, 0.2, 2 * k), np.linspace(0, 0.06, k), indexing="ij")
    theta = np.clip((u.ravel() - 0.09) / 0.02, 0, 1) * np.pi
    x = np.where(u.ravel() < 0.09, u.ravel(), np.where(u.ravel() > 0.11, 0.18 - u.ravel(), 0.09 + r * np.sin(theta)))
    z = np.where(u.ravel() < 0.09, 0.0, np.where(u.ravel() > 0.11, 2 * r, r - r * np.cos(theta)))
    X = np.column_stack([x, v.ravel(), z])
    idx = np.arange(2 * k * k).reshape(2 * k, k)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])]).astype(np.int64)
    return X, F


# the moves of the candidate-list tests: slow drift (lists reused), a few
# fast vertices (patched), all fast (rebuilt), fast again at once (a wasted
# build: hashed afresh)
_MOVES = [0.0001] * 6 + ["few"] * 3 + [0.003, 0.003, 0.003, 0.003] + [0.0001] * 4


def _moved(X, m, rng):
    # X moved by one of _MOVES
    if m == "few":
        Y = X.copy()
        Y[rng.choice(len(X), 3, replace=False)] += rng.normal(scale=0.003, size=(3, 3))
        return Y
    return X + rng.normal(scale=m, size=X.shape)


@pytest.mark.parametrize("skin", [0.001, 0.003])  # the drape's, the garment in motion's
def test_self_contact_candidates_give_the_fresh_hashs_bytes(skin):
    X0, F = _folded_sheet()
    n = len(X0)
    ring = ring_csr(n, F)
    weld = np.arange(n)
    rng = np.random.default_rng(5)
    for ring1 in (True, False):
        cache = ContactCandidates(skin=skin, max_patched=4, backoff=2)
        X = X0 + rng.normal(scale=2e-4, size=X0.shape)
        total = 0
        for m in _MOVES:
            Y = _moved(X, m, rng)
            Xprev = X
            A, B = Y.copy(), Y.copy()
            pa = self_contact(A, Xprev, F, weld, ring, 0.004, 0.011, ring1=ring1)
            pb = self_contact(B, Xprev, F, weld, ring, 0.004, 0.011, ring1=ring1, candidates=cache)
            assert pa == pb
            assert A.tobytes() == B.tobytes()
            total += pa
            X = A
        assert total > 0
        assert cache.uses > 0 and cache.patched > 0 and cache.builds > 1
        assert cache.cold > 0 or skin > 0.001  # (a wider skin outlasts the 3 mm moves)


def _sphere_sdf(radius=0.1):
    import open3d as o3d

    from gst_filters.drape.contact import BodySDF

    m = o3d.geometry.TriangleMesh.create_sphere(radius=radius, resolution=40)
    return BodySDF(np.asarray(m.vertices), np.asarray(m.triangles), spacing=0.005, margin=0.04)


def test_kept_body_distances_give_the_same_pushes():
    from gst_filters.drape.contact import BodyDistances, project_body, project_edges

    sdf = _sphere_sdf()
    rng = np.random.default_rng(2)
    n = 3000
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    X = u * rng.uniform(0.098, 0.13, size=(n, 1))  # some inside, most well outside
    E = np.column_stack([np.arange(n - 1), np.arange(1, n)]).astype(np.int64)
    known, kedge = BodyDistances(n), BodyDistances(len(E))
    for step in range(12):
        Xprev = X.copy()
        Y = X + rng.normal(scale=4e-4 if step % 4 else 4e-3, size=X.shape)
        A, B = Y.copy(), Y.copy()
        friction = 0.3 if step % 2 else 0.0
        ca = project_body(A, Xprev, sdf, 0.003, friction, apply_friction=friction > 0)
        cb = project_body(B, Xprev, sdf, 0.003, friction, apply_friction=friction > 0, known=known)
        assert ca == cb and A.tobytes() == B.tobytes()
        ea = project_edges(A, E, sdf, 0.0015)
        eb = project_edges(B, E, sdf, 0.0015, known=kedge)
        assert ea == eb and A.tobytes() == B.tobytes()
        X = A
    assert known.skipped > n  # most vertices were far enough to skip, and skipped


def test_body_sdf_mends_a_wrong_sign():
    import open3d as o3d

    from gst_filters.drape.contact.body_sdf import _resample_sign_flips

    sdf = _sphere_sdf()
    assert np.isfinite(sdf.lipschitz) and 0.9 < sdf.lipschitz < 2.0
    shape = tuple(sdf.grid.shape)
    xs = [sdf.origin[k] + sdf.spacing * np.arange(shape[k]) for k in range(3)]
    P = np.stack(np.meshgrid(*xs, indexing="ij"), axis=-1).reshape(-1, 3)
    d = sdf.grid.ravel().copy()
    k = int(np.argmin(np.linalg.norm(P - [0.0, 0.0, -0.05], axis=1)))  # 5 cm inside
    assert d[k] < -0.04
    good = d[k]
    d[k] = -d[k]  # what a ray through an edge of the body can report
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(sdf.V.astype(np.float32)), o3d.core.Tensor(sdf.F.astype(np.uint32)))
    assert _resample_sign_flips(scene, P, d, shape, sdf.spacing) >= 1
    assert abs(d[k] - good) < 1e-6
    assert _resample_sign_flips(scene, P, d, shape, sdf.spacing) == 0


def test_strain_projection_gathered_by_vertex_gives_the_scattered_bytes():
    from gst_filters.drape.pd_terms import strain_project, vertex_corners

    uv, F = _sheet(k=30, seed=4)
    Dinv, area = rest_frames(uv, F)
    rng = np.random.default_rng(8)
    X = np.column_stack([uv * 1.03, np.zeros(len(uv))]) + rng.normal(scale=1e-3, size=(len(uv), 3))
    wa = 2000.0 * area
    base = rng.normal(size=(len(uv), 3))
    A, B = base.copy(), base.copy()
    ea = strain_project(X, F, Dinv, wa, A)
    eb = strain_project(X, F, Dinv, wa, B, vertex_corners(len(uv), F))
    assert ea == eb and A.tobytes() == B.tobytes()
    assert not np.array_equal(A, base)


def _edges(F):
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    return np.ascontiguousarray(np.unique(E, axis=0), dtype=np.int64)


def test_edge_candidate_lists_hold_every_box_pair_once():
    from gst_filters.drape.contact.edge_edge import _edge_boxes, _edge_lists

    X0, F = _folded_sheet(k=10)
    E = _edges(F)
    weld = np.arange(len(X0))
    X = X0 + np.random.default_rng(2).normal(scale=5e-4, size=X0.shape)
    box = _edge_boxes(X, E, 0.002)
    ptr, cand = _edge_lists(X, E, weld, box, 0.011)
    got = {(e, int(f)) for e in range(len(E)) for f in cand[ptr[e] : ptr[e + 1]]}
    assert int(ptr[-1]) == len(got)  # no pair twice
    for e in range(len(E)):
        assert list(cand[ptr[e] : ptr[e + 1]]) == sorted(cand[ptr[e] : ptr[e + 1]])
    # brute force: boxes meet, lower index first, no shared vertex
    meet = ~(
        (box[None, :, 0] > box[:, None, 3])
        | (box[None, :, 3] < box[:, None, 0])
        | (box[None, :, 1] > box[:, None, 4])
        | (box[None, :, 4] < box[:, None, 1])
        | (box[None, :, 2] > box[:, None, 5])
        | (box[None, :, 5] < box[:, None, 2])
    )
    share = (
        (E[:, None, 0] == E[None, :, 0])
        | (E[:, None, 0] == E[None, :, 1])
        | (E[:, None, 1] == E[None, :, 0])
        | (E[:, None, 1] == E[None, :, 1])
    )
    e, f = np.nonzero(meet & ~share & (np.arange(len(E))[:, None] < np.arange(len(E))[None, :]))
    assert got == set(zip(e.tolist(), f.tolist()))
    assert len(got) > 0


def test_edge_contact_separates_two_edges_of_a_fold():
    # two triangles with no shared vertex: edge 0-1 along x, edge 3-4 along
    # y, 2 mm above it now and 10 mm above at the start of the substep
    X = np.array([[-0.01, 0, 0], [0.01, 0, 0], [0, -0.02, -0.03], [0, -0.01, 0.002], [0, 0.01, 0.002], [0.02, 0, 0.04]])
    Xprev = X.copy()
    Xprev[3:, 2] += 0.008
    F = np.array([[0, 1, 2], [3, 4, 5]], dtype=np.int64)
    E = np.array([[0, 1], [3, 4]], dtype=np.int64)  # only the two crossing edges
    ring = ring_csr(6, F)
    weld = np.arange(6)
    for Z, gap in ((X.copy(), 0.002), (X.copy(), -0.001)):
        Z[3:5, 2] = gap  # above it, or already through it (the side kept is the start's)
        n_vt = self_contact(Z.copy(), Xprev, F, weld, ring, 0.004, 0.011)
        assert n_vt == 0  # every vertex is outside the other triangle: the vertex test misses it
        Y = Z.copy()
        assert self_contact(Y, Xprev, F, weld, ring, 0.004, 0.011, edges=E) == 1
        # each side moves half the way to 4 mm (midpoints: both ends alike)
        half = 0.5 * (0.004 - gap)
        assert np.allclose(Y[0:2, 2], -half) and np.allclose(Y[3:5, 2], gap + half)
        assert np.array_equal(Y[[2, 5]], Z[[2, 5]])
    # edges that share a vertex, and closest points at an end, are no pair
    E2 = np.array([[0, 1], [1, 2]], dtype=np.int64)
    assert self_contact(X.copy(), Xprev, F, weld, ring, 0.004, 0.011, edges=E2) == 0
    T = X.copy()
    T[3:5] = [[0.012, 0, 0.001], [0.03, 0, 0.001]]  # collinear beyond the end of 0-1
    assert self_contact(T, Xprev, F, weld, ring, 0.004, 0.011, edges=E) == 0


def test_edge_contact_candidates_give_the_fresh_lists_bytes():
    # a coarse sheet (edges mostly 7.5-12.5 mm, the layers 3.8 mm apart), as
    # the drape passes the edges of coarse cloth only
    X0, F = _folded_sheet(k=8)
    n = len(X0)
    E = _edges(F)
    ring = ring_csr(n, F)
    weld = np.arange(n)
    rng = np.random.default_rng(7)
    cache = ContactCandidates(skin=0.001, max_patched=4, backoff=2)
    ecache = ContactCandidates(skin=0.001, max_patched=4, backoff=2)
    X = X0 + rng.normal(scale=2e-4, size=X0.shape)
    for _ in range(20):  # let the contact take the noise out first
        self_contact(X, X.copy(), F, weld, ring, 0.004, 0.011, edges=E)
    total = 0
    for m in _MOVES:
        Y = _moved(X, m, rng)
        Xprev = X
        A, B = Y.copy(), Y.copy()
        pa = self_contact(A, Xprev, F, weld, ring, 0.004, 0.011, edges=E)
        pb = self_contact(B, Xprev, F, weld, ring, 0.004, 0.011, candidates=cache, edges=E, edge_candidates=ecache)
        assert pa == pb
        assert A.tobytes() == B.tobytes()
        total += pa - self_contact(Y.copy(), Xprev, F, weld, ring, 0.004, 0.011)
        X = A
    assert total > 0  # edge pairs were found
    assert ecache.uses > 0 and ecache.patched > 0 and ecache.builds > 1 and ecache.cold > 0
