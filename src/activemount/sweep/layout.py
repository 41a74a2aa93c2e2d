"""The layout of a sweep dataset and its digests: dimensions, chunk grid, variables, coordinates,
the per-chunk checksums and the content hash.

A chunk is a block of the leading dimensions (parameter axes or ``sample``, then ``freq_hz``
or ``rpm``); its record holds the xxh3-128 checksum, shape and dtype of each variable's bytes.
The content hash of a finished dataset is the sha256 of its key, its coordinate digests and
every chunk digest in order: it does not depend on how a file stores its bytes, so the same
hash verifies a zarr store and a netCDF4 file exported from it.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

#: the per-chunk checksum recorded in the manifest
DIGEST = "xxh3_128"
#: coordinate values written per block (bounded memory for a sample axis of 10^9 sets)
COORD_BLOCK = 1 << 20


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

    The leading dimensions (parameter axes or ``sample``, then ``freq_hz``) are chunked; the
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


class CoordHasher:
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
