"""``gst dataset build --dask``: the drapes on a Dask distributed cluster
give the same bytes as a local build (every file but times.json); the
cluster is reached before anything is written, a bad address or a worker of
another version is one line, and worker processes and a cluster exclude
each other.  The builds are the analytic skirt on revolved bodies (seconds)
and, through the command, a library style at 200 vertices on two sample
bodies; both are slow, as is anything that starts Dask."""

import json
import os

import pytest
from click.testing import CliRunner

from gst_filters.dataset import jobs as dataset_jobs
from gst_filters.dataset.build import build_dataset
from gst_filters.dataset.read import TIMES_FILE
from gst_filters.dataset.sources import primitive_body_sources, primitive_style_source
from gst_filters.drape.params import DrapeParams
from gst_filters.errors import BadParameterError, DrapeFailedError
from runner.cli import main

# as tests/dataset/test_dataset_build.py: a coarse body SDF, a weak contact term
PRM = DrapeParams(sdf_spacing=0.008, contact_weight=1.0)


def _styles():
    # the failing style is the larger pattern: it is submitted first
    return [primitive_style_source("skirt", 9, 7), primitive_style_source("skirt_bad", 9, 8, max_sew_steps=1)]


def _files(root):
    out = {}
    for d, _, fs in os.walk(root):
        for f in fs:
            p = os.path.join(d, f)
            out[os.path.relpath(p, root)] = open(p, "rb").read()
    return out


def _same_but_times(a, b):
    assert sorted(a) == sorted(b)
    for k in a:
        if k != TIMES_FILE:
            assert a[k] == b[k], k


def _throughput(root):
    return json.load(open(os.path.join(root, TIMES_FILE)))["throughput"]


@pytest.mark.slow
def test_dask_build_gives_the_bytes_of_a_local_build(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    bodies = primitive_body_sources()
    local = tmp_path / "local"
    build_dataset(local, _styles(), bodies, params=PRM, keep_going=True)
    # worker processes, reached by address: the garments come back as bytes
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        lines = []
        build_dataset(
            tmp_path / "procs",
            _styles(),
            bodies,
            params=PRM,
            keep_going=True,
            dask=cl.scheduler_address,
            log=lines.append,
        )
    # two threaded workers in this process, a connected client: the drapes take turns
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cl,
        distributed.Client(cl) as client,
    ):
        build_dataset(tmp_path / "threads", _styles(), bodies, params=PRM, keep_going=True, dask=client)
        assert client.status == "running"  # a client given is not closed
        # a failure without keep_going ends the build; nothing is written
        with pytest.raises(DrapeFailedError, match="style 'skirt_bad' failed on body"):
            build_dataset(tmp_path / "stopped", _styles(), bodies, params=PRM, dask=client)
    assert not (tmp_path / "stopped").exists()
    ref = _files(local)
    assert sum(k.endswith(".ply") for k in ref) == 5  # 2 bodies, 3 drapes of the skirt
    for other in ("procs", "threads"):
        _same_but_times(ref, _files(tmp_path / other))
    t = _throughput(tmp_path / "procs")
    assert t["runner"] == "dask" and t["workers"] == 2 and t["threads"] == 2
    assert t["drapes"] == 6 and t["reused"] == 0 and t["drapes_per_hour"] > 0
    assert _throughput(local)["runner"] == "in-process"
    assert any(ln.startswith("6 drapes in ") and "drapes/hour (Dask, 2 workers, 2 threads)" in ln for ln in lines)
    assert sorted(os.listdir(tmp_path)) == ["local", "procs", "threads"]  # no staging folder left


@pytest.mark.slow
def test_cli_dask_build_equals_a_local_build(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    args = ["dataset", "build", "--styles", "tshirt_cropped", "--bodies", "banana,pear", "--vertices", "200"]
    args.append("--no-perturbed")
    r = CliRunner().invoke(main, [*args, str(tmp_path / "local")])
    assert r.exit_code == 0, r.output
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        r = CliRunner().invoke(main, [*args, str(tmp_path / "dask"), "--dask", cl.scheduler_address])
    assert r.exit_code == 0, r.output
    assert "2 drapes in " in r.stderr and "drapes/hour (Dask, 2 workers" in r.stderr
    _same_but_times(_files(tmp_path / "local"), _files(tmp_path / "dask"))


def test_cli_dask_and_jobs_exclude_each_other(tmp_path):
    out = tmp_path / "data"
    r = CliRunner().invoke(
        main, ["dataset", "build", str(out), "--styles", "tshirt_cropped", "-j", "2", "--dask", "tcp://127.0.0.1:1"]
    )
    assert r.exit_code == 2
    assert r.stderr.strip().splitlines() == [
        "error: --dask and --jobs 2 exclude each other: the Dask cluster's workers run the drapes (leave --jobs at 1)"
    ]
    assert os.listdir(tmp_path) == []
    with pytest.raises(BadParameterError, match=r"^worker processes \(2\) and a Dask cluster exclude each other"):
        build_dataset(out, _styles(), primitive_body_sources(), params=PRM, jobs=2, dask="tcp://127.0.0.1:1")
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_cli_bad_scheduler_address_one_line_nothing_written(tmp_path):
    pytest.importorskip("dask.distributed")
    out = tmp_path / "data"
    r = CliRunner().invoke(main, ["dataset", "build", str(out), "--styles", "tshirt_cropped", "--dask", "nowhere"])
    assert r.exit_code == 2
    assert r.stderr.strip().splitlines() == [
        "error: nowhere: cannot connect to the Dask scheduler (ValueError: missing port number in address 'nowhere')"
    ]
    assert "triangulating" not in r.stderr and os.listdir(tmp_path) == []


@pytest.mark.slow
def test_no_scheduler_or_no_worker_is_one_line(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with pytest.raises(BadParameterError, match=r"^tcp://127.0.0.1:1: cannot connect to the Dask scheduler \(OSError"):
        dataset_jobs.dask_client("tcp://127.0.0.1:1", timeout="1s")
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cl:
        with pytest.raises(BadParameterError, match="the Dask cluster has no workers$"):
            dataset_jobs.dask_client(cl.scheduler_address, timeout="1s")


class _Cluster:
    """A client of workers that answer :func:`_versions` as given."""

    def __init__(self, answers):
        self.answers = answers

    def wait_for_workers(self, n, timeout=None):
        pass

    def run(self, fn):
        return self.answers


def test_workers_of_other_versions_are_refused():
    ours = dataset_jobs._versions()
    dataset_jobs._check_workers(_Cluster({"tcp://w:1": dict(ours)}), "tcp://s:8786", 1.0)
    other = dict(ours, numba="0.1")
    with pytest.raises(BadParameterError) as exc:
        dataset_jobs._check_workers(_Cluster({"tcp://w:1": dict(ours), "tcp://w:2": other}), "tcp://s:8786", 1.0)
    assert str(exc.value) == (
        f"tcp://s:8786: Dask worker tcp://w:2 runs numba 0.1 (here {ours['numba']}); "
        "its drapes would not be the same bytes"
    )
