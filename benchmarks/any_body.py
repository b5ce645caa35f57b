"""Benchmark of issue 39's speed floors (a new body, a scan, a body from measurements).

Four cases in one run, each against its limit (the issue's floors, 2 cores):

1. **today's transfer**: the dataset's 18k garment (``--garment``, default
   ``dress_shift``, 17,988 vertices as draped) from the standard body to a
   dataset body (``--target``, default pear) in mode ``field`` with the
   per-pair model learned by ``fit_model`` on the standard/target training
   set *without the garment's style*, no tuning table (``fit_model`` makes
   none; the any-body model's per-pair models have none either, so the two
   transfers differ by the body only).  Timed: ``GarmentTransfer``
   construction + ``to_body``.
2. **a new body's transfer**: the same garment with a model for any body
   (``learn_any_body_model`` on every dataset body but the standard body
   and the new body, the garment's style left out) to a body it has never
   seen (``--new-body``, default hourglass: a baked family body, not in
   the sample dataset; where it is in the dataset it is left out of the
   family).  Timed the same way (a fresh copy of the model each run, so
   ``for_body``'s cache never answers).  The figure against the limit is
   the *extra* seconds beyond (1): the median over runs of (2) - (1), the
   two timed one after the other in each run.  Its parts, measured inside
   the same calls: ``for_body`` (the family weights, the synthesised
   displacements, the rest: checks and hashes), the field evaluation
   (``GarmentTransfer.field_displacement``, in both cases) and the rest
   lengths that a transfer with a model for any body ends with
   (:func:`gst_filters.rest_lengths.on_result`).  Limit 5 s, goal 1 s.
3. **fitting a 15k-vertex scan**: a family body (``--scan-body``, default
   plus) remeshed with pymeshlab's isotropic explicit remeshing to about
   ``--scan-vertices`` (15,000) vertices, cut and cluttered by
   ``make_scan`` (holes, a speck, an inner box; mm, y up, moved away);
   ``fit_scan_arrays`` with every other baked family body as a template
   (the scanned body is not among them).  Parts: the shape-space fit, the
   non-rigid fit, the untangling.  Limit 60 s.
4. **``gst body make``**: ``made_body`` of measurements no family body has
   (``--measurements``, default 163/95/84/110 cm).  Anny's start-up is its
   own row: the import of torch and anny (once a process, measured first)
   and the model's construction (``AnnyBodyModel()``, each call); the fit
   (``make_body``) and the facts (measuring the body) are the others.  The
   figure against the limit is import + the median ``made_body``, what the
   command does in a fresh process less Python's own start.  ``--cli``
   also times the command itself in a fresh process, once.  Skipped, with
   a note, where the ``body`` extra (torch, anny) is missing.

Imports (but Anny's, case 4), data preparation and learning are not
timed with the cases (learning is printed on its own row).  The transfers
take ``--warmup`` (default 1) untimed runs first; the scan fit and the
body make are timed from their first call.  Each figure is the median of
``--runs`` runs.  ``--cases`` picks the cases (``transfer,scan,make``).

    python benchmarks/any_body.py [--runs 3] [--dataset sample_projects/family_dataset]
        [--cases transfer,scan,make] [--cli]
"""

# ruff: noqa: E402  (the imports follow the sys.path entry of the checkout)
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections import defaultdict

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np

import gst_filters.bodies.register as register_mod
import gst_filters.io.bodies as bodies_mod
import gst_filters.transfer.any_body as any_body_mod
from gst_filters.bodies.synthetic_scan import make_scan
from gst_filters.dataset.read import read_dataset
from gst_filters.dataset.training import any_body_family, training_set_from_dataset
from gst_filters.errors import GSTError
from gst_filters.geometry.sparse_solve import resolve_backend
from gst_filters.io.bodies import FAMILY_BODIES, load_body, sample_body_path
from gst_filters.io.body_fit import fit_scan_arrays
from gst_filters.rest_lengths import REST_ITERATIONS, on_result
from gst_filters.transfer.any_body import learn_any_body_model
from gst_filters.transfer.garment import GarmentTransfer
from gst_filters.transfer.learn import fit_model

