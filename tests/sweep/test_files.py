"""activemount.sweep.files: one writer per output (a lock naming its holder), write errors in one
line (a full disk), and chunk files written with O_DIRECT (write_durable): same bytes, same
store.

Chunks of a real sweep are at least ``DIRECT_MIN`` (1 MiB) large; the suite's sweeps are tiny,
so these tests lower the threshold to send every chunk file through the O_DIRECT path, and
force its fall-backs (a file system or device refusing O_DIRECT with EINVAL) and its errors."""

import errno
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from activemount.atomic import TEMP_PREFIX
from activemount.cli import main
from activemount.errors import ActivemountError
from activemount.sweep import files

from .conftest import _run, _same

HOLD_LOCK = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from activemount.sweep.files import OutputLock
    OutputLock(Path(sys.argv[1])).acquire()
    print("locked", flush=True)
    time.sleep(60)
""")


def test_second_writer_is_refused_naming_the_holder(tmp_path, capsys):
    out = tmp_path / "s.zarr"
    holder = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(out)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        code = main(["sweep", "--vary", "k_m2z=1e5:2e6:3", "--out", str(out), "--no-progress"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1, err
        assert f"pid {holder.pid}" in err and "being written by another sweep" in err
        assert not out.exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder is dead: its lock file (with its pid) is stale and taken over
    assert (tmp_path / "s.zarr.lock").read_text().strip() == str(holder.pid)
    code = main(["sweep", "--vary", "k_m2z=1e5:2e6:3", "--out", str(out), "--no-progress"])
    cap = capsys.readouterr()
    assert code == 0 and f"took over the lock of pid {holder.pid}" in cap.err
    assert not (tmp_path / "s.zarr.lock").exists()


FULL_DISK = textwrap.dedent("""
    import resource, signal, sys
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # write() fails with EFBIG instead
    limit = int(sys.argv[1])
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    from activemount.cli import main
    sys.exit(main(sys.argv[2:]))
""")


@pytest.mark.parametrize("name,limit", [("s.zarr", 3000), ("s.nc", 3000), ("s.nc", 60_000)])
def test_full_disk_names_the_file_and_leaves_no_temporary(tmp_path, name, limit):
    # 24 sets x 40 frequencies x 6 positions: zarr chunks of ~3-8 kB, a .nc of ~140 kB (its
    # space reserved before the first chunk computes, so a .nc fails on itself first)
    out, where = tmp_path / name, name
    proc = subprocess.run(
        [sys.executable, "-c", FULL_DISK, str(limit), "sweep", "--vary", "k_m2z=1e5:2e6:24",
         "--freq", "100:900:40", "--chunk-points", "160", "--out", str(out), "--no-progress"],
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "File too large" in proc.stderr, proc.stderr
    assert where in proc.stderr and "free some space or choose another --out" in proc.stderr
    left = [p for p in tmp_path.rglob("*") if p.name.endswith((".tmp", ".partial"))
            or p.name.startswith(TEMP_PREFIX)]
    assert left == [] and not out.exists()


def test_lock_is_exclusive_within_a_process_too(tmp_path):
    target = tmp_path / "x.zarr"
    with files.OutputLock(target):
        with pytest.raises(ActivemountError, match=f"pid {os.getpid()}"):
            files.OutputLock(target).acquire()
    assert not (tmp_path / "x.zarr.lock").exists()
    with files.OutputLock(target):  # free again
        pass


def _needs_direct(folder):
    """Skip unless ``folder``'s file system takes O_DIRECT (tmpfs does not)."""
    flag = getattr(os, "O_DIRECT", 0)
    if not flag:
        pytest.skip("no O_DIRECT on this platform")
    try:
        os.close(os.open(folder / ".probe", os.O_WRONLY | os.O_CREAT | flag, 0o644))
    except OSError:
        pytest.skip("this file system refuses O_DIRECT")
    finally:
        (folder / ".probe").unlink(missing_ok=True)


@pytest.mark.parametrize("n", [1, 4095, 4096, 4097, 3 * 4096 + 17, (1 << 20) + 5,
                               3 * (1 << 16), 3 * (1 << 16) + 1])
