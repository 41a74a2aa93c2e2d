"""Loads with their kind and unit (activemount.model.loads), on a user topology file with a
force and a moment excitation, angle parameters in axes, a direction and outputs
(tests/data/v4_cradle.toml), against an independent numpy solve with the model's M, C, K, B."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from activemount import Model
from activemount.control.zeroing import zeroing_force
from activemount.errors import ActivemountError
from activemount.model.frf import frequency_response_function
from activemount.model.loads import Drive, Loads, constant_inputs, resolve_loads
from activemount.timedomain.scenarios import run_scenario
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.signals import drive_signals

V4 = Path(__file__).parents[1] / "data" / "v4_cradle.toml"


@pytest.fixture(scope="module")
def v4():
    return Model(str(V4))


def numpy_y1(model, u, f):
    """Independent path: dense complex solve of (K - w^2 M + i w C) x = B u, y = L x."""
    w = 2 * np.pi * f
    x = np.linalg.solve(model.K - w**2 * model.M + 1j * w * model.C, model.B @ u)
    return model.L @ x


def test_inputs_carry_kind_and_unit(v4):
    assert v4.input_units == {"F_2nd": "N", "T_roll": "N*m", "f_m1": "N", "f_m2": "N"}
    doc = {e["name"]: e for e in v4.to_dict()["inputs"]}
    assert (doc["T_roll"]["quantity"], doc["T_roll"]["unit"]) == ("moment", "N*m")
    assert (doc["F_2nd"]["amplitude"], doc["F_2nd"]["frequency_hz"]) == (10.0, 100.0)
    assert (doc["T_roll"]["amplitude"], doc["T_roll"]["phase_deg"]) == (50.0, 90.0)
    assert Model("paper-5dof").input_units == {"W": "N", "f_ac1": "N"}
    # FRF units: m/N for the force, m/(N*m) for the moment (mobility m/s/(N*m))
    assert frequency_response_function(v4, "F_2nd", freq_hz=[50.0]).unit == "m/N"
    r = frequency_response_function(v4, "T_roll", freq_hz=[50.0])
    assert (r.unit, r.input_unit) == ("m/(N*m)", "N*m")
    assert frequency_response_function(v4, "T_roll", freq_hz=[50.0],
                                       quantity="mobility").unit == "m/s/(N*m)"


def test_default_loads_are_the_first_excitation_alone(v4):
    loads = v4.default_loads()
    assert loads.default and loads.inputs == ("F_2nd",)
    assert loads.text() == "F_2nd = 10 N"
    u = v4.input_vector()
    assert np.array_equal(u, [10.0, 0, 0, 0])
    assert np.array_equal(v4.input_vector(force=3.0), [3.0, 0, 0, 0])
    # the paper files: W at 10 N, 400 Hz declared
    m5 = Model("paper-5dof")
    assert (m5.default_loads().text(), m5.declared_frequency()) == ("W = 10 N", 400.0)


def test_superposition_and_phase(v4):
    """Two drives = the sum of each alone, phases respected; every one against numpy
    (rtol 1e-9: the kernel's and numpy's solves of the same 12x12 system differ in
    round-off, well below that)."""
    f = 87.0
    both = Loads.parse(["F_2nd=7 N@30", "T_roll=50 N*m@90"])
    y_both = v4.frequency_response(freq=[f], loads=both).y1[0]
    y_f = v4.frequency_response(freq=[f], loads=Loads.parse("F_2nd=7@30")).y1[0]
    y_t = v4.frequency_response(freq=[f], loads=Loads.parse("T_roll=0.05 kN*m@90")).y1[0]
    lin = ~np.array(v4.kernels.OUTPUT_IS_QUADRATIC)
    assert np.allclose(y_both[lin], (y_f + y_t)[lin], rtol=1e-12, atol=0)
    u = np.array([7 * np.exp(1j * np.pi / 6), 50j, 0, 0])
    assert np.allclose(y_both, numpy_y1(v4, u, f), rtol=1e-9, atol=0)
    # a phase is a rotation of the phasor
    y_t0 = v4.frequency_response(freq=[f], loads=Loads.parse("T_roll=50@0")).y1[0]
    assert np.allclose(y_t, 1j * y_t0, rtol=1e-12, atol=1e-30)


def test_refused_loads_are_one_line(v4):
    for bad, part in (("T_roll=50 N", "T_roll"), ("f_m1=3", "is an actuator"),
                      ("T_rol=5", "did you mean"), ("F_2nd=10@x", "not a number"),
                      ("=4", "NAME=AMPLITUDE")):
        with pytest.raises(ActivemountError, match=part) as exc:
            resolve_loads(v4, Loads.parse(bad))
        assert "\n" not in str(exc.value)
    with pytest.raises(ActivemountError, match="twice"):
        Loads((Drive("F_2nd", 1.0), Drive("F_2nd", 2.0)))
    with pytest.raises(ActivemountError, match="force"):
        resolve_loads(v4, Loads.parse("F_2nd=1"), force=2.0)


def test_cli_drive_and_units(cli, v4):
    code, out, err = cli("response", "-t", str(V4))
    assert code == 0, err
    assert out.splitlines()[0].startswith(
        "topology v4-cradle: steady-state response to F_2nd = 10 N at 100 Hz")
    code, out, err = cli("response", "-t", str(V4), "--drive", "F_2nd",
                         "--drive", "T_roll=50 N*m@90", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["loads"] == [
        {"input": "F_2nd", "amplitude": 10.0, "unit": "N", "phase_deg": 0.0},
        {"input": "T_roll", "amplitude": 50.0, "unit": "N*m", "phase_deg": 90.0}]
    assert doc["force_n"] is None
    code, out, err = cli("response", "-t", str(V4), "--drive", "T_roll=50 N*m@90", "--freq",
                         "100")
    assert code == 0, err
    assert "T_roll = 50 N·m at 90°" in out.splitlines()[0]
    code, out, err = cli("frf", "-t", str(V4), "--input", "T_roll", "--freq", "50")
    assert code == 0, err
    assert "[m/(N·m)] of T_roll (excitation, 1 N·m cos(ωt))" in out.splitlines()[0]
    code, out, err = cli("response", "-t", str(V4), "--drive", "T_roll=50 N")
    assert code == 2 and "--drive" in err and len(err.strip().splitlines()) == 1


def test_simulate_drives_superpose(v4):
    """simulate with two drives: the steady-state RMS equals the phasor response's (the
    quadratic hold is exact for a tone; 1e-4 relative is what is left of the start-up
    transient over 3-4 s).  Zeroing m1_z against both carriers: the force is the frequency
    domain's and m1_z falls below 2 % (the residual is the lightly damped start-up
    transient, 0.6 % for the force alone)."""
    loads = resolve_loads(v4, Loads.parse(["F_2nd=10", "T_roll=50@90"]))
    s = RunSettings(duration=4.0, fs=8000.0, window=(3.0, 4.0))
    sc = run_scenario(v4, drive_signals("sine", loads, s, freq_hz=100.0), s)
    ref = v4.frequency_response(freq=[100.0], loads=loads).rms[0]
    assert np.allclose(sc.rms_before, ref, rtol=1e-4)
    # with a zeroing target: the target's RMS vanishes against the superposed carriers
    sc = run_scenario(v4, drive_signals("sine", loads, s, freq_hz=100.0), s, target="m1_z")
    ctl = zeroing_force(v4, "m1_z", 100.0, loads=loads)
    assert abs(sc.control.force - ctl.force) < 1e-12 * abs(ctl.force)
    assert sc.rms_after[v4.outputs.index("m1_z")] < 2e-2 * ref[v4.outputs.index("m1_z")]


@pytest.mark.parametrize("drives,expected", [
    (["T_roll=150"], {"T_roll": 150.0}),
    (["T_roll = -0.15 kN*m", "F_2nd=2 kN"], {"T_roll": -150.0, "F_2nd": 2000.0}),
    ({"F_2nd": "30 N"}, {"F_2nd": 30.0}),
])
def test_constant_inputs(v4, drives, expected):
    assert constant_inputs(v4, drives) == pytest.approx(expected)


@pytest.mark.parametrize("text,msg", [
    ("T_roll", "^drives: expected NAME=VALUE"),
    ("=3", "^loads: expected NAME=AMPLITUDE"),
    ("T_roll=2 kN", r"^drives\['T_roll'\]: '2 kN' is not a moment"),
    ("F_2nd=3 N*m", r"^drives\['F_2nd'\]: '3 N\*m' is not a force"),
    ("T_roll=nan", "not finite"),
    ("T_roll=3@90", "a constant load has no phase"),
    ("Q=3", "^drives: unknown input 'Q'"),
])
def test_constant_inputs_refuses(v4, text, msg):
    with pytest.raises(ActivemountError, match=msg) as err:
        constant_inputs(v4, [text])
    assert "\n" not in str(err.value)
