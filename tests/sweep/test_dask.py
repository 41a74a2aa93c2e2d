"""activemount.sweep.dask: a sweep's chunks on a Dask cluster, local (threads or processes) and a
real remote one (a `dask scheduler` and two `dask worker` processes started here, reached by
their tcp:// address): the in-process chunks bit for bit, grouped tasks, the dask import."""

import json
import subprocess
import sys
import time

import pytest
from conftest import interrupt_at_chunk

from activemount.errors import ActivemountError
from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, compute, run_sweep, sweep
from activemount.sweep import dask as sweep_dask

QUIET = ComputeOptions(progress=False)


@pytest.mark.parametrize("processes", [False, True])  # in-process workers (the default) and
def test_dask_local_cluster_equals_in_process(m5, tmp_path, monkeypatch, processes):  # spawned
    pytest.importorskip("distributed")
    monkeypatch.setattr(sweep_dask, "LOCAL_PROCESSES", processes)
    spec = SweepSpec({"k_m2z": "1e5:2e6:6"}, "100:900:4", quantity="cases")
    a = sweep(m5, spec, StoreOptions(chunk_points=8), QUIET, "test")
    local = run_sweep(m5, spec, StoreOptions(tmp_path / "a.zarr", chunk_points=8), QUIET,
                      "test")
    b = run_sweep(m5, spec, StoreOptions(tmp_path / "b.zarr", chunk_points=8),
                  ComputeOptions("local", 2, progress=False), "test")
    assert b.points_computed == 24 and b.chunks == 3
    assert b.dataset.identical(a.assign_attrs(b.dataset.attrs))
    for name in a.data_vars:  # bit for bit, streamed from the workers into the store
        assert b.dataset[name].values.tobytes() == a[name].values.tobytes()
    assert b.content_sha256 == local.content_sha256


def test_dask_tasks_group_chunks_in_order_with_single_ends():
    from activemount.sweep.layout import Layout, Var

    var = Var("x", ("position",), (2,), {})  # 3 variables x 50 x 10000 x 2 float64: 24 MB
    lay = Layout(("k", "freq"), (1000, 10000), (50, 10000), [var] * 3, [])
    assert lay.chunk_nbytes == 24_000_000
    for n in (0, 1, 3, 4, 5, 7, 20, 21, 200):
        tasks = sweep_dask._dask_tasks(lay.chunk_nbytes, list(range(n)), 2)
        assert [i for t in tasks for i in t] == list(range(n))  # every chunk once, in order
        assert all(len(t) == 1 for t in tasks[:2] + tasks[-4:])
        assert max(map(len, tasks), default=1) <= 2  # 64 MiB holds two 24 MB chunks
    assert len(sweep_dask._dask_tasks(lay.chunk_nbytes, list(range(200)), 2)) == 2 + 97 + 4
    lay.dtype = "<f4"  # 12 MB chunks: up to DASK_GROUP_MAX
    assert max(map(len, sweep_dask._dask_tasks(lay.chunk_nbytes, list(range(40)), 2))) \
        == sweep_dask.DASK_GROUP_MAX


def test_dask_grouped_tasks_equal_in_process_and_malformed_groups_are_refused(m5, tmp_path,
                                                                             monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(sweep_dask, "LOCAL_PROCESSES", False)
    spec = SweepSpec({"k_m2z": "1e5:2e6:6"}, "100:900:4", quantity="response")
    dask2 = ComputeOptions("local", 2, progress=False)

    def store(name):  # 12 chunks of 2 points
        return StoreOptions(tmp_path / name, chunk_points=2)

    seen = []
    real_tasks = sweep_dask._dask_tasks
    monkeypatch.setattr(sweep_dask, "_dask_tasks",
                        lambda *a: seen.append(real_tasks(*a)) or list(seen[-1]))
    local = run_sweep(m5, spec, store("a.zarr"), QUIET, "test")
    b = run_sweep(m5, spec, store("b.zarr"), dask2, "test")
    assert b.chunks == 12 and max(map(len, seen[0])) == sweep_dask.DASK_GROUP_MAX
    assert b.content_sha256 == local.content_sha256
    for name in local.dataset.data_vars:
        assert b.dataset[name].values.tobytes() == local.dataset[name].values.tobytes()

    real = sweep_dask._worker_chunks
    monkeypatch.setattr(sweep_dask, "_worker_chunks",  # a group comes back one chunk short
                        lambda *a: r[:-1] if len(r := real(*a)) > 1 else r)
    # whichever group finishes first is refused, with its chunks named
    with pytest.raises(ActivemountError,
                       match=r"chunks \[(2, 3, 4, 5\] came back malformed \(list of 3"
                             r"|6, 7\] came back malformed \(list of 1)\)"):
        run_sweep(m5, spec, store("c.zarr"), dask2, "test")


@pytest.mark.parametrize("enabled", [True, False])
def test_import_dask_pauses_the_collector_for_the_import_only(enabled):
    pytest.importorskip("distributed")
    import subprocess
    import sys

    code = ("import gc, sys; from activemount import sweep as sw; seen = []; "
            f"gc.enable() if {enabled} else gc.disable(); "
            "gc.callbacks.append(lambda phase, info: seen.append(phase)); sw.import_dask(); "
            "print('distributed' in sys.modules, gc.isenabled(), len(seen))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["True", str(enabled), "0"]  # imported, the collector as it was, no pass


def test_import_dask_reads_the_same_configuration_and_restores_yaml():
    """The import through libyaml gives dask the configuration its own import gives, and
    leaves ``yaml.safe_load`` as it was."""
    pytest.importorskip("distributed")
    import subprocess
    import sys

    dump = "import json, dask; print(json.dumps(dask.config.config, sort_keys=True, default=str))"
    ours = subprocess.run([sys.executable, "-c", (
        "import yaml; saved = yaml.safe_load; from activemount import sweep as sw; "
        "sw.import_dask(); assert yaml.safe_load is saved; " + dump)],
        capture_output=True, text=True, check=True).stdout
    plain = subprocess.run([sys.executable, "-c", "import distributed; " + dump],
                           capture_output=True, text=True, check=True).stdout
    assert len(ours) > 1000 and ours == plain


SPEC = SweepSpec({"k_m2z": "1e5:2e6:6"}, "100:900:4", quantity="cases")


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
