"""Make the sample project ``dress_pear_poses``: the dress transferred to
the pear body, then through the four motions of the library.

    .venv/bin/python scripts/make_pose_project.py -o sample_projects [--force] [--no-full]

``FOLDER/dress_pear_poses/`` holds

* ``project.mlp``: the four layers of the ``dress_pear`` project (the
  standard body, the pear body, the dress on the standard body and its
  re-drape on the pear body), read from ``../dress_pear``;
* ``poses.mlx``: the ``dress_pear`` transfer (learn from ``../dataset``
  with the dress left out, apply: layer 4 the transferred dress), then the
  filter "Posed Garment" (quality ``fast``) for each motion of
  :data:`MOTIONS`: each key pose adds the posed body and the posed dress;
  one ``gst run`` goes from the A-pose transfer to the poses;
* ``expected.json`` and ``README.md``: the key numbers of replaying the
  script (which the tests replay and compare) and of ``gst pose garment``
  with quality ``full`` on the transferred dress in each motion (the
  reference: every frame's gates, and the fast key poses' distance to it);
* ``dance.gif``, ``sudden_stop.gif``: ``full``'s animations (the body, the
  dress coloured by stretch).

``--no-full`` skips the ``full`` runs (minutes each) and keeps the
``full`` numbers and animations already in the project (without fast's
distance to them, which was of the fast that ran beside them);
``--full-motions`` runs them for some motions only.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from gst_filters.io.atomic import staging_folder, write_json, write_text  # noqa: E402
from gst_filters.io.mesh import read_mesh  # noqa: E402
from gst_filters.registry import get_filter  # noqa: E402
from runner.engine import run_script_to_folder  # noqa: E402
from runner.mlp import ProjectLayer, project_text, read_project  # noqa: E402
from runner.mlx import FilterScript, filter_to_mlx, write_script  # noqa: E402

NAME = "dress_pear_poses"
MOTIONS = ("stand", "lean", "sudden_stop", "dance")
GIFS = ("dance", "sudden_stop")


def poses_script() -> FilterScript:
    """The transfer of ``dress_pear`` (at the filters' defaults), then the poses."""
    model = "model_pear.npz"
    steps = [
        (
            "compute_deformation_model",
            dict(
                model_file=model,
                dataset="../dataset",
                target_body_name="pear",
                exclude_styles="dress_shift",
                overwrite=True,
                tune_for_garment=2,
            ),
        ),
        ("apply_garment_style_transfer", dict(model_file=model)),
    ]
    steps += [("generate_posed_garment", dict(body=1, garment=4, motion=m, quality="fast")) for m in MOTIONS]
    return FilterScript(path="poses.mlx", filters=[filter_to_mlx(get_filter(n), v) for n, v in steps])


def _distance(A, B, F) -> tuple[float, float]:
    """Mean and p95 distance (mm) from the vertices of A to the surface B."""
    import open3d as o3d

    sc = o3d.t.geometry.RaycastingScene()
    sc.add_triangles(o3d.core.Tensor(B.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
    d = sc.compute_distance(o3d.core.Tensor(A.astype(np.float32))).numpy()
    return round(float(d.mean()) * 1000, 2), round(float(np.percentile(d, 95)) * 1000, 2)


def _r(x, nd=4):
    return None if x is None else round(float(x), nd)


def fast_numbers(doc: dict) -> dict:
    """Each motion's Posed Garment result of the replay."""
    out = {}
    for f in doc["filters"][2:]:
        r = f["result"]
        out[r["motion"]] = {
            "key_poses": {
                k: {
                    "penetration_mm": _r(g["penetration_max_m"] * 1000, 3),
                    "stretch_max": _r(g["stretch_max"]),
                    "self_intersecting_faces": g["self_intersecting_faces"],
                }
                for k, g in r["key_poses"].items()
            },
            "penetration_max_mm": _r(r["penetration_max_m"] * 1000, 3),
            "stretch_max": _r(r["stretch_max"]),
        }
    return out


def full_numbers(garment: str, work: str, motion: str) -> tuple[dict, str]:
    """``gst pose garment`` full and fast on the transferred dress: full's
    summary, fast's key poses against full's."""
    from click.testing import CliRunner

    from runner.cli import main

    res = {}
    for q in ("full", "fast"):
        out = os.path.join(work, f"{motion}_{q}")
        r = CliRunner().invoke(
            main, ["pose", "garment", garment, "--body", "pear", "--motion", motion, "-o", out, "--quality", q]
        )
        if r.exit_code != 0:
            raise SystemExit(f"gst pose garment {motion} {q}: {r.output}")
        with open(os.path.join(out, "report.json"), encoding="utf-8") as fh:
            res[q] = json.load(fh)
    full = os.path.join(work, f"{motion}_full")
    fast = os.path.join(work, f"{motion}_fast")
    s = res["full"]["summary"]
    dist = {}
    for name in res["fast"]["summary"]["key_poses"]:
        fn = next(f for f in os.listdir(fast) if f.endswith(f"_{name}_garment.ply"))
        A, F = read_mesh(os.path.join(fast, fn))
        B, _ = read_mesh(os.path.join(full, fn))
        dist[name] = _distance(A, B, F)
    with open(os.path.join(full, "times.json"), encoding="utf-8") as fh:
        t_full = json.load(fh)["simulate_s"]
    with open(os.path.join(fast, "times.json"), encoding="utf-8") as fh:
        t_fast = json.load(fh)["simulate_s"]
    return {
        "frames": s["frames"],
        "penetration_max_mm": _r(s["penetration_max_m"] * 1000, 3),
        "frames_over_1mm_inside": s["frames_over_1mm_inside"],
        "stretch_max": _r(s["stretch_max"]),
        "frames_over_stretch": s["frames_over_stretch"],
        "self_intersecting_faces_at_key_poses": s["self_intersecting_faces_at_key_poses"],
        "fast_vs_full_mm": {k: {"mean": v[0], "p95": v[1]} for k, v in dist.items()},
        "seconds_on_the_machine_that_made_it": {"full": round(t_full, 1), "fast": round(t_fast, 1)},
    }, os.path.join(full, "animation.gif")


HEADER = (
    "| motion | full: frames | full: deepest inside (mm) | full: max stretch "
    "| full: self-intersecting faces at the key poses | fast: deepest inside (mm) | fast: max stretch "
    "| fast vs full at the key poses, mean / p95 (mm) |\n|---|---:|---:|---:|---:|---:|---:|---:|"
)


def _without_fast(full: dict) -> dict:
    """``full``'s numbers without those of the fast run beside it."""
    out = {k: v for k, v in full.items() if k != "fast_vs_full_mm"}
    if "seconds_on_the_machine_that_made_it" in out:
        out["seconds_on_the_machine_that_made_it"] = {"full": out["seconds_on_the_machine_that_made_it"]["full"]}
    return out


def _readme(exp: dict) -> str:
    rows = []
    for m in MOTIONS:
        fa, fu = exp["fast"][m], exp.get("full", {}).get(m)
        if fu is None:
            rows.append(
                f"| {m} | - | - | - | - | {fa['penetration_max_mm']:.2f} | {fa['stretch_max']:.3f} | (full not run) |"
            )
            continue
        d = fu.get("fast_vs_full_mm")
        if d is None:
            against = "(full not run for this fast)"
        else:
            mean = np.mean([v["mean"] for v in d.values()])
            p95 = np.mean([v["p95"] for v in d.values()])
            against = f"{mean:.1f} / {p95:.1f}"
        rows.append(
            f"| {m} | {fu['frames']} | {fu['penetration_max_mm']:.2f} | {fu['stretch_max']:.3f} "
            f"| {fu['self_intersecting_faces_at_key_poses']} | {fa['penetration_max_mm']:.2f} "
            f"| {fa['stretch_max']:.3f} "
            f"| {against} |"
        )
    table = "\n".join(rows)
    a_pose_si = exp["fast"][MOTIONS[0]]["key_poses"]["a_pose"]["self_intersecting_faces"]
    return f"""# Sample project `{NAME}`: the transferred dress on the pear body, in motion

The dress `dress_shift`, designed on the standard body `banana`, transferred
to the `pear` body as in `../dress_pear` (mode `field`, the dress left out of
the learning), then put through the four motions of the library (`gst pose
list`): `stand`, `lean`, `sudden_stop` (walking, then stopping hard: the skirt
swings on) and `dance` (a turn with arms raised: the skirt flares).

One run goes from the A-pose transfer to the poses (from this folder's
parent, the dataset and `dress_pear` beside it):

    gst run {NAME}/poses.mlx --project {NAME}/project.mlp -o out/{NAME}

Layer 4 of `out/{NAME}/project.mlp` is the transferred dress; then, for each
motion and each of its key poses, the posed body and the posed dress (the
filter "Posed Garment", quality `fast`; vertex quality = stretch against the
dress as transferred, 1: none).  The reference, the cloth simulated through
the whole motion on the moving body, is the command (a few minutes a motion):

    gst pose garment out/{NAME}/04_dress_shift_banana_transferred.ply --body pear --motion dance -o out/dance

which writes every frame, the key poses as a MeshLab project, `report.json`
with every frame's gates and `animation.gif` (`dance.gif` and
`sudden_stop.gif` here are those of `full`).  docs/poses.md has the method.

## Expected key numbers (`expected.json`)

{HEADER}
{table}

The transferred dress has {a_pose_si} self-intersecting faces before it moves (the
transfer's own: the `a_pose` key pose is the dress as transferred); `full`'s
counts are at its key poses, which the simulation reaches without
untangling.  The `fast` stretch is read against the dress as transferred.
Floors (issue 40): 1 mm inside, stretch 1.10, no self-intersecting face,
fast within 10 mm of full.  Made by `scripts/make_pose_project.py`.
"""


def build(out: str, *, force: bool, full: bool, full_motions=MOTIONS) -> dict:
    final = os.path.join(os.path.abspath(out), NAME)
    old = None
    if os.path.isfile(os.path.join(final, "expected.json")):
        with open(os.path.join(final, "expected.json"), encoding="utf-8") as fh:
            old = json.load(fh)
    with staging_folder(final, replace=force, marker="project") as tmp:
        src = os.path.join(os.path.dirname(final), "dress_pear")
        proj = read_project(os.path.join(src, "project.mlp"))
        layers = [
            ProjectLayer(L.label, os.path.join("..", "dress_pear", os.path.basename(L.filename))) for L in proj.layers
        ]
        write_text(os.path.join(tmp, "project.mlp"), project_text(layers, final))
        write_script(poses_script(), os.path.join(tmp, "poses.mlx"))
        with tempfile.TemporaryDirectory() as work:
            run = os.path.join(work, "run")
            # replayed beside where it will live: its relative paths read the same folders
            run_script_to_folder(os.path.join(tmp, "poses.mlx"), run, project_path=os.path.join(tmp, "project.mlp"))
            with open(os.path.join(run, "results.json"), encoding="utf-8") as fh:
                doc = json.load(fh)
            exp = {"project": NAME, "layers": [x["label"] for x in doc["layers"]], "fast": fast_numbers(doc)}
            if full:
                garment = os.path.join(run, next(f for f in sorted(os.listdir(run)) if f.startswith("04_")))
                exp["full"] = {m: old["full"][m] for m in MOTIONS if old and m in old.get("full", {})}
                for m in full_motions:
                    exp["full"][m], gif = full_numbers(garment, work, m)
                    if m in GIFS:
                        shutil.copy(gif, os.path.join(tmp, f"{m}.gif"))
            elif old is not None and "full" in old:
                # full's own numbers hold; fast's distance to it was of the fast that ran then
                exp["full"] = {m: _without_fast(f) for m, f in old["full"].items()}
            for m in GIFS:  # the animations of the motions not run again
                keep = os.path.join(final, f"{m}.gif")
                if not os.path.exists(os.path.join(tmp, f"{m}.gif")) and os.path.isfile(keep):
                    shutil.copy(keep, os.path.join(tmp, f"{m}.gif"))
        write_json(os.path.join(tmp, "expected.json"), exp)
        write_text(os.path.join(tmp, "README.md"), _readme(exp))
    return exp


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "-o", "--out", required=True, help="the folder of the sample projects (dress_pear and dataset in it)"
    )
    ap.add_argument("--force", action="store_true")
    ap.add_argument("--no-full", action="store_true", help="keep the full numbers and animations already there")
    ap.add_argument(
        "--full-motions", default=",".join(MOTIONS), help="the motions to run full for (the others keep theirs)"
    )
    a = ap.parse_args(argv)
    exp = build(a.out, force=a.force, full=not a.no_full, full_motions=tuple(a.full_motions.split(",")))
    print(json.dumps(exp.get("full", {}), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
