"""activemount.sweep.options: store and compute options, checked when made."""

import os
from pathlib import Path

import pytest

from activemount.errors import ActivemountError
from activemount.sweep import ComputeOptions, StoreOptions
from activemount.sweep.options import CHUNK_POINTS, out_paths


def test_store_defaults_and_paths(tmp_path):
    s = StoreOptions()
    assert (s.out, s.overwrite, s.table, s.chunk_points) == (None, False, "auto", CHUNK_POINTS)
    assert s.table_path is None
    nc = StoreOptions(str(tmp_path / "a.nc"))
    assert nc.out == tmp_path / "a.nc" and nc.table_path == tmp_path / "a.csv"
    assert StoreOptions(tmp_path / "a.zarr", table="parquet").table_path == tmp_path / "a.parquet"
    assert StoreOptions(tmp_path / "a.zarr", table="none").table_path is None
    assert out_paths(tmp_path / "a.nc") == (tmp_path / "a.nc", tmp_path / "a.nc.parts.zarr")
    assert out_paths(tmp_path / "a.zarr") == (tmp_path / "a.zarr",) * 2


def test_store_refusals(tmp_path):
    (tmp_path / "file.zarr").write_text("x")
    (tmp_path / "dir.nc").mkdir()
    (tmp_path / "plain").write_text("x")
    for kw, message in (
            ({"table": "xls"}, "table: 'xls' is not one of auto, csv, parquet, none"),
            ({"chunk_points": 0}, "chunk_points: must be an integer >= 1, got 0"),
            ({"out": tmp_path / "a.txt"}, "out: 'a.txt' must end in .zarr"),
            ({"out": tmp_path / ".zarr"}, "out: '.zarr' must end in .zarr"),
            ({"out": tmp_path / "file.zarr"}, "is a file, not a zarr store"),
            ({"out": tmp_path / "dir.nc"}, "is a folder; give a file name"),
            ({"out": tmp_path / "plain" / "a.nc"}, "is a file, not a folder")):
        with pytest.raises(ActivemountError) as exc:
            StoreOptions(**kw)
        assert message in str(exc.value) and "\n" not in str(exc.value)
    assert not list(Path(tmp_path).glob("*.lock"))


def test_store_refuses_a_folder_it_cannot_write(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(ActivemountError, match="out: cannot write in"):
            StoreOptions(ro / "a.zarr")
    finally:
        ro.chmod(0o700)


@pytest.mark.parametrize("kw, message", [
    ({"scheduler": "not a url"}, "scheduler: 'not a url' is not a Dask scheduler address"),
    ({"scheduler": "host"}, "is not a Dask scheduler address"),
    ({"workers": 0}, "workers: must be >= 1, got 0"),
    ({"workers": True}, "workers: must be >= 1, got True"),
    ({"workers": 1.5}, "workers: must be >= 1, got 1.5"),
])
def test_compute_refusals(kw, message):
    with pytest.raises(ActivemountError, match=message):
        ComputeOptions(**kw)


def test_compute_accepts_local_and_addresses():
    for scheduler in (None, "local", "tcp://10.0.0.1:8786", "127.0.0.1:8786",
                      "tls://[::1]:8786"):
        assert ComputeOptions(scheduler, 2).scheduler == scheduler
    assert ComputeOptions().capped_workers() is None
    assert ComputeOptions(workers=1).capped_workers() == 1


def test_workers_capped_to_the_cores_unless_forced():
    cores = __import__("os").cpu_count()
    def capped(scheduler, workers, forced):
        return ComputeOptions(scheduler, workers, forced).capped_workers()

    with pytest.warns(RuntimeWarning, match=f"capped to the {cores} cores"):
        assert capped("local", cores + 5, False) == cores
    assert capped("local", cores + 5, True) == cores + 5
    assert capped(None, 1, False) == 1
    threads = __import__("numba").config.NUMBA_NUM_THREADS
    for forced in (False, True):  # in process: the kernel threads Numba has, forced or not
        with pytest.warns(RuntimeWarning, match=f"capped to the {threads} kernel threads"):
            assert capped(None, threads + 3, forced) == threads
    assert capped("tcp://10.0.0.1:8786", cores + 5, False) == cores + 5  # remote: its own
