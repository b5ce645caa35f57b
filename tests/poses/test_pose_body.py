"""Posed bodies: forward kinematics, skinning, self-intersections, the rig
of any body of the sample topology, ``gst pose body`` and the filter
``generate_posed_body``."""

import json
import os
import shutil

import numpy as np
import pymeshlab
import pytest
from click.testing import CliRunner
from conftest import sphere

import gst_filters
from gst_filters.bodies.measure import signed_volume
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.io.bodies import FAMILY_BODIES, load_body, load_rig, sample_body_path
from gst_filters.io.mesh import read_mesh, write_mesh
from gst_filters.io.pose_files import family_rigs, load_posable_body, posed_self_intersections
from gst_filters.poses.body import (
    body_parts,
    intersecting_pairs,
    part_joints,
    pose_body,
    posed_frames,
    self_intersection_report,
)
from gst_filters.poses.kinematics import Rig, bone_rotations, skinning_transforms
from gst_filters.poses.library import MOTIONS
from gst_filters.poses.rig_fit import leave_one_out_joint_errors
from gst_filters.poses.rotations import axis_angle_matrix
from gst_filters.poses.skinning import blended_transforms, reskin, skin
from gst_filters.self_intersection import self_intersecting_faces
from runner.cli import main


@pytest.fixture(scope="module")
def pear():
    V, F = load_body("pear")
    return V, F, Rig.from_arrays(load_rig("pear"))


def rot(rig, **bones):
    """(b, 3, 3) from ``bone=(axis, degrees)`` (a dot in a name is '__')."""
    return bone_rotations(rig, {k.replace("__", "."): axis_angle_matrix(*v) for k, v in bones.items()})


X, Y, Z = [1, 0, 0], [0, 1, 0], [0, 0, 1]


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def snapshot(root):
    out = {}
    for d, dirs, files in os.walk(root):
        for n in dirs:
            out[os.path.relpath(os.path.join(d, n), root)] = None
        for n in files:
            with open(os.path.join(d, n), "rb") as fh:
                out[os.path.relpath(os.path.join(d, n), root)] = fh.read()
    return out


# ---------------------------------------------------------------- kinematics and skinning
def test_the_a_pose_is_the_identity(pear):
    V, F, rig = pear
    R = bone_rotations(rig, {})
    assert np.allclose(skinning_transforms(rig, R), np.eye(4), atol=1e-12)
    for method in ("dqs", "lbs"):
        assert np.abs(pose_body(V, rig, R, method=method) - V).max() < 1e-12
    # a translation moves every vertex by it
    assert np.allclose(pose_body(V, rig, R, [0.1, -0.2, 0.3]) - V, [0.1, -0.2, 0.3])


def test_the_axes_of_a_pose(pear):
    V, F, rig = pear
    head = V[:, 2] > 1.55
    left_hand = (V[:, 0] > 0.4) & (V[:, 2] < 1.05)
    lean = pose_body(V, rig, rot(rig, spine03=(X, 20)))
    assert lean[head, 1].mean() < V[head, 1].mean() - 0.1  # forward is -y
    side = pose_body(V, rig, rot(rig, spine03=(Y, 15)))
    assert side[head, 0].mean() > 0.08  # about +y: to the body's left
    raised = pose_body(V, rig, rot(rig, upperarm01__L=(Y, -70)))
    assert raised[left_hand, 2].mean() > 1.35
    turned = pose_body(V, rig, rot(rig, root=(Z, 90)))
    assert np.isclose(turned[:, 2], V[:, 2]).all()  # the heading turns about the vertical


def test_dual_quaternions_keep_the_elbow_and_the_shoulder(pear):
    """Volume change (cm^3) of the whole body at a 120-degree elbow bend
    and a 120-degree arm raise: linear blend skinning collapses the joint
    (-129 and -219 cm^3 on the pear), dual quaternions keep most of it
    (-67 at the elbow, where the bent skin folds into itself; +43 at the
    shoulder)."""
    V, F, rig = pear
    v0 = signed_volume(V, F)
    for R in (rot(rig, lowerarm01__L=(X, -120)), rot(rig, upperarm01__L=(Y, -120))):
        dv = {m: (signed_volume(pose_body(V, rig, R, method=m), F) - v0) * 1e6 for m in ("dqs", "lbs")}
        assert dv["lbs"] < -100 and abs(dv["dqs"]) < 0.6 * abs(dv["lbs"]), dv


