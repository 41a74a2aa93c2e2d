"""Sweep store: a chunked, compressed zarr store written chunk by chunk, every chunk verified.

A store is a zarr (format 2) directory that ``xarray.open_zarr`` reads as the sweep's labelled
dataset.  Beside the data variables and coordinates it holds a small zarr group ``activemount/``
whose ``manifest.jsonl`` names the sweep (its key), the layout (dimensions, shapes, dtypes, the
chunk grid) and, for every finished chunk, the checksum (xxh3-128), shape and dtype of each
variable's bytes as they were written.  That manifest is the whole resume mechanism: the chunks
in the store are the chunks it records, and each one is read back and checked against its
record before it is used, so a chunk that was damaged, swapped, truncated, emptied, down-cast,
bit-flipped or copied from another sweep is recomputed (and reported), never kept.

A finished dataset carries ``content_sha256``: the sha256 of its key, its coordinate digests
and every chunk digest in order.  It does not depend on how a file stores its bytes, so the
same hash verifies the zarr store and a netCDF4 file exported from it (read slab by slab).
The chunk checksum is the 128-bit xxh3 (~20 GB/s): sha256 (~1 GB/s) was a third of a stored
sweep's CPU time beside the kernels, and a chunk checksum guards against damage, not forgery
(whoever can rewrite a chunk can rewrite the manifest).

One writer per output: ``<out>.lock`` is held with ``fcntl.flock`` for the whole run (the
kernel drops it when the holder dies, so a stale lock is simply taken over).  Every file this
module replaces is written to a per-process temporary name, fsynced, renamed and its folder
fsynced; so is every chunk file, as it is written (its folder when the store is finished).

A new store is written without the ``zarr`` library (its format-2 metadata are a few JSON
files, its chunks blosc-compressed C-ordered bytes, as ``zarr`` writes them); ``zarr`` reads
every chunk that is verified or exported, and opens a store that is resumed.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import math
import mmap
import os
import shutil
import threading
import time
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import (
    TEMP_PREFIX,
    atomic_path,
    clean_stale_temps,
    fsync_dir,
    fsync_file,
    temp_path,
    write_bytes,
)
from ..errors import ActivemountError

FORMAT = "activemount-sweep-store/2"  # /1 recorded sha256 per chunk: recomputed on resume
#: the per-chunk checksum recorded in the manifest
DIGEST = "xxh3_128"
MANIFEST_GROUP = "activemount"
MANIFEST = "manifest.jsonl"
CONVENTIONS = "CF-1.10"
#: coordinate values written per block (bounded memory for a sample axis of 10^9 sets)
COORD_BLOCK = 1 << 20
#: the manifest's appended chunk records are fsynced at most this often [s] (and at the end)
MANIFEST_SYNC_S = 1.0
#: chunks being written while the next ones compute (:meth:`ChunkStore.submit`)
WRITE_DEPTH = 4
#: ... and at most this many bytes of chunk data (fewer chunks in flight if they are large)
WRITE_BYTES = 128 * 2**20


# --- files: per-process temporaries (activemount.atomic), one writer ---------------------------
def write_error(exc: OSError, path) -> ActivemountError:
    """A one-line error naming the file a write failed on (disk full, file too large, ...)."""
    import re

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


# --- layout and digests ---------------------------------------------------------------------
@dataclass
class Coord:
    """One 1-D coordinate: values from ``block(a, b)`` (so a long sample axis streams)."""

    name: str
    dim: str
    size: int
    dtype: str
    attrs: dict
    block: Callable[[int, int], np.ndarray]

    def values(self) -> np.ndarray:
        return self.block(0, self.size)


@dataclass
class Var:
    name: str
    trail_dims: tuple
    trail_shape: tuple
    attrs: dict


@dataclass
class Layout:
    """Dimensions, chunk grid and variables of a sweep dataset.

    The leading dimensions (parameter axes or ``sample``, then ``freq``) are chunked; the
    trailing ones (``position``, ``case``, ``mode``) never are.  A chunk is a block
    ``(1, ..., 1, c, N_j+1, ..., N_n)`` of the leading dimensions, so its elements are one
    contiguous run of the C-ordered array and the chunks in order are the whole array.
    """

    lead_dims: tuple
    lead_shape: tuple
    chunk_lead: tuple
    variables: list
    coords: list
    dtype: str = "<f8"
    _regions: list = field(default=None, repr=False)

    @staticmethod
    def chunk_shape(lead_shape: tuple, chunk_points: int) -> tuple:
        """Largest ``(1, .., 1, c, full...)`` block of at most ``chunk_points`` points."""
        chunk = [1] * len(lead_shape)
        inner = 1
        for j in range(len(lead_shape) - 1, -1, -1):
            n = lead_shape[j]
            if inner * n <= chunk_points:
                chunk[j] = n
                inner *= n
            else:
                chunk[j] = max(1, chunk_points // inner)
                break
        return tuple(chunk)

    @property
    def grid(self) -> tuple:
        return tuple(math.ceil(n / c) for n, c in zip(self.lead_shape, self.chunk_lead,
                                                      strict=True))

    @property
    def n_chunks(self) -> int:
        return math.prod(self.grid)

    def region(self, i: int) -> tuple:
        """Slices of chunk ``i`` (C order of the chunk grid) over the leading dimensions."""
        idx = np.unravel_index(i, self.grid) if self.grid else ()
        return tuple(slice(int(k) * c, min((int(k) + 1) * c, n))
                     for k, c, n in zip(idx, self.chunk_lead, self.lead_shape, strict=True))

    def region_points(self, i: int) -> int:
        return math.prod(s.stop - s.start for s in self.region(i))

    def full_shape(self, v: Var) -> tuple:
        return tuple(self.lead_shape) + tuple(v.trail_shape)

    @property
    def chunk_nbytes(self) -> int:
        """Bytes of one full chunk of every variable."""
        return math.prod(self.chunk_lead) * np.dtype(self.dtype).itemsize \
            * sum(math.prod(v.trail_shape) for v in self.variables)

    def describe(self) -> dict:
        """The manifest's record of the layout (what must match for chunks to be reused)."""
        return {"lead_dims": list(self.lead_dims), "lead_shape": list(self.lead_shape),
                "chunk_lead": list(self.chunk_lead), "dtype": self.dtype,
                "variables": [[v.name, list(v.trail_dims), list(v.trail_shape)]
                              for v in self.variables],
                "coords": [[c.name, c.dim, c.size, c.dtype] for c in self.coords]}


