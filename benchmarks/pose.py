"""Benchmark of issue 40's floors: garments of the dataset through the
library's motions, ``full`` against ``fast`` and the baselines.

For every garment (``--garments``, dataset styles draped on the bodies),
body (``--bodies``, default pear and apple) and motion (``--motions``,
default the four of the library), in one run:

* **full**: the cloth simulated through the whole motion
  (:func:`gst_filters.poses.garment.simulate_motion`); in every frame the
  deepest vertex inside the body (floor 1 mm) and the largest stretch
  (floor 1.10); at the key poses the self-intersecting faces (pymeshlab,
  floor 0).  Seams are welded vertices (they cannot open).
* **fast**: skinned to each key pose, pushed out and settled
  (:func:`~gst_filters.poses.garment.fast_key_poses`); its mean and p95
  point-to-surface distance to ``full`` at the key poses (floor mean 10 mm),
  its penetration and stretch, and its cost against ``full``'s (floor
  1/10).  The skin weights (carried from the body) are computed once per
  case and counted in ``fast``'s cost.
* **skinned** and **skinned + pushed out**: the baselines, the same
  distances.
* **noise floor** (``--noise``, default the first garment of each body and
  motion): ``full`` again from the dataset's re-drape from a perturbed
  start (``garments/STYLE/BODY_perturbed.ply``), its distance to the first
  ``full`` at the key poses.

And the speed floor: ``fast`` for an 18k garment (``--speed-garment``,
default dress_shift, 17,988 vertices) in each motion (floor 20 s, goal
5 s), timed end to end (weights, every key pose).  ``full``'s cost is
printed per simulated second.

Every case is written to ``--cache`` (JSON) as it finishes, so a long run
can be resumed (cases already there are not run again) and split over
processes (``--jobs``).  The table is printed from the cache.  With
``--full-dir`` each case's ``full`` run (its figures and key poses, and the
noise floor's) is kept in that folder and read back by later runs, so that
a change to ``fast`` reruns ``fast`` only; ``fast / full`` then divides by
the kept run's seconds.

    python benchmarks/pose.py [--garments tshirt_fitted,dress_aline,...]
        [--bodies pear,apple] [--motions stand,lean,sudden_stop,dance]
        [--jobs 2] [--cache /tmp/pose_cases.json] [--full-dir /tmp/pose_full]
        [--no-speed]
"""

# ruff: noqa: E402  (the imports follow the sys.path entry of the checkout)
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np

GARMENTS = (
    "tshirt_fitted",
    "tshirt_classic",
    "tshirt_semi_long",
    "dress_aline",
    "dress_sheath",
    "dress_shift_scoop",
    "gown_aline",
    "jumpsuit_romper",
)
MOTIONS = ("stand", "lean", "sudden_stop", "dance")
FLOORS = {"penetration_mm": 1.0, "stretch": 1.10, "fast_mean_mm": 10.0, "cost_ratio": 0.1, "speed_s": 20.0}


