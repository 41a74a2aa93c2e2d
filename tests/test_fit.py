"""activemount.measured.fit: derived sensitivities, dH/dp, and the least-squares identification.

Synthetic measurements come from an independent numpy path (dense M, C, K, B, L and
numpy.linalg.solve per frequency), not from the kernels the fit uses.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.measured import FitSettings, Measurement, fit, model_frf

TOPOLOGIES = ("paper", "paper-5dof", "both-active")
TRUTH = {"k_m1z": 5.46e6 * 1.15, "c_m1z": 22.0 * 0.8, "k_m2z": 5e5 * 0.9, "c_m2z": 140.0 * 1.2}
FREQ = np.geomspace(10.0, 1000.0, 200)


def numpy_frf(model, freq, channels):
    """Receptances by dense numpy solves: the independent reference path."""
    M, C, K, B, L = model.M, model.C, model.K, model.B, model.L
    out = np.empty((freq.size, len(channels)), complex)
    for w, f in enumerate(freq):
        om = 2 * np.pi * f
        X = np.linalg.solve(K - om**2 * M + 1j * om * C, B)
        Y = L @ X
        for j, (o, i) in enumerate(channels):
            out[w, j] = Y[model.outputs.index(o), model.inputs.index(i)]
    return out


def random_params(model, rng):
    """Defaults scaled by U(0.7, 1.3); zero-valued positive parameters get a typical value."""
    p = model.params.array()
    kinds = model.params.kinds
    names = model.params.names
    for i, n in enumerate(names):
        if p[i] == 0:
            same = [abs(v) for v, m in zip(p, names, strict=True) if kinds[m] == kinds[n] and v]
            p[i] = np.median(same) * (0.1 if "coupling" in kinds[n] else 1.0)
    return p * rng.uniform(0.7, 1.3, p.size)


def synthetic(model, truth, channels=(("P1", "W"), ("P4", "W")), noise=0.0, seed=1):
    mt = model.with_params(**truth)
    H = numpy_frf(mt, FREQ, channels)
    if noise:
        rng = np.random.default_rng(seed)
        H = H * (1 + noise * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape))
                 / np.sqrt(2))
    return Measurement(FREQ, H, tuple(o for o, _ in channels), tuple(i for _, i in channels),
                       "synthetic")


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_coefficient_jacobian_matches_finite_differences(topology):
    """dc/dp of the generated kernel against central differences of ``coefficients``.

    h = 1e-6 |p_i|: truncation O(h^2) ~ 1e-12 relative, round-off ~ eps |c| / h ~ 1e-10 of
    the largest coefficient the parameter touches; tolerance 1e-6 of that scale."""
    m = am.Model(topology)
    k = m.kernels
    rng = np.random.default_rng(7)
    for _ in range(3):
        p = random_params(m, rng)
        dc = np.empty((k.NPARAM, k.NCOEF))
        k.coefficient_jacobian(p, dc)
        c0 = np.empty(k.NCOEF)
        k.coefficients(p, c0)
        for i in range(k.NPARAM):
            h = 1e-6 * abs(p[i])
            cp, cm = np.empty(k.NCOEF), np.empty(k.NCOEF)
            pp, pm = p.copy(), p.copy()
            pp[i] += h
            pm[i] -= h
            k.coefficients(pp, cp)
            k.coefficients(pm, cm)
            fd = (cp - cm) / (2 * h)
            touched = (dc[i] != 0) | (fd != 0)
            if not touched.any():
                continue
            scale = max(np.abs(dc[i]).max(), np.abs(c0[touched]).max() / abs(p[i]))
            assert np.max(np.abs(fd - dc[i])) <= 1e-6 * scale, k.PARAM_NAMES[i]


@pytest.mark.parametrize("topology", ("paper-5dof", "both-active"))
def test_frf_and_jacobian_match_numpy_and_finite_differences(topology):
    """H equals the numpy solve to 1e-12; dH/dp = -Z^-1 dZ/dp Z^-1 B u (+ dB, dL terms)
    equals central differences of H to 1e-5 of each parameter's largest |dH/dp| (h = 1e-6
    |p|: truncation ~1e-12 times the curvature, which near a lightly damped resonance
    reaches ~1e-7; measured worst 1e-6)."""
    m = am.Model(topology)
    rng = np.random.default_rng(3)
    p = random_params(m, rng)
    m = m.with_params(m.params.replace(dict(zip(m.params.names, p, strict=True))))
    chans = (("P1", "W"), ("P4", m.actuators[0]), ("P5_vert", "W"))
    freq = np.geomspace(5.0, 1500.0, 60)
    meas = Measurement(freq, np.ones((freq.size, 3), complex), *zip(*chans, strict=True))
    names = m.params.names
    H, J = model_frf(m, meas, names)
    ref = numpy_frf(m, freq, chans)
    assert np.max(np.abs(H - ref)) <= 1e-12 * np.max(np.abs(ref))
    for i, n in enumerate(names):
        h = 1e-6 * abs(p[i])
        pp, pm = p.copy(), p.copy()
        pp[i] += h
        pm[i] -= h
        fd = (model_frf(m, meas, (), pp)[0] - model_frf(m, meas, (), pm)[0]) / (2 * h)
        scale = np.abs(J[..., i]).max()
        if scale == 0:
            assert np.abs(fd).max() <= 1e-12 * np.abs(ref).max() / abs(p[i]), n
            continue
        assert np.max(np.abs(fd - J[..., i])) <= 1e-5 * scale, n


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
