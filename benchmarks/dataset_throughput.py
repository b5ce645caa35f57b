"""Drapes an hour of `gst dataset build`, locally and on a Dask cluster (prints a table).

    python benchmarks/dataset_throughput.py [--styles 4] [--workers 1,2,4]

The same drapes, built in one run: the analytic two-panel skirt at
``--styles`` sizes (by default 24x16 to 30x19 grid points: 736 to 1,102
welded vertices) on two revolved bodies, no perturbed drapes (8 drapes by
default), the drape settings of tests/dataset.  First in this process
(``jobs=1``), then on a fresh Dask ``LocalCluster`` of 1, 2 and 4 worker
processes with one thread each.  Every build must give the same bytes
(manifest.json and every mesh; checked).  The seconds are those of the
drape phase as ``times.json`` records them (scattering the bodies, the
drapes, writing the garments back); connecting to the cluster and checking
its workers are the "connect" column.  Speed-up and efficiency are against
one Dask worker; on a machine of N cores no more than N workers can scale.

Every process drapes with one numba thread (``NUMBA_NUM_THREADS=1`` unless
set; ``--numba-threads``): the workers are one thread each, and on a
shared machine whose cores are busy the drape's parallel loops with two
threads run these small garments several times slower than with one.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
if __name__ == "__main__":  # before numba is imported, here and in the workers (which inherit it)
    _t = next((sys.argv[i + 1] for i, x in enumerate(sys.argv[:-1]) if x == "--numba-threads"), None)
    os.environ["NUMBA_NUM_THREADS"] = _t or os.environ.get("NUMBA_NUM_THREADS", "1")

from gst_filters.dataset.build import build_dataset  # noqa: E402
from gst_filters.dataset.jobs import dask_client  # noqa: E402
from gst_filters.dataset.read import TIMES_FILE  # noqa: E402
from gst_filters.dataset.sources import primitive_body_sources, primitive_style_source  # noqa: E402
from gst_filters.drape.params import DrapeParams  # noqa: E402

PRM = DrapeParams(sdf_spacing=0.008, contact_weight=1.0)
SIZES = [(24, 16), (26, 17), (28, 18), (30, 19), (32, 20), (34, 21)]


def _files(root: str) -> dict:
    out = {}
    for d, _, fs in os.walk(root):
        for f in fs:
            if f != TIMES_FILE:
                p = os.path.join(d, f)
                with open(p, "rb") as fh:
                    out[os.path.relpath(p, root)] = fh.read()
    return out


def _build(out: str, styles, bodies, dask=None) -> dict:
    build_dataset(out, styles, bodies, params=PRM, perturbed=False, dask=dask)
    with open(os.path.join(out, TIMES_FILE)) as fh:
        return json.load(fh)["throughput"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--styles", type=int, default=4, help=f"skirt sizes, 1 to {len(SIZES)} (2 drapes each)")
    ap.add_argument("--workers", default="1,2,4", help="comma-separated Dask worker counts")
    ap.add_argument("--numba-threads", type=int, default=None, help="numba threads a process [default: 1]")
    a = ap.parse_args()
    from dask.distributed import LocalCluster

    counts = [int(n) for n in a.workers.split(",")]
    styles = [primitive_style_source(f"skirt_{nu}x{nv}", nu, nv) for nu, nv in SIZES[: a.styles]]
    bodies = primitive_body_sources()
    td = tempfile.mkdtemp(prefix="gst-bench-")
    rows = []
    try:
        t = _build(os.path.join(td, "local"), styles, bodies)
        print(f"in-process: {t['seconds']:.1f} s", file=sys.stderr, flush=True)
        ref = _files(os.path.join(td, "local"))
        rows.append(("in-process (jobs=1)", None, t["drapes"], t["seconds"], None))
        for n in counts:
            with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
                t0 = time.perf_counter()
                client = dask_client(cl.scheduler_address)
                connect = time.perf_counter() - t0
                try:
                    out = os.path.join(td, f"dask{n}")
                    t = _build(out, styles, bodies, dask=client)
                finally:
                    client.close()
            if _files(out) != ref:
                raise SystemExit(f"dask with {n} workers: not the bytes of the local build")
            rows.append((f"Dask LocalCluster {n} x 1 thread", n, t["drapes"], t["seconds"], connect))
            print(f"dask {n}: {t['seconds']:.1f} s", file=sys.stderr, flush=True)
    finally:
        shutil.rmtree(td, ignore_errors=True)
    base = next((r[3] for r in rows if r[1] == 1), None)
    cores = os.cpu_count() or 1
    print(
        f"{rows[0][2]} drapes ({a.styles} skirts x 2 bodies), {cores} cores, "
        f"{os.environ['NUMBA_NUM_THREADS']} numba thread(s) a process; every build the same bytes"
    )
    print(f"{'mode':<30} {'drape s':>8} {'drapes/h':>9} {'speed-up':>9} {'efficiency':>11} {'connect s':>10}")
    for label, n, k, s, connect in rows:
        sp = base / s if base and n else None
        print(
            f"{label:<30} {s:8.1f} {3600 * k / s:9.0f} "
            + (f"{sp:9.2f} {sp / n:11.2f}" if sp else f"{'':9} {'':11}")
            + (f" {connect:10.1f}" if connect is not None else "")
        )
    if base:
        best = {n: base / s for _, n, _, s, _ in rows if n}
        for n in counts:
            if n > 1:
                lim = min(n, cores)
                print(f"ratio: speed-up of {n} workers / its limit min({n}, {cores} cores) = {best[n] / lim:.2f}")
        print(f"ratio: 1 Dask worker / in-process, drape seconds = {base / rows[0][3]:.2f}")


if __name__ == "__main__":
    main()