def _distances(A, B, F):
    """Mean and p95 distance (mm) from the vertices of A to the surface B (same faces F)."""
    import open3d as o3d

    sc = o3d.t.geometry.RaycastingScene()
    sc.add_triangles(o3d.core.Tensor(B.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
    d = sc.compute_distance(o3d.core.Tensor(A.astype(np.float32))).numpy()
    return float(d.mean() * 1000), float(np.percentile(d, 95) * 1000)


def _against(full, other, F) -> dict:
    """``other``'s key poses against ``full``'s (faces F): distances and gates."""
    rows = {}
    for name, j in other.key.items():
        m, p = _distances(other.V[j], full.V[full.key[name]], F)
        g = other.gates[j]
        rows[name] = {
            "mean_mm": m,
            "p95_mm": p,
            "penetration_mm": g["penetration_max_m"] * 1000,
            "stretch": g["stretch_max"],
        }
    return rows


def _load(dataset, style, body):
    from gst_filters.io.bodies import load_body, load_rig
    from gst_filters.io.mesh import read_mesh
    from gst_filters.poses.kinematics import Rig

    gV, gF = read_mesh(os.path.join(dataset, "garments", style, f"{body}.ply"))
    bV, bF = load_body(body)[:2]
    return gV, gF, bV, bF, Rig.from_arrays(load_rig(body))


class _KeyPoses:
    """Key poses read back from a kept run (``V``, ``key``; ``gates`` zero:
    only the distances to them are read)."""

    def __init__(self, V, names):
        self.V = V
        self.key = {str(n): j for j, n in enumerate(names)}
        self.gates = [{"penetration_max_m": 0.0, "stretch_max": 0.0}] * len(self.key)


def _kept(full_dir, key):
    """The kept ``full`` run of a case: ``(figures, key poses, noise key poses or None)`` or None."""
    if not full_dir:
        return None
    stem = os.path.join(full_dir, key.replace("/", "__"))
    if not (os.path.exists(stem + ".json") and os.path.exists(stem + ".npz")):
        return None
    with open(stem + ".json", encoding="utf-8") as fh:
        figures = json.load(fh)
    z = np.load(stem + ".npz")
    names = [str(n) for n in z["names"]]
    noise = _KeyPoses(z["noise"], names) if "noise" in z.files else None
    return figures, _KeyPoses(z["full"], names), noise


def _keep(full_dir, key, figures, full_frames, noise_frames) -> None:
    """Write a case's ``full`` run (its figures and key poses) to ``full_dir``."""
    os.makedirs(full_dir, exist_ok=True)
    stem = os.path.join(full_dir, key.replace("/", "__"))
    names = sorted(full_frames.key, key=lambda k: full_frames.key[k])
    names_a = np.array(names)
    full_a = np.array([full_frames.V[full_frames.key[n]] for n in names])
    with open(stem + ".tmp.npz", "wb") as fh:
        if noise_frames is None:
            np.savez(fh, names=names_a, full=full_a)
        else:
            noise_a = np.array([noise_frames.V[noise_frames.key[n]] for n in names])
            np.savez(fh, names=names_a, full=full_a, noise=noise_a)
    os.replace(stem + ".tmp.npz", stem + ".npz")
    with open(stem + ".tmp.json", "w", encoding="utf-8") as fh:
        json.dump(figures, fh, indent=1, sort_keys=True)
    os.replace(stem + ".tmp.json", stem + ".json")


def _run_full(gV, gF, bV, bF, rig, motion, sw, noise_path):
    """``full`` (and from ``noise_path``, the noise-floor run): ``(figures, frames, noise frames)``."""
    from gst_filters.io.mesh import read_mesh
    from gst_filters.poses.garment import garment_in_motion
    from gst_filters.self_intersection import self_intersecting_faces

    a = time.perf_counter()
    full = garment_in_motion(
        gV, gF, bV, bF, rig, motion, "full", weights=sw, self_intersections=self_intersecting_faces
    )
    seconds = time.perf_counter() - a
    fr = full.frames
    figures = {
        "penetration_mm": fr.stats["penetration_max_m"] * 1000,
        "frames_over_1mm": fr.stats["frames_over_1mm_inside"],
        "stretch": fr.stats["stretch_max"],
        "frames_over_stretch": fr.stats["frames_over_stretch"],
        "self_intersecting_faces": fr.stats["self_intersecting_faces_at_key_poses"],
        "seconds": seconds,
    }
    noise = None
    if noise_path and os.path.exists(noise_path):
        again = garment_in_motion(read_mesh(noise_path)[0], gF, bV, bF, rig, motion, "full", weights=sw)
        noise = again.frames
    return figures, fr, noise


def run_case(args_tuple) -> tuple[str, dict]:
    """One (garment, body, motion): full, fast, the baselines and, asked, the
    noise floor; ``full`` read from ``full_dir`` where kept there, else run
    (and kept there, given a folder)."""
    dataset, style, body, motion_name, noise, full_dir = args_tuple
    from gst_filters.poses.garment import garment_in_motion
    from gst_filters.poses.library import get_motion
    from gst_filters.poses.weights import transfer_skin_weights

    key = f"{style}/{body}/{motion_name}"
    gV, gF, bV, bF, rig = _load(dataset, style, body)
    motion = get_motion(motion_name)
    a = time.perf_counter()
    sw = transfer_skin_weights(bV, bF, rig.vertex_bones, rig.vertex_weights, gV, gF)
    t_weights = time.perf_counter() - a
    kept = _kept(full_dir, key)
    if kept is None:
        noise_path = os.path.join(dataset, "garments", style, f"{body}_perturbed.ply") if noise else None
        figures, fr, noise_frames = _run_full(gV, gF, bV, bF, rig, motion, sw, noise_path)
        figures["seconds"] += t_weights
        if full_dir:
            _keep(full_dir, key, figures, fr, noise_frames)
    else:
        figures, fr, noise_frames = kept
        figures["kept"] = True  # full's seconds are from the run that kept it
    a = time.perf_counter()
    fast = garment_in_motion(gV, gF, bV, bF, rig, motion, "fast", weights=sw, baselines=True)
    t_fast = time.perf_counter() - a + t_weights
    # the baselines ran inside the same call: their time is not fast's
    t_fast -= sum(sum(b.seconds.values()) for b in fast.baselines.values())
    row = {
        "garment": style,
        "body": body,
        "motion": motion_name,
        "vertices": int(len(gV)),
        "duration_s": motion.duration,
        "full": figures,
        "fast": {"seconds": t_fast, "poses": _against(fr, fast.frames, gF)},
        "skinned": {"poses": _against(fr, fast.baselines["skinned"], gF)},
        "skinned_pushed": {"poses": _against(fr, fast.baselines["skinned_pushed"], gF)},
    }
    if noise_frames is not None:
        row["noise"] = {"poses": _against(fr, noise_frames, gF)}
    return key, row


def speed_case(args_tuple) -> tuple[str, dict]:
    """``fast`` end to end for the 18k garment in one motion."""
    dataset, style, body, motion_name = args_tuple
    from gst_filters.poses.garment import garment_in_motion
    from gst_filters.poses.library import get_motion

    gV, gF, bV, bF, rig = _load(dataset, style, body)
    a = time.perf_counter()
    fast = garment_in_motion(gV, gF, bV, bF, rig, get_motion(motion_name), "fast")
    t = time.perf_counter() - a
    return f"speed/{style}/{body}/{motion_name}", {
        "vertices": int(len(gV)),
        "seconds": t,
        "key_poses": len(fast.frames.key),
        "stages": fast.frames.seconds,
    }


def _mean_over(poses: dict, key: str) -> float:
    return float(np.mean([p[key] for p in poses.values()]))


def _max_over(poses: dict, key: str) -> float:
    return float(np.max([p[key] for p in poses.values()]))


def print_table(cases: dict) -> None:
    rows = [r for k, r in sorted(cases.items()) if not k.startswith("speed/")]
    print(
        "| garment | body | motion | full pen. (mm) | full stretch | full self-int. | fast vs full mean / p95 (mm) "
        "| fast pen. (mm) | fast stretch | skinned mean (mm) | skinned+pushed mean (mm) | noise mean (mm) "
        "| full (s) | fast (s) | fast / full |"
    )
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        f, q = r["full"], r["fast"]
        noise = f"{_mean_over(r['noise']['poses'], 'mean_mm'):.2f}" if "noise" in r else "-"
        print(
            f"| {r['garment']} | {r['body']} | {r['motion']} | {f['penetration_mm']:.2f} | {f['stretch']:.3f} "
            f"| {f['self_intersecting_faces']} | {_mean_over(q['poses'], 'mean_mm'):.2f} / "
            f"{_mean_over(q['poses'], 'p95_mm'):.2f} | {_max_over(q['poses'], 'penetration_mm'):.2f} "
            f"| {_max_over(q['poses'], 'stretch'):.3f} | {_mean_over(r['skinned']['poses'], 'mean_mm'):.2f} "
            f"| {_mean_over(r['skinned_pushed']['poses'], 'mean_mm'):.2f} | {noise} | {f['seconds']:.1f} "
            f"| {q['seconds']:.1f} | {q['seconds'] / f['seconds']:.3f} |"
        )
    if rows:
        print()
        ok = {
            "full penetration <= 1 mm": sum(r["full"]["penetration_mm"] <= FLOORS["penetration_mm"] for r in rows),
            "full stretch <= 1.10": sum(r["full"]["stretch"] <= FLOORS["stretch"] for r in rows),
            "full self-intersections 0": sum(r["full"]["self_intersecting_faces"] == 0 for r in rows),
            "fast mean <= 10 mm": sum(_mean_over(r["fast"]["poses"], "mean_mm") <= 10 for r in rows),
            "fast penetration <= 1 mm": sum(_max_over(r["fast"]["poses"], "penetration_mm") <= 1 for r in rows),
            "fast stretch <= 1.10": sum(_max_over(r["fast"]["poses"], "stretch") <= 1.10 for r in rows),
            "fast cost <= 1/10 full": sum(r["fast"]["seconds"] <= 0.1 * r["full"]["seconds"] for r in rows),
        }
        for k, v in ok.items():
            print(f"- {k}: {v} of {len(rows)} cases")
        per_s = [r["full"]["seconds"] / r["duration_s"] for r in rows]
        print(f"- full: {np.median(per_s):.1f} s per simulated second (median; {min(per_s):.1f}-{max(per_s):.1f})")
    speed = [(k, r) for k, r in sorted(cases.items()) if k.startswith("speed/")]
    if speed:
        print()
        print("| fast, 18k garment | vertices | key poses | seconds | ratio to the 20 s limit |")
        print("|---|---:|---:|---:|---:|")
        for k, r in speed:
            print(f"| {k[6:]} | {r['vertices']} | {r['key_poses']} | {r['seconds']:.1f} | {r['seconds'] / 20:.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default=os.path.join(ROOT, "sample_projects", "dataset"))
    ap.add_argument("--garments", default=",".join(GARMENTS))
    ap.add_argument("--bodies", default="pear,apple")
    ap.add_argument("--motions", default=",".join(MOTIONS))
    ap.add_argument("--noise", default=None, help="garments with a noise-floor run (default: the first)")
    ap.add_argument("--speed-garment", default="dress_shift")
    ap.add_argument("--no-speed", action="store_true")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--cache", default=None, help="JSON of finished cases (resumed; default: none)")
    ap.add_argument(
        "--full-dir",
        default=None,
        help="folder of each case's full run (key poses and figures): read where there, written where not, "
        "so that a change to fast reruns fast only (default: none)",
    )
    a = ap.parse_args()
    garments = a.garments.split(",")
    noise = set((a.noise or garments[0]).split(","))
    cases: dict = {}
    if a.cache and os.path.exists(a.cache):
        with open(a.cache, encoding="utf-8") as fh:
            cases = json.load(fh)
    todo = [
        (a.dataset, g, b, m, g in noise, a.full_dir)
        for b in a.bodies.split(",")
        for m in a.motions.split(",")
        for g in garments
        if f"{g}/{b}/{m}" not in cases
    ]
    speed = (
        []
        if a.no_speed
        else [
            (a.dataset, a.speed_garment, "pear", m)
            for m in a.motions.split(",")
            if f"speed/{a.speed_garment}/pear/{m}" not in cases
        ]
    )

    def done(key, row):
        cases[key] = row
        print(f"done {key}", file=sys.stderr, flush=True)
        if a.cache:
            tmp = a.cache + ".tmp"
            with open(tmp, "w", encoding="utf-8") as fh:
                json.dump(cases, fh, indent=1, sort_keys=True)
            os.replace(tmp, a.cache)

    print(f"# benchmarks/pose.py: {len(todo)} cases to run, {len(speed)} speed runs, {a.jobs} jobs", file=sys.stderr)
    if a.jobs > 1:
        with ProcessPoolExecutor(a.jobs) as ex:
            for key, row in ex.map(run_case, todo):
                done(key, row)
        for s in speed:  # alone, so that its time is its own
            done(*speed_case(s))
    else:
        for t in todo:
            done(*run_case(t))
        for s in speed:
            done(*speed_case(s))
    print_table(cases)


if __name__ == "__main__":
    main()
