"""Sewing patterns: triangulation and placement of every library style on
every sample body; prints a table (vertex counts, triangle quality, seam
pairs, placement clearance, pymeshlab self-intersections, timings).

    python benchmarks/patterns.py [--edge-length-cm 1.5] [--styles a,b]
    python benchmarks/patterns.py --targets     # the paper's vertex counts
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import pymeshlab  # noqa: E402

from gst_filters.io.bodies import SAMPLE_BODIES, load_body  # noqa: E402
from gst_filters.patterns.frame import body_frame  # noqa: E402
from gst_filters.patterns.library import garment_ease, library_pattern, sizing, style_names  # noqa: E402
from gst_filters.patterns.panel_mesh import edge_length_for_vertex_count, mesh_pattern  # noqa: E402
from gst_filters.patterns.place import place_pattern  # noqa: E402


def self_intersections(V, F):
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F))
    ms.compute_selection_by_self_intersections_per_face()
    return ms.current_mesh().selected_face_number()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--edge-length-cm", type=float, default=1.5)
    ap.add_argument("--styles", default="")
    ap.add_argument("--targets", action="store_true")
    a = ap.parse_args()
    bodies = {n: load_body(n) for n in SAMPLE_BODIES}
    frames = {n: body_frame(*bodies[n], what=n) for n in SAMPLE_BODIES}
    S = sizing(frames)
    if a.targets:
        print(
            f"{'style':18s} {'target':>7s} {'h cm':>6s} {'verts':>7s} {'min ang':>7s} "
            f"{'p01 ang':>7s} {'edge/h':>6s} {'mesh s':>6s} {'place s':>7s} {'selfint':>7s}"
        )
        for style, n in (("tshirt_classic", 11000), ("dress_shift", 18000), ("gown_ball", 78000)):
            p = library_pattern(style, S)
            h = edge_length_for_vertex_count(p, n)
            t = time.perf_counter()
            m = mesh_pattern(p, h)
            tm = time.perf_counter() - t
            t = time.perf_counter()
            pp = place_pattern(p, *bodies["banana"], edge_length_m=h / 100, frame=frames["banana"], mesh=m)
            tp = time.perf_counter() - t
            q = m.quality["all"]
            si = self_intersections(pp.placed, pp.faces)
            print(
                f"{style:18s} {n:7d} {h:6.3f} {len(m.uv):7d} {q['min_angle_deg']:7.1f} "
                f"{q['p01_angle_deg']:7.1f} {q['edge_mean_over_h']:6.3f} {tm:6.2f} {tp:7.2f} {si:7d}"
            )
        return
    styles = a.styles.split(",") if a.styles else style_names()
    print(
        f"{'style':18s} {'body':7s} {'verts':>6s} {'tris':>6s} {'seam pr':>7s} {'min ang':>7s} "
        f"{'ease min':>8s} {'min d mm':>8s} {'selfint':>7s} {'mesh s':>6s} {'place s':>7s}"
    )
    for s in styles:
        p = library_pattern(s, S)
        ease = garment_ease(p, S)
        t = time.perf_counter()
        m = mesh_pattern(p, a.edge_length_cm)
        tm = time.perf_counter() - t
        for b in SAMPLE_BODIES:
            t = time.perf_counter()
            pp = place_pattern(p, *bodies[b], edge_length_m=a.edge_length_cm / 100, frame=frames[b], mesh=m)
            tp = time.perf_counter() - t
            si = self_intersections(pp.placed, pp.faces)
            emin = min(ease[b].values())
            print(
                f"{s:18s} {b:7s} {len(m.uv):6d} {len(m.faces):6d} {len(m.seam_pairs):7d} "
                f"{m.quality['all']['min_angle_deg']:7.1f} {emin:8.1f} "
                f"{1000 * pp.meta['placement_min_distance_m']:8.1f} {si:7d} {tm:6.2f} {tp:7.2f}"
            )


if __name__ == "__main__":
    main()