def array_digest(a: np.ndarray) -> str:
    """xxh3-128 (hex) of an array's C-ordered little-endian bytes."""
    import xxhash

    a = np.ascontiguousarray(a)
    if a.dtype.byteorder == ">":
        a = a.astype(a.dtype.newbyteorder("<"))
    return xxhash.xxh3_128_hexdigest(memoryview(a).cast("B"))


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


_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=8, thread_name_prefix="activemount-store")
    return _POOL


def chunk_record(arrays: dict) -> dict:
    """``{variable: {DIGEST, "dtype", "shape"}}`` of one chunk."""
    names = sorted(arrays)
    digests = [array_digest(arrays[n]) for n in names]
    return {n: {DIGEST: d, "dtype": np.asarray(arrays[n]).dtype.str,
                "shape": list(np.shape(arrays[n]))} for n, d in zip(names, digests, strict=True)}


def content_hash(key: str, coord_digests: dict, records: list) -> str:
    """sha256 of the key, coordinate digests and every chunk's digests, in chunk order."""
    doc = {"key": key, "coords": coord_digests,
           "chunks": [{n: r[n][DIGEST] for n in sorted(r)} for r in records]}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def check_record(arrays: dict, record: dict, layout: Layout, i: int) -> str | None:
    """Why the chunk ``arrays`` read back does not match its ``record`` (None if it does)."""
    if not isinstance(record, dict) or sorted(record) != sorted(v.name for v in layout.variables):
        return "no valid record"
    region = layout.region(i)
    lead = tuple(s.stop - s.start for s in region)
    for v in layout.variables:
        rec, a = record[v.name], arrays[v.name]
        want = list(lead + tuple(v.trail_shape))
        if not isinstance(rec, dict) or rec.get("shape") != want or \
                rec.get("dtype") != layout.dtype:
            return f"{v.name}: record names shape/dtype {rec.get('shape')}/{rec.get('dtype')}" \
                if isinstance(rec, dict) else "garbled record"
        if list(a.shape) != want or a.dtype.str != layout.dtype:
            return f"{v.name}: read {a.dtype.str} {list(a.shape)}, written {layout.dtype} {want}"
    for v in layout.variables:
        if array_digest(arrays[v.name]) != record[v.name].get(DIGEST):
            return f"{v.name}: checksum mismatch"
    return None


# --- the zarr store -------------------------------------------------------------------------
@contextlib.contextmanager
def _quiet():
    """Silence zarr's note about our manifest file while it lists a group."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*not recognized as a component")
        warnings.filterwarnings("ignore", message=".*[Cc]onsolidated metadata")
        yield


def _zjson(path: Path, doc: dict) -> None:
    """One zarr metadata file of a store being written (a plain write: nothing trusts a store
    before :meth:`ChunkStore.finish` fsyncs it and writes its content hash)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2))


def _compressor():
    import numcodecs

    # lz4 + byte shuffle: ~1.3x on float64 response data at ~1-2 GB/s (zstd and zlib gain
    # little more on float mantissas for several times the time)
    return numcodecs.Blosc(cname="lz4", clevel=1, shuffle=numcodecs.Blosc.SHUFFLE)


