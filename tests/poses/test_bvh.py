"""Motion capture: BVH files read (:func:`parse_bvh`), retargeted onto the
rig (:func:`bvh_motion_object`) and used by ``gst pose`` as any motion."""

import json
import os

import numpy as np
import pymeshlab
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

import gst_filters
from gst_filters.errors import BadFileError, BadParameterError
from gst_filters.io.bodies import load_body, load_rig
from gst_filters.io.pose_files import load_motion
from gst_filters.poses.body import posed_frames
from gst_filters.poses.bvh import arm_clearance, bvh_motion_object, eased_times, humanoid_joints, parse_bvh, zero_pose
from gst_filters.poses.kinematics import Rig, posed_bones
from gst_filters.poses.library import MOTIONS
from gst_filters.poses.motion import frame_times, sample_motion
from gst_filters.poses.spec import parse_motion
from gst_filters.self_intersection import self_intersecting_faces
from runner.cli import main

# A CMU-like skeleton in its T-pose, y up, facing +z (left is +x), cm:
# (name, parent, offset); "End" rows are end sites.
SKELETON = [
    ("Hips", None, (0, 0, 0)),
    ("LHipJoint", "Hips", (0, 0, 0)),
    ("LeftUpLeg", "LHipJoint", (9, -5, 0)),
    ("LeftLeg", "LeftUpLeg", (0, -42, 0)),
    ("LeftFoot", "LeftLeg", (0, -40, 0)),
    ("LeftToeBase", "LeftFoot", (0, -6, 12)),
    ("End", "LeftToeBase", (0, 0, 4)),
    ("RHipJoint", "Hips", (0, 0, 0)),
    ("RightUpLeg", "RHipJoint", (-9, -5, 0)),
    ("RightLeg", "RightUpLeg", (0, -42, 0)),
    ("RightFoot", "RightLeg", (0, -40, 0)),
    ("RightToeBase", "RightFoot", (0, -6, 12)),
    ("End", "RightToeBase", (0, 0, 4)),
    ("LowerBack", "Hips", (0, 2, 0)),
    ("Spine", "LowerBack", (0, 12, 0)),
    ("Spine1", "Spine", (0, 12, 0)),
    ("Neck", "Spine1", (0, 15, 0)),
    ("Neck1", "Neck", (0, 5, 0)),
    ("Head", "Neck1", (0, 5, 0)),
    ("End", "Head", (0, 15, 0)),
    ("LeftShoulder", "Spine1", (3, 12, 0)),
    ("LeftArm", "LeftShoulder", (15, 0, 0)),
    ("LeftForeArm", "LeftArm", (28, 0, 0)),
    ("LeftHand", "LeftForeArm", (25, 0, 0)),
    ("End", "LeftHand", (8, 0, 0)),
    ("RightShoulder", "Spine1", (-3, 12, 0)),
    ("RightArm", "RightShoulder", (-15, 0, 0)),
    ("RightForeArm", "RightArm", (-28, 0, 0)),
    ("RightHand", "RightForeArm", (-25, 0, 0)),
    ("End", "RightHand", (-8, 0, 0)),
]
JOINTS = [r[0] for r in SKELETON if r[0] != "End"]


