"""The cloth drape: a two-panel skirt on a body of revolution, its gates,
its settling, its determinism, and the contact kernels on primitives."""

import dataclasses

import numpy as np
import pytest

from gst_filters.drape import gates as drape_gates
from gst_filters.drape import untangle as untangle_module
from gst_filters.drape.contact import BodySDF, project_edges, ring_csr, self_contact
from gst_filters.drape.params import DrapeParams
from gst_filters.drape.pd_terms import deformation_singular_values, rest_frames, rest_offsets, strain_limit
from gst_filters.drape.placed import weld_map
from gst_filters.drape.primitives import revolved_body, skirt_pattern
from gst_filters.drape.solver import drape, validate_pattern
from gst_filters.drape.system import inelastic_velocity, set_limit_order
from gst_filters.drape.untangle import untangle
from gst_filters.errors import BadMeshError, BadParameterError, DrapeFailedError
from gst_filters.self_intersection import count_self_intersecting_faces, self_intersecting_faces

# the analytic skirt on a body of revolution, with a coarser body SDF and
# a weak contact term (1), which these tests' figures are set for (the
# library garments on the sample bodies need the default 100,
# docs/drape.md; test_skirt_at_the_default_parameters_passes_every_gate
# drapes the skirt at the defaults too)
PRM = DrapeParams(sdf_spacing=0.008, contact_weight=1.0)


@pytest.fixture(scope="module")
def body():
    return revolved_body(60, 48)


@pytest.fixture(scope="module")
def sdf(body):
    return BodySDF(*body, spacing=PRM.sdf_spacing)


@pytest.fixture(scope="module")
def pattern():
    return skirt_pattern(13, 10)


@pytest.fixture(scope="module")
def result(body, sdf, pattern):
    return drape(pattern, *body, PRM, sdf=sdf, self_intersections=self_intersecting_faces)


@pytest.mark.slow
def test_skirt_passes_every_gate(result, pattern):
    g = result.stats["gates"]
    assert result.status == "ok" and result.failures == []
    assert g["seam_gap_before_weld_m"] < 1e-3
    assert g["seam_gap_after_weld_m"] == 0.0
    assert g["penetration_max_m"] <= 1e-3
    assert g["self_intersecting_faces"] == 0
    assert g["stretch_p99"] <= g["stretch_max"] <= 1.10
    assert 0 < g["compression_min"] <= g["compression_p1"] <= 1.0
    assert g["edge_manifold"] and g["oriented"]
    assert g["outward_area_fraction"] > 0.9
    # the garment hangs on the body: it touches the skin within a few mm
    assert g["min_body_distance_m"] < 5e-3
    # per-vertex stretch is the max over incident faces
    assert result.vertex_stretch.max() == pytest.approx(g["stretch_max"])


@pytest.mark.slow
def test_skirt_at_the_default_parameters_passes_every_gate(body, pattern):
    # the figures of these tests were set with the weak contact term; the
    # default one drapes the skirt through every gate as well
    prm = DrapeParams(sdf_spacing=PRM.sdf_spacing)
    assert prm.contact_weight != PRM.contact_weight
    r = drape(
        pattern, *body, prm, sdf=BodySDF(*body, spacing=prm.sdf_spacing), self_intersections=self_intersecting_faces
    )
    g = r.stats["gates"]
    assert r.status == "ok" and r.stats["settled"] and r.stats["settle_steps"] < prm.max_settle_steps
    assert g["seam_gap_after_weld_m"] == 0.0 and g["penetration_max_m"] <= 1e-3
    assert g["self_intersecting_faces"] == 0 and g["stretch_max"] <= 1.10
    assert g["min_body_distance_m"] < 5e-3


@pytest.mark.slow
def test_topology_is_the_patterns_welded_faces(result, pattern):
    w = weld_map(len(pattern.placed), pattern.seam_pairs)
    np.testing.assert_array_equal(result.F, w[pattern.faces])
    assert result.V.shape == (w.max() + 1, 3)
    assert result.stats["vertices"] == len(pattern.placed) - len(pattern.seam_pairs)


