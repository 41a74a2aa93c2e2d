"""activemount.sweep.netcdf: the netCDF4 output, its metadata round trip, and a finished file
trusted only by its content hash."""

import json

import numpy as np
import pytest
import xarray as xr

import activemount as am
from activemount.errors import ActivemountError
from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, sweep

from .conftest import _run, _same

QUIET = ComputeOptions(progress=False)


def test_metadata_round_trips(m5, tmp_path):
    out = tmp_path / "s.nc"
    ds = sweep(m5.with_params(c_m1z=30.0), SweepSpec({"k_m2z": "1e5:2e6:3"}, "400:500:2"),
               StoreOptions(out), QUIET, command="activemount sweep ...")
    back = xr.load_dataset(out, engine="h5netcdf")
    assert back.attrs["topology"] == "paper-5dof"
    assert back.attrs["derivation_hash"] == m5.kernels.DERIVATION_HASH
    assert back.attrs["command"] == "activemount sweep ..."
    assert json.loads(back.attrs["fixed_parameters_si"])["c_m1z"] == 30.0
    assert back.attrs["activemount_version"] == am.__version__
    assert back["response_re_m"].attrs["units"] == "m"
    assert back.attrs["Conventions"].startswith("CF-") and back["rms_m"].attrs["long_name"]
    assert np.array_equal(back["rms_m"].values, ds["rms_m"].values)
    assert (tmp_path / "s.csv").read_text().splitlines()[0].startswith("k_m2z,freq_hz,position")


def test_finished_netcdf_is_trusted_only_by_its_content_hash(m5, ref, tmp_path):
    import h5py

    out = tmp_path / "s.nc"
    first = _run(m5, out)
    assert not (tmp_path / "s.nc.parts.zarr").exists()
    again = _run(m5, out)
    assert again.finished_before and again.points_computed == 0
    assert again.content_sha256 == first.content_sha256
    first.dataset.close()  # the returned datasets read the file lazily
    again.dataset.close()
    with h5py.File(out, "r+") as f:  # corrupt the data, keep the key: must not be trusted
        f["response_im_m"][5, 2, 1] = 0.0
    with pytest.warns(RuntimeWarning, match="failed its content check.*recomputing"):
        run = _run(m5, out)
    assert run.points_computed == 60
    _same(run.dataset, ref)
    _same(xr.load_dataset(out, engine="h5netcdf"), ref)
    junk = tmp_path / "junk.nc"
    junk.write_bytes(b"not a netCDF file at all")
    with pytest.raises(ActivemountError, match="exists from a different command"):
        _run(m5, junk)
    assert junk.read_bytes() == b"not a netCDF file at all"
