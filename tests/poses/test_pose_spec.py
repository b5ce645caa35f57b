"""The pose and motion specs, the motion sampler and the motion library."""

import numpy as np
import pytest

from gst_filters.errors import BadParameterError
from gst_filters.io.bodies import load_rig
from gst_filters.poses.kinematics import Rig
from gst_filters.poses.library import MOTIONS, get_motion, parse_motions
from gst_filters.poses.motion import frame_times, key_times, sample_motion, skinning_frames
from gst_filters.poses.rotations import axis_angle_matrix, matrix_quaternion, qexp, qlog, quaternion_matrix, slerp
from gst_filters.poses.spec import parse_motion, parse_pose, parse_rotation


@pytest.fixture(scope="module")
def rig():
    return Rig.from_arrays(load_rig("pear"))


def _angle(R):
    return np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


# ---------------------------------------------------------------- rotations
def test_the_three_forms_of_a_rotation_agree():
    A = parse_rotation({"axis": [0, 0, 2], "degrees": 90})
    c = np.cos(np.pi / 4)
    Q = parse_rotation({"quaternion": [c, 0, 0, c]})
    M = parse_rotation({"matrix": [[0, -1, 0], [1, 0, 0], [0, 0, 1]]})
    assert np.allclose(A, Q) and np.allclose(A, M)
    assert np.allclose(A @ [1, 0, 0], [0, 1, 0])  # right-handed about +z
    # a list is applied in order, the first first
    L = parse_rotation([{"axis": [1, 0, 0], "degrees": 90}, {"axis": [0, 0, 1], "degrees": 90}])
    assert np.allclose(L, axis_angle_matrix([0, 0, 1], 90) @ axis_angle_matrix([1, 0, 0], 90))


def test_nearly_unit_and_nearly_orthonormal_are_made_exact():
    R = parse_rotation({"quaternion": [1.0005, 0, 0, 0]})
    assert np.allclose(R, np.eye(3), atol=1e-12)
    M = axis_angle_matrix([1, 2, 3], 40) + 2e-4
    R = parse_rotation({"matrix": M.tolist()})
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0)