@pytest.mark.slow
def test_settles_by_the_stopping_rule_and_energy_falls(result):
    s = result.stats
    assert s["settled"] and s["settle_steps"] >= PRM.min_settle_steps
    assert s["final_window_speed_m_s"] < PRM.settle_speed
    assert s["final_max_speed_m_s"] is not None
    E = result.energy
    assert len(E) == s["settle_steps"]
    # total energy (kinetic + gravity + stretch + bending) falls overall;
    # contact and friction are projections, not strictly dissipative, so it
    # may wobble by a fraction of a per-mille while the cloth lands
    assert E[-1] < E[0] - 1e-3
    late = E[len(E) // 5 :]
    assert late.max() - late.min() < 1e-3 * abs(E[0])
    # and at rest it is flat
    assert np.ptp(E[-50:]) < 1e-5


@pytest.mark.slow
def test_rerun_gives_the_same_bytes(result, body, sdf, pattern):
    again = drape(pattern, *body, PRM, sdf=sdf)
    assert again.V.tobytes() == result.V.tobytes()
    assert again.stats["vertices_sha256"] == result.stats["vertices_sha256"]


@pytest.mark.slow
def test_perturbed_start_changes_the_drape_a_little(result, body, sdf, pattern):
    prm = dataclasses.replace(PRM, perturbation=0.002, seed=7)
    other = drape(pattern, *body, prm, sdf=sdf)
    d = np.linalg.norm(other.V - result.V, axis=1)
    assert d.max() > 0 and np.median(d) < 0.02
    same = drape(pattern, *body, prm, sdf=sdf)
    assert same.V.tobytes() == other.V.tobytes()


@pytest.mark.slow
def test_stopping_rule_window_of_one_is_the_instantaneous_speed(body, sdf, pattern):
    r = drape(pattern, *body, dataclasses.replace(PRM, settle_window=1), sdf=sdf, raise_on_failure=False)
    s = r.stats
    assert s["settled"]
    assert s["final_max_speed_m_s"] < PRM.settle_speed
    assert s["final_window_speed_m_s"] == pytest.approx(s["final_max_speed_m_s"], rel=1e-9)


@pytest.mark.slow
def test_step_cap_is_a_failure(body, sdf, pattern):
    prm = dataclasses.replace(PRM, max_settle_steps=5, min_settle_steps=0)
    with pytest.raises(DrapeFailedError, match="did not settle within 5 steps"):
        drape(pattern, *body, prm, sdf=sdf)
    res = drape(pattern, *body, prm, sdf=sdf, raise_on_failure=False)
    assert res.status == "failed" and res.stats["status"] == "failed"


@pytest.mark.slow
def test_the_test_at_the_cap_judges_the_last_window_and_moves_nothing(result, body, sdf, pattern):
    # the short rule can never hold (a run of 10**6 calm substeps), so every
    # drape reaches the cap, 250 substeps after the skirt settled by it
    cap = result.stats["settle_steps"] + 250
    prm = dataclasses.replace(PRM, settle_steps=10**6, max_settle_steps=cap)
    ok = drape(pattern, *body, prm, sdf=sdf, raise_on_failure=False)
    s = ok.stats
    assert ok.status == "ok" and s["settled"] and s["settled_by"] == "long_window"
    assert s["settle_steps"] == cap and result.stats["settled_by"] == "speed"
    lw = s["long_window"]
    assert lw["substeps"] == PRM.settle_long_window
    assert lw["speed_m_s"] < PRM.settle_speed and lw["excursion_m"] <= PRM.settle_excursion
    # the widest swing includes where the window ends
    assert lw["excursion_m"] >= lw["speed_m_s"] * lw["substeps"] * PRM.dt * (1 - 1e-12)
    assert 0 < lw["excursion_m"]
    # a tighter swing bound fails the same state, with both figures named
    tight = drape(
        pattern,
        *body,
        dataclasses.replace(prm, settle_excursion=lw["excursion_m"] / 2),
        sdf=sdf,
        raise_on_failure=False,
    )
    assert tight.status == "failed" and not tight.stats["settled"] and tight.stats["settled_by"] is None
    msg = tight.failures[0]
    assert msg.startswith(f"did not settle within {cap} steps")
    assert f"over the last {PRM.settle_long_window}: " in msg and "mm the widest swing" in msg
    assert tight.V.tobytes() == ok.V.tobytes()
    assert tight.stats["long_window"] == lw
    # no test with a window of 0, nor where the cap is shorter than the window
    for kw in ({"settle_long_window": 0}, {"settle_long_window": cap + 1}):
        r = drape(pattern, *body, dataclasses.replace(prm, **kw), sdf=sdf, raise_on_failure=False)
        assert r.status == "failed" and r.stats["long_window"] is None
        assert "widest swing" not in r.failures[0]
        assert r.V.tobytes() == ok.V.tobytes()
    # a window as long as the cap starts at the weld
    r = drape(pattern, *body, dataclasses.replace(prm, settle_long_window=cap), sdf=sdf, raise_on_failure=False)
    assert r.stats["long_window"]["substeps"] == cap and r.status == "failed"
    assert r.stats["long_window"]["excursion_m"] > 0.01


def _folded_sheet():
    """A 16 x 8 cm strip folded back over itself, the top layer 2 mm above
    the bottom one, far from the test body; then one vertex of the top layer
    pushed 3 mm below the bottom layer, so that its triangles cross it."""
    k, nv = 8, 9
    V = np.array(
        [
            [1.0 + 0.01 * (i if i <= k else 2 * k - i), 0.01 * j, 0.0 if i <= k else 0.002]
            for i in range(2 * k + 1)
            for j in range(nv)
        ]
    )
    F = np.array(
        [
            f
            for i in range(2 * k)
            for j in range(nv - 1)
            for f in (
                [i * nv + j, (i + 1) * nv + j, i * nv + j + 1],
                [i * nv + j + 1, (i + 1) * nv + j, (i + 1) * nv + j + 1],
            )
        ]
    )
    assert count_self_intersecting_faces(V, F) == 0
    c = (2 * k - 3) * nv + 4
    V[c, 2] = -0.003
    return V, F, c


def test_untangle_smooths_crossed_layers_apart(sdf):
    V, F, c = _folded_sheet()
    mask = self_intersecting_faces(V, F)
    assert mask.sum() > 0
    X, Vel = V.copy(), np.ones_like(V)
    rounds, left, moved, dmax = untangle(
        X, Vel, F, mask, ring_csr(len(X), F), self_intersecting_faces, sdf, DrapeParams()
    )
    assert rounds == 1 and left == 0 and count_self_intersecting_faces(X, F) == 0
    # the pushed vertex is back between the layers' heights, above the bottom one
    assert 0.0 < X[c, 2] < 0.002
    d = np.linalg.norm(X - V, axis=1)
    assert moved == int((d > 0).sum()) and dmax == pytest.approx(d.max())
    # only the crossed faces' vertices and their rings move, and their velocity is zeroed
    near = np.linalg.norm(V[:, :2] - V[c, :2], axis=1) < 0.035
    assert (d[~near] == 0).all() and (Vel[d > 0] == 0).all() and (Vel[~near] == 1).all()


@pytest.mark.slow
def test_settled_drape_with_crossed_faces_is_untangled_and_settles_again(result, body, sdf, pattern):
    # a test that reports three crossed faces the first time it is asked:
    # the drape untangles them, settles again by the rule and then passes
    calls = []

    def found(V, F):
        m = self_intersecting_faces(V, F)
        calls.append(int(m.sum()))
        if len(calls) == 1:
            m[:3] = True
        return m

    r = drape(pattern, *body, PRM, sdf=sdf, self_intersections=found)
    (u,) = r.stats["untangles"]
    assert u["faces"] == 3 and u["faces_left"] == 0 and u["rounds"] == 1
    assert u["step"] == result.stats["settle_steps"]  # where the untouched drape stopped
    assert r.status == "ok" and r.stats["settled"] and r.stats["settle_steps"] > u["step"] + PRM.settle_window
    assert r.stats["gates"]["self_intersecting_faces"] == 0
    assert result.stats["untangles"] == []
    # with untangle off the same report fails the gate
    calls.clear()
    off = drape(
        pattern, *body, dataclasses.replace(PRM, untangle=0), sdf=sdf, self_intersections=found, raise_on_failure=False
    )
    assert off.V.tobytes() == result.V.tobytes() and off.failures == ["3 self-intersecting faces"]
    # and so it does on a mesh fine against the thickness (the untangle
    # runs where the median rest edge is >= 1.75 x the thickness)
    calls.clear()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(untangle_module, "UNTANGLE_EDGES", 1e6)
        fine = drape(pattern, *body, PRM, sdf=sdf, self_intersections=found, raise_on_failure=False)
    assert fine.stats["untangles"] == [] and fine.V.tobytes() == result.V.tobytes()
    assert fine.failures == ["3 self-intersecting faces"]


@pytest.mark.slow
def test_contact_thickness_follows_a_fine_mesh(result, body, sdf, pattern):
    # the skirt's edges are long against 4 mm: the thickness as given; where
    # thickness_per_edge x the median rest edge is smaller, that is used
    # (and recorded beside the parameters as given)
    assert result.stats["thickness_m"] == PRM.thickness
    uv, F = pattern.rest_uv, pattern.faces
    median = np.median(np.concatenate([np.linalg.norm(uv[F[:, i]] - uv[F[:, (i + 1) % 3]], axis=1) for i in range(3)]))
    assert 0.42 * median > PRM.thickness
    ratio = 0.5 * PRM.thickness / median
    prm = dataclasses.replace(PRM, thickness_per_edge=ratio, max_sew_steps=3)
    r = drape(pattern, *body, prm, sdf=sdf, raise_on_failure=False)
    assert r.stats["thickness_m"] == pytest.approx(0.5 * PRM.thickness)
    assert r.stats["params"]["thickness"] == PRM.thickness and r.stats["params"]["thickness_per_edge"] == ratio
    off = drape(pattern, *body, dataclasses.replace(prm, thickness_per_edge=0), sdf=sdf, raise_on_failure=False)
    assert off.stats["thickness_m"] == PRM.thickness and off.V.tobytes() != r.V.tobytes()


@pytest.mark.slow
def test_strain_limit_passes_follow_the_vertex_count(result, body, sdf, pattern):
    # a mesh of strain_limit_vertices or fewer gets strain_limit_passes; a
    # finer one ceil(passes x sqrt(n / strain_limit_vertices)), recorded in
    # the statistics beside the parameters as given
    n = result.stats["vertices"]
    assert n <= PRM.strain_limit_vertices and result.stats["strain_limit_passes"] == PRM.strain_limit_passes
    # one pass against three, with every stretch over the limit (at 1.05
    # nothing on this small skirt is over it in the first steps)
    short = dataclasses.replace(PRM, max_settle_steps=5, strain_limit_passes=1, strain_limit=1.0)
    scaled = dataclasses.replace(short, strain_limit_vertices=n // 5)
    r = drape(pattern, *body, scaled, sdf=sdf, raise_on_failure=False)
    assert r.stats["strain_limit_passes"] == int(np.ceil(np.sqrt(n / (n // 5)))) == 3
    assert r.stats["params"]["strain_limit_passes"] == 1
    # and they are used: after 5 settle steps the three passes have held
    # the stretch closer to the limit (1.068 against 1.090)
    few = drape(pattern, *body, short, sdf=sdf, raise_on_failure=False)
    assert few.stats["strain_limit_passes"] == 1
    assert r.stats["gates"]["stretch_max"] < few.stats["gates"]["stretch_max"] - 0.01
    off = drape(pattern, *body, dataclasses.replace(scaled, strain_limit_vertices=0), sdf=sdf, raise_on_failure=False)
    assert off.V.tobytes() == few.V.tobytes()


@pytest.mark.slow
def test_seams_that_cannot_close_fail(body, sdf, pattern):
    prm = dataclasses.replace(PRM, max_sew_steps=3)
    with pytest.raises(DrapeFailedError, match="seams did not close within 3 sew steps"):
        drape(pattern, *body, prm, sdf=sdf)


@pytest.mark.slow
def test_gates_detect_each_defect(result, pattern, sdf):
    V, F = result.V, result.F
    Dinv, _ = rest_frames(pattern.rest_uv, pattern.faces)
    weld = weld_map(len(pattern.placed), pattern.seam_pairs)

    def gates(V_, F_=F, gap=0.0):
        smax, smin = deformation_singular_values(V_, F_, Dinv)
        return drape_gates.compute_gates(
            V_,
            F_,
            smax,
            smin,
            sdf.exact_signed_distance,
            seam_gap_before_weld=gap,
            seam_pairs=pattern.seam_pairs,
            weld=weld,
            self_intersections=self_intersecting_faces,
        )

    assert drape_gates.gate_failures(gates(V)) == []
    # a vertex pushed 5 mm into the body
    W = V.copy()
    k = int(np.argmin(sdf.exact_signed_distance(V)))
    d, g = sdf.query(W[k : k + 1])
    W[k] -= (d[0] + 0.005) * g[0] / np.linalg.norm(g[0])
    f = drape_gates.gate_failures(gates(W))
    assert any("inside the body" in m for m in f)
    # uniform 20 % growth: stretch gate
    c = V.mean(axis=0)
    f = drape_gates.gate_failures(gates(c + 1.2 * (V - c)))
    assert any("max stretch 1.2" in m for m in f)
    # open seams before welding
    assert any("seam gap before welding" in m for m in drape_gates.gate_failures(gates(V, gap=0.002)))
    # a flipped face: orientation gate
    F2 = F.copy()
    F2[0] = F2[0, ::-1]
    assert "garment faces are not consistently oriented" in drape_gates.gate_failures(gates(V, F2))


def test_pymeshlab_counts_crossing_triangles():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, -0.5], [0.3, 0.2, 0.5], [0.2, 0.3, 0.5]], dtype=float)
    F = np.array([[0, 1, 2], [3, 4, 5]])
    assert count_self_intersecting_faces(V, F) == 2
    V[3:, 2] += 1.0  # lift the second triangle clear
    assert count_self_intersecting_faces(V, F) == 0


def test_self_contact_pushes_a_vertex_to_the_thickness():
    # a triangle in z = 0 and a lone vertex 1 mm above its interior
    X = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.02, 0.02, 0.001]], dtype=float)
    F = np.array([[0, 1, 2]], dtype=np.int64)
    ring = ring_csr(4, F)
    Xprev = X.copy()
    n = self_contact(X, Xprev, F, np.arange(4), ring, 0.004, 0.11)
    assert n == 1
    b = np.array([1 - 0.2 - 0.2, 0.2, 0.2])
    gap = X[3, 2] - b @ X[:3, 2]
    assert gap == pytest.approx(0.004)
    # a vertex that started below stays below
    X = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.02, 0.02, -0.001]], dtype=float)
    self_contact(X, X.copy(), F, np.arange(4), ring, 0.004, 0.11)
    assert X[3, 2] - b @ X[:3, 2] == pytest.approx(-0.004)
    # topological neighbours (a corner of the triangle) are not contacts
    X = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], dtype=float)
    assert self_contact(X, X.copy(), F, np.arange(3), ring_csr(3, F), 0.004, 0.11) == 0


