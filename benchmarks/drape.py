"""Drape benchmark: our drape of a library garment on the standard sample body
(median of --repeats runs, stage breakdown), and one smaller garment draped
both by ours and by NVIDIA Newton's VBD cloth solver on the CPU, side by side.

    python benchmarks/drape.py [--style tshirt_classic] [--vertices 20000]
                               [--repeats 3] [--vbd-vertices 5000] [--no-newton]

Limit to report: the ~20k-vertex drape to rest in <= 45 s (median; goal 30 s) on a
2-core machine, every gate passed; the ratio is printed.
The timed drape uses the drape's defaults, the coarse start included (the
garment draped first at 1/8 of its vertices and started from that;
``--coarse-vertices 0`` times the drape from the placement); its table has
the coarse level's time as a stage.  The comparison with Newton starts both
solvers from the same placement (no coarse start).

Newton (``pip install newton``, the optional ``bench`` extra; benchmark-only,
never needed by the package) runs the same placed pattern: the flat pattern as
each triangle's rest shape, the body mesh as a static collider, the same
gravity, cloth density, stretch / bending / seam stiffness numbers, the seams
as zero-rest-length springs, and the same simulated time as our drape used
(capped by --vbd-max-seconds). Warp's CPU kernels are single-threaded and
the first run compiles them (cached in WARP_CACHE_PATH); that compile is
timed separately. Both columns are measured with the same functions: seam
gap (largest distance of a seam pair, before our weld), penetration (deepest
vertex inside the body by the exact signed distance, open3d), max stretch
(largest singular value of each triangle's 2D deformation against the
pattern's rest shape). Nothing is hard-coded: every number is measured.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from gst_filters.drape.contact import BodySDF  # noqa: E402
from gst_filters.drape.params import DrapeParams  # noqa: E402
from gst_filters.drape.pd_terms import deformation_singular_values, rest_frames  # noqa: E402
from gst_filters.drape.placed import weld_map  # noqa: E402
from gst_filters.drape.solver import drape  # noqa: E402
from gst_filters.io.bodies import load_body  # noqa: E402
from gst_filters.io.pattern_files import resolve_pattern  # noqa: E402
from gst_filters.patterns import (  # noqa: E402
    add_coarse_levels,
    edge_length_for_vertex_count,
    mesh_pattern,
    place_pattern,
)
from gst_filters.patterns.panel_mesh import COARSE_VERTICES  # noqa: E402
from gst_filters.self_intersection import self_intersecting_faces  # noqa: E402

STAGES = ("body_sdf", "coarse", "factor", "sew", "settle", "gates", "total")


def placed_garment(style, n_vertices, BV, BF, coarse_vertices=0):
    """The style triangulated to about ``n_vertices`` and placed on the body
    (with the coarse start's levels down to ``coarse_vertices``; 0: none).

    Where the placement of that triangulation fails (a vertex left inside
    the body), nearby vertex counts (+-2 %, +-4 %, ...) are tried and the
    table says so."""
    from gst_filters.errors import BadMeshError

    pattern = resolve_pattern(style)
    errors = []
    for k in (0, 1, -1, 2, -2, 3, -3):
        n = int(round(n_vertices * (1 + 0.02 * k)))
        h = edge_length_for_vertex_count(pattern, n)
        mesh = add_coarse_levels(pattern, mesh_pattern(pattern, h), coarse_vertices)
        try:
            placed = place_pattern(pattern, BV, BF, mesh=mesh)
        except BadMeshError as exc:
            errors.append(f"{n}: {exc}")
            print(f"placement failed at {n} target vertices ({exc}); trying another count", file=sys.stderr, flush=True)
            continue
        if errors:
            print(
                f"note: placement of {style} failed at "
                + "; ".join(errors)
                + f"; benchmarked at {n} target vertices instead"
            )
        return placed
    raise SystemExit(f"error: placement of {style} failed at every count tried: " + "; ".join(errors))


def measures(X, F, placed, sdf, X_pattern=None):
    """Seam gap (m, on unwelded positions), penetration (m), max stretch.

    ``X`` are positions of the pattern's (unwelded) vertices; ``F`` the
    pattern's faces."""
    Dinv, _ = rest_frames(placed.rest_uv, placed.faces)
    smax, _ = deformation_singular_values(X, placed.faces, Dinv)
    sp = placed.seam_pairs
    gap = float(np.linalg.norm(X[sp[:, 0]] - X[sp[:, 1]], axis=1).max()) if len(sp) else 0.0
    d = sdf.exact_signed_distance(X)
    return {
        "seam_gap_mm": gap * 1000,
        "penetration_mm": max(0.0, -float(d.min())) * 1000,
        "max_stretch": float(smax.max()),
    }


def ours(placed, BV, BF, prm, sdf=None):
    t0 = time.perf_counter()

    def progress(phase, step, info):
        if step % 500 == 0:
            print(
                f"    {phase} step {step}: "
                + ", ".join(f"{k} {v:.4g}" for k, v in info.items())
                + f" ({time.perf_counter() - t0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )

    res = drape(
        placed,
        BV,
        BF,
        prm,
        sdf=sdf,
        self_intersections=self_intersecting_faces,
        raise_on_failure=False,
        progress=progress,
    )
    wall = time.perf_counter() - t0
    s = res.stats["seconds"]
    st = {
        "body_sdf": s.get("body_sdf", 0.0),
        "coarse": s.get("coarse", 0.0),
        "factor": s.get("factor_sew", 0.0) + s.get("factor_settle", 0.0),
        "sew": s.get("sew", 0.0),
        "settle": s.get("settle", 0.0),
        "gates": s.get("gates", 0.0),
        "total": wall,
    }
    return res, st


def run_ours_repeats(style, n, repeats, BV, BF, prm, coarse_vertices):
    placed = placed_garment(style, n, BV, BF, coarse_vertices if prm.coarse_start else 0)
    chain = [len(q.placed) for q in placed.levels()[1:]]
    print(
        f"ours: {style} at {len(placed.placed)} pattern vertices, {len(placed.faces)} faces, "
        f"coarse start from {chain or 'none'}, "
        f"{repeats} runs (the body SDF is rebuilt in each run)",
        file=sys.stderr,
        flush=True,
    )
    runs = []
    for i in range(repeats):
        res, st = ours(placed, BV, BF, prm)
        runs.append((res, st))
        print(
            f"  run {i + 1}: {st['total']:.1f} s, status {res.status}"
            + (f" ({'; '.join(res.failures)})" if res.failures else ""),
            file=sys.stderr,
            flush=True,
        )
    med = {k: statistics.median(st[k] for _, st in runs) for k in STAGES}
    res = runs[0][0]
    print()
    print(
        f"## our drape: {style}, {res.stats['vertices']} vertices (welded), {res.stats['faces']} faces, "
        f"body banana, median of {repeats}; coarse start from "
        + (" -> ".join(f"{c} pattern vertices" for c in chain) if chain else "none")
    )
    print()
    print("| stage | median s | " + " | ".join(f"run {i + 1}" for i in range(repeats)) + " |")
    print("|---|---:|" + "---:|" * repeats)
    for k in STAGES:
        print(f"| {k} | {med[k]:.2f} | " + " | ".join(f"{st[k]:.2f}" for _, st in runs) + " |")
    print(
        "| sew / settle steps | | "
        + " | ".join(f"{r.stats['sew_steps']} / {r.stats['settle_steps']}" for r, _ in runs)
        + " |"
    )
    if chain:
        print(
            "| coarse levels' sew / settle steps | | "
            + " | ".join(
                ", ".join(f"{c['sew_steps']} / {c['settle_steps']}" for c in _coarse_levels(r.stats)) for r, _ in runs
            )
            + " |"
        )
    print(
        "| ms per step (sew + settle) | | "
        + " | ".join(
            f"{1000 * (st['sew'] + st['settle']) / max(1, r.stats['sew_steps'] + r.stats['settle_steps']):.1f}"
            for r, st in runs
        )
        + " |"
    )
    print("| status | | " + " | ".join(r.status for r, _ in runs) + " |")
    if res.failures:
        print()
        print("failures (run 1): " + "; ".join(res.failures))
    print()
    limit, goal = 45.0, 30.0
    print(
        f"limit: median total {med['total']:.1f} s / {limit:.0f} s = {med['total'] / limit:.2f} "
        f"({'met' if med['total'] <= limit else 'NOT met'}; goal {goal:.0f} s: {med['total'] / goal:.2f}) "
        f"on {os.cpu_count()} CPU cores"
    )
    return med


def _coarse_levels(stats):
    out, c = [], stats.get("coarse")
    while c:
        out.append(c)
        c = c.get("coarse")
    return out


# ---------------------------------------------------------------------------
# Newton VBD
def _newton_model(placed, BV, BF, prm, newton, wp):
    """Newton's model of the placed pattern: the flat pattern as each
    triangle's rest shape, the body a static collider, the seams
    zero-rest-length springs, our material numbers."""
    dev = "cpu"
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -prm.gravity))
    builder.default_shape_cfg.ke = 1.0e4
    builder.default_shape_cfg.kd = 1.0e-2
    builder.default_shape_cfg.mu = prm.friction
    body = newton.Mesh(np.asarray(BV, np.float32), np.asarray(BF, np.int32).ravel(), compute_inertia=False)
    builder.add_shape_mesh(body=-1, mesh=body)
    X0 = np.asarray(placed.placed, np.float64)
    Fp = np.asarray(placed.faces, np.int64)
    builder.add_cloth_mesh(
        pos=wp.vec3(0.0, 0.0, 0.0),
        rot=wp.quat_identity(),
        scale=1.0,
        vel=wp.vec3(0.0, 0.0, 0.0),
        vertices=[wp.vec3(*p) for p in X0],
        indices=Fp.ravel().tolist(),
        density=prm.density,
        tri_ke=prm.stretch_stiffness,
        tri_ka=prm.stretch_stiffness,
        tri_kd=1.0e-3,
        edge_ke=prm.bend_stiffness,
        edge_kd=1.0e-4,
        particle_radius=prm.thickness / 2,
    )
    nt = len(builder.tri_indices)
    if nt != len(Fp):
        raise RuntimeError(f"Newton dropped {len(Fp) - nt} degenerate triangles")
    # the flat pattern is the rest shape (not the curved placement)
    Dinv, area = rest_frames(placed.rest_uv, Fp)
    builder.tri_poses = [m.tolist() for m in Dinv]
    builder.tri_areas = [float(a) for a in area]
    mass = np.zeros(len(X0))
    for k in range(3):
        np.add.at(mass, Fp[:, k], prm.density * area / 3.0)
    builder.particle_mass = mass.tolist()
    E = np.asarray(builder.edge_indices, np.int64)
    builder.edge_rest_angle = [0.0] * len(E)
    builder.edge_rest_length = np.linalg.norm(placed.rest_uv[E[:, 2]] - placed.rest_uv[E[:, 3]], axis=1).tolist()
    # seams: zero-rest-length springs
    s0 = len(builder.spring_rest_length)
    for a, b in placed.seam_pairs:
        builder.add_spring(int(a), int(b), prm.seam_stiffness, 1.0e-2, control=0.0)
    builder.spring_rest_length[s0:] = [0.0] * len(placed.seam_pairs)
    builder.color(include_bending=True)
    model = builder.finalize(device=dev)
    model.soft_contact_ke = 1.0e4
    model.soft_contact_kd = 1.0e-2
    model.soft_contact_mu = prm.friction
    return model


