"""Skin weights carried from a body to a garment (gst_filters/poses/weights.py):
synthetic meshes for the method's properties, a T-shirt and a dress of the
sample dataset on the pear body for the real thing."""

import os

import numpy as np
import pytest
from conftest import sphere
from scipy.spatial.transform import Rotation

from gst_filters.errors import BadMeshError, BadParameterError
from gst_filters.poses.skinning import skin
from gst_filters.poses.weights import (
    closest_point_weights,
    cotangent_laplacian,
    dense_weights,
    sparse_top_k,
    transfer_skin_weights,
)

CHECKOUT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# ---------------------------------------------------------------- synthetic


def revolved(profile_z, profile_r, n_around=48):
    """An open tube: the profile (z, r) revolved about the z axis."""
    a = 2 * np.pi * np.arange(n_around) / n_around
    V = np.concatenate(
        [np.stack([r * np.cos(a), r * np.sin(a), np.full(n_around, z)], 1) for z, r in zip(profile_z, profile_r)]
    )
    idx = np.arange(len(profile_z) * n_around).reshape(len(profile_z), n_around)
    nxt = np.roll(idx, -1, axis=1)
    F = np.concatenate(
        [
            np.stack([idx[:-1], nxt[:-1], nxt[1:]], -1).reshape(-1, 3),
            np.stack([idx[:-1], nxt[1:], idx[1:]], -1).reshape(-1, 3),
        ]
    )
    return V, F


def two_bone_body():
    """A sphere of radius 0.2 with bone 1 weighted up its top half (a smooth
    ramp in z) and bone 0 below; 9 slots a vertex like the sample rigs."""
    V, F = sphere(0.2, 24)
    w1 = np.clip((V[:, 2] + 0.1) / 0.2, 0.0, 1.0)
    bones = np.zeros((len(V), 9), dtype=np.int64)
    weights = np.zeros((len(V), 9))
    bones[:, 0], bones[:, 1] = 0, 1
    weights[:, 0], weights[:, 1] = 1.0 - w1, w1
    return V, F, bones, weights


def skirt():
    """A tube hugging the sphere above z = 0 (1 cm off) and flaring out below
    to 0.35 m at z = -0.15 (far from the sphere: no match)."""
    z = np.linspace(0.15, -0.15, 31)
    top = np.sqrt(np.maximum(0.2**2 - z**2, 0.0)) + 0.01
    r = np.where(z >= 0, top, top[15] + (0.35 - top[15]) * (-z / 0.15))
    return revolved(z, r)


@pytest.fixture(scope="module")
def synthetic():
    Vb, Fb, bones, weights = two_bone_body()
    Vg, Fg = skirt()
    return Vb, Fb, bones, weights, Vg, Fg, transfer_skin_weights(Vb, Fb, bones, weights, Vg, Fg)


def test_rows_are_weights_and_the_result_is_deterministic(synthetic):
    Vb, Fb, bones, weights, Vg, Fg, sw = synthetic
    assert sw.bones.shape == sw.weights.shape == (len(Vg), 9)
    assert sw.bones.dtype == np.int64 and sw.weights.dtype == np.float64 and sw.matched.dtype == bool
    assert np.allclose(sw.weights.sum(axis=1), 1.0, atol=1e-12)
    assert sw.weights.min() >= 0.0 and sw.weights.max() <= 1.0
    assert np.all(np.diff(sw.weights, axis=1) <= 0)  # largest first
    again = transfer_skin_weights(Vb, Fb, bones, weights, Vg, Fg)
    assert again.bones.tobytes() == sw.bones.tobytes() and again.weights.tobytes() == sw.weights.tobytes()
    assert again.stats == sw.stats


def test_the_hugging_part_matches_and_the_flare_is_inpainted(synthetic):
    Vb, Fb, bones, weights, Vg, Fg, sw = synthetic
    up, low = Vg[:, 2] > 0.02, Vg[:, 2] < -0.08
    assert sw.matched[up].all() and not sw.matched[low].any()
    assert sw.stats["inpainted"] == int((~sw.matched).sum()) and sw.stats["closest_filled"] == 0
    # a matched vertex carries the body's weights at its closest point
    W_close, _, dist, _ = closest_point_weights(Vb, Fb, dense_weights(bones, weights, 2), Vg)
    W = dense_weights(sw.bones, sw.weights, 2)
    assert np.abs(W[sw.matched] - W_close[sw.matched]).max() < 1e-9
    assert dist[up].max() < 0.012


def test_the_inpainted_weights_are_harmonic_and_smoother_than_the_closest_points(synthetic):
    Vb, Fb, bones, weights, Vg, Fg, sw = synthetic
    W_close, _, _, _ = closest_point_weights(Vb, Fb, dense_weights(bones, weights, 2), Vg)
    W = dense_weights(sw.bones, sw.weights, 2)
    L = cotangent_laplacian(Vg, Fg)
    free = ~sw.matched
    # the Dirichlet energy's gradient vanishes at the free vertices
    assert np.abs((L @ W)[free]).max() < 1e-8 * np.abs(L.diagonal()).max()
    # the least energy of all weights that agree on the matched vertices (the closest points' among them)
    energy = np.trace(W.T @ (L @ W))
    assert energy < np.trace(W_close.T @ (L @ W_close)) - 1e-6
    # a free hem: the flare carries the weights of the band above it, ring by ring nearly constant
    ring = W[:, 1].reshape(31, 48)
    assert np.ptp(ring[20:], axis=1).max() < 1e-6
    assert np.abs(ring[-1] - ring[16]).max() < 0.05