def test_write_durable_writes_exactly_the_bytes(tmp_path, monkeypatch, n):
    """Any length, in one piece or several (a 64 KiB buffer here: pieces end on blocks)."""
    monkeypatch.setattr(files, "DIRECT_MIN", 0)
    monkeypatch.setattr(files, "DIRECT_PIECE", 1 << 16)
    data = np.random.default_rng(n).integers(0, 256, n, dtype=np.uint8).tobytes()
    p = tmp_path / "f"
    files.write_durable(p, memoryview(data))
    assert p.read_bytes() == data  # the block padding is truncated away


def test_write_durable_uses_o_direct_above_the_threshold(tmp_path, monkeypatch):
    _needs_direct(tmp_path)
    flags = []
    real_open = os.open

    def spy(path, fl, *a, **kw):
        flags.append(fl)
        return real_open(path, fl, *a, **kw)

    monkeypatch.setattr(files.os, "open", spy)
    big = bytes(range(256)) * (files.DIRECT_MIN // 256 + 3)
    files.write_durable(tmp_path / "big", memoryview(big))
    files.write_durable(tmp_path / "small", memoryview(big[:1000]))
    assert [bool(f & os.O_DIRECT) for f in flags] == [True]  # small: a plain open()
    assert (tmp_path / "big").read_bytes() == big
    assert (tmp_path / "small").read_bytes() == big[:1000]


@pytest.mark.parametrize("where", ["open", "write"])
def test_write_durable_falls_back_when_o_direct_is_refused(tmp_path, monkeypatch, where):
    """tmpfs refuses O_DIRECT at open, some devices a buffer alignment at write: EINVAL."""
    _needs_direct(tmp_path)
    monkeypatch.setattr(files, "DIRECT_MIN", 0)
    real_open, real_write = os.open, os.write

    def open_(path, fl, *a, **kw):
        if where == "open" and fl & os.O_DIRECT:
            raise OSError(errno.EINVAL, "Invalid argument")
        return real_open(path, fl, *a, **kw)

    def write(fd, b):
        if where == "write":
            raise OSError(errno.EINVAL, "Invalid argument")
        return real_write(fd, b)

    monkeypatch.setattr(files.os, "open", open_)
    monkeypatch.setattr(files.os, "write", write)
    data = b"x" * 10_000
    p = tmp_path / "f"
    files.write_durable(p, memoryview(data))
    assert p.read_bytes() == data
    assert sorted(q.name for q in tmp_path.iterdir()) == ["f"]


def test_write_durable_reports_a_full_disk(tmp_path, monkeypatch):
    _needs_direct(tmp_path)
    monkeypatch.setattr(files, "DIRECT_MIN", 0)

    def full(fd, b):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files.os, "write", full)
    with pytest.raises(OSError) as exc:
        files.write_durable(tmp_path / "f", memoryview(b"x" * 10_000))
    assert exc.value.errno == errno.ENOSPC


def test_sweep_through_o_direct_round_trips_and_resumes(m5, ref, tmp_path, monkeypatch):  # noqa: F811
    """Every chunk file through the O_DIRECT path: the store is the in-memory result bit for
    bit, each file decodes to exactly its chunk, and the finished store verifies on re-run."""
    monkeypatch.setattr(files, "DIRECT_MIN", 0)
    out = tmp_path / "d.zarr"
    run = _run(m5, out, table="none")
    assert run.points_computed == 60 and run.chunks == 6
    _same(run.dataset, ref)
    again = _run(m5, out, table="none")
    assert again.finished_before and again.points_computed == 0 and again.chunks_verified == 6
    # a chunk damaged after an O_DIRECT write is caught like any other
    p = out / "rms_m" / "1.0.0"
    p.write_bytes(p.read_bytes()[:-3])
    with pytest.warns(RuntimeWarning, match="failed verification"):
        fixed = _run(m5, out, table="none")
    assert fixed.points_computed == 10
    _same(fixed.dataset, ref)