def write_bvh(path, frames, *, M=None, scale=1.0, rename=None, frame_time=1 / 30, floor_root=False):
    """A BVH file of :data:`SKELETON` turned by ``M`` (its axes in the file's),
    scaled, with joints renamed (``rename``: {name: new}), under a root on
    the floor that holds the hips' place (``floor_root``).  ``frames``: list
    of (root place (3,), {joint: rotation (3, 3) in the skeleton's axes});
    each rotation is written in the file's axes as ZXY Euler angles."""
    rename = rename or {}
    M = np.eye(3) if M is None else M
    kids: dict = {}
    for name, parent, off in SKELETON:
        kids.setdefault(parent, []).append((name, off))
    lines = ["HIERARCHY"]

    def block(name, off, depth):
        pad = "  " * depth
        o = M @ np.asarray(off, dtype=float) * scale
        if name == "End":
            lines.extend([f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}", f"{pad}}}"])
            return
        head = "ROOT" if depth == 0 and not floor_root else "JOINT"
        lines.extend([f"{pad}{head} {rename.get(name, name)}", f"{pad}{{"])
        lines.append(f"{pad}  OFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}")
        ch = "3 Zrotation Xrotation Yrotation"
        ch = "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" if depth == 0 and not floor_root else ch
        lines.append(f"{pad}  CHANNELS {ch}")
        for k, ko in kids.get(name, []):
            block(k, ko, depth + 1)
        lines.append(f"{pad}}}")

    if floor_root:
        lines += [
            "ROOT root",
            "{",
            "  OFFSET 0 0 0",
            "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        ]
    block("Hips", (0, 0, 0), 0)
    if floor_root:
        lines.append("}")
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time:.8f}"]
    for root, rots in frames:
        row = list(M @ np.asarray(root, dtype=float) * scale) + ([0.0, 0.0, 0.0] if floor_root else [])
        for j in JOINTS:
            R = M @ rots.get(j, np.eye(3)) @ M.T
            row += list(Rotation.from_matrix(R).as_euler("ZXY", degrees=True))
        lines.append(" ".join(f"{x:.6f}" for x in row))
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return path


def rz(deg):
    return Rotation.from_euler("z", deg, degrees=True).as_matrix()


def rot(axis, deg):
    return Rotation.from_rotvec(np.radians(deg) * np.asarray(axis, dtype=float)).as_matrix()


STAND = (np.array([0.0, 90.0, 0.0]), {})
#: the left arm down by 60 degrees (about the skeleton's forward axis, +z), the right elbow bent
ARM_DOWN = (np.array([0.0, 90.0, 0.0]), {"LeftArm": rz(-60), "RightForeArm": rot([0, 1, 0], 50)})
#: a step forward (20 cm) with the body turned 30 degrees to its left about the vertical
STEP = (np.array([0.0, 88.0, 20.0]), {"Hips": rot([0, 1, 0], 30), "LeftUpLeg": rot([1, 0, 0], -30)})


@pytest.fixture(scope="module")
def rig():
    return Rig.from_arrays(load_rig("pear"))


def bone_dir(T, rig, a, b):
    d = T[rig.index[b], :3, 3] - T[rig.index[a], :3, 3]
    return d / np.linalg.norm(d)


def key_bones(motion, rig, name):
    t = next(t for n, t, _ in motion.key_poses() if n == name)
    (R, p) = sample_motion(motion, rig, [t])[0]
    return posed_bones(rig, R, p)


def angle(u, v):
    return np.degrees(np.arccos(np.clip(np.dot(u, v), -1, 1)))


def test_parse_reads_the_hierarchy_and_the_frames(tmp_path):
    p = write_bvh(tmp_path / "a.bvh", [STAND, ARM_DOWN])
    bvh = parse_bvh(p.read_text(), "a.bvh")
    assert bvh.names == JOINTS
    assert bvh.parents[0] == -1 and bvh.names[bvh.parents[bvh.names.index("LeftForeArm")]] == "LeftArm"
    assert bvh.frames.shape == (2, 6 + 3 * (len(JOINTS) - 1))
    assert bvh.frame_time == pytest.approx(1 / 30)
    P0 = zero_pose(bvh)
    assert P0[bvh.names.index("Head")] == pytest.approx([0, 51, 0])
    assert np.isfinite(bvh.ends[bvh.names.index("LeftHand")]).all()
    assert not np.isfinite(bvh.ends[bvh.names.index("LeftArm")]).any()


