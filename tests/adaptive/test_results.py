"""activemount.adaptive.results: AdaptiveResult's JSON (the `nlms` command's) and its convergence."""

import numpy as np
import pytest
from conftest import as_json, cli_json

import activemount as am
from activemount.adaptive import run_adaptive
from activemount.studies.hong2024.adaptive import adaptive_algorithm
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.signals import build_signal


def test_convergence_of_a_silent_run_is_finite():
    """The attenuation of a run whose error sensor is silent at the end is 0 dB, not a math
    domain error (log10 of 0)."""
    m = am.Model("paper-5dof")
    r = am.adaptive.run_adaptive(m, am.timedomain.signals.sine(10.0, 400.0), am.adaptive.NLMS(),
                                 am.timedomain.RunSettings(duration=0.2, window=(0.1, 0.2)))
    r.error_before[:] = 0.0
    r.error[:] = 0.0
    assert r.convergence()["final_attenuation_db"] == 0.0


@pytest.mark.parametrize("signal, algorithm, band", [("sine", "nlms", (350.0, 450.0)),
                                                     ("am", "multi-fxlms", (300.0, 500.0))])
def test_adaptive_to_dict_is_nlms_json(capsys, m5, signal, algorithm, band):
    run = RunSettings(duration=1.05, fs=15000.0, window=(1.0, 1.05))
    sig = build_signal(signal, run, force=10.0, freq_hz=400.0)
    r = run_adaptive(m5, sig, adaptive_algorithm(algorithm), run)
    doc = cli_json(capsys, "nlms", "--signal", signal, "--algorithm", algorithm, "--duration",
                   "1.05", "--window", "1.0:1.05", "--band", f"{band[0]:g}:{band[1]:g}")
    assert as_json(r.to_dict(band)) == doc
    assert "band_rms_before_um" not in doc["positions"]["P3"]  # a quadratic trend
    assert r.change_pct == pytest.approx(np.array([doc["positions"][n]["change_pct"]
                                                   for n in r.outputs]), rel=1e-12)