def test_reskin_carries_a_skinned_mesh_from_one_pose_to_another(pear):
    V, F, rig = pear
    T1 = skinning_transforms(rig, rot(rig, upperarm01__L=(Y, -60), spine03=(X, 15)))
    T2 = skinning_transforms(rig, rot(rig, lowerarm01__L=(X, -90), root=(Z, 40)))
    bones, weights = rig.vertex_bones, rig.vertex_weights
    at1 = skin(V, bones, weights, T1)
    assert np.allclose(reskin(at1, bones, weights, T1, T2), skin(V, bones, weights, T2), atol=1e-9)
    # what the mesh did at the first pose goes along: an offset along each
    # vertex's own frame at T1 is the same offset in its frame at T2
    M1 = blended_transforms(bones, weights, T1)
    M2 = blended_transforms(bones, weights, T2)
    off = np.array([0.0, 0.0, 0.01])
    moved = reskin(at1 + np.einsum("nij,j->ni", M1[:, :, :3], off), bones, weights, T1, T2)
    assert np.allclose(moved - skin(V, bones, weights, T2), np.einsum("nij,j->ni", M2[:, :, :3], off), atol=1e-9)


# ---------------------------------------------------------------- self-intersection
def test_triangle_pairs():
    V = np.array(
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, -0.5], [0.3, 0.2, 0.5], [0.2, 0.4, 0.5], [5, 5, 5], [6, 5, 5]],
        dtype=float,
    )
    F = np.array([[0, 1, 2], [3, 4, 5], [6, 7, 3]])
    assert intersecting_pairs(V, F, [0, 1, 2]).tolist() == [[0, 1]]
    # sharing a vertex: a fold through the other face counts, the shared corner does not
    V2 = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, -0.5], [0.3, 0.3, 0.5]], dtype=float)
    assert intersecting_pairs(V2, np.array([[0, 1, 2], [0, 3, 4]]), [0, 1]).tolist() == [[0, 1]]
    V2[3:, 0] = -0.3
    assert intersecting_pairs(V2, np.array([[0, 1, 2], [0, 3, 4]]), [0, 1]).tolist() == []


def test_body_parts_and_their_joints(pear):
    rig = pear[2]
    parts = dict(zip(rig.labels, body_parts(rig)))
    assert parts["spine02"] == parts["clavicle.L"] == parts["head"] == "torso"
    assert parts["upperarm02.L"] == "upper_arm.L" and parts["finger3-2.R"] == "hand.R" and parts["toe1-1.L"] == "foot.L"
    joints = part_joints(rig)
    for a, b in (("torso", "upper_arm.L"), ("upper_arm.L", "forearm.L"), ("thigh.R", "shin.R"), ("thigh.L", "thigh.R")):
        assert frozenset((a, b)) in joints
    assert frozenset(("torso", "forearm.L")) not in joints and frozenset(("torso", "foot.L")) not in joints


def test_a_bent_elbow_is_a_joint_contact_a_forearm_through_the_belly_a_pass_through(pear):
    V, F, rig = pear
    elbow = pose_body(V, rig, rot(rig, lowerarm01__L=(X, -120)))
    r = posed_self_intersections(elbow, F, rig)
    assert r["faces"] > 20 and r["pass_through_faces"] == 0 and r["unpaired_faces"] == 0
    elbow_parts = {("upper_arm.L", "forearm.L"), ("forearm.L", "forearm.L"), ("upper_arm.L", "upper_arm.L")}
    assert {tuple(g["parts"]) for g in r["joint_contact"]} <= elbow_parts
    belly = pose_body(V, rig, rot(rig, upperarm01__L=(Y, 30), lowerarm01__L=(Z, -90)))
    r = self_intersection_report(belly, F, rig, self_intersecting_faces(belly, F))
    assert r["pass_through_faces"] > 100
    parts = {tuple(g["parts"]) for g in r["pass_through"]}
    assert ("torso", "forearm.L") in parts and parts <= {("torso", "forearm.L"), ("torso", "hand.L")}
    at = np.array(r["pass_through"][0]["at"])
    assert 0 < at[0] < 0.25 and at[1] < 0 and 0.85 < at[2] < 1.2  # the body's left front, at the belly


