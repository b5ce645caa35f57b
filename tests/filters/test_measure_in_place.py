"""Filters that measure a layer in place replace their own fields: they run
again on a layer that already carries them (gst_filters/layers.py)."""

import numpy as np
import pymeshlab
import pytest
from conftest import sphere

import gst_filters
from gst_filters.errors import BadMeshError
from gst_filters.layers import add_layer, set_vertex_fields, vertex_attribute_names

# filter -> (parameters, the layers it writes in place)
IN_PLACE = {
    "compute_scalar_by_fold_curvature_per_vertex": (dict(mesh=2), [2]),
    "compute_scalar_by_body_signed_distance": (dict(mesh=2, body=1), [2]),
    "compute_scalar_by_garment_distance": (dict(mesh=2, reference=3), [2]),
    "compute_scalar_by_ease": (dict(mesh=2, body=0, reference=3), [2]),
    "compute_affine_transforms_per_face": (dict(mesh_a=2, mesh_b=3), [2]),
    "compute_garment_body_correspondence": (dict(body=0, garment=2), [0, 2]),
}


def meshset(extra=None):
    """Layers of the project convention: 0 and 1 bodies, 2 a garment, 3 the
    garment moved (same topology); ``extra``: layer -> attributes it carries."""
    extra = extra or {}
    Vb, Fb = sphere(0.2, 12)
    Vg, Fg = sphere(0.24, 10)
    rng = np.random.default_rng(3)
    layers = [
        (Vb, Fb, "standard body"),
        (Vb * [1.05, 1.1, 1.0], Fb, "target body"),
        (Vg, Fg, "garment"),
        (Vg * 1.03 + rng.normal(scale=0.002, size=Vg.shape), Fg, "garment_redraped"),
    ]
    ms = pymeshlab.MeshSet()
    for i, (V, F, label) in enumerate(layers):
        add_layer(ms, V, F, label, quality=V[:, 2], attributes=extra.get(i))
    return ms


def snapshot(ms):
    """Every layer's id, label, visibility, geometry, quality, colours and
    listed attributes (exact values)."""
    out = []
    for i in range(ms.mesh_number()):
        m = ms.mesh(i)
        attrs = {n: m.vertex_custom_scalar_attribute_array(n) for n in vertex_attribute_names(ms, i)}
        out.append(
            dict(
                id=m.id(),
                label=m.label(),
                visible=m.is_visible(),
                V=m.vertex_matrix(),
                F=m.face_matrix(),
                q=m.vertex_scalar_array(),
                C=m.vertex_color_matrix(),
                attrs=attrs,
            )
        )
    return out


def assert_same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.keys() == y.keys()
        for k in ("id", "label", "visible"):
            assert x[k] == y[k], k
        for k in ("V", "F", "q", "C"):
            np.testing.assert_array_equal(x[k], y[k], err_msg=k)
        assert list(x["attrs"]) == list(y["attrs"])
        for n in x["attrs"]:
            np.testing.assert_array_equal(x["attrs"][n], y["attrs"][n], err_msg=n)


@pytest.mark.parametrize("name", sorted(IN_PLACE))
def test_applied_twice_gives_the_same_values(name):
    params, _ = IN_PLACE[name]
    ms = meshset()
    first = gst_filters.apply_filter(ms, name, **params)
    once = snapshot(ms)
    second = gst_filters.apply_filter(ms, name, **params)
    assert second == first
    assert_same(snapshot(ms), once)


@pytest.mark.parametrize("name", sorted(IN_PLACE))
def test_a_field_the_layer_carries_is_replaced(name):
    """A layer that carries the filter's fields with other values (and an
    attribute of its own, and is hidden) ends up as on a fresh layer, its own
    attribute and everything else of the MeshSet kept."""
    params, written = IN_PLACE[name]
    fresh = meshset()
    before = {i: set(vertex_attribute_names(fresh, i)) for i in written}
    gst_filters.apply_filter(fresh, name, **params)
    want = snapshot(fresh)
    fields = {i: [n for n in vertex_attribute_names(fresh, i) if n not in before[i]] for i in written}
    assert all(fields.values())
    n_vertices = {i: fresh.mesh(i).vertex_number() for i in written}
    extra = {
        i: {"own": np.full(n_vertices[i], 0.5), **{f: np.full(n_vertices[i], -7.0) for f in fields[i]}} for i in written
    }
    ms = meshset(extra)
    ms.set_current_mesh(written[0])
    ms.set_current_mesh_visibility(False)
    gst_filters.apply_filter(ms, name, **params)
    got = snapshot(ms)
    for i in written:
        own = got[i]["attrs"].pop("own")
        np.testing.assert_array_equal(own, 0.5)
        # recorded in attaching order: the carried fields first
        got[i]["attrs"] = {n: got[i]["attrs"][n] for n in want[i]["attrs"]}
    assert got[written[0]]["visible"] is False
    got[written[0]]["visible"] = True
    assert_same(got, want)


