"""runner.mlx: the .mlx reader/writer, Rich types, errors, and binding of
our filters (meta-test over the registry) and of pymeshlab built-ins."""

import os
import shutil

import numpy as np
import pymeshlab
import pytest

from gst_filters.errors import BadScriptError, UnknownFilterError
from gst_filters.registry import (
    Absolute,
    BoolParam,
    ColorParam,
    EnumParam,
    FloatParam,
    IntParam,
    MeshParam,
    OpenFileParam,
    Percentage,
    PercentParam,
    SaveFileParam,
    StringParam,
    all_filters,
    validate_params,
)
from runner.builtins import builtin_params, find_builtin
from runner.engine import bind_script
from runner.mlx import (
    RICH_TYPES,
    AbsPerc,
    DynamicFloat,
    EnumValue,
    FilterScript,
    ScriptFilter,
    ScriptParam,
    filter_to_mlx,
    mlx_to_params,
    param_to_mlx,
    parse_script,
    read_script,
    script_text,
    write_script,
)

ALL_TYPES = """<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="Everything">
  <Param type="RichBool" value="true" name="B" description="d" tooltip="t"/>
  <Param value="-3" name="I" type="RichInt"/>
  <Param name="F" type="RichFloat" value="0.125"/>
  <Param name="S" type="RichString" value="a &amp; b"/>
  <Param enum_val1="Y" name="E" enum_cardinality="3" type="RichEnum" value="1" enum_val0="X" enum_val2="Z"/>
  <Param max="3.4641" min="0" name="A" type="RichAbsPerc" value="0.103923"/>
  <Param name="D" type="RichDynamicFloat" value="0.5" min="0" max="1"/>
  <Param name="C" type="RichColor" r="1" g="2" b="3" a="255"/>
  <Param name="M" type="RichMatrix44f" val0="1" val1="2" val2="3" val3="4" val4="5" val5="6" val6="7" val7="8" val8="9" val9="10" val10="11" val11="12" val12="0" val13="0" val14="0" val15="1"/>
  <Param name="P" type="RichPosition" x="1" y="2.5" z="-3"/>
  <Param name="Dir" type="RichDirection" x="0" y="0" z="1"/>
  <Param name="P3" type="RichPoint3f" x="4" y="5" z="6"/>
  <Param name="L" type="RichMesh" value="2"/>
  <Param name="In" type="RichOpenFile" value="in.obj"/>
  <Param name="Out" type="RichSaveFile" value="out.ply"/>
 </filter>
 <filter name="Empty"/>
</FilterScript>
"""  # noqa: E501

EXPECTED = {
    "B": True,
    "I": -3,
    "F": 0.125,
    "S": "a & b",
    "E": EnumValue(1, ("X", "Y", "Z")),
    "A": AbsPerc(0.103923, 0.0, 3.4641),
    "D": DynamicFloat(0.5, 0.0, 1.0),
    "C": (1, 2, 3, 255),
    "M": tuple(float(x) for x in [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 0, 0, 0, 1]),
    "P": (1.0, 2.5, -3.0),
    "Dir": (0.0, 0.0, 1.0),
    "P3": (4.0, 5.0, 6.0),
    "L": 2,
    "In": "in.obj",
    "Out": "out.ply",
}


def test_every_rich_type_is_read():
    s = parse_script(ALL_TYPES, "all.mlx")
    assert [f.name for f in s.filters] == ["Everything", "Empty"]
    f = s.filters[0]
    assert {p.rich_type for p in f.params} == set(RICH_TYPES)
    assert {p.name: p.value for p in f.params} == EXPECTED
    assert f.line == 3 and f.params[0].line == 4 and f.params[-1].line == 18
    assert f.params[0].extra == {"description": "d", "tooltip": "t"}
    assert s.filters[1].params == [] and s.filters[1].line == 20
    assert f.param("E").value.name == "Y"
    assert f.param("A").value.percentage == pytest.approx(3.0, rel=1e-5)


