"""Verify a finished sweep dataset before anything reads it: the one path every reader takes.

A ``.zarr`` store is checked against its manifest (``activemount/manifest.jsonl``): every
chunk of every variable read back *as the reader will see it* (through xarray, with the
store's own metadata and decoding) and compared with the xxh3-128 checksum, shape and dtype
the sweep recorded when it wrote the chunk; every coordinate against its digest; the records
against the content hash the root attributes and the manifest name.  A ``.nc`` file holds no
per-chunk records: its data and coordinates are hashed in the same chunks (its attribute
``chunk_lead``) and the result compared with its ``content_sha256``
(:func:`activemount.sweep.layout.content_hash`).

Damage (a value edited in place, a flipped compressed byte that still decodes, a chunk file
swapped, deleted or truncated, a decoding attribute such as ``scale_factor`` added, a
manifest or content hash that does not match) is one :class:`ActivemountError` naming the
variable and the chunk.  ``verify=False`` reads anyway and says so in a warning.
"""

from __future__ import annotations

import contextlib
import json
import warnings
from pathlib import Path

import numpy as np

from ..errors import ActivemountError
from .layout import (
    Coord,
    CoordHasher,
    Layout,
    Var,
    array_digest,
    chunk_record,
    content_hash,
)

#: the manifest group of a store and its file (:mod:`activemount.sweep.store`)
MANIFEST_GROUP = "activemount"
MANIFEST = "manifest.jsonl"
#: the store format whose manifest this module reads (/1 recorded sha256 per chunk: a
#: resumed sweep recomputes those)
FORMAT = "activemount-sweep-store/2"
#: what a message says to do about a dataset that fails
FIX = ("the dataset changed after the sweep wrote it; run the sweep again to rewrite it, or "
       "pass `no_verify` to read it anyway")
#: the warning of a dataset read without its check (the CLI shows it on a figure's title)
UNVERIFIED = "not verified"


@contextlib.contextmanager
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*not recognized as a component")
        warnings.filterwarnings("ignore", message=".*[Cc]onsolidated metadata")
        yield


def _bad(path: Path, what: str) -> ActivemountError:
    return ActivemountError(f"{path.name}: {what}; {FIX}", arg="path")


def open_unverified(path):
    """The dataset at ``path``, lazily, without a check: for the sweep's own output, which it
    has just written from verified chunks (or verified); every other reader takes
    :func:`open_dataset`.

    Parameters
    ----------
    path : str or Path
        ``FILE.zarr`` or ``FILE.nc``.

    Returns
    -------
    xarray.Dataset

    Raises
    ------
    ActivemountError
        Not readable as a dataset (one line).
    """
    path = Path(path)
    import xarray as xr

    try:
        if path.suffix.lower() == ".nc":
            return xr.open_dataset(path, engine="h5netcdf", chunks=None)
        with _quiet():
            return xr.open_dataset(path, engine="zarr", consolidated=True, chunks=None)
    except Exception as exc:  # untrusted file: one line, never a traceback
        msg = " ".join(str(exc).split())[:80]
        raise ActivemountError(f"{path.name}: not a readable sweep dataset "
                               f"({type(exc).__name__}{': ' + msg if msg else ''}); give a "
                               f"dataset written by `run_sweep`", arg="path") from None


def open_dataset(path, verify: bool = True):
    """The finished sweep dataset at ``path`` (.zarr or .nc), verified, lazily loaded.

    Parameters
    ----------
    path : str or Path
        A sweep's output (``FILE.zarr`` or ``FILE.nc``).
    verify : bool
        Check every chunk and coordinate against the manifest (zarr) or the content hash
        (netCDF) first (:func:`verify_dataset`); False reads without the check and warns.

    Returns
    -------
    xarray.Dataset
        Its attribute ``verified`` is the content hash checked, or ``"not verified"``.

    Raises
    ------
    ActivemountError
        Unreadable, unfinished or damaged: one line naming the variable and chunk.
    """
    path = Path(path)
    ds = open_unverified(path)
    try:
        if verify:
            ds.attrs["verified"] = verify_dataset(ds, path)
        else:
            ds.attrs["verified"] = UNVERIFIED
            warnings.warn(f"{path.name}: read without verifying its checksums (`no_verify`)",
                          UserWarning, stacklevel=2)
    except BaseException:
        ds.close()
        raise
    return ds


