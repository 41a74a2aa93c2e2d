"""activemount.measured.fit: the least-squares identification, FitSettings (how a fit runs) and
the narrow ``fit`` entry point, and `activemount fit`.

Synthetic measurements come from an independent numpy path (dense M, C, K, B, L and
numpy.linalg.solve per frequency), not from the kernels the fit uses."""

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import load_cell_model

import activemount as am
from activemount.errors import ActivemountError
from activemount.measured import (
    FitSettings,
    Measurement,
    fit,
    load_measurement,
    model_frf,
    parse_weights,
)
from activemount.model.frf import frequency_response_function

from .conftest import numpy_frf

TRUTH = {"k_m1z": 5.46e6 * 1.15, "c_m1z": 22.0 * 0.8, "k_m2z": 5e5 * 0.9, "c_m2z": 140.0 * 1.2}
FREQ = np.geomspace(10.0, 1000.0, 200)


def synthetic(model, truth, channels=(("P1", "W"), ("P4", "W")), noise=0.0, seed=1):
    mt = model.with_params(**truth)
    H = numpy_frf(mt, FREQ, channels)
    if noise:
        rng = np.random.default_rng(seed)
        H = H * (1 + noise * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape))
                 / np.sqrt(2))
    return Measurement(FREQ, H, tuple(o for o, _ in channels), tuple(i for _, i in channels),
                       "synthetic")


def test_fit_recovers_parameters_from_noisy_data():
    """0.5 % complex noise: each parameter within 2 %, the truth within 3 standard errors."""
    m = am.Model("paper-5dof")
    meas = synthetic(m, TRUTH, noise=0.005)
    r = fit(m, meas, list(TRUTH))
    assert 0.003 < r.residual_rms_rel < 0.008
    for n, v, s in zip(r.names, r.values, r.stderr, strict=True):
        assert abs(v / TRUTH[n] - 1) < 0.02, n
        assert abs(v - TRUTH[n]) < 3 * s, (n, v, TRUTH[n], s)
        assert s < 0.05 * v


def test_fit_noise_free_to_1e6():
    m = am.Model("paper-5dof")
    r = fit(m, synthetic(m, TRUTH), list(TRUTH))
    for n, v in zip(r.names, r.values, strict=True):
        assert abs(v / TRUTH[n] - 1) < 1e-6, n
    assert r.residual_rms_rel < 1e-8


def test_fit_secondary_path_channel_and_multi_measurement():
    """An actuator FRF (measured secondary path) and an excitation FRF fitted together."""
    m = am.Model("paper-5dof")
    truth = {"k_m3z": 6.1e5 * 1.1, "c_m3z": 64.0 * 0.9}
    a = synthetic(m, truth, (("P4", "f_ac1"),), noise=0.0)
    b = synthetic(m, truth, (("P1", "W"),), noise=0.0)
    r = fit(m, [a, b], list(truth), FitSettings(starts=1))
    for n, v in zip(r.names, r.values, strict=True):
        assert abs(v / truth[n] - 1) < 1e-6


def test_to_dict_is_the_issue_schema():
    m = am.Model("paper-5dof")
    r = fit(m, synthetic(m, TRUTH, noise=0.005), ["k_m1z", "c_m1z"], FitSettings(starts=1))
    d = r.to_dict()
    assert list(d) == ["topology", "parameters", "correlation", "residual_rms_rel", "iterations"]
    assert list(d["parameters"]["k_m1z"]) == ["value", "stderr", "initial"]
    assert d["parameters"]["k_m1z"]["initial"] == 5.46e6
    assert d["correlation"]["k_m1z"]["k_m1z"] == 1.0
    # a Kelvin-Voigt element's k and c act in quadrature: uncorrelated in this metric
    assert abs(d["correlation"]["k_m1z"]["c_m1z"]) < 1e-6
    assert isinstance(d["iterations"], int) and d["iterations"] > 0
    json.dumps(d)


