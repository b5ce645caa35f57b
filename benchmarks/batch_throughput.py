"""Throughput of `gst batch` on a synthetic dataset (prints a table).

    python benchmarks/batch_throughput.py [--styles 3] [--bodies 4] [--grid 100]

Bodies and garments are wavy grids of grid x grid vertices (grid=100: 10k
vertices, 20k triangles each); the script is two fold-curvature filters
(ours) and Discrete Curvatures (pymeshlab). Reports wall time and jobs per
second for -j 1 and -j <cores>, and for a Dask LocalCluster when installed.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from gst_filters.io.mesh import write_mesh  # noqa: E402
from runner.batch import run_batch  # noqa: E402

# a MeshLab script, its lines as MeshLab writes them
SCRIPT = """<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="Garment Style Transfer: Fold Curvature per Vertex"><Param type="RichMesh" value="2" name="Mesh"/></filter>
 <filter name="Discrete Curvatures">
  <Param value="0" type="RichEnum" enum_val0="Mean Curvature" enum_val1="Gaussian Curvature" name="CurvatureType" enum_val3="ABS Curvature" enum_val2="RMS Curvature" enum_cardinality="4"/>
 </filter>
 <filter name="Garment Style Transfer: Fold Curvature per Vertex"><Param type="RichMesh" value="3" name="Mesh"/></filter>
</FilterScript>
"""


def grid(n, k):
    xs, ys = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    V = np.stack([xs.ravel(), ys.ravel(), 0.05 * np.sin(k * 7 * xs.ravel()) * np.cos(5 * ys.ravel())], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return V, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def make(root, styles, bodies, n):
    os.makedirs(os.path.join(root, "bodies"))
    names = [f"b{i}" for i in range(bodies)]
    bd = {}
    for i, b in enumerate(names):
        V, F = grid(n, i + 1)
        write_mesh(os.path.join(root, "bodies", b + ".ply"), V, F)
        bd[b] = {"file": f"bodies/{b}.ply"}
    st = {}
    for s in range(styles):
        os.makedirs(os.path.join(root, "garments", f"s{s}"))
        g = {}
        for i, b in enumerate(names):
            V, F = grid(n, s + i + 2)
            write_mesh(os.path.join(root, "garments", f"s{s}", b + ".ply"), V, F)
            g[b] = f"garments/s{s}/{b}.ply"
        st[f"s{s}"] = {"garments": g}
    with open(os.path.join(root, "manifest.json"), "w") as f:
        json.dump({"format": "gst-dataset", "version": 1, "standard_body": names[0], "bodies": bd, "styles": st}, f)


def _median_job(out):
    with open(os.path.join(out, "batch_timings.json")) as f:
        return float(np.median(list(json.load(f)["jobs"].values())))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--styles", type=int, default=3)
    ap.add_argument("--bodies", type=int, default=4)
    ap.add_argument("--grid", type=int, default=100)
    ap.add_argument("--no-dask", action="store_true")
    a = ap.parse_args()
    td = tempfile.mkdtemp(prefix="gst-bench-")
    try:
        make(os.path.join(td, "ds"), a.styles, a.bodies, a.grid)
        script = os.path.join(td, "s.mlx")
        with open(script, "w") as f:
            f.write(SCRIPT)
        jobs = a.styles * (a.bodies - 1)
        cores = os.cpu_count() or 1
        rows = []
        for label, kw in [("processes -j 1", {"workers": 1}), (f"processes -j {cores}", {"workers": cores})]:
            out = os.path.join(td, label.replace(" ", "_"))
            t0 = time.perf_counter()
            res = run_batch(os.path.join(td, "ds"), script, out, **kw)
            dt = time.perf_counter() - t0
            assert res["failed"] == 0
            rows.append((label, dt, _median_job(out)))
        if not a.no_dask:
            try:
                from dask.distributed import LocalCluster
            except ImportError:
                pass
            else:
                with LocalCluster(n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
                    out = os.path.join(td, "dask")
                    t0 = time.perf_counter()
                    res = run_batch(os.path.join(td, "ds"), script, out, dask_address=cl.scheduler_address)
                    rows.append((f"dask LocalCluster {cores} procs", time.perf_counter() - t0, _median_job(out)))
        print(f"{jobs} jobs, {a.grid * a.grid} vertices / {2 * (a.grid - 1) ** 2} triangles a mesh, 4 layers a job")
        print(f"{'mode':<28} {'wall s':>8} {'jobs/s':>8} {'wall/job':>9} {'median job s':>13}")
        for label, dt, med in rows:
            print(f"{label:<28} {dt:8.2f} {jobs / dt:8.2f} {dt / jobs:9.3f} {med:13.3f}")
        print("(wall includes starting the workers and their first pymeshlab plugin load)")
    finally:
        shutil.rmtree(td, ignore_errors=True)


if __name__ == "__main__":
    main()