def verify_dataset(ds, path) -> str:
    """Check the opened dataset ``ds`` of ``path`` against what the sweep recorded.

    Parameters
    ----------
    ds : xarray.Dataset
        The dataset as the reader opened it (lazily: each chunk is read here once).
    path : str or Path
        Its file (``.zarr``: the manifest is read from it).

    Returns
    -------
    str
        The content hash (sha256) that was verified.

    Raises
    ------
    ActivemountError
        One line naming the variable and chunk that failed (or the coordinate, the manifest
        or the content hash) and the fix.
    """
    path = Path(path)
    attrs = ds.attrs
    if "sweep_key" not in attrs:
        raise ActivemountError(f"{path.name}: not an activemount sweep dataset (no sweep_key "
                               f"attribute); give a dataset written by `run_sweep`", arg="path")
    if attrs.get("complete", 0) != 1:
        raise ActivemountError(f"{path.name}: the sweep store is not finished "
                               f"(complete = {attrs.get('complete')}); run the same sweep "
                               f"(`run_sweep`, same arguments) again to finish it", arg="path")
    want = attrs.get("content_sha256")
    key = attrs.get("sweep_key")
    if not isinstance(want, str) or not isinstance(key, str):
        raise _bad(path, "no content_sha256 or sweep_key attribute (not an activemount sweep "
                         "dataset, or its attributes were edited)")
    if path.suffix.lower() == ".nc":
        return _verify_nc(ds, path, key, want)
    return _verify_zarr(ds, path, key, want)


def _read_manifest(path: Path) -> tuple[dict, dict]:
    try:
        lines = (path / MANIFEST_GROUP / MANIFEST).read_bytes().split(b"\n")
        header = json.loads(lines[0])
    except (OSError, ValueError, UnicodeDecodeError):
        raise _bad(path, f"its manifest ({MANIFEST_GROUP}/{MANIFEST}) is missing or "
                         f"unreadable") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise _bad(path, f"its manifest is not {FORMAT}")
    records = {}
    for n, line in enumerate(lines[1:], 2):
        if not line.strip():
            continue
        try:
            doc = json.loads(line)
            records[int(doc["chunk"])] = doc["record"]
        except (ValueError, UnicodeDecodeError, TypeError, KeyError):
            raise _bad(path, f"manifest line {n} is garbled") from None
    return header, records


def _layout_of(desc) -> Layout:
    """The :class:`Layout` a manifest describes (coordinates without values)."""
    try:
        variables = [Var(n, tuple(d), tuple(int(x) for x in s), {})
                     for n, d, s in desc["variables"]]
        coords = [Coord(n, d, int(size), dt, {}, None) for n, d, size, dt in desc["coords"]]
        lay = Layout(tuple(desc["lead_dims"]), tuple(int(n) for n in desc["lead_shape"]),
                     tuple(int(c) for c in desc["chunk_lead"]), variables, coords,
                     str(desc["dtype"]))
        if len(lay.chunk_lead) != len(lay.lead_shape) or min(lay.chunk_lead, default=1) < 1:
            raise ValueError
        return lay
    except (KeyError, TypeError, ValueError):
        raise ValueError("garbled layout") from None


def _coord_digest(ds, name: str, dtype: str) -> str:
    h = CoordHasher(dtype)
    vals = np.asarray(ds[name].values)
    h.update(vals if h.strings else vals.astype(dtype))
    return h.hexdigest()


def _where(lay: Layout, i: int) -> str:
    """``chunk 3 (k_m1z 0:3, freq 5:10)``: a chunk and its index ranges."""
    parts = [f"{d} {s.start}:{s.stop}" for d, s in zip(lay.lead_dims, lay.region(i), strict=True)]
    return f"chunk {i} ({', '.join(parts)})"


def _chunk(ds, lay: Layout, i: int, path: Path) -> dict:
    region = lay.region(i)
    out = {}
    for v in lay.variables:
        if v.name not in ds.data_vars:
            raise _bad(path, f"variable {v.name} is missing")
        da = ds[v.name]
        if tuple(da.dims) != tuple(lay.lead_dims) + tuple(v.trail_dims):
            raise _bad(path, f"{v.name}: dimensions {tuple(da.dims)}, written "
                             f"{tuple(lay.lead_dims) + tuple(v.trail_dims)}")
        try:
            out[v.name] = np.asarray(da.variable[region].values)
        except Exception as exc:  # undecodable: truncated, emptied, foreign bytes
            raise _bad(path, f"{v.name}, {_where(lay, i)}: unreadable "
                             f"({type(exc).__name__})") from None
    return out


