"""``gst demo`` and :func:`gst_filters.demo.run_demo`."""

import json

from click.testing import CliRunner

from gst_filters.demo import run_demo
from gst_filters.io.mesh import read_vertex_attributes
from runner.cli import main


def test_run_demo_small(tmp_path):
    out = tmp_path / "demo"
    s = run_demo(out, seed=1, n_styles=4, body_res=(24, 20), garment_res=(30, 14), log=lambda m: None)
    with open(out / "summary.json") as fh:
        saved = json.load(fh)
    assert saved["held_out_style"] == "style_03" and set(saved["targets"]) == {"pear", "apple"}
    for tb in ("pear", "apple"):
        modes = saved["targets"][tb]["modes"]
        assert modes["mean"]["inside_1mm"] == 0
        assert modes["redraped_reference"]["vertex_distance_max"] == 0
        layers = sorted(p.name for p in (out / "layers" / tb).iterdir())
        assert [n[0] for n in layers] == ["0", "1", "2", "3", "4"]
        attrs = read_vertex_attributes(out / "layers" / tb / layers[4])
        assert "fold_curvature" in attrs and "distance_to_redraped" in attrs
    assert (out / "dataset" / "manifest.json").exists() and (out / "model_pear.npz").exists()
    assert s["seconds"] > 0
    # nothing left behind but the output folder
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]


def test_demo_cli_refuses_existing_output(tmp_path):
    out = tmp_path / "d"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    r = CliRunner().invoke(main, ["demo", "-o", str(out)])
    assert r.exit_code == 2
    assert r.output.strip() == (f"error: {out}: already holds demo output (summary.json); "
                                "use --force to replace it")
    assert (out / "summary.json").read_text() == "{}"
    f = tmp_path / "file"
    f.write_text("x")
    r = CliRunner().invoke(main, ["demo", "-o", str(f)])
    assert r.exit_code == 2 and r.output.strip() == f"error: {f}: exists and is not a folder"


def test_demo_cli_default_and_force(tmp_path):
    out = tmp_path / "demo"
    r = CliRunner().invoke(main, ["demo", "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert f"meshlab {out}/layers/pear/*.ply" in r.output
    first = (out / "summary.json").read_bytes()
    s = json.loads(first)
    # the method beats the untouched garment on the synthetic sample
    for tb in ("pear", "apple"):
        m = s["targets"][tb]["modes"]
        assert m["mean"]["vertex_distance_mean"] < m["untouched_pushed_out"]["vertex_distance_mean"]
    r = CliRunner().invoke(main, ["demo", "-o", str(out), "--force"])
    assert r.exit_code == 0, r.output
    assert (out / "summary.json").read_bytes() == first  # deterministic