@pytest.mark.slow
@pytest.mark.parametrize("body", ["pear", "apple"])
def test_the_library_motions_do_not_pass_through_the_body_at_their_key_poses(body):
    V, F = load_body(body)
    rig = Rig.from_arrays(load_rig(body))
    for name, m in MOTIONS.items():
        times = [t for _, t, _ in m.key_poses()]
        for f in posed_frames(V, F, rig, m, times, self_intersections=self_intersecting_faces):
            si = f["self_intersections"]
            assert si["pass_through_faces"] == 0 and si["unpaired_faces"] == 0, (name, f["time"], si["pass_through"])
            # (a triangle of the front armpit's crease folds to 5-10 % of its area where
            # an arm is lowered and swings; the bent spine's belly loses 3 % of the
            # body's volume, by either skinning)
            assert f["closed"] and f["min_area_ratio"] > 0.02 and abs(f["volume_change"]) < 0.05, (name, f["time"])


# ---------------------------------------------------------------- a rig for any body
@pytest.mark.slow
def test_a_regressed_rig_is_near_the_real_one():
    """Each family body held out in turn, its joints regressed from the
    other fourteen: 0.1 mm on average, at most 2.3 mm (spine04, pear)."""
    errors = leave_one_out_joint_errors(family_rigs())
    E = 1000 * np.stack(list(errors.values()))
    assert E.mean() < 0.3 and np.percentile(E, 95) < 1.0 and E.max() < 4.0


@pytest.mark.slow
def test_bodies_with_and_without_rigs(tmp_path):
    V, F = load_body("pear")
    # a body of the sample topology without a rig: regressed, from the nearest family body
    write_mesh(tmp_path / "big.ply", V * [1.04, 1.02, 1.03], F)
    rep: dict = {}
    Vb, Fb, rig = load_posable_body(tmp_path / "big.ply", report=rep)
    assert rep["rig"] == "regressed" and rep["nearest"] in FAMILY_BODIES and rep["rig_file"] is None
    J = Rig.from_arrays(load_rig("pear")).joints() * [1.04, 1.02, 1.03]
    assert np.linalg.norm(rig.joints() - J, axis=1).mean() < 0.003
    # a rig beside the file is the body's
    write_mesh(tmp_path / "mine.ply", V, F)
    shutil.copy(sample_body_path("apple", "npz"), tmp_path / "mine_rig.npz")
    rep = {}
    load_posable_body(tmp_path / "mine.ply", report=rep)
    assert rep["rig"] == "file" and rep["rig_file"].endswith("mine_rig.npz")
    # a family body's own vertices: its own rig
    rep = {}
    load_posable_body("apple", report=rep)
    assert rep["rig"] == "sample"
    # another topology and no rig
    Vs, Fs = sphere(0.3)
    write_mesh(tmp_path / "ball.ply", Vs, Fs)
    with pytest.raises(BadMeshError, match=r"ball.ply: has 3202 vertices and 6400 triangles and no rig; the sample"):
        load_posable_body(tmp_path / "ball.ply")


# ---------------------------------------------------------------- gst pose body
def _motion_file(path, rotations, **extra):
    obj = {
        "name": "test",
        "keyframes": [
            {"time": 0, "name": "a_pose", "pose": {}},
            {"time": 0.5, "name": "posed", "pose": {"rotations": rotations}},
        ],
        **extra,
    }
    with open(path, "w") as fh:
        json.dump(obj, fh)
    return path