def test_write_params_is_a_params_file(tmp_path):
    m = am.Model("paper-5dof")
    r = fit(m, synthetic(m, TRUTH), list(TRUTH), FitSettings(starts=1))
    path = r.write_params(tmp_path / "fitted.toml")
    p = m.params.with_file(path)
    for n in m.params.names:
        want = dict(zip(r.names, r.values, strict=True)).get(n, m.params[n])
        assert p[n] == want
    out = subprocess.run([sys.executable, "-m", "activemount", "response", "-t", "paper-5dof",
                          "--params", str(path), "--json"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert not list(tmp_path.glob(".*tmp")) and not list(tmp_path.glob(".activemount-tmp-*"))


def test_identifiability_warnings():
    m = am.Model("paper-5dof")
    meas = synthetic(m, {}, (("P1", "W"),), noise=0.005)
    with pytest.warns(RuntimeWarning, match="rank-deficient"):
        r = fit(m, meas, ["l_s2", "l_s3"], FitSettings(starts=1))
    assert all(math.isnan(s) for s in r.stderr)
    assert r.to_dict()["parameters"]["l_s2"]["stderr"] is None
    with pytest.warns(RuntimeWarning, match="k_m2z and k_m2x are correlated"):
        fit(m, meas, ["k_m2z", "k_m2x"], FitSettings(starts=1))


def test_parameter_without_influence_is_an_error():
    m = am.Model("paper-5dof")
    meas = synthetic(m, {}, noise=0.0)
    with pytest.raises(ActivemountError, match="k_m3x: does not influence"):
        fit(m, meas, ["k_m1z", "k_m3x"], FitSettings(bounds={"k_m3x": (0.0, 1e6)}))
    with pytest.raises(ActivemountError, match="start value is 0"):
        fit(m, meas, ["k_m3x"])


def test_bounds_and_robust_loss():
    m = am.Model("paper-5dof")
    meas = synthetic(m, TRUTH, noise=0.005)
    # an outlier at one frequency: the robust loss keeps the fit within 2 %
    meas.frf[50] *= 3.0
    r = fit(m, meas, list(TRUTH), FitSettings(loss="soft_l1", loss_scale=0.02, starts=1))
    for n, v in zip(r.names, r.values, strict=True):
        assert abs(v / TRUTH[n] - 1) < 0.02, n
    r = fit(m, meas, ["k_m1z"], FitSettings(bounds={"k_m1z": (1e6, 5.5e6)}, starts=1))
    assert r.values[0] <= 5.5e6 * (1 + 1e-12)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "activemount", *args], capture_output=True,
                          text=True)


def test_cli_fit_json_plot_and_params(tmp_path):
    m = am.Model("paper-5dof")
    csv = synthetic(m, TRUTH, noise=0.005).to_csv(tmp_path / "rig.csv")
    out = _cli("fit", "--measured", str(csv), "--vary", ",".join(TRUTH), "--json",
               "--out", str(tmp_path / "fit.toml"), "--plot", str(tmp_path / "fit.png"))
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    for n in TRUTH:
        assert abs(d["parameters"][n]["value"] / TRUTH[n] - 1) < 0.02
    assert (tmp_path / "fit.png").stat().st_size > 1000
    assert "k_m1z = " in (tmp_path / "fit.toml").read_text()


@pytest.mark.parametrize("args, needle", [
    (["--vary", "k_m1z,nope"], "--vary: unknown parameter"),
    (["--vary", "k_m1z", "--bounds", "k_m1z=5:1"], "--bounds: 'k_m1z' need LO < HI"),
    (["--vary", "k_m1z", "--bounds", "c_m1z=1:2"], "--bounds: 'c_m1z' not in --vary"),
    (["--vary", "k_m1z", "--weights", "bogus"], "--weights"),
    (["--vary", "k_m1z", "--out", "x.txt"], "--out"),
    (["--vary", "k_m1z,k_m3x", "--bounds", "k_m3x=0:1e6"], "does not influence"),
])
def test_cli_fit_errors(tmp_path, args, needle):
    m = am.Model("paper-5dof")
    csv = synthetic(m, {}, noise=0.0).to_csv(tmp_path / "rig.csv")
    out = _cli("fit", "--measured", str(csv), *args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], out.stderr
    assert not (tmp_path / "x.txt").exists()


