"""gst batch: jobs from a dataset folder, failures, resume after SIGKILL, Dask."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pymeshlab
import pytest
from click.testing import CliRunner
from conftest import ascii_ply, binary_ply, make_dataset

from gst_filters.errors import BadDatasetError, BadFileError
from gst_filters.io.mesh import read_vertex_attributes
from runner.batch import MARKER, run_batch
from runner.cli import main
from runner.manifest import read_jobs

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

SCRIPT = """<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="Garment Style Transfer: Fold Curvature per Vertex">
  <Param type="RichMesh" value="2" name="Mesh"/>
 </filter>
 <filter name="Discrete Curvatures">
  <Param value="0" type="RichEnum" enum_val0="Mean Curvature" enum_val1="Gaussian Curvature" name="CurvatureType" enum_val3="ABS Curvature" enum_val2="RMS Curvature" enum_cardinality="4"/>
 </filter>
 <filter name="Garment Style Transfer: Fold Curvature per Vertex">
  <Param type="RichMesh" value="1" name="Mesh"/>
 </filter>
</FilterScript>
"""  # noqa: E501


def _tree(root, skip=("timings.json", "batch_timings.json")):
    """{relative path: bytes} of every file under root, timings aside."""
    out = {}
    for d, _, files in os.walk(root):
        for f in files:
            if f not in skip:
                p = os.path.join(d, f)
                with open(p, "rb") as fh:
                    out[os.path.relpath(p, root)] = fh.read()
    return out


@pytest.fixture
def dataset(tmp_path):
    root = str(tmp_path / "ds")
    make_dataset(root)
    script = tmp_path / "s.mlx"
    script.write_text(SCRIPT)
    return root, str(script)


def test_jobs_and_layer_order(dataset):
    root, _ = dataset
    jobs = read_jobs(root)
    assert [j.id for j in jobs] == ["s1/b", "s1/c", "s2/b", "s2/c"]
    assert [lab for lab, _ in jobs[0].layers] == [
        "standard_body_a",
        "target_body_b",
        "standard_garment_s1",
        "target_garment_s1_b",
    ]
    assert [lab for lab, _ in jobs[3].layers] == ["standard_body_a", "target_body_c", "standard_garment_s2"]


@pytest.mark.slow
def test_batch_outputs(dataset, tmp_path):
    root, script = dataset
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["batch", root, "--script", script, "-o", str(out), "-j", "2", "--quiet"])
    assert r.exit_code == 0, r.output
    report = json.loads((out / "batch_report.json").read_text())
    assert report["counts"] == {"ok": 4}
    for job in ("s1/b", "s1/c", "s2/b", "s2/c"):
        d = out / job
        assert (d / MARKER).is_file()
        res = json.loads((d / "results.json").read_text())
        assert [f["name"] for f in res["filters"]] == [
            "compute_scalar_by_fold_curvature_per_vertex",
            "compute_scalar_by_discrete_curvature_per_vertex",
            "compute_scalar_by_fold_curvature_per_vertex",
        ]
        assert res["layers"][2]["label"].startswith("standard_garment_")
        assert res["inputs"][0] == "bodies/a.ply"
        attrs = read_vertex_attributes(d / res["layers"][1]["file"])
        assert "fold_curvature" in attrs
    assert len(json.loads((out / "s2/c/results.json").read_text())["layers"]) == 3
    # --resume on a complete batch runs nothing; without it OUT is refused
    r = CliRunner().invoke(main, ["batch", root, "--script", script, "-o", str(out), "--resume"])
    assert r.exit_code == 0 and "0 run, 4 already complete" in r.output
    r = CliRunner().invoke(main, ["batch", root, "--script", script, "-o", str(out)])
    assert r.exit_code == 2
    assert r.output.strip() == f"error: {out}: exists; use --resume to complete it or --force to start again"
    with pytest.raises(BadFileError, match=f"^{out}: exists; refusing to overwrite$"):
        run_batch(root, script, str(out))


@pytest.mark.slow
def test_failing_job_is_recorded_while_others_finish(dataset, tmp_path):
    root, _ = dataset
    script = tmp_path / "diff.mlx"  # needs layer 3, the re-draped garment, which job s2/c lacks
    script.write_text(
        SCRIPT.replace(
            "</FilterScript>",
            """ <filter name="Garment Style Transfer: Fold Curvature Difference">
  <Param type="RichMesh" value="2" name="MeshA"/><Param type="RichMesh" value="3" name="MeshB"/>
 </filter>