def test_round_trip_text_and_values(tmp_path):
    s = parse_script(ALL_TYPES, "all.mlx")
    path = tmp_path / "rt.mlx"
    write_script(s, path)
    s2 = read_script(path)
    assert [(p.name, p.rich_type, p.value, p.extra) for p in s2.filters[0].params] == [
        (p.name, p.rich_type, p.value, p.extra) for p in s.filters[0].params
    ]
    assert script_text(s2) == path.read_text()  # deterministic writer: fixed point
    # pymeshlab reads what we write
    ms = pymeshlab.MeshSet()
    one = FilterScript(
        [
            ScriptFilter(
                "Discrete Curvatures",
                [
                    ScriptParam(
                        "CurvatureType",
                        "RichEnum",
                        EnumValue(1, ("Mean Curvature", "Gaussian Curvature", "RMS Curvature", "ABS Curvature")),
                    )
                ],
            )
        ]
    )
    write_script(one, tmp_path / "pm.mlx")
    ms.create_sphere(subdiv=2)  # (a filter applied after load_filter_script joins the script)
    ms.load_filter_script(str(tmp_path / "pm.mlx"))
    ms.apply_filter_script()
    ref = pymeshlab.MeshSet()
    ref.create_sphere(subdiv=2)
    ref.compute_scalar_by_discrete_curvature_per_vertex(curvaturetype="Gaussian Curvature")
    assert np.array_equal(ms.current_mesh().vertex_scalar_array(), ref.current_mesh().vertex_scalar_array())


def test_write_refuses_existing_file(tmp_path):
    p = tmp_path / "x.mlx"
    p.write_text("keep")
    with pytest.raises(Exception, match="exists; refusing to overwrite"):
        write_script(FilterScript([]), p)
    assert p.read_text() == "keep"
    write_script(FilterScript([]), p, overwrite=True)
    assert read_script(p).filters == []


def _err(text):
    with pytest.raises(BadScriptError) as ei:
        parse_script(text, "s.mlx")
    return str(ei.value)


def _one(param):
    return f'<!DOCTYPE FilterScript>\n<FilterScript>\n <filter name="F">\n  {param}\n </filter>\n</FilterScript>\n'