SETTINGS_FREQ = np.geomspace(10.0, 1000.0, 60)


@pytest.fixture(scope="module")
def rig(model):
    """P1/W receptances of the model with k_m1z 15 % off (the kernels' own path: these tests
    are about the settings, not the accuracy, which the tests above check independently)."""
    shell = Measurement(SETTINGS_FREQ, np.ones((SETTINGS_FREQ.size, 1), complex), ("P1",), ("W",), "rig")
    H, _ = model_frf(model.with_params(k_m1z=5.46e6 * 1.15), shell)
    return Measurement(SETTINGS_FREQ, H, ("P1",), ("W",), "rig")


def test_defaults_are_those_of_the_old_keywords():
    s = FitSettings()
    assert (s.bounds, s.weights, s.loss, s.loss_scale, s.starts, s.seed, s.band, s.max_nfev,
            s.tol) == ({}, None, "linear", 0.02, 3, 0, None, 200, 1e-10)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.starts = 5


@pytest.mark.parametrize("kw, needle", [
    ({"loss": "squared"}, "loss: 'squared' is not one of linear, soft_l1"),
    ({"loss_scale": 1e160}, "loss_scale: must be in [1e-12, 1e+06]"),
    ({"starts": 0}, "starts: must be an integer"),
    ({"starts": 2.5}, "starts: must be an integer"),
    ({"seed": -1}, "seed: must be an integer >= 0"),
    ({"band": (500.0, 100.0)}, "band: need 0 <= LO < HI [Hz], got 500:100"),
    ({"band": 400.0}, "band: expected (LO, HI) [Hz]"),
    ({"weights": "bogus"}, "weights: 'bogus' is not one of relative, uniform, coherence"),
    ({"weights": "relative,P1=-1"}, "weights: 'P1=-1': the factor must be a number >= 0"),
    ({"max_nfev": 0}, "max_nfev: must be an integer >= 1"),
    ({"tol": 0.0}, "tol: must be finite and > 0"),
])
def test_settings_are_checked_on_construction(kw, needle):
    with pytest.raises(ActivemountError) as exc:
        FitSettings(**kw)
    assert needle in str(exc.value) and len(str(exc.value).splitlines()) == 1


def test_settings_normalise_numbers_and_copy_bounds():
    bounds = {"k_m1z": (1e6, 1e7)}
    s = FitSettings(bounds=bounds, starts=2.0, band=(10, 500))
    bounds["c_m1z"] = (1.0, 2.0)
    assert s.bounds == {"k_m1z": (1e6, 1e7)}
    assert s.starts == 2 and isinstance(s.starts, int)
    assert s.band == (10.0, 500.0) and all(isinstance(x, float) for x in s.band)


def test_parse_weights():
    assert parse_weights(None) == ("relative", {})
    assert parse_weights("coherence, P1=2, P4=0.5") == ("coherence", {"P1": 2.0, "P4": 0.5})


def test_fit_takes_a_settings_object(model, rig):
    with pytest.raises(ActivemountError, match="settings: must be a FitSettings, got dict"):
        fit(model, rig, ["k_m1z"], {"starts": 1})
    r = fit(model, rig, ["k_m1z"], FitSettings(starts=1))
    assert r.starts == 1 and abs(r.values[0] / (5.46e6 * 1.15) - 1) < 1e-6


