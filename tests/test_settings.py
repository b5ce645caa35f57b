"""Parameter objects (gst_filters/settings.py) and what is made from them:
the filters' parameters and the commands' options agree with the settings."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import pytest
from click.testing import CliRunner

from gst_filters.errors import BadParameterError
from gst_filters.registry import get_filter, params_from_settings
from gst_filters.settings import Settings, public_settings, setting
from gst_filters.transfer.params import LearnParams, TransferParams
from runner.cli import main
from runner.options import option_name


@dataclass(frozen=True)
class Demo(Settings):
    STAGE = "demo"
    length: float = setting(0.3, "A length", gt=0.0, le=10.0, mlx="Length")
    count: int = setting(4, "A count", ge=1)
    switch: bool = setting(True, "A switch", mlx="Switch")
    kind: str = setting("a", "A kind", choices=("a", "b"), mlx="Kind")
    off_or_more: float = setting(0.0, "0 or more than 1", gt=1.0, zero_ok=True)
    pair: tuple = setting((1.0, 2.0), "Two numbers", ge=0.0)


def test_validation_coerces_and_refuses_by_name():
    d = Demo(length=1, count=5.0, off_or_more=2)
    assert d.length == 1.0 and isinstance(d.length, float) and d.count == 5 and isinstance(d.count, int)
    assert Demo(pair=[3, 4]).pair == (3.0, 4.0)
    for kw, msg in (
        ({"length": 0}, "demo setting 'length' must be > 0 and <= 10, got 0.0"),
        ({"length": float("nan")}, "demo setting 'length' expects a finite number, got nan"),
        ({"length": "1"}, "demo setting 'length' expects a finite number, got '1'"),
        ({"count": 2.5}, "demo setting 'count' expects a whole number, got 2.5"),
        ({"count": True}, "demo setting 'count' expects a whole number, got True"),
        ({"count": 0}, "demo setting 'count' must be >= 1, got 0"),
        ({"switch": 1}, "demo setting 'switch' expects true or false, got 1"),
        ({"kind": "c"}, "demo setting 'kind' expects one of 'a', 'b', got 'c'"),
        ({"off_or_more": 0.5}, "demo setting 'off_or_more' must be > 1 or 0, got 0.5"),
        ({"pair": (1.0, -1.0)}, r"demo setting 'pair' must be >= 0, got \(1.0, -1.0\)"),
        ({"length": None}, "demo setting 'length' needs a value, got None"),
    ):
        with pytest.raises(BadParameterError, match=f"^{msg}$"):
            Demo(**kw)


def test_from_dict_replace_and_to_dict():
    d = Demo()
    assert Demo.from_dict(d.to_dict()) == d
    assert d.to_dict()["pair"] == [1.0, 2.0]
    assert d.replace(count=7).count == 7 and d.count == 4
    with pytest.raises(BadParameterError, match="unknown demo setting.s. nope; valid: count, kind"):
        d.replace(nope=1)
    with pytest.raises(BadParameterError, match="unknown demo setting.s. nope"):
        Demo.from_dict({"nope": 1})
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.count = 3  # type: ignore[misc]
    assert [f.name for f, _, _ in public_settings(Demo)] == ["length", "switch", "kind"]


def test_filter_parameters_are_made_from_the_settings():
    ps = {p.name: p for p in params_from_settings(Demo)}
    assert list(ps) == ["length", "switch", "kind"]
    assert ps["length"].mlx_name == "Length" and ps["length"].default == 0.3 and ps["length"].max == 10.0
    assert ps["kind"].values == ("a", "b") and ps["switch"].description == "A switch"


@pytest.mark.parametrize(
    "filter_name, cls", [("apply_garment_style_transfer", TransferParams), ("compute_deformation_model", LearnParams)]
)
def test_the_filters_parameters_are_their_settings(filter_name, cls):
    desc = get_filter(filter_name)
    by_name = {p.name: p for p in desc.params}
    default = cls()
    for f, s, _ in public_settings(cls):
        p = by_name[f.name]
        assert (p.mlx_name, p.description) == (s.mlx, s.description)
        assert p.default == getattr(default, f.name)
    research = [f.name for f in dataclasses.fields(cls) if not f.metadata["setting"].public]
    assert research and not set(research) & set(by_name)


@pytest.mark.parametrize("command, cls", [("transfer", TransferParams), ("learn", LearnParams)])
def test_the_commands_options_are_their_settings(command, cls):
    text = " ".join(CliRunner().invoke(main, [command, "--help"]).output.split())
    for f, s, kind in public_settings(cls):
        if kind is bool:
            continue  # (an on/off flag, named by the command)
        assert option_name(f.name) in text
        assert " ".join(s.description.split())[:40] in text


def test_the_default_mode_is_the_evaluations_everywhere():
    assert TransferParams().mode == "field"
    assert get_filter("apply_garment_style_transfer").param("mode").default == "field"
    # the public filter stays small: its layers, the model, the public settings, RestLengths, GarmentBody
    assert len(get_filter("apply_garment_style_transfer").params) <= 11