def test_either_orientation_of_the_garment_gives_the_same_weights(synthetic):
    Vb, Fb, bones, weights, Vg, Fg, sw = synthetic
    flipped = transfer_skin_weights(Vb, Fb, bones, weights, Vg, Fg[:, ::-1])
    assert np.array_equal(flipped.matched, sw.matched)
    assert np.allclose(flipped.weights, sw.weights, atol=1e-12) and np.array_equal(flipped.bones, sw.bones)


def test_a_component_without_a_match_takes_the_closest_points(synthetic):
    Vb, Fb, bones, weights, Vg, Fg, _ = synthetic
    Vf, Ff = sphere(0.03, 6)
    Vf = Vf + [0.0, 0.0, 0.45]  # a separate piece 25 cm above the body
    V = np.concatenate([Vg, Vf])
    F = np.concatenate([Fg, Ff + len(Vg)])
    sw = transfer_skin_weights(Vb, Fb, bones, weights, V, F)
    piece = np.arange(len(Vg), len(V))
    assert sw.stats["components"] == 2 and sw.stats["closest_filled"] == len(Vf)
    assert not sw.matched[piece].any()
    W_close, _, _, _ = closest_point_weights(Vb, Fb, dense_weights(bones, weights, 2), V)
    assert np.allclose(dense_weights(sw.bones, sw.weights, 2)[piece], W_close[piece], atol=1e-12)


def test_identity_transforms_give_the_garment_back(synthetic):
    *_, Vg, Fg, sw = synthetic
    T = np.tile(np.eye(4), (2, 1, 1))
    for method in ("dqs", "lbs"):
        assert np.abs(skin(Vg, sw.bones, sw.weights, T, method) - Vg).max() < 1e-12


def test_a_jump_between_two_body_parts_is_blended_over_a_band():
    # two "thighs" side by side, one bone each, and a sheet in front of both:
    # the closest point jumps from one to the other at x = 0
    Va, Fa = sphere(0.1, 16)
    Vb_ = np.concatenate([Va + [-0.105, 0, 0], Va + [0.105, 0, 0]])
    Fb_ = np.concatenate([Fa, Fa + len(Va)])
    bones = np.zeros((len(Vb_), 2), dtype=np.int64)
    bones[len(Va) :, 0] = 1
    weights = np.zeros((len(Vb_), 2))
    weights[:, 0] = 1.0
    xs, zs = np.linspace(-0.2, 0.2, 81), np.linspace(-0.05, 0.05, 11)
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    Vg = np.stack([X.ravel(), np.full(X.size, -0.105), Z.ravel()], axis=1)
    idx = np.arange(X.size).reshape(X.shape)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    Fg = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])

    def steepest(sw):
        w = dense_weights(sw.bones, sw.weights, 2)[:, 1].reshape(X.shape)
        return np.abs(np.diff(w, axis=0)).max()

    plain = transfer_skin_weights(Vb_, Fb_, bones, weights, Vg, Fg, max_angle_deg=90, jump_ratio=np.inf)
    banded = transfer_skin_weights(Vb_, Fb_, bones, weights, Vg, Fg, max_angle_deg=90, blend_radius=0.05)
    assert steepest(plain) > 0.9  # left leg to right leg in one edge
    assert banded.stats["jump_edges"] > 0 and banded.stats["refused_at_jumps"] > 0
    # a blend over about 2 x 5 cm: 5 mm a step, about 0.05 a step
    assert steepest(banded) < 0.1
    assert not banded.matched[np.abs(Vg[:, 0]) < 0.03].any()


def test_bad_inputs_are_refused(synthetic):
    Vb, Fb, bones, weights, Vg, Fg, _ = synthetic
    with pytest.raises(BadMeshError, match="body has"):
        transfer_skin_weights(Vb, Fb, bones[:-1], weights[:-1], Vg, Fg)
    with pytest.raises(BadMeshError, match="weights must be finite"):
        transfer_skin_weights(Vb, Fb, bones, -weights, Vg, Fg)
    with pytest.raises(BadParameterError, match="k "):
        transfer_skin_weights(Vb, Fb, bones, weights, Vg, Fg, k=0)
    with pytest.raises(BadParameterError, match="max_angle_deg"):
        transfer_skin_weights(Vb, Fb, bones, weights, Vg, Fg, max_angle_deg=120)
    with pytest.raises(BadParameterError, match="jump_ratio"):
        transfer_skin_weights(Vb, Fb, bones, weights, Vg, Fg, jump_ratio=0.5)
    with pytest.raises(BadMeshError, match="garment"):
        transfer_skin_weights(Vb, Fb, bones, weights, Vg, Fg + len(Vg))