#: the issue's floors (seconds)
LIMIT_EXTRA, GOAL_EXTRA, LIMIT_SCAN, LIMIT_MAKE = 5.0, 1.0, 60.0, 40.0
CASES = ("transfer", "scan", "make")


def median(xs) -> float:
    return float(np.median(np.asarray(xs, dtype=np.float64)))


class Stopwatch:
    """Seconds spent inside wrapped callables (an instance's method or a
    module's function), summed per label while the wrapper is in place."""

    def __init__(self):
        self.seconds: dict = defaultdict(float)

    @contextlib.contextmanager
    def wrap(self, owner, name: str, label: str):
        own = name in vars(owner)
        orig = getattr(owner, name)

        def timed(*a, **kw):
            t0 = time.perf_counter()
            try:
                return orig(*a, **kw)
            finally:
                self.seconds[label] += time.perf_counter() - t0

        setattr(owner, name, timed)
        try:
            yield
        finally:
            if own:
                setattr(owner, name, orig)
            else:
                delattr(owner, name)


# --- data -------------------------------------------------------------------


def remesh(V, F, n_target: int):
    """pymeshlab isotropic explicit remeshing of (V, F) to about ``n_target``
    vertices (edge length from the area, corrected up to twice)."""
    import pymeshlab

    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    length = np.sqrt(2.0 * area / (np.sqrt(3.0) * n_target))
    for _ in range(3):
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(np.ascontiguousarray(V), np.ascontiguousarray(F, dtype=np.int32)))
        ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(length), iterations=6)
        m = ms.current_mesh()
        n = m.vertex_number()
        if abs(n - n_target) < 0.03 * n_target:
            break
        length *= np.sqrt(n / n_target)
    return np.asarray(m.vertex_matrix(), dtype=np.float64), np.asarray(m.face_matrix(), dtype=np.int64)


def transfer_data(args):
    """Both transfers' inputs, the per-pair and the any-body model (learned
    here, timed on their own) and a description."""
    ds = read_dataset(args.dataset)
    std = ds.standard_body
    if args.garment not in ds.garments or std not in ds.garments[args.garment]:
        raise SystemExit(f"{args.dataset}: no garment '{args.garment}' on the standard body {std}")
    Vs, F = ds.bodies[std]
    Vg, Fg = ds.garments[args.garment][std]
    t0 = time.perf_counter()
    pair_model = fit_model(training_set_from_dataset(ds, args.target), exclude=args.garment)
    t_pair = time.perf_counter() - t0
    Vt = ds.bodies[args.target][0]
    if args.new_body in ds.bodies:
        V_new, F_new = ds.bodies[args.new_body]
        where = "in the dataset, left out of the family"
    else:
        V_new, F_new = load_body(args.new_body)
        where = "not in the dataset"
    if not np.array_equal(F_new, F):
        raise SystemExit(f"new body {args.new_body}: not on the standard body's topology")
    family = {
        b: (V, [p for p in pairs if p[0] != args.garment])
        for b, (V, pairs) in any_body_family(ds, exclude=(args.new_body,)).items()
    }
    t0 = time.perf_counter()
    any_model = learn_any_body_model(Vs, F, family)
    t_any = time.perf_counter() - t0
    desc = (
        f"{args.dataset}: {std} -> {args.target} ({len(pair_model.style_names)} styles, "
        f"{args.garment} left out); garment {args.garment} {Vg.shape[0]} vertices, {Fg.shape[0]} faces; "
        f"field samples {pair_model.field_points.shape[0]}; any-body family {', '.join(sorted(family))} "
        f"({len(any_model.style_names)} styles, {any_model.displacements.shape[1]} samples); "
        f"new body {args.new_body} ({where})"
    )
    learn = {"per-pair model (fit_model)": t_pair, "any-body model (learn_any_body_model)": t_any}
    return (Vs, F, Vg, Fg, Vt, V_new), pair_model, any_model, learn, desc


