"""activemount.measured.frf: FRF files (CSV forms and quantities), UFF 58, sweep datasets (what
`activemount sweep --out` writes), bad files as one-line errors."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from activemount.errors import ActivemountError
from activemount.measured import Measurement, load_measurement

from .conftest import FREQ, _cli, frf


def test_frf_csv_forms_and_quantities(tmp_path, model):
    H = frf(model)
    w = 2 * np.pi * FREQ[:, None]
    p = tmp_path / "a.csv"
    Measurement(FREQ, H, ("P1", "P4"), ("W", "W")).to_csv(p)
    m = load_measurement(p, model)
    assert m.inputs == ("W", "W") and np.allclose(m.frf, H, rtol=1e-15)
    # magnitude/phase columns, accelerance
    A = -(w**2) * H
    rows = ["freq_hz,P1_mag,P1_phase_deg"] + [
        f"{f:.17g},{abs(a):.17g},{np.degrees(np.angle(a)):.17g}" for f, a in zip(FREQ, A[:, 0],
                                                                         strict=True)]
    p.write_text("\n".join(rows) + "\n")
    m = load_measurement(p, model, quantity="accelerance")
    assert np.allclose(m.frf[:, 0], H[:, 0], rtol=1e-12)
    V = 1j * w * H
    rows = ["# mobility", "freq_hz,P4_re,P4_im"] + [
        f"{f:.17g},{v.real:.17g},{v.imag:.17g}" for f, v in zip(FREQ, V[:, 1], strict=True)]
    p.write_text("\n".join(rows) + "\n")
    m = load_measurement(p, model, quantity="mobility", input="f_ac1")
    assert m.inputs == ("f_ac1",) and np.allclose(m.frf[:, 0], H[:, 1], rtol=1e-12)


@pytest.mark.parametrize("text, needle", [
    ("f,P1_re,P1_im\n10,1,2\n", "no freq_hz column"),
    ("freq_hz,P1_re\n10,1\n20,2\n", "missing column 'P1_im'"),
    ("freq_hz,P1_re,P1_im\n10,1,2\n30,1,2\n20,1,2\n", "not increasing at row 3"),
    ("freq_hz,P1_re,P1_im\n10,1,2\n20,1,2\n20,1,2\n", "20 Hz appears twice"),
    ("freq_hz,P1_re,P1_im\n10,1,2\n20,nan,2\n", "P1_re: row 2 is not finite"),
    ("freq_hz,P9_re,P9_im\n10,1,2\n20,1,2\n", "output 'P9' is not a position of paper-5dof"),
    ("freq_hz,P1_re,P1_im,junk\n10,1,2,3\n", "column 'junk' is not"),
    ("freq_hz,P1_re,P1_im\n10,1,2\n20,x" + "A" * 500 + ",2\n", "not a number"),
    ("freq_hz,P1_re,P1_im\n10,1,2\n20,1\n", "row 2 has 2 fields"),
    ("freq_hz,P1_re,P1_re\n10,1,2\n", "appears twice in the header"),
    ("freq_hz,P1_re,P1_im\n0,1,2\n", "frequencies must be > 0"),
    ("", "empty file"),
    ("freq_hz,P1_mag,P1_phase_deg\n10,-1,2\n", "negative"),
])
def test_bad_frf_files_are_one_line_errors(tmp_path, text, needle):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    out = _cli("fit", "--measured", str(p), "--vary", "k_m1z")
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert needle in lines[0] and "bad.csv" in lines[0], lines[0]
    assert len(lines[0]) < 300 and "AAAAAAAAAAAAAAAAAAAAAAAAAAAAAA" not in lines[0]


def _write_uff(path, records):
    pyuff = pytest.importorskip("pyuff")
    sets = [pyuff.prepare_58(func_type=4, rsp_node=n, rsp_dir=d, ref_node=1, ref_dir=3,
                             data=h, x=f, id1="test", ord_data_type=6, abscissa_spacing=0,
                             ordinate_spec_data_type=q, orddenom_spec_data_type=13,
                             abscissa_spec_data_type=18, binary=0)
            for n, d, f, h, q in records]
    pyuff.UFF(str(path)).write_sets(sets, mode="overwrite")


def test_uff58_mapping_sign_and_quantity(tmp_path, model):
    f = np.linspace(50.0, 500.0, 46)  # ASCII UFF keeps 6 digits of the abscissa
    H = frf(model, freq=f)
    w = 2 * np.pi * f
    p = tmp_path / "rig.uff"
    _write_uff(p, [(101, 3, f, H[:, 0], 8), (104, -3, f, -(-(w**2) * H[:, 1]), 12),
                   (999, 1, f, H[:, 0], 8)])
    m = load_measurement(p, model, mapping="101:3=P1,104:3=P4")
    assert m.outputs == ("P1", "P4") and m.inputs == ("W", "W")
    assert np.allclose(m.frf, H, rtol=1e-10)
    mp = tmp_path / "map.toml"
    mp.write_text('[outputs]\n"101:3" = "P1"\n[inputs]\n"1:3" = "f_ac1"\n')
    m = load_measurement(p, model, mapping=str(mp))
    assert m.inputs == ("f_ac1",)
    with pytest.raises(ActivemountError, match="no FRF record .* matches the mapping"):
        load_measurement(p, model, mapping="7:3=P1")
    with pytest.raises(ActivemountError, match="mapping: .* is not NODE:DIR=NAME"):
        load_measurement(p, model, mapping="101=P1")
    (tmp_path / "junk.uff").write_text("    -1\n    58\nnot a record\n")
    with pytest.raises(ActivemountError, match="junk.uff: "):
        load_measurement(tmp_path / "junk.uff", model, mapping="101:3=P1")


def test_uff_without_pyuff_names_the_extra(tmp_path, monkeypatch, model):
    (tmp_path / "a.uff").write_text("x")
    monkeypatch.setitem(sys.modules, "pyuff", None)
    with pytest.raises(ActivemountError, match=r"activemount\[measured\]"):
        load_measurement(tmp_path / "a.uff", model, mapping="1:3=P1")


def test_sweep_netcdf(tmp_path, model):
    from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, sweep

    out = tmp_path / "s.nc"
    quiet = ComputeOptions(progress=False)
    sweep(model, SweepSpec(["k_m1z=5.46e6"], "20:800:30", positions=["P1", "P4"]),
          StoreOptions(str(out), table="none"), quiet)
    m = load_measurement(out, model)
    f = np.linspace(20, 800, 30)
    assert np.allclose(m.freq_hz, f)
    assert np.allclose(m.frf, frf(model, freq=f), rtol=1e-10)
    sweep(model, SweepSpec(["k_m1z=5e6:6e6:2"], "400"),
          StoreOptions(str(out), overwrite=True, table="none"), quiet)
    with pytest.raises(ActivemountError, match="holds 2 parameter sets"):
        load_measurement(out, model)


SWEEP_CLI = ("sweep", "-t", "paper-5dof", "--vary", "k_m1z=5.46e6", "--freq", "20:800:30",
             "--positions", "P1,P4", "--table", "none", "--no-progress")


@pytest.mark.parametrize("suffix", [".zarr", ".nc"])
def test_sweep_cli_output_is_a_measurement(tmp_path, model, suffix):
    """What `activemount sweep --out x.zarr` (the verified store) and `--out x.nc` (netCDF4
    via h5netcdf) write reads back as the model's receptances (to 1e-10: the batched
    kernels against the fit's LU path); `fit --measured x.nc` then recovers k_m1z from a
    start 25 % off to 1e-6."""
    out = tmp_path / f"x{suffix}"
    r = _cli(*SWEEP_CLI, "--out", str(out))
    assert r.returncode == 0, r.stderr
    m = load_measurement(out, model)
    f = np.linspace(20, 800, 30)
    assert m.outputs == ("P1", "P4") and m.inputs == ("W", "W") and m.source == out.name
    assert np.allclose(m.freq_hz, f, rtol=1e-15, atol=0)
    assert np.allclose(m.frf, frf(model, freq=f), rtol=1e-10, atol=0)
    if suffix == ".nc":
        r = _cli("fit", "--measured", str(out), "--vary", "k_m1z", "--set", "k_m1z=4.1e6",
                 "--starts", "1", "--json")
        assert r.returncode == 0, r.stderr
        got = json.loads(r.stdout)["parameters"]["k_m1z"]
        assert got["initial"] == 4.1e6 and abs(got["value"] / 5.46e6 - 1) < 1e-6, got


def test_sweep_magphase_float32_and_unfinished_store(tmp_path, model):
    """--complex magphase (amplitude, phase in degrees) in float32 reads back to float32
    precision (rtol 1e-6: 6e-8 per stored value, the phase's 1e-5 deg ~ 2e-7 rad); a store
    killed before it finished is refused in one line."""
    from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, sweep

    out = tmp_path / "m.zarr"
    sweep(model, SweepSpec(["k_m1z=5.46e6"], "20:800:30", positions=["P4", "P1"],
                           complex_as="magphase", dtype="float32"),
          StoreOptions(str(out), table="none"), ComputeOptions(progress=False))
    m = load_measurement(out, model)
    f = np.linspace(20, 800, 30)
    assert m.outputs == ("P4", "P1")
    ref = frf(model, ("P4", "P1"), freq=f)
    assert np.max(np.abs(m.frf / ref - 1)) < 1e-6
    env = dict(os.environ, ACTIVEMOUNT_TEST_KILL="manifest-written:3")
    dead = tmp_path / "dead.zarr"
    r = subprocess.run([sys.executable, "-m", "activemount", "sweep", "-t", "paper-5dof",
                        "--vary", "k_m1z=5e6:6e6:4", "--freq", "20:800:30", "--chunk-points",
                        "30", "--positions", "P1", "--table", "none", "--no-progress",
                        "--out", str(dead)], env=env, capture_output=True, text=True)
    assert r.returncode != 0 and dead.is_dir()
    out = _cli("fit", "--measured", str(dead), "--vary", "k_m1z")
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "dead.zarr: the sweep store is not finished" in lines[0], lines
