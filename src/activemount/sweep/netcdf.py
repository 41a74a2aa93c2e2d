"""netCDF4 output of a sweep: written chunk by chunk as the sweep computes, and verified when
found.

A ``.nc`` output is streamed: :class:`NetcdfStream` opens a per-process temporary HDF5 file
before the first chunk is computed and writes every chunk's checked arrays into it as they are
handed to the verified zarr store ``FILE.nc.parts.zarr`` (the copy a killed run resumes from);
chunks that a resumed run finds in the store are read back and verified before they are
copied.  When the store is complete, the file gets the store's content hash, is fsynced and
renamed over ``FILE.nc``; a run that fails or is killed leaves only the temporary, which the
next run removes.  A finished ``.nc`` is trusted on a re-run only if its content hash
(:func:`activemount.sweep.layout.content_hash`) matches its data.
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import ActivemountError
from .files import checkpoint, reserve, write_error
from .layout import COORD_BLOCK, CoordHasher, Layout, chunk_record, content_hash
from .store import ChunkStore


class NetcdfStream:
    """A sweep's ``.nc`` file, written while the sweep computes.

    Uncompressed: deflate gains ~1.1x on float data at ~1/7 the speed (the zarr store is the
    compressed copy).  Use as a context manager around the compute: :meth:`write` each chunk
    as it is accepted, :meth:`finish` once the store is complete; leaving the block without
    :meth:`finish` (an error, an interrupt) removes the temporary.

    Parameters
    ----------
    path : Path
        The ``.nc`` file.
    layout : Layout
        The sweep's layout (dimensions, chunk grid, variables, coordinates).
    """

    def __init__(self, path: Path, layout: Layout):
        self.path, self.layout = Path(path), layout
        self.written: set = set()
        self._stack = contextlib.ExitStack()
        self._file = None
        self._finished = False
        self._vars: dict = {}

    def __enter__(self) -> NetcdfStream:
        try:
            import h5netcdf
            import h5py
        except ImportError:
            raise ActivemountError("out: a .nc file needs h5netcdf (pip install h5netcdf); or "
                                   "write FILE.zarr") from None
        lay = self.layout
        size = sum(math.prod(lay.full_shape(v)) for v in lay.variables) \
            * np.dtype(lay.dtype).itemsize
        size += sum(c.size * np.dtype(c.dtype).itemsize for c in lay.coords)
        try:
            tmp = self._stack.enter_context(atomic_path(self.path))
            reserve(tmp, size * 1.01 + 2**20)  # data + HDF5 metadata
            self._file = h5netcdf.File(tmp, "w")  # closed by finish/__exit__, before the
            self._define(h5py)                     # temporary is published or removed
        except BaseException as exc:
            self._close_file()
            self._stack.__exit__(type(exc), exc, exc.__traceback__)
            if isinstance(exc, OSError):
                raise write_error(exc, self.path) from None
            raise
        return self

    def _define(self, h5py) -> None:
        """Dimensions, coordinates (from the layout, as the store's) and empty variables."""
        lay, f = self.layout, self._file
        f.dimensions = dict(zip(lay.lead_dims, lay.lead_shape, strict=True))
        for c in lay.coords:
            if c.dim not in f.dimensions:
                f.dimensions[c.dim] = c.size
        for v in lay.variables:
            for d, n in zip(v.trail_dims, v.trail_shape, strict=True):
                if d not in f.dimensions:
                    f.dimensions[d] = n
        for c in lay.coords:
            strings = np.dtype(c.dtype).kind == "U"
            var = f.create_variable(c.name, (c.dim,), dtype=h5py.string_dtype("utf-8")
                                    if strings else c.dtype)
            for a in range(0, c.size, COORD_BLOCK):
                b = min(c.size, a + COORD_BLOCK)
                vals = np.asarray(c.block(a, b))
                var[a:b] = vals.astype(object) if strings else vals
            var.attrs.update(c.attrs)
        for v in lay.variables:
            var = f.create_variable(
                v.name, tuple(lay.lead_dims) + tuple(v.trail_dims), dtype=lay.dtype,
                chunks=tuple(lay.chunk_lead) + tuple(v.trail_shape), fillvalue=np.nan)
            var.attrs.update(v.attrs)
            self._vars[v.name] = var

    def write(self, i: int, arrays: dict) -> None:
        """Chunk ``i``'s checked arrays into the file.

        Parameters
        ----------
        i : int
            Chunk index.
        arrays : dict
            Variable name -> the chunk's array (as handed to the store).
        """
        region = self.layout.region(i)
        try:
            for name, var in self._vars.items():
                var[region] = arrays[name]
        except OSError as exc:
            raise write_error(exc, self.path) from None
        self.written.add(i)
        checkpoint("nc-chunk")

    def finish(self, store: ChunkStore, progress=None) -> None:
        """Copy the chunks this run did not compute (read back from the store and verified),
        record the store's content hash, fsync and publish the file.

        Parameters
        ----------
        store : ChunkStore
            The finished, verified store.
        progress : progress bar, optional
            Updated with the points of every chunk copied.
        """
        lay = self.layout
        for i in range(lay.n_chunks):
            if i not in self.written:
                self.write(i, store.read(i))
                if progress is not None:
                    progress.update(lay.region_points(i))
        self._file.attrs.update(_nc_attrs(store.root_attrs(True, store.content_sha256())))
        try:
            self._file.close()
            self._file = None
            checkpoint("nc-closed")
            self._stack.close()  # fsyncs the temporary and renames it over the file
        except OSError as exc:
            raise write_error(exc, self.path) from None
        self._finished = True
        checkpoint("nc-published")

    def _close_file(self) -> None:
        if self._file is not None:
            with contextlib.suppress(Exception):
                self._file.close()
            self._file = None

    def __exit__(self, kind, exc, tb) -> None:
        if not self._finished:  # an error or an interrupt: the temporary goes
            self._close_file()
            err = exc if exc is not None else ActivemountError("out: the .nc was not finished")
            with contextlib.suppress(Exception):
                self._stack.__exit__(type(err), err, None)


def export_netcdf(store: ChunkStore, path: Path, progress=None) -> None:
    """Write a finished, verified store as netCDF4/HDF5 (h5netcdf) at once, every chunk read
    back and verified before it is copied; the file appears complete or not at all.

    Parameters
    ----------
    store : ChunkStore
        The finished, verified store.
    path : Path
        The ``.nc`` file.
    progress : progress bar, optional
        Updated with the points of every chunk copied.
    """
    with NetcdfStream(path, store.layout) as nc:
        nc.finish(store, progress)


def _nc_attrs(attrs: dict) -> dict:
    out = {}
    for k, v in attrs.items():
        out[k] = json.dumps(v) if isinstance(v, list | dict) else v
    return out


def verify_netcdf(path: Path, key: str, layout: Layout) -> tuple[str, str | None]:
    """Can the finished netCDF ``path`` be trusted as the dataset of ``key``?

    Parameters
    ----------
    path : Path
        The ``.nc`` file.
    key : str
        The sweep's key (:meth:`ResolvedSweep.key`).
    layout : Layout
        The sweep's layout (its chunk grid is read from the file).

    Returns
    -------
    tuple of (str, str or None)
        ``("ok", content_sha256)``; ``("different", why)`` (another sweep's);
        ``("foreign", why)`` (not a readable sweep dataset: never ours to replace);
        ``("damaged", why)`` (ours, but its content hash does not match: recompute it).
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
                h = CoordHasher(c.dtype)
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
