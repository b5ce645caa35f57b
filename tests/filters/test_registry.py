"""Meta-tests over the filter registry."""

import os

import pymeshlab
import pytest

import gst_filters
from gst_filters.errors import BadParameterError, UnknownFilterError
from gst_filters.registry import CATEGORY, all_filters, validate_params

FILTERS = all_filters()


def test_registry_not_empty():
    assert len(FILTERS) >= 2


@pytest.mark.parametrize("desc", FILTERS, ids=lambda d: d.name)
def test_descriptor_complete(desc):
    assert desc.description.strip()
    assert desc.display_name.startswith(CATEGORY + ": ")
    assert desc.name.split("_")[0] in {"compute", "apply", "generate", "meshing", "get", "set"}
    for p in desc.params:
        assert p.description.strip(), p.name
        assert p.mlx_name[0].isupper() and "_" not in p.mlx_name, p.mlx_name
        assert p.name == p.name.lower()
    validate_params(desc, {})  # every default validates


@pytest.mark.parametrize("desc", FILTERS, ids=lambda d: d.name)
def test_every_filter_has_a_test_module(desc):
    mod = desc.module.rsplit(".", 1)[-1]
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    tests = " ".join(open(os.path.join(d, f)).read() for d, _, fs in os.walk(here) for f in fs if f.endswith(".py"))
    assert desc.name in tests, f"no test mentions filter {desc.name}"
    assert mod


def test_unknown_filter():
    with pytest.raises(UnknownFilterError, match="unknown filter 'nope'; valid: "):
        gst_filters.apply_filter(pymeshlab.MeshSet(), "nope")


def test_unknown_and_wrong_case_parameter():
    ms = pymeshlab.MeshSet()
    with pytest.raises(BadParameterError, match="has no parameter 'bogus'"):
        gst_filters.apply_filter(ms, "compute_scalar_by_fold_curvature_per_vertex", bogus=1)
    with pytest.raises(BadParameterError, match="did you mean 'mesh'"):
        gst_filters.apply_filter(ms, "compute_scalar_by_fold_curvature_per_vertex", Mesh=1)


def test_ill_typed_and_missing_layer():
    ms = pymeshlab.MeshSet()
    with pytest.raises(BadParameterError, match="expects a mesh layer index"):
        gst_filters.apply_filter(ms, "compute_scalar_by_fold_curvature_per_vertex", mesh="x")
    with pytest.raises(BadParameterError, match="has no layers"):
        gst_filters.apply_filter(ms, "compute_scalar_by_fold_curvature_per_vertex", mesh=0)


def test_filter_list_and_parameter_values(capsys):
    names = gst_filters.filter_list()
    assert names == sorted(names)
    gst_filters.print_filter_parameter_list(names[0])
    assert names[0] in capsys.readouterr().out
    vals = gst_filters.filter_parameter_values(names[0])
    assert set(vals) == {p.name for p in FILTERS[0].params}
