"""`activemount fit | identify-mount` (activemount.cli.measured): the --band grammar, outputs
checked before any work, and the text reports (an undeterminable value prints as a dash)."""

import math
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
import zarr

from activemount.cli.measured import _fit_text, _mount_text, parse_band
from activemount.errors import ActivemountError
from activemount.measured.mount_models import compare_models


@pytest.mark.parametrize("text, band", [(None, None), ("50:200", (50.0, 200.0)),
                                        ("0:1e3", (0.0, 1000.0)), (" 5 : 7.5", (5.0, 7.5))])
def test_band_grammar(text, band):
    assert parse_band(text) == band


@pytest.mark.parametrize("text", ["200:50", "5:5", "-1:5", "50", "50:", ":50", "a:b", "nan:3",
                                  "1:inf", "1:2:3"])
def test_band_refusals_name_the_flag(text):
    with pytest.raises(ActivemountError, match=r"^--band: expected LO:HI \[Hz\] with 0 <= LO < HI"):
        parse_band(text)


@pytest.mark.parametrize("argv, flag", [
    (["identify-mount", "nope.csv", "--plot", "k.gif"], "--plot"),
    (["identify-mount", "nope.csv", "--band", "9:1"], "--band"),
    (["fit", "--measured", "nope.csv", "--vary", "k_m1z", "--plot", "f.jpg"], "--plot"),
    (["fit", "--measured", "nope.csv", "--vary", "k_m1z", "--out", "f.json"], "--out"),
    (["fit", "--measured", "nope.csv", "--vary", "k_m1z", "--band", "1"], "--band"),
])
def test_outputs_and_band_are_checked_before_the_file_is_read(cli, tmp_path, monkeypatch, argv,
                                                              flag):
    """The missing file is never reached: the flags at fault are named first, nothing is
    written."""
    monkeypatch.chdir(tmp_path)
    code, out, err = cli(*argv)
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert err.startswith(f"activemount: error: {flag}") and "nope.csv" not in err
    assert list(tmp_path.iterdir()) == []


def _fit(names, stderr, correlation):
    n = len(names)
    meas = SimpleNamespace(frf=np.zeros((3, 2), complex), channels=[("P1", "W"), ("P4", "W")])
    return SimpleNamespace(measurements=[meas], topology="paper-5dof", names=names, starts=2,
                           iterations=7, residual_rms_rel=0.0123, initial=(5.46e6, 22.0)[:n],
                           values=(5.5e6, 20.0)[:n], stderr=stderr,
                           units=("N/m", "N*s/m")[:n], correlation=correlation)


def test_fit_report_table_and_correlations():
    text = _fit_text(_fit(("k_m1z", "c_m1z"), (1.1e4, math.nan),
                          [[1.0, math.nan], [math.nan, 1.0]]))
    lines = text.splitlines()
    assert lines[0] == ("topology paper-5dof: fit of k_m1z, c_m1z to 6 complex FRF points "
                        "(P1/W, P4/W); 2 start(s), 7 iterations, residual 1.23 % relative RMS")
    assert lines[1].split() == ["parameter", "initial", "fitted", "stderr", "stderr", "%", "unit"]
    assert lines[2].split() == ["k_m1z", "5.46e+06", "5.5e+06", "1.1e+04", "0.2", "N/m"]
    assert lines[3].split() == ["c_m1z", "22", "20", "—", "—", "N*s/m"]  # undeterminable
    assert lines[4].strip() == "correlation"
    assert lines[5].split() == ["k_m1z", "1.000", "—"] and lines[6].split() == ["c_m1z", "—",
                                                                                 "1.000"]
    one = _fit_text(_fit(("k_m1z",), (1.1e4,), [[1.0]])).splitlines()
    assert len(one) == 3 and "correlation" not in one[-1]  # one parameter: no correlations


def test_mount_report_with_and_without_the_mass():
    r = SimpleNamespace(band_hz=(50.0, 200.0), fs=4096.0, mass=0.5, models=[])
    doc = {"file": "rig.csv", "frequencies": 120, "coherence_min": 0.9,
           "direct": {"k": 2.0004e5, "c": 20.02}, "loss_factor_mean": 0.0631,
           "half_power": {"natural_frequency_hz": 100.68, "f1_hz": 97.5, "f2_hz": 103.9,
                          "damping_ratio": 0.0317, "k": 1.9991e5, "c": 20.1}}
    lines = _mount_text(r, doc).splitlines()
    assert lines[0] == ("rig.csv: 120 frequencies in 50-200 Hz at 4096 Hz sampling, moving "
                        "mass 0.5 kg; coherence >= 0.900")
    assert "k = 200040 N/m, c = 20.02 N s/m; mean loss factor 0.0631" in lines[1]
    assert lines[2].startswith("  half-power: f_n = 100.68 Hz (f1 97.5, f2 103.9 Hz)")
    doc["half_power"] = None
    assert _mount_text(r, doc).splitlines()[2] == ("  half-power: needs --mass (the moving "
                                                   "mass) for a resonance")
    f = np.geomspace(50.0, 200.0, 20)
    r.models = compare_models(f, 2e5 * (1 + 0.1j) + 0 * f)
    lines = _mount_text(r, doc).splitlines()
    assert lines[3].endswith("(best AIC first: hysteretic):") and "AIC" in lines[4]
    assert lines[5].lstrip().startswith("hysteretic")


def test_fit_verifies_a_sweep_dataset_and_reads_it_only_with_no_verify(cli, tmp_path):
    """`fit --measured` on a sweep store edited after it was written: one line naming the
    variable and chunk (exit 2); --no-verify fits it, with a warning."""
    p = tmp_path / "s.zarr"
    code, _, err = cli("sweep", "-t", "paper-5dof", "--freq", "20:600:30:log", "--positions",
                           "P1,P4", "--out", str(p), "--table", "none", "--no-progress")
    assert code == 0, err
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = zarr.open_group(str(p), mode="r+", zarr_format=2, use_consolidated=False)
        a = g["response_re_m"][:]
        a[:3] *= 1.5
        g["response_re_m"][:] = a
    argv = ("fit", "-t", "paper-5dof", "--measured", str(p), "--vary", "k_m1z", "--json")
    code, out, err = cli(*argv)
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert "s.zarr: response_re_m, chunk 0 (freq_hz 0:30): checksum mismatch" in err
    code, out, err = cli(*argv, "--no-verify")
    assert code in (0, 3) and out, err
    assert "read without verifying its checksums (--no-verify)" in err