def test_band_is_applied_to_every_measurement(model, rig):
    """``band`` fits what ``Measurement.band`` keeps, and the result holds the banded data."""
    r = fit(model, rig, ["k_m1z"], FitSettings(starts=1, band=(50.0, 400.0)))
    ref = fit(model, rig.band(50.0, 400.0), ["k_m1z"], FitSettings(starts=1))
    m = r.measurements[0]
    assert m.freq_hz.min() >= 50.0 and m.freq_hz.max() <= 400.0
    assert np.array_equal(m.freq_hz, ref.measurements[0].freq_hz)
    assert r.to_dict() == ref.to_dict()
    with pytest.raises(ActivemountError, match="rig: no frequency within the band 2000-3000 Hz"):
        fit(model, rig, ["k_m1z"], FitSettings(band=(2000.0, 3000.0)))


def test_fitted_is_the_fitted_model_on_each_measurement(model, rig):
    r = fit(model, [rig, rig.band(100.0, 200.0)], ["k_m1z"], FitSettings(starts=1))
    got = r.fitted()
    assert [g.shape for g in got] == [m.frf.shape for m in r.measurements]
    assert np.allclose(got[0], rig.frf, rtol=1e-6)


def test_cli_fit_band_and_settings_match_the_api(cli, tmp_path, model, rig):
    csv = rig.to_csv(tmp_path / "rig.csv")
    code, out, err = cli("fit", "--measured", csv, "--vary", "k_m1z", "--band", "50:400",
                         "--starts", "2", "--seed", "3", "--loss", "soft_l1", "--json")
    assert code == 0, err
    r = fit(model, rig, ["k_m1z"], FitSettings(starts=2, seed=3, loss="soft_l1",
                                               band=(50.0, 400.0)))
    assert json.loads(out) == json.loads(json.dumps(r.to_dict()))
    code, out, err = cli("fit", "--measured", csv, "--vary", "k_m1z", "--band", "400:50")
    assert code == 2 and "--band: expected LO:HI [Hz] with 0 <= LO < HI, got '400:50'" in err


def test_cli_fit_text_report(cli, tmp_path, rig):
    csv = rig.to_csv(tmp_path / "rig.csv")
    code, out, err = cli("fit", "--measured", csv, "--vary", "k_m1z,c_m1z", "--starts", "1",
                         "--out", tmp_path / "fit.toml")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("topology paper-5dof: fit of k_m1z, c_m1z to 60 complex FRF "
                               "points (P1/W); 1 start(s), ")
    assert lines[1].split() == ["parameter", "initial", "fitted", "stderr", "stderr", "%", "unit"]
    assert lines[2].split()[0] == "k_m1z" and lines[3].split()[0] == "c_m1z"
    assert lines[4] == "  correlation" and lines[-1] == f"wrote parameters to {tmp_path / 'fit.toml'}"


def test_a_parameter_at_a_bound_or_a_large_residual_is_suspect(recwarn):
    """The issue's cases: a parameter pinned at its implicit bound (initial 1, fitted 0.01,
    residual 148 %) or at `--bounds` (residual 104 %) came back with exit 0, no warning."""
    m = am.Model("paper-5dof")
    # a damping 1000x below the default p0/100: the fit matches the data (residual 0.02 %)
    # and ends at the bound, which only the bound check reports
    r = fit(m, synthetic(m, {"c_m1z": 22e-4}), ["c_m1z"], FitSettings(starts=1))
    assert abs(r.values[0] / 0.22 - 1) < 1e-6 and r.residual_rms_rel < 0.01
    assert r.suspect == ["fit: c_m1z ended at its lower bound 0.22 N*s/m (the default bound "
                         "p0/100..100 p0): the data want a value outside the bounds, or the "
                         "model cannot match them; not an estimate — widen `bounds` "
                         "c_m1z=LO:HI or check the data"]
    assert any("c_m1z ended at its lower bound" in str(w.message) for w in recwarn)
    r = fit(m, synthetic(m, {"c_m1z": 17.6}), ["c_m1z"],
            FitSettings(bounds={"c_m1z": (30.0, 100.0)}, starts=1))
    assert r.suspect and "ended at its lower bound 30 N*s/m (`bounds`)" in r.suspect[0]
    # the upper default bound, and a residual above 20 % on top
    r = fit(m, synthetic(m, {"c_m1z": 22e3}), ["c_m1z"], FitSettings(starts=1))
    assert "c_m1z ended at its upper bound 2200 N*s/m" in r.suspect[0]
    assert "the residual 41.5 % relative RMS exceeds 20 %" in r.suspect[1], r.suspect
    # inside its bounds, but the model cannot match (the mass is wrong): the residual says so
    r = fit(m, synthetic(m, {"m_1": 1.721 * 3}), ["c_m1z"],
            FitSettings(bounds={"c_m1z": (1.0, 1e5)}, starts=1))
    assert r.residual_rms_rel > 0.2 and len(r.suspect) == 1, r.suspect
    assert "exceeds 20 % (FitSettings.residual_warn)" in r.suspect[0]
    assert fit(m, synthetic(m, TRUTH, noise=0.005), list(TRUTH)).suspect == []  # a good fit