@pytest.mark.slow
def test_bad_input_is_one_line_and_nothing_written(tmp_path):
    good = {"spine03": {"axis": [1, 0, 0], "degrees": 20}}
    Vs, Fs = sphere(0.3)
    write_mesh(tmp_path / "ball.ply", Vs, Fs)
    with open(tmp_path / "empty.json", "w") as fh:
        json.dump({"name": "empty", "keyframes": []}, fh)
    V, F = load_body("pear")
    cases = [
        (
            ["pear", "--motion", _motion_file(tmp_path / "bone.json", {"elbow.L": good["spine03"]})],
            "unknown bone 'elbow.L' (the rig has 104 bones)",
        ),
        (
            ["pear", "--motion", _motion_file(tmp_path / "rot.json", {"spine03": {"matrix": [[1, 0, 0], [0, 1, 0]]}})],
            "bone 'spine03': not a rotation (the matrix must be 3 rows of 3 numbers)",
        ),
        (["pear", "--motion", tmp_path / "empty.json"], "has no keyframes (a motion needs at least one frame)"),
        (["pear", "--motion", "jump"], "unknown motion 'jump'; valid: stand, lean, sudden_stop, dance"),
        (["pear", "--motion", "stand", "--fps", "0"], "--fps must be in (0, 1000], got 0"),
        ([tmp_path / "ball.ply", "--motion", "stand"], "and no rig; the sample topology has 13348 and 26692"),
        (["pear", "--motion", "stand", "--rig", tmp_path / "none.npz"], "none.npz: rig file does not exist"),
        (["pear", "--motion", "stand", "--rig", tmp_path / "empty.json"], "empty.json: not a rig file"),
    ]
    for args, message in cases:
        before = snapshot(tmp_path)
        r = invoke("pose", "body", *args, "-o", tmp_path / "out")
        assert r.exit_code == 2, (args, r.output)
        assert r.output.startswith("error: ") and r.output.count("\n") == 1 and message in r.output, r.output
        assert snapshot(tmp_path) == before
    # a rig of another body (the sphere's vertex count) for the pear
    arrays = load_rig("pear")
    arrays = {k: (v[:3202] if k.startswith("vertex_") else v) for k, v in arrays.items()}
    np.savez(tmp_path / "small_rig.npz", **arrays)
    before = snapshot(tmp_path)
    r = invoke("pose", "body", "pear", "--motion", "stand", "--rig", tmp_path / "small_rig.npz", "-o", tmp_path / "o")
    assert r.exit_code == 2 and "skins 3202; the rig belongs to another body" in r.output, r.output
    assert snapshot(tmp_path) == before


def test_pose_body_writes_only_its_own_folder(tmp_path, monkeypatch):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("the user's")
    monkeypatch.chdir(tmp_path)
    for out, message in (
        ("mine", "holds files this tool did not write; refusing to replace it"),
        (".", "is the current folder; refusing to write there"),
    ):
        before = snapshot(tmp_path)
        r = invoke("pose", "body", "pear", "--motion", "stand", "-o", out, "--force")
        assert r.exit_code == 2 and message in r.output and r.output.count("\n") == 1, r.output
        assert snapshot(tmp_path) == before


@pytest.mark.slow
def test_pose_body_writes_frames_key_poses_a_project_and_a_report(tmp_path):
    out1, out2 = tmp_path / "a", tmp_path / "b"
    for out in (out1, out2):
        r = invoke("pose", "body", "pear", "--motion", "lean", "--fps", "2", "-o", out)
        assert r.exit_code == 0, r.output
    assert "the body does not pass through itself" in r.output
    a, b = snapshot(out1), snapshot(out2)
    assert (
        sorted(a)
        == sorted(b)
        == sorted(
            [".gst-output", "project.mlp", "report.json", "times.json", "keypose_a_pose.ply", "keypose_leaning.ply"]
            + [f"frame_{i:04d}.ply" for i in range(7)]
        )
    )
    assert all(a[k] == b[k] for k in a if k != "times.json")  # the same bytes, times apart
    rep = json.loads(a["report.json"])
    assert rep["rig"]["rig"] == "sample" and rep["closed"] and rep["skinning"] == "dqs" and len(rep["frames"]) == 7
    assert [k["name"] for k in rep["key_poses"]] == ["a_pose", "leaning"]
    V0, F0 = load_body("pear")
    V, F = read_mesh(out1 / "keypose_a_pose.ply")
    assert np.array_equal(F, F0) and np.abs(V - V0).max() < 1e-12
    ms = pymeshlab.MeshSet()
    ms.load_project(str(out1 / "project.mlp"))
    assert ms.mesh_number() == 2
    # quality: how far the pose moved each vertex (mm): nothing at the feet, most at the head
    q = ms.mesh(1).vertex_scalar_array()
    Vl = ms.mesh(1).vertex_matrix()
    assert q[Vl[:, 2] < 0.3].max() < 1e-6 and q[Vl[:, 2] > 1.5].min() > 100
    # an existing output only with --force
    r = invoke("pose", "body", "pear", "--motion", "lean", "--fps", "2", "-o", out1)
    assert r.exit_code == 2 and "exists; use --force to replace it" in r.output


