"""Sweep store: a chunked, compressed zarr store written chunk by chunk, every chunk verified.

A store is a zarr (format 2) directory that ``xarray.open_zarr`` reads as the sweep's labelled
dataset.  Beside the data variables and coordinates it holds a small zarr group ``activemount/``
whose ``manifest.jsonl`` names the sweep (its key), the layout (dimensions, shapes, dtypes, the
chunk grid) and, for every finished chunk, the checksum (xxh3-128), shape and dtype of each
variable's bytes as they were written (:mod:`activemount.sweep.layout`).  That manifest is the
whole resume mechanism: the chunks in the store are the chunks it records, and each one is read
back and checked against its record before it is used, so a chunk that was damaged, swapped,
truncated, emptied, down-cast, bit-flipped or copied from another sweep is recomputed (and
reported), never kept.

A finished dataset carries ``content_sha256``: the sha256 of its key, its coordinate digests
and every chunk digest in order (the same hash verifies a netCDF4 file exported from it,
:mod:`activemount.sweep.netcdf`).  The chunk checksum is the 128-bit xxh3 (~20 GB/s): sha256
(~1 GB/s) was a third of a stored sweep's CPU time beside the kernels, and a chunk checksum
guards against damage, not forgery (whoever can rewrite a chunk can rewrite the manifest).

A store is written under its output's lock (:class:`activemount.sweep.files.OutputLock`).
Every file this module replaces is written to a per-process temporary name, fsynced, renamed
and its folder fsynced; so is every chunk file, as it is written (its folder when the store is
finished).

A new store is written without the ``zarr`` library (its format-2 metadata are a few JSON
files, its chunks blosc-compressed C-ordered bytes, as ``zarr`` writes them); ``zarr`` reads
every chunk that is verified or exported, and opens a store that is resumed.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from ..atomic import TEMP_PREFIX, fsync_dir, fsync_file, temp_path, write_bytes
from ..errors import ActivemountError
from .files import checkpoint, write_durable, write_error
from .layout import (
    COORD_BLOCK,
    Coord,
    CoordHasher,
    Layout,
    Var,
    check_record,
    chunk_record,
    content_hash,
)
from .verify import FORMAT, MANIFEST, MANIFEST_GROUP

CONVENTIONS = "CF-1.10"
#: the manifest's appended chunk records are fsynced at most this often [s] (and at the end)
MANIFEST_SYNC_S = 1.0
#: chunks being written while the next ones compute (:meth:`ChunkStore.submit`)
WRITE_DEPTH = 4
#: ... and at most this many bytes of chunk data (fewer chunks in flight if they are large)
WRITE_BYTES = 128 * 2**20


_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=8, thread_name_prefix="activemount-store")
    return _POOL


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
    def group(self):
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
        write_bytes(self.path / ".zattrs", json.dumps(self.root_attrs(complete, content),
                                                      indent=2).encode())

    def root_attrs(self, complete: bool, content: str | None = None) -> dict:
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
        h = CoordHasher(c.dtype)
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
        h = CoordHasher(c.dtype)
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
        got = _pool().map(lambda n: np.asarray(self.group[n][region]), names)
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
                checkpoint("chunk-written")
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
            checkpoint("store-consolidated")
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
        checkpoint("manifest-written")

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
        checkpoint("manifest-written")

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


def _read_coord_digest(arr, c: Coord) -> str:
    h = CoordHasher(c.dtype)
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
