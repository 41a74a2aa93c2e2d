"""netCDF4 output of a sweep: exported from the verified zarr store, and verified when found.

A ``.nc`` output is written at the end of a sweep from its store ``FILE.nc.parts.zarr``, every
chunk read back and verified before it is copied; a finished ``.nc`` is trusted on a re-run only
if its content hash (:func:`activemount.sweep.layout.content_hash`) matches its data.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import ActivemountError
from .files import checkpoint, reserve, write_error
from .layout import COORD_BLOCK, CoordHasher, Layout, chunk_record, content_hash
from .store import ChunkStore


def export_netcdf(store: ChunkStore, path: Path, progress=None) -> None:
    """Write the verified store as netCDF4/HDF5 (h5netcdf), chunk by chunk, then publish it.

    Every chunk is read back from the store and verified before it is copied.  The file is
    written to a per-process temporary, fsynced and renamed: ``path`` is either the old file
    or the complete new one.  Uncompressed: deflate gains ~1.1x on float data at ~1/7 the
    speed (the zarr store is the compressed copy).

    Parameters
    ----------
    store : ChunkStore
        The finished, verified store.
    path : Path
        The ``.nc`` file.
    progress : progress bar, optional
        Updated with the points of every chunk copied.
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
            checkpoint("nc-closed")
    except OSError as exc:
        raise write_error(exc, path) from None
    checkpoint("nc-published")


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
        root = store.group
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
            checkpoint("nc-chunk")
            if progress is not None:
                progress.update(lay.region_points(i))
        f.attrs.update(_nc_attrs(store.root_attrs(True, store.content_sha256())))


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
