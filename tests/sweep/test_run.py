"""activemount.sweep.run: resume after an interruption equals an uninterrupted run, the memory
guard and an existing output; a sweep killed (SIGKILL) at every stage of its writes resumes
into the same bytes.

The kill runs are `activemount sweep` in a subprocess.  ACTIVEMOUNT_TEST_KILL=STAGE:N makes it
SIGKILL itself at the N-th STAGE: after a chunk's data is in the store but before the manifest
records it, after a manifest rename, after the store's metadata is consolidated, in the middle
of the netCDF export, with the complete .nc still under its temporary name, after the .nc is
renamed but before the store is removed, and with the table still a temporary.  Then seeded
random-time kills.  Every interrupted sequence ends, after a plain re-run, with a dataset
bit-identical to an uninterrupted run's, no temporary and no lock left behind."""

import json
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr
from conftest import interrupt_at_chunk

from activemount.errors import ActivemountError
from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, run_sweep, sweep
from activemount.sweep import compute as sweep_compute
from activemount.sweep import plan as sweep_plan

QUIET = ComputeOptions(progress=False)


def test_resume_after_interruption_equals_uninterrupted(m5, tmp_path, monkeypatch):
    spec = SweepSpec({"k_m2z": "1e5:2e6:12"}, "100:900:5")
    out = tmp_path / "run.nc"
    ref = sweep(m5, spec, StoreOptions(tmp_path / "ref.nc", chunk_points=10), QUIET, "test")
    real = interrupt_at_chunk(monkeypatch, 3)
    store = StoreOptions(out, chunk_points=10)
    with pytest.raises(KeyboardInterrupt, match="resume"):
        sweep(m5, spec, store, QUIET, "test")
    assert not out.exists()  # no partial output file
    lines = (tmp_path / "run.nc.parts.zarr/activemount/manifest.jsonl").read_text().splitlines()
    assert [json.loads(ln)["chunk"] for ln in lines[1:]] == [0, 1]  # finished chunks are kept
    monkeypatch.setattr(sweep_compute, "evaluate_chunk", real)
    run = run_sweep(m5, spec, store, QUIET, "test")
    assert (run.chunks, run.chunks_verified, run.points_computed) == (6, 2, 40)
    ds = run.dataset
    assert ds.identical(ref.assign_attrs(ds.attrs))
    assert xr.load_dataset(out, engine="h5netcdf")["rms_m"].equals(ref["rms_m"])
    assert not (tmp_path / "run.nc.parts.zarr").exists()
    assert not (tmp_path / "run.nc.lock").exists()


def test_memory_guard_and_existing_output(m5, tmp_path, monkeypatch):
    monkeypatch.setattr(sweep_plan, "_available_memory", lambda: 1000)
    with pytest.raises(ActivemountError, match="GiB"):
        sweep(m5, SweepSpec({"k_m2z": "1e5:2e6:10"}, "1:100:10"), compute=QUIET)
    monkeypatch.undo()
    out = tmp_path / "o.nc"
    three, four = SweepSpec({"k_m2z": "1e5:2e6:3"}, "400"), SweepSpec({"k_m2z": "1e5:2e6:4"}, "400")
    sweep(m5, three, StoreOptions(out), QUIET, "a")
    before = out.read_bytes()
    with pytest.raises(ActivemountError, match="`overwrite`"):
        sweep(m5, four, StoreOptions(out), QUIET)
    assert out.read_bytes() == before
    # the same command again returns the finished result without recomputing
    again = sweep(m5, three, StoreOptions(out), QUIET, "a")
    assert again.sizes["k_m2z"] == 3
    sweep(m5, four, StoreOptions(out, overwrite=True), QUIET)


SWEEP = ["sweep", "--vary", "k_m2z=1e5:2e6:12", "--freq", "100:900:5", "--chunk-points", "10",
         "--quantity", "response", "--positions", "P1,P4,P5_horiz", "--no-progress"]
# the stages in the order a run meets them; N counts within one process
STAGES = ["chunk-written:2", "manifest-written:3", "chunk-written:2", "store-consolidated:1",
          "nc-chunk:3", "nc-closed:1", "nc-published:1", "table-written:1"]


def _run(out, kill=None, wait=True):
    env = dict(os.environ)
    env.pop("ACTIVEMOUNT_TEST_KILL", None)
    if kill:
        env["ACTIVEMOUNT_TEST_KILL"] = kill
    cmd = [sys.executable, "-m", "activemount", *SWEEP, "--out", str(out)]
    if not wait:
        return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)


def _load(path):
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return ds.load()


def _assert_same_bytes(a, b):
    assert sorted(a.variables) == sorted(b.variables)
    for name in a.variables:
        x, y = a[name].values, b[name].values
        assert x.dtype == y.dtype and x.shape == y.shape
        if x.dtype.kind in "OU":
            assert x.tolist() == y.tolist(), name
        else:
            assert x.tobytes() == y.tobytes(), name
    assert a.attrs["content_sha256"] == b.attrs["content_sha256"]


def _assert_clean(folder, out):
    names = sorted(p.name for p in folder.iterdir())
    assert names == sorted([out.name, out.stem + ".csv"]), names
    temps = [p for p in folder.rglob("*") if p.name.startswith(".activemount-tmp-")
             or p.name.endswith((".partial", ".tmp"))]
    assert temps == [], temps


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run (in process: the same bytes as the command's, by design)."""
    import activemount as am
    from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, run_sweep

    folder = tmp_path_factory.mktemp("ref")
    out = folder / "s.nc"
    run_sweep(am.Model("paper-5dof"),
              SweepSpec(["k_m2z=1e5:2e6:12"], "100:900:5", positions=["P1", "P4", "P5_horiz"]),
              StoreOptions(out, chunk_points=10), ComputeOptions(progress=False))
    return _load(out), (folder / "s.csv").read_bytes()


def test_kill_at_every_stage_then_resume(tmp_path, reference):
    ref, ref_csv = reference
    out = tmp_path / "s.nc"
    for stage in STAGES:
        proc = _run(out, kill=stage)
        assert proc.returncode == -signal.SIGKILL, (stage, proc.returncode, proc.stderr)
    assert not (tmp_path / "s.csv").exists()  # killed while it was a temporary
    proc = _run(out)
    assert proc.returncode == 0, proc.stderr
    _assert_same_bytes(_load(out), ref)
    assert (tmp_path / "s.csv").read_bytes() == ref_csv
    _assert_clean(tmp_path, out)


def test_kill_at_random_times_then_resume(tmp_path, reference):
    """Seeded random SIGKILLs of a sweep into a .zarr store, then a plain re-run."""
    ref, _ = reference
    rng = random.Random(20261215)
    out = tmp_path / "s.zarr"
    for _ in range(2):
        proc = _run(out, wait=False)
        time.sleep(rng.uniform(0.5, 4.0))  # import, kernel cache, chunks, finish: anywhere
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
    proc = _run(out)
    assert proc.returncode == 0, proc.stderr
    with xr.open_zarr(out) as ds:
        for name in ref.data_vars:
            assert np.asarray(ds[name].values).tobytes() == ref[name].values.tobytes()
        assert ds.attrs["content_sha256"] == ref.attrs["content_sha256"]
    _assert_clean(tmp_path, out)
