"""The garment in motion: the cloth of a welded garment, the moving frame's
forces, the carry, ``fast`` and ``full`` (gst_filters.poses.cloth, .garment)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from gst_filters.drape.pd_terms import deformation_singular_values
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.io.bodies import load_body, load_rig
from gst_filters.io.mesh import read_mesh
from gst_filters.poses import cloth as cl
from gst_filters.poses.garment import PoseClothParams, garment_in_motion, motion_samples
from gst_filters.poses.kinematics import Rig, bone_rotations, skinning_transforms
from gst_filters.poses.skinning import skin
from gst_filters.poses.spec import parse_motion

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FAMILY = os.path.join(ROOT, "sample_projects", "family_dataset", "garments")


@pytest.fixture(scope="module")
def pear():
    V, F = load_body("pear")[:2]
    return V, F, Rig.from_arrays(load_rig("pear"))


@pytest.fixture(scope="module")
def tshirt():
    return read_mesh(os.path.join(FAMILY, "tshirt_semi", "pear.ply"))


def _square(n=6, size=0.1):
    u = np.linspace(0, size, n)
    X, Y = np.meshgrid(u, u, indexing="ij")
    V = np.stack([X.ravel(), Y.ravel(), np.zeros(n * n)], axis=1)
    F = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, (i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1
            F += [[a, b, c], [a, c, d]]
    return V, np.array(F)


def test_the_garment_as_given_is_its_rest(tshirt):
    V, F = tshirt
    c = cl.cloth_from_garment(V, F)
    smax, smin = deformation_singular_values(V, F, c.Dinv)
    assert np.allclose(smax, 1.0, atol=1e-9) and np.allclose(smin, 1.0, atol=1e-9)
    # a stretched copy reads as stretched
    smax2, _ = deformation_singular_values(V * np.array([1.05, 1.0, 1.0]), F, c.Dinv)
    assert smax2.max() > 1.04


def test_bad_garments_are_refused():
    V, F = _square()
    with pytest.raises(BadMeshError, match="degenerate"):
        cl.cloth_from_garment(np.vstack([V, 0.5 * (V[0] + V[1])]), np.vstack([F, [[0, 1, len(V)]]]))
    with pytest.raises(BadMeshError, match="missing vertex"):
        cl.cloth_from_garment(V, np.vstack([F, [[0, 1, len(V) + 3]]]))
    with pytest.raises(BadMeshError, match="on no face"):
        cl.cloth_from_garment(np.vstack([V, [[1.0, 1.0, 1.0]]]), F)


def test_fictitious_forces_of_a_moving_frame():
    X = np.array([[0.5, 0.0, 0.0], [0.0, 0.0, 1.0]])
    V = np.zeros_like(X)
    I3 = np.eye(3)
    # a frame accelerating at +2 m/s^2 along x: the cloth feels -2 along x
    a = cl.fictitious(X, V, I3, np.zeros(3), np.zeros(3), np.array([2.0, 0, 0]), 9.81)
    assert np.allclose(a, [[-2.0, 0, 0], [-2.0, 0, 0]])
    # turning about z at 2 rad/s: centrifugal omega^2 r outwards, nothing on the axis
    a = cl.fictitious(X, V, I3, np.array([0, 0, 2.0]), np.zeros(3), np.zeros(3), 9.81)
    assert np.allclose(a[0], [4.0 * 0.5, 0, 0]) and np.allclose(a[1], 0)
    # Coriolis: moving along +x in that frame is pushed towards -y
    a = cl.fictitious(
        np.zeros((1, 3)), np.array([[1.0, 0, 0]]), I3, np.array([0, 0, 2.0]), np.zeros(3), np.zeros(3), 9.81
    )
    assert np.allclose(a, [[0, -4.0, 0]])
    # a frame tilted 90 degrees about x: the world's gravity along the frame's +y
    R = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    a = cl.fictitious(X[:1], V[:1], R, np.zeros(3), np.zeros(3), np.zeros(3), 9.81)
    assert np.allclose(a + [0, 0, -9.81], R.T @ [0, 0, -9.81])


def test_the_fast_settle_feels_the_motion_at_the_key_pose():
    from gst_filters.poses.garment import _world_inertia, frame_motion

    def frame(theta, t):
        T = np.eye(4)
        c, s = np.cos(theta), np.sin(theta)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:3, 3] = t
        return T

    # a root frame at (1, 0, 0), turned 90 degrees about z, turning at 2 rad/s
    h, t0 = 0.005, np.array([1.0, 0.0, 0.0])
    T0 = frame(np.pi / 2, t0)
    m3 = frame_motion(frame(np.pi / 2 - 2 * h, t0), T0, frame(np.pi / 2 + 2 * h, t0), h)
    assert np.allclose(m3[0], [0, 0, 2.0]) and np.allclose(m3[1], 0, atol=1e-9) and np.allclose(m3[2], 0)
    # cloth 0.5 m out along the frame's x (the world's +y): pushed further out, omega^2 r
    X = np.array([t0 + [0.0, 0.5, 0.0], t0 + [0.0, 0.0, 0.3]])
    a = _world_inertia(T0, m3)(X, np.zeros_like(X))
    assert np.allclose(a[0], [0.0, 2.0, 0.0]) and np.allclose(a[1], 0, atol=1e-9)
    # a frame braking at 3 m/s^2 along the world's x: the cloth swings on, +3 along x
    stop = frame_motion(frame(0, [-0.003 * h, 0, 0]), frame(0, [0, 0, 0]), frame(0, [0.003 * h - 3 * h * h, 0, 0]), h)
    a = _world_inertia(frame(0, [0, 0, 0]), stop)(X, np.zeros_like(X))
    assert np.allclose(a, [[3.0, 0, 0], [3.0, 0, 0]])


def test_carry_moves_cloth_on_the_skin_with_it(pear):
    V, F, rig = pear
    T0 = skinning_transforms(rig, bone_rotations(rig, {}))
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    T1 = skinning_transforms(rig, bone_rotations(rig, {"root": R}))
    X = V[:5].copy()
    bones, weights = rig.vertex_bones[:5], rig.vertex_weights[:5]
    Vel = np.tile([1.0, 0, 0], (5, 1))
    dist = np.array([0.0, 0.001, 0.019, 0.03, 0.5])
    c = cl.carry(X, Vel, dist, bones, weights, T0, T1, 0.008, 0.03, 0.25)
    target = skin(V[:5], bones, weights, T1)
    assert np.allclose(c, [1.0, 1.0, 0.25 + 0.75 * 0.5, 0.25, 0.25])
    assert np.allclose(X[:2], target[:2])
    assert np.allclose(X[4], V[4] + 0.25 * (target[4] - V[4]))
    # a velocity on the skin turns with it (a quarter turn about z)
    assert np.allclose(Vel[0], [0.0, 1.0, 0.0])
    with pytest.raises(BadParameterError, match="must exceed"):
        cl.carry(X, Vel, dist, bones, weights, T0, T1, 0.03, 0.01)


def test_motion_samples_frames_and_substeps(pear):
    _, _, rig = pear
    root = rig.index["root"]

    def at(ts):
        return np.stack([skinning_transforms(rig, bone_rotations(rig, {}), [0, -1.2 * t, 0]) for t in ts])

    s = motion_samples(at, 1.0, 30.0, 0.005, root)
    assert s.frames.shape[0] == 31 and s.substeps == 7 and np.isclose(s.dt, 1 / 210)
    assert s.root.shape == (31 * 7 - 7 + 3, 4, 4)
    assert np.isclose(s.root[1 + 7 * 30][1, 3], -1.2)  # the last frame's substep start


def _walk(duration=0.6):
    return parse_motion(
        {
            "name": "short_turn",
            "duration": duration,
            "keyframes": [
                {"time": 0.0, "name": "a_pose", "pose": {}},
                {
                    "time": duration,
                    "name": "turned",
                    "pose": {
                        "rotations": {
                            "root": {"axis": [0, 0, 1], "degrees": 60},
                            "spine03": {"axis": [1, 0, 0], "degrees": 10},
                        },
                        "translation": [0, -0.2, 0],
                    },
                },
            ],
        }
    )


@pytest.mark.slow
def test_fast_key_poses_and_baselines(pear, tshirt):
    V, F, rig = pear
    gV, gF = tshirt
    gm = garment_in_motion(gV, gF, V, F, rig, _walk(), "fast", PoseClothParams(settle_steps=6), baselines=True)
    fr = gm.frames
    assert list(fr.key) == ["a_pose", "turned"]
    # the A-pose key pose is the garment as given
    assert np.array_equal(fr.V[fr.key["a_pose"]], gV)
    for g in fr.gates:
        assert g["penetration_max_m"] <= 1e-3 and g["stretch_max"] <= 1.10
    turned = fr.V[fr.key["turned"]]
    # the garment went with the body: 20 cm forward (-y), turned
    assert turned[:, 1].mean() - gV[:, 1].mean() == pytest.approx(-0.2, abs=0.03)
    sk = gm.baselines["skinned"].V[1]
    T = skinning_transforms(rig, *_pose_of(rig, _walk(), 0.6))
    assert np.allclose(sk, skin(gV, gm.weights.bones, gm.weights.weights, T))
    assert (
        gm.baselines["skinned_pushed"].gates[1]["penetration_max_m"]
        <= gm.baselines["skinned"].gates[1]["penetration_max_m"]
    )


def _pose_of(rig, motion, t):
    from gst_filters.poses.motion import sample_motion

    return sample_motion(motion, rig, [t])[0]


@pytest.mark.slow
def test_full_follows_the_body_and_keeps_its_gates(pear, tshirt):
    V, F, rig = pear
    gV, gF = tshirt
    # (0.33 s: the key pose at the end falls between frames, and is the last frame)
    gm = garment_in_motion(gV, gF, V, F, rig, _walk(0.33), "full", PoseClothParams(fps=20.0, preroll=0.05))
    fr = gm.frames
    assert len(fr.times) == 7 and fr.stats["frames"] == 7 and fr.key["turned"] == 6
    assert fr.stats["penetration_max_m"] <= 1e-3
    assert fr.stats["stretch_max"] <= 1.10
    assert fr.V[-1][:, 1].mean() - gV[:, 1].mean() == pytest.approx(-0.2, abs=0.03)
    # the same inputs give the same frames
    again = garment_in_motion(gV, gF, V, F, rig, _walk(0.33), "full", PoseClothParams(fps=20.0, preroll=0.05))
    assert np.array_equal(again.frames.V, fr.V)


def test_a_garment_off_the_body_is_refused(pear, tshirt):
    V, F, rig = pear
    gV, gF = tshirt
    with pytest.raises(BadParameterError, match="does not sit on the body"):
        garment_in_motion(gV + [0.0, 0.0, 1.0], gF, V, F, rig, _walk(), "fast")
    with pytest.raises(BadParameterError, match="quality"):
        garment_in_motion(gV, gF, V, F, rig, _walk(), "medium")


def _cube(centre, half):
    c = np.asarray(centre, dtype=np.float64)
    V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64) * half + c
    F = np.array(
        [
            [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
            [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
        ]
    )  # fmt: skip
    return V, F


def test_unstretch_brings_a_stretched_sheet_back_to_its_rest():
    from gst_filters.drape.contact import BodySDF

    V, F = _square(11)
    c = cl.cloth_from_garment(V, F)
    far = BodySDF(*_cube([2.0, 2.0, 2.0], 0.05), spacing=0.01)  # no body near the sheet
    X = V * np.array([1.3, 1.1, 1.0])
    before, _ = deformation_singular_values(X, F, c.Dinv)
    assert before.min() > 1.29
    Y = X.copy()
    assert cl.unstretch(c, Y, far, 20, 0.05) == 20
    after, smin = deformation_singular_values(Y, F, c.Dinv)
    assert after.max() < 1.02 and smin.min() > 0.98
    # the same steps give the same bytes; no steps change nothing
    Z = X.copy()
    cl.unstretch(c, Z, far, 20, 0.05)
    assert np.array_equal(Y, Z)
    W = X.copy()
    assert cl.unstretch(c, W, far, 0, 0.05) == 0
    assert np.array_equal(W, X)
    # once the energy no longer falls the steps stop, at the rest shape
    steps = cl.unstretch(c, W, far, 100000, 0.05)
    assert 20 < steps < 100000
    assert np.allclose(deformation_singular_values(W, F, c.Dinv)[0], 1.0, atol=1e-6)
    with pytest.raises(BadParameterError, match="step length"):
        cl.unstretch(c, X.copy(), far, 5, 0.0)
    # the rest shape alone (no simulator's system) takes the same steps
    light = cl.cloth_from_garment(V, F, simulate=False)
    assert light.system is None
    L = X.copy()
    cl.unstretch(light, L, far, 20, 0.05)
    assert np.array_equal(L, Y)
    with pytest.raises(BadParameterError, match="rest shape only"):
        cl.settle(light, L, np.zeros_like(L), far, 1)


def test_unstretch_keeps_the_sheet_out_of_the_body():
    from gst_filters.drape.contact import BodySDF

    V, F = _square(11)
    c = cl.cloth_from_garment(V, F)
    # a stretched sheet lying on a box, its middle pressed 3 mm into it
    box = _cube([0.065, 0.05, -0.05], 0.05)
    sdf = BodySDF(*box, spacing=0.004)
    X = V * np.array([1.3, 1.0, 1.0])
    X[:, 2] -= 0.003 * np.exp(-((X[:, 0] - 0.065) ** 2 + (X[:, 1] - 0.05) ** 2) / 0.02**2)
    assert sdf.exact_signed_distance(X).min() < -0.002
    cl.unstretch(c, X, sdf, 60, 0.05)
    assert sdf.exact_signed_distance(X).min() > -1e-3
    smax, _ = deformation_singular_values(X, F, c.Dinv)
    assert smax.max() < 1.05