@pytest.mark.parametrize(
    "param, message",
    [
        (
            '<Param name="E" type="RichEnum" value="0" enum_val0="a"/>',
            "s.mlx:4: filter 'F': parameter 'E': incomplete RichEnum: missing attribute 'enum_cardinality'",
        ),
        (
            '<Param name="E" type="RichEnum" value="0" enum_cardinality="2" enum_val0="a"/>',
            "s.mlx:4: filter 'F': parameter 'E': incomplete RichEnum: missing attribute 'enum_val1' "
            "(enum_cardinality=2)",
        ),
        (
            '<Param name="E" type="RichEnum" value="2" enum_cardinality="2" enum_val0="a" enum_val1="b"/>',
            "s.mlx:4: filter 'F': parameter 'E': RichEnum value=2 is not an index 0..1",
        ),
        (
            '<Param name="E" type="RichEnum" value="0" enum_cardinality="1" enum_val0="a" enum_val1="b"/>',
            "s.mlx:4: filter 'F': parameter 'E': RichEnum attribute 'enum_val1' is beyond enum_cardinality=1",
        ),
        (
            '<Param name="A" type="RichAbsPerc" value="0.1"/>',
            "s.mlx:4: filter 'F': parameter 'A': missing attribute 'min'",
        ),
        (
            '<Param name="D" type="RichDynamicFloat" value="5" min="0" max="2"/>',
            "s.mlx:4: filter 'F': parameter 'D': value=5.0 is outside [min, max] = [0.0, 2.0]",
        ),
        (
            '<Param name="A" type="RichAbsPerc" value="0" min="1" max="1"/>',
            "s.mlx:4: filter 'F': parameter 'A': RichAbsPerc needs max > min, got min=1.0 max=1.0",
        ),
        (
            '<Param name="B" type="RichBool" value="yes"/>',
            "s.mlx:4: filter 'F': parameter 'B': attribute value='yes' is not 'true' or 'false'",
        ),
        (
            '<Param name="I" type="RichInt" value="1.5"/>',
            "s.mlx:4: filter 'F': parameter 'I': attribute value='1.5' is not an integer",
        ),
        (
            '<Param name="X" type="RichFloat" value="nan"/>',
            "s.mlx:4: filter 'F': parameter 'X': attribute value='nan' is not finite",
        ),
        (
            '<Param name="X" type="RichFloat" value="abc"/>',
            "s.mlx:4: filter 'F': parameter 'X': attribute value='abc' is not a number",
        ),
        (
            '<Param name="C" type="RichColor" r="1" g="2" b="300" a="255"/>',
            "s.mlx:4: filter 'F': parameter 'C': colour component b=300 is not in 0..255",
        ),
        (
            '<Param name="M" type="RichMatrix44f" val0="1"/>',
            "s.mlx:4: filter 'F': parameter 'M': missing attribute 'val1'",
        ),
        (
            '<Param name="P" type="RichPosition" x="1" y="2"/>',
            "s.mlx:4: filter 'F': parameter 'P': missing attribute 'z'",
        ),
        (
            '<Param name="L" type="RichMesh" value="-1"/>',
            "s.mlx:4: filter 'F': parameter 'L': RichMesh value=-1 is not a layer index >= 0",
        ),
        (
            '<Param name="L" type="RichMesh" value="99999999999999999999"/>',
            "s.mlx:4: filter 'F': parameter 'L': attribute value='99999999999999999999' is outside MeshLab's "
            "integer range -2147483648..2147483647",
        ),
        (
            '<Param name="I" type="RichInt" value="2147483648"/>',
            "s.mlx:4: filter 'F': parameter 'I': attribute value='2147483648' is outside MeshLab's "
            "integer range -2147483648..2147483647",
        ),
        (
            '<Param name="I" type="RichInt" value="-' + "9" * 5000 + '"/>',
            "s.mlx:4: filter 'F': parameter 'I': attribute value='-" + "9" * 5000 + "' is outside MeshLab's "
            "integer range -2147483648..2147483647",
        ),
        (
            '<Param name="E" type="RichEnum" value="0" enum_cardinality="4294967296" enum_val0="a"/>',
            "s.mlx:4: filter 'F': parameter 'E': attribute enum_cardinality='4294967296' is outside MeshLab's "
            "integer range -2147483648..2147483647",
        ),
        ('<Param name="S" type="RichString"/>', "s.mlx:4: filter 'F': parameter 'S': missing attribute 'value'"),
        ('<Param name="Q" value="1"/>', "s.mlx:4: filter 'F': parameter 'Q': missing attribute 'type'"),
        ('<Param type="RichInt" value="1"/>', "s.mlx:4: filter 'F': <Param> without a name"),
        (
            '<Param name="Q" type="RichFoo" value="1"/>',
            "s.mlx:4: filter 'F': parameter 'Q': unknown type 'RichFoo'; known: " + ", ".join(RICH_TYPES),
        ),
        (
            '<Param name="Q" type="RichInt" value="1"/><Param name="Q" type="RichInt" value="2"/>',
            "s.mlx:4: filter 'F': parameter 'Q': given twice",
        ),
        (
            '<Param name="D" type="RichDynamicFloat" value="0.5" min="1" max="0"/>',
            "s.mlx:4: filter 'F': parameter 'D': RichDynamicFloat needs max > min, got min=1.0 max=0.0",
        ),
        ("<Other/>", "s.mlx:4: filter 'F': unexpected element <Other>"),
    ],
)
def test_param_errors(param, message):
    assert _err(_one(param)) == message


def test_meshlab_integer_range_is_read():
    s = parse_script(
        _one('<Param name="I" type="RichInt" value="2147483647"/><Param name="J" type="RichInt" value="-2147483648"/>')
    )
    assert [p.value for p in s.filters[0].params] == [2**31 - 1, -(2**31)]


