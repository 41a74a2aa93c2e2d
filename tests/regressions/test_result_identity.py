"""Issue 26, identity: every netCDF a command writes for a topology file records the file's
path and content sha256 beside its name (sweeps, FRFs and responses did; the results of
`control`, `nlms` and `runup` recorded only the name)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
import xarray as xr

V4 = Path(__file__).parents[1] / "data" / "v4_cradle.toml"


@pytest.mark.parametrize("argv", [
    ("control", "--targets", "m1_z", "--actuators", "f_m1", "--freq", "100"),
    ("control", "--targets", "m1_z,m2_z", "--actuators", "f_m1,f_m2", "--freq", "80:120:3"),
    ("nlms", "--algorithm", "fxlms", "--error-sensor", "m1_z", "--actuator", "f_m1",
     "--duration", "1.05", "--window", "1.0:1.05"),
    ("runup", "--rpm", "1500:2400", "--duration", "1.5", "--error-sensor", "m1_z",
     "--actuator", "f_m1"),
])
def test_netcdf_of_a_topology_file_records_path_and_hash(cli, tmp_path, argv):
    out = tmp_path / "r.nc"
    code, _, err = cli(argv[0], "-t", str(V4), *argv[1:], "--out", str(out))
    assert code in (0, 3), err  # 3: a run that did not attenuate still writes its result
    attrs = xr.load_dataset(out).attrs
    assert attrs["topology"] == "v4-cradle"
    assert attrs["topology_file"] == str(V4.resolve())
    assert attrs["topology_sha256"] == hashlib.sha256(V4.read_bytes()).hexdigest()


def test_a_shipped_topology_records_its_name_only(cli, tmp_path):
    out = tmp_path / "r.nc"
    code, _, err = cli("control", "-t", "powertrain-3d", "--targets", "em1_subframe_z",
                       "--actuators", "f_em1", "--freq", "30", "--out", str(out))
    assert code == 0, err
    attrs = xr.load_dataset(out).attrs
    assert attrs["topology"] == "powertrain-3d" and "topology_sha256" not in attrs
