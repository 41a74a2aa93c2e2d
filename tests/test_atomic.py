"""Atomic writes: all or nothing, no temporaries left, stale ones cleaned."""

import os
import subprocess
import sys

import pytest

from activemount import atomic


def test_write_text_replaces_atomically(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    atomic.write_text(target, "new")
    assert target.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_failed_writer_leaves_target_and_no_temp(tmp_path):
    target = tmp_path / "out.bin"
    target.write_bytes(b"keep")
    with pytest.raises(RuntimeError):
        with atomic.atomic_path(target) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("writer failed")
    assert target.read_bytes() == b"keep"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_writer_that_writes_nothing_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        with atomic.atomic_path(tmp_path / "x.npz"):
            pass
    assert list(tmp_path.iterdir()) == []


def test_directory_targets(tmp_path):
    target = tmp_path / "store.zarr"
    for content in ("one", "two"):
        with atomic.atomic_path(target) as tmp:
            tmp.mkdir()
            (tmp / "data").write_text(content)
        assert (target / "data").read_text() == content
    assert [p.name for p in tmp_path.iterdir()] == ["store.zarr"]


def test_temp_names_are_unique_per_call_and_process(tmp_path):
    a, b = atomic.temp_path(tmp_path / "f"), atomic.temp_path(tmp_path / "f")
    assert a != b and str(os.getpid()) in a.name


def test_clean_stale_temps_removes_only_dead_writers(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    stale = tmp_path / f"{atomic.TEMP_PREFIX}{dead}-abcd1234-out.nc"
    stale.write_bytes(b"x" * 10)
    mine = atomic.temp_path(tmp_path / "out.nc")
    mine.write_bytes(b"y")
    other = tmp_path / "unrelated.nc"
    other.write_bytes(b"z")
    removed = atomic.clean_stale_temps(tmp_path, "out.nc")
    assert removed == [stale]
    assert mine.exists() and other.exists() and not stale.exists()


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    from activemount.atomic import write_bytes, write_with

    p = tmp_path / "f.json"
    write_bytes(p, b"old")

    def boom(fh):
        fh.write(b"half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        write_with(p, boom)
    assert p.read_bytes() == b"old" and [x.name for x in tmp_path.iterdir()] == ["f.json"]
