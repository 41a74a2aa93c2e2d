"""activemount.sweep.layout: the chunk grid tiles the dataset in contiguous runs, and the
digests (per chunk, per coordinate, the content hash) depend on the values only."""

import hashlib
import json
import math

import numpy as np
import pytest
import xxhash

from activemount.sweep.layout import (
    DIGEST,
    CoordHasher,
    Layout,
    Var,
    array_digest,
    check_record,
    chunk_record,
    content_hash,
)


def _layout(lead_shape, chunk_points, trail=(3,)):
    var = Var("rms_m", ("position",) * len(trail), trail, {})
    return Layout(tuple(f"d{i}" for i in range(len(lead_shape))), lead_shape,
                  Layout.chunk_shape(lead_shape, chunk_points), [var], [])


@pytest.mark.parametrize("lead_shape", [(7,), (4, 5, 6), (3, 1, 9), (2, 3, 4, 5)])
@pytest.mark.parametrize("chunk_points", [1, 5, 6, 7, 30, 31, 1000])
def test_chunks_tile_the_grid_once_in_contiguous_runs_of_at_most_chunk_points(lead_shape,
                                                                             chunk_points):
    lay = _layout(lead_shape, chunk_points)
    flat = np.arange(math.prod(lead_shape)).reshape(lead_shape)
    runs = [flat[lay.region(i)].ravel() for i in range(lay.n_chunks)]
    assert np.array_equal(np.concatenate(runs), flat.ravel())  # in order, each point once
    for i, run in enumerate(runs):
        assert np.array_equal(run, np.arange(run[0], run[0] + run.size))  # one C-order run
        assert run.size == lay.region_points(i) <= chunk_points
    assert lay.n_chunks == math.prod(lay.grid)
    assert lay.chunk_nbytes == math.prod(lay.chunk_lead) * 8 * 3
    assert lay.full_shape(lay.variables[0]) == (*lead_shape, 3)


def test_chunk_shape_fills_trailing_dimensions_first():
    assert Layout.chunk_shape((4, 5, 6), 30) == (1, 5, 6)
    assert Layout.chunk_shape((4, 5, 6), 7) == (1, 1, 6)
    assert Layout.chunk_shape((4, 5, 6), 4) == (1, 1, 4)
    assert Layout.chunk_shape((4, 5, 6), 10**6) == (4, 5, 6)
    assert Layout.chunk_shape((4, 5, 6), 65) == (2, 5, 6)


def test_array_digest_is_the_xxh3_of_the_values_in_c_order_little_endian():
    a = np.arange(12.0).reshape(3, 4)
    assert array_digest(a) == xxhash.xxh3_128_hexdigest(a.tobytes())
    assert array_digest(a.astype(">f8")) == array_digest(a)  # byte order is not content
    assert array_digest(np.asfortranarray(a)) == array_digest(a)  # nor memory layout
    b = a.copy()
    b[2, 3] = np.nextafter(b[2, 3], 0.0)  # one ulp
    assert array_digest(b) != array_digest(a)


def test_check_record_accepts_the_chunk_written_and_names_what_differs():
    lay = _layout((4, 5), 10)  # chunks of (2, 5)
    arrays = {"rms_m": np.random.default_rng(1).normal(size=(2, 5, 3))}
    rec = chunk_record(arrays)
    assert rec == {"rms_m": {DIGEST: array_digest(arrays["rms_m"]), "dtype": "<f8",
                             "shape": [2, 5, 3]}}
    assert check_record(arrays, rec, lay, 1) is None
    flipped = {"rms_m": arrays["rms_m"].copy()}
    flipped["rms_m"][1, 4, 2] = np.nextafter(flipped["rms_m"][1, 4, 2], np.inf)  # one ulp
    assert check_record(flipped, rec, lay, 1) == "rms_m: checksum mismatch"
    short = {"rms_m": arrays["rms_m"][:1]}
    assert check_record(short, chunk_record(short), lay, 1).startswith(
        "rms_m: record names shape/dtype [1, 5, 3]/<f8")
    as32 = {"rms_m": arrays["rms_m"].astype("<f4")}
    assert "read <f4 [2, 5, 3], written <f8" in check_record(as32, rec, lay, 1)
    assert check_record(arrays, {}, lay, 1) == "no valid record"
    assert check_record(arrays, {"rms_m": "garbage"}, lay, 1) == "garbled record"


def test_content_hash_is_the_sha256_of_key_coordinates_and_chunks_in_order():
    recs = [chunk_record({"a": np.full(3, float(i)), "b": np.arange(i, i + 2.0)})
            for i in range(3)]
    coords = {"freq": "c0ffee"}
    doc = {"key": "k", "coords": coords,
           "chunks": [{n: r[n][DIGEST] for n in sorted(r)} for r in recs]}
    want = hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()
    assert content_hash("k", coords, recs) == want
    assert content_hash("k2", coords, recs) != want
    assert content_hash("k", {"freq": "beef"}, recs) != want
    assert content_hash("k", coords, recs[::-1]) != want  # the order of the chunks counts


def test_coordinate_digest_streams_over_blocks():
    values = np.linspace(0.0, 1.0, 1001)
    one = CoordHasher("<f8")
    one.update(values)
    parts = CoordHasher("<f8")
    for a in range(0, values.size, 97):
        parts.update(values[a:a + 97])
    assert parts.hexdigest() == one.hexdigest() == xxhash.xxh3_128_hexdigest(values.tobytes())
    names = CoordHasher("<U8")
    names.update(np.array(["P1", "P4"]))
    names.update([b"P5_vert"])
    assert names.hexdigest() == hashlib.sha256(json.dumps(["P1", "P4", "P5_vert"])
                                               .encode()).hexdigest()
