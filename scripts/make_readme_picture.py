"""Render the README's picture: the sample project tshirt_apple replayed,
its standard, re-draped and transferred T-shirt coloured by fold curvature.

    .venv/bin/python scripts/make_readme_picture.py [-o docs/images/tshirt_apple.png]

Replays ``sample_projects/tshirt_apple`` (about 15 s) into a temporary
folder and renders three panels with the report's renderer (matplotlib,
headless).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

import numpy as np

from gst_filters.errors import GSTError
from gst_filters.evaluation.render import Scene, render_panels
from gst_filters.geometry.colormap import quality_to_rgba
from gst_filters.geometry.curvature import fold_curvature
from gst_filters.io.mesh import read_mesh
from runner.engine import run_script_to_folder

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PROJECT = os.path.join(ROOT, "sample_projects", "tshirt_apple")
GREY = (0.82, 0.80, 0.78, 1.0)


def render(out: str) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        run = os.path.join(tmp, "run")
        doc = run_script_to_folder(
            os.path.join(PROJECT, "transfer.mlx"), run, project_path=os.path.join(PROJECT, "project.mlp")
        )
        files = [os.path.join(run, f) for f in sorted(os.listdir(run)) if f.endswith(".ply")]
        (Vs, Fb), (Vt, _), (VA, F), (VB, _), (X, _) = (read_mesh(f) for f in files[:5])
    r = [fold_curvature(V, F) for V in (VA, VB, X)]
    lo = min(float(np.percentile(np.concatenate(r), 1.0)), 0.95)
    rng = (lo, 1.0)
    f = [x["result"] for x in doc["filters"]]
    panels = [
        (
            "standard T-shirt on banana",
            Scene().add(Vs, Fb, GREY, depth_bias=0.02).add(VA, F, quality_to_rgba(r[0], rng)),
        ),
        (
            f"re-draped on apple\nr_AB {f[3]['r_ab']:.3f}",
            Scene().add(Vt, Fb, GREY, depth_bias=0.02).add(VB, F, quality_to_rgba(r[1], rng)),
        ),
        (
            f"transferred to apple\nr_AB {f[2]['r_ab']:.3f}, {1000 * f[5]['surface_mean']:.1f} mm from re-draped",
            Scene().add(Vt, Fb, GREY, depth_bias=0.02).add(X, F, quality_to_rgba(r[2], rng)),
        ),
    ]
    return render_panels(out, panels, colorbar=("fold curvature r (Eq. 15)", rng), dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default=os.path.join(ROOT, "docs", "images", "tshirt_apple.png"))
    a = ap.parse_args(argv)
    try:
        print(render(a.output))
    except GSTError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
