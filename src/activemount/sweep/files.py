"""Durable files of a sweep's output: one writer, write errors in one line, durable writes.

One writer per output: ``<out>.lock`` is held with ``fcntl.flock`` for the whole run (the
kernel drops it when the holder dies, so a stale lock is simply taken over).  Every file a
sweep replaces is written to a per-process temporary name (:mod:`activemount.atomic`),
fsynced and renamed; temporaries left by killed runs are removed under the lock.  A large
chunk file goes to the disk through ``O_DIRECT`` (:func:`write_durable`).  :func:`checkpoint`
is the fault-injection hook of the kill tests.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import mmap
import os
import re
import signal
import threading
from pathlib import Path

from ..atomic import clean_stale_temps
from ..errors import ActivemountError


# --- files: per-process temporaries (activemount.atomic), one writer ---------------------------
def write_error(exc: OSError, path) -> ActivemountError:
    """A one-line error naming the file a write failed on (disk full, file too large, ...)."""
    where = getattr(exc, "filename", None) or path
    code = exc.errno
    if code is None:  # h5py puts the C errno in its message
        m = re.search(r"errno = (\d+)", str(exc))
        code = int(m.group(1)) if m else None
    why = os.strerror(code) if code else (exc.strerror or " ".join(str(exc).split())[:120]
                                          or type(exc).__name__)
    fix = ("free some space or choose another `out`" if code in (errno.ENOSPC, errno.EFBIG,
                                                                   errno.EDQUOT)
           else "choose another `out`")
    return ActivemountError(f"cannot write {str(where)!r}: {why}; {fix}")


def reserve(path: Path, nbytes: int) -> None:
    """Fail now, with the file's name, if ``nbytes`` cannot be written at ``path``.

    Allocates (and truncates again) the file: a full disk or a file-size limit is an error
    before a library such as HDF5, which handles a failed write badly, touches the file.
    """
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        os.posix_fallocate(fd, 0, max(1, int(nbytes)))
        os.ftruncate(fd, 0)
    finally:
        os.close(fd)


def remove_stale_temps(folder: Path, names) -> list[Path]:
    """Remove temporaries of ``names`` left in ``folder`` by killed runs (call under the lock).

    This version's per-process names (:mod:`activemount.atomic`) and the fixed
    ``.<name>.tmp`` of older versions (a 640 MB ``.x.nc.tmp`` was seen).
    """
    removed = []
    if not folder.is_dir():
        return removed
    for name in names:
        removed += clean_stale_temps(folder, name)
        old = folder / f".{name}.tmp"
        if old.is_file():
            old.unlink(missing_ok=True)
            removed.append(old)
    return removed


class OutputLock:
    """Exclusive lock on an output: ``<out>.lock`` held with ``fcntl.flock`` while writing.

    A second writer is refused in one line naming the holder's pid.  The kernel releases a
    dead holder's lock, so a lock file left by a killed run is taken over (``stale_pid``).
    """

    def __init__(self, target: Path):
        self.target = Path(target)
        self.path = self.target.with_name(self.target.name + ".lock")
        self.fd: int | None = None
        self.stale_pid: int | None = None

    def acquire(self) -> OutputLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(100):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_pid(fd)
                os.close(fd)
                who = f"pid {holder}" if holder else "another process"
                raise ActivemountError(
                    f"out: {self.target} is being written by another sweep ({who}, lock "
                    f"{self.path.name}); wait for it to finish or stop it") from None
            try:  # a finishing holder may have unlinked the file between open and flock
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        else:  # pragma: no cover - only under a storm of writers
            raise ActivemountError(f"out: cannot lock {self.path}")
        old = _read_pid(fd)
        self.stale_pid = old if old and old != os.getpid() else None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        os.fsync(fd)
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)  # while still holding it: see the inode check in acquire
        os.close(self.fd)
        self.fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return int(text) if text.isdigit() else None
    except OSError:
        return None


# --- durable writes ---------------------------------------------------------------------------
#: chunk files at least this large are written with ``O_DIRECT`` (see :func:`write_durable`)
DIRECT_MIN = 1 << 20
#: ``O_DIRECT``'s alignment of buffer, offset and length (the largest logical block in use)
DIRECT_ALIGN = 4096
#: ... and the aligned buffer per writer thread the bytes pass through, piece by piece
DIRECT_PIECE = 8 << 20
_O_DIRECT = getattr(os, "O_DIRECT", 0)
_LOCAL = threading.local()


def _aligned_buffer() -> memoryview:
    """This thread's page-aligned buffer of :data:`DIRECT_PIECE` bytes (reused)."""
    buf = getattr(_LOCAL, "buf", None)
    if buf is None or len(buf) != DIRECT_PIECE:
        buf = _LOCAL.buf = mmap.mmap(-1, DIRECT_PIECE)
    return memoryview(buf)


def write_durable(path: Path, data) -> None:
    """Write a new file ``path`` with the bytes ``data`` and fsync it before returning.

    A large file goes through ``O_DIRECT``: the bytes are copied, a piece at a time, into an
    aligned buffer and sent to the disk from there, not into the page cache first (on a VM
    whose free pages the host reclaims, filling fresh page-cache pages cost more CPU than
    compressing the chunk); the zero padding of the last block is truncated away and the file
    fsynced (its size, the device cache).  A file system without ``O_DIRECT`` (tmpfs, ...)
    gets a plain write.
    """
    data = memoryview(data).cast("B")
    n = len(data)
    if _O_DIRECT and n >= DIRECT_MIN and _write_direct(path, data, n):
        return
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def _write_direct(path: Path, data: memoryview, n: int) -> bool:
    """``O_DIRECT`` write of a new file; False (nothing left at ``path``) if refused."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | _O_DIRECT, 0o644)
    except OSError as exc:
        if exc.errno == errno.EINVAL:
            return False
        raise
    try:
        buf = _aligned_buffer()
        for off in range(0, n, DIRECT_PIECE):  # every piece but the last fills the buffer
            m = min(DIRECT_PIECE, n - off)
            padded = -(-m // DIRECT_ALIGN) * DIRECT_ALIGN
            buf[:m] = data[off:off + m]
            buf[m:padded] = bytes(padded - m)
            done = 0
            while done < padded:
                done += os.write(fd, buf[done:padded])
        os.ftruncate(fd, n)
        os.fsync(fd)
    except OSError as exc:
        os.close(fd)
        if exc.errno != errno.EINVAL:
            raise
        os.unlink(path)  # an alignment the device refuses: the plain write
        return False
    os.close(fd)
    return True


# --- fault injection (tests only) ----------------------------------------------------------
def checkpoint(stage: str) -> None:
    """``ACTIVEMOUNT_TEST_KILL=STAGE:N[:STOP]`` kills (or stops) the process at the N-th STAGE.

    The fault-injection tests use it to interrupt a sweep at every stage of a write; unset,
    it costs one dictionary look-up.
    """
    spec = os.environ.get("ACTIVEMOUNT_TEST_KILL")
    if not spec:
        return
    name, _, rest = spec.partition(":")
    if name != stage:
        return
    n, _, how = rest.partition(":")
    count = _COUNTS.get(stage, 0) + 1
    _COUNTS[stage] = count
    if count == int(n or 1):
        os.kill(os.getpid(), signal.SIGSTOP if how == "STOP" else signal.SIGKILL)


_COUNTS: dict[str, int] = {}
