"""Bodies from measurements and the body family."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
from click.testing import CliRunner

from gst_filters.bodies.family import FAMILY, FAMILY_NAMES
from gst_filters.bodies.make import check_measurements
from gst_filters.bodies.measure import measure_body
from gst_filters.errors import BadParameterError
from gst_filters.io.bodies import FAMILY_BODIES, load_body, load_body_info
from runner.cli import main

HAS_ANNY = importlib.util.find_spec("anny") is not None and importlib.util.find_spec("torch") is not None


@pytest.mark.slow
def test_family_spans_the_figures():
    assert len(FAMILY_BODIES) >= 12 and FAMILY_BODIES[:3] == ("banana", "pear", "apple")
    assert FAMILY_NAMES == FAMILY_BODIES and set(FAMILY) < set(FAMILY_BODIES)
    _, F0 = load_body("banana")
    meas = {}
    for name in FAMILY_BODIES:
        V, F = load_body(name)
        assert V.shape == (13348, 3) and np.array_equal(F, F0)
        info = load_body_info(name)
        m = measure_body(V, F)
        for k, t in info["targets_cm"].items():
            assert abs(m[k] - t) <= 1.0, (name, k, m[k], t)
        meas[name] = m
    h = [m["height"] for m in meas.values()]
    hip = [m["hip"] - m["bust"] for m in meas.values()]
    waist = [m["waist"] - m["bust"] for m in meas.values()]
    assert min(h) <= 152.5 and max(h) >= 184.5
    assert min(hip) <= -4.5 and max(hip) >= 23.5
    assert min(waist) <= -24.5 and max(waist) >= 2.5


@pytest.mark.parametrize(
    "targets, message",
    [
        ({"height": 40, "bust": 88, "waist": 72, "hip": 94}, "height 40 cm is outside"),
        ({"height": 165, "bust": 88, "waist": 160, "hip": 94}, "waist 160 cm is outside"),
        ({"height": 165, "bust": 88, "waist": 110, "hip": 100}, "waist - bust 22 cm is outside"),
        ({"height": 165, "bust": 88, "waist": 72, "hip": 130}, "hip - bust 42 cm is outside"),
        ({"height": 165, "bust": 88, "waist": 72}, "hip is missing"),
        ({"height": 165, "bust": 88, "waist": 72, "hip": float("nan")}, "finite"),
        ({"height": 165, "bust": 88, "waist": 72, "hip": 94, "neck": 30}, "unknown neck"),
    ],
)
def test_impossible_measurements_are_refused(targets, message):
    with pytest.raises(BadParameterError, match=message):
        check_measurements(targets)


def test_body_make_refuses_before_any_work(tmp_path):
    out = tmp_path / "b.ply"
    res = CliRunner().invoke(
        main, ["body", "make", "--height", "40", "--bust", "88", "--waist", "72", "--hip", "94", "-o", str(out)]
    )
    assert res.exit_code == 2 and res.output.startswith("error: body measurements: height 40 cm")
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_body_list():
    res = CliRunner().invoke(main, ["body", "list"])
    assert res.exit_code == 0
    assert [ln.split()[0] for ln in res.output.splitlines()[1:]] == list(FAMILY_BODIES)


@pytest.mark.slow
@pytest.mark.skipif(not HAS_ANNY, reason="needs the 'body' extra (torch, anny)")
def test_body_make_meets_the_measurements(tmp_path):
    out, rig, facts = tmp_path / "b.ply", tmp_path / "b_rig.npz", tmp_path / "b.json"
    args = ["body", "make", "--height", "158", "--bust", "94", "--waist", "80", "--hip", "112"]
    res = CliRunner().invoke(main, args + ["-o", str(out), "--rig", str(rig), "--facts", str(facts)])
    assert res.exit_code == 0, res.output
    V, F = load_body(str(out))
    m = measure_body(V, F)
    for k, t in {"height": 158, "bust": 94, "waist": 80, "hip": 112}.items():
        assert abs(m[k] - t) <= 1.0
    assert np.array_equal(F, load_body("banana")[1])
    info = json.loads(facts.read_text())
    assert info["max_error_cm"] <= 1.0 and set(info["anny"]) >= {"phenotype", "local_changes"}
    with np.load(rig) as z:
        assert z["vertex_bone_weights"].shape[0] == V.shape[0]
    again = tmp_path / "c.ply"
    assert CliRunner().invoke(main, args + ["-o", str(again)]).exit_code == 0
    assert again.read_bytes() == out.read_bytes()


def test_the_filter_refuses_impossible_measurements_before_any_work():
    import pymeshlab

    from gst_filters import apply_filter

    ms = pymeshlab.MeshSet()
    with pytest.raises(BadParameterError, match="waist - bust 40 cm is outside"):
        apply_filter(ms, "generate_body_from_measurements", height=165.0, bust=80.0, waist=120.0, hip=110.0)
    assert ms.mesh_number() == 0


@pytest.mark.slow
@pytest.mark.skipif(not HAS_ANNY, reason="needs the 'body' extra (torch, anny)")
def test_the_filter_adds_the_body():
    import pymeshlab

    from gst_filters import apply_filter

    ms = pymeshlab.MeshSet()
    out = apply_filter(ms, "generate_body_from_measurements", height=175.0, bust=96.0, waist=78.0, hip=104.0)
    assert ms.mesh_number() == 1 and out["vertex_count"] == 13348 and out["max_error_cm"] <= 1.0
    assert abs(out["hip"] - 104.0) <= 1.0