def _verify_zarr(ds, path: Path, key: str, want: str) -> str:
    header, records = _read_manifest(path)
    if header.get("key") != key or header.get("content_sha256") != want \
            or not header.get("complete"):
        raise _bad(path, "its manifest and its attributes disagree (key, completeness or "
                         "content hash)")
    try:
        lay = _layout_of(header.get("layout"))
    except ValueError:
        raise _bad(path, "its manifest's layout is garbled") from None
    coords = header.get("coords")
    if not isinstance(coords, dict):
        raise _bad(path, "its manifest records no coordinate digests")
    missing = [i for i in range(lay.n_chunks) if i not in records]
    if missing:
        raise _bad(path, f"the manifest records {lay.n_chunks - len(missing)} of "
                         f"{lay.n_chunks} chunks (chunk {missing[0]} missing)")
    if content_hash(key, coords, [records[i] for i in range(lay.n_chunks)]) != want:
        raise _bad(path, "its manifest does not hash to its content_sha256")
    for c in lay.coords:
        if c.name not in ds.coords or _coord_digest(ds, c.name, c.dtype) != coords.get(c.name):
            raise _bad(path, f"coordinate {c.name} differs from the one written")
    for i in range(lay.n_chunks):
        arrays = _chunk(ds, lay, i, path)
        why = _check(arrays, records[i], lay, i)
        if why:
            raise _bad(path, why)
    return want


def _check(arrays: dict, record, lay: Layout, i: int) -> str | None:
    """Why chunk ``i`` read back differs from its record, naming the variable and chunk."""
    if not isinstance(record, dict):
        return f"{_where(lay, i)}: garbled record"
    lead = [s.stop - s.start for s in lay.region(i)]
    for v in lay.variables:
        rec, a = record.get(v.name), arrays[v.name]
        shape = lead + list(v.trail_shape)
        if not isinstance(rec, dict):
            return f"{v.name}, {_where(lay, i)}: no record"
        if list(a.shape) != shape or a.dtype.str != lay.dtype:
            return (f"{v.name}, {_where(lay, i)}: read {a.dtype.str} {list(a.shape)}, written "
                    f"{lay.dtype} {shape}")
        if array_digest(a) != rec.get("xxh3_128"):
            return f"{v.name}, {_where(lay, i)}: checksum mismatch"
    return None


def _nc_layout(ds, path: Path) -> Layout:
    try:
        chunk_lead = tuple(int(c) for c in json.loads(ds.attrs.get("chunk_lead")))
    except (TypeError, ValueError):
        raise _bad(path, "no chunk layout recorded (attribute chunk_lead)") from None
    names = list(ds.data_vars)
    if not names or not chunk_lead or min(chunk_lead) < 1:
        raise _bad(path, "no data variables or a bad chunk layout")
    first = ds[names[0]]
    lead_dims = tuple(first.dims[:len(chunk_lead)])
    if len(lead_dims) != len(chunk_lead):
        raise _bad(path, f"{names[0]}: fewer dimensions than its chunk layout")
    lead_shape = tuple(int(ds.sizes[d]) for d in lead_dims)
    variables = []
    for n in names:
        da = ds[n]
        if tuple(da.dims[:len(lead_dims)]) != lead_dims:
            raise _bad(path, f"{n}: dimensions {tuple(da.dims)} do not lead with {lead_dims}")
        trail = tuple(da.dims[len(lead_dims):])
        variables.append(Var(n, trail, tuple(int(ds.sizes[d]) for d in trail), {}))
    dtype = first.dtype.str
    return Layout(lead_dims, lead_shape, chunk_lead, variables, [], dtype)


def _verify_nc(ds, path: Path, key: str, want: str) -> str:
    lay = _nc_layout(ds, path)
    coords = {}
    for name in ds.coords:
        vals = np.asarray(ds[name].values)
        dtype = vals.dtype.str if vals.dtype.kind in "iuf" else "<U1"
        coords[name] = _coord_digest(ds, name, dtype)
    records = []
    for i in range(lay.n_chunks):
        arrays = _chunk(ds, lay, i, path)
        for v in lay.variables:
            a = arrays[v.name]
            if a.dtype.str != lay.dtype:
                raise _bad(path, f"{v.name}: dtype {a.dtype.str}, the others {lay.dtype}")
        records.append(chunk_record(arrays))
    if content_hash(key, coords, records) != want:
        raise _bad(path, f"its data do not hash to its content_sha256 ({len(lay.variables)} "
                         f"variable(s) x {lay.n_chunks} chunk(s); a .nc records one hash for "
                         f"the whole dataset, not which chunk changed)")
    return want
