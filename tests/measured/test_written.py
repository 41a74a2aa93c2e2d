"""Round trips: every file activemount writes that a reader takes is read back by it — the
CSV and netCDF of `frf --out` by `fit --measured` (the same numbers, the recorded input and
quantity), a sweep store, and the parameter file of `fit --out` by `--params`."""

import json

import numpy as np
import pytest
from conftest import P3D, run

from activemount.errors import ActivemountError
from activemount.measured import load_measurement
from activemount.measured.written import read_written_csv

FREQ = "20:600:40:log"


def _frf(capsys, top, inp, quantity, out, outputs):
    code, _, err = run(capsys, "frf", "-t", top, "--input", inp, "--quantity", quantity,
                       "--freq", FREQ, "--outputs", outputs, "--out", str(out))
    assert code == 0, err
    code, doc, err = run(capsys, "frf", "-t", top, "--input", inp, "--quantity", "receptance",
                         "--freq", FREQ, "--outputs", outputs, "--json")
    assert code == 0, err
    return json.loads(doc)


@pytest.mark.parametrize("suffix", [".csv", ".nc"])
@pytest.mark.parametrize("top, inp, outputs, quantity", [
    ("paper-5dof", "W", "P1,P4", "receptance"),
    ("paper-5dof", "f_ac1", "P2,P5_vert", "mobility"),
    ("paper-5dof", "W", "P4", "accelerance"),
    ("paper-5dof", "f_ac1", "P1", "apparent-stiffness"),
    (P3D, "f_em2", "em1_subframe_z,em2_engine_x,b3_subframe_y", "accelerance"),  # not the paper's
    (P3D, "T_eng", "em3_engine_y", "apparent-stiffness"),
])
def test_frf_files_read_back_as_the_same_receptance(capsys, tmp_path, m5, p3d, suffix, top,
                                                    inp, outputs, quantity):
    out = tmp_path / f"f{suffix}"
    ref = _frf(capsys, top, inp, quantity, out, outputs)
    model = m5 if top == "paper-5dof" else p3d
    m = load_measurement(out, model)
    assert m.outputs == tuple(outputs.split(",")) and set(m.inputs) == {inp}
    np.testing.assert_allclose(m.freq_hz, ref["freq_hz"], rtol=1e-15)
    for j, o in enumerate(m.outputs):
        r = ref["responses"][o]
        want = np.asarray(r["magnitude"]) * np.exp(1j * np.radians(r["phase_deg"]))
        # %.17g in the CSV, float64 in the .nc: the conversions (i w, -w^2, 1/x) and the
        # polar form cost a few ulp; 1e-12 relative is far below any measurement's noise
        np.testing.assert_allclose(m.frf[:, j], want, rtol=1e-12, atol=0)


def test_frf_csv_is_taken_by_fit_and_recovers_the_parameter(capsys, tmp_path):
    """The issue's case: `frf --out x.csv` was refused by `fit --measured` (column
    'P1_magnitude [m/N]' is not <output>_re, ...)."""
    csv = tmp_path / "x.csv"
    code, _, err = run(capsys, "frf", "-t", "paper-5dof", "--set", "k_m1z=2.2e5", "--freq",
                       FREQ, "--outputs", "P1,P4", "--out", str(csv))
    assert code == 0, err
    code, out, err = run(capsys, "fit", "-t", "paper-5dof", "--measured", str(csv), "--vary",
                         "k_m1z", "--json", "--out", str(tmp_path / "p.toml"))
    assert code == 0, err
    doc = json.loads(out)
    k = doc["parameters"]["k_m1z"]["value"]
    assert abs(k / 2.2e5 - 1) < 1e-6
    # ... and the parameter file it wrote is taken by --params (a second round trip)
    code, out, err = run(capsys, "info", "-t", "paper-5dof", "--params",
                         str(tmp_path / "p.toml"), "--json")
    assert code == 0, err
    assert abs(json.loads(out)["parameters"]["k_m1z"]["value"] / 2.2e5 - 1) < 1e-6


def test_a_sweep_store_and_nc_are_taken_by_fit(capsys, tmp_path):
    for name in ("s.zarr", "s.nc"):
        p = tmp_path / name
        code, _, err = run(capsys, "sweep", "-t", "paper-5dof", "--set", "c_m1z=40", "--freq",
                           FREQ, "--positions", "P1,P4", "--out", str(p), "--table", "none", "--no-progress")
        assert code == 0, err
        code, out, err = run(capsys, "fit", "-t", "paper-5dof", "--measured", str(p), "--vary",
                             "c_m1z", "--json")
        assert code == 0, err
        doc = json.loads(out)
        c = doc["parameters"]["c_m1z"]["value"]
        assert abs(c / 40 - 1) < 1e-6


def test_a_written_csv_says_what_it_holds(tmp_path, capsys, m5):
    csv = tmp_path / "a.csv"
    _frf(capsys, "paper-5dof", "f_ac1", "mobility", csv, "P1")
    with pytest.raises(ActivemountError, match="holds the FRF of 'f_ac1', not 'W'"):
        load_measurement(csv, m5, input="W")
    with pytest.raises(ActivemountError, match="holds mobility, not accelerance"):
        load_measurement(csv, m5, quantity="accelerance")
    lines = csv.read_text().splitlines()
    (tmp_path / "b.csv").write_text("\n".join(lines[1:]) + "\n")  # the comment line removed
    with pytest.raises(ActivemountError, match="records no input; give `input`"):
        read_written_csv(tmp_path / "b.csv")
    assert read_written_csv(tmp_path / "b.csv", input="f_ac1").inputs == ("f_ac1",)
    t = tmp_path / "t.csv"
    code, _, err = run(capsys, "frf", "-t", "paper-5dof", "--quantity", "transmissibility",
                       "--reference", "P1", "--outputs", "P4", "--freq", FREQ, "--out", str(t))
    assert code == 0, err
    with pytest.raises(ActivemountError, match="holds a transmissibility"):
        load_measurement(t, m5)


def test_an_frf_netcdf_is_verified_before_it_is_read(capsys, tmp_path):
    """Issue 26: `frf --out F.nc` records a content sha256; a file edited afterwards, or one
    that records none, is refused in one line (exit 2) unless --no-verify."""
    import xarray as xr

    from activemount.measured.frf import read_dataset
    from activemount.model.frf import frf_dataset_sha256

    nc = tmp_path / "f.nc"
    _frf(capsys, "paper-5dof", "W", "receptance", nc, "P1,P4")
    ds = xr.load_dataset(nc)
    assert ds.attrs["content_sha256"] == frf_dataset_sha256(ds)
    good = read_dataset(nc)
    edited = ds.copy(deep=True)
    edited["real"][3, 0] = edited["real"][3, 0] * 1.001
    bad = tmp_path / "edited.nc"
    edited.to_netcdf(bad, engine="scipy")
    with pytest.raises(ActivemountError, match="do not hash to its content_sha256"):
        read_dataset(bad)
    m = read_dataset(bad, verify=False)  # read anyway: the edited number comes through
    assert m.frf[3, 0] != good.frf[3, 0] and np.array_equal(m.frf[4:], good.frf[4:])
    bare = ds.copy()
    del bare.attrs["content_sha256"]
    old = tmp_path / "old.nc"
    bare.to_netcdf(old, engine="scipy")
    with pytest.raises(ActivemountError, match="records no content_sha256"):
        read_dataset(old)
    code, _, err = run(capsys, "fit", "--measured", str(bad), "--vary", "k_m1z")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--no-verify" in err