def test_self_contact_sees_a_fold_onto_the_neighbouring_triangle():
    # triangles (0,1,2) and (1,3,2) share an edge; vertex 3 is folded back
    # 1 mm over the first one's interior: not a corner of it, so a contact
    # (the wider 1-ring skip, ring1=False, does not see it)
    X0 = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.02, 0.03, 0.001]], dtype=float)
    F = np.array([[0, 1, 2], [1, 3, 2]], dtype=np.int64)
    ring = ring_csr(4, F)
    X = X0.copy()
    assert self_contact(X, X0.copy(), F, np.arange(4), ring, 0.004, 0.11, ring1=True) >= 1
    assert X[3, 2] > 0.001
    X = X0.copy()
    assert self_contact(X, X0.copy(), F, np.arange(4), ring, 0.004, 0.11, ring1=False) == 0
    np.testing.assert_array_equal(X, X0)


def test_self_contact_near_distance_for_the_neighbouring_triangle():
    # the same fold: with near = 0.5 mm for vertex 3 the fold 1 mm over the
    # neighbouring triangle is left alone, at 0.3 mm it is pushed to 0.5 mm,
    # and one that went through (started above, now below) is pushed back
    # to its side; near = the thickness is the default
    F = np.array([[0, 1, 2], [1, 3, 2]], dtype=np.int64)
    ring = ring_csr(4, F)
    b = np.array([0.95, 0.02, 0.03])  # vertex 3's barycentrics over triangle 0
    near = np.array([0.004, 0.004, 0.004, 0.0005])
    X0 = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.002, 0.003, 0.001]], dtype=float)
    for z, expect in ((0.001, None), (0.0003, 0.0005)):
        X0[3, 2] = z
        X = X0.copy()
        n = self_contact(X, X0.copy(), F, np.arange(4), ring, 0.004, 0.11, ring1=True, near=near)
        if expect is None:
            assert n == 0
            np.testing.assert_array_equal(X, X0)
        else:
            assert n == 1
            assert X[3, 2] - b @ X[:3, 2] == pytest.approx(expect)
    Xprev = X0.copy()
    Xprev[3, 2] = 0.001
    X0[3, 2] = -0.0002
    X = X0.copy()
    assert self_contact(X, Xprev, F, np.arange(4), ring, 0.004, 0.11, ring1=True, near=near) == 1
    assert X[3, 2] - b @ X[:3, 2] == pytest.approx(0.0005)
    X = X0.copy()
    self_contact(X, Xprev, F, np.arange(4), ring, 0.004, 0.11, ring1=True)
    assert X[3, 2] - b @ X[:3, 2] == pytest.approx(0.004)
    with pytest.raises(ValueError, match="near"):
        self_contact(X, Xprev, F, np.arange(4), ring, 0.004, 0.11, ring1=True, near=near[:3])