def scan_data(args):
    """The synthetic scan and the template names (every baked family body
    but the scanned one)."""
    V, F = load_body(args.scan_body)
    Vr, Fr = remesh(V, F, args.scan_vertices)
    Vscan, Fscan, facts = make_scan(Vr, Fr, units="mm", up="y")
    names = tuple(n for n in FAMILY_BODIES if n != args.scan_body and sample_body_path(n).is_file())
    return Vscan, Fscan, facts, names


# --- the cases ----------------------------------------------------------------


def one_transfer(data, model, any_body: bool):
    """``(total seconds, parts, stats)`` of one GarmentTransfer + to_body."""
    Vs, F, Vg, Fg, Vt, V_new = data
    sw = Stopwatch()
    with contextlib.ExitStack() as stack:
        if any_body:
            model = dataclasses.replace(model)  # a fresh copy: for_body's cache is empty
            stack.enter_context(sw.wrap(model, "for_body", "for_body"))
            stack.enter_context(sw.wrap(any_body_mod, "body_weights", "weights"))
            stack.enter_context(sw.wrap(model, "_displacements", "displacements"))
        t0 = time.perf_counter()
        gt = GarmentTransfer(Vs, F, Vg, Fg)
        stack.enter_context(sw.wrap(gt, "field_displacement", "field"))
        r = gt.to_body(V_new if any_body else Vt, model=model, mode="field")
        if any_body:  # (as `gst transfer` and the Apply filter do with a model for any body)
            t1 = time.perf_counter()
            on_result(r, Vg, Fg, V_new, F, iterations=REST_ITERATIONS, clearance=0.003, neighbours=gt.neighbours)
            sw.seconds["rest_lengths"] = time.perf_counter() - t1
        total = time.perf_counter() - t0
    parts = dict(sw.seconds)
    parts.update(
        construction=gt.timings["correspondence"] + gt.timings["assembly"],
        factorisation=r.timings["factorisation"],
        collision=r.timings["collision"],
    )
    return total, parts, r.stats


def time_transfers(data, pair_model, any_model, runs: int, warmup: int):
    """Medians of both transfers, their parts and of the per-run extra."""
    today, new, extra = defaultdict(list), defaultdict(list), []
    stats = {}
    for i in range(warmup + runs):
        t1, p1, _ = one_transfer(data, pair_model, False)
        t2, p2, stats = one_transfer(data, any_model, True)
        if i >= warmup:
            for acc, t, p in ((today, t1, p1), (new, t2, p2)):
                acc["total"].append(t)
                for k, v in p.items():
                    acc[k].append(v)
            extra.append(t2 - t1)
    med = lambda acc: {k: median(v) for k, v in acc.items()}  # noqa: E731
    return med(today), med(new), median(extra), stats


def time_scan(Vscan, Fscan, names, runs: int):
    """Medians of fit_scan_arrays and its parts, and the last report."""
    acc, report = defaultdict(list), {}
    for _ in range(runs):
        sw = Stopwatch()
        with contextlib.ExitStack() as stack:
            for fn, label in (
                ("fit_shape_space", "shape space"),
                ("fit_nonrigid", "non-rigid"),
                ("untangle", "untangle"),
            ):
                stack.enter_context(sw.wrap(register_mod, fn, label))
            t0 = time.perf_counter()
            _, _, _, report = fit_scan_arrays(Vscan, Fscan, names=names, what="benchmark scan")
            acc["total"].append(time.perf_counter() - t0)
        for k in ("shape space", "non-rigid", "untangle"):
            acc[k].append(sw.seconds[k])
    return {k: median(v) for k, v in acc.items()}, report


def time_make(targets: dict, runs: int):
    """``(import seconds, medians, facts)`` of made_body, or None without the body extra."""
    t0 = time.perf_counter()
    try:
        import anny  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        return None
    t_import = time.perf_counter() - t0
    acc, facts = defaultdict(list), {}
    for _ in range(runs):
        sw = Stopwatch()
        with sw.wrap(bodies_mod, "AnnyBodyModel", "start-up"), sw.wrap(bodies_mod, "make_body", "fit"):
            t0 = time.perf_counter()
            _, facts = bodies_mod.made_body(targets)
            total = time.perf_counter() - t0
        acc["total"].append(total)
        acc["start-up"].append(sw.seconds["start-up"])
        acc["fit"].append(sw.seconds["fit"])
        acc["facts"].append(total - sw.seconds["start-up"] - sw.seconds["fit"])
    return t_import, {k: median(v) for k, v in acc.items()}, facts


