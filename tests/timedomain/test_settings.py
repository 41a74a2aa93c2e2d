"""activemount.timedomain.settings: RunSettings, validated on construction, shared by every
time-domain run."""

import math
import warnings

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.timedomain.settings import RunSettings, check_snr, measurement_noise


def test_defaults_are_the_papers_run():
    s = RunSettings()
    assert (s.duration, s.fs, s.window, s.switch_on, s.snr_db, s.seed) == (
        4.05, 15000.0, (4.0, 4.05), 0.0, None, 0)
    assert s.error_sensor is None and s.actuator is None
    with pytest.raises(AttributeError):
        s.fs = 1.0


@pytest.mark.parametrize("kw,needle", [
    ({"fs": 0.0}, "^fs: must be finite and > 0 Hz"),
    ({"fs": "fast"}, "^fs:"),
    ({"duration": -1.0}, "^duration: must be finite and > 0 s"),
    ({"window": (0.2, 0.1), "duration": 0.3}, "^window: need 0 <= start < stop"),
    ({"window": 4.0}, r"^window: expected \(start, stop\)"),
    ({"duration": 0.2, "window": (0.1, 0.3)},
     r"^duration: 0.2 s is shorter than the RMS window end \(0.3 s\); make `duration` at "
     r"least 0.3 s"),
    ({"window": (4.0001, 4.0002), "fs": 1000.0}, "^window: .* holds no sample at 1000 Hz"),
    ({"switch_on": 4.05}, r"^switch_on: must be in \[0, duration\)"),
    ({"switch_on": -0.1}, r"^switch_on: must be in \[0, duration\)"),
    ({"switch_on": math.nan}, "^switch_on: must be finite"),
    ({"snr_db": -200.0}, "^snr_db: must be >= -100 dB"),
    ({"snr_db": math.inf}, "^snr_db: must be finite"),
    ({"seed": -1}, "^seed: must be an integer >= 0"),
    ({"seed": 1.5}, "^seed: must be an integer"),
])
def test_each_field_is_checked_and_named(kw, needle):
    with pytest.raises(ActivemountError, match=needle) as exc:
        RunSettings(**kw)
    assert "\n" not in str(exc.value)


def test_values_are_normalised():
    s = RunSettings(duration=1, fs=8000, window=[0.5, 1], switch_on=0, snr_db=20, seed=np.int64(3))
    assert s.window == (0.5, 1.0) and isinstance(s.window[0], float)
    assert s.duration == 1.0 and s.fs == 8000.0 and s.snr_db == 20.0 and s.seed == 3
    # the window may end half a sample after the run
    assert RunSettings(duration=1.0, window=(0.9, 1.00003)).window == (0.9, 1.00003)


def test_channels_resolve_on_the_model(m5):
    s = RunSettings()
    assert s.sensors(m5) == ("P1",) and s.actuators(m5) == ("f_ac1",)
    both = am.Model("both-active")
    s = RunSettings("P1,P4", ("f_ac1", "f_ac2"))
    assert s.sensors(both) == ("P1", "P4") and s.actuators(both) == ("f_ac1", "f_ac2")
    with pytest.raises(ActivemountError, match="^error_sensor: .*quadratic"):
        RunSettings(error_sensor="P3").sensors(m5)
    with pytest.raises(ActivemountError, match="^actuator: 'f_ac9' is not an actuator"):
        RunSettings(actuator="f_ac9").actuators(m5)


def test_switch_on_step_and_steps():
    s = RunSettings(duration=1.0, fs=1000.0, window=(0.5, 1.0), switch_on=0.0105)
    assert s.switch_on_step() == 11 and s.steps() == 1001 and s.steps(0.5) == 501
    assert RunSettings(switch_on=0.2).switch_on_step() == 3000  # 0.2 * 15000, not 3001
    with pytest.raises(ActivemountError, match="^fs/duration: .* exceed the"):
        RunSettings(fs=1e12, window=(4.0, 4.05)).steps()


def test_measurement_noise_is_seeded_and_scaled():
    quiet, rms = measurement_noise(RunSettings(), np.array([1.0]), (10, 1))
    assert rms is None and not quiet.any()
    s = RunSettings(snr_db=20.0, seed=4)
    a, rms_a = measurement_noise(s, np.array([4.0, 1.0]), (20000, 2))
    b, _ = measurement_noise(s, np.array([4.0, 1.0]), (20000, 2))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(rms_a, [0.2, 0.1])
    np.testing.assert_allclose(np.sqrt(np.mean(a**2, axis=0)), [0.2, 0.1], rtol=0.02)
    c, _ = measurement_noise(s, np.array([4.0, 1.0]), (20000, 2), seed_offset=1)
    assert not np.array_equal(a, c)
    assert check_snr(3000.0) == 3000.0


def test_an_snr_beyond_float64_resolution_warns():
    """`--snr-db 1e308` ran noise-free without a word: it still does (the same numbers as no
    noise), and says so; 300 dB (noise 1e-15 of the signal, resolvable) is quiet."""
    with pytest.warns(UserWarning, match=r"snr_db: 1e\+308 dB adds no noise .* noise-free"):
        assert check_snr(1e308) == 1e308
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_snr(300.0) == 300.0
