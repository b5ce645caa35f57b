"""The sample project dress_pear_poses (scripts/make_pose_project.py): the
dress transferred to the pear body, then through the four motions, in one
``gst run``.  The committed project replays to its expected numbers and has
the layers its README names."""

import importlib.util
import json
import os
import sys

import pytest
from click.testing import CliRunner

from runner.cli import main
from runner.mlx import read_script

CHECKOUT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PROJECT = os.path.join(CHECKOUT, "sample_projects", "dress_pear_poses")
_spec = importlib.util.spec_from_file_location(
    "make_pose_project", os.path.join(CHECKOUT, "scripts", "make_pose_project.py")
)
mpp = sys.modules["make_pose_project"] = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mpp)


#: how far a key pose's count of self-intersecting faces may stray from the
#: committed one: the count after fast's settle is the most chaotic number of
#: the replay, and float rounding that differs between machines and library
#: builds moves it (the same code gave 170 and 194 faces at one key pose on
#: two machines) while stretch and depth inside the body stay within their
#: rounding
_SELF_INT_REL = 0.25
_SELF_INT_ABS = 10


def _expected():
    with open(os.path.join(PROJECT, "expected.json"), encoding="utf-8") as fh:
        return json.load(fh)


def test_the_committed_script_is_the_generators():
    got = read_script(os.path.join(PROJECT, "poses.mlx"))
    want = mpp.poses_script()
    assert [f.name for f in got.filters] == [f.name for f in want.filters]
    for g, w in zip(got.filters, want.filters):
        assert [(p.name, p.value) for p in g.params] == [(p.name, p.value) for p in w.params]
    exp = _expected()
    assert sorted(exp["fast"]) == sorted(mpp.MOTIONS)
    for m in mpp.MOTIONS:
        assert f"| {m} |" in open(os.path.join(PROJECT, "README.md"), encoding="utf-8").read()


@pytest.mark.slow
def test_replay_gives_the_expected_numbers(tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(
        main,
        ["run", os.path.join(PROJECT, "poses.mlx"), "--project", os.path.join(PROJECT, "project.mlp"), "-o", str(out)],
    )
    assert r.exit_code == 0, r.output
    with open(out / "results.json", encoding="utf-8") as fh:
        doc = json.load(fh)
    exp = _expected()
    assert [x["label"] for x in doc["layers"]] == exp["layers"]
    got = mpp.fast_numbers(doc)
    for m, e in exp["fast"].items():
        assert got[m]["stretch_max"] == pytest.approx(e["stretch_max"], abs=1e-3), m
        assert got[m]["penetration_max_mm"] == pytest.approx(e["penetration_max_mm"], abs=0.01), m
        for k, g in e["key_poses"].items():
            n, e_n = got[m]["key_poses"][k]["self_intersecting_faces"], g["self_intersecting_faces"]
            assert abs(n - e_n) <= max(_SELF_INT_ABS, _SELF_INT_REL * e_n), (m, k, n, e_n)