def time_cli(targets: dict) -> float:
    """Wall seconds of ``gst body make`` in a fresh process (once)."""
    gst = shutil.which("gst", path=os.path.dirname(sys.executable)) or shutil.which("gst")
    if gst is None:
        raise SystemExit("--cli: no gst command beside this Python")
    with tempfile.TemporaryDirectory(prefix="gst-bench-") as td:
        cmd = [gst, "body", "make", "-o", os.path.join(td, "made.ply")]
        for k in ("height", "bust", "waist", "hip"):
            cmd += [f"--{k}", f"{targets[k]:g}"]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0


# --- the table ----------------------------------------------------------------


def machine_line() -> str:
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            cpu = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), cpu)
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    return (
        f"machine: {cpu}, {os.cpu_count()} CPUs, load average {load}; Python {platform.python_version()}, "
        f"numpy {np.__version__}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}; "
        f"sparse backend {resolve_backend(None)}"
    )


def fmt_row(case, seconds, limit=None, goal=None):
    if seconds is None:
        return (case, "", "", "")
    s = f"{seconds:.3f}"
    if limit is None:
        return (case, s, "", "")
    ratio = f"{seconds / limit:.2f}" + (f" (goal {goal:g} s: {seconds / goal:.2f})" if goal else "")
    return (case, s, f"{limit:g}" + (f" (goal {goal:g})" if goal else ""), ratio)


def print_table(rows) -> None:
    head = ("case", "seconds", "limit (s)", "ratio")
    widths = [max(len(r[j]) for r in rows + [head]) for j in range(4)]
    line = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    print(line(head))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in rows:
        print(line(r))


def transfer_rows(today, new, extra) -> list:
    rows = [
        fmt_row("today's transfer: construction + to_body (per-pair model)", today["total"]),
        fmt_row("  construction (correspondence, assembly)", today["construction"]),
        fmt_row("  field evaluation", today["field"]),
        (
            "  factorisation / collision",
            f"{today['factorisation']:.3f} / {today['collision']:.3f}",
            "",
            "",
        ),
        fmt_row("a new body's transfer: construction + to_body (any-body model)", new["total"]),
        fmt_row("  for_body", new["for_body"]),
        fmt_row("    family weights", new["weights"]),
        fmt_row("    displacements", new["displacements"]),
        fmt_row("    the rest (checks, hashes, nearest body)", new["for_body"] - new["weights"] - new["displacements"]),
        fmt_row("  field evaluation", new["field"]),
        fmt_row("  rest lengths (gst_filters.rest_lengths)", new["rest_lengths"]),
        (
            "  factorisation / collision",
            f"{new['factorisation']:.3f} / {new['collision']:.3f}",
            "",
            "",
        ),
        fmt_row("extra beyond today's (median of per-run differences)", extra, LIMIT_EXTRA, GOAL_EXTRA),
    ]
    return rows


def run_transfer(args, rows) -> None:
    data, pair_model, any_model, learn, desc = transfer_data(args)
    print(desc)
    today, new, extra, stats = time_transfers(data, pair_model, any_model, args.runs, args.warmup)
    ab = stats.get("any_body", {})
    print(
        f"new body's weights: {ab.get('family_weights')}, nearest family body {ab.get('nearest_family_body')} "
        f"({ab.get('nearest_family_rms_mm')} mm RMS), outside the span {ab.get('outside_span')}; "
        f"vertices > 1 mm inside the new body: {stats.get('inside_1mm')}"
    )
    rows += [fmt_row(f"learn {k} (not timed with the transfer)", v) for k, v in learn.items()]
    rows += transfer_rows(today, new, extra)


