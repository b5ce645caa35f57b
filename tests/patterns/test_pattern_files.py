"""Pattern spec files (gst_filters.io.pattern_files): reading, writing, the
library sized for the sample bodies, and what a user may name as a pattern."""

import json

import pytest

from gst_filters.errors import BadFileError, BadParameterError
from gst_filters.io.pattern_files import (
    load_pattern,
    resolve_pattern,
    sample_pattern,
    sample_sizing,
    save_pattern,
)
from gst_filters.patterns import library_pattern, pattern_to_dict


@pytest.fixture(scope="module", autouse=True)
def sample_frames_once():
    """The sample bodies' frames (cached for the process) computed before
    the tests, so that no test's time holds them."""
    sample_sizing()


def test_load_pattern_bad_json(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(BadParameterError, match=r"^.*bad.json: not valid JSON"):
        load_pattern(p)


def test_load_pattern_missing_file(tmp_path):
    with pytest.raises(BadFileError, match=r"nope.json: no such file$"):
        load_pattern(tmp_path / "nope.json")


def test_save_and_load_round_trip(tmp_path):
    p = sample_pattern("tshirt_fitted")
    out = tmp_path / "tee.json"
    save_pattern(p, out)
    text = out.read_text()
    # keys sorted, one-space indent, a final newline
    assert text == json.dumps(pattern_to_dict(p), indent=1, sort_keys=True) + "\n"
    assert pattern_to_dict(load_pattern(out)) == pattern_to_dict(p)
    assert load_pattern(out).parameters["style"] == "tshirt_fitted"
    # an existing file is kept unless asked; the message names no flag
    with pytest.raises(BadFileError) as exc:
        save_pattern(sample_pattern("tshirt_classic"), out)
    assert str(exc.value) == f"{out}: exists; refusing to overwrite"
    assert out.read_text() == text
    save_pattern(sample_pattern("tshirt_classic"), out, overwrite=True)
    assert load_pattern(out).name == "tshirt_classic"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["tee.json"]  # no temporary left


def test_sample_pattern_is_the_library_on_the_sample_sizing():
    a = sample_pattern("gown_ball")
    b = library_pattern("gown_ball", sample_sizing())
    assert pattern_to_dict(a) == pattern_to_dict(b)
    assert sample_sizing() is not sample_sizing()  # a new dict each call
    assert sorted(sample_sizing()["landmarks_v"]) == ["apple", "banana", "pear"]


def test_resolve_pattern(tmp_path):
    assert resolve_pattern("jumpsuit_capri").name == "jumpsuit_capri"
    out = tmp_path / "capri.json"
    save_pattern(sample_pattern("jumpsuit_capri"), out)
    assert pattern_to_dict(resolve_pattern(out)) == pattern_to_dict(sample_pattern("jumpsuit_capri"))
    with pytest.raises(BadParameterError, match=r"^unknown style 'toga': not a library style \(dress_aline, "):
        resolve_pattern("toga")
    with pytest.raises(BadFileError, match="no such file"):
        resolve_pattern(tmp_path / "missing.json")
