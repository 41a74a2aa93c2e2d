"""activemount.adaptive.fxlms: FxLMS and multi-FxLMS, the reference filtered through a
secondary-path estimate: where NLMS diverges, with a mistuned estimate, with two actuators and
two sensors, preconditioned on powertrain-3d."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ACTS, MOUNTS, P3D, SENSORS, load_cell_model

import activemount as am
from activemount.adaptive import NLMS, FxLMS, MultiFxLMS, run_adaptive
from activemount.adaptive.diagnosis import tones
from activemount.control.least_squares import least_squares_control
from activemount.errors import ActivemountError
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.signals import build_signal, sine

from .conftest import SINE, _att_db


def test_fxlms_converges_where_nlms_does_not(m5):
    """At P4 the secondary path's phase (about -68 deg at 400 Hz) is more than 90 deg away
    from the -180 deg that Eq. 39's sign assumes: plain NLMS drives the error up until the
    guard stops it; FxLMS with the model's S^ converges."""
    nl = run_adaptive(m5, SINE, NLMS(), RunSettings(error_sensor="P4"))
    assert nl.diverged_at is not None
    assert not np.isnan(nl.error[: nl.n_done]).any()
    with pytest.raises(ActivemountError, match="diverged"):
        nl.rms()
    fx = run_adaptive(m5, SINE, FxLMS(1e-3), RunSettings(error_sensor="P4"))
    assert fx.diverged_at is None and _att_db(fx, 3) > 20.0


@pytest.mark.parametrize("phase,converges", [(60.0, True), (120.0, False)])
def test_fxlms_phase_mismatch(m5, phase, converges):
    s = FxLMS(1e-3, secondary_path_phase_deg=phase)
    r = run_adaptive(m5, SINE, s, RunSettings(duration=2.05, window=(2.0, 2.05)))
    if converges:
        assert r.diverged_at is None and _att_db(r) > 20.0
    else:
        assert r.diverged_at is not None or _att_db(r) < 0.0


def test_multichannel_fxlms_zeroes_two_sensors_with_two_actuators():
    """both-active, sensors P1 and P4, actuators f_ac1 and f_ac2: a square 2x2 problem, so
    the controller converges to the least-squares (here exact) solution zeroing both."""
    from activemount.control.least_squares import least_squares_control

    model = am.Model("both-active")
    s = MultiFxLMS(1e-2, frequencies_hz=(400.0,))
    # the 2x2 path matrix is ill-conditioned: its weak direction converges slowly (8 s)
    r = run_adaptive(model, SINE, s, RunSettings(("P1", "P4"), ("f_ac1", "f_ac2"),
                                                 duration=8.05, window=(8.0, 8.05)))
    assert r.diverged_at is None and r.errors.shape[1] == 2 and r.forces.shape[1] == 2
    assert _att_db(r, 0) > 40.0 and _att_db(r, 3) > 40.0
    ls = least_squares_control(model, 400.0, ["P1", "P4"])
    b, a = r.rms()
    assert np.allclose(a[[1, 4]] / b[[1, 4]], ls.rms_after[[1, 4]] / ls.rms_before[[1, 4]],
                       rtol=1e-2)


def test_multi_fxlms_steady_sine_on_powertrain_3d(cli, p3d):
    """Steady 100 Hz sine, multi-fxlms, 2 x 2: the preconditioned update cancels the tone at
    both sensors (measured 86 / 87 dB over the last second at 4.05 s; the normalised one
    leaves -0.7 / -2.3 dB there, i.e. worse).  The CLI run agrees with the API's."""
    sig = build_signal("sine", MOUNTS, force=10.0, freq_hz=100.0)
    alg = MultiFxLMS(step_size=3e-3, frequencies_hz=(100.0,), update="preconditioned")
    r = run_adaptive(p3d, sig, alg, MOUNTS)
    assert r.diverged_at is None
    cols = [p3d.outputs.index(p) for p in SENSORS]
    before = tones(r.y_before[:, cols], r.timepts, [100.0], 4.05)
    after = tones(r.y_after[:, cols], r.timepts, [100.0], 4.05)
    assert np.all(20 * np.log10(np.abs(before) / np.abs(after)) > 40.0)
    code, out, err = cli("nlms", "--topology", P3D, "--freq", "100", "--ref-freqs", "100",
                         "--algorithm", "multi-fxlms", "--error-sensor", ",".join(SENSORS),
                         "--actuator", ",".join(ACTS), "--mu", "3e-3", "--update",
                         "preconditioned", "--json")
    assert code == 0, err
    doc = json.loads(out)
    for p in SENSORS:
        assert doc["positions"][p]["rms_after_um"] < 0.05 * doc["positions"][p]["rms_before_um"]


@pytest.mark.parametrize("sensor", ["lc_rear", "lc_front"])
def test_fxlms_with_a_load_cell_error_sensor(sensor):
    """FxLMS on the load-cell file (one excitation, one actuator) with a force error sensor:
    the load cell under the active mount (its reading includes the actuator's own force, a
    feedthrough the loop reads from the force held up to the sample) and the one under the
    passive mount.  With the weights on cos/sin (``update="preconditioned"``: every mode
    converges with 2 / mu samples, 0.13 s here) the sensor falls by > 20 dB within 3 s, and
    the force the loop settles on (its 40 Hz phasor over the last 0.5 s) is the least-squares
    optimum of the frequency domain to within omega T (the hold's delay on the feedthrough,
    2 pi 40 / 16000 = 1.6 %; the passive sensor's agrees far closer)."""
    model = load_cell_model(None)
    fs, T, f0 = 16000.0, 3.0, 40.0
    s = RunSettings(error_sensor=sensor, actuator="f_act", duration=T, window=(T - 0.5, T),
                    fs=fs)
    r = run_adaptive(model, sine(25.0, f0), FxLMS(step_size=1e-3, update="preconditioned"), s)
    assert r.diverged_at is None
    assert r.sensor_attenuation_db()[0] > 20.0
    t = r.timepts
    sl = t > T - 0.5
    force = np.asarray(r.force).reshape(t.size, -1)[sl, 0]
    X = np.column_stack([np.cos(2 * np.pi * f0 * t[sl]), -np.sin(2 * np.pi * f0 * t[sl])])
    c = np.linalg.lstsq(X, force, rcond=None)[0]
    optimum = least_squares_control(model, f0, [sensor], force=25.0).forces["f_act"]
    assert abs((c[0] + 1j * c[1]) / optimum - 1) < 2 * np.pi * f0 / fs
    e = r.to_dict()["positions"][sensor]  # a force in N, not scaled to µm
    b, a = r.rms()
    j = model.outputs.index(sensor)
    assert e["unit"] == "N" and e["rms_before"] == b[j] and e["rms_after"] == a[j]
    assert r.to_dict()["positions"]["sub_z"]["rms_before_um"] == pytest.approx(1e6 * b[3])
