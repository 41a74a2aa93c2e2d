"""activemount.sweep.store, the sweep store under faults: damaged chunks, a lost manifest, a
write error in flight, edge chunks.

Every damaged store is re-run through the same sweep; the run must report the damage in one
line, recompute exactly what it cannot verify and end with the dataset of an undamaged run,
bit for bit.  (Kills at every stage: tests/sweep/test_run.py.)"""

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import zarr

from activemount.atomic import TEMP_PREFIX
from activemount.cli import main
from activemount.errors import ActivemountError
from activemount.sweep import StoreOptions, SweepSpec, run_sweep, sweep
from activemount.sweep import store as st
from activemount.sweep.layout import DIGEST

from .conftest import QUIET, SPEC, _run, _same


def _fresh(m5, tmp_path, name="s.zarr", spec=SPEC, **store):
    out = tmp_path / name
    run = _run(m5, out, spec, **store)
    assert run.points_computed == 60 and run.chunks == 6
    return out


def _chunk(out, var="rms_m", i=1):
    return out / var / f"{i}.0.0"


def _zeros(out):
    zarr.open_array(str(out / "rms_m"), mode="r+")[2:4] = 0.0


def _swap(out):
    a, b = _chunk(out, i=1), _chunk(out, i=2)
    tmp = a.with_name("x")
    a.rename(tmp)
    b.rename(a)
    tmp.rename(b)


def _nan(out):
    arr = zarr.open_array(str(out / "response_im_m"), mode="r+")
    arr[3, 2, 1] = np.nan


def _truncate(out):
    p = _chunk(out)
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _empty(out):
    _chunk(out).write_bytes(b"")