class ChunkStore:
    """A sweep's zarr store, opened for writing under the caller's :class:`OutputLock`.

    ``open`` creates it, or resumes it: the manifest's chunks are read back and verified;
    those that fail (and everything the manifest cannot vouch for) are left to compute.
    ``notes`` collects the one-line reports (bad chunks, a recovered manifest, ...).
    """

    def __init__(self, path: Path, key: str, layout: Layout, attrs: dict):
        self.path = Path(path)
        self.key = key
        self.layout = layout
        self.attrs = attrs
        self.records: dict[int, dict] = {}
        self.coord_digests: dict[str, str] = {}
        self.notes: list[str] = []
        self.complete = False
        self._zgroup = None
        self._codecs: dict = {}  # array name -> (compressor, dimension separator)
        self._pending: list = []  # chunks in flight: (i, record, write futures)
        self._unsynced = False  # manifest records appended since its last fsync
        self._synced_at = time.monotonic()
        self._recreated: set[str] = set()

    # ... opening ...
    @classmethod
    def open(cls, path: Path, key: str, layout: Layout, attrs: dict,
             overwrite: bool = False) -> ChunkStore:
        st = cls(path, key, layout, attrs)
        try:
            st._open(overwrite)
        except OSError as exc:
            raise write_error(exc, path) from None
        return st

    def _open(self, overwrite: bool) -> None:
        p = self.path
        if p.exists() and not p.is_dir():
            raise ActivemountError(f"out: {p} exists and is not a zarr store (a folder); "
                                   f"delete it or choose another `out`")
        if p.exists() and overwrite:
            self._remove_ours("overwrite")
        if not p.exists():
            self._create()
            return
        header, records = self._read_manifest()
        if header is not None and header.get("key") != self.key:
            raise ActivemountError(f"out: {p} holds a different sweep; delete it or pass "
                                   f"`overwrite`")
        if header is None:
            old = self._root_key()
            if isinstance(old, str) and old != self.key:
                raise ActivemountError(f"out: {p} holds a different sweep; delete it or "
                                       f"pass `overwrite`")
            if old is None:
                self._remove_ours("recover")
                self.notes.append(f"{p.name}: neither manifest nor metadata readable; "
                                  f"rebuilt the store, every chunk is recomputed")
                self._create()
                return
            self.notes.append(f"{p.name}: manifest missing or unreadable; recovered it, the "
                              f"chunks it cannot vouch for are recomputed")
            records = {}
        elif header.get("layout") != self.layout.describe():
            self.notes.append(f"{p.name}: stored with another chunk layout; rebuilt, every "
                              f"chunk is recomputed")
            self._remove_ours("recover")
            self._create()
            return
        self._reopen_arrays()
        self._verify(records)
        self.complete = (bool(header and header.get("complete")) and not self.notes
                         and len(self.records) == self.layout.n_chunks
                         and self._root_attr("content_sha256") == self.content_sha256()
                         and (self.path / ".zmetadata").is_file())
        if not self.complete:  # not a finished dataset until finish() runs again
            self._write_root_attrs(complete=False)
            (self.path / ".zmetadata").unlink(missing_ok=True)
            self._write_manifest()

    def _remove_ours(self, why: str) -> None:
        p = self.path
        if not ((p / ".zgroup").exists() or (p / "zarr.json").exists()
                or (p / MANIFEST_GROUP).exists()):
            raise ActivemountError(f"out: {p} is a folder that is not a zarr store; delete "
                                   f"it yourself or choose another `out`")
        shutil.rmtree(p)

    def _root_key(self):
        return self._root_attr("sweep_key")

    def _root_attr(self, name: str):
        try:
            doc = json.loads((self.path / ".zattrs").read_text())
            return doc.get(name) if isinstance(doc, dict) else None
        except (OSError, ValueError, UnicodeDecodeError):
            return None

    def _read_manifest(self):
        """(header, {chunk: record}); torn or garbled record lines are skipped (recomputed)."""
        try:
            lines = (self.path / MANIFEST_GROUP / MANIFEST).read_bytes().split(b"\n")
            header = json.loads(lines[0])
        except (OSError, ValueError, UnicodeDecodeError):
            return None, {}
        if not isinstance(header, dict) or header.get("format") != FORMAT or \
                not isinstance(header.get("key"), str):
            return None, {}
        records = {}
        for line in lines[1:]:
            try:
                doc = json.loads(line)
                i, rec = doc["chunk"], doc["record"]
            except (ValueError, UnicodeDecodeError, TypeError, KeyError):
                continue
            if isinstance(i, int) and 0 <= i < self.layout.n_chunks:
                records[i] = rec
        return header, records

    def _zarr_root(self, mode: str):
        import zarr

        with _quiet():
            return zarr.open_group(str(self.path), mode=mode, zarr_format=2,
                                   use_consolidated=False)

    @property
    def _group(self):
        """The store as a ``zarr`` group (opened on first use: reading, verifying, export)."""
        if self._zgroup is None:
            self._zgroup = self._zarr_root("r+")
        return self._zgroup

    def _create(self) -> None:
        """A new, empty store: zarr format-2 metadata written as JSON, coordinates, manifest."""
        lay = self.layout
        self.path.mkdir(parents=True, exist_ok=True)
        _zjson(self.path / ".zgroup", {"zarr_format": 2})
        self._write_root_attrs(complete=False)
        self._create_manifest_group()
        for v in lay.variables:
            self._create_var(v)
        for c in lay.coords:
            self._write_coord(c)
        self._zgroup = None
        self._write_manifest()

    def _create_manifest_group(self) -> None:
        folder = self.path / MANIFEST_GROUP
        _zjson(folder / ".zgroup", {"zarr_format": 2})
        _zjson(folder / ".zattrs", {"description": "activemount sweep manifest: key, layout and "
                                                   "the checksum / shape / dtype of every "
                                                   "finished chunk"})

    def _write_root_attrs(self, complete: bool, content: str | None = None) -> None:
        """The root's attributes (atomically: a finished store's are what readers trust)."""
        write_bytes(self.path / ".zattrs", json.dumps(self._root_attrs(complete, content),
                                                      indent=2).encode())

    def _root_attrs(self, complete: bool, content: str | None = None) -> dict:
        a = dict(self.attrs)
        a.update({"Conventions": CONVENTIONS, "sweep_key": self.key,
                  "store_format": FORMAT, "complete": int(complete),
                  "chunk_lead": list(self.layout.chunk_lead)})
        if content:
            a["content_sha256"] = content
        return a

    def _create_array(self, name: str, shape: tuple, chunks: tuple, dtype: str, fill_value,
                      attrs: dict) -> Path:
        """An empty zarr (format 2) array ``name`` (any old one and its chunks removed)."""
        folder = self.path / name
        if folder.exists():
            shutil.rmtree(folder)
        _zjson(folder / ".zarray", {
            "shape": list(shape), "chunks": list(chunks), "dtype": np.dtype(dtype).str,
            "fill_value": fill_value, "order": "C", "filters": None,
            "dimension_separator": ".", "compressor": _compressor().get_config(),
            "zarr_format": 2})
        _zjson(folder / ".zattrs", attrs)
        self._codecs[name] = (_compressor(), ".")
        return folder

    def _create_var(self, v: Var) -> None:
        lay = self.layout
        self._create_array(v.name, lay.full_shape(v), tuple(lay.chunk_lead) + tuple(v.trail_shape),
                           lay.dtype, "NaN", {"_ARRAY_DIMENSIONS": list(lay.lead_dims)
                                              + list(v.trail_dims), **v.attrs})

    def _write_coord(self, c: Coord) -> str:
        """Create coordinate ``c`` and write its values block by block; returns its digest."""
        block = min(c.size, COORD_BLOCK) or 1
        folder = self._create_array(c.name, (c.size,), (block,), c.dtype, None,
                                    {"_ARRAY_DIMENSIONS": [c.dim], **c.attrs})
        codec = self._codecs[c.name][0]
        h = _CoordHasher(c.dtype)
        for j, a in enumerate(range(0, c.size, block)):
            b = min(c.size, a + block)
            vals = np.ascontiguousarray(np.asarray(c.block(a, b)).astype(c.dtype))
            h.update(vals)
            if vals.size < block:  # an edge chunk: zarr stores the full chunk shape
                vals = np.concatenate([vals, np.zeros(block - vals.size, vals.dtype)])
            (folder / str(j)).write_bytes(memoryview(codec.encode(vals)))
        self.coord_digests[c.name] = h.hexdigest()
        return self.coord_digests[c.name]

    def _codec(self, name: str):
        """(compressor, dimension separator) of array ``name``, from its ``.zarray``."""
        if name not in self._codecs:
            import numcodecs

            meta = json.loads((self.path / name / ".zarray").read_text())
            comp = meta.get("compressor")
            self._codecs[name] = (numcodecs.get_codec(comp) if comp else None,
                                  meta.get("dimension_separator") or ".")
        return self._codecs[name]

    def _reopen_arrays(self) -> None:
        root = self._zarr_root("r+")
        lay = self.layout
        for v in lay.variables:
            want = (lay.full_shape(v), tuple(lay.chunk_lead) + tuple(v.trail_shape), lay.dtype)
            why = _array_mismatch(root, v.name, want)
            if why:
                self.notes.append(f"{self.path.name}/{v.name}: {why}; recreated, its chunks "
                                  f"are recomputed")
                self._create_var(v)
                self._recreated.add(v.name)
        for c in lay.coords:
            want = self._expected_coord(c)
            ok = False
            if _array_mismatch(root, c.name, ((c.size,), None, c.dtype)) is None:
                with contextlib.suppress(Exception):
                    ok = _read_coord_digest(root[c.name], c) == want
            if ok:
                self.coord_digests[c.name] = want
            else:
                self.notes.append(f"{self.path.name}/{c.name}: coordinate damaged; rewritten")
                self._write_coord(c)
        if not (self.path / MANIFEST_GROUP / ".zgroup").is_file():
            self._create_manifest_group()
        self._zgroup = root

    def _expected_coord(self, c: Coord) -> str:
        h = _CoordHasher(c.dtype)
        for a in range(0, c.size, COORD_BLOCK):
            h.update(np.asarray(c.block(a, min(c.size, a + COORD_BLOCK))).astype(c.dtype))
        return h.hexdigest()

    def _verify(self, records: dict) -> None:
        bad = []
        for i in sorted(records):
            why = self._check(i, records[i])
            if why is None:
                self.records[i] = records[i]
            elif why.split(":")[0] not in self._recreated:  # those are reported already
                bad.append(f"{i}: {why}")
        if bad:
            more = f" (and {len(bad) - 4} more)" if len(bad) > 4 else ""
            self.notes.append(f"{self.path.name}: {len(bad)} chunk(s) failed verification and "
                              f"are recomputed — {'; '.join(bad[:4])}{more}")

    def _check(self, i: int, record: dict) -> str | None:
        try:
            arrays = self._read(i)
        except Exception as exc:  # undecodable: truncated, emptied, bit-flipped, foreign
            return f"unreadable ({type(exc).__name__})"
        return check_record(arrays, record, self.layout, i)

    def _read(self, i: int) -> dict:
        region = self.layout.region(i)
        names = [v.name for v in self.layout.variables]
        got = _pool().map(lambda n: np.asarray(self._group[n][region]), names)
        return dict(zip(names, got, strict=True))

    # ... chunks ...
    def has(self, i: int) -> bool:
        return i in self.records

    def verified_points(self) -> int:
        return sum(self.layout.region_points(i) for i in self.records)

    def write(self, i: int, arrays: dict, record: dict | None = None) -> None:
        """Write chunk ``i`` (arrays in the store's dtype, already checked finite) and record
        it in the manifest before returning."""
        self.submit(i, arrays, record, depth=0)
        self._sync_manifest()

    def submit(self, i: int, arrays: dict, record: dict | None = None,
               depth: int | None = None) -> None:
        """Start writing chunk ``i``; at most ``depth`` (:data:`WRITE_DEPTH`) chunks stay in
        flight (then wait).

        The variables are compressed, written and fsynced in threads (blosc and the file
        calls release the GIL) while the caller computes the next chunk; a chunk enters the
        manifest, in submission order, only once all its files are renamed into place
        (:meth:`drain` waits for the rest).  The caller must not modify ``arrays``.
        """
        # memory in flight stays bounded
        nbytes = sum(a.nbytes for a in arrays.values())
        depth = min(WRITE_DEPTH if depth is None else depth, WRITE_BYTES // max(1, nbytes))
        writes = [_pool().submit(self._put_chunk, v, i, arrays[v.name])
                  for v in self.layout.variables]
        self._pending.append((i, record or chunk_record(arrays), writes))
        self._commit(depth)

    def drain(self) -> None:
        """Wait for every chunk in flight and record it (see :meth:`submit`), the manifest
        fsynced."""
        self._commit(0)
        try:
            self._sync_manifest()
        except OSError as exc:
            raise write_error(exc, self.path) from None

    def _commit(self, depth: int) -> None:
        try:
            while self._pending:
                i, record, writes = self._pending[0]
                if len(self._pending) <= depth and not all(w.done() for w in writes):
                    break
                for w in writes:
                    w.result()
                self._pending.pop(0)
                _checkpoint("chunk-written")
                self.records[i] = record
                self._append_record(i)
        except OSError as exc:
            self.abandon()
            raise write_error(exc, self.path) from None

    def abandon(self) -> None:
        """Let the chunks in flight finish, record none of them, remove their temporaries."""
        for _i, _record, writes in self._pending:
            for w in writes:
                with contextlib.suppress(Exception):
                    w.result()
        self._pending.clear()
        self._drop_partials()

    def _put_chunk(self, v: Var, i: int, a: np.ndarray) -> None:
        """Write one zarr (format 2) chunk file of ``v`` directly: encode, temp, fsync, rename.

        The same bytes ``zarr`` would write (the array's own compressor, its chunk key, edge
        chunks padded with the fill value), without its per-call machinery; every chunk is
        read back through ``zarr`` itself when it is verified.
        """
        codec, sep = self._codec(v.name)
        lay = self.layout
        idx = tuple(int(k) for k in np.unravel_index(i, lay.grid)) if lay.grid else ()
        key = sep.join(str(k) for k in idx + (0,) * len(v.trail_shape)) or "0"
        chunk = tuple(lay.chunk_lead) + tuple(v.trail_shape)
        if a.shape != chunk:  # an edge chunk: zarr stores the full chunk shape
            full = np.full(chunk, np.nan, dtype=a.dtype)
            full[tuple(slice(0, n) for n in a.shape)] = a
            a = full
        data = codec.encode(np.ascontiguousarray(a)) if codec else \
            np.ascontiguousarray(a).tobytes()
        path = self.path / v.name / key
        path.parent.mkdir(exist_ok=True)  # a "/" separator nests the keys
        tmp = temp_path(path)
        try:
            write_durable(tmp, memoryview(data))
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def read(self, i: int) -> dict:
        """Chunk ``i`` read back and verified against its record (error if it fails)."""
        arrays = self._read(i)
        why = check_record(arrays, self.records.get(i), self.layout, i)
        if why:
            raise ActivemountError(f"{self.path.name}: chunk {i} changed while in use ({why}); "
                                   f"run the same command again to recompute it")
        return arrays

    def content_sha256(self) -> str:
        return content_hash(self.key, self.coord_digests,
                            [self.records[i] for i in range(self.layout.n_chunks)])

    def finish(self) -> str:
        """Mark a store whose every chunk is written as complete; returns its content hash."""
        assert len(self.records) == self.layout.n_chunks
        content = self.content_sha256()
        try:
            self._write_root_attrs(complete=True, content=content)
            self._consolidate()
            _checkpoint("store-consolidated")
            self._fsync_tree()
            self.complete = True
            self._write_manifest(content)
        except OSError as exc:
            raise write_error(exc, self.path) from None
        return content

    def _consolidate(self) -> None:
        """``.zmetadata``: every ``.zgroup/.zarray/.zattrs`` in one document, as
        ``zarr.consolidate_metadata`` writes it (what ``xarray.open_zarr`` reads first)."""
        meta = {}
        for folder, _dirs, files in os.walk(self.path):
            for f in files:
                if f in (".zgroup", ".zarray", ".zattrs"):
                    p = Path(folder) / f
                    meta[p.relative_to(self.path).as_posix()] = json.loads(p.read_bytes())
        doc = {"metadata": dict(sorted(meta.items())), "zarr_consolidated_format": 1}
        write_bytes(self.path / ".zmetadata", json.dumps(doc).encode())

    def _fsync_tree(self) -> None:
        """fsync what is not yet: metadata and coordinates (chunks are fsynced as written),
        then every folder; each group at once from the pool's threads, so the file system
        commits its journal for many files together rather than once per file."""
        chunked = {v.name for v in self.layout.variables}
        files, folders = [], []
        for folder, _dirs, names in os.walk(self.path):
            top = Path(folder).relative_to(self.path).parts[:1]
            files += [Path(folder) / f for f in names
                      if not (top and top[0] in chunked and not f.startswith(".z"))]
            folders.append(Path(folder))
        list(_pool().map(fsync_file, files))
        list(_pool().map(fsync_dir, folders))

    def _write_manifest(self, content: str | None = None) -> None:
        """Rewrite the manifest (header line, then one line per chunk) all or nothing."""
        header = {"format": FORMAT, "key": self.key, "layout": self.layout.describe(),
                  "coords": self.coord_digests, "complete": self.complete,
                  "content_sha256": content}
        lines = [json.dumps(header, separators=(",", ":"))]
        lines += [_record_line(i, self.records[i]) for i in sorted(self.records)]
        folder = self.path / MANIFEST_GROUP
        folder.mkdir(parents=True, exist_ok=True)
        write_bytes(folder / MANIFEST, ("\n".join(lines) + "\n").encode())
        _checkpoint("manifest-written")

    def _append_record(self, i: int) -> None:
        """Append chunk ``i``'s record (one line): O(1) per chunk at any size.

        In the file at once (a killed process loses none), fsynced at most every
        :data:`MANIFEST_SYNC_S` and when the writes drain: a journal commit per chunk held up
        the next one, and a record a power cut loses only recomputes its chunk (whose files
        were fsynced before the record was written)."""
        with open(self.path / MANIFEST_GROUP / MANIFEST, "ab") as fh:
            fh.write((_record_line(i, self.records[i]) + "\n").encode())
            fh.flush()
            self._unsynced = True
            if time.monotonic() - self._synced_at >= MANIFEST_SYNC_S:
                os.fsync(fh.fileno())
                self._unsynced, self._synced_at = False, time.monotonic()
        _checkpoint("manifest-written")

    def _sync_manifest(self) -> None:
        if self._unsynced:
            fsync_file(self.path / MANIFEST_GROUP / MANIFEST)
            self._unsynced, self._synced_at = False, time.monotonic()

    def _drop_partials(self) -> None:
        self.clean_partials()

    def clean_partials(self) -> int:
        """Remove zarr's temporaries (``*.partial``) left by a killed writer (under the lock)."""
        n = 0
        for p in self.path.rglob("*.partial"):
            p.unlink(missing_ok=True)
            n += 1
        for p in self.path.rglob(f"{TEMP_PREFIX}*"):
            p.unlink(missing_ok=True)
            n += 1
        return n

    def remove(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)

    def stored_bytes(self) -> int:
        return sum(f.stat().st_size for f in self.path.rglob("*") if f.is_file())


def _record_line(i: int, record: dict) -> str:
    return json.dumps({"chunk": i, "record": record}, separators=(",", ":"))


class _CoordHasher:
    """A coordinate's digest, streamed over blocks: xxh3-128 of its bytes, or sha256 of the
    JSON list of its strings."""

    def __init__(self, dtype: str):
        import xxhash

        self.strings = np.dtype(dtype).kind in "OUS"
        self.items: list = []
        self.h = xxhash.xxh3_128()

    def update(self, vals) -> None:
        if self.strings:
            self.items.extend(x.decode() if isinstance(x, bytes) else str(x)
                              for x in np.asarray(vals).tolist())
        else:
            a = np.ascontiguousarray(vals)
            self.h.update(memoryview(a).cast("B"))

    def hexdigest(self) -> str:
        if self.strings:
            return hashlib.sha256(json.dumps(self.items).encode()).hexdigest()
        return self.h.hexdigest()


def _read_coord_digest(arr, c: Coord) -> str:
    h = _CoordHasher(c.dtype)
    for a in range(0, c.size, COORD_BLOCK):
        h.update(np.asarray(arr[a:min(c.size, a + COORD_BLOCK)]).astype(c.dtype))
    return h.hexdigest()


def _array_mismatch(root, name: str, want) -> str | None:
    shape, chunks, dtype = want
    try:
        arr = root[name]
    except Exception:
        return "missing"
    try:
        if tuple(arr.shape) != tuple(shape):
            return f"shape {tuple(arr.shape)}, expected {tuple(shape)}"
        if arr.dtype.str != np.dtype(dtype).str and not (
                np.dtype(dtype).kind == "U" and arr.dtype.kind in "OUT"):
            return f"dtype {arr.dtype}, expected {np.dtype(dtype)}"
        if chunks is not None and tuple(arr.chunks) != tuple(chunks):
            return f"chunks {tuple(arr.chunks)}, expected {tuple(chunks)}"
    except Exception as exc:
        return f"unreadable metadata ({type(exc).__name__})"
    return None


# --- netCDF4 export and finished-dataset verification -----------------------------------------
def export_netcdf(store: ChunkStore, path: Path, progress=None) -> None:
    """Write the verified store as netCDF4/HDF5 (h5netcdf), chunk by chunk, then publish it.

    Every chunk is read back from the store and verified before it is copied.  The file is
    written to a per-process temporary, fsynced and renamed: ``path`` is either the old file
    or the complete new one.  Uncompressed: deflate gains ~1.1x on float data at ~1/7 the
    speed (the zarr store is the compressed copy).
    """
    try:
        import h5netcdf
        import h5py
    except ImportError:
        raise ActivemountError("out: a .nc file needs h5netcdf (pip install h5netcdf); or "
                               "write FILE.zarr") from None
    lay = store.layout
    size = sum(math.prod(lay.full_shape(v)) for v in lay.variables) * np.dtype(lay.dtype).itemsize
    size += sum(c.size * np.dtype(c.dtype).itemsize for c in lay.coords)
    try:
        with atomic_path(path) as tmp:
            reserve(tmp, size * 1.01 + 2**20)  # data + HDF5 metadata
            _write_netcdf(h5netcdf, h5py, store, tmp, progress)
            _checkpoint("nc-closed")
    except OSError as exc:
        raise write_error(exc, path) from None
    _checkpoint("nc-published")


def _write_netcdf(h5netcdf, h5py, store: ChunkStore, tmp: Path, progress) -> None:
    lay = store.layout
    with h5netcdf.File(tmp, "w") as f:
        f.dimensions = dict(zip(lay.lead_dims, lay.lead_shape, strict=True))
        for c in lay.coords:
            if c.dim not in f.dimensions:
                f.dimensions[c.dim] = c.size
        for v in lay.variables:
            for d, n in zip(v.trail_dims, v.trail_shape, strict=True):
                if d not in f.dimensions:
                    f.dimensions[d] = n
        root = store._group
        for c in lay.coords:
            strings = np.dtype(c.dtype).kind == "U"
            var = f.create_variable(c.name, (c.dim,), dtype=h5py.string_dtype("utf-8")
                                    if strings else c.dtype)
            for a in range(0, c.size, COORD_BLOCK):
                b = min(c.size, a + COORD_BLOCK)
                vals = np.asarray(root[c.name][a:b])
                var[a:b] = vals.astype(object) if strings else vals
            var.attrs.update(c.attrs)
        out = {}
        for v in lay.variables:
            var = f.create_variable(
                v.name, tuple(lay.lead_dims) + tuple(v.trail_dims), dtype=lay.dtype,
                chunks=tuple(lay.chunk_lead) + tuple(v.trail_shape), fillvalue=np.nan)
            var.attrs.update(v.attrs)
            out[v.name] = var
        for i in range(lay.n_chunks):
            arrays = store.read(i)
            region = lay.region(i)
            for name, var in out.items():
                var[region] = arrays[name]
            _checkpoint("nc-chunk")
            if progress is not None:
                progress.update(lay.region_points(i))
        f.attrs.update(_nc_attrs(store._root_attrs(True, store.content_sha256())))


def _nc_attrs(attrs: dict) -> dict:
    out = {}
    for k, v in attrs.items():
        out[k] = json.dumps(v) if isinstance(v, list | dict) else v
    return out


def verify_netcdf(path: Path, key: str, layout: Layout) -> tuple[str, str | None]:
    """Can the finished netCDF ``path`` be trusted as the dataset of ``key``?

    ``("ok", content_sha256)``; ``("different", why)`` (another sweep's); ``("foreign", why)`` (not a
    readable sweep dataset: never ours to replace); ``("damaged", why)`` (ours, but its
    content hash does not match: recompute it).
    """
    try:
        import h5netcdf
    except ImportError:
        return "foreign", "h5netcdf is not installed"
    try:
        f = h5netcdf.File(path, "r")
    except Exception as exc:  # not HDF5, truncated header, ...
        return "foreign", f"unreadable ({type(exc).__name__})"
    try:
        with f:
            attrs = dict(f.attrs)
            if "sweep_key" not in attrs:
                return "foreign", "no sweep_key"
            if attrs.get("sweep_key") != key:
                return "different", None
            try:
                chunk_lead = tuple(int(c) for c in json.loads(attrs.get("chunk_lead")))
            except (TypeError, ValueError):
                return "damaged", "no chunk layout recorded"
            if len(chunk_lead) != len(layout.lead_shape) or any(c < 1 for c in chunk_lead):
                return "damaged", "bad chunk layout recorded"
            lay = Layout(layout.lead_dims, layout.lead_shape, chunk_lead, layout.variables,
                         layout.coords, layout.dtype)
            coords = {}
            for c in layout.coords:
                h = _CoordHasher(c.dtype)
                var = f.variables[c.name]
                if var.shape != (c.size,):
                    return "damaged", f"{c.name}: shape {var.shape}"
                for a in range(0, c.size, COORD_BLOCK):
                    vals = np.asarray(var[a:min(c.size, a + COORD_BLOCK)])
                    h.update(vals if h.strings else vals.astype(c.dtype))
                coords[c.name] = h.hexdigest()
            records = []
            for i in range(lay.n_chunks):
                region = lay.region(i)
                arrays = {}
                for v in layout.variables:
                    var = f.variables[v.name]
                    if var.shape != lay.full_shape(v) or var.dtype.str != layout.dtype:
                        return "damaged", f"{v.name}: {var.dtype} {var.shape}"
                    arrays[v.name] = np.asarray(var[region])
                records.append(chunk_record(arrays))
            got = content_hash(key, coords, records)
            if got != attrs.get("content_sha256"):
                return "damaged", "content hash mismatch"
    except Exception as exc:  # damaged HDF5 data of our file
        return "damaged", f"unreadable data ({type(exc).__name__})"
    return "ok", got


def open_dataset(path: Path):
    """The finished dataset at ``path`` (.zarr or .nc), lazily (data loads when touched)."""
    import xarray as xr

    if path.suffix == ".nc":
        return xr.open_dataset(path, engine="h5netcdf", chunks=None)
    with _quiet():
        return xr.open_dataset(path, engine="zarr", consolidated=True, chunks=None)


# --- fault injection (tests only) ----------------------------------------------------------
def _checkpoint(stage: str) -> None:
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
        import signal

        os.kill(os.getpid(), signal.SIGSTOP if how == "STOP" else signal.SIGKILL)


_COUNTS: dict[str, int] = {}