def _layered_cloth(layers=3, k=14, gap=0.002, seed=0):
    # `layers` jittered grid sheets 2 mm apart (every vertex within the
    # thickness of the sheets above and below it)
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.linspace(0, 0.1, k), np.linspace(0, 0.1, k))
    V, F = [], []
    for li in range(layers):
        # each sheet shifted in-plane, so that vertices lie over the
        # interiors of the other sheets' triangles
        off = (0.37 * li) % 1.0 * 0.1 / (k - 1)
        P = np.column_stack([xs.ravel() + off, ys.ravel() + 0.5 * off, np.full(k * k, li * gap)])
        P += rng.normal(scale=3e-4, size=P.shape)
        base = li * k * k
        for i in range(k - 1):
            for j in range(k - 1):
                a = base + i * k + j
                F += [[a, a + 1, a + k], [a + 1, a + k + 1, a + k]]
        V.append(P)
    return np.concatenate(V), np.array(F, dtype=np.int64)


def test_inelastic_contact_stops_a_pushed_vertex_without_throwing_it():
    dt = 0.005
    Xprev = np.zeros((4, 3))
    # before the push: vertex 0 approaching (-z) at 0.2 m/s, vertex 1 moving
    # away at 0.1 m/s, vertex 2 approaching, vertex 3 not pushed
    Zsc = np.array([[0, 0, -0.001], [0, 0, 0.0005], [0.001, 0, -0.0002], [0, 0.001, 0]])
    push = np.array([[0, 0, 0.003], [0, 0, 0.002], [0, 0, 0.0001], [0, 0, 0]])
    Vel = (Zsc + push - Xprev) / dt
    V0 = Vel.copy()
    inelastic_velocity(Vel, Zsc, push, Xprev, dt)
    assert Vel[0] == pytest.approx([0, 0, 0])  # stopped, not thrown up at 0.4 m/s
    assert Vel[1] == pytest.approx([0, 0, 0.1])  # keeps only its own 0.1 m/s
    # the small push leaves it approaching: untouched; the tangent part stays
    np.testing.assert_array_equal(Vel[2], V0[2])
    np.testing.assert_array_equal(Vel[3], V0[3])


def test_cloth_friction_slows_a_pushed_vertex_across_its_push():
    dt = 0.005
    Xprev = np.zeros((3, 3))
    # each pushed up by 1 mm (normal impulse 0.2 m/s); sliding in x at 0.1,
    # 0.5 m/s, the third not pushed
    Zsc = np.array([[0.0005, 0, 0], [0.0025, 0, 0], [0.001, 0, 0]])
    push = np.array([[0, 0, 0.001], [0, 0, 0.001], [0, 0, 0]])
    base = (Zsc + push - Xprev) / dt
    free = base.copy()
    inelastic_velocity(free, Zsc, push, Xprev, dt)
    for mu, slow in ((0.3, 0.5 - 0.3 * 0.2), (1.0, 0.5 - 0.2)):
        Vel = base.copy()
        inelastic_velocity(Vel, Zsc, push, Xprev, dt, mu)
        # the normal part as without friction; across: Coulomb, mu x 0.2 m/s
        # off, never past a stop
        assert Vel[0, 2] == pytest.approx(free[0, 2]) and Vel[1, 2] == pytest.approx(free[1, 2])
        assert Vel[0, 0] == pytest.approx(max(0.1 - mu * 0.2, 0.0))
        assert Vel[1, 0] == pytest.approx(slow)
        np.testing.assert_array_equal(Vel[2], base[2])
    Vel = base.copy()
    inelastic_velocity(Vel, Zsc, push, Xprev, dt, 0.0)
    np.testing.assert_array_equal(Vel, free)
    with pytest.raises(BadParameterError, match="'cloth_friction' must be >= 0"):
        DrapeParams(cloth_friction=-0.1)


def test_self_contact_bytes_do_not_depend_on_threads_or_cells():
    import numba

    X0, F = _layered_cloth()
    n = len(X0)
    ring = ring_csr(n, F)
    Xprev = X0.copy()
    Xprev[:, 2] *= 1.0001  # sides taken from a nearby earlier state
    results = []
    saved = numba.get_num_threads()
    try:
        for threads in sorted({1, saved}):
            numba.set_num_threads(threads)
            for cell in (0.004, 0.011, 0.05, 1.0):
                X = X0.copy()
                pairs = self_contact(X, Xprev, F, np.arange(n), ring, 0.004, cell, ring1=True)
                results.append((pairs, X))
    finally:
        numba.set_num_threads(saved)
    assert results[0][0] > 0
    for pairs, X in results[1:]:
        assert pairs == results[0][0]
        np.testing.assert_array_equal(X, results[0][1])


def test_self_contact_handles_a_vertex_with_many_contacts():
    # 30 sheets 0.1 mm apart: the middle vertices are within the thickness
    # of dozens of triangles (more than the first pass has room for)
    X0, F = _layered_cloth(layers=30, k=5, gap=1e-4)
    n = len(X0)
    X = X0.copy()
    pairs = self_contact(X, X0.copy(), F, np.arange(n), ring_csr(n, F), 0.004, 0.02, ring1=True)
    assert pairs > 16 * 25
    assert np.isfinite(X).all() and not np.array_equal(X, X0)


def test_edge_contact_pushes_an_edge_straddling_an_arm_out():
    # an "arm" (closed cylinder, radius 3 cm, axis z) and a cloth edge across
    # it with both ends outside: vertex contact cannot see it, edge contact can
    import open3d as o3d

    cyl = o3d.geometry.TriangleMesh.create_cylinder(radius=0.03, height=0.4, resolution=64, split=8)
    arm = BodySDF(np.asarray(cyl.vertices), np.asarray(cyl.triangles), spacing=0.004)
    X = np.array([[-0.04, 0.005, 0.0], [0.04, 0.005, 0.0], [0.06, 0.005, 0.0], [0.1, 0.005, 0.0]])
    E = np.array([[0, 1], [2, 3]])
    assert (arm.exact_signed_distance(X) > 0.005).all()
    assert arm.exact_signed_distance(X[:2].mean(0)[None])[0] < -0.02
    pairs = np.array([[1, 2]])  # vertices 1 and 2 are a seam pair
    before = X[2] - X[1]
    n = project_edges(X, E, arm, 0.0015, passes=3, pairs=pairs)
    assert n >= 1
    assert arm.exact_signed_distance(X[:2].mean(0)[None])[0] > 0.001
    # the pair moved alike, the untouched edge's far end did not move
    np.testing.assert_allclose(X[2] - X[1], before, atol=1e-12)
    np.testing.assert_array_equal(X[3], [0.1, 0.005, 0.0])
    # an edge resting outside the clearance is left alone
    Y = np.array([[-0.04, 0.05, 0.0], [0.04, 0.05, 0.0]])
    assert project_edges(Y, E[:1], arm, 0.0015) == 0
    np.testing.assert_array_equal(Y, [[-0.04, 0.05, 0.0], [0.04, 0.05, 0.0]])


