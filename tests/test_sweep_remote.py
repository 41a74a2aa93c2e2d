"""The Dask path on a real remote cluster: a `dask scheduler` and two `dask worker` processes
started here, reached by their tcp:// address like any scheduler.  The chunks they compute are
the in-process ones bit for bit (same content hash), and a run interrupted in process resumes
there into the same store."""

import json
import subprocess
import sys
import time

import pytest
from conftest import interrupt_at_chunk

from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, compute, run_sweep, sweep

SPEC = SweepSpec({"k_m2z": "1e5:2e6:6"}, "100:900:4", quantity="cases")
QUIET = ComputeOptions(progress=False)


def _store(out=None):
    return StoreOptions(out, chunk_points=8)


@pytest.fixture(scope="module")
def address(tmp_path_factory):
    distributed = pytest.importorskip("distributed")
    d = tmp_path_factory.mktemp("dask")
    info = d / "scheduler.json"
    log = open(d / "cluster.log", "wb")  # noqa: SIM115 - closed in the finally below
    procs = []

    def start(*argv):
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", *argv], stdout=log,
                                      stderr=subprocess.STDOUT, cwd=d))

    try:
        start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
              "--scheduler-file", str(info))
        deadline = time.monotonic() + 120
        while not (info.exists() and info.stat().st_size):
            assert time.monotonic() < deadline and procs[0].poll() is None, \
                (d / "cluster.log").read_text()
            time.sleep(0.1)
        addr = json.loads(info.read_text())["address"]
        assert addr.startswith("tcp://127.0.0.1:")
        for _ in range(2):
            start("worker", addr, "--nthreads", "1", "--no-nanny", "--no-dashboard")
        with distributed.Client(addr, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        yield addr
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log.close()


@pytest.fixture(scope="module")
def m5():
    import activemount as am

    return am.Model("paper-5dof")


def test_remote_cluster_equals_in_process_and_resumes_there(m5, address, tmp_path,
                                                            monkeypatch):
    remote_cluster = ComputeOptions(address, progress=False)
    ref = sweep(m5, SPEC, _store(), QUIET, "test")
    local = run_sweep(m5, SPEC, _store(tmp_path / "a.zarr"), QUIET, "test")
    remote = run_sweep(m5, SPEC, _store(tmp_path / "b.zarr"), remote_cluster, "test")
    assert (remote.chunks, remote.points_computed) == (3, 24)
    assert remote.content_sha256 == local.content_sha256
    ds = remote.dataset
    assert ds.identical(ref.assign_attrs(ds.attrs))
    for name in ref.data_vars:  # bit for bit, from other processes into this one's store
        assert ds[name].values.tobytes() == ref[name].values.tobytes()

    real = interrupt_at_chunk(monkeypatch, 2)  # the in-process run stops after one chunk
    out = tmp_path / "c.zarr"
    with pytest.raises(KeyboardInterrupt, match="resume"):
        run_sweep(m5, SPEC, _store(out), QUIET, "test")
    monkeypatch.setattr(compute, "evaluate_chunk", real)
    resumed = run_sweep(m5, SPEC, _store(out), remote_cluster, "test")
    assert (resumed.chunks_verified, resumed.points_computed) == (1, 16)
    assert resumed.content_sha256 == local.content_sha256