def test_cli_fit_exits_3_when_suspect(tmp_path):
    m = am.Model("paper-5dof")
    csv = synthetic(m, {"c_m1z": 17.6}).to_csv(tmp_path / "rig.csv")
    out = _cli("fit", "-t", "paper-5dof", "--measured", str(csv), "--vary", "c_m1z",
               "--bounds", "c_m1z=30:100", "--json")
    assert out.returncode == 3, out.stderr
    assert json.loads(out.stdout)["parameters"]["c_m1z"]["value"] == pytest.approx(30.0)
    assert ("activemount: warning: fit: c_m1z ended at its lower bound 30 N*s/m (--bounds)"
            in out.stderr), out.stderr
    assert "widen --bounds c_m1z=LO:HI" in out.stderr
    out = _cli("fit", "-t", "paper-5dof", "--measured", str(csv), "--vary", "c_m1z", "--json")
    assert out.returncode == 0 and "warning" not in out.stderr, out.stderr


def test_fit_plot_on_a_topology_file(tmp_path, monkeypatch):
    """`fit --plot` on a user's file (it failed "unknown topology 'tr4cyl'" after the fit);
    FitResult.plot() loads the file again by its path, from any working directory."""
    from conftest import TR4CYL

    m = am.Model(TR4CYL)
    truth = {"k_mu": m.params["k_mu"] * 1.1, "c_mu": m.params["c_mu"] * 0.9}
    f = np.geomspace(3.0, 150.0, 60)
    H = numpy_frf(m.with_params(**truth), f, (("m1_c_z", "F_2nd"), ("b1_z", "F_2nd")))
    csv = Measurement(f, H, ("m1_c_z", "b1_z"), ("F_2nd", "F_2nd"), "synthetic").to_csv(
        tmp_path / "rig.csv")
    png, toml = tmp_path / "fit.png", tmp_path / "fit.toml"
    out = _cli("fit", "-t", TR4CYL, "--measured", str(csv), "--vary", "k_mu,c_mu",
               "--plot", str(png), "--out", str(toml))
    assert out.returncode == 0, out.stderr
    assert f"wrote plot to {png}" in out.stdout and png.stat().st_size > 1000
    assert "k_mu = " in toml.read_text()
    meas = Measurement(f, H, ("m1_c_z", "b1_z"), ("F_2nd", "F_2nd"), "synthetic")
    r = fit(m, [meas], ["k_mu", "c_mu"])
    assert r.source == TR4CYL and abs(r.params["k_mu"] / truth["k_mu"] - 1) < 1e-6
    monkeypatch.chdir(tmp_path)  # the path is absolute: the views do not depend on the cwd
    pr = r.plot()
    assert len(pr.axes.ravel()) == 2
    import matplotlib.pyplot as plt

    plt.close(pr.figure)