def newton_drape(placed, BV, BF, prm, sim_seconds, self_contact=False, log=print):
    """Drape ``placed`` with Newton's SolverVBD on the CPU. Returns
    (positions of the pattern vertices, seconds of simulation, seconds of
    set-up and first-call kernel compile, info)."""
    import newton
    import warp as wp

    wp.config.quiet = True
    t0 = time.perf_counter()
    model = _newton_model(placed, BV, BF, prm, newton, wp)
    pipeline = newton.CollisionPipeline(model, broad_phase="nxn", soft_contact_gap=prm.clearance + prm.thickness)
    solver = newton.solvers.SolverVBD(
        model,
        iterations=10,
        particle_enable_self_contact=self_contact,
        particle_self_contact_radius=prm.thickness / 2 if self_contact else None,
        particle_self_contact_margin=prm.thickness if self_contact else None,
        collision_pipeline=pipeline,
    )
    s_a, s_b = model.state(), model.state()
    control = model.control()
    sub_dt = 1.0 / 600.0  # 60 frames/s x 10 substeps, as Newton's cloth examples
    # first step: compiles (or loads) the kernels
    s_a.clear_forces()
    solver.step(s_a, s_b, control, None, sub_dt)
    s_a, s_b = s_b, s_a
    setup = time.perf_counter() - t0
    n_steps = max(1, int(round(sim_seconds / sub_dt))) - 1
    log(
        f"  newton: {len(placed.placed)} particles, {len(placed.seam_pairs)} seam springs, set-up + compile "
        f"{setup:.1f} s; simulating {sim_seconds:.2f} s ({n_steps + 1} substeps of {sub_dt * 1000:.3f} ms, "
        f"10 iterations)"
    )
    t1 = time.perf_counter()
    for i in range(n_steps):
        s_a.clear_forces()
        solver.step(s_a, s_b, control, None, sub_dt)
        s_a, s_b = s_b, s_a
        if (i + 1) % 300 == 0:
            log(f"  newton: {(i + 2) * sub_dt:.2f} s simulated, {time.perf_counter() - t1:.0f} s wall")
    X = s_a.particle_q.numpy().astype(np.float64)
    sim = time.perf_counter() - t1
    return (
        X,
        sim,
        setup,
        {
            "substeps": n_steps + 1,
            "substep_s": sub_dt,
            "self_contact": self_contact,
            "finite": bool(np.isfinite(X).all()),
        },
    )