@pytest.mark.parametrize(
    "name", ["compute_scalar_by_body_signed_distance", "compute_scalar_by_garment_distance", "compute_scalar_by_ease"]
)
def test_set_quality_off_keeps_quality_and_colours(name):
    params, (layer,) = IN_PLACE[name]
    on, off = meshset(), meshset()
    before = snapshot(off)[layer]
    assert gst_filters.apply_filter(off, name, set_quality=False, **params) == gst_filters.apply_filter(
        on, name, **params
    )
    a, b = snapshot(off)[layer], snapshot(on)[layer]
    np.testing.assert_array_equal(a["q"], before["q"])
    np.testing.assert_array_equal(a["C"], before["C"])
    assert list(a["attrs"]) == list(b["attrs"])
    for n in b["attrs"]:
        np.testing.assert_array_equal(a["attrs"][n], b["attrs"][n])
    main = next(iter(b["attrs"]))  # the main distance is the quality where asked
    np.testing.assert_array_equal(b["q"], b["attrs"][main])
    assert not np.array_equal(b["q"], before["q"])


def test_replacements_leave_nothing_listed_or_saved(tmp_path):
    from runner.mlp import save_project

    ms = meshset()
    for _ in range(3):
        gst_filters.apply_filter(ms, "compute_scalar_by_garment_distance", mesh=2, reference=3)
    assert vertex_attribute_names(ms, 2) == ["vertex_distance", "surface_distance"]
    save_project(ms, tmp_path / "p.mlp")
    header = (tmp_path / "02_garment.ply").read_bytes().split(b"end_header")[0].decode()
    assert "scratch" not in header
    assert "property double vertex_distance" in header and "property double surface_distance" in header


class _Refusing:
    """A MeshSet whose per-vertex expression filter fails as pymeshlab's do."""

    def __init__(self, ms):
        self._ms = ms

    def __getattr__(self, name):
        return getattr(self._ms, name)

    def compute_scalar_by_function_per_vertex(self, **kw):
        raise pymeshlab.PyMeshLabException("Failed to apply filter: compute_scalar_by_function_per_vertex\nDetails: x")


def test_a_refusal_of_pymeshlab_is_one_line_naming_our_filter():
    ms = _Refusing(meshset())
    with pytest.raises(BadMeshError) as exc:
        set_vertex_fields(ms, 2, np.zeros(ms.mesh(2).vertex_number()), "field", filter_name="my_filter")
    assert str(exc.value) == (
        "filter 'my_filter': layer 2 ('garment'): cannot store per-vertex field 'field': "
        "Failed to apply filter: compute_scalar_by_function_per_vertex Details: x"
    )


def test_a_layer_with_an_attribute_expressions_cannot_name_is_refused():
    """MeshLab's expression filters fail on such a layer (and leave
    pymeshlab's memory corrupt): refused before any is run, layer untouched."""
    ms = meshset({2: {"a-b": np.ones(sphere(0.24, 10)[0].shape[0])}})
    before = snapshot(ms)
    name = "compute_scalar_by_fold_curvature_per_vertex"
    with pytest.raises(BadMeshError) as exc:
        gst_filters.apply_filter(ms, name, mesh=2)
    assert str(exc.value) == (
        f"filter '{name}': layer 2 ('garment') has the attribute 'a-b', a name MeshLab's expressions "
        "do not accept (letters, digits, underscore), so no field can be stored on it"
    )
    assert_same(snapshot(ms), before)
    with pytest.raises(ValueError, match="field names must be letters, digits and underscores"):
        set_vertex_fields(ms, 1, np.zeros(ms.mesh(1).vertex_number()), "not a name", filter_name=name)