@pytest.mark.parametrize(
    "obj, why",
    [
        ({"axis": [0, 0, 0], "degrees": 10}, "the axis has length 0"),
        ({"axis": [1, 0], "degrees": 10}, "expects a list of 3 numbers"),
        ({"axis": [1, 0, 0], "degrees": "ten"}, "expects a finite number"),
        ({"axis": [1, 0, 0], "degrees": float("nan")}, "expects a finite number"),
        ({"quaternion": [1, 0, 0, 0.1]}, "norm is 1.00499"),
        ({"matrix": [[2, 0, 0], [0, 1, 0], [0, 0, 1]]}, "not orthonormal"),
        ({"matrix": [[-1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "determinant is -1"),
        ({"matrix": [[1, 0, 0], [0, 1, 0]]}, "3 rows of 3 numbers"),
        ({"euler": [1, 2, 3]}, "got euler"),
        ({"axis": [1, 0, 0]}, "got axis"),
        (30, "got 30"),
        ([], "got []"),
    ],
)
def test_what_is_not_a_rotation(obj, why):
    with pytest.raises(BadParameterError) as e:
        parse_pose({"rotations": {"spine03": obj}}, source="lean.json")
    msg = str(e.value)
    assert msg.startswith("lean.json: bone 'spine03': not a rotation (") and why in msg, msg


def test_quaternion_helpers_round_trip():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.where(q[:, :1] < 0, -1, 1)
    assert np.allclose(matrix_quaternion(quaternion_matrix(q)), q, atol=1e-12)
    assert np.allclose(qexp(qlog(q)), q, atol=1e-12)
    a, b = q[0], q[1]
    assert np.allclose(slerp(a, b, 0.0), a) and np.allclose(slerp(a, -b, 1.0), b * np.sign(a @ b))
    # halfway is half the angle
    Ra, Rb, Rm = quaternion_matrix(a), quaternion_matrix(b), quaternion_matrix(slerp(a, b, 0.5))
    assert np.isclose(_angle(Ra.T @ Rm), _angle(Ra.T @ Rb) / 2)


# ---------------------------------------------------------------- poses and motions
def test_pose_bones_checked_against_the_rig(rig):
    p = parse_pose(
        {"rotations": {"spine03": {"axis": [1, 0, 0], "degrees": 20}}, "translation": [0, -1, 0]}, rig.labels
    )
    assert set(p.rotations) == {"spine03"} and np.allclose(p.translation, [0, -1, 0])
    with pytest.raises(BadParameterError, match=r"pose: unknown bone 'elbow.L' \(the rig has 104 bones\)"):
        parse_pose({"rotations": {"elbow.L": {"axis": [1, 0, 0], "degrees": 20}}}, rig.labels)
    with pytest.raises(BadParameterError, match="unknown key 'rotation'"):
        parse_pose({"rotation": {}})
    with pytest.raises(BadParameterError, match="translation: expects a list of 3 numbers"):
        parse_pose({"translation": [0, 1]})


def _motion(**kw):
    obj = {
        "name": "m",
        "keyframes": [
            {"time": 0, "name": "rest", "pose": {}},
            {"time": 1, "name": "bent", "pose": {"rotations": {"spine03": {"axis": [1, 0, 0], "degrees": 40}}}},
        ],
    }
    obj.update(kw)
    return obj


@pytest.mark.parametrize(
    "change, message",
    [
        ({"keyframes": []}, "motion 'm': has no keyframes (a motion needs at least one frame)"),
        ({"keyframes": None}, "has no keyframes"),
        ({"keyframes": [{"time": 0}, {"time": 0}]}, "keyframe 1: time 0 s is not after the previous keyframe's 0 s"),
        ({"keyframes": [{"time": -1}]}, "keyframe 0: time must be >= 0 s, got -1"),
        ({"keyframes": [{"pose": {}}]}, "keyframe 0: has no time"),
        ({"keyframes": [{"time": 0, "name": "a"}, {"time": 1, "name": "a"}]}, "key pose name 'a' is given twice"),
        ({"keyframes": [{"time": 0, "name": "a b"}]}, "name must be letters"),
        ({"keyframes": [{"time": 0, "pose": "walk"}]}, "unknown pose 'walk' (the motion's poses: none)"),
        ({"keyframes": [{"time": 0, "stop": 1}]}, "stop must be true or false"),
        ({"duration": 0.5}, "duration 0.5 s is shorter than the last keyframe's 1 s"),
        ({"speed": 2}, "unknown key 'speed'"),
    ],
)
def test_bad_motions(change, message):
    with pytest.raises(BadParameterError) as e:
        parse_motion(_motion(**change), source="m.json")
    assert message in str(e.value), str(e.value)


def test_named_poses_translations_and_stops():
    m = parse_motion(
        {
            "name": "walk",
            "duration": 3,
            "poses": {"step": {"rotations": {"upperleg01.L": {"axis": [1, 0, 0], "degrees": -20}}}},
            "keyframes": [
                {"time": 0, "pose": {}},
                {"time": 1, "name": "one", "pose": "step", "translation": [0, -1, 0], "stop": True},
                {"time": 2, "pose": "step", "translation": [0, -2, 0]},
            ],
        }
    )
    assert m.duration == 3 and m.stops == [True, True, True] and m.key_names == [None, "one", None]
    assert [n for n, _, _ in m.key_poses()] == ["one"] and m.bones() == ["upperleg01.L"]
    assert np.allclose(m.keyframes[2][1].translation, [0, -2, 0])
    assert m.keyframes[1][1].rotations is m.keyframes[2][1].rotations


# ---------------------------------------------------------------- sampling
def test_sampling_hits_the_keyframes_and_holds_outside(rig):
    m = parse_motion(_motion(duration=2))
    R = {t: r for t, (r, _) in zip((-1, 0, 0.5, 1, 1.5), sample_motion(m, rig, [-1, 0, 0.5, 1, 1.5]))}
    i = rig.index["spine03"]
    assert np.allclose(R[0], np.eye(3)) and np.allclose(R[-1], np.eye(3))
    assert np.isclose(_angle(R[1][i]), 40) and np.allclose(R[1.5], R[1])
    # both ends stop: the easing is symmetric, halfway is half the angle
    assert np.isclose(_angle(R[0.5][i]), 20, atol=1e-9)
    assert list(frame_times(m, 2)) == [0, 0.5, 1, 1.5, 2]
    assert list(key_times(m)) == [0, 1]
    T = skinning_frames(m, rig, [0, 1])
    assert T.shape == (2, rig.n_bones, 4, 4) and np.allclose(T[0], np.eye(4))
    with pytest.raises(BadParameterError, match="frames per second"):
        frame_times(m, 0)


@pytest.mark.slow
def test_velocity_is_continuous_through_keyframes(rig):
    """The root's heading and translation of the dance and the sudden stop,
    sampled finely: no jump in velocity anywhere, and at rest at the ends."""
    dt = 1e-3
    for name in ("dance", "sudden_stop"):
        m = MOTIONS[name]
        t = np.arange(0, m.duration, dt)
        S = sample_motion(m, rig, t)
        q = matrix_quaternion(np.stack([R[rig.index["root"]] for R, _ in S]))
        heading = np.unwrap(2 * np.arctan2(q[:, 3], q[:, 0]))
        P = np.stack([p for _, p in S])
        for x in (heading, P[:, 1]):
            v = np.diff(x) / dt
            assert abs(v[0]) < 0.05 and abs(v[-1]) < 1e-6
            assert np.abs(np.diff(v)).max() < 0.05  # per ms: no step in velocity
    # the dance turns a full turn in under 2 s (and 40 degrees more as it slows)
    dance = MOTIONS["dance"]
    t = np.arange(0, dance.duration, 0.01)
    q = matrix_quaternion(np.stack([R[rig.index["root"]] for R, _ in sample_motion(dance, rig, t)]))
    heading = np.degrees(np.unwrap(2 * np.arctan2(q[:, 3], q[:, 0])))
    assert np.isclose(heading[-1], 400, atol=0.01) and heading.min() > -0.01
    assert t[np.argmax(heading >= 361)] - t[np.argmax(heading > 1)] < 2.0
    # the sudden stop walks at about 1.2 m/s and stops within 0.2 s
    ss = MOTIONS["sudden_stop"]
    t = np.arange(0, ss.duration, 0.01)
    y = np.stack([p for _, p in sample_motion(ss, rig, t)])[:, 1]
    v = -np.gradient(y, 0.01)
    walking = (t > 0.8) & (t < 1.5)
    assert 1.1 < v[walking].mean() < 1.3
    stop = dict(zip(ss.key_names, key_times(ss)))["hard_stop"]
    assert np.all(np.abs(v[t > stop + 0.015]) < 1e-9) and v[(t > stop - 0.25) & (t < stop - 0.15)].max() > 0.8


def test_the_library(rig):
    assert {"stand", "lean", "sudden_stop", "dance"} <= set(MOTIONS)
    for name, m in MOTIONS.items():
        t0, p0 = m.keyframes[0]
        assert t0 == 0 and not p0.rotations and not np.any(p0.translation), name  # the A-pose at t = 0
        assert len(m.key_poses()) >= 2 and m.description and m.duration > m.keyframes[-1][0], name
        assert set(m.bones()) <= set(rig.labels), name
    lean = MOTIONS["lean"].keyframes[-1][1].rotations
    total = np.eye(3)
    for b in ("spine04", "spine03", "spine02"):
        total = lean[b] @ total
    up = total @ [0, 0, 1]
    assert np.isclose(np.degrees(np.arctan2(-up[1], up[2])), 25, atol=1.5)  # forward (-y)
    assert np.isclose(np.degrees(np.arcsin(up[0])), 15, atol=1.5)  # to the body's left (+x)
    with pytest.raises(BadParameterError, match="unknown motion 'jump'; valid: stand, lean"):
        get_motion("jump")
    with pytest.raises(BadParameterError, match="motion 'stand' is given twice"):
        parse_motions([{"name": "stand", "keyframes": [{"time": 0}]}] * 2)