</FilterScript>""",
        )
    )
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["batch", root, "--script", str(script), "-o", str(out), "-j", "2", "--quiet"])
    assert r.exit_code == 1
    assert r.output.strip().endswith(f"error: 1 of 4 job(s) failed; see {out / 'batch_report.json'}")
    report = json.loads((out / "batch_report.json").read_text())
    assert report["counts"] == {"failed": 1, "ok": 3}
    (failed,) = [j for j in report["jobs"] if j["status"] == "failed"]
    assert failed["id"] == "s2/c"
    assert failed["error"] == (
        "diff.mlx:12: filter 'Garment Style Transfer: Fold Curvature Difference': filter "
        "'compute_scalar_by_fold_curvature_difference': parameter 'mesh_b' = 3 is not a layer; "
        "the MeshSet has 3 layer(s), ids 0..2"
    )
    assert not (out / "s2" / "c").exists()
    assert all((out / j / MARKER).is_file() for j in ("s1/b", "s1/c", "s2/b"))
    assert not [p for p in os.listdir(out / "s2") if p.startswith(".")]


def crash_on_s1_c(job, script, out):
    """A job function whose worker dies on job s1/c (as when a filter aborts)."""
    from runner.batch import run_job

    if job.id == "s1/c":
        os._exit(70)
    return run_job(job, script, out)


@pytest.mark.slow
def test_worker_crash_fails_only_its_job(tmp_path):
    root = str(tmp_path / "ds")
    make_dataset(root, styles=(("s1", "abc"),))
    script = tmp_path / "s.mlx"
    script.write_text(SCRIPT)
    res = run_batch(root, str(script), str(tmp_path / "out"), workers=2, job_fn=crash_on_s1_c)
    jobs = {j["id"]: j for j in res["report"]["jobs"]}
    assert res["failed"] == 1 and jobs["s1/c"]["status"] == "failed"
    assert jobs["s1/c"]["error"] == (
        "the worker process died while running this job (a filter crashed the interpreter)"
    )
    assert jobs["s1/b"]["status"] == "ok" and (tmp_path / "out" / "s1/b" / MARKER).is_file()
    assert not (tmp_path / "out" / "s1" / "c").exists()


def test_bad_dataset_and_script_fail_before_any_job(dataset, tmp_path):
    root, script = dataset
    r = CliRunner().invoke(main, ["batch", str(tmp_path / "none"), "--script", script, "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and r.output.strip() == f"error: {tmp_path / 'none'}: dataset folder does not exist"
    bad = tmp_path / "bad.mlx"
    bad.write_text('<FilterScript>\n<filter name="No Such Filter"/></FilterScript>')
    r = CliRunner().invoke(main, ["batch", root, "--script", str(bad), "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and r.output.startswith(f"error: {bad}:2: unknown filter 'No Such Filter'")
    assert not (tmp_path / "o").exists()
    m = json.load(open(os.path.join(root, "manifest.json")))
    del m["styles"]["s2"]["garments"]["a"]
    json.dump(m, open(os.path.join(root, "manifest.json"), "w"))
    with pytest.raises(BadDatasetError, match="style 's2' has no garment on the standard body 'a'"):
        read_jobs(root)


@pytest.mark.slow
def test_dask_cluster_equals_local_run(dataset, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    root, script = dataset
    local = tmp_path / "local"
    run_batch(root, script, str(local), workers=2)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        res = run_batch(root, script, str(tmp_path / "dask"), dask_address=cluster.scheduler_address)
    assert res["failed"] == 0 and res["ran"] == 4
    a, b = _tree(local), _tree(tmp_path / "dask")
    # the marker and the report, and per job: 3 or 4 layers, project.mlp, results.json, COMPLETE
    assert sorted(a) == sorted(b) and len(a) == 2 + 3 * 7 + 6
    assert all(a[k] == b[k] for k in a)


@pytest.mark.slow
def test_sigkill_then_resume(tmp_path):
    root = str(tmp_path / "ds")
    make_dataset(root, bodies="abcdefg", styles=(("s1", "abcdefg"), ("s2", "abcdefg")), n=40)
    script = tmp_path / "s.mlx"
    script.write_text(SCRIPT)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "runner", "batch", root, "--script", str(script), "-o", str(out), "-j", "1", "--quiet"]
    env = dict(os.environ, PYTHONPATH=REPO)
    proc = subprocess.Popen(
        cmd, cwd=str(tmp_path), env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 120
    markers = []
    while time.monotonic() < deadline and proc.poll() is None:
        markers = [d for d in out.glob("*/*") if (d / MARKER).exists()] if out.exists() else []
        if len(markers) >= 2:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "batch finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = {str(d.relative_to(out)) for d in out.glob("*/*") if (d / MARKER).exists()}
    assert 2 <= len(done_before) < 12
    r = CliRunner().invoke(main, ["batch", root, "--script", str(script), "-o", str(out), "--resume", "-j", "2"])
    assert r.exit_code == 0, r.output
    assert f"{12 - len(done_before)} run, {len(done_before)} already complete, 0 failed" in r.output
    # no duplicate and no partial output: exactly what an uninterrupted run writes
    ref = tmp_path / "ref"
    run_batch(root, str(script), str(ref), workers=2)
    assert _tree(out) == _tree(ref)
    leftovers = [p for p in out.rglob(".*")]
    assert leftovers == [out / ".gst-output"]  # the marker of OUT, nothing else


def _descendants(pid):
    """The processes below ``pid`` (psutil)."""
    psutil = pytest.importorskip("psutil")
    return psutil.Process(pid).children(recursive=True)


def _running(procs):
    import psutil

    out = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.mark.slow
def test_sigkill_of_the_batch_leaves_no_process_behind(tmp_path):
    """Only the batch process is killed (not its process group): its
    workers die with it and finish no job after it."""
    pytest.importorskip("psutil")
    root = str(tmp_path / "ds")
    make_dataset(root, bodies="abcdefg", styles=(("s1", "abcdefg"), ("s2", "abcdefg")), n=40)
    script = tmp_path / "s.mlx"
    script.write_text(SCRIPT)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "runner", "batch", root, "--script", str(script), "-o", str(out), "-j", "2", "--quiet"]
    env = dict(os.environ, PYTHONPATH=REPO)
    proc = subprocess.Popen(
        cmd, cwd=str(tmp_path), env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    kids = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            kids = _descendants(proc.pid)
            done = [d for d in out.glob("*/*") if (d / MARKER).exists()] if out.exists() else []
            if len(done) >= 1 and len(kids) >= 2:
                break
            time.sleep(0.02)
        assert proc.poll() is None, "batch finished before it could be killed"
        kids = _descendants(proc.pid)  # the workers (and multiprocessing's resource tracker)
        assert len(kids) >= 2
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 30
        while _running(kids) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _running(kids) == []
        done = {str(d.relative_to(out)) for d in out.glob("*/*") if (d / MARKER).exists()}
        time.sleep(1.0)
        assert {str(d.relative_to(out)) for d in out.glob("*/*") if (d / MARKER).exists()} == done
        assert len(done) < 12
    finally:
        for p in _running(kids):  # (where the test fails: leave nothing running)
            p.kill()
        if proc.poll() is None:
            proc.kill()


def test_worker_exits_when_its_parent_is_gone():
    """A worker started after the batch process died (it has another parent
    by then) exits at once."""
    code = (
        "import os, sys; sys.path.insert(0, %r)\n"
        "from runner.batch import _die_with_parent\n"
        "_die_with_parent(os.getppid() + 1000000)\n"
        "print('still running')\n"
    ) % REPO
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "still running" not in r.stdout


@pytest.mark.slow
def test_stale_temporaries_of_a_killed_run_are_removed(dataset, tmp_path):
    root, script = dataset
    out = tmp_path / "out"
    stale = [tmp_path / ".out.tmp-x", tmp_path / ".out.old-123456789-y"]
    for d in stale:
        d.mkdir()
        (d / "batch_report.json").write_text("half written")
    live = tmp_path / f".out.tmp-{os.getpid()}-z"  # a command in progress: kept
    live.mkdir()
    res = run_batch(root, script, str(out), workers=1)
    assert res["failed"] == 0
    assert not any(d.exists() for d in stale) and live.is_dir()
    # inside OUT: a job's temporary folder, a job folder without its marker
    # and a half-written report, removed by --resume
    (out / "s1" / ".b.tmp-x").mkdir()
    (out / ".batch_report.json.abcdefgh.tmp.json").write_text("{")
    os.unlink(out / "s2" / "c" / MARKER)
    (tmp_path / ".out.tmp-w").mkdir()
    res = run_batch(root, script, str(out), workers=1, resume=True)
    assert res["ran"] == 1 and res["skipped"] == 3
    assert not (out / "s1" / ".b.tmp-x").exists() and not (tmp_path / ".out.tmp-w").exists()
    assert sorted(p.name for p in out.rglob(".*")) == [".gst-output"]


LEARN_APPLY = """<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="Garment Style Transfer: Learn Deformation Model">
  <Param name="ModelFile" type="RichSaveFile" value="model.npz"/>
  <Param name="TuneFieldAnchor" type="RichBool" value="false"/>
  <Param name="MaxDistance" type="RichAbsPerc" value="1" min="0" max="100" absolute="true"/>
 </filter>
 <filter name="Garment Style Transfer: Apply Garment Style Transfer">
  <Param name="ModelFile" type="RichOpenFile" value="model.npz"/>
 </filter>