def _vbd_column(placed, BV, BF, prm, sim_seconds, sdf, args):
    """Newton VBD's column of the comparison (None where it did not run)
    and why not."""
    col_vbd = None
    why = None
    if args.no_newton:
        why = "Newton VBD: skipped (--no-newton)"
    else:
        try:
            import warp

            warp.config.quiet = True  # before newton initialises warp
            import newton  # noqa: F401
        except Exception as exc:  # noqa: BLE001
            why = f"Newton VBD: not available ({type(exc).__name__}: {exc}); pip install newton (the 'bench' extra)"
        if why is None:
            try:
                X, sim, setup, info = newton_drape(
                    placed,
                    BV,
                    BF,
                    prm,
                    sim_seconds,
                    self_contact=args.vbd_self_contact,
                    log=lambda m: print(m, file=sys.stderr, flush=True),
                )
                if not info["finite"]:
                    why = "Newton VBD: ran but its positions are not finite (the simulation blew up)"
                else:
                    col_vbd = {
                        "time": sim,
                        "setup": setup,
                        **measures(X, placed.faces, placed, sdf),
                        "sim": info["substeps"] * info["substep_s"],
                        "steps": info["substeps"],
                    }
            except Exception as exc:  # noqa: BLE001
                import traceback

                traceback.print_exc(file=sys.stderr)
                first = str(exc).splitlines()[0] if str(exc) else ""
                why = f"Newton VBD: does not work here on the CPU ({type(exc).__name__}: {first})"
    return col_vbd, why