def _grid_sheet(n=10):
    u, v = np.meshgrid(np.linspace(0.0, 0.2, n), np.linspace(0.0, 0.2, n))
    uv = np.column_stack([u.ravel(), v.ravel()])
    F = []
    for i in range(n - 1):
        for j in range(n - 1):
            a = i * n + j
            F += [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
    return uv, np.array(F, dtype=np.int64)


def test_strain_limit_pulls_a_stretched_patch_back_and_leaves_the_rest():
    uv, F = _grid_sheet()
    Dinv, _ = rest_frames(uv, F)
    R = rest_offsets(Dinv)
    # corners relative to the centroid reproduce the rest edges
    D = np.stack([uv[F[:, 1]] - uv[F[:, 0]], uv[F[:, 2]] - uv[F[:, 0]]], axis=2)
    np.testing.assert_allclose(R[:, 1] - R[:, 0], D[:, :, 0], atol=1e-12)
    np.testing.assert_allclose(R[:, 2] - R[:, 0], D[:, :, 1], atol=1e-12)
    X0 = np.column_stack([uv, np.zeros(len(uv))])
    # a bump stretches the middle of the sheet; one corner is compressed
    r2 = ((uv - 0.1) ** 2).sum(1)
    X0[:, 2] = 0.03 * np.exp(-r2 / 0.0015)
    X0[0, :2] += [0.01, 0.01]
    s0, c0 = deformation_singular_values(X0, F, Dinv)
    assert s0.max() > 1.2 and c0.min() < 0.8
    X = X0.copy()
    strain_limit(X, F, Dinv, R, 1.05, 200)
    s1, c1 = deformation_singular_values(X, F, Dinv)
    assert s1.max() < 1.06
    # triangles that were within the limit and away from the bump keep
    # their shape; compression is not limited
    far = np.flatnonzero(r2 > 0.012)
    assert np.abs(X[far] - X0[far]).max() < 1e-3
    assert c1.min() < 0.85
    # deterministic, and a sheet within the limit is not touched
    X2 = X0.copy()
    strain_limit(X2, F, Dinv, R, 1.05, 200)
    np.testing.assert_array_equal(X, X2)
    flat = np.column_stack([uv * 1.04, np.zeros(len(uv))])
    before = flat.copy()
    assert strain_limit(flat, F, Dinv, R, 1.05, 5) == 0
    np.testing.assert_array_equal(flat, before)


def test_strain_limit_height_order():
    # the limit's sweep from the highest triangle down: the same triangles,
    # sorted by centroid height (ties in mesh order), adjacency to match;
    # converged, every triangle within the limit either way
    from types import SimpleNamespace

    uv, F = _grid_sheet()
    Dinv, _ = rest_frames(uv, F)
    X0 = np.column_stack([uv[:, 0], np.zeros(len(uv)), uv[:, 1]])  # a hanging sheet, z up
    X0[:, 2] *= 1.0 + 2.0 * uv[:, 1]  # stretched more towards the top (up to 1.8)
    sysm = SimpleNamespace(F=F, Dinv=Dinv, R=rest_offsets(Dinv))
    set_limit_order(sysm, X0, "mesh")
    assert not hasattr(sysm, "limit_terms")
    set_limit_order(sysm, X0, "height")
    Fs, Ds, Rs = sysm.limit_terms
    z = X0[Fs, 2].sum(axis=1)
    assert sorted(map(tuple, Fs)) == sorted(map(tuple, F)) and np.all(np.diff(z) <= 0)
    np.testing.assert_array_equal(Rs, rest_offsets(Ds))
    t = int(np.flatnonzero((F == Fs[0]).all(axis=1))[0])
    np.testing.assert_array_equal(Ds[0], Dinv[t])
    for order in [(F, Dinv, sysm.R, None), (Fs, Ds, Rs, sysm.limit_adjacency)]:
        X = X0.copy()
        assert deformation_singular_values(X, F, Dinv)[0].max() > 1.2
        strain_limit(X, *order[:3], 1.05, 500, order[3])
        assert deformation_singular_values(X, F, Dinv)[0].max() <= 1.05 + 1e-9
    with pytest.raises(BadParameterError, match="'strain_limit_order' expects one of 'mesh', 'height'"):
        DrapeParams(strain_limit_order="random")


def test_body_sdf_matches_exact_distance(body, sdf):
    rng = np.random.default_rng(3)
    V, _ = body
    P = V[rng.choice(len(V), 300)] + rng.normal(scale=0.01, size=(300, 3))
    d, _ = sdf.query(P)
    np.testing.assert_allclose(d, sdf.exact_signed_distance(P), atol=1e-3)


@pytest.mark.slow
def test_exact_distance_sign_is_a_majority_of_rays():
    # a skirt hem vertex 109 mm from the pear body, between the legs: one
    # ray's parity reads it 109 mm inside (a ray through an edge of the
    # body), which would fail a drape that passes; the sign is a majority
    # of rays
    from gst_filters.io.bodies import load_body

    V, F = load_body("pear")
    P = np.array([[0.03792577519788004, -0.1244232676713106, 0.39254491834738525]])
    sdf = BodySDF(V, F)
    d = sdf.exact_signed_distance(P)[0]
    assert d > 0.1
    assert abs(d - sdf.query(P)[0][0]) < 1e-3  # the grid, its signs mended, agrees


def test_bad_inputs(body, pattern):
    with pytest.raises(BadParameterError, match="'thickness' must be > 0"):
        DrapeParams(thickness=0)
    with pytest.raises(BadParameterError, match="unknown drape setting"):
        DrapeParams.from_dict({"stiffness": 1.0})
    with pytest.raises(BadParameterError, match="'self_contact_near' must be >= 0 and <= 1"):
        DrapeParams(self_contact_near=1.5)
    with pytest.raises(BadParameterError, match="'self_contact_near' must be >= 0"):
        DrapeParams(self_contact_near=-0.1)
    with pytest.raises(BadParameterError, match="'thickness_per_edge' must be >= 0"):
        DrapeParams(thickness_per_edge=-1)
    with pytest.raises(BadParameterError, match="'strain_limit_vertices' must be >= 0"):
        DrapeParams(strain_limit_vertices=-1)
    with pytest.raises(BadParameterError, match="'settle_long_window' must be >= 0"):
        DrapeParams(settle_long_window=-1)
    with pytest.raises(BadParameterError, match="'settle_excursion' must be > 0"):
        DrapeParams(settle_excursion=0.0)
    bad = dataclasses.replace(pattern, faces=pattern.faces + 10**6)
    with pytest.raises(BadMeshError, match="face index out of range"):
        validate_pattern(bad)
    bad = dataclasses.replace(pattern, seam_pairs=np.array([[0, 0]]))
    with pytest.raises(BadMeshError, match="joins a vertex to itself"):
        validate_pattern(bad)


# --------------------------------------------------------------------------
# the filter and the command line
# --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def files(tmp_path_factory, body, pattern):
    from gst_filters.io.mesh import write_mesh
    from gst_filters.io.placed import save_placed_pattern

    d = tmp_path_factory.mktemp("drape_inputs")
    write_mesh(d / "body.ply", *body)
    save_placed_pattern(d / "skirt.npz", pattern)
    return d


def test_placed_pattern_file_round_trip(files, pattern):
    from gst_filters.io.placed import load_placed_pattern

    q = load_placed_pattern(files / "skirt.npz")
    for k in ("rest_uv", "placed", "faces", "panel", "seam_pairs"):
        np.testing.assert_array_equal(getattr(q, k), getattr(pattern, k))
    assert q.panel_names == ["front", "back"] and q.meta == pattern.meta


@pytest.mark.slow
def test_filter_generate_garment_by_cloth_drape(files, result):
    import pymeshlab

    import gst_filters

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(files / "body.ply"))
    out = gst_filters.apply_filter(
        ms,
        "generate_garment_by_cloth_drape",
        body=0,
        pattern_file=str(files / "skirt.npz"),
    )
    assert ms.mesh_number() == 2 and ms.mesh(1).label() == "skirt"
    assert out["status"] == "ok" and out["gates"]["self_intersecting_faces"] == 0 and out["untangles"] == []
    q = ms.mesh(1).vertex_scalar_array()
    assert q.max() == pytest.approx(out["gates"]["stretch_max"])
    # same topology as the kernel's drape (the filter drapes at the default
    # settings: a 5 mm SDF grid against 8 mm, the contact weight 100 against 1)
    np.testing.assert_array_equal(ms.mesh(1).face_matrix(), result.F)
    with pytest.raises(BadParameterError, match="'pattern_file' \\(PatternFile\\) is required"):
        gst_filters.apply_filter(ms, "generate_garment_by_cloth_drape", body=0)
    # a vertex count: a placed pattern has one already; a count under 50 is refused; no layer added
    from gst_filters.errors import BadFileError

    with pytest.raises(BadFileError, match="triangulated already"):
        gst_filters.apply_filter(
            ms, "generate_garment_by_cloth_drape", body=0, pattern_file=str(files / "skirt.npz"), vertices=2000
        )
    with pytest.raises(BadParameterError, match="'vertices' \\(Vertices\\) must be 0 or >= 50, got 10"):
        gst_filters.apply_filter(
            ms, "generate_garment_by_cloth_drape", body=0, pattern_file=str(files / "skirt.npz"), vertices=10
        )
    assert ms.mesh_number() == 2


