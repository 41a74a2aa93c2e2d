"""activemount.control.zeroing: the secondary-path input of Eq. 24-32 (zeroing, conventions,
controllability), over frequency, and the zeroing cases a topology declares."""

import cmath
import math

import numpy as np
import pytest
from conftest import as_json, load_cell_model, load_cell_outputs

import activemount as am
from activemount.control.zeroing import case_of_control, zeroing_force, zeroing_sweep
from activemount.errors import ActivemountError
from activemount.studies.hong2024.cases import CASES


def test_paper_convention_is_the_same_force():
    model = am.Model("paper-5dof")
    c = zeroing_force(model, "P2", 400.0, 10.0)
    assert c.signed_amplitude_n < 0 and c.amplitude_n == -c.signed_amplitude_n
    same = c.signed_amplitude_n * cmath.exp(1j * math.radians(c.paper_phase_deg))
    assert abs(same - c.force) < 1e-12 * abs(c.force)
    # Eq. 32 by hand from the compliance columns H'_j1, H'_j4, H'_j3 (mount coordinates)
    H = model.compliance(2 * np.pi * 400.0)
    cols = model.force_columns
    j = model.mount_coordinates.index("P2")
    d = model.params["d"]
    h1, h4 = H[j, cols.index("eps_1z")], H[j, cols.index("theta_1y")]
    h3 = H[j, cols.index("eps_ac1z")]
    assert abs(-10.0 * (h1 + h4 * d) / h3 - c.force) < 1e-12 * abs(c.force)


def test_force_scales_with_excitation():
    model = am.Model("paper-5dof")
    a = zeroing_force(model, "P1", 400.0, 10.0).force
    b = zeroing_force(model, "P1", 400.0, 25.0).force
    assert abs(b - 2.5 * a) < 1e-12 * abs(b)


def test_not_controllable_is_an_error():
    # Detach the actuator mass from the source and the receiver: f_ac1 cannot move P1.
    model = am.Model("paper-5dof").with_params(
        k_m2z=0, k_m2x=0, k_m2zx=0, c_m2z=0, c_m2x=0, c_m2zx=0,
        k_m3z=0, k_m3x=0, k_m3zx=0, c_m3z=0, c_m3x=0, c_m3zx=0)
    with pytest.raises(ActivemountError, match="not controllable") as exc:
        zeroing_force(model, "P1", 400.0)
    assert "\n" not in str(exc.value)


def test_bad_targets_and_actuators():
    model = am.Model("both-active")
    with pytest.raises(ActivemountError, match="quadratic"):
        zeroing_force(model, "P5_horiz", 400.0)
    with pytest.raises(ActivemountError, match="did you mean 'P4'"):
        zeroing_force(model, "P44", 400.0)
    with pytest.raises(ActivemountError, match="did you mean 'f_ac2'"):
        zeroing_force(model, "P1", 400.0, actuator="f_ac22")
    with pytest.raises(ActivemountError, match="> 0"):
        zeroing_force(model, "P1", 0.0)
    # the vertical actuator of the healthy model zeroes P1 too
    c = zeroing_force(model, "P1", 400.0, actuator="f_ac2")
    after = model.frequency_response(freq=[400.0], controls={"f_ac2": c.force})
    assert abs(after["P1"][0]) < 1e-12 * np.abs(after.y1).max()


def test_declared_cases_name_the_control_targets():
    """``--control caseN`` runs the topology's declared zeroing case N ([[cases]])."""
    m = am.Model()
    assert [case_of_control(m, f"case{c}").target for c in CASES] == list(CASES.values())
    assert case_of_control(m, "none") is None
    with pytest.raises(ActivemountError, match="^control: 'case5' is not one of none, case1"):
        case_of_control(m, "case5")
    with pytest.raises(ActivemountError, match="^control: powertrain-3d declares no zeroing"):
        case_of_control(am.Model("powertrain-3d"), "case1")


def test_zeroing_sweep_marks_uncontrollable_frequencies(m5):
    detached = m5.with_params(k_m2z=0, k_m2x=0, k_m2zx=0, c_m2z=0, c_m2x=0, c_m2zx=0,
                              k_m3z=0, k_m3x=0, k_m3zx=0, c_m3z=0, c_m3x=0, c_m3zx=0)
    sw = zeroing_sweep(detached, "P1", [100.0, 400.0])
    assert not sw.controllable.any() and np.isnan(sw.rms_after).all()
    assert as_json(sw.to_dict())["control_force"]["amplitude_n"] == [None, None]
    with pytest.raises(ActivemountError, match="target"):
        zeroing_sweep(m5, "P3", [400.0])  # quadratic: refused before any work
    with pytest.raises(ActivemountError, match="actuator"):
        zeroing_sweep(m5, "P1", [400.0], actuator="f_ac9")


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("target", ["lc_total", "lc_rear", "eng_az"])
def test_zeroing_a_transmitted_force_or_acceleration(seed, target):
    """Force and acceleration targets (the rate parts (i w Lv - w^2 La) x + Du u, and the
    actuator's own force in lc_rear): the zeroing force equals -y_exc / y_act of the outputs
    written from the physics in numpy (conftest.load_cell_outputs; round-off, 1e-9), and
    that force cancels the target there to 1e-9 of its uncontrolled value."""
    model = load_cell_model(seed)
    freq = 37.0
    w = 2 * math.pi * freq
    y_exc = load_cell_outputs(model, w, np.array([25.0, 0.0]))[target]
    y_act = load_cell_outputs(model, w, np.array([0.0, 1.0]))[target]
    f = zeroing_force(model, target, freq, 25.0, actuator="f_act").force
    assert abs(f / (-y_exc / y_act) - 1) < 1e-9
    after = load_cell_outputs(model, w, np.array([25.0, f]))[target]
    assert abs(after) < 1e-9 * abs(y_exc)
