"""Every reader's check of a finished sweep dataset (:mod:`activemount.sweep.verify`): each way
of damaging a .zarr store or a .nc file after the sweep wrote it is one error naming the
variable and chunk; an undamaged dataset reads back bit for bit; ``verify=False`` warns."""

import json
import shutil
import warnings

import h5py
import numpy as np
import pytest
import xarray as xr
import zarr

from activemount.errors import ActivemountError
from activemount.sweep import open_dataset, verify_dataset
from activemount.sweep.verify import UNVERIFIED, open_unverified

from .conftest import _run


@pytest.fixture(scope="module")
def made(m5, tmp_path_factory):
    """A finished store of 6 chunks and the .nc exported from the same sweep."""
    d = tmp_path_factory.mktemp("verify")
    _run(m5, d / "s.zarr", table="none")
    _run(m5, d / "s.nc", table="none")
    return d


@pytest.fixture
def store(made, tmp_path):
    p = tmp_path / "s.zarr"
    shutil.copytree(made / "s.zarr", p)
    return p


@pytest.fixture
def nc(made, tmp_path):
    p = tmp_path / "s.nc"
    shutil.copy(made / "s.nc", p)
    return p


def _group(p):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return zarr.open_group(str(p), mode="r+", zarr_format=2, use_consolidated=False)


def _refused(p, *needles):
    with pytest.raises(ActivemountError) as e:
        open_dataset(p)
    msg = str(e.value)
    assert "\n" not in msg and p.name in msg and "`no_verify`" in msg, msg
    for n in needles:
        assert n in msg, msg
    return msg


def test_an_undamaged_store_and_nc_verify_and_read_the_same_numbers(made, ref):
    for name in ("s.zarr", "s.nc"):
        with open_dataset(made / name) as ds:
            assert len(ds.attrs["verified"]) == 64
            for v in ref.data_vars:  # bit for bit what the in-memory sweep computes
                assert ds[v].values.tobytes() == ref[v].values.tobytes()
    with open_dataset(made / "s.zarr") as a, open_dataset(made / "s.nc") as b:
        assert a.attrs["verified"] == b.attrs["verified"] == a.attrs["content_sha256"]


def test_a_store_edited_in_place_names_variable_and_chunk(store):
    g = _group(store)
    a = g["rms_m"][:]
    a[:, :2, :] *= 1000  # the issue's `rms_m[:, :10, :] *= 1000`, through zarr itself
    g["rms_m"][:] = a
    _refused(store, "rms_m, chunk 0 (k_m2z 0:2, freq_hz 0:5): checksum mismatch")


def test_a_flipped_compressed_byte_is_caught(store):
    chunk = store / "response_re_m" / "3.0.0"
    raw = bytearray(chunk.read_bytes())
    raw[-5] ^= 0x40  # in the lz4 payload: decodes, into other numbers (or not at all)
    chunk.write_bytes(bytes(raw))
    _refused(store, "response_re_m, chunk 3 (k_m2z 6:8, freq_hz 0:5)")


def test_swapped_and_deleted_chunk_files_are_caught(store):
    a, b = store / "rms_m" / "1.0.0", store / "rms_m" / "4.0.0"
    ta, tb = a.read_bytes(), b.read_bytes()
    a.write_bytes(tb)
    b.write_bytes(ta)
    _refused(store, "rms_m, chunk 1", "checksum mismatch")
    a.write_bytes(ta)
    b.write_bytes(tb)
    open_dataset(store).close()  # restored: verifies again
    (store / "response_im_m" / "5.0.0").unlink()  # reads as the fill value (NaN)
    _refused(store, "response_im_m, chunk 5 (k_m2z 10:12, freq_hz 0:5): checksum mismatch")


def test_a_decoding_attribute_added_to_the_metadata_is_caught(store):
    """xarray applies ``scale_factor`` from the consolidated metadata: the raw chunks still
    match, what a reader sees does not."""
    meta = json.loads((store / ".zmetadata").read_text())
    meta["metadata"]["rms_m/.zattrs"]["scale_factor"] = 1000.0
    (store / ".zmetadata").write_text(json.dumps(meta))
    _refused(store, "rms_m, chunk 0", "checksum mismatch")


def test_manifest_coordinates_and_hash_damage(store):
    man = store / "activemount" / "manifest.jsonl"
    lines = man.read_text().splitlines()
    rec = json.loads(lines[3])
    rec["record"]["rms_m"]["xxh3_128"] = "0" * 32
    man.write_text("\n".join(lines[:3] + [json.dumps(rec)] + lines[4:]) + "\n")
    _refused(store, "does not hash to its content_sha256")
    man.write_text("\n".join(lines[:3] + lines[4:]) + "\n")
    _refused(store, "chunk 2 missing")
    man.write_text("\n".join(lines) + "\n")
    g = _group(store)
    f = g["freq_hz"][:]
    f[0] += 1.0
    g["freq_hz"][:] = f
    _refused(store, "coordinate freq_hz differs")
    man.unlink()
    _refused(store, "manifest (activemount/manifest.jsonl) is missing")


def test_an_unfinished_store_is_refused(store):
    attrs = json.loads((store / ".zattrs").read_text())
    attrs["complete"] = 0
    (store / ".zattrs").write_text(json.dumps(attrs))
    (store / ".zmetadata").unlink()  # as an interrupted sweep leaves it
    with pytest.raises(ActivemountError, match="not a readable sweep dataset"):
        open_dataset(store)
    meta_ok = store.parent / "m.zarr"
    shutil.copytree(store, meta_ok)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        zarr.consolidate_metadata(str(meta_ok), zarr_format=2)
    with pytest.raises(ActivemountError, match="not finished"):
        open_dataset(meta_ok)


def test_an_nc_edited_in_place_or_with_another_hash_is_refused(nc):
    with h5py.File(nc, "r+") as f:
        f["rms_m"][0, 0, 0] *= 1000
    _refused(nc, "do not hash to its content_sha256")
    with h5py.File(nc, "r+") as f:
        f["rms_m"][0, 0, 0] /= 1000  # exactly back: x * 1000 / 1000 == x for these values
    open_dataset(nc).close()
    with h5py.File(nc, "r+") as f:
        f.attrs["content_sha256"] = "0" * 64
    _refused(nc, "content_sha256")


def test_no_verify_reads_a_damaged_dataset_and_warns(store):
    g = _group(store)
    a = g["rms_m"][:]
    a[0] *= 2
    g["rms_m"][:] = a
    with pytest.warns(UserWarning, match="read without verifying"):
        ds = open_dataset(store, verify=False)
    with ds:
        assert ds.attrs["verified"] == UNVERIFIED
        np.testing.assert_array_equal(ds["rms_m"].values, a)  # what is there, as it is


def test_a_foreign_or_garbage_file_is_one_line(tmp_path, made):
    bad = tmp_path / "x.nc"
    bad.write_bytes(b"not netcdf\n" * 10)
    with pytest.raises(ActivemountError, match="x.nc: not a readable sweep dataset"):
        open_dataset(bad)
    plain = tmp_path / "plain.nc"
    xr.Dataset({"a": ("x", [1.0, 2.0])}).to_netcdf(plain, engine="h5netcdf")
    with pytest.raises(ActivemountError, match="not an activemount sweep dataset"):
        open_dataset(plain)
    ds = open_unverified(made / "s.nc")
    with ds:
        assert verify_dataset(ds, made / "s.nc") == ds.attrs["content_sha256"]