@pytest.mark.slow
def test_cli_drape(files, tmp_path):
    import json

    from click.testing import CliRunner

    from gst_filters.io.mesh import read_mesh, read_vertex_attributes
    from runner.cli import main

    out = tmp_path / "skirt.ply"
    args = [
        "drape",
        str(files / "skirt.npz"),
        "-b",
        str(files / "body.ply"),
        "-o",
        str(out),
        "--set",
        f"contact_weight={PRM.contact_weight}",
        "-q",
    ]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    V, F = read_mesh(out)
    stats = json.loads((tmp_path / "skirt.json").read_text())
    assert stats["status"] == "ok" and stats["vertices"] == len(V)
    att = read_vertex_attributes(out)
    assert att["stretch"].max() == pytest.approx(stats["gates"]["stretch_max"])
    # no overwrite without --force; exit 2 with one line
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2
    assert r.output.strip().splitlines()[-1] == f"error: {out}: exists; refusing to overwrite"
    assert CliRunner().invoke(main, args + ["--force"]).exit_code == 0
    # bad input: a file that is not a pattern, a bad parameter
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"nope")
    r = CliRunner().invoke(main, ["drape", str(bad), "-b", str(files / "body.ply"), "-o", str(tmp_path / "x.ply")])
    assert r.exit_code == 2 and r.output.startswith(f"error: {bad}: cannot read placed pattern")
    r = CliRunner().invoke(main, args[:-1] + ["--set", "thickness=-1", "--force"])
    assert r.exit_code == 2 and "error: drape setting 'thickness' must be > 0" in r.output
    r = CliRunner().invoke(main, args[:-1] + ["--set", "settle_window=0", "--force"])
    assert r.exit_code == 2 and "error: drape setting 'settle_window' must be >= 1" in r.output
    r = CliRunner().invoke(main, args[:-1] + ["--set", "untangle=-1", "--force"])
    assert r.exit_code == 2 and "error: drape setting 'untangle' must be >= 0" in r.output
    r = CliRunner().invoke(main, args[:-1] + ["--set", "settle_long_window=-5", "--force"])
    assert r.exit_code == 2 and "error: drape setting 'settle_long_window' must be >= 0" in r.output
    r = CliRunner().invoke(main, args[:-1] + ["--set", "settle_excursion=nan", "--force"])
    assert r.exit_code == 2 and "error: drape setting 'settle_excursion' expects a finite number" in r.output
    # a research setting is NAME=VALUE of its type; a public one has its own option
    for bad, msg in (
        (["--set", "stiffness=1"], "error: --set 'stiffness=1': unknown drape setting 'stiffness'"),
        (["--set", "iterations=2.5"], "error: --set 'iterations=2.5': iterations must be an integer"),
        (["--set", "untangle"], "error: --set 'untangle': expected NAME=VALUE"),
        (["--set", "seed=3"], "error: --set 'seed=3': seed has its own option, --seed"),
        (["--set", "untangle=1", "--set", "untangle=2"], "error: --set 'untangle=2': untangle is given twice"),
    ):
        r = CliRunner().invoke(main, args[:-1] + bad + ["--force"])
        assert r.exit_code == 2 and r.output.strip().splitlines()[-1].startswith(msg), r.output
    r = CliRunner().invoke(main, args[:-1] + ["--arm-placement", "centreline", "--force"])
    assert r.exit_code == 2 and r.output.strip() == (
        f"error: {files / 'skirt.npz'}: a placed pattern is placed already; an arm placement applies to a "
        "pattern spec (.json) or a library style"
    )
    r = CliRunner().invoke(main, args[:-1] + ["--vertices", "2000", "--force"])
    assert r.exit_code == 2 and r.output.strip() == (
        f"error: {files / 'skirt.npz'}: a placed pattern is triangulated already; a vertex count applies to a "
        "pattern spec (.json) or a library style"
    )
    r = CliRunner().invoke(main, args[:-1] + ["--vertices", "2000", "--edge-length", "0.01", "--force"])
    assert r.exit_code == 2 and r.output.strip() == "error: --vertices and --edge-length exclude each other"
    r = CliRunner().invoke(main, args[:-1] + ["--vertices", "10", "--force"])
    assert r.exit_code == 2 and r.output.strip() == "error: --vertices must be >= 50, got 10"
    r = CliRunner().invoke(main, args + ["--set", "untangle=0", "--force"])
    summary = json.loads(r.output.strip().splitlines()[-1])
    assert r.exit_code == 0 and summary["untangles"] == 0
    assert summary["settled_by"] == "speed" and summary["settle_steps"] < 3000
    assert json.loads((tmp_path / "skirt.json").read_text())["params"]["untangle"] == 0
    # a failed drape writes its stats but no mesh
    out2 = tmp_path / "capped.ply"
    r = CliRunner().invoke(
        main,
        [
            "drape",
            str(files / "skirt.npz"),
            "-b",
            str(files / "body.ply"),
            "-o",
            str(out2),
            "--set",
            "max_settle_steps=3",
            "-q",
        ],
    )
    assert r.exit_code == 2 and "did not settle within 3 steps" in r.output
    assert not out2.exists()
    assert json.loads((tmp_path / "capped.json").read_text())["status"] == "failed"


@pytest.mark.slow
def test_drape_input_accepts_library_style_names():
    from gst_filters.errors import BadFileError
    from gst_filters.io.bodies import load_body
    from gst_filters.io.pattern_files import sample_pattern
    from gst_filters.io.placed import pattern_input

    V, F = load_body("banana")
    pp = pattern_input("tshirt_fitted", V, F, edge_length_m=0.06)
    assert pp.meta["pattern"] == "tshirt_fitted"
    assert pp.panel_names == [p.name for p in sample_pattern("tshirt_fitted").panels]
    with pytest.raises(BadFileError, match="nor a library style"):
        pattern_input("tshirt_nosuch", V, F)


