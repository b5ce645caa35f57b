"""Skin-weight files and rig files (gst_filters/io/skin_weights.py)."""

import zipfile

import numpy as np
import pytest

from gst_filters.errors import BadFileError
from gst_filters.io.bodies import load_rig, save_npz_deterministic
from gst_filters.io.skin_weights import (
    load_body_rig,
    load_skin_weights,
    save_skin_weights,
    skin_weight_attributes,
    skin_weights_from_attributes,
    skin_weights_path,
)
from gst_filters.poses.weights import SkinWeights

LABELS = ["root", "spine", "arm"]


def weights(g=7, k=3, seed=0):
    rng = np.random.default_rng(seed)
    W = rng.random((g, k))
    W = -np.sort(-W / W.sum(axis=1, keepdims=True), axis=1)
    bones = rng.integers(0, len(LABELS), size=(g, k))
    return SkinWeights(bones=bones.astype(np.int64), weights=W, matched=rng.random(g) > 0.5, stats={"matched": 3})


def test_a_round_trip_gives_the_same_weights_and_the_same_bytes(tmp_path):
    sw = weights()
    a, b = tmp_path / "a_skin.npz", tmp_path / "b_skin.npz"
    save_skin_weights(a, sw, LABELS)
    save_skin_weights(b, sw, LABELS)
    assert a.read_bytes() == b.read_bytes()
    back = load_skin_weights(a, n_vertices=7, bone_labels=LABELS)
    assert np.array_equal(back.bones, sw.bones) and np.array_equal(back.weights, sw.weights)
    assert np.array_equal(back.matched, sw.matched) and back.stats == {"matched": 3}
    assert skin_weights_path(tmp_path / "dress.ply") == tmp_path / "dress_skin.npz"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporaries left


def test_an_existing_file_is_kept_unless_overwrite(tmp_path):
    p = tmp_path / "w.npz"
    save_skin_weights(p, weights(), LABELS)
    before = p.read_bytes()
    with pytest.raises(BadFileError):
        save_skin_weights(p, weights(seed=1), LABELS, overwrite=False)
    assert p.read_bytes() == before
    save_skin_weights(p, weights(seed=1), LABELS, overwrite=True)
    assert p.read_bytes() != before


def _tampered(tmp_path, **changes):
    p = tmp_path / "w.npz"
    save_skin_weights(p, weights(), LABELS)
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    for k in [k for k, v in changes.items() if v is None]:
        del arrays[k]
    q = tmp_path / "bad.npz"
    save_npz_deterministic(q, arrays)
    return q


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(format=np.asarray("other")), "format"),
        (dict(version=np.asarray(7)), "version"),
        (dict(weights=np.full((7, 3), 0.5)), "do not sum to 1"),
        (dict(weights=np.full((7, 3), np.nan)), "finite"),
        (dict(bones=np.full((7, 3), 5)), "bone indices"),
        (dict(matched=np.ones(6, dtype=bool)), "matched"),
        (dict(stats=None), "missing stats"),
        (dict(bones=np.zeros((7, 2), dtype=np.int64)), "one \\(g, k\\) shape"),
    ],
)
def test_a_malformed_file_is_refused(tmp_path, changes, message):
    with pytest.raises(BadFileError, match=message):
        load_skin_weights(_tampered(tmp_path, **changes))


def test_a_file_for_another_garment_or_rig_is_refused(tmp_path):
    p = tmp_path / "w.npz"
    save_skin_weights(p, weights(), LABELS)
    with pytest.raises(BadFileError, match="garment has 8"):
        load_skin_weights(p, n_vertices=8)
    with pytest.raises(BadFileError, match="first difference at bone 2"):
        load_skin_weights(p, bone_labels=["root", "spine", "leg"])
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(BadFileError, match="not a readable"):
        load_skin_weights(tmp_path / "junk.npz")
    with pytest.raises(BadFileError, match="not found"):
        load_skin_weights(tmp_path / "missing.npz")


def test_bad_weights_are_not_written(tmp_path):
    sw = weights()
    sw.weights = sw.weights * 2
    with pytest.raises(BadFileError, match="in \\[0, 1\\]"):
        save_skin_weights(tmp_path / "w.npz", sw, LABELS)
    assert not list(tmp_path.iterdir())


def test_attributes_round_trip():
    sw = weights()
    attrs = skin_weight_attributes(sw)
    assert sorted(attrs) == sorted(
        [f"skin_bone_{j}" for j in range(3)] + [f"skin_weight_{j}" for j in range(3)] + ["skin_matched"]
    )
    back = skin_weights_from_attributes({k: v.astype(np.float32) for k, v in attrs.items()}, "w.ply", n_bones=3)
    assert np.array_equal(back.bones, sw.bones) and np.array_equal(back.matched, sw.matched)
    assert np.abs(back.weights - sw.weights).max() < 1e-6
    with pytest.raises(BadFileError, match="no skin weights"):
        skin_weights_from_attributes({"quality": np.zeros(7)}, "w.ply")
    with pytest.raises(BadFileError, match="rig has 2 bones"):
        skin_weights_from_attributes(attrs, "w.ply", n_bones=2)


def test_a_rig_by_name_or_file(tmp_path):
    rig = load_body_rig("pear")
    assert rig["vertex_bone_indices"].shape == (13348, 9)
    p = tmp_path / "mine_rig.npz"
    save_npz_deterministic(p, load_rig("pear"))
    mine = load_body_rig(str(p))
    assert all(np.array_equal(mine[k], rig[k]) for k in rig)
    arrays = dict(rig)
    arrays["vertex_bone_indices"] = arrays["vertex_bone_indices"] + 200
    save_npz_deterministic(p, arrays)
    with pytest.raises(BadFileError, match="outside"):
        load_body_rig(p)
    del arrays["bone_poses"]
    save_npz_deterministic(p, arrays)
    with pytest.raises(BadFileError, match="missing bone_poses"):
        load_body_rig(p)
    with zipfile.ZipFile(tmp_path / "empty.npz", "w"):
        pass
    with pytest.raises(BadFileError, match="not a rig"):
        load_body_rig(tmp_path / "empty.npz")