def run_scan(args, rows) -> None:
    Vscan, Fscan, facts, names = scan_data(args)
    print(
        f"scan: {args.scan_body} remeshed to {facts['body_vertices']} vertices, {Vscan.shape[0]} with the strays, "
        f"{Fscan.shape[0]} faces, {facts['holes']} holes, mm, y up; {len(names)} templates (not {args.scan_body})"
    )
    med, rep = time_scan(Vscan, Fscan, names, args.runs)
    fe = rep["fit_error"]["scan_to_body"]
    print(
        f"scan fit: scan-to-body mean {fe['mean_mm']:.2f} mm, p95 {fe['p95_mm']:.2f} mm; "
        f"self-intersecting faces after {rep.get('self_intersecting_faces')}"
    )
    rows += [
        fmt_row(f"fit a {Vscan.shape[0]}-vertex scan (fit_scan_arrays)", med["total"], LIMIT_SCAN),
        fmt_row("  shape-space fit", med["shape space"]),
        fmt_row("  non-rigid fit", med["non-rigid"]),
        fmt_row("  untangle", med["untangle"]),
        fmt_row(
            "  the rest (checks, templates read, fit error, measures)",
            med["total"] - med["shape space"] - med["non-rigid"] - med["untangle"],
        ),
    ]


def run_make(args, rows) -> None:
    h, b, w, p = (float(x) for x in args.measurements.split("/"))
    targets = {"height": h, "bust": b, "waist": w, "hip": p}
    got = time_make(targets, args.runs)
    if got is None:
        print("gst body make: skipped, the 'body' extra (torch, anny) is not installed")
        rows.append(("gst body make: skipped (no 'body' extra)", "", f"{LIMIT_MAKE:g}", ""))
        return
    t_import, med, facts = got
    m = facts["measurements_cm"]
    print(
        f"made body {args.measurements} cm: height {m['height']:.2f} bust {m['bust']:.2f} waist {m['waist']:.2f} "
        f"hip {m['hip']:.2f} (max error {facts['max_error_cm']:.2f} cm), {facts['evaluations']} evaluations"
    )
    rows += [
        fmt_row(f"gst body make {args.measurements}: import + made_body", t_import + med["total"], LIMIT_MAKE),
        fmt_row("  Anny start-up: import torch + anny (once a process)", t_import),
        fmt_row("  Anny start-up: AnnyBodyModel()", med["start-up"]),
        fmt_row("  fit (make_body)", med["fit"]),
        fmt_row("  facts (measure)", med["facts"]),
    ]
    if args.cli:
        rows.append(fmt_row("gst body make, the command in a fresh process (once)", time_cli(targets), LIMIT_MAKE))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1, help="untimed transfer runs first")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated: " + ", ".join(CASES))
    ap.add_argument("--dataset", default=os.path.join(ROOT, "sample_projects", "dataset"))
    ap.add_argument("--garment", default="dress_shift")
    ap.add_argument("--target", default="pear", help="today's transfer's target body (dataset)")
    ap.add_argument("--new-body", default="hourglass", help="a body the any-body model never saw (name or file)")
    ap.add_argument("--scan-body", default="plus", help="the family body the scan is made of")
    ap.add_argument("--scan-vertices", type=int, default=15000)
    ap.add_argument("--measurements", default="163/95/84/110", help="height/bust/waist/hip (cm)")
    ap.add_argument("--cli", action="store_true", help="also time `gst body make` in a fresh process")
    args = ap.parse_args(argv)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    unknown = sorted(set(cases) - set(CASES))
    if unknown:
        ap.error(f"--cases: unknown {', '.join(unknown)}; valid: {', '.join(CASES)}")
    if args.runs < 1 or args.warmup < 0:
        ap.error("--runs must be >= 1 and --warmup >= 0")
    print(machine_line())
    print(
        f"median of {args.runs} run(s)"
        + (f"; the transfers after {args.warmup} warm-up run(s)" if "transfer" in cases else "")
    )
    rows: list = []
    for case, fn in (("transfer", run_transfer), ("scan", run_scan), ("make", run_make)):
        if case in cases:
            try:
                fn(args, rows)
            except GSTError as e:  # a bad dataset, body or setting: one line
                raise SystemExit(f"error: {e}") from None
    print()
    print_table(rows)
    print(machine_line().replace("machine:", "machine (at the end):"))


if __name__ == "__main__":
    main()