@pytest.mark.slow
def test_a_motion_through_the_body_is_reported_where(tmp_path):
    motion = _motion_file(
        tmp_path / "through.json",
        {"upperarm01.L": {"axis": [0, 1, 0], "degrees": 30}, "lowerarm01.L": {"axis": [0, 0, 1], "degrees": -90}},
    )
    r = invoke("pose", "body", "pear", "--motion", motion, "--fps", "4", "-o", tmp_path / "out")
    assert r.exit_code == 0, r.output
    assert "the body passes through itself at spine" in r.output and "(torso / forearm.L)" in r.output
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    s = rep["self_intersection_summary"]
    assert s["frames_with_pass_through"] >= 1 and s["pass_through"][0]["parts"][0] == "torso"
    assert rep["frames"][0]["self_intersections"]["faces"] == 0
    last = rep["key_poses"][-1]["self_intersections"]
    assert last["pass_through_faces"] > 100 and last["pass_through"][0]["at"][2] > 0.8


# ---------------------------------------------------------------- the filter
@pytest.mark.slow
def test_generate_posed_body_filter():
    ms = pymeshlab.MeshSet()
    gst_filters.apply_filter(ms, "generate_body", body="apple")
    res = gst_filters.apply_filter(ms, "generate_posed_body", body=0, motion="dance", key_pose="arms_up")
    assert res["layer"] == 1 and res["rig"] == "sample" and res["time"] == 0.7 and res["closed"]
    assert res["pass_through_faces"] == 0 and res["pass_through_at"] == ""
    # the arms raised to about level: the hands at the shoulders' height (1.34 m), above the A-pose's (0.8 m)
    assert ms.mesh(1).vertex_matrix()[:, 0].max() > 0.6 and 1.2 < ms.mesh(1).vertex_matrix()[:, 2].max() <= 1.66
    res = gst_filters.apply_filter(ms, "generate_posed_body", body=0, motion="stand", time=0.75, skinning="lbs")
    assert res["time"] == 0.75 and 0 < res["max_displacement_mm"] < 200
    with pytest.raises(BadParameterError, match="motion 'dance' has no key pose 'jump'"):
        gst_filters.apply_filter(ms, "generate_posed_body", body=0, motion="dance", key_pose="jump")
    with pytest.raises(BadParameterError, match="after the end of motion 'stand'"):
        gst_filters.apply_filter(ms, "generate_posed_body", body=0, time=10.0)


@pytest.mark.slow
def test_a_script_poses_a_body(tmp_path):
    """``gst run`` of a MeshLab-style script on a body: the body posed by a
    motion file beside the script (its path relative to the script)."""
    _motion_file(tmp_path / "bend.json", {"spine03": {"axis": [1, 0, 0], "degrees": 30}})
    (tmp_path / "pose.mlx").write_text(
        """<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="Garment Style Transfer: Posed Body">
  <Param name="Body" type="RichMesh" value="0"/>
  <Param name="MotionFile" type="RichOpenFile" value="bend.json"/>
  <Param name="KeyPose" type="RichString" value="posed"/>
 </filter>
</FilterScript>
"""
    )
    r = invoke("run", tmp_path / "pose.mlx", "-i", sample_body_path("pear"), "-o", tmp_path / "out")
    assert r.exit_code == 0, r.output
    res = json.loads((tmp_path / "out" / "results.json").read_text())
    posed = res["filters"][0]["result"]
    assert posed["time"] == 0.5 and posed["rig"] == "sample" and posed["pass_through_faces"] == 0
    assert [L["label"] for L in res["layers"]] == ["pear", "pear test posed"]
    V0, _ = load_body("pear")
    V, _ = read_mesh(tmp_path / "out" / res["layers"][1]["file"])
    head = V0[:, 2] > 1.55
    assert V[head, 1].mean() < V0[head, 1].mean() - 0.1  # bent forward
