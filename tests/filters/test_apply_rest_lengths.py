"""The filter apply_rest_lengths: a transferred garment brought back to its
rest lengths on the target body (the re-drape's hem and fit on a body of
other proportions)."""

import os

import numpy as np
import pymeshlab
import pytest

import gst_filters
from gst_filters.errors import BadMeshError
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.io.mesh import read_mesh
from gst_filters.layers import add_layer, layer_label

CHECKOUT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FAMILY = os.path.join(CHECKOUT, "sample_projects", "family_dataset")
NAME = "apply_rest_lengths"


def _mesh(*parts):
    return read_mesh(os.path.join(FAMILY, *parts))


@pytest.fixture(scope="module")
def tall():
    """Layers: banana, tall, the dress on banana, its mode-body transfer to tall."""
    ms = pymeshlab.MeshSet()
    for name in ("banana", "tall"):
        add_layer(ms, *_mesh("bodies", f"{name}.ply"), name)
    add_layer(ms, *_mesh("garments", "dress_shift", "banana.ply"), "dress_shift")
    gst_filters.apply_filter(ms, "apply_garment_style_transfer", standard_body=0, target_body=1, garment=2, mode="body")
    return ms


def test_the_garment_keeps_its_lengths_on_a_taller_body(tall):
    ms = tall
    V3 = ms.mesh(3).vertex_matrix().copy()
    out = gst_filters.apply_filter(ms, NAME, garment=3, rest=2, body=1)
    assert out["layer"] == 4 and layer_label(ms, 4) == "dress_shift_transferred_rest_lengths"
    assert np.array_equal(ms.mesh(3).vertex_matrix(), V3)  # (the transfer's layer as it was)
    # the transfer stretched the dress with the taller body; back to its
    # lengths, nearer the dress re-draped on that body, outside it
    assert out["stretch_max"] < out["stretch_max_before"] and out["inside_1mm"] == 0
    VB, FB = _mesh("garments", "dress_shift", "tall.ply")
    q = SurfaceQuery(VB, FB)
    before, after = (q.distance(ms.mesh(i).vertex_matrix()).mean() for i in (3, 4))
    assert after < 0.8 * before
    hem = lambda i: ms.mesh(i).vertex_matrix()[:, 2].min()  # noqa: E731
    assert hem(4) > hem(3) + 0.01  # the hem rides up, as the re-drape's
    stretch = ms.mesh(4).vertex_scalar_array()
    assert stretch.max() == pytest.approx(out["stretch_max"]) and stretch.min() > 0.5
    np.testing.assert_array_equal(ms.mesh(4).vertex_custom_scalar_attribute_array("stretch"), stretch)


def test_the_same_layers_give_the_same_bytes(tall):
    runs = []
    for _ in range(2):
        ms = pymeshlab.MeshSet()
        for i in range(4):
            m = tall.mesh(i)
            add_layer(ms, m.vertex_matrix(), m.face_matrix(), m.label())
        gst_filters.apply_filter(ms, NAME, garment=3, rest=2, body=1, iterations=10)
        runs.append(ms.mesh(4).vertex_matrix().tobytes())
    assert runs[0] == runs[1]


def test_a_rest_shape_of_another_topology_is_refused(tall):
    ms = pymeshlab.MeshSet()
    for i in (0, 1, 3):
        m = tall.mesh(i)
        add_layer(ms, m.vertex_matrix(), m.face_matrix(), m.label())
    add_layer(ms, *_mesh("garments", "tshirt_semi", "banana.ply"), "tshirt")
    with pytest.raises(BadMeshError, match="must share one topology"):
        gst_filters.apply_filter(ms, NAME, garment=2, rest=3, body=1)
    assert ms.mesh_number() == 4


def test_gst_transfer_rest_lengths(tmp_path):
    import json

    from click.testing import CliRunner

    from runner.cli import main

    args = [
        "transfer",
        str(tmp_path / "unused.npz"),  # (mode body reads no model)
        os.path.join(FAMILY, "garments", "dress_shift", "banana.ply"),
        "--standard-body",
        os.path.join(FAMILY, "bodies", "banana.ply"),
        "--target-body",
        os.path.join(FAMILY, "bodies", "tall.ply"),
        "--mode",
        "body",
    ]
    runs = {}
    for n in (0, 100):
        out = str(tmp_path / f"out{n}.ply")
        r = CliRunner().invoke(main, args + ["--rest-lengths", str(n), "-o", out])
        assert r.exit_code == 0, r.output
        runs[n] = (json.loads(r.output.strip().splitlines()[-1]), read_mesh(out)[0])
    assert "rest_length_steps" not in runs[0][0] and runs[100][0]["rest_length_steps"] > 0
    assert runs[100][0]["inside_1mm"] == 0
    q = SurfaceQuery(*_mesh("garments", "dress_shift", "tall.ply"))
    assert q.distance(runs[100][1]).mean() < 0.8 * q.distance(runs[0][1]).mean()
    r = CliRunner().invoke(main, args + ["--rest-lengths", "-1", "-o", str(tmp_path / "bad.ply")])
    assert r.exit_code == 2 and not (tmp_path / "bad.ply").exists()