@pytest.mark.slow
def test_a_vertex_count_places_a_style_as_the_dataset_build_does(files):
    # the same placement, bit for bit, as the build's for --vertices-for
    # (the manifest's edge length is rounded; placed from it, the pattern
    # is 1e-7 m off and drapes differently)
    from gst_filters.dataset.sources import library_style_sources
    from gst_filters.errors import BadFileError
    from gst_filters.io.bodies import load_body
    from gst_filters.io.placed import pattern_input

    V, F = load_body("pear")
    src = library_style_sources(["tshirt_vneck"], vertices_for={"tshirt_vneck": 2000}, coarse_vertices=300)[0]
    built = src.placer(V, F, "pear")
    mine = pattern_input("tshirt_vneck", V, F, vertices=2000, coarse_vertices=300)
    for a, b in ((built, mine), (built.coarse, mine.coarse)):
        np.testing.assert_array_equal(a.placed, b.placed)
        np.testing.assert_array_equal(a.faces, b.faces)
        np.testing.assert_array_equal(a.seam_pairs, b.seam_pairs)
    assert mine.coarse is not None and mine.coarse.coarse is None
    rounded = pattern_input("tshirt_vneck", V, F, edge_length_m=src.info["edge_length_m"], coarse_vertices=300)
    assert rounded.placed.shape == built.placed.shape
    assert 0 < np.abs(rounded.placed - built.placed).max() < 1e-6
    with pytest.raises(BadFileError, match="triangulated already"):
        pattern_input(str(files / "skirt.npz"), V, F, vertices=2000)
    # the sleeves round the arm's centreline: the build's and the drape's
    # placements agree too, the build records it (so --reuse tells them
    # apart) and the coarse levels are placed the same way
    src_cl = library_style_sources(
        ["tshirt_vneck"], vertices_for={"tshirt_vneck": 2000}, coarse_vertices=300, arm_placement="centreline"
    )[0]
    assert src_cl.info == {**src.info, "arm_placement": "centreline"} and "arm_placement" not in src.info
    built_cl = src_cl.placer(V, F, "pear")
    mine_cl = pattern_input("tshirt_vneck", V, F, vertices=2000, coarse_vertices=300, arm_placement="centreline")
    for a, b in ((built_cl, mine_cl), (built_cl.coarse, mine_cl.coarse)):
        np.testing.assert_array_equal(a.placed, b.placed)
        assert b.meta["arm_placement"] == "centreline"
    assert not np.array_equal(built_cl.placed, built.placed)
    with pytest.raises(BadFileError, match="placed already; an arm placement applies"):
        pattern_input(str(files / "skirt.npz"), V, F, arm_placement="centreline")
    with pytest.raises(BadParameterError, match="arm placement must be one of"):
        library_style_sources(["tshirt_vneck"], arm_placement="bent")
    # one style's own placement
    two = library_style_sources(
        ["tshirt_vneck", "tshirt_fitted"],
        vertices=600,
        coarse_vertices=0,
        arm_placement_for={"tshirt_fitted": "centreline"},
    )
    assert "arm_placement" not in two[0].info and two[1].info["arm_placement"] == "centreline"
    assert two[0].placer.arm_placement == "axis" and two[1].placer.arm_placement == "centreline"
    # one style's own drape parameters, recorded in its manifest entry
    two = library_style_sources(
        ["tshirt_vneck", "tshirt_fitted"],
        vertices=600,
        coarse_vertices=0,
        drape_for={"tshirt_fitted": {"contact_weight": 30.0, "cloth_friction": 1.0}},
    )
    assert two[0].drape_overrides == {} and "drape_overrides" not in two[0].info
    assert two[1].drape_overrides == {"contact_weight": 30.0, "cloth_friction": 1.0}
    assert list(two[1].info["drape_overrides"]) == ["cloth_friction", "contact_weight"]
    with pytest.raises(BadParameterError, match="style 'tshirt_fitted': bad drape overrides .*unknown"):
        library_style_sources(["tshirt_fitted"], vertices=600, drape_for={"tshirt_fitted": {"stiff": 1.0}})


# ---------------------------------------------------------------------------
# the coarse start
def _with_coarse(fine, coarse):
    return dataclasses.replace(fine, coarse=coarse)


def test_prolong_reproduces_an_affine_coarse_drape_exactly():
    from gst_filters.drape.placed import PlacedPattern, prolong
    from gst_filters.patterns.triangulate import resample_polyline, triangulate_polygon

    corners = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 30.0], [0.0, 30.0], [0.0, 0.0]])  # cm

    def sheet(h):  # h in cm
        X, T = triangulate_polygon(resample_polyline(corners, int(round(160 / h)))[:-1], h)
        n = len(X)
        return PlacedPattern(
            rest_uv=X / 100.0,
            placed=np.zeros((n, 3)),
            faces=T.astype(np.int64),
            panel=np.zeros(n, np.int64),
            seam_pairs=np.zeros((0, 2), np.int64),
            panel_names=["sheet"],
        )

    fine, coarse = sheet(2.0), sheet(10.0)  # both outlines keep the corners
    assert len(fine.rest_uv) > 4 * len(coarse.rest_uv)
    A = np.array([[0.9, 0.1, 0.3], [-0.2, 0.7, 0.5]])
    b = np.array([0.1, -0.2, 1.0])
    got = prolong(fine, coarse, coarse.rest_uv @ A + b)
    np.testing.assert_allclose(got, fine.rest_uv @ A + b, atol=1e-12)
    bad = dataclasses.replace(coarse, panel_names=["other"])
    with pytest.raises(BadMeshError, match="coarse start: the coarse pattern's panels"):
        prolong(fine, bad, coarse.rest_uv @ A + b)
    with pytest.raises(BadMeshError, match="coarse positions for"):
        prolong(fine, coarse, np.zeros((3, 3)))


def test_prolong_puts_a_curved_library_pattern_on_its_coarse_surface():
    # per-panel affine "drape" of a T-shirt (seams left out so that the
    # panels need not meet): interior vertices exact, outline vertices
    # (curved edges cut by the coarse polygon) within a coarse edge
    from gst_filters.drape.placed import PlacedPattern, prolong
    from gst_filters.io.pattern_files import resolve_pattern
    from gst_filters.patterns import mesh_pattern

    pat = resolve_pattern("tshirt_fitted")

    def level(h_cm):
        m = mesh_pattern(pat, h_cm)
        n = len(m.uv)
        return PlacedPattern(
            rest_uv=m.uv / 100.0,
            placed=np.zeros((n, 3)),
            faces=m.faces,
            panel=m.panel,
            seam_pairs=np.zeros((0, 2), np.int64),
            panel_names=m.panel_names,
        ), m

    (fine, mf), (coarse, _) = level(2.0), level(6.0)

    def f(p):
        k = p.panel[:, None].astype(float)
        return np.concatenate([p.rest_uv * (1.0 + 0.1 * k), 0.05 * k + 0.2 * p.rest_uv[:, :1]], axis=1)

    err = np.linalg.norm(prolong(fine, coarse, f(coarse)) - f(fine), axis=1)
    boundary = np.zeros(len(fine.rest_uv), bool)
    for idx in mf.edge_vertices.values():
        boundary[idx] = True
    assert err[~boundary].max() < 1e-9
    assert err.max() < 0.06 * 1.3


@pytest.fixture(scope="module")
def coarse_skirt():
    return skirt_pattern(7, 5)


