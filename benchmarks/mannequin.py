"""A garment designed on a designer's own mannequin: how near its transfer
comes to the customer's re-drape, against its peers (docs/evaluation.md,
"A garment designed on another body").

    .venv/bin/python benchmarks/mannequin.py [--dataset DIR] [--cases M:T,...] [--steps 1,2,3,4,6]

Over a body family's dataset (default ``sample_projects/family_dataset``):
for each style and each (mannequin M, target T) pair of family bodies, the
model for any body is learned without the style and without M and T (both
bodies new to it); the style's drape on M is the designer's garment and its
drape on T the reference.  Rows, each the mean point-to-surface distance
(mm) to T's re-drape:

- ``inverse``: the garment brought onto the standard body by the inverse of
  the model's map to M (``gst transfer --garment-body``, its default
  steps), then transferred to T;
- ``carry``: brought onto the standard body by the bodies' own transforms
  only (no steps), then transferred;
- ``body``: mode body from M straight to T (no model);
- ``pushed``: the garment as designed, pushed out of T;
- ``designed on S``: the style's own standard-body drape transferred (what a
  designer on the standard body gets; not available to one on M).

The steps of the inverse are chosen on the styles of ``--choose`` and
reported on the others.  Prints the table, the means of each split and the
ratio of ``inverse`` to each peer.
"""

# ruff: noqa: E402  (the imports follow the sys.path entry of the checkout)
from __future__ import annotations

import argparse
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np

from gst_filters.dataset.read import read_dataset
from gst_filters.dataset.training import any_body_family
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.rest_lengths import default_iterations, on_result
from gst_filters.transfer.any_body import learn_any_body_model
from gst_filters.transfer.garment import GarmentTransfer
from gst_filters.transfer.mannequin import MANNEQUIN_STEPS, to_standard_body
from gst_filters.transfer.params import TransferParams
from gst_filters.transfer.penetration import resolve_penetration

CASES = "inverted:petite_pear,average:pear,tall:apple,petite:hourglass"
CHOOSE = "dress_aline,gown_sheath,tshirt_fitted"
ROWS = ("inverse", "carry", "body", "pushed", "designed on S")


def one_case(ds, style, M, T, steps_grid):
    """The figures of one (style, mannequin, target) case."""
    S = ds.standard_body
    Vs, F = ds.bodies[S]
    fam = any_body_family(ds, exclude=(M, T))
    fam = {b: (V, [p for p in pairs if str(p[0]) != style]) for b, (V, pairs) in fam.items()}
    model = learn_any_body_model(Vs, F, fam)
    Vm, Vt = ds.bodies[M][0], ds.bodies[T][0]
    GS, Fg = ds.garments[style][S]
    GM, GT = ds.garments[style][M][0], ds.garments[style][T][0]
    redrape = SurfaceQuery(GT, Fg, what="re-drape")
    clearance = TransferParams().clearance

    def transfer(G, rest):  # what `gst transfer` does with a model for any body
        gt = GarmentTransfer(Vs, F, G, Fg)
        r = gt.to_body(Vt, model=model)
        on_result(
            r, rest, Fg, Vt, F, iterations=default_iterations(model), clearance=clearance, neighbours=gt.neighbours
        )
        return r.V

    def mm(V):
        return float(redrape.distance(V).mean()) * 1000.0

    t0 = time.perf_counter()
    X, rep = to_standard_body(model, Vs, F, Vm, GM, Fg)
    seconds = time.perf_counter() - t0
    grid = {}
    for k in steps_grid:
        Xk, rk = to_standard_body(model, Vs, F, Vm, GM, Fg, steps=k, tolerance=0.0)
        grid[k] = (mm(transfer(Xk, GM)), rk["residual_mean_mm"])
    carried, _ = to_standard_body(model, Vs, F, Vm, GM, Fg, steps=0)
    return {
        "inverse": mm(transfer(X, GM)),
        "carry": mm(transfer(carried, GM)),
        "body": mm(GarmentTransfer(Vm, F, GM, Fg).to_body(Vt, mode="body").V),
        "pushed": mm(resolve_penetration(GM, Fg, SurfaceQuery(Vt, F), clearance=clearance)[0]),
        "designed on S": mm(transfer(GS, GS)),
        "residual_mm": rep["residual_mean_mm"],
        "steps": rep["steps"],
        "seconds": seconds,
        "vertices": int(GM.shape[0]),
        "grid": grid,
    }


def summary(name, rows, steps_grid) -> None:
    print(f"\n{name}: {len(rows)} cases, means (mm to the re-drape)")
    print("| " + " | ".join(ROWS) + " | residual (mm) | inverse (s) |")
    print("|" + "---:|" * (len(ROWS) + 2))
    print(
        "| "
        + " | ".join(f"{np.mean([r[c] for r in rows]):.2f}" for c in ROWS)
        + f" | {np.mean([r['residual_mm'] for r in rows]):.2f} | {np.mean([r['seconds'] for r in rows]):.2f} |"
    )
    print(
        "steps of the inverse: "
        + ", ".join(
            f"{k}: {np.mean([r['grid'][k][0] for r in rows]):.2f} mm (residual "
            f"{np.mean([r['grid'][k][1] for r in rows]):.2f})"
            for k in steps_grid
        )
    )
    inv = np.array([r["inverse"] for r in rows])
    for peer in ("carry", "body", "pushed", "designed on S"):
        p = np.array([r[peer] for r in rows])
        print(f"  inverse / {peer}: {inv.mean() / p.mean():.2f} (nearer in {int((inv < p).sum())} of {len(rows)})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default=os.path.join(ROOT, "sample_projects", "family_dataset"))
    ap.add_argument("--cases", default=CASES, help="mannequin:target pairs of family bodies")
    ap.add_argument("--choose", default=CHOOSE, help="the styles the steps are chosen on")
    ap.add_argument("--steps", default="1,2,3,4,6", help="steps of the inverse measured beside the default")
    args = ap.parse_args()
    ds = read_dataset(args.dataset)
    steps_grid = [int(s) for s in args.steps.split(",") if s]
    cases = [tuple(c.split(":")) for c in args.cases.split(",")]
    choose = set(args.choose.split(","))
    print(f"{args.dataset}: standard body {ds.standard_body}; default steps {MANNEQUIN_STEPS}")
    print("| style | mannequin | target | " + " | ".join(ROWS) + " | residual (mm), steps |")
    print("|---|---|---|" + "---:|" * (len(ROWS) + 1))
    rows = []
    for style in ds.styles:
        for M, T in cases:
            if not all(b in ds.garments[style] for b in (ds.standard_body, M, T)):
                print(f"| {style} | {M} | {T} | (no drape on one of the bodies) |")
                continue
            r = dict(style=style, **one_case(ds, style, M, T, steps_grid))
            rows.append(r)
            cells = " | ".join(f"{r[c]:.2f}" for c in ROWS)
            print(f"| {style} | {M} | {T} | {cells} | {r['residual_mm']:.2f}, {r['steps']} |", flush=True)
    summary(f"chosen on ({', '.join(sorted(choose))})", [r for r in rows if r["style"] in choose], steps_grid)
    summary("reported on the others", [r for r in rows if r["style"] not in choose], steps_grid)
    summary("all", rows, steps_grid)


if __name__ == "__main__":
    main()