def test_joints_are_found_by_their_names_in_the_usual_conventions(tmp_path):
    poser = {"LeftUpLeg": "lThigh", "LeftLeg": "lShin", "LeftArm": "lShldr", "LeftShoulder": "lCollar"}
    poser |= {"RightUpLeg": "thigh_r", "RightLeg": "calf_r", "RightArm": "Bip01 R UpperArm", "Hips": "hip"}
    poser |= {"RightForeArm": "mixamorig:RightForeArm", "LeftFoot": "Left_Ankle"}
    bvh = parse_bvh(write_bvh(tmp_path / "p.bvh", [STAND], rename=poser).read_text())
    found = humanoid_joints(bvh)
    name = {k: bvh.names[v] for k, v in found.items() if not isinstance(v, list)}
    assert name[("L", "upleg")] == "lThigh" and name[("L", "leg")] == "lShin" and name[("L", "arm")] == "lShldr"
    assert name[("L", "collar")] == "lCollar" and name[("R", "upleg")] == "thigh_r" and name[("R", "leg")] == "calf_r"
    assert name[("R", "arm")] == "Bip01 R UpperArm" and name[("R", "forearm")] == "mixamorig:RightForeArm"
    assert name[("L", "foot")] == "Left_Ankle" and name["head"] == "Head" and found["hips"] == 0
    assert [bvh.names[j] for j in found["spine"]] == ["LowerBack", "Spine", "Spine1"]
    assert [bvh.names[j] for j in found["neck"]] == ["Neck", "Neck1"]


def test_shoulder_names_the_collar_or_the_upper_arm(tmp_path):
    """CMU's LeftShoulder is the collar (LeftArm follows); in the Collar /
    Shoulder / Elbow / Wrist convention it is the upper arm."""
    names = {"LeftShoulder": "LeftCollar", "LeftArm": "LeftShoulder", "LeftForeArm": "LeftElbow"}
    names |= {"LeftHand": "LeftWrist", "RightUpLeg": "RightHip", "RightLeg": "RightKnee", "RightFoot": "RightAnkle"}
    bvh = parse_bvh(write_bvh(tmp_path / "a.bvh", [STAND], rename=names).read_text())
    found = {k: bvh.names[v] for k, v in humanoid_joints(bvh).items() if not isinstance(v, list)}
    assert found[("L", "collar")] == "LeftCollar" and found[("L", "arm")] == "LeftShoulder"
    assert found[("L", "forearm")] == "LeftElbow" and found[("L", "hand")] == "LeftWrist"
    assert found[("R", "collar")] == "RightShoulder" and found[("R", "arm")] == "RightArm"
    assert found[("R", "upleg")] == "RightHip" and found[("R", "leg")] == "RightKnee"


def test_a_t_pose_file_drives_the_a_pose_rig_by_bone_directions(tmp_path, rig):
    """The rig's bones point where the file's do (rig axes, the file's
    y-up / +z-front turned to the rig's z-up / -y-front), T-pose arms
    included, and its legs and spine keep the A-pose at the file's rest."""
    bvh = parse_bvh(write_bvh(tmp_path / "a.bvh", [STAND, ARM_DOWN]).read_text())
    m = parse_motion(bvh_motion_object(bvh, rig, ease=0))
    to_rig = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float)  # file (x, y, z) -> rig
    names = [n for n, _, _ in m.key_poses()]
    assert names == ["a_pose", "at_1.00s", "at_1.03s"]
    T = key_bones(m, rig, "at_1.00s")
    assert angle(bone_dir(T, rig, "upperarm01.L", "lowerarm01.L"), [1, 0, 0]) < 0.5  # T-pose: level
    assert angle(bone_dir(T, rig, "upperarm01.R", "lowerarm01.R"), [-1, 0, 0]) < 0.5
    assert angle(bone_dir(T, rig, "upperleg01.L", "lowerleg01.L"), [0, 0, -1]) < 0.5
    A = posed_bones(rig, np.tile(np.eye(3), (rig.n_bones, 1, 1)))
    s = rig.index["spine01"]
    assert np.allclose(T[s, :3, :3], A[s, :3, :3], atol=1e-6)  # the spine as in the A-pose
    T = key_bones(m, rig, "at_1.03s")
    want = to_rig @ (rz(-60) @ [1, 0, 0])
    assert angle(bone_dir(T, rig, "upperarm01.L", "lowerarm01.L"), want) < 0.5
    want = to_rig @ (rot([0, 1, 0], 50) @ [-1, 0, 0])  # the right forearm bent forward at the elbow
    assert angle(bone_dir(T, rig, "lowerarm01.R", "wrist.R"), want) < 0.5
    assert angle(bone_dir(T, rig, "upperarm01.R", "lowerarm01.R"), [-1, 0, 0]) < 0.5


