"""Benchmark of learning and transfer: time and peak memory against their limits.

Data, by default from the sample dataset (``--dataset``, default
``sample_projects/dataset``): its standard body (banana, 26.7k faces) and a
target body (``--target``, default apple); learning from every style's
standard/target drape pair; the transferred garments are three of its
standard drapes (a T-shirt, a dress, a gown) remeshed with pymeshlab's
isotropic explicit remeshing to about the paper's sizes, 11k, 18k and 78k
vertices (the drapes themselves are 1.4k vertices; remeshing keeps their
shape and folds).  ``--synthetic`` uses generated bodies (35k faces) and
garments instead (:mod:`gst_filters.dataset.synthetic`), with 20 training pairs.

What is timed: from arrays in memory to transferred vertices, the
factorisation included; imports, data preparation and file I/O excluded.
Each figure is the median of ``--runs`` runs after one warm-up run.

* learn: a model from the training pairs: correspondence and Eq. 4 per
  style, masked mean, PCA, ridge;
* transfer, per garment size, broken into stages: correspondence
  (KD-tree queries of the garment's triangles and vertices), factorisation
  (assembly of the cotangent system and its sparse Cholesky / LU, see
  ``gst_filters.geometry.sparse_solve``), solve (per-triangle targets,
  anchors, back-substitution), collision (open3d signed distance,
  push-out);
* the same transfers in mode ``field`` (``--no-field``: not), the default
  mode, with the model tuned for the garment as the sample projects learn
  it (``tuning_measure.tune_for_garment``: its three likest training
  styles' rows, not timed with the transfer; its time is its own row): the
  factorisation is then the field's anchor length's, and "solve" holds
  the displacement field (the styles' likeness around each vertex and in
  looseness, the local-linear fit) and the solve;
* size run: the 18k garment to 20 target bodies, factorising once: the
  first body (with factorisation) and the median of each further body,
  in mode mean and in mode field.
  From the dataset, the 20 bodies are blends of its three bodies (same
  topology), each with a model learned from 5 blended garment pairs (not
  timed): the same training garments on the standard body, so mode
  field's queries and fits are made once;
* limit: the factorisation-bound cost of a transfer of the 78k garment
  (its system assembled and factorised, one solve, the signed distance
  of its vertices to the target body), the floor mode field is read
  against.

Peak RSS and wall time of the user's commands for the 78k garment, each
in a fresh process: ``gst learn --tune-for`` (the model and its tuning for
the garment) and ``gst transfer`` (mode field) from that model file; then
``gst learn``'s default, the whole tuning table (every style's rows, so
that no transfer from the model tunes: the tuning is then none at
transfer time), and ``gst transfer`` from that model, whose output is
checked to be the same bytes (``--no-whole-table``: not).

    python benchmarks/transfer.py [--runs 5] [--synthetic] [--no-field] [--no-whole-table]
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

from gst_filters.dataset.synthetic import body_mesh, garment_mesh, random_body_params, random_style
from gst_filters.geometry.fit_metrics import SurfaceQuery
from gst_filters.geometry.sparse_solve import resolve_backend
from gst_filters.transfer.garment import GarmentTransfer
from gst_filters.transfer.learn import build_training_set, fit_model
from gst_filters.transfer.params import TransferParams
from gst_filters.transfer.solver import GarmentSolver
from gst_filters.transfer.tuning_measure import tune_for_garment

BODY_RES = (160, 110)
SIZES = {"11k": (128, 89), "18k": (160, 115), "78k": (320, 245)}
#: the dataset styles remeshed to each size (the first one present is used)
DATASET_GARMENTS = {
    "11k": ("tshirt_fitted", "tshirt_semi", "tshirt_long"),
    "18k": ("dress_shift", "dress_sheath", "dress_scoop"),
    "78k": ("gown_column", "gown_sheath", "gown_column_vneck"),
}
TARGET_VERTICES = {"11k": 11000, "18k": 18000, "78k": 78000}


def median(xs):
    return float(np.median(np.asarray(xs)))


def remesh(V, F, n_target):
    """pymeshlab isotropic explicit remeshing of (V, F) to about n_target
    vertices (edge length from the area, corrected once)."""
    import pymeshlab

    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    length = np.sqrt(2.0 * area / (np.sqrt(3.0) * n_target))
    for _ in range(2):
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(V, F))
        ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(length), iterations=6)
        m = ms.current_mesh()
        n = m.vertex_number()
        if abs(n - n_target) < 0.05 * n_target:
            break
        length *= np.sqrt(n / n_target)
    return np.asarray(m.vertex_matrix(), dtype=np.float64), np.asarray(m.face_matrix(), dtype=np.int64)


def synthetic_data(args, rng):
    Vs, F = body_mesh("banana", n_around=BODY_RES[0], n_rings=BODY_RES[1])
    Vt, _ = body_mesh("pear", n_around=BODY_RES[0], n_rings=BODY_RES[1])
    styles = [random_style(rng, f"style_{i:02d}") for i in range(args.pairs + 1)]
    res18 = SIZES["18k"]
    pairs = [
        (
            st.name,
            garment_mesh(st, "banana", n_around=res18[0], n_rows=res18[1])[0],
            garment_mesh(st, "pear", n_around=res18[0], n_rows=res18[1])[0],
            garment_mesh(st, "banana", n_around=res18[0], n_rows=res18[1])[1],
        )
        for st in styles[:-1]
    ]
    new = styles[-1]
    garments = {
        label: ("synthetic",) + garment_mesh(new, "banana", n_around=na, n_rows=nr) for label, (na, nr) in SIZES.items()
    }
    bparams = [random_body_params(rng) for _ in range(args.bodies)]
    bodies = [body_mesh(bp, n_around=BODY_RES[0], n_rings=BODY_RES[1])[0] for bp in bparams]
    models = []
    for Vb, bp in zip(bodies, bparams):
        p = []
        for st in styles[:5]:
            A, FA = garment_mesh(st, "banana", n_around=40, n_rows=24)
            B, _ = garment_mesh(st, bp, n_around=40, n_rows=24)
            p.append((st.name, A, B, FA))
        models.append(fit_model(build_training_set(Vs, Vb, F, p), components=2))
    desc = (
        f"synthetic: body {Vs.shape[0]} vertices, {F.shape[0]} faces; {len(pairs)} training pairs of "
        f"{pairs[0][1].shape[0]} vertices"
    )
    return Vs, F, Vt, pairs, garments, bodies, models, desc


def dataset_data(args, rng, size_run=True):
    from gst_filters.dataset.read import read_dataset

    ds = read_dataset(args.dataset)
    Vs, F = ds.bodies[ds.standard_body]
    Vt, _ = ds.bodies[args.target]
    pairs = ds.pairs(args.target)
    garments = {}
    for label, names in DATASET_GARMENTS.items():
        name = next((n for n in names if n in ds.garments), None)
        if name is None:
            raise SystemExit(f"{args.dataset}: none of {', '.join(names)} in the dataset")
        garments[label] = (name,) + remesh(*ds.garments[name][ds.standard_body], TARGET_VERTICES[label])
    # the size run: blends of the dataset's bodies, each with a model from
    # 5 blended pairs (the same blend of each style's drapes)
    others = [b for b in sorted(ds.bodies) if b != ds.standard_body]
    bodies, models = [], []
    for _ in range(args.bodies if size_run else 0):
        w = rng.dirichlet(np.ones(len(others)))
        Vb = Vs + sum(wi * (ds.bodies[b][0] - Vs) for wi, b in zip(w, others))
        p = []
        for style in ds.styles[:5]:
            g = ds.garments[style]
            A, FA = g[ds.standard_body]
            B = A + sum(wi * (g[b][0] - A) for wi, b in zip(w, others))
            p.append((style, A, B, FA))
        bodies.append(Vb)
        models.append(fit_model(build_training_set(Vs, Vb, F, p), components=2))
    desc = (
        f"{args.dataset}: {ds.standard_body} -> {args.target}, body {Vs.shape[0]} vertices, "
        f"{F.shape[0]} faces; {len(pairs)} training pairs of {pairs[0][1].shape[0]}-"
        f"{max(p[1].shape[0] for p in pairs)} vertices; garments "
        + ", ".join(f"{g[0]} remeshed to {g[1].shape[0]}" for g in garments.values())
    )
    return Vs, F, Vt, pairs, garments, bodies, models, desc


def _row(case, vertices="", *cells):
    """A table row: case, vertices, correspondence, factorisation, solve, collision, total."""
    cells = list(cells) + [""] * (5 - len(cells))
    return (case, vertices, *cells)


def time_learning(Vs, Vt, F, pairs, runs):
    """``(model, row)``: learning from the pairs, its median stages."""
    t_learn, model = [], None
    for i in range(runs + 1):
        t0 = time.perf_counter()
        ts = build_training_set(Vs, Vt, F, pairs)
        t1 = time.perf_counter()
        model = fit_model(ts)
        t2 = time.perf_counter()
        if i:
            t_learn.append((t1 - t0, t2 - t1, t2 - t0))
    lt = np.array(t_learn)
    return model, _row(
        f"learn {len(pairs)} pairs",
        "",
        f"{median(lt[:, 0]):.3f} (per-style data)",
        f"{median(lt[:, 1]):.3f} (PCA + ridge)",
        "",
        "",
        f"{median(lt[:, 2]):.3f}",
    )


def time_transfers(mode, model, data, runs, kw, rows, inside, totals):
    """The transfer of each garment in ``mode`` (mode field with the model
    tuned for the garment, its tuning a row of its own), by stage."""
    Vs, F, Vt, pairs, garments = data
    for label, (_, Vg, Fg) in garments.items():
        m = model
        if mode == "field":
            # the sample projects' model: tuned for this garment (its likest
            # styles' rows; learn-time work, timed on its own)
            t0 = time.perf_counter()
            m = tune_for_garment(model, pairs, Vs, Vt, F, Vg, Fg)
            totals[f"tune {label}"] = time.perf_counter() - t0
            rows.append(
                _row(f"tune for the {label} garment (3 styles)", "", "", "", "", "", f"{time.perf_counter() - t0:.3f}")
            )
        st = []
        for i in range(runs + 1):
            t0 = time.perf_counter()
            r = GarmentTransfer(Vs, F, Vg, Fg, **kw).to_body(Vt, model=m, mode=mode)
            total = time.perf_counter() - t0
            if i:
                t = r.timings
                st.append([t["correspondence"], t["factorisation"], t["solve"], t["collision"], total])
        st = np.array(st)
        rows.append(
            _row(f"transfer {label} ({mode})", f"{Vg.shape[0]}", *(f"{median(st[:, j]):.3f}" for j in range(5)))
        )
        inside[f"{label} {mode}"] = r.stats["inside_1mm"]
        totals[f"{label} {mode}"] = float(median(st[:, 4]))


def time_size_run(Vs, F, garment, bodies, models, runs, kw, mode="mean"):
    """``(first body, each further body)``: one garment to many target bodies."""
    _, Vg, Fg = garment
    size_runs, firsts = [], []
    for i in range(runs + 1):
        t0 = time.perf_counter()
        gt = GarmentTransfer(Vs, F, Vg, Fg, **kw)
        per = []
        for Vb, m in zip(bodies, models):
            t1 = time.perf_counter()
            gt.to_body(Vb, model=m, mode=mode)
            per.append(time.perf_counter() - t1)
        if i:
            firsts.append(per[0] + (time.perf_counter() - t0 - sum(per)))
            size_runs.append(median(per[1:]))
    return median(firsts), median(size_runs)


def time_limit(Vs, F, Vt, garment, runs, kw):
    """The factorisation-bound limit of a transfer: the garment's system at
    mode field's tight anchor length assembled and factorised, one solve
    (three right-hand sides) and the signed distance of its vertices to the
    target body (open3d), median seconds."""
    _, Vg, Fg = garment
    ts = []
    for i in range(runs + 1):
        t0 = time.perf_counter()
        solver = GarmentSolver(Vg, Fg, anchor_length=TransferParams().field_anchor_length, **kw)
        X = solver.solve(np.broadcast_to(np.eye(3), (Fg.shape[0], 3, 3)), Vg)
        SurfaceQuery(Vt, F, what="target body").signed_distance(X)
        if i:
            ts.append(time.perf_counter() - t0)
    return median(ts)


def peak_transfer_memory(args, garment):
    """Peak RSS (MiB) and seconds of the user's commands for the 78k
    garment, each a fresh process: ``gst learn DATASET --target T --tune-for
    G`` (the model and its tuning for the garment) and ``gst transfer`` in
    mode field (the default) from that model file; then ``gst learn``'s
    default (the whole tuning table, every style's rows: no transfer from
    it tunes) and ``gst transfer`` from that model.  Also whether the two
    transfers wrote the same bytes."""
    import subprocess
    import tempfile

    from gst_filters.io.mesh import write_mesh

    gst = os.path.join(os.path.dirname(sys.executable), "gst")
    _, Vg, Fg = garment
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        g = os.path.join(tmp, "garment.ply")
        write_mesh(g, Vg, Fg)
        model = os.path.join(tmp, "model.npz")
        whole = os.path.join(tmp, "whole.npz")
        bodies = os.path.join(ROOT, "sample_projects", "bodies")

        def transfer(m, out):
            return [
                gst,
                "transfer",
                m,
                g,
                "--standard-body",
                os.path.join(bodies, "banana.ply"),
                "--target-body",
                os.path.join(bodies, f"{args.target}.ply"),
                "-o",
                os.path.join(tmp, out),
            ]

        runs = {
            "gst learn --tune-for": [gst, "learn", args.dataset, "--target", args.target, "--tune-for", g, "-o", model],
            "gst transfer": transfer(model, "out.ply"),
        }
        if args.whole_table:
            runs["gst learn (the whole table)"] = [gst, "learn", args.dataset, "--target", args.target, "-o", whole]
            runs["gst transfer (from it)"] = transfer(whole, "out_whole.ply")
        for name, cmd in runs.items():
            # a small process starts the command and reads its peak RSS
            # (a child forked from this large process would count this
            # process's pages until its exec)
            res = subprocess.run(
                [sys.executable, "-c", _PEAK_OF, *cmd], capture_output=True, text=True, stdin=subprocess.DEVNULL
            )
            if res.returncode != 0:
                raise SystemExit(f"{name}: {res.stderr.strip()}")
            peak, seconds = res.stdout.split()
            out[name] = (float(peak), float(seconds))
        if args.whole_table:
            with open(os.path.join(tmp, "out.ply"), "rb") as a, open(os.path.join(tmp, "out_whole.ply"), "rb") as b:
                out["same bytes"] = a.read() == b.read()
    return out


#: run argv[1:], print its peak RSS (MiB) and wall seconds
_PEAK_OF = """
import os, subprocess, sys, time
t0 = time.perf_counter()
p = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
_, status, usage = os.wait4(p.pid, 0)
if status:
    sys.exit(p.stderr.read().decode())