@pytest.fixture(scope="module")
def transferred(tmp_path_factory):
    """A MeshSet after a transfer: layers 0-3 as in a project, 4 the
    transferred garment (which carries body_signed_distance)."""
    from gst_filters.dataset.synthetic import make_sample
    from gst_filters.io.model_file import save_model
    from gst_filters.transfer.learn import learn_deformation_model

    smp = make_sample(5, n_styles=3, targets=("pear",), body_res=(16, 12), garment_res=(20, 10))
    names = sorted(smp.styles)
    Vs, F = smp.bodies["banana"]
    Vt, _ = smp.bodies["pear"]
    pairs = [(n, smp.styles[n]["banana"][0], smp.styles[n]["pear"][0], smp.styles[n]["banana"][1]) for n in names[1:]]
    model = tmp_path_factory.mktemp("model") / "m.npz"
    save_model(learn_deformation_model(Vs, Vt, F, pairs), model)
    (Vg, Fg), (Vr, _) = smp.styles[names[0]]["banana"], smp.styles[names[0]]["pear"]
    ms = pymeshlab.MeshSet()
    for V, FF, label in ((Vs, F, "banana"), (Vt, F, "pear"), (Vg, Fg, "garment"), (Vr, Fg, "garment_redraped")):
        add_layer(ms, V, FF, label)
    out = gst_filters.apply_filter(ms, "apply_garment_style_transfer", model_file=str(model))
    assert out["layer"] == 4
    return ms


MEASURE_TRANSFERRED = [
    ("compute_scalar_by_fold_curvature_per_vertex", dict(mesh=4)),
    ("compute_scalar_by_body_signed_distance", dict(mesh=4, body=1)),
    ("compute_scalar_by_garment_distance", dict(mesh=4, reference=3)),
    ("compute_scalar_by_ease", dict(mesh=4, body=1, reference=3)),
    ("compute_affine_transforms_per_face", dict(mesh_a=4, mesh_b=3)),
    ("compute_garment_body_correspondence", dict(body=1, garment=4)),
]


@pytest.mark.slow
def test_the_transferred_layer_can_be_measured(transferred, tmp_path):
    """Every in-place filter runs on the transfer's output layer, twice, and
    again on the project a run writes (its fields loaded back from the PLY)."""
    from runner.mlp import load_project, save_project

    ms = transferred
    m = ms.mesh(4)
    sd = m.vertex_custom_scalar_attribute_array("body_signed_distance")
    r = m.vertex_custom_scalar_attribute_array("fold_curvature")
    out = gst_filters.apply_filter(ms, "compute_scalar_by_body_signed_distance", mesh=4, body=1, set_quality=False)
    # the filter measures what the transfer stored
    np.testing.assert_allclose(m.vertex_custom_scalar_attribute_array("body_signed_distance"), sd, atol=1e-12)
    np.testing.assert_array_equal(m.vertex_scalar_array(), r)
    assert out["vertex_count"] == len(sd)
    for name, params in MEASURE_TRANSFERRED:
        first = gst_filters.apply_filter(ms, name, **params)
        once = snapshot(ms)
        assert gst_filters.apply_filter(ms, name, **params) == first, name
        assert_same(snapshot(ms), once)
    save_project(ms, tmp_path / "p.mlp")
    ms2, _ = load_project(tmp_path / "p.mlp")
    for name, params in MEASURE_TRANSFERRED:
        assert gst_filters.apply_filter(ms2, name, **params) == gst_filters.apply_filter(ms, name, **params), name


def test_a_script_reruns_on_its_own_output_project(tmp_path):
    """``gst run`` of the measuring filters, then again on the project it wrote."""
    import json

    from click.testing import CliRunner

    from gst_filters.registry import get_filter
    from runner.cli import main
    from runner.mlp import save_project
    from runner.mlx import FilterScript, filter_to_mlx, write_script

    (tmp_path / "in").mkdir()
    save_project(meshset(), tmp_path / "in" / "p.mlp")
    steps = [filter_to_mlx(get_filter(n), p) for n, (p, _) in sorted(IN_PLACE.items())]
    write_script(FilterScript(path="s.mlx", filters=steps), tmp_path / "s.mlx")
    results = []
    for project, out in ((tmp_path / "in" / "p.mlp", "out1"), (tmp_path / "out1" / "project.mlp", "out2")):
        args = ["run", str(tmp_path / "s.mlx"), "--project", str(project), "-o", str(tmp_path / out), "--quiet"]
        r = CliRunner().invoke(main, args)
        assert r.exit_code == 0, r.output
        results.append(json.loads((tmp_path / out / "results.json").read_text())["filters"])
    assert [f["result"] for f in results[1]] == [f["result"] for f in results[0]]
    assert (tmp_path / "out1" / "02_garment.ply").read_bytes() == (tmp_path / "out2" / "02_garment.ply").read_bytes()