@pytest.fixture(scope="module")
def coarse_result(body, sdf, pattern, coarse_skirt):
    return drape(_with_coarse(pattern, coarse_skirt), *body, PRM, sdf=sdf, self_intersections=self_intersecting_faces)


@pytest.mark.slow
def test_coarse_start_drapes_the_coarse_level_first(result, coarse_result, body, sdf, pattern, coarse_skirt):
    r = coarse_result
    c = r.stats["coarse"]
    assert r.status == "ok" and c["used"] and c["status"] == "ok"
    assert c["vertices"] == int(weld_map(len(coarse_skirt.placed), coarse_skirt.seam_pairs).max()) + 1
    # the same garment: same topology, and close to the drape from the placement
    np.testing.assert_array_equal(r.F, result.F)
    assert r.stats["gates"]["self_intersecting_faces"] == 0
    d = np.linalg.norm(r.V - result.V, axis=1)
    assert np.median(d) < 0.01
    # the fine garment closes the interpolation's seam gaps in a few substeps
    assert r.stats["sew_steps"] < result.stats["sew_steps"]
    assert r.stats["seconds"]["coarse"] > 0
    # deterministic, and off means the drape from the placement, byte for byte
    again = drape(_with_coarse(pattern, coarse_skirt), *body, PRM, sdf=sdf, self_intersections=self_intersecting_faces)
    assert again.stats["vertices_sha256"] == r.stats["vertices_sha256"]
    # every statistic but the times is the same on a rerun (a dataset
    # manifest holds them)
    strip = lambda st: {k: v for k, v in st.items() if k != "seconds"}  # noqa: E731
    assert strip(again.stats) == strip(r.stats)
    off = drape(
        _with_coarse(pattern, coarse_skirt),
        *body,
        dataclasses.replace(PRM, coarse_start=False),
        sdf=sdf,
        self_intersections=self_intersecting_faces,
    )
    assert off.stats["coarse"] is None
    assert off.stats["vertices_sha256"] == result.stats["vertices_sha256"]
    with pytest.raises(BadParameterError, match="'coarse_start' expects true or false"):
        drape(pattern, *body, dataclasses.replace(PRM, coarse_start="yes"), sdf=sdf)


@pytest.mark.slow
def test_coarse_level_that_cannot_sew_is_dropped(result, body, sdf, pattern, coarse_skirt):
    # the coarse back panel a metre away: its seams cannot close in 300
    # sew steps (0.45 m at the sew speed); the fine garment then sews from
    # its own placement and gives the plain drape's bytes
    far = dataclasses.replace(
        coarse_skirt, placed=coarse_skirt.placed + (coarse_skirt.panel[:, None] == 1) * [0, 1.0, 0]
    )
    prm = dataclasses.replace(PRM, max_sew_steps=300)
    assert result.stats["sew_steps"] < 300
    r = drape(_with_coarse(pattern, far), *body, prm, sdf=sdf, self_intersections=self_intersecting_faces)
    assert r.stats["coarse"]["used"] is False and r.stats["coarse"]["status"] == "failed"
    assert r.status == "ok" and r.stats["vertices_sha256"] == result.stats["vertices_sha256"]


@pytest.mark.slow
def test_perturbation_goes_to_the_coarse_start(coarse_result, body, sdf, pattern, coarse_skirt):
    prm = dataclasses.replace(PRM, perturbation=0.002, seed=3)
    r = drape(_with_coarse(pattern, coarse_skirt), *body, prm, sdf=sdf, self_intersections=self_intersecting_faces)
    assert r.status == "ok"
    assert r.stats["coarse"]["vertices_sha256"] != coarse_result.stats["coarse"]["vertices_sha256"]
    d = np.linalg.norm(r.V - coarse_result.V, axis=1)
    assert 0 < np.median(d) < 0.01


def test_placed_pattern_file_keeps_the_coarse_levels(tmp_path, pattern, coarse_skirt):
    from gst_filters.io.placed import load_placed_pattern, save_placed_pattern

    coarser = skirt_pattern(4, 3)
    p = _with_coarse(pattern, _with_coarse(coarse_skirt, coarser))
    save_placed_pattern(tmp_path / "s.npz", p)
    q = load_placed_pattern(tmp_path / "s.npz")
    assert [len(x.placed) for x in q.levels()] == [len(x.placed) for x in p.levels()]
    for a, b in zip(q.levels(), p.levels()):
        for k in ("rest_uv", "placed", "faces", "panel", "seam_pairs"):
            np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
        assert a.panel_names == b.panel_names and a.meta == b.meta
    # a truncated coarse level is an error naming the file
    with np.load(tmp_path / "s.npz") as z:
        arrs = {k: z[k] for k in z.files if k != "coarse1_faces"}
    np.savez(tmp_path / "t.npz", **arrs)
    with pytest.raises(Exception, match="t.npz: coarse level 1 incomplete"):
        load_placed_pattern(tmp_path / "t.npz")


@pytest.mark.slow
def test_placement_makes_the_coarse_levels():
    from gst_filters.io.bodies import load_body
    from gst_filters.io.pattern_files import resolve_pattern
    from gst_filters.patterns import add_coarse_levels, mesh_pattern, place_pattern

    V, F = load_body("banana")
    pat = resolve_pattern("tshirt_fitted")
    m = add_coarse_levels(pat, mesh_pattern(pat, 3.0), coarse_vertices=200, ratio=4.0)
    sizes = [len(x.uv) for x in m.levels()]
    assert len(sizes) >= 2 and sizes[-1] >= 200 and all(a > b for a, b in zip(sizes, sizes[1:]))
    assert sizes[-2] > 3 * 200  # a level gets a coarser one only when it is large against the floor
    pp = place_pattern(pat, V, F, mesh=m)
    assert [len(x.placed) for x in pp.levels()] == sizes
    assert all(x.panel_names == pp.panel_names for x in pp.levels())
    assert add_coarse_levels(pat, mesh_pattern(pat, 3.0), coarse_vertices=0).coarse is None
    for bad in (-1, 20, 1.5):
        with pytest.raises(BadParameterError, match="coarse vertex count must be 0 \\(off\\) or an integer >= 50"):
            add_coarse_levels(pat, m, coarse_vertices=bad)


def test_cli_coarse_vertices_is_checked(files, tmp_path):
    from click.testing import CliRunner

    from runner.cli import main

    out = tmp_path / "g.ply"
    r = CliRunner().invoke(
        main, ["drape", "tshirt_fitted", "-b", str(files / "body.ply"), "-o", str(out), "--coarse-vertices", "-3", "-q"]
    )
    assert r.exit_code == 2 and "error: --coarse-vertices must be >= 0, got -3" in r.output
    r = CliRunner().invoke(
        main,
        [
            "drape",
            "tshirt_fitted",
            "-b",
            "banana",
            "-o",
            str(out),
            "--edge-length",
            "0.05",
            "--coarse-vertices",
            "20",
            "-q",
        ],
    )
    assert r.exit_code == 2 and "coarse vertex count must be 0 (off) or an integer >= 50, got 20" in r.output
    assert not out.exists()
    r = CliRunner().invoke(
        main, ["dataset", "build", str(tmp_path / "ds"), "--styles", "tshirt_fitted", "--coarse-vertices", "-1"]
    )
    assert r.exit_code == 2 and "error: --coarse-vertices must be >= 0, got -1" in r.output
    assert not (tmp_path / "ds").exists()