</FilterScript>
"""


@pytest.mark.slow
def test_batch_files_are_the_same_bytes_on_every_run(tmp_path):
    """Each job's results.json and the report: the same bytes on two runs
    (the transfer's stage timings go to the job's timings.json); the model a
    job's script saves is in the job's folder, recorded by its relative name."""
    root = str(tmp_path / "ds")
    make_dataset(root, styles=(("s1", "abc"),))
    script = tmp_path / "la.mlx"
    script.write_text(LEARN_APPLY)
    outs = [tmp_path / "o1", tmp_path / "o2"]
    for o in outs:
        res = run_batch(root, str(script), str(o), workers=2)
        assert res["failed"] == 0 and res["ran"] == 2
    a, b = _tree(outs[0]), _tree(outs[1])
    assert sorted(a) == sorted(b) and "s1/b/model.npz" in a
    for k in a:
        assert a[k] == b[k], k
    doc = json.loads(a["s1/b/results.json"])
    assert "timings" not in doc["filters"][1]["result"]
    assert [f["params"]["model_file"] for f in doc["filters"]] == ["model.npz", "model.npz"]
    assert str(tmp_path) not in a["s1/b/results.json"].decode() + a["batch_report.json"].decode()
    times = json.loads((outs[0] / "s1" / "b" / "timings.json").read_text())
    assert {"solve", "collision"} <= set(times["filters"][1]["stages"])


# -- a batch of 100 jobs, 10 of them bad -------------------------------------
FOLD_OF_LAYER_3 = """<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="Garment Style Transfer: Fold Curvature per Vertex">
  <Param type="RichMesh" value="3" name="Mesh"/>
 </filter>