def test_document_errors(tmp_path):
    assert _err("<FilterScript><filter name='a'>").startswith("s.mlx:1: not well-formed XML (")
    assert _err("<Foo/>") == "s.mlx:1: root element is <Foo>, expected <FilterScript>"
    assert _err("<FilterScript>\n<xmlfilter name='x'/></FilterScript>") == (
        "s.mlx:2: <xmlfilter> elements (MeshLab's old XML plugin filters) are not supported; use <filter>"
    )
    assert _err("<FilterScript>\n<filter/></FilterScript>") == "s.mlx:2: <filter> without a name"
    assert _err("<FilterScript><foo/></FilterScript>") == "s.mlx:1: unexpected element <foo> in <FilterScript>"
    assert _err("<FilterScript>x</FilterScript>") == "s.mlx:1: unexpected text 'x'"
    assert (
        _err("<!DOCTYPE MeshLabDocument><FilterScript/>")
        == "s.mlx:1: DOCTYPE is MeshLabDocument, expected FilterScript"
    )
    missing = tmp_path / "nope.mlx"
    with pytest.raises(BadScriptError, match=f"^{missing}: cannot read script"):
        read_script(missing)


# ---------------------------------------------------------------- our filters
FILTERS = all_filters()


@pytest.mark.parametrize("desc", FILTERS, ids=lambda d: d.name)
def test_every_filter_round_trips(desc, tmp_path):
    """descriptor -> .mlx (defaults) -> descriptor, for every registered filter."""
    sf = filter_to_mlx(desc)
    assert sf.name == desc.display_name
    assert [p.name for p in sf.params] == [p.mlx_name for p in desc.params]
    assert [p.rich_type for p in sf.params] == [p.rich_type for p in desc.params]
    # MeshLab shows description (beside the parameter) and tooltip (over it): both whole
    assert [(p.extra["description"], p.extra["tooltip"]) for p in sf.params] == [
        (p.description, p.description) for p in desc.params
    ]
    path = tmp_path / "one.mlx"
    write_script(FilterScript([sf]), path)
    back = read_script(path)
    assert len(back.filters) == 1
    assert [p.extra for p in back.filters[0].params] == [p.extra for p in sf.params]
    values = mlx_to_params(desc, back.filters[0], str(path))
    assert values == validate_params(desc, {})
    (step,) = bind_script(str(path))
    assert step.kind == "gst" and step.python_name == desc.name


def _fake(p, value):
    """Script form of one of our parameter types and back, through text."""
    sp = param_to_mlx(p, p.validate(value, "f"))
    s = parse_script(script_text(FilterScript([ScriptFilter("X", [sp])])), "p.mlx")
    return s.filters[0].params[0]


class _Desc:
    """A stand-in descriptor with one parameter (to exercise every Param type)."""

    def __init__(self, p):
        self.name = "fake_filter"
        self.params = (p,)

    def param_by_mlx_name(self, n):
        from gst_filters.errors import BadParameterError

        if n == self.params[0].mlx_name:
            return self.params[0]
        raise BadParameterError(n)


@pytest.mark.parametrize(
    "param, value, back",
    [
        (BoolParam("b", "B", False, "d"), True, True),
        (IntParam("i", "I", 0, "d", min=0, max=9), 7, 7),
        (FloatParam("f", "F", 0.0, "d"), 0.1, 0.1),
        (StringParam("s", "S", "", "d"), "x<y", "x<y"),
        (EnumParam("e", "E", "b", "d", values=("a", "b", "c")), "c", "c"),
        (PercentParam("l", "L", Percentage(2.0), "d", reference="m"), Percentage(2.5), Percentage(2.5)),
        (PercentParam("l", "L", Percentage(2.0), "d", reference="m"), 0.03, Absolute(0.03)),
        (PercentParam("l", "L", Percentage(2.0), "d", reference="m"), Percentage(0.57), Percentage(0.57)),
        (MeshParam("m", "M", 0, "d"), 3, 3),
        (OpenFileParam("o", "O", "", "d"), "/abs/in.obj", "/abs/in.obj"),
        (SaveFileParam("o", "O", "", "d"), "/abs/out.ply", "/abs/out.ply"),
        (ColorParam("c", "C", (0, 0, 0, 255), "d"), (10, 20, 30, 40), (10, 20, 30, 40)),
    ],
    ids=lambda x: type(x).__name__ if not isinstance(x, (str, int, float, tuple)) else None,
)
def test_each_param_type_maps_to_its_rich_form(param, value, back):
    sp = _fake(param, value)
    assert sp.rich_type == param.rich_type
    got = mlx_to_params(_Desc(param), ScriptFilter("X", [sp]), "p.mlx")[param.name]
    assert got == back  # exactly: the meta-test round trip compares defaults with ==


