"""activemount.adaptive.results: AdaptiveResult's JSON (the `nlms` command's) and its convergence."""

import numpy as np
import pytest
from conftest import as_json, cli_json

import activemount as am
import activemount.cli
from activemount.adaptive import run_adaptive
from activemount.adaptive.results import default_bands, spectra_range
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


# --- defaults from the run: the band around the reference, the noise floor ------------------
@pytest.fixture(scope="module")
def p3d_100hz(p3d):
    """powertrain-3d, fxlms (preconditioned: two taps of a 100 Hz tone at 15 kHz have a slow
    mode of 1.7 s) at 100 Hz, the first actuator, a subframe-side sensor, 1 s."""
    run = RunSettings(error_sensor="em1_subframe_z", duration=1.05, window=(1.0, 1.05))
    return run_adaptive(p3d, am.timedomain.signals.sine(10.0, 100.0),
                        am.adaptive.FxLMS(update="preconditioned"), run)


def test_band_defaults_to_the_reference_frequencies(p3d_100hz):
    """No paper band: 100 Hz +- 12.5 % (87.5-112.5 Hz); several references, the union of their
    intervals (overlaps merged); the spectra's range holds every reference line."""
    r = p3d_100hz
    doc = r.to_dict()
    assert doc["settings"]["bands_hz"] == [[87.5, 112.5]]
    assert doc["settings"]["band_hz"] == [87.5, 112.5]
    assert r.bands == default_bands((100.0,)) == ((87.5, 112.5),)
    assert default_bands((380.0, 400.0, 420.0)) == ((332.5, 472.5),)
    assert default_bands((100.0, 300.0)) == ((87.5, 112.5), (262.5, 337.5))
    lo, hi = spectra_range(r.bands, (100.0,))
    assert lo < 87.5 and hi > 112.5 and lo <= 75.0 and hi >= 125.0
    # the band RMS over the default band is the one over its interval given explicitly
    np.testing.assert_array_equal(r.band_rms()[0], r.band_rms((87.5, 112.5))[0])
    first = r.outputs.index(r.sensors[0])
    assert doc["positions"][r.sensors[0]]["band_at_noise_floor"] is False
    assert doc["positions"][r.sensors[0]]["band_change_pct"] == pytest.approx(
        100 * (r.band_rms()[1][first] / r.band_rms()[0][first] - 1))


def test_a_band_with_nothing_in_it_is_at_the_noise_floor(capsys, p3d_100hz):
    """The paper's 350-450 Hz band on a 100 Hz run holds only window leakage (~1e-11 um): its
    change is not reported (no +66496 %), and the text says why."""
    r = p3d_100hz
    doc = r.to_dict((350.0, 450.0))
    floor = r.band_floor()
    for j, n in enumerate(r.outputs):
        e = doc["positions"][n]
        if "band_rms_before_um" not in e:
            continue
        assert e["band_at_noise_floor"] == bool(r.band_rms((350.0, 450.0))[0][j] < floor[j])
        if e["band_at_noise_floor"]:
            assert e["band_change_pct"] is None and e["band_change_db"] is None
    assert doc["positions"][r.sensors[0]]["band_at_noise_floor"] is True
    code = am.cli.main(["nlms", "-t", "powertrain-3d", "--freq", "100", "--algorithm", "fxlms",
                        "--error-sensor", "em1_subframe_z", "--update", "preconditioned",
                        "--duration", "1.05", "--window", "1.0:1.05", "--band", "350:450"])
    out = capsys.readouterr().out
    assert code == 0 and "noise floor" in out and "+66496" not in out
    assert "band RMS 350-450 Hz over the last 1 s\n" in out


def test_the_cli_band_and_frequency_come_from_the_run(capsys):
    """nlms at --freq 100 prints the band 87.5-112.5 Hz; without --freq a topology the study
    registers no frequency for asks for it (exit 2, one line, no traceback)."""
    code = am.cli.main(["nlms", "-t", "powertrain-3d", "--freq", "100", "--algorithm", "fxlms",
                        "--error-sensor", "em1_subframe_z", "--update", "preconditioned",
                        "--duration", "1.05", "--window", "1.0:1.05"])
    out = capsys.readouterr().out
    assert code == 0 and "band RMS 87.5-112.5 Hz over the last 1 s (each reference +-12.5 %)" in out
    code = am.cli.main(["nlms", "-t", "powertrain-3d", "--algorithm", "fxlms"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert err.startswith("activemount: error: --freq: powertrain-3d declares no frequency "
                          "for F_unb; give --freq"), err