@pytest.mark.parametrize(
    "M, scale",
    [
        (np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=float), 1.0),  # z up, facing -y
        (rot([0, 1, 0], 90), 0.01),  # y up, facing +x, metres
        (rot([0, 1, 0], -135), 1 / 2.54),  # y up, facing away, inches
    ],
)
def test_the_file_s_axes_facing_and_units_do_not_matter(tmp_path, rig, M, scale):
    frames = [STAND, ARM_DOWN, STEP]
    ref = bvh_motion_object(parse_bvh(write_bvh(tmp_path / "a.bvh", frames).read_text()), rig)
    got = bvh_motion_object(parse_bvh(write_bvh(tmp_path / "b.bvh", frames, M=M, scale=scale).read_text()), rig)
    for a, b in zip(ref["keyframes"][1:], got["keyframes"][1:]):
        assert np.allclose(a["translation"], b["translation"], atol=2e-5)
        for bone, q in a["pose"]["rotations"].items():
            q2 = np.array(b["pose"]["rotations"][bone]["quaternion"])
            assert abs(abs(np.dot(q["quaternion"], q2)) - 1) < 1e-6, bone


def test_a_root_on_the_floor_above_the_hips_changes_nothing(tmp_path, rig):
    frames = [STAND, ARM_DOWN, STEP]
    ref = bvh_motion_object(parse_bvh(write_bvh(tmp_path / "a.bvh", frames).read_text()), rig)
    bvh = parse_bvh(write_bvh(tmp_path / "b.bvh", frames, floor_root=True).read_text())
    assert bvh.names[0] == "root" and bvh.names[humanoid_joints(bvh)["hips"]] == "Hips"
    got = bvh_motion_object(bvh, rig)
    for a, b in zip(ref["keyframes"][1:], got["keyframes"][1:]):
        assert np.allclose(a["translation"], b["translation"], atol=1e-6)
        for bone, q in a["pose"]["rotations"].items():
            assert abs(abs(np.dot(q["quaternion"], b["pose"]["rotations"][bone]["quaternion"])) - 1) < 1e-7, bone


def test_the_root_moves_and_turns_with_the_hips(tmp_path, rig):
    m = parse_motion(bvh_motion_object(parse_bvh(write_bvh(tmp_path / "a.bvh", [STAND, STEP]).read_text()), rig))
    T0, T = (key_bones(m, rig, n) for n, _, _ in m.key_poses()[1:])
    A = posed_bones(rig, np.tile(np.eye(3), (rig.n_bones, 1, 1)))
    leg = np.linalg.norm(A[rig.index["lowerleg01.L"], :3, 3] - A[rig.index["upperleg01.L"], :3, 3])
    leg += np.linalg.norm(A[rig.index["foot.L"], :3, 3] - A[rig.index["lowerleg01.L"], :3, 3])
    move = T[rig.index["root"], :3, 3] - T0[rig.index["root"], :3, 3]
    assert move == pytest.approx(np.array([0, -0.20, -0.02]) * leg / 0.82, abs=1e-5)  # forward is -y, scaled
    front = T[rig.index["root"], :3, :3] @ A[rig.index["root"], :3, :3].T @ [0, -1, 0]
    assert np.degrees(np.arctan2(front[0], -front[1])) == pytest.approx(30, abs=0.1)  # turned to its left (+x)