</FilterScript>
"""


def _break(path, how, V, F):
    """Write the target garment ``path`` (``V``, ``F``: what it was) broken
    in way ``how``; return the job's error line, written from the rule the
    file breaks."""
    std = f"on the standard body it has {len(V)} and {len(F)}"
    style, body = path.parent.name, path.stem
    rule = "; a style's garments must share one topology"
    data = binary_ply(V, F)
    head = data.index(b"end_header\n") + len(b"end_header\n")
    if how == "nan":
        W = V.copy()
        W[3, 2] = np.nan
        path.write_bytes(ascii_ply(W, F))
        return f"{path}: vertex 3 has a non-finite coordinate"
    if how == "inf":
        W = V.copy()
        W[[0, 4], 0] = [np.inf, -np.inf]
        path.write_bytes(binary_ply(W, F))
        return f"{path}: vertex 0 has a non-finite coordinate (2 have one)"
    if how == "truncated":
        path.write_bytes(data[: head + 30])
        claims = f"{len(V)} vertices and {len(F)} faces"
        return f"{path}: its PLY header claims {claims}, more than its 30 bytes of data can hold"
    if how == "cut in the faces":
        path.write_bytes(data[:-7])
        return f"{path}: cannot read mesh (Unexpected EOF)"  # pymeshlab's own
    if how == "empty":
        path.write_bytes(b"")
        return f"{path}: cannot read mesh (the file is empty)"
    if how == "garbage":
        path.write_bytes(b"\x00garbage" * 64)
        return f"{path}: cannot read mesh (not a PLY file: it does not begin with 'ply')"
    if how == "a header of 2e9 vertices":
        path.write_bytes(data.replace(f"element vertex {len(V)}\n".encode(), b"element vertex 2000000000\n"))
        size = len(data) - head
        return (
            f"{path}: its PLY header claims 2000000000 vertices and {len(F)} faces, more than its {size} bytes of "
            "data can hold"
        )
    if how == "another topology":
        keep = F.max(axis=1) < len(V) - 1  # the last vertex and its faces left out
        Fk = F[keep]
        path.write_bytes(binary_ply(V[:-1], Fk))
        return f"{path}: style '{style}' on body '{body}' has {len(V) - 1} vertices and {len(Fk)} faces, {std}{rule}"
    if how == "other faces":
        path.write_bytes(binary_ply(V, F[:, [0, 2, 1]]))
        return (
            f"{path}: style '{style}' on body '{body}' has {len(V)} vertices and {len(F)} faces, {std} "
            f"(face lists differ){rule}"
        )
    assert how == "a bad vertex index"
    G = F.copy()
    G[5, 1] = len(V) + 10
    path.write_bytes(binary_ply(V, G))
    return f"{path}: cannot read mesh (Bad vertex index in face)"  # pymeshlab's own


BREAKS = (
    "nan",
    "inf",
    "truncated",
    "cut in the faces",
    "empty",
    "garbage",
    "a header of 2e9 vertices",
    "another topology",
    "other faces",
    "a bad vertex index",
)


@pytest.mark.slow
def test_a_batch_of_100_jobs_with_10_bad_finishes_the_90(tmp_path):
    """10 styles on 10 target bodies; the target garments of 10 jobs are
    broken in 10 ways.  The batch runs the 90 to complete, correct outputs,
    reports exactly the 10 with their one-line messages, exits 1; a resume
    with nothing mended runs the 10 again and leaves the 90 as they are."""
    import gst_filters
    from gst_filters.dataset.synthetic import make_sample
    from runner.mlp import load_meshes

    smp = make_sample(11, n_styles=10, targets=(), extra_bodies=10, body_res=(10, 8), garment_res=(10, 6))
    root = tmp_path / "ds"
    smp.write(root)
    styles, bodies = sorted(smp.styles), sorted(b for b in smp.bodies if b != smp.standard_body)
    assert (len(styles), len(bodies)) == (10, 10)
    expected = {}
    for i, how in enumerate(BREAKS):  # style i on body (3 i) mod 10: every style and body once
        s, b = styles[i], bodies[(3 * i) % 10]
        V, F = smp.styles[s][b]
        expected[f"{s}/{b}"] = _break(root / "garments" / s / f"{b}.ply", how, V, F)
    script = tmp_path / "s.mlx"
    script.write_text(FOLD_OF_LAYER_3)
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["batch", str(root), "--script", str(script), "-o", str(out), "-j", "2", "--quiet"])
    assert (r.exit_code, r.output) == (1, f"error: 10 of 100 job(s) failed; see {out / 'batch_report.json'}\n")
    report = json.loads((out / "batch_report.json").read_text())
    assert report["counts"] == {"failed": 10, "ok": 90}
    failed = {j["id"]: j["error"] for j in report["jobs"] if j["status"] == "failed"}
    assert failed == expected
    ok = [j for j in report["jobs"] if j["status"] == "ok"]
    # the 90: complete, and what the filter gives on the job's layers
    for j in ok:
        d = out / j["id"]
        assert sorted(os.listdir(d)) == sorted(
            [MARKER, "project.mlp", "results.json", "timings.json"]
            + [f"{i:02d}_{lab}.ply" for i, lab in enumerate(j["layers"])]
        )
        s, b = j["style"], j["body"]
        ms = pymeshlab.MeshSet()
        files = [f"bodies/{smp.standard_body}.ply", f"bodies/{b}.ply", f"garments/{s}/{smp.standard_body}.ply"]
        load_meshes(ms, [root / f for f in files + [f"garments/{s}/{b}.ply"]])
        gst_filters.apply_filter(ms, "compute_scalar_by_fold_curvature_per_vertex", mesh=3)
        want = ms.mesh(3).vertex_custom_scalar_attribute_array("fold_curvature")
        got = read_vertex_attributes(d / f"03_{j['layers'][3]}.ply")["fold_curvature"]
        np.testing.assert_array_equal(got, want)
    assert not [p for p in out.rglob(".*") if p.name != ".gst-output"]
    # --resume with nothing mended: the 10 again, the 90 untouched
    done = {j["id"]: _tree(out / j["id"], skip=()) for j in ok}
    res = run_batch(str(root), str(script), str(out), workers=2, resume=True)
    assert (res["ran"], res["skipped"], res["failed"]) == (10, 90, 10)
    assert {j["id"]: _tree(out / j["id"], skip=()) for j in ok} == done
    again = json.loads((out / "batch_report.json").read_text())
    assert {j["id"]: j["error"] for j in again["jobs"] if j["status"] == "failed"} == expected