def _bitflip(out):
    p = _chunk(out)
    b = bytearray(p.read_bytes())
    b[len(b) // 2] ^= 0x10
    p.write_bytes(bytes(b))


def _delete(out):
    _chunk(out).unlink()


DAMAGE = {"zeros": _zeros, "swapped": _swap, "nan": _nan, "truncated": _truncate,
          "emptied": _empty, "bitflip": _bitflip, "deleted": _delete}
RECOMPUTED = {"swapped": 20}  # two chunks; the others damage one


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_damaged_chunk_is_recomputed(m5, ref, tmp_path, damage):
    out = _fresh(m5, tmp_path)
    DAMAGE[damage](out)
    with pytest.warns(RuntimeWarning, match="failed verification") as rec:
        run = _run(m5, out)
    notes = [str(w.message) for w in rec]
    assert len(notes) == 1 and "\n" not in notes[0]
    assert run.points_computed == RECOMPUTED.get(damage, 10)
    assert run.chunks_verified == 6 - RECOMPUTED.get(damage, 10) // 10
    _same(run.dataset, ref)
    _same(xr.open_zarr(out).load(), ref)  # what any reader sees afterwards


def test_foreign_chunk_is_recomputed(m5, ref, tmp_path):
    out = _fresh(m5, tmp_path)
    other = _fresh(m5, tmp_path, "other.zarr", SweepSpec({"k_m2z": "2e5:3e6:12"}, "100:900:5"))
    shutil.copy(_chunk(other, i=4), _chunk(out, i=4))  # valid data of another sweep
    with pytest.warns(RuntimeWarning, match=r"1 chunk\(s\) failed verification .*4: rms_m: "
                                            r"checksum"):
        run = _run(m5, out)
    assert run.points_computed == 10
    _same(run.dataset, ref)


def test_down_cast_array_is_recreated(m5, ref, tmp_path):
    out = _fresh(m5, tmp_path)
    root = zarr.open_group(str(out), mode="r+")
    data = root["rms_m"][:].astype(np.float32)
    attrs = root["rms_m"].attrs.asdict()
    root.create_array("rms_m", shape=data.shape, chunks=root["response_re_m"].chunks,
                      dtype="float32", overwrite=True, attributes=attrs)[:] = data
    with pytest.warns(RuntimeWarning, match="rms_m: dtype float32, expected float64; recreated"):
        run = _run(m5, out)
    assert run.points_computed == 60  # every chunk of the variable is gone
    _same(run.dataset, ref)
    assert xr.open_zarr(out)["rms_m"].dtype == np.float64


@pytest.mark.parametrize("how", ["missing", "garbled", "truncated"])
def test_lost_manifest_is_recovered_not_a_different_sweep(m5, ref, tmp_path, how):
    out = _fresh(m5, tmp_path)
    manifest = out / "activemount" / "manifest.jsonl"
    if how == "missing":
        manifest.unlink()
    elif how == "garbled":
        manifest.write_text("{not json")
    else:
        manifest.write_bytes(manifest.read_bytes()[:40])
    with pytest.warns(RuntimeWarning, match="manifest missing or unreadable; recovered"):
        run = _run(m5, out)
    assert run.points_computed == 60  # nothing could be vouched for
    _same(run.dataset, ref)
    again = _run(m5, out)
    assert again.points_computed == 0 and again.finished_before


def test_torn_manifest_line_costs_only_its_chunk(m5, ref, tmp_path):
    out = _fresh(m5, tmp_path)
    manifest = out / "activemount" / "manifest.jsonl"
    lines = manifest.read_bytes().split(b"\n")
    lines[3] = lines[3][: len(lines[3]) // 2]  # chunk 2's record, cut as by a kill mid-append
    manifest.write_bytes(b"\n".join(lines))
    run = _run(m5, out)  # nothing to report: the chunk is simply missing
    assert run.points_computed == 10 and run.chunks_verified == 5
    _same(run.dataset, ref)


def test_different_sweep_and_foreign_folder_are_refused(m5, tmp_path):
    out = _fresh(m5, tmp_path)
    with pytest.raises(ActivemountError, match="holds a different sweep.*`overwrite`"):
        _run(m5, out, SweepSpec(SPEC.vary, "100:900:6"))
    run = _run(m5, out, SweepSpec(SPEC.vary, "100:900:6"), overwrite=True)
    assert run.points_computed == 72
    mine = tmp_path / "mine.zarr"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    for overwrite in (False, True):
        with pytest.raises(ActivemountError, match="not a zarr store|different"):
            _run(m5, mine, overwrite=overwrite)
    assert (mine / "notes.txt").read_text() == "keep me"


def test_stale_temporaries_are_removed(m5, tmp_path):
    out = _fresh(m5, tmp_path, "s.nc.parts.zarr", table="none")  # left by a killed .nc run
    dead = _dead_pid()
    (tmp_path / ".s.nc.tmp").write_bytes(b"x" * 1000)  # the old fixed temp name
    (tmp_path / f".activemount-tmp-{dead}-deadbeef-s.nc").write_bytes(b"x")
    (tmp_path / f".activemount-tmp-{dead}-deadbeef-s.csv").write_bytes(b"x")
    (out / "rms_m" / f".activemount-tmp-{dead}-deadbeef-1.0.0").write_bytes(b"x")
    (out / "rms_m" / "1.0.0.0123abcd.partial").write_bytes(b"x")  # zarr's own temporary
    run = _run(m5, tmp_path / "s.nc")
    assert run.points_computed == 0 and run.chunks_verified == 6
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == ["s.csv", "s.nc"], left


def _dead_pid() -> int:
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True)
    return int(proc.stdout)


def test_concurrent_sweep_refused_while_first_finishes_intact(m5, ref, tmp_path, capsys):
    """A real sweep stopped mid-write holds the lock; a second one is refused; the first ends."""
    out = tmp_path / "s.nc"
    env = dict(os.environ, ACTIVEMOUNT_TEST_KILL="chunk-written:3:STOP")
    cmd = [sys.executable, "-m", "activemount", "sweep", "--vary", "k_m2z=1e5:2e6:12",
           "--freq", "100:900:5", "--chunk-points", "10", "--out", str(out), "--no-progress"]
    first = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    try:
        _wait_stopped(first.pid)
        code = main(cmd[3:])
        err = capsys.readouterr().err
        assert code == 2 and f"pid {first.pid}" in err and err.count("\n") == 1, err
    finally:
        os.kill(first.pid, signal.SIGCONT)
        stdout, stderr = first.communicate(timeout=120)
    assert first.returncode == 0, stderr
    ds = xr.load_dataset(out, engine="h5netcdf")
    _same(ds, ref)


def _wait_stopped(pid, timeout=120.0):
    import time

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        with open(f"/proc/{pid}/stat") as fh:
            if fh.read().rsplit(")", 1)[1].split()[0] == "T":
                return
        time.sleep(0.05)
    raise AssertionError("the sweep never reached the stop point")


def test_content_hash_is_layout_independent(m5, tmp_path):
    """The .nc exported from a store carries the store's content hash, and verifies."""
    z = _run(m5, tmp_path / "a.zarr")
    n = _run(m5, tmp_path / "a.nc", table="none")
    assert z.content_sha256 == n.content_sha256
    assert xr.open_zarr(tmp_path / "a.zarr").attrs["content_sha256"] == z.content_sha256
    lines = (tmp_path / "a.zarr/activemount/manifest.jsonl").read_text().splitlines()
    doc = json.loads(lines[0])
    assert doc["complete"] and doc["content_sha256"] == z.content_sha256 and len(lines) == 7
    assert Path(tmp_path / "a.csv").exists()  # from the .zarr run; the .nc run had none


@pytest.mark.parametrize("vary,freq,chunk_points,chunks", [
    ({"k_m2z": "1e5:2e6:7"}, "100:900:5", 10, 4),  # last chunk: one set (an edge chunk)
    ({"k_m2z": "1e5:2e6:3"}, "100:900:5", 3, 6),  # frequencies split, edge in frequency
    ({"k_m2z": "1e5:2e6:3", "m_1": "1.5:2:2"}, "100:900:4", 5, 6),  # two grid axes
])
def test_edge_and_split_chunks_round_trip(m5, tmp_path, vary, freq, chunk_points, chunks):
    spec = SweepSpec(vary, freq)
    mem = sweep(m5, spec, StoreOptions(chunk_points=chunk_points), QUIET, "t")
    store = StoreOptions(tmp_path / "e.zarr", table="none", chunk_points=chunk_points)
    run = run_sweep(m5, spec, store, QUIET, "t")
    assert run.chunks == chunks
    _same(run.dataset, mem)
    again = run_sweep(m5, spec, store, QUIET, "t")
    assert again.finished_before and again.chunks_verified == chunks


def test_store_written_without_zarr_is_what_zarr_writes(m5, ref, tmp_path):
    """A new store's JSON metadata and consolidated .zmetadata are zarr's own, byte for value."""
    out = _fresh(m5, tmp_path, table="none")
    root = zarr.open_group(str(out), mode="r", zarr_format=2)
    scratch = zarr.open_group(str(tmp_path / "z.zarr"), mode="w", zarr_format=2)
    with st._quiet():  # zarr's note about the manifest file
        names = sorted(root.array_keys())
    assert names == sorted(list(ref.data_vars) + list(ref.coords))
    for name in names:
        arr = root[name]
        twin = scratch.create_array(name, shape=arr.shape, chunks=arr.chunks, dtype=arr.dtype,
                                    fill_value=arr.fill_value, compressors=arr.compressors,
                                    attributes=arr.attrs.asdict())
        assert twin is not None
        for f in (".zarray", ".zattrs"):
            assert json.loads((out / name / f).read_text()) == \
                json.loads((tmp_path / "z.zarr" / name / f).read_text()), (name, f)
    meta = json.loads((out / "rms_m" / ".zarray").read_text())
    assert meta["fill_value"] == "NaN" and meta["compressor"]["cname"] == "lz4"
    copy = tmp_path / "copy.zarr"
    shutil.copytree(out, copy)
    with st._quiet():
        zarr.consolidate_metadata(str(copy), zarr_format=2)
    theirs = json.loads((copy / ".zmetadata").read_text())
    for doc in theirs["metadata"].values():  # zarr-python 3 adds its own (empty) record of
        doc.pop("consolidated_metadata", None)  # a nested group's consolidation
    assert theirs == json.loads((out / ".zmetadata").read_text())
    _same(xr.open_zarr(out, consolidated=True).load(), ref)
    rec = json.loads((out / "activemount" / "manifest.jsonl").read_text().splitlines()[1])
    assert set(rec["record"]["rms_m"]) == {DIGEST, "dtype", "shape"}


def test_write_error_in_flight_keeps_the_chunks_before_it(m5, ref, tmp_path, monkeypatch):
    """Chunks are written while the next ones compute; a failed write (disk full) is a one-line
    error, the chunks before it stay recorded, the ones after it are not, no temporary stays."""
    import errno

    out = tmp_path / "s.zarr"
    real = st.ChunkStore._put_chunk

    def put(self, v, i, a):
        if i == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path / v.name))
        return real(self, v, i, a)

    monkeypatch.setattr(st.ChunkStore, "_put_chunk", put)
    with pytest.raises(ActivemountError, match="No space left on device; free some space"):
        _run(m5, out, table="none")
    assert [p for p in out.rglob(f"{TEMP_PREFIX}*")] == []
    monkeypatch.setattr(st.ChunkStore, "_put_chunk", real)
    run = _run(m5, out, table="none")
    assert run.chunks_verified == 3 and run.points_computed == 30
    _same(run.dataset, ref)
