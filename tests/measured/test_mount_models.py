"""activemount.measured.mount_models: each element model fitted to a k*(omega) curve."""

import numpy as np
import pytest

import activemount as am
from activemount.measured.mount_models import (
    MODELS,
    compare_models,
    comparison_table,
    fit_model,
    model_stiffness,
)

F = np.geomspace(1.0, 500.0, 80)
W = 2 * np.pi * F


@pytest.mark.parametrize(("model", "params"), [
    ("kelvin-voigt", (2.5e5, 180.0)), ("hysteretic", (3e5, 0.12)),
    ("fractional", (2e5, 900.0, 0.35))])
def test_noise_free_data_recovers_its_own_model(model, params):
    """Exact data of a model: that model fits to round-off (its parameters to 1e-7) and
    wins the comparison."""
    ks = model_stiffness(model, params, W)
    fit = fit_model(model, F, ks)
    assert np.allclose(list(fit.params.values()), params, rtol=1e-7)
    assert fit.rms_relative_error < 1e-9
    assert compare_models(F, ks)[0].model == model


def test_fractional_closed_form():
    k, c, a = 2e5, 900.0, 0.35
    got = model_stiffness("fractional", (k, c, a), W)
    ref = k + c * W**a * (np.cos(a * np.pi / 2) + 1j * np.sin(a * np.pi / 2))
    assert np.allclose(got, ref, rtol=1e-14)


def test_noisy_fractional_rubber_picks_fractional_and_covers_the_truth():
    """A fractional rubber curve with 1 % complex noise (seeded): the fractional model has
    the lowest AIC, its parameters lie within 4 standard errors of the truth, and the
    standard errors are of the right size (the noise's, not 0 and not wild)."""
    rng = np.random.default_rng(25)
    truth = {"k": 2e5, "c": 900.0, "alpha": 0.35}
    ks = model_stiffness("fractional", tuple(truth.values()), W)
    ks = ks * (1 + 0.01 * (rng.normal(size=F.size) + 1j * rng.normal(size=F.size)))
    fits = compare_models(F, ks)
    assert [f.model for f in fits][0] == "fractional"
    best = fits[0]
    for name, value in truth.items():
        assert abs(best.params[name] - value) < 4 * best.stderr[name], name
        assert 0 < best.stderr[name] < 0.5 * value  # c and alpha correlate: c to ~20 %
    assert 0.005 < best.rms_relative_error < 0.03
    text = comparison_table(fits)
    assert "fractional" in text.splitlines()[1] and "AIC" in text
    doc = best.to_dict()
    assert doc["n_params"] == 3 and set(doc["params"]) == {n for n, _ in MODELS["fractional"]}


@pytest.mark.parametrize(("kw", "needle"), [
    ({"model": "maxwell"}, "model"),
    ({"kstar": np.ones(3)}, "kstar"),
    ({"weights": -np.ones(F.size)}, "weights"),
])
def test_bad_input(kw, needle):
    args = {"model": "hysteretic", "freq_hz": F, "kstar": np.ones(F.size) * (1 + 0.1j)}
    args.update(kw)
    with pytest.raises(am.ActivemountError, match=needle):
        fit_model(**args)
