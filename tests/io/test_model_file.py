"""Model files that are not what they claim: each one BadModelError, one line, before any allocation."""

import io
import os
import struct
import zipfile

import numpy as np
import pytest

from gst_filters.dataset.synthetic import make_sample
from gst_filters.errors import BadModelError
from gst_filters.io.model_file import load_model, save_model
from gst_filters.transfer.learn import build_training_set, fit_model


@pytest.fixture(scope="module")
def arrays(tmp_path_factory):
    """The arrays of a small model's file."""
    smp = make_sample(3, n_styles=3, targets=("pear",), body_res=(12, 10), garment_res=(14, 8))
    Vs, F = smp.bodies["banana"]
    Vt, _ = smp.bodies["pear"]
    pairs = [(n, smp.styles[n]["banana"][0], smp.styles[n]["pear"][0], smp.styles[n]["banana"][1]) for n in smp.styles]
    path = tmp_path_factory.mktemp("model") / "m.npz"
    save_model(fit_model(build_training_set(Vs, Vt, F, pairs), components=1), path)
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _refused(path) -> str:
    with pytest.raises(BadModelError) as ei:
        load_model(path)
    assert "\n" not in str(ei.value)
    return str(ei.value).replace(str(path), "m.npz")


def _npy(a) -> bytes:
    b = io.BytesIO()
    np.save(b, a, allow_pickle=False)
    return b.getvalue()


def test_the_written_model_loads(arrays, tmp_path):
    np.savez_compressed(tmp_path / "m.npz", **arrays)
    assert load_model(tmp_path / "m.npz").mean.shape == arrays["mean"].shape


def test_an_npy_renamed_npz(arrays, tmp_path):
    np.save(tmp_path / "m.npy", arrays["mean"])
    os.replace(tmp_path / "m.npy", tmp_path / "m.npz")
    assert _refused(tmp_path / "m.npz") == "m.npz: not a readable model file (File is not a zip file)"


def test_a_zip_whose_directory_claims_huge_sizes(arrays, tmp_path):
    np.savez_compressed(tmp_path / "m.npz", **arrays)
    data = bytearray((tmp_path / "m.npz").read_bytes())
    entry = data.find(b"PK\x01\x02")  # the first central-directory entry: its uncompressed size at +24
    struct.pack_into("<I", data, entry + 24, 0xFFFFFFF0)
    (tmp_path / "m.npz").write_bytes(bytes(data))
    assert _refused(tmp_path / "m.npz") == "m.npz: not a model file (it unpacks to 4 GiB)"


def test_a_member_whose_npy_header_claims_32_tib(arrays, tmp_path):
    header = "{'descr': '<f4', 'fortran_order': False, 'shape': (8000000000000,), }"
    header += " " * (63 - (len(header) + 10) % 64) + "\n"
    mean = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + bytes(64)
    with zipfile.ZipFile(tmp_path / "m.npz", "w") as zf:
        for k, v in arrays.items():
            zf.writestr(f"{k}.npy", mean if k == "mean" else _npy(v))
    assert _refused(tmp_path / "m.npz") == (
        f"m.npz: not a model file (member mean.npy claims an array of 32000000000000 bytes in {len(mean)} bytes)"
    )


def test_members_that_are_not_arrays(arrays, tmp_path):
    with zipfile.ZipFile(tmp_path / "m.npz", "w") as zf:
        for k, v in arrays.items():
            zf.writestr(f"{k}.npy", b"plain text" if k == "mean" else _npy(v))
    assert _refused(tmp_path / "m.npz").startswith("m.npz: not a readable model file (the magic string is not correct")
    np.savez(tmp_path / "m.npz", **{**arrays, "style_names": np.array([{"a": 1}], dtype=object)})
    assert _refused(tmp_path / "m.npz") == "m.npz: not a model file (member style_names.npy holds Python objects)"


