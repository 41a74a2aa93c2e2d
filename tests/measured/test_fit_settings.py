"""activemount.measured.fit: FitSettings (how a fit runs) and the narrow ``fit`` entry point."""

import dataclasses
import json

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.measured import FitSettings, Measurement, fit, model_frf, parse_weights

FREQ = np.geomspace(10.0, 1000.0, 60)


@pytest.fixture(scope="module")
def model():
    return am.Model("paper-5dof")


@pytest.fixture(scope="module")
def rig(model):
    """P1/W receptances of the model with k_m1z 15 % off (the kernels' own path: these tests
    are about the settings, not the accuracy, which tests/test_fit.py checks independently)."""
    shell = Measurement(FREQ, np.ones((FREQ.size, 1), complex), ("P1",), ("W",), "rig")
    H, _ = model_frf(model.with_params(k_m1z=5.46e6 * 1.15), shell)
    return Measurement(FREQ, H, ("P1",), ("W",), "rig")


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