print(usage.ru_maxrss / 1024.0, time.perf_counter() - t0)
"""


def print_table(rows):
    head = ("case", "vertices", "correspondence", "factorisation", "solve", "collision", "total (s)")
    widths = [max(len(str(r[j])) for r in rows + [head]) for j in range(len(head))]
    fmt = " | ".join(f"{{:{w}}}" for w in widths)
    print(fmt.format(*head))
    print("-+-".join("-" * w for w in widths))
    for r in rows:
        print(fmt.format(*r))


def print_ratios(limits):
    print("ratio to the limit (<= 1 meets it):")
    for name, got, limit in limits:
        if got is not None:
            print(f"  {name}: {got:.3f} / {limit:g} = {got / limit:.2f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--bodies", type=int, default=20, help="target bodies of the size run")
    ap.add_argument("--pairs", type=int, default=20, help="training pairs (--synthetic)")
    ap.add_argument("--dataset", default=os.path.join(ROOT, "sample_projects", "dataset"))
    ap.add_argument("--target", default="apple", help="target body (dataset)")
    ap.add_argument("--synthetic", action="store_true", help="generated bodies and garments")
    ap.add_argument("--backend", default=None, help="sparse backend: auto, cholmod, splu")
    ap.add_argument("--no-field", dest="field", action="store_false", help="time mode mean only (not mode field too)")
    ap.add_argument(
        "--no-whole-table",
        dest="whole_table",
        action="store_false",
        help="skip gst learn's default (the whole tuning table, about a minute) and the transfer from it",
    )
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    Vs, F, Vt, pairs, garments, bodies, models, desc = (synthetic_data if args.synthetic else dataset_data)(args, rng)
    backend = resolve_backend(args.backend)
    print(
        f"{desc}; sparse backend {backend}; "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, {os.cpu_count()} CPUs"
    )
    kw = dict(backend=backend)
    model, learn_row = time_learning(Vs, Vt, F, pairs, args.runs)
    rows, inside, totals = [learn_row], {}, {}
    data = (Vs, F, Vt, pairs, garments)
    time_transfers("mean", model, data, args.runs, kw, rows, inside, totals)
    first, further = time_size_run(Vs, F, garments["18k"], bodies, models, args.runs, kw)
    rows.append(
        _row(
            f"size run 18k x {len(bodies)}",
            f"{garments['18k'][1].shape[0]}",
            "",
            "",
            "",
            "",
            f"first {first:.3f}, each further {further:.4f}",
        )
    )
    limit = time_limit(Vs, F, Vt, garments["78k"], args.runs, kw)
    rows.append(
        _row(
            "limit 78k: factorisation + solve + signed distance",
            f"{garments['78k'][1].shape[0]}",
            "",
            "",
            "",
            "",
            f"{limit:.3f}",
        )
    )
    further_field = None
    if args.field:  # mode field (the default), after the rest
        time_transfers("field", model, data, args.runs, kw, rows, inside, totals)
        first_f, further_field = time_size_run(Vs, F, garments["18k"], bodies, models, args.runs, kw, mode="field")
        rows.append(
            _row(
                f"size run 18k x {len(bodies)} (field)",
                f"{garments['18k'][1].shape[0]}",
                "",
                "",
                "",
                "",
                f"first {first_f:.3f}, each further {further_field:.4f}",
            )
        )
    print_table(rows)
    mem = peak_transfer_memory(args, garments["78k"]) if args.field and not args.synthetic else {}
    same = mem.pop("same bytes", None)
    print(
        "78k garment, mode field, each command a fresh process: "
        + ", ".join(f"{k} {v[0]:.0f} MiB peak RSS, {v[1]:.1f} s" for k, v in mem.items())
        + (
            ""
            if same is None
            else f"; the transfers from the two models {'wrote the same bytes' if same else 'DIFFER'} "
            "(the one from the whole table tuned nothing: its anchor length read from the table)"
        )
        + "; vertices > 1 mm inside the target body after each transfer: "
        + ", ".join(f"{k} {v}" for k, v in inside.items())
    )
    print_ratios(
        [
            ("learn", float(learn_row[-1]), 5.0),
            ("transfer 78k (mean)", totals.get("78k mean"), 1.0),
            ("transfer 78k (field)", totals.get("78k field"), 1.0),
            ("transfer 78k (field) / its limit", totals.get("78k field", 0.0) / limit if args.field else None, 1.25),
            ("transfer 18k (field)", totals.get("18k field"), 0.3),
            ("tune for the 78k garment", totals.get("tune 78k"), 2.0),
            ("each further body 18k (mean)", further, 0.05),
            ("each further body 18k (field)", further_field, 0.05),
            (
                "peak RSS, gst learn --tune-for the 78k garment (MiB)",
                mem.get("gst learn --tune-for", (None,))[0],
                1024.0,
            ),
            ("peak RSS, gst transfer of the 78k garment (MiB)", mem.get("gst transfer", (None,))[0], 1024.0),
            (
                "peak RSS, gst learn with the whole table (MiB)",
                mem.get("gst learn (the whole table)", (None,))[0],
                1024.0,
            ),
        ]
    )


if __name__ == "__main__":
    main()