def test_fit_results_stand_when_the_figure_fails(cli, tmp_path, monkeypatch):
    """The table is printed and --out written before the figure; a figure that cannot be
    drawn costs only itself: one line, exit 2."""
    from activemount.measured.fit import FitResult

    m = am.Model("paper-5dof")
    csv = synthetic(m, TRUTH).to_csv(tmp_path / "rig.csv")

    def broken(self, **kw):
        raise RuntimeError("no display\nsecond line")

    monkeypatch.setattr(FitResult, "plot", broken)
    toml = tmp_path / "fit.toml"
    code, out, err = cli("fit", "--measured", str(csv), "--vary", ",".join(TRUTH), "--out",
                         str(toml), "--plot", str(tmp_path / "fit.png"))
    assert code == 2
    assert "k_m1z" in out and f"wrote parameters to {toml}" in out and toml.is_file()
    assert err.strip().splitlines() == ["activemount: error: --plot: no figure written "
                                        "(RuntimeError: no display)"]
    assert not (tmp_path / "fit.png").exists()


@pytest.mark.filterwarnings("ignore:freq_hz. the phase of:UserWarning")  # a coarse grid
@pytest.mark.parametrize("suffix", [".nc", ".csv"])
def test_fit_a_measured_transmitted_force_frf(tmp_path, suffix):
    """A measured FRF whose outputs are transmitted forces (load cells, N/N: written by
    ``FRF.save`` at known parameters of the load-cell file) is read with its unit, checked
    against the outputs' kinds, and fitted from perturbed starts: the stiffness and the
    damping come back to 1e-6 (noise-free data; the model FRF includes the forces' rate
    parts, whose gradient is exact); a displacement output named on N/N data is refused."""
    truth = load_cell_model(7)
    path = tmp_path / f"force{suffix}"
    frequency_response_function(truth, "F_eng", ["lc_front", "lc_total"],
                                np.linspace(4, 80, 40)).save(path)
    start = truth.with_params(k_r=truth.params["k_r"] * 1.3, c_f=truth.params["c_f"] * 0.7)
    m = load_measurement(path, start)
    assert m.unit == "N/N"
    r = fit(start, m, ["k_r", "c_f"])
    np.testing.assert_allclose(r.values, [truth.params["k_r"], truth.params["c_f"]],
                               rtol=1e-6)
    H, J = model_frf(start, m, ["k_r", "c_f"])
    assert np.abs(H - m.frf).max() > 1e-3 * np.abs(m.frf).max()  # the start is off
    wrong = dataclasses.replace(m, outputs=("lc_front", "sub_z"))
    with pytest.raises(ActivemountError, match=r"holds N/N, but sub_z per unit F_eng is in "
                                               r"m/N \(displacement\)"):
        wrong.validate(start)


def test_model_frf_of_forces_matches_finite_differences():
    """dH/dp of load-cell and acceleration channels (rate parts included) against five-point
    differences of H, to 1e-6 relative (h = 1e-3 of the value, truncation O(h^4))."""
    model = load_cell_model(8)
    meas = Measurement(np.linspace(5, 70, 6), np.ones((6, 3), complex),
                       ("lc_rear", "lc_total", "eng_az"), ("F_eng", "f_act", "F_eng"))
    names = ["k_r", "c_r", "m_e", "a"]
    H, J = model_frf(model, meas, names)
    fr = model.frequency_response(freq=meas.freq_hz, force=0.0, controls={"F_eng": 1.0})
    np.testing.assert_allclose(H[:, 0], fr["lc_rear"], rtol=1e-10)
    p0 = model.params.array()
    for j, n in enumerate(names):
        i = model.kernels.PARAM_NAMES.index(n)
        h = 1e-3 * abs(p0[i])

        def f(x, i=i):
            p = p0.copy()
            p[i] = x
            return model_frf(model, meas, (), p)[0]

        fd = (-f(p0[i] + 2 * h) + 8 * f(p0[i] + h) - 8 * f(p0[i] - h) + f(p0[i] - 2 * h)) \
            / (12 * h)
        np.testing.assert_allclose(J[..., j], fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())