def test_sparse_top_k_keeps_the_largest_with_ties_to_the_lower_bone():
    W = np.array([[0.1, 0.4, 0.4, 0.1], [0.0, 0.0, 1.0, 0.0]])
    b, w = sparse_top_k(W, 2)
    assert b.tolist() == [[1, 2], [2, 0]] and w.tolist() == [[0.4, 0.4], [1.0, 0.0]]
    b, w = sparse_top_k(W, 6)  # more slots than bones: padded with bone 0, weight 0
    assert b.shape == (2, 6) and w[:, 4:].max() == 0.0 and b[:, 4:].max() == 0


# ---------------------------------------------------------------- sample data


@pytest.fixture(scope="module")
def pear():
    from gst_filters.io.bodies import load_body, load_rig
    from gst_filters.poses.kinematics import Rig

    Vb, Fb = load_body("pear")
    arrays = load_rig("pear")
    return Vb, Fb, arrays, Rig.from_arrays(arrays)


def garment(style):
    from gst_filters.io.mesh import read_mesh

    return read_mesh(os.path.join(CHECKOUT, f"sample_projects/dataset/garments/{style}/pear.ply"))


def posed(rig, rotations):
    from gst_filters.poses.kinematics import bone_rotations, skinning_transforms

    R = {name: Rotation.from_euler(axis, deg, degrees=True).as_matrix() for name, (axis, deg) in rotations.items()}
    return skinning_transforms(rig, bone_rotations(rig, R))


def edge_stretch(F, V0, V1):
    e = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)
    return float(
        (np.linalg.norm(V1[e[:, 0]] - V1[e[:, 1]], axis=1) / np.linalg.norm(V0[e[:, 0]] - V0[e[:, 1]], axis=1)).max()
    )


def test_a_tshirt_on_the_pear_body(pear):
    Vb, Fb, arrays, rig = pear
    Vg, Fg = garment("tshirt_semi")
    sw = transfer_skin_weights(Vb, Fb, arrays["vertex_bone_indices"], arrays["vertex_bone_weights"], Vg, Fg)
    assert 0.45 < sw.stats["matched_fraction"] < 0.8  # measured 0.56 (0.81 before the armpit bands)
    assert np.allclose(sw.weights.sum(axis=1), 1.0)
    # near the body the garment carries the body's weights (up to the top 9 of 3 x 9)
    Wb = dense_weights(arrays["vertex_bone_indices"], arrays["vertex_bone_weights"], rig.n_bones)
    W_close, P, dist, _ = closest_point_weights(Vb, Fb, Wb, Vg)
    W = dense_weights(sw.bones, sw.weights, rig.n_bones)
    near = sw.matched & (dist < 0.005)
    assert near.sum() > 500
    assert np.abs(W[near] - W_close[near]).sum(axis=1).max() < 0.05
    # identity transforms give it back
    assert np.abs(skin(Vg, sw.bones, sw.weights, np.tile(np.eye(4), (rig.n_bones, 1, 1))) - Vg).max() < 1e-12
    # a raised left arm takes the left sleeve with it, as far as the arm's skin under it
    T = posed(rig, {"upperarm01.L": ("y", -70)})
    sleeve = Vg[:, 0] > 0.25
    moved = np.linalg.norm(skin(Vg, sw.bones, sw.weights, T) - Vg, axis=1)[sleeve]
    bb, ww = sparse_top_k(W_close[sleeve], 9)
    skin_moved = np.linalg.norm(skin(P[sleeve], bb, ww / ww.sum(axis=1, keepdims=True), T) - P[sleeve], axis=1)
    assert moved.mean() > 0.15 and abs(moved.mean() - skin_moved.mean()) < 0.02
    assert np.linalg.norm(skin(Vg, sw.bones, sw.weights, T) - Vg, axis=1)[Vg[:, 0] < -0.2].max() < 1e-9


def test_a_dress_does_not_tear_when_a_thigh_lifts(pear):
    Vb, Fb, arrays, rig = pear
    Vg, Fg = garment("dress_shift")
    args = (Vb, Fb, arrays["vertex_bone_indices"], arrays["vertex_bone_weights"], Vg, Fg)
    sw = transfer_skin_weights(*args)
    plain = transfer_skin_weights(*args, max_distance=np.inf, max_angle_deg=90, jump_ratio=np.inf)
    assert 0.35 < sw.stats["matched_fraction"] < 0.7 and plain.stats["matched_fraction"] == 1.0
    T = posed(rig, {"upperleg01.L": ("x", -40)})
    ours = edge_stretch(Fg, Vg, skin(Vg, sw.bones, sw.weights, T))
    closest = edge_stretch(Fg, Vg, skin(Vg, plain.bones, plain.weights, T))
    body = edge_stretch(Fb, Vb, skin(Vb, arrays["vertex_bone_indices"], arrays["vertex_bone_weights"], T))
    # measured: 1.9 against 32 (plain closest point) and the body's own 2.7
    assert ours < body and ours < 0.1 * closest