def test_the_first_frame_faces_the_front(tmp_path, rig):
    turned = [(STAND[0], {"Hips": rot([0, 1, 0], 70)}), (STAND[0], {"Hips": rot([0, 1, 0], 100)})]
    m = parse_motion(bvh_motion_object(parse_bvh(write_bvh(tmp_path / "a.bvh", turned).read_text()), rig))
    A = posed_bones(rig, np.tile(np.eye(3), (rig.n_bones, 1, 1)))
    T0, T1 = (key_bones(m, rig, n) for n, _, _ in m.key_poses()[1:])
    for T, want in ((T0, 0.0), (T1, 30.0)):
        front = T[rig.index["root"], :3, :3] @ A[rig.index["root"], :3, :3].T @ [0, -1, 0]
        assert np.degrees(np.arctan2(front[0], -front[1])) == pytest.approx(want, abs=0.1)


def test_frames_are_taken_at_up_to_fps_with_key_poses_every_key_every(tmp_path, rig):
    frames = [STAND] * 121  # 1 s at 120 Hz
    bvh = parse_bvh(write_bvh(tmp_path / "a.bvh", frames, frame_time=1 / 120).read_text())
    obj = bvh_motion_object(bvh, rig, fps=40, key_every=0.25, lead_in=0.5, ease=0)
    times = [k["time"] for k in obj["keyframes"]]
    assert times[0] == 0 and times[1] == 0.5 and times[-1] == pytest.approx(1.5) and len(times) == 1 + 41
    assert [k.get("name") for k in obj["keyframes"] if k.get("name")] == [
        "a_pose",
        "at_0.50s",
        "at_0.75s",
        "at_1.00s",
        "at_1.25s",
        "at_1.50s",
    ]
    dense = parse_motion(bvh_motion_object(bvh, rig, fps=240, key_every=0.001))  # every frame a key pose
    names = [n for n, _, _ in dense.key_poses()]
    assert len(names) == 1 + 121 and len(set(names)) == len(names) and names[2] == "at_1.129s"
    part = bvh_motion_object(bvh, rig, start=0.25, end=0.5, ease=0)
    assert len(part["keyframes"]) == 1 + 9 and part["duration"] == pytest.approx(1.25)


ROOT1 = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 1 Xrotation\n}\nMOTION\n"
ROOT2 = ROOT1.replace("CHANNELS 1 Xrotation", "CHANNELS 2 Xrotation Yrotation")


def test_the_capture_is_eased_from_and_to_rest(tmp_path, rig):
    t = np.linspace(0.0, 2.0, 2001)
    w = eased_times(t, 2.0, 0.5)
    v = np.gradient(w, t)  # motion seconds per capture second: 1 / the capture's speed
    assert w[0] == 0 and w[-1] == pytest.approx(3.0) and np.all(np.diff(w) > 0)
    assert 1 / v[1] < 0.05 and 1 / v[-2] < 0.05  # from and to rest
    assert np.allclose(v[(t > 0.55) & (t < 1.45)], 1.0)  # the capture's own speed in between
    assert np.abs(np.diff(1 / v[5:-5])).max() < 0.01  # the speed changes smoothly
    assert eased_times([0.0, 0.1, 0.2], 0.2, 0.5)[-1] == pytest.approx(0.4)  # (at most half the length each)
    bvh = parse_bvh(write_bvh(tmp_path / "a.bvh", [STAND, ARM_DOWN, STAND, ARM_DOWN] * 10).read_text())
    obj = bvh_motion_object(bvh, rig)
    assert obj["keyframes"][1]["stop"] and obj["duration"] == pytest.approx(1.0 + 39 / 30 + 2 * 0.5)


def test_the_feet_stand_where_the_a_pose_has_them(tmp_path, rig):
    crouch = (np.array([0.0, 80.0, 0.0]), {"LeftUpLeg": rot([1, 0, 0], -40), "LeftLeg": rot([1, 0, 0], 60)})
    bvh = parse_bvh(write_bvh(tmp_path / "a.bvh", [crouch, STAND]).read_text())
    m = parse_motion(bvh_motion_object(bvh, rig, ease=0))
    A = posed_bones(rig, np.tile(np.eye(3), (rig.n_bones, 1, 1)))
    feet = [i for i, n in enumerate(rig.labels) if n.startswith(("foot", "toe"))]
    T0 = key_bones(m, rig, m.key_poses()[1][0])
    assert T0[feet, 2, 3].min() == pytest.approx(A[feet, 2, 3].min(), abs=1e-6)


