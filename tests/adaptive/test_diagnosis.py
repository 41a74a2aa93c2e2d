"""activemount.adaptive.diagnosis: the measured cause of a failed run, computed when first asked,
against an independent numpy solve of the secondary path."""

import math

import numpy as np
import pytest
from conftest import _independent_path

import activemount as am
from activemount.adaptive import NLMS, run_adaptive, secondary_path
from activemount.adaptive.diagnosis import tones
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings


def test_diagnosis_numbers_against_an_independent_solve():
    m = am.Model()
    r = run_adaptive(m, signals.sine(10.0, 400.0), NLMS(step_size=2000.0), RunSettings(error_sensor="P4"))
    d = r.diagnosis()
    S = _independent_path(m, "f_ac1", "P4", 400.0)
    path = d.secondary_path["P4"]["f_ac1"]
    assert path["magnitude_m_per_n"][0] == pytest.approx(abs(S), rel=1e-9)
    assert path["phase_deg"][0] == pytest.approx(math.degrees(np.angle(S)), abs=1e-7)
    assert d.loop_phase_deg == pytest.approx(abs(math.degrees(np.angle(-S))), abs=1e-7)
    # the force that cancels P4: Eq. 32 (the zeroing force, with the hold) within 1e-3
    from activemount.control.zeroing import zeroing_force

    # (the hold's sinc and half-step delay are in both the response and the path: they cancel)
    assert d.force_needed_n == pytest.approx(abs(zeroing_force(m, "P4", 400.0, 10.0).force),
                                             rel=1e-3)
    assert d.normalized_step == pytest.approx(2000.0 * abs(S), rel=1e-9)
    good = run_adaptive(m, signals.sine(10.0, 400.0), NLMS(), RunSettings(duration=1.05, window=(1.0, 1.05)))
    assert not good.worse and good.diagnosis().cause is None


def test_diagnostics_are_computed_when_first_asked_and_match_the_eager_formulas():
    """run_adaptive does not pay for the diagnosis (secondary paths, tone fit) until it is
    asked; what it then gives is the model's secondary path and the uncontrolled tones."""
    model = am.Model("paper-5dof")
    r = run_adaptive(model, signals.sine(10.0, 400.0), NLMS(),
                     RunSettings(duration=1.05, fs=15000.0, window=(1.0, 1.05)))
    assert not {"secondary_path", "sensor_components"} & set(vars(r.diagnostics))
    S = secondary_path(model, "f_ac1", "P1", [400.0], 15000.0)
    np.testing.assert_array_equal(r.secondary_path, S[None, None, :])
    np.testing.assert_array_equal(
        r.sensor_components, tones(r.y_before[:, [r.outputs.index("P1")]], r.timepts,
                                    [400.0], 1.05))
    assert r.diagnosis().secondary_path["P1"]["f_ac1"]["freq_hz"] == [400.0]
