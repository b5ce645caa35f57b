"""Partial styles: a drape that fails on a body other than the standard body
leaves that body out of the style, not the style out of the dataset."""

from click.testing import CliRunner

from gst_filters.dataset.jobs import DrapeJob
from gst_filters.dataset.records import style_records
from gst_filters.dataset.sources import primitive_style_source
from runner.cli import main


def _summary(ok: bool) -> dict:
    stats = {"status": "ok" if ok else "failed", "vertices": 10, "faces": 12, "sew_steps": 3, "settle_steps": 7}
    stats["gates"] = {"stretch_max": 1.05}
    return {
        "status": "ok" if ok else "failed",
        "failures": [] if ok else ["max stretch 1.2 > 1.1"],
        "stats": stats,
        "seconds": {"total": 1.0},
        "faces_sha256": "f" * 64 if ok else None,
    }


def _mine(ok_by_body: dict) -> list:
    return [(DrapeJob(0, b, "drape", {}, f"garments/skirt/{b}.ply"), _summary(ok)) for b, ok in ok_by_body.items()]


def test_a_failure_off_the_standard_body_keeps_the_style():
    style = primitive_style_source("skirt", 9, 7)
    mine = _mine({"standard": True, "pear": True, "plus": False})
    entry, _, kept = style_records(style, mine, standard_body="standard", perturbed=False, partial=True)
    assert kept and entry["garments"] == {"standard": "garments/skirt/standard.ply", "pear": "garments/skirt/pear.ply"}
    assert entry["failed_bodies"] == {"plus": ["max stretch 1.2 > 1.1"]}
    assert entry["drape"]["plus"]["status"] == "failed"
    # without partial styles the style is left out, as before
    entry, _, kept = style_records(style, mine, standard_body="standard", perturbed=False)
    assert not kept and entry["reasons"] == ["plus: max stretch 1.2 > 1.1"]


def test_a_failure_on_the_standard_body_still_fails_the_style():
    style = primitive_style_source("skirt", 9, 7)
    mine = _mine({"standard": False, "pear": True})
    entry, _, kept = style_records(style, mine, standard_body="standard", perturbed=False, partial=True)
    assert not kept and entry["reasons"] == ["standard: max stretch 1.2 > 1.1"]


def test_partial_styles_need_keep_going(tmp_path):
    r = CliRunner().invoke(main, ["dataset", "build", str(tmp_path / "ds"), "--partial-styles"])
    assert r.exit_code == 2 and r.output == "error: --partial-styles needs --keep-going\n"
    assert not (tmp_path / "ds").exists()


def test_the_build_records_partial_styles(tmp_path):
    from gst_filters.dataset.build import build_dataset
    from gst_filters.dataset.sources import primitive_body_sources
    from gst_filters.drape.params import DrapeParams

    bad = primitive_style_source("skirt_bad", 9, 8, max_sew_steps=1)
    res = build_dataset(
        tmp_path / "ds",
        [bad],
        primitive_body_sources(),
        params=DrapeParams(sdf_spacing=0.008, contact_weight=1.0),
        perturbed=False,
        keep_going=True,
        partial_styles=True,
    )
    man = res["manifest"]
    assert man["build"]["partial_styles"] is True
    assert "skirt_bad" in man["failed"]  # it fails on the standard body too