def test_descriptions_are_written_whole():
    """Not cut at the first full stop ("(e.g" is what MeshLab would show)."""
    text = "The garment to measure (e.g. the transferred garment). Required."
    sp = param_to_mlx(MeshParam("m", "Mesh", 0, text), 1)
    out = script_text(FilterScript([ScriptFilter("X", [sp])]))
    assert f'description="{text}" tooltip="{text}"' in out
    (back,) = parse_script(out).filters[0].params
    assert back.extra == {"description": text, "tooltip": text}


@pytest.mark.slow
@pytest.mark.skipif(
    not (shutil.which("meshlabserver") and shutil.which("xvfb-run")), reason="meshlabserver or xvfb-run not installed"
)
def test_meshlab_runs_a_script_with_whole_descriptions(tmp_path):
    """Real MeshLab 2020.09 reads a description with full stops, quotes and
    markup characters and applies the filter with the script's value."""
    import subprocess

    from gst_filters.io.mesh import write_mesh

    text = 'The curvature to compute (e.g. the mean one). Required: "H" & <K>; see Meyer et al. 2003.'
    names = ("Mean Curvature", "Gaussian Curvature", "RMS Curvature", "ABS Curvature")
    sp = ScriptParam("CurvatureType", "RichEnum", EnumValue(1, names), {"description": text, "tooltip": text})
    write_script(FilterScript([ScriptFilter("Discrete Curvatures", [sp])]), tmp_path / "s.mlx")
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.5], [0, 1, 0], [0.5, 0.5, 0.3]], dtype=float)
    write_mesh(tmp_path / "in.ply", V, [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    r = subprocess.run(
        ["xvfb-run", "-a", "meshlabserver", "-i", "in.ply", "-o", "out.ply", "-m", "vq", "-s", "s.mlx"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0 and "Computed Gaussian Curvature" in r.stdout + r.stderr, r.stdout + r.stderr
    assert (tmp_path / "out.ply").is_file()


def test_absperc_reads_as_percentage_of_range():
    p = PercentParam("l", "L", Percentage(2.0), "d", reference="m")

    def back(v):
        return mlx_to_params(_Desc(p), ScriptFilter("X", [ScriptParam("L", "RichAbsPerc", v, line=7)]), "p.mlx")["l"]

    assert back(AbsPerc(0.5, 0.0, 2.0)) == Percentage(25.0)
    assert back(AbsPerc(0.5, -1.0, 1.0)) == Percentage(75.0)  # as pymeshlab reads it
    assert back(AbsPerc(250.0, 0.0, 100.0)) == Percentage(250.0)  # beyond the slider: kept, not clamped
    # with the diagonal of the mesh the script is for, lengths are written as MeshLab writes them
    assert param_to_mlx(p, Absolute(0.2), diagonal=4.0).value == AbsPerc(0.2, 0.0, 4.0)
    assert param_to_mlx(p, Percentage(5.0), diagonal=4.0).value == AbsPerc(0.2, 0.0, 4.0)
    assert back(AbsPerc(0.2, 0.0, 4.0)) == Percentage(5.0)
    # an absolute length without a mesh keeps its meaning through our extension attribute
    sp = param_to_mlx(p, Absolute(0.2))
    assert sp.value == AbsPerc(0.2, 0.0, 100.0, absolute=True)
    assert 'absolute="true"' in script_text(FilterScript([ScriptFilter("X", [sp])]))
    assert back(sp.value) == Absolute(0.2)


def test_binding_errors_name_file_line_filter_parameter(tmp_path):
    desc = next(d for d in FILTERS if d.name == "compute_scalar_by_fold_curvature_per_vertex")
    dn = desc.display_name

    def bind(param):
        p = tmp_path / "b.mlx"
        p.write_text(
            f'<!DOCTYPE FilterScript>\n<FilterScript>\n <filter name="{dn}">\n  {param}\n </filter>\n</FilterScript>\n'
        )
        with pytest.raises(BadScriptError) as ei:
            bind_script(str(p))
        return str(ei.value).replace(str(p), "b.mlx")

    assert bind('<Param name="mesh" type="RichMesh" value="1"/>') == (
        f"b.mlx:4: filter '{dn}': parameter 'mesh': unknown parameter "
        "(did you mean 'Mesh'? names are case-sensitive); valid: Mesh"
    )
    assert bind('<Param name="Bogus" type="RichMesh" value="1"/>') == (
        f"b.mlx:4: filter '{dn}': parameter 'Bogus': unknown parameter; valid: Mesh"
    )
    assert bind('<Param name="Mesh" type="RichInt" value="1"/>') == (
        f"b.mlx:4: filter '{dn}': parameter 'Mesh': type RichInt, expected RichMesh"
    )


def test_enum_values_must_match(tmp_path):
    p = EnumParam("e", "E", "a", "d", values=("a", "b"))
    sp = ScriptParam("E", "RichEnum", EnumValue(0, ("a", "c")), line=5)
    with pytest.raises(BadScriptError) as ei:
        mlx_to_params(_Desc(p), ScriptFilter("X", [sp], 4), "e.mlx")
    assert str(ei.value) == (
        "e.mlx:5: filter 'X': parameter 'E': enum values 'a', 'c' differ from the filter's 'a', 'b'"
    )
    # a script from before a value was appended (its list a prefix of ours) binds
    p3 = EnumParam("e", "E", "a", "d", values=("a", "b", "c"))
    old = ScriptParam("E", "RichEnum", EnumValue(1, ("a", "b")), line=5)
    assert mlx_to_params(_Desc(p3), ScriptFilter("X", [old], 4), "e.mlx") == {"e": "b"}
    longer = ScriptParam("E", "RichEnum", EnumValue(0, ("a", "b", "c", "d")), line=5)
    with pytest.raises(BadScriptError, match="differ from the filter's"):
        mlx_to_params(_Desc(p3), ScriptFilter("X", [longer], 4), "e.mlx")
    ip = IntParam("i", "I", 0, "d", min=0, max=3)
    with pytest.raises(BadScriptError) as ei:
        mlx_to_params(_Desc(ip), ScriptFilter("X", [ScriptParam("I", "RichInt", 9, line=6)], 4), "e.mlx")
    assert str(ei.value) == (
        "e.mlx:6: filter 'X': parameter 'I': filter 'fake_filter': parameter 'i' (I) = 9 "
        "is out of range, valid: in [0, 3]"
    )


# ---------------------------------------------------------------- built-ins
CURV = '<filter name="Discrete Curvatures">{}</filter>'
ENUM4 = (
    'enum_cardinality="4" enum_val0="Mean Curvature" enum_val1="Gaussian Curvature" '
    'enum_val2="RMS Curvature" enum_val3="ABS Curvature"'
)


def _bind_text(tmp_path, body):
    p = tmp_path / "bi.mlx"
    p.write_text(f"<!DOCTYPE FilterScript>\n<FilterScript>\n{body}\n</FilterScript>\n")
    try:
        return bind_script(str(p))
    except (BadScriptError, UnknownFilterError) as exc:
        return str(exc).replace(str(p), "bi.mlx")


def test_builtin_binding_types(tmp_path, capfd):
    (s,) = _bind_text(tmp_path, CURV.format(f'<Param name="CurvatureType" type="RichEnum" value="2" {ENUM4}/>'))
    assert (s.kind, s.python_name, s.params) == (
        "pymeshlab",
        "compute_scalar_by_discrete_curvature_per_vertex",
        {"curvaturetype": "RMS Curvature"},
    )
    (s,) = _bind_text(
        tmp_path,
        '<filter name="Close Holes"><Param name="RefineHoleEdgeLen" '
        'type="RichAbsPerc" value="1" min="0" max="4"/></filter>',
    )
    v = s.params["refineholeedgelen"]
    assert type(v).__name__ == "PercentageValue" and v.value() == pytest.approx(25.0)
    # a range not starting at 0: the same percentage pymeshlab's own loader gives
    body = (
        '<filter name="Remove Vertices wrt Quality"><Param name="MaxQualityThr" type="RichAbsPerc" '
        'value="0.5" min="-1" max="1"/></filter>'
    )
    (s,) = _bind_text(tmp_path, body)
    assert s.params["maxqualitythr"].value() == pytest.approx(75.0)
    ms = pymeshlab.MeshSet()
    capfd.readouterr()
    ms.load_filter_script(str(tmp_path / "bi.mlx"))
    ms.print_filter_script()
    assert "maxqualitythr : PercentageValue = 75%" in capfd.readouterr().out
    (s,) = _bind_text(
        tmp_path,
        '<filter name="Matrix: Set/Copy Transformation"><Param name="TransformMatrix" '
        'type="RichMatrix44f" ' + " ".join(f'val{i}="{i}"' for i in range(16)) + "/></filter>",
    )
    assert np.array_equal(s.params["transformmatrix"], np.arange(16.0).reshape(4, 4))
    bf = find_builtin("Vertex Attribute Transfer")
    assert bf is not None and bf.python_name == "transfer_attributes_per_vertex"
    sf = ScriptFilter("Vertex Attribute Transfer", [ScriptParam("SourceMesh", "RichMesh", 1, line=3)])
    assert builtin_params(bf, sf, "x.mlx") == {"sourcemesh": 1}


def test_builtin_percentage_outside_0_100_is_a_script_error(tmp_path):
    """pymeshlab's PercentageValue raises InvalidPercentageException outside
    0..100 %: refused with file:line before pymeshlab sees it."""
    close = '<filter name="Close Holes"><Param name="RefineHoleEdgeLen" type="RichAbsPerc" {}/></filter>'
    assert _bind_text(tmp_path, close.format('value="150" min="0" max="100"')) == (
        "bi.mlx:3: filter 'Close Holes': parameter 'RefineHoleEdgeLen': value=150.0 is 150% of [min, max] = "
        "[0.0, 100.0]; a built-in filter's length is 0..100% of that range"
    )
    assert _bind_text(tmp_path, close.format('value="-1" min="0" max="4"')) == (
        "bi.mlx:3: filter 'Close Holes': parameter 'RefineHoleEdgeLen': value=-1.0 is -25% of [min, max] = "
        "[0.0, 4.0]; a built-in filter's length is 0..100% of that range"
    )
    for value, pct in (('value="0" min="0" max="4"', 0.0), ('value="4" min="0" max="4"', 100.0)):
        (s,) = _bind_text(tmp_path, close.format(value))
        assert s.params["refineholeedgelen"].value() == pct
    # an absolute length is not a percentage: any value
    (s,) = _bind_text(tmp_path, close.format('value="150" min="0" max="100" absolute="true"'))
    assert type(s.params["refineholeedgelen"]).__name__ == "PureValue"


def test_builtin_errors(tmp_path):
    assert _bind_text(
        tmp_path, CURV.format('<Param name="curvaturetype" type="RichEnum" value="0" ' + ENUM4 + "/>")
    ) == (
        "bi.mlx:3: filter 'Discrete Curvatures': parameter 'curvaturetype': unknown parameter "
        "(did you mean 'CurvatureType'? names are case-sensitive); valid: CurvatureType"
    )
    assert _bind_text(tmp_path, CURV.format('<Param name="CurvatureType" type="RichInt" value="0"/>')) == (
        "bi.mlx:3: filter 'Discrete Curvatures': parameter 'CurvatureType': type RichInt, expected RichEnum"
    )
    assert _bind_text(
        tmp_path,
        CURV.format(
            '<Param name="CurvatureType" type="RichEnum" value="0" enum_cardinality="1" enum_val0="Mean Curvature"/>'
        ),
    ) == (
        "bi.mlx:3: filter 'Discrete Curvatures': parameter 'CurvatureType': enum values 'Mean Curvature' differ "
        "from the filter's 'Mean Curvature', 'Gaussian Curvature', 'RMS Curvature', 'ABS Curvature'"
    )
    assert _bind_text(tmp_path, CURV.format('<Param name="CurvatureType" type="RichEnum" value="0"/>')) == (
        "bi.mlx:3: filter 'Discrete Curvatures': parameter 'CurvatureType': incomplete RichEnum: "
        "missing attribute 'enum_cardinality'"
    )
    msg = _bind_text(tmp_path, '<filter name="Discrete Curvature"/>')
    assert msg.startswith("bi.mlx:3: unknown filter 'Discrete Curvature' (did you mean 'Discrete Curvatures'")
    assert "pymeshlab built-ins, listed by `gst filters`" in msg
    # a python name inside an .mlx (pymeshlab loads it, then fails) is refused
    assert _bind_text(tmp_path, '<filter name="meshing_close_holes"/>').startswith(
        "bi.mlx:3: unknown filter 'meshing_close_holes'"
    )


def test_relative_file_paths_are_relative_to_the_script(tmp_path):
    p = OpenFileParam("o", "O", "", "d")
    sp = ScriptParam("O", "RichOpenFile", "sub/in.obj", line=3)
    got = mlx_to_params(_Desc(p), ScriptFilter("X", [sp]), "x.mlx", base_dir=str(tmp_path))
    assert got["o"] == os.path.join(str(tmp_path), "sub/in.obj")


# ---------------------------------------------------------------- property test
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
_text = st.text(
    st.characters(blacklist_categories=("Cs", "Cc"), blacklist_characters="\ufffe\uffff") | st.sampled_from("\t\n\r"),
    max_size=20,
)


@st.composite
def _param(draw, i):
    t = draw(st.sampled_from(RICH_TYPES))
    if t == "RichBool":
        v = draw(st.booleans())
    elif t in ("RichInt",):
        v = draw(st.integers(-(2**31), 2**31 - 1))  # MeshLab's int
    elif t == "RichMesh":
        v = draw(st.integers(0, 2**20))
    elif t == "RichFloat":
        v = draw(_finite)
    elif t in ("RichString", "RichOpenFile", "RichSaveFile"):
        v = draw(_text)
    elif t == "RichEnum":
        vals = tuple(draw(st.lists(_text, min_size=1, max_size=5)))
        v = EnumValue(draw(st.integers(0, len(vals) - 1)), vals)
    elif t in ("RichAbsPerc", "RichDynamicFloat"):
        lo = draw(st.floats(-1e6, 1e6))
        hi = lo + draw(st.floats(1e-3, 1e6))
        x = draw(st.floats(lo, hi))
        v = AbsPerc(x, lo, hi, draw(st.booleans())) if t == "RichAbsPerc" else DynamicFloat(x, lo, hi)
    elif t == "RichColor":
        v = tuple(draw(st.lists(st.integers(0, 255), min_size=4, max_size=4)))
    elif t == "RichMatrix44f":
        v = tuple(draw(st.lists(_finite, min_size=16, max_size=16)))
    else:
        v = tuple(draw(st.lists(_finite, min_size=3, max_size=3)))
    return ScriptParam(f"P{i}", t, v, {"description": draw(_text)})


@st.composite
def _scripts(draw):
    filters = []
    for _ in range(draw(st.integers(0, 3))):
        n = draw(st.integers(0, 4))
        filters.append(ScriptFilter(draw(_text.filter(lambda s: s.strip())), [draw(_param(i)) for i in range(n)]))
    return FilterScript(filters, "h.mlx")


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(_scripts())
def test_any_script_round_trips_through_text(script):
    back = parse_script(script_text(script), "h.mlx")
    assert [(f.name, [(p.name, p.rich_type, p.value, p.extra) for p in f.params]) for f in back.filters] == [
        (f.name, [(p.name, p.rich_type, p.value, p.extra) for p in f.params]) for f in script.filters
    ]
