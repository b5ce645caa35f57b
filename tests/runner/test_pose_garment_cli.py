"""``gst pose garment``: the key poses, the project, the animation and the
report, the same bytes on a rerun; bad input is one line, exit 2, nothing
written."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
from click.testing import CliRunner

from gst_filters.io.mesh import read_mesh, read_vertex_attributes, write_mesh
from runner.cli import main
from runner.mlp import read_project

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TSHIRT = os.path.join(ROOT, "sample_projects", "family_dataset", "garments", "tshirt_semi", "pear.ply")


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def snapshot(root):
    out = {}
    for d, _dirs, files in os.walk(root):
        for n in files:
            with open(os.path.join(d, n), "rb") as fh:
                out[os.path.relpath(os.path.join(d, n), root)] = fh.read()
    return out


@pytest.fixture
def work(tmp_path):
    shutil.copy(TSHIRT, tmp_path / "tshirt.ply")
    V, F = read_mesh(TSHIRT)
    write_mesh(tmp_path / "far.ply", V + [0.0, 0.0, 1.0], F)
    write_mesh(tmp_path / "small_body.ply", V[:100] * 0 + np.random.default_rng(0).normal(size=(100, 3)), F[:10] * 0)
    (tmp_path / "no_frames.json").write_text(json.dumps({"name": "x", "keyframes": []}))
    return tmp_path


def refused(root, args, message):
    before = snapshot(root)
    r = invoke(*args)
    assert r.exit_code == 2, r.output
    assert r.output.startswith("error: ") and r.output.count("\n") == 1, r.output
    assert message in r.output
    assert snapshot(root) == before


def test_bad_input_is_refused(work):
    out = work / "out"
    base = ["pose", "garment", work / "tshirt.ply", "--body", "pear", "-o", out]
    refused(work, [*base, "--motion", "moonwalk"], "unknown motion 'moonwalk'")
    refused(work, [*base, "--motion", work / "no_frames.json"], "no_frames.json")
    refused(
        work,
        ["pose", "garment", work / "far.ply", "--body", "pear", "--motion", "lean", "-o", out, "--quality", "fast"],
        "garment does not sit on the body",
    )
    refused(work, [*base, "--motion", "lean", "--frames", "1"], "frames: at least 2")
    refused(
        work,
        ["pose", "garment", work / "tshirt.ply", "--body", work / "missing.ply", "--motion", "lean", "-o", out],
        "missing.ply",
    )
    os.mkdir(out)
    refused(work, [*base, "--motion", "lean", "--quality", "fast"], "exists; use --force")


@pytest.mark.slow
def test_fast_writes_the_key_poses_the_same_bytes_each_run(work):
    args = ["pose", "garment", work / "tshirt.ply", "--body", "pear", "--motion", "lean", "--quality", "fast"]
    r = invoke(*args, "-o", work / "a", "--baselines")
    assert r.exit_code == 0, r.output
    assert "fast: 2 frames" in r.output
    files = sorted(os.listdir(work / "a"))
    assert files == [
        ".gst-output",
        "00_a_pose_body.ply",
        "00_a_pose_garment.ply",
        "01_leaning_body.ply",
        "01_leaning_garment.ply",
        "animation.gif",
        "project.mlp",
        "report.json",
        "skin_weights.npz",
        "times.json",
    ]
    rep = json.loads((work / "a" / "report.json").read_text())
    assert rep["quality"] == "fast" and rep["motion"] == "lean" and rep["body"]["rig"] == "sample"
    assert set(rep["baselines"]) == {"skinned", "skinned_pushed"}
    lean = rep["frames"][1]
    assert lean["penetration_max_m"] <= 1e-3 and lean["stretch_max"] <= 1.10
    assert lean["self_intersecting_faces"] == 0
    proj = read_project(work / "a" / "project.mlp")
    assert [L.label for L in proj.layers] == ["a_pose_body", "a_pose_garment", "leaning_body", "leaning_garment"]
    q = read_vertex_attributes(work / "a" / "01_leaning_garment.ply")
    assert "quality" in q and q["quality"].max() == pytest.approx(lean["stretch_max"], abs=1e-5)
    # the weights written come back in, the same frames
    r = invoke(*args, "-o", work / "b", "--baselines", "--weights", work / "a" / "skin_weights.npz")
    assert r.exit_code == 0, r.output
    a, b = snapshot(work / "a"), snapshot(work / "b")
    a.pop("times.json")
    b.pop("times.json")
    assert a == b


@pytest.mark.slow
def test_full_writes_every_frame(work):
    motion = work / "short.json"
    motion.write_text(
        json.dumps(
            {
                "name": "short",
                "keyframes": [
                    {"time": 0.0, "name": "start", "pose": {}},
                    {
                        "time": 0.2,
                        "name": "bent",
                        "pose": {"rotations": {"spine03": {"axis": [1, 0, 0], "degrees": 10}}},
                    },
                ],
            }
        )
    )
    r = invoke(
        "pose", "garment", work / "tshirt.ply", "--body", "pear", "--motion", motion, "-o", work / "f", "--frames", "5"
    )
    assert r.exit_code == 0, r.output
    frames = sorted(os.listdir(work / "f" / "frames"))
    assert frames == [f"garment_{k:04d}.ply" for k in range(5)]
    rep = json.loads((work / "f" / "report.json").read_text())
    assert len(rep["frames"]) == 5 and rep["summary"]["frames_over_1mm_inside"] == 0
    assert rep["summary"]["self_intersecting_faces_at_key_poses"] == 0