def test_hanging_arms_are_kept_out_of_wider_hips(tmp_path, rig):
    """A capture's arms hang by its actor's hips; on the pear's wider hips the
    hands would go through the thighs (MeshLab's test), unless turned out."""
    V, F = load_body("pear")
    down = (STAND[0], {"LeftArm": rz(-88), "RightArm": rz(88)})
    bvh = parse_bvh(write_bvh(tmp_path / "a.bvh", [down, down]).read_text())
    through = {}
    for gap in (False, True):
        m = parse_motion(bvh_motion_object(bvh, rig, body_V=V, arm_gap=gap, ease=0))
        (frame,) = posed_frames(V, F, rig, m, [m.key_poses()[1][1]], self_intersections=self_intersecting_faces)
        through[gap] = {frozenset(r["parts"]) for r in frame["self_intersections"]["pass_through"]}
    assert frozenset({"hand.L", "thigh.L"}) in through[False] and frozenset({"hand.R", "thigh.R"}) in through[False]
    assert not through[True]
    clear = arm_clearance(V, rig)
    assert 0.02 < clear.radius["L"][2] < 0.06  # the wrist's radius, from the mesh


@pytest.mark.parametrize("name", ["dance", "sudden_stop"])
def test_a_motion_written_as_bvh_reads_back_the_same(tmp_path, rig, name):
    out = tmp_path / f"{name}.bvh"
    r = CliRunner().invoke(main, ["pose", "export", "--motion", name, "--body", "pear", "-o", str(out)])
    assert r.exit_code == 0, r.output
    bvh = parse_bvh(out.read_text())
    assert bvh.names == rig.labels and len(bvh.frames) == len(frame_times(MOTIONS[name], 30))
    back = parse_motion(bvh_motion_object(bvh, rig, ease=0, lead_in=1.0, body_V=load_body("pear")[0], arm_gap=False))
    times = frame_times(MOTIONS[name], 30)
    for (R0, t0), (R1, t1) in zip(sample_motion(MOTIONS[name], rig, times), sample_motion(back, rig, 1.0 + times)):
        assert np.abs(posed_bones(rig, R0, t0)[:, :3, 3] - posed_bones(rig, R1, t1)[:, :3, 3]).max() < 1e-5


def test_the_posed_body_filter_takes_a_bvh_file(tmp_path):
    bvh = str(write_bvh(tmp_path / "wave.bvh", [STAND, ARM_DOWN], frame_time=0.5))
    ms = pymeshlab.MeshSet()
    gst_filters.apply_filter(ms, "generate_body", body="pear")
    res = gst_filters.apply_filter(ms, "generate_posed_body", body=0, motion_file=bvh, key_pose="at_1.00s")
    assert res["layer"] == 1 and res["time"] == 1.0 and res["pass_through_faces"] == 0
    # the T-pose's arms level: the hands out at about the shoulders' height
    V = ms.mesh(1).vertex_matrix()
    assert V[:, 0].max() > 0.7 and V[V[:, 0] > 0.7, 2].min() > 1.2


