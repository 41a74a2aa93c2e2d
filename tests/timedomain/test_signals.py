"""activemount.timedomain.signals: the paper's excitations (Eq. 40, 41, 45), their phase, the
signals a run names (build_signal), noise sized before it is drawn."""

import math
import warnings

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.signals import build_signal


def test_noise_is_sized_before_it_is_drawn():
    with pytest.raises(ActivemountError, match="^fs/duration: "):
        am.timedomain.signals.noise(10.0, 1e144, 1e8)


def test_signals_match_paper_equations():
    t = np.linspace(0, 0.1, 1001)
    assert np.allclose(signals.am(carrier_hz=400.0)(t), 5 * np.sin(2 * np.pi * 400 * t)
                       * (1 + np.cos(2 * np.pi * 20 * t)))
    assert np.allclose(signals.fm(carrier_hz=400.0)(t), 10 * np.cos(2 * np.pi * 400 * t
                                                    + np.sin(2 * np.pi * 20 * t)))
    n1, n2 = signals.noise(seed=3), signals.noise(seed=3)
    assert np.array_equal(n1.values, n2.values)
    assert np.sqrt(np.mean(n1.values**2)) == pytest.approx(10.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert signals.sine(10.0, 400.0).max_freq_hz == 400.0


# --- the excitations a run names ----------------------------------------------------------
def test_build_signal_names_and_defaults():
    s = RunSettings(duration=0.1, window=(0.05, 0.1), seed=2)
    sine = build_signal("sine", s, force=3.0, freq_hz=250.0, phase="sine")
    assert isinstance(sine, signals.Sine) and sine.name == "sine"
    assert sine.amplitude == 3.0 and sine.phase == pytest.approx(-math.pi / 2)
    am_ = build_signal("am", s, freq_hz=400.0)
    assert am_.amplitude == 5.0 and am_.carrier_hz == 400.0  # Eq. 41: 5 N, peak 10 N
    noise = build_signal("noise", s, force=2.0)
    assert noise.name == "noise" and noise.values.size >= 0.1 * 15000
    np.testing.assert_array_equal(noise.values, signals.noise(2.0, 0.1, 15000.0, 2).values)
    with pytest.raises(ActivemountError, match="^signal_spec: 'square' is not one of"):
        build_signal("square", s)
    with pytest.raises(ActivemountError, match="^phase: applies to sine, am and fm"):
        build_signal("noise", s, phase="sine")


def test_build_signal_from_a_file_is_named_by_its_path(tmp_path):
    f = tmp_path / "w.csv"
    np.savetxt(f, 10 * np.cos(2 * np.pi * 400 * np.arange(1600) / 15000.0))
    s = RunSettings(duration=0.1, window=(0.05, 0.1))
    sig = build_signal(str(f), s)
    assert sig.name == str(f) and sig.tones_hz is None
    with pytest.raises(ActivemountError, match="^signal_spec: w.csv covers .* shorter than "
                                               "`duration` 0.2 s"):
        build_signal(str(f), RunSettings(duration=0.2, window=(0.1, 0.2)))


def test_tonal_signals_know_their_tones():
    assert signals.sine(1.0, 250.0).tones_hz == (250.0,)
    assert signals.sine(1.0, 250.0).carrier_hz == 250.0
    assert signals.am(carrier_hz=400.0).tones_hz == (380.0, 400.0, 420.0)  # the paper's references
    assert signals.fm(carrier_hz=300.0, mod_hz=30.0).tones_hz == (270.0, 300.0, 330.0)
    assert signals.am(carrier_hz=10.0, mod_hz=20.0).tones_hz == (10.0, 30.0)  # only f > 0
    assert signals.noise(duration=0.01).tones_hz is None


def test_a_tonal_signal_has_no_default_frequency():
    """The frequency is the run's (no paper 400 Hz): every tonal signal refuses to guess."""
    for make, name in ((signals.sine, "freq_hz"), (signals.am, "carrier_hz"),
                       (signals.fm, "carrier_hz")):
        with pytest.raises(ActivemountError, match=f"^{name}: give the frequency"):
            make()
    with pytest.raises(ActivemountError, match="^freq_hz: give the frequency"):
        build_signal("sine", RunSettings(duration=0.2, window=(0.1, 0.2)))
    assert build_signal("sine", freq_hz=100.0).freq_hz == 100.0