def compare(style, n, BV, BF, prm, args):
    # both solvers start from the same placement: no coarse start here
    prm = dataclasses.replace(prm, coarse_start=False)
    placed = placed_garment(style, n, BV, BF, 0)
    t0 = time.perf_counter()
    sdf = BodySDF(BV, BF, spacing=prm.sdf_spacing)
    sdf_s = time.perf_counter() - t0
    print(f"compare: {style} at {len(placed.placed)} pattern vertices", file=sys.stderr, flush=True)
    res, st = ours(placed, BV, BF, prm, sdf=sdf)
    # our result is welded: expand back to the pattern's vertices
    w = weld_map(len(placed.placed), placed.seam_pairs)
    m_ours = measures(res.V[w], placed.faces, placed, sdf)
    m_ours["seam_gap_mm"] = res.stats["gates"]["seam_gap_before_weld_m"] * 1000  # before the weld
    steps = res.stats["sew_steps"] + res.stats["settle_steps"]
    sim_ours = steps * prm.dt
    sim_vbd = min(sim_ours, args.vbd_max_seconds)
    col_vbd, why = _vbd_column(placed, BV, BF, prm, sim_vbd, sdf, args)
    print()
    print(f"## ours vs Newton VBD (CPU): {style}, {len(placed.placed)} pattern vertices, body banana")
    print()
    rows = [
        ("drape wall time s (excl. set-up)", f"{st['total'] - st['body_sdf']:.1f}", lambda c: f"{c['time']:.1f}"),
        ("set-up s (our body SDF / Newton build + kernel compile)", f"{sdf_s:.1f}", lambda c: f"{c['setup']:.1f}"),
        ("simulated time s", f"{sim_ours:.2f}", lambda c: f"{c['sim']:.2f}"),
        (
            "substeps",
            f"{steps} x {prm.dt * 1000:.1f} ms, {prm.iterations} it",
            lambda c: f"{c['steps']} x 1.667 ms, 10 it",
        ),
        (
            "ms per substep",
            f"{1000 * (st['sew'] + st['settle']) / max(1, steps):.1f}",
            lambda c: f"{1000 * c['time'] / max(1, c['steps']):.1f}",
        ),
        ("self-contact", "yes" if prm.self_collision else "no", lambda c: "yes" if args.vbd_self_contact else "no"),
        ("seam gap mm", f"{m_ours['seam_gap_mm']:.2f}", lambda c: f"{c['seam_gap_mm']:.2f}"),
        ("penetration mm", f"{m_ours['penetration_mm']:.2f}", lambda c: f"{c['penetration_mm']:.2f}"),
        ("max stretch", f"{m_ours['max_stretch']:.3f}", lambda c: f"{c['max_stretch']:.3f}"),
        ("status", res.status, lambda c: "n/a (no gates)"),
    ]
    print("| | ours | Newton VBD |")
    print("|---|---:|---:|")
    for name, a, fb in rows:
        print(f"| {name} | {a} | {fb(col_vbd) if col_vbd else 'n/a'} |")
    if res.failures:
        print()
        print("our failures: " + "; ".join(res.failures))
    if why:
        print()
        print(why)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--style", default="tshirt_classic")
    ap.add_argument("--vertices", type=int, default=20000, help="garment size of the timed drape")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--vbd-vertices", type=int, default=5000, help="garment size of the comparison")
    ap.add_argument(
        "--vbd-max-seconds",
        type=float,
        default=2.0,
        help="cap on Newton's simulated time (else: as long as our drape simulated)",
    )
    ap.add_argument("--vbd-self-contact", action="store_true", help="enable VBD's cloth self-contact")
    ap.add_argument(
        "--max-settle-steps",
        type=int,
        default=None,
        help="our settle step cap (default: DrapeParams'); lower it to bound a failing drape",
    )
    ap.add_argument(
        "--max-sew-steps",
        type=int,
        default=None,
        help="our sew step cap (default: DrapeParams'); lower it to bound a failing drape",
    )
    ap.add_argument(
        "--coarse-vertices",
        type=int,
        default=COARSE_VERTICES,
        help="the timed drape's coarse start (docs/drape.md; 0: off, the garment sews from its "
        "placement); the comparison with Newton always starts from the placement",
    )
    ap.add_argument("--no-newton", action="store_true")
    ap.add_argument("--skip-timing", action="store_true", help="only the comparison")
    ap.add_argument("--skip-compare", action="store_true", help="only the timed drape")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    caps = {}
    if args.max_settle_steps is not None:
        caps["max_settle_steps"] = args.max_settle_steps
    if args.max_sew_steps is not None:
        caps["max_sew_steps"] = args.max_sew_steps
    if args.coarse_vertices < 0:
        ap.error("--coarse-vertices must be >= 0")
    prm = DrapeParams(**caps, coarse_start=args.coarse_vertices > 0)
    BV, BF = load_body("banana")
    print(
        f"# drape benchmark ({os.cpu_count()} CPU cores; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}; "
        f"step caps: sew {prm.max_sew_steps}, settle {prm.max_settle_steps}"
        + (" (lowered: the times below are of capped drapes)" if caps else "")
        + ")"
    )
    if not args.skip_timing:
        run_ours_repeats(args.style, args.vertices, args.repeats, BV, BF, prm, args.coarse_vertices)
    if not args.skip_compare:
        compare(args.style, args.vbd_vertices, BV, BF, prm, args)


if __name__ == "__main__":
    main()