BAD = {
    "not a BVH": ("hello", "expected 'HIERARCHY'"),
    "no motion": (ROOT1.replace("MOTION\n", ""), "no MOTION section"),
    "bad channel": (
        ROOT1.replace("Xrotation", "Wrotation") + "Frames: 1\nFrame Time: 0.1\n0\n",
        "channel 'Wrotation' is unknown",
    ),
    "no frames": (ROOT1 + "Frames: 0\nFrame Time: 0.1\n", "no frames"),
    "short data": (
        ROOT2 + "Frames: 2\nFrame Time: 0.1\n1 2\n3\n",
        "2 frames of 2 channels need 4 values, the file has 3",
    ),
    "nan": (ROOT1 + "Frames: 2\nFrame Time: 0.1\n1\nnan\n", "frame 1: a value that is not a finite number"),
    "text in data": (ROOT1 + "Frames: 2\nFrame Time: 0.1\n1\nx\n", "expected a number, got 'x'"),
    "bad time": (ROOT1 + "Frames: 1\nFrame Time: 0\n1\n", "> 0 s"),
    "a joint without a name": (ROOT1.replace("ROOT Hips", "ROOT"), "a joint without a name"),
    "a chair": (
        "HIERARCHY\nROOT Seat\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n"
        "JOINT Leg1\n{\nOFFSET 1 -1 0\nCHANNELS 1 Xrotation\nEnd Site\n{\nOFFSET 0 -1 0\n}\n}\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0 0\n",
        "not a humanoid skeleton the rig can follow: no joint for the head, left thigh",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_files_are_one_clear_error(tmp_path, rig, case):
    text, want = BAD[case]
    p = tmp_path / "m.bvh"
    p.write_text(text)
    with pytest.raises(BadFileError) as err:
        load_motion(str(p), rig=rig)
    assert want in str(err.value) and str(err.value).startswith(str(p)) and "\n" not in str(err.value)


def test_binary_and_other_encodings(tmp_path, rig):
    p = tmp_path / "b.bvh"
    p.write_bytes(b"HIERARCHY\x00\x01\x02")
    with pytest.raises(BadFileError, match="not a BVH file \\(not text\\)"):
        load_motion(str(p), rig=rig)
    text = write_bvh(tmp_path / "a.bvh", [STAND, ARM_DOWN]).read_text().replace("Neck1", "Nacke\u00e9")
    p.write_bytes(text.encode("latin-1"))  # a name in Latin-1: still read
    assert len(load_motion(str(p), rig=rig).keyframes) == 3


def test_bad_settings_and_no_rig(tmp_path, rig):
    p = str(write_bvh(tmp_path / "a.bvh", [STAND, ARM_DOWN]))
    with pytest.raises(BadParameterError, match="needs the body's rig"):
        load_motion(p)
    with pytest.raises(BadParameterError, match="fps 0 is out of range"):
        load_motion(p, rig=rig, bvh_options={"fps": 0})
    with pytest.raises(BadParameterError, match="no frame from 5 s"):
        load_motion(p, rig=rig, bvh_options={"start": 5.0})


def test_gst_pose_body_and_convert_take_a_bvh_file(tmp_path):
    bvh = str(write_bvh(tmp_path / "wave.bvh", [STAND, ARM_DOWN, STAND], frame_time=0.25))
    r = CliRunner().invoke(main, ["pose", "body", "pear", "--motion", bvh, "-o", str(tmp_path / "out"), "--fps", "4"])
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rep["motion"]["name"] == "wave" and rep["motion"]["source"] == os.path.abspath(bvh)
    assert sorted(f for f in os.listdir(tmp_path / "out") if f.startswith("keypose_")) == [
        "keypose_a_pose.ply",
        "keypose_at_1.00s.ply",
        "keypose_at_2.00s.ply",
    ]
    out = tmp_path / "wave.json"
    r = CliRunner().invoke(main, ["pose", "convert", bvh, "--body", "pear", "-o", str(out), "--key-every", "0.25"])
    assert r.exit_code == 0, r.output
    assert "3 frames" in r.output and "4 key poses" in r.output
    m = load_motion(str(out), rig=Rig.from_arrays(load_rig("pear")))
    assert [n for n, _, _ in m.key_poses()] == ["a_pose", "at_1.00s", "at_1.50s", "at_2.00s"]
    r = CliRunner().invoke(main, ["pose", "convert", bvh, "--body", "pear", "-o", str(out)])
    assert r.exit_code == 2 and r.output.startswith("error: ") and "exists" in r.output
    before = sorted(os.listdir(tmp_path))
    (tmp_path / "bad.bvh").write_text("HIERARCHY\nROOT")
    args = ["pose", "convert", str(tmp_path / "bad.bvh"), "--body", "pear", "-o", str(tmp_path / "x.json")]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2 and r.output.count("\n") == 1 and r.output.startswith(f"error: {tmp_path / 'bad.bvh'}: ")
    assert sorted(os.listdir(tmp_path)) == sorted(before + ["bad.bvh"])
