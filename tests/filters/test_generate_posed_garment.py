"""The filter generate_posed_garment: the garment layer through a motion,
one posed body and one posed garment layer a key pose."""

import os

import numpy as np
import pymeshlab
import pytest

import gst_filters
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.io.bodies import load_body
from gst_filters.io.mesh import read_mesh
from gst_filters.layers import add_layer, layer_label

CHECKOUT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

NAME = "generate_posed_garment"
GARMENT = os.path.join(CHECKOUT, "sample_projects/family_dataset/garments/tshirt_semi/pear.ply")  # on the pear body


def meshset():
    Vb, Fb = load_body("pear")
    Vg, Fg = read_mesh(GARMENT)
    ms = pymeshlab.MeshSet()
    add_layer(ms, Vb, Fb, "pear")
    add_layer(ms, Vg, Fg, "tshirt")
    return ms


@pytest.mark.slow
def test_key_poses_become_layers():
    ms = meshset()
    # the weights stored by the Skin Weights Transfer filter are the ones used
    gst_filters.apply_filter(ms, "compute_skin_weights_transfer", body=0, garment=1, rig="pear")
    out = gst_filters.apply_filter(ms, NAME, body=0, garment=1, motion="lean", quality="fast")
    assert out["weights"] == "layer" and out["rig"] == "sample" and out["motion"] == "lean"
    assert ms.mesh_number() == 6
    assert [layer_label(ms, i) for i in range(2, 6)] == [
        "a_pose_body",
        "tshirt_a_pose",
        "leaning_body",
        "tshirt_leaning",
    ]
    assert out["key_pose_layers"] == {"a_pose": 3, "leaning": 5}
    lean = out["key_poses"]["leaning"]
    assert lean["penetration_max_m"] <= 1e-3 and lean["stretch_max"] <= 1.10 and lean["self_intersecting_faces"] == 0
    q = ms.mesh(5).vertex_scalar_array()
    assert q.max() == pytest.approx(lean["stretch_max"]) and q.min() >= 0.5
    # the A-pose layer is the garment as given; the leaning one moved forward
    assert np.array_equal(ms.mesh(3).vertex_matrix(), ms.mesh(1).vertex_matrix())
    assert ms.mesh(5).vertex_matrix()[:, 1].mean() < ms.mesh(1).vertex_matrix()[:, 1].mean() - 0.02


def test_bad_layers_and_motions_are_refused():
    ms = meshset()
    V, F = read_mesh(GARMENT)
    add_layer(ms, V, F, "not a body")
    with pytest.raises(BadMeshError, match="sample topology"):
        gst_filters.apply_filter(ms, NAME, body=2, garment=1, motion="lean")
    with pytest.raises(BadParameterError, match="unknown motion"):
        gst_filters.apply_filter(ms, NAME, body=0, garment=1, motion="moonwalk")
    assert ms.mesh_number() == 3
