"""Benchmark of learning and transfer (issue 2, section 5).

Synthetic (until the sample dataset exists): a body of about 35k faces
(:func:`gst_filters.synthetic.body_mesh`, 160 x 110 grid), garments of about
11k, 18k and 78k vertices, a standard (banana) and target (pear) body.

What is timed: from arrays in memory to transferred vertices, the
factorisation included; imports, mesh generation and file I/O excluded.
Each figure is the median of ``--runs`` runs after one warm-up run.

* learn: a model from 20 garment pairs (18k-vertex garments):
  correspondence and Eq. 4 per style, masked mean, PCA, ridge;
* transfer, per garment size, broken into stages: correspondence
  (KD-tree queries of the garment's triangles and vertices), factorisation
  (cotangent system, splu; it runs in a second thread beside the
  correspondence, so these two overlap and the total is less than the sum),
  solve (per-triangle targets, anchors, back-substitution), collision
  (open3d signed distance, push-out);
* size run: one 18k garment to 20 target bodies, factorising once: the
  first body (with factorisation) and the median of each further body.

Peak RSS is the process's maximum resident set size.

    python benchmarks/transfer.py [--runs 5]
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from gst_filters.kernels.deformation_model import build_training_set, fit_model  # noqa: E402
from gst_filters.kernels.fit_metrics import SurfaceQuery  # noqa: E402
from gst_filters.kernels.transfer import GarmentTransfer  # noqa: E402
from gst_filters.synthetic import (  # noqa: E402
    body_mesh,
    garment_mesh,
    random_body_params,
    random_style,
)

BODY_RES = (160, 110)
SIZES = {"11k": (128, 89), "18k": (160, 115), "78k": (320, 245)}


def median(xs):
    return float(np.median(np.asarray(xs)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--bodies", type=int, default=20, help="target bodies of the size run")
    ap.add_argument("--pairs", type=int, default=20, help="garment pairs to learn from")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)

    Vs, F = body_mesh("banana", n_around=BODY_RES[0], n_rings=BODY_RES[1])
    Vt, _ = body_mesh("pear", n_around=BODY_RES[0], n_rings=BODY_RES[1])
    styles = [random_style(rng, f"style_{i:02d}") for i in range(args.pairs + 1)]
    res18 = SIZES["18k"]
    pairs = [(st.name, garment_mesh(st, "banana", n_around=res18[0], n_rows=res18[1])[0],
              garment_mesh(st, "pear", n_around=res18[0], n_rows=res18[1])[0],
              garment_mesh(st, "banana", n_around=res18[0], n_rows=res18[1])[1])
             for st in styles[:-1]]
    new = styles[-1]
    print(f"body: {Vs.shape[0]} vertices, {F.shape[0]} faces; {args.pairs} training pairs of "
          f"{pairs[0][1].shape[0]} vertices; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, "
          f"{os.cpu_count()} CPUs")

    # -- learning --------------------------------------------------------------
    t_learn = []
    model = None
    for i in range(args.runs + 1):
        t0 = time.perf_counter()
        ts = build_training_set(Vs, Vt, F, pairs)
        t1 = time.perf_counter()
        model = fit_model(ts)
        t2 = time.perf_counter()
        if i:
            t_learn.append((t1 - t0, t2 - t1, t2 - t0))
    lt = np.array(t_learn)
    rows = [("learn 20 pairs", "", f"{median(lt[:, 0]):.3f} (per-style data)",
             f"{median(lt[:, 1]):.3f} (PCA + ridge)", "", "", f"{median(lt[:, 2]):.3f}")]

    # -- transfer per size -----------------------------------------------------
    body_q = SurfaceQuery(Vt, F)
    for label, (na, nr) in SIZES.items():
        Vg, Fg = garment_mesh(new, "banana", n_around=na, n_rows=nr)
        st = []
        for i in range(args.runs + 1):
            t0 = time.perf_counter()
            gt = GarmentTransfer(Vs, F, Vg, Fg)
            r = gt.to_body(Vt, model=model, mode="mean")
            total = time.perf_counter() - t0
            if i:
                st.append([r.timings["correspondence"], r.timings["factorisation"],
                           r.timings["solve"], r.timings["collision"], total])
        st = np.array(st)
        rows.append((f"transfer {label}", f"{Vg.shape[0]}", *(f"{median(st[:, j]):.3f}" for j in range(5))))
        inside = r.stats["inside_1mm"]

    # -- size run: one garment, many target bodies -------------------------------
    Vg, Fg = garment_mesh(new, "banana", n_around=res18[0], n_rows=res18[1])
    bparams = [random_body_params(rng) for _ in range(args.bodies)]
    bodies = [body_mesh(bp, n_around=BODY_RES[0], n_rings=BODY_RES[1])[0] for bp in bparams]
    # one model per target body, learned from 5 coarse pairs (not timed)
    models = []
    for Vb, bp in zip(bodies, bparams):
        p = []
        for st in styles[:5]:
            A, FA = garment_mesh(st, "banana", n_around=40, n_rows=24)
            B, _ = garment_mesh(st, bp, n_around=40, n_rows=24)
            p.append((st.name, A, B, FA))
        models.append(fit_model(build_training_set(Vs, Vb, F, p), components=2))
    size_runs = []
    firsts = []
    for i in range(args.runs + 1):
        t0 = time.perf_counter()
        gt = GarmentTransfer(Vs, F, Vg, Fg)
        per = []
        for Vb, m in zip(bodies, models):
            t1 = time.perf_counter()
            gt.to_body(Vb, model=m, mode="mean")
            per.append(time.perf_counter() - t1)
        first = (per[0] + (time.perf_counter() - t0 - sum(per)))
        if i:
            firsts.append(first)
            size_runs.append(median(per[1:]))
    rows.append((f"size run 18k x {args.bodies}", f"{Vg.shape[0]}", "", "", "", "",
                 f"first {median(firsts):.3f}, each further {median(size_runs):.4f}"))

    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    head = ("case", "vertices", "correspondence", "factorisation", "solve", "collision", "total (s)")
    widths = [max(len(str(r[j])) for r in rows + [head]) for j in range(len(head))]
    fmt = " | ".join(f"{{:{w}}}" for w in widths)
    print(fmt.format(*head))
    print("-+-".join("-" * w for w in widths))
    for r in rows:
        print(fmt.format(*r))
    print(f"peak RSS: {rss:.0f} MiB; vertices > 1 mm inside after the 78k transfer: {inside}")
    print(f"floors: 78k transfer <= 1 s; each further body (18k) <= 0.1 s; learn 20 pairs <= 5 s; "
          f"peak <= 1.5 GB")


if __name__ == "__main__":
    main()