def _with(arrays, **changes):
    out = dict(arrays)
    out.update(changes)
    return out


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda a: {"mean": a["mean"][:-1]}, "array body_transform has shape"),
        (lambda a: {"component_triangles": a["component_triangles"][::-1]}, "component_triangles are not increasing"),
        (lambda a: {"component_triangles": a["component_triangles"][1:]}, "array components has shape"),
        (lambda a: {"component_triangles": a["component_triangles"] * 1.0}, "component_triangles is of type float64"),
        (lambda a: {"mean": a["mean"].astype(np.int32)}, "array mean is not finite floats"),
        (
            lambda a: {"mean": np.where(np.eye(*a["mean"].shape) > 0, np.nan, a["mean"])},
            "array mean is not finite floats",
        ),
        (lambda a: {"components": np.full_like(a["components"], np.inf)}, "array components is not finite floats"),
        (lambda a: {"components": np.array(["a"])}, "array components is not finite floats"),
        (lambda a: {"field_points": a["field_points"][:, :2]}, "array field_points has shape"),
        (lambda a: {"style_names": np.arange(len(a["style_names"]))}, "style_names is of type int64, expected strings"),
        (lambda a: {"fallback": a["fallback"] + 0.5}, "fallback is of type float64, expected booleans"),
        (lambda a: {"valid_count": a["valid_count"] * 1.0}, "valid_count is of type float64, expected integers"),
        (lambda a: {"ridge_alpha": np.zeros(3)}, "ridge_alpha has shape (3,), expected a single value"),
        (lambda a: {"body_standard_faces": np.zeros(3, np.int64)}, "body_standard_faces has shape (3,), expected a"),
        (lambda a: {"body_standard_faces": np.array("x")}, "body_standard_faces is of type <U1, expected an integer"),
        (lambda a: {"param_min_count": np.zeros(2)}, "param_min_count has shape (2,), expected a single value"),
        (lambda a: {"field_counts": a["field_counts"] + 1}, "field_counts do not give the"),
        (
            lambda a: {"tuning_loose": np.array(["a"]), "tuning_terms": np.array([["b"]])},
            "its tuning table is not numbers",
        ),
    ],
    ids=lambda x: x if isinstance(x, str) else None,
)
def test_arrays_of_the_wrong_shape_type_or_with_nan(arrays, tmp_path, change, message):
    np.savez_compressed(tmp_path / "m.npz", **_with(arrays, **change(arrays)))
    got = _refused(tmp_path / "m.npz")
    assert got.startswith(f"m.npz: {message}"), got


def test_the_same_model_gives_the_same_bytes_and_reads_back(arrays, tmp_path):
    model = load_model(_written(arrays, tmp_path / "old.npz"))  # (a file of np.savez_compressed)
    save_model(model, tmp_path / "a.npz")
    save_model(model, tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    with zipfile.ZipFile(tmp_path / "a.npz") as zf:
        kinds = {i.filename: i.compress_type for i in zf.infolist()}
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    assert kinds["field_points.npy"] == kinds["components.npy"] == zipfile.ZIP_STORED
    assert kinds["style_names.npy"] == zipfile.ZIP_DEFLATED
    with np.load(tmp_path / "a.npz") as z:
        assert sorted(z.files) == sorted(arrays)
        for k in arrays:
            np.testing.assert_array_equal(z[k], arrays[k])


def test_components_are_stored_over_the_covered_triangles(arrays, tmp_path):
    # the file holds the columns of the triangles where some component is
    # not 0; reading spreads them back to the whole body, the same array
    t = arrays["mean"].shape[0]
    tri = arrays["component_triangles"]
    assert 0 < tri.size < t and (np.diff(tri) > 0).all()
    model = load_model(_written(arrays, tmp_path / "m.npz"))
    C = np.asarray(model.components).reshape(-1, t, 9)
    assert np.flatnonzero((C != 0).any(axis=(0, 2))).tolist() == tri.tolist()
    np.testing.assert_array_equal(C[:, tri].reshape(C.shape[0], -1), arrays["components"])
    save_model(model, tmp_path / "back.npz")
    np.testing.assert_array_equal(load_model(tmp_path / "back.npz").components, model.components)


def _written(arrays, path):
    np.savez_compressed(path, **arrays)
    return path
