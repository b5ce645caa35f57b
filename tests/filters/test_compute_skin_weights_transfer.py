"""The filter compute_skin_weights_transfer: a garment layer takes the skin
weights of the body layer under it, as per-vertex attributes."""

import os

import numpy as np
import pymeshlab
import pytest

import gst_filters
from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.io.bodies import load_body, load_rig
from gst_filters.io.mesh import read_mesh, read_vertex_attributes, write_mesh
from gst_filters.io.skin_weights import load_skin_weights, skin_weights_from_attributes
from gst_filters.layers import add_layer, vertex_attribute_names
from gst_filters.poses.weights import transfer_skin_weights

CHECKOUT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

NAME = "compute_skin_weights_transfer"
# 2,377 vertices, on the standard body
GARMENT = os.path.join(CHECKOUT, "sample_projects/own_body/2_tshirt_semi_banana.ply")


@pytest.fixture(scope="module")
def meshes():
    Vb, Fb = load_body("banana")
    Vg, Fg = read_mesh(GARMENT)
    return Vb, Fb, Vg, Fg


def meshset(meshes):
    Vb, Fb, Vg, Fg = meshes
    ms = pymeshlab.MeshSet()
    add_layer(ms, Vb, Fb, "standard body")
    add_layer(ms, Vb, Fb, "target body")
    add_layer(ms, Vg, Fg, "tshirt")
    return ms


def layer_weights(ms, layer=2):
    m = ms.mesh(layer)
    attrs = {n: m.vertex_custom_scalar_attribute_array(n) for n in vertex_attribute_names(ms, layer)}
    return attrs, skin_weights_from_attributes(attrs, "layer")


def test_the_garment_layer_carries_the_weights_of_the_kernel(meshes, tmp_path):
    Vb, Fb, Vg, Fg = meshes
    ms = meshset(meshes)
    out = gst_filters.apply_filter(ms, NAME, weights_file=str(tmp_path / "tshirt_skin.npz"))
    rig = load_rig("banana")
    want = transfer_skin_weights(Vb, Fb, rig["vertex_bone_indices"], rig["vertex_bone_weights"], Vg, Fg)
    attrs, got = layer_weights(ms)
    assert np.array_equal(got.bones, want.bones) and np.abs(got.weights - want.weights).max() < 1e-12
    assert np.array_equal(got.matched, want.matched)
    q = ms.mesh(2).vertex_scalar_array()
    assert np.array_equal(q, want.weights.max(axis=1)) and np.array_equal(attrs["skin_dominant_weight"], q)
    assert out["matched_fraction"] == want.stats["matched_fraction"] and out["dominant_bones"]
    saved = load_skin_weights(tmp_path / "tshirt_skin.npz", n_vertices=len(Vg), bone_labels=rig["bone_labels"])
    assert np.array_equal(saved.bones, want.bones) and np.array_equal(saved.weights, want.weights)
    # the body layers are left as they were
    assert vertex_attribute_names(ms, 0) == [] and vertex_attribute_names(ms, 1) == []
    # a PLY of the layer keeps the weights
    write_mesh(tmp_path / "t.ply", Vg, Fg, quality=q, attributes=attrs)
    back = skin_weights_from_attributes(read_vertex_attributes(tmp_path / "t.ply"), "t.ply")
    assert np.array_equal(back.bones, want.bones) and np.abs(back.weights - want.weights).max() < 1e-12


def test_a_second_run_replaces_the_fields_in_place(meshes):
    ms = meshset(meshes)
    gst_filters.apply_filter(ms, NAME, max_angle=60.0)
    first, _ = layer_weights(ms)
    gst_filters.apply_filter(ms, NAME, quality="matched")
    second, sw = layer_weights(ms)
    assert sorted(first) == sorted(second) and ms.mesh_number() == 3
    assert np.array_equal(ms.mesh(2).vertex_scalar_array(), sw.matched.astype(float))
    assert not np.array_equal(first["skin_matched"], second["skin_matched"])  # 60 against 35 degrees


def test_a_body_of_another_topology_and_an_existing_file_are_refused(meshes, tmp_path):
    Vb, Fb, Vg, Fg = meshes
    ms = pymeshlab.MeshSet()
    add_layer(ms, Vg, Fg, "not a body")
    add_layer(ms, Vg, Fg, "garment")
    with pytest.raises(BadMeshError, match="rig's topology"):
        gst_filters.apply_filter(ms, NAME, body=0, garment=1)
    existing = tmp_path / "w.npz"
    existing.write_bytes(b"keep")
    with pytest.raises(BadParameterError, match="exists"):
        gst_filters.apply_filter(ms, NAME, body=0, garment=1, weights_file=str(existing))
    assert existing.read_bytes() == b"keep" and vertex_attribute_names(ms, 1) == []
