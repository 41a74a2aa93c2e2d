"""derivation.actuator_models: a piezo actuator derived by energy (its stack's charge an extra
coordinate, the input its command voltage): symmetric M, C, K; the frequency response against
an independent 2x2 solve of the stack's equations on seeded random constants; blocked force
and free stroke against their closed forms; time domain = phasors at steady state; its
voltage limit clips the command; bad piezo input is a one-line error."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import activemount as am
from activemount.adaptive import FxLMS, run_adaptive
from activemount.orders.control import OrderFxLMS
from activemount.orders.profiles import OrderExcitation, RpmProfile
from activemount.orders.runup import run_runup
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.signals import sine
from activemount.timedomain.simulate import simulate
from derivation.actuator_models import charge_name, piezo_constants
from derivation.model import derive
from derivation.topology import TopologyError, load_topology

FILE = Path(__file__).parents[1] / "data" / "piezo_mount.toml"
TEXT = FILE.read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def model():
    return am.Model(str(FILE))


def _constants(model):
    p = model.params
    w_a = 2 * np.pi * p["f_a"]
    return {"m": p["m"], "k": p["k_m"], "c": p["c_m"], "kE": p["k_p"], "beta": p["beta"],
            "C": p["C_p"], "La": 1 / (w_a**2 * p["C_p"]), "Ra": math.sqrt(2) / (w_a * p["C_p"])}


def _two_by_two(c, w):
    """The body and the stack's charge per volt of command, solved independently: the body
    (-w^2 m + i w c + k + k_D) z - (beta/C) Q = 0, the circuit
    (-w^2 L_a + i w R_a + 1/C) Q - (beta/C) z = V."""
    k_d = c["kE"] + c["beta"] ** 2 / c["C"]
    A = np.array([[-w * w * c["m"] + 1j * w * c["c"] + c["k"] + k_d, -c["beta"] / c["C"]],
                  [-c["beta"] / c["C"], -w * w * c["La"] + 1j * w * c["Ra"] + 1 / c["C"]]])
    return np.linalg.solve(A, [0.0, 1.0])


def test_derived_by_energy_symmetric():
    m = derive(load_topology(FILE))
    assert [str(q) for q in m.q] == ["z", charge_name("pz")] == m.topology.dofs
    for mat in (m.M, m.C, m.K):
        assert sp.simplify(mat - mat.T) == sp.zeros(2, 2)
    assert m.B[:, 1].T.tolist() == [[0, 1]]  # the command voltage works on the charge only
    p = piezo_constants(m.topology.actuators[0], m.topology.symbols)
    assert sp.simplify(m.K[0, 0] - (m.topology.symbols["k_m"] + p["k_D"])) == 0
    assert m.dof_axis[1] == "charge" and m.topology.inputs[1].quantity == "voltage"


def test_generated_constants(model):
    k = model.kernels
    assert k.INPUT_UNITS == ("N", "V") and k.INPUT_MODELS == ("ideal", "piezo")
    assert k.INPUT_LIMITS[1] == 150.0 and math.isnan(k.INPUT_LIMITS[0])
    assert model.input_units == {"F": "N", "pz": "V"}


def test_frequency_response_against_the_stack_equations(model):
    """Seeded random constants (log-uniform over two decades each), 6 frequencies from
    0.5 Hz to 5 kHz: the runtime's DOF phasors equal the independent 2x2 solve within 1e-9
    relative (round-off of two elimination orders on condition numbers up to ~1e5)."""
    rng = np.random.default_rng(25)
    for _ in range(4):
        draw = {n: float(model.params[n]) * 10 ** rng.uniform(-1, 1)
                for n in ("k_m", "c_m", "k_p", "beta", "C_p", "f_a")}
        mod = model.with_params(**draw)
        c = _constants(mod)
        for f in (0.5, 20.0, 150.0, 800.0, 2500.0, 5000.0):
            w = 2 * np.pi * f
            x = mod.dof_response(w, force=0.0, controls={"pz": 1.0})
            ref = _two_by_two(c, w)
            assert np.abs(x - ref).max() <= 1e-9 * np.abs(ref).max(), (draw, f)


def test_blocked_force_and_free_stroke(model):
    """Static (K x = B V): without the rubber the body is displaced by the free stroke
    beta V / k_E; with the body held (the mechanical DOF removed) the stack pushes with its
    blocked force beta V (the element force output reads it)."""
    free = model.with_params(k_m=0.0, c_m=0.0)
    K, B = free.K, free.B
    x = np.linalg.solve(K, B[:, 1] * 1.0)
    p = free.params
    assert x[0] == pytest.approx(p["beta"] / p["k_p"], rel=1e-12)
    K, B = model.K, model.B
    q_blocked = B[1, 1] / K[1, 1]  # the circuit alone, z = 0: Q = C_p V
    assert q_blocked == pytest.approx(model.params["C_p"], rel=1e-12)
    row = model.outputs.index("f_mount")
    push = model.L[row, 1] * q_blocked  # the element force with z = 0
    assert -push == pytest.approx(model.params["beta"], rel=1e-12)  # b side: -beta V


def test_time_domain_equals_phasors(model):
    """A 200 Hz command of 10 V from rest: after 3 s (the slowest mode, the body's at 25 Hz
    with zeta 0.32 from the amplifier's resistance, has the time constant 20 ms) the body's
    amplitude over the last 20 periods (exactly 4000 samples) equals |H| at 200 Hz within
    1e-7 (measured 1e-9: the quadratic hold's error at 200 Hz / 40 kHz, (w dt)^4 / 1000, is
    1e-11, the rest round-off of 120000 steps)."""
    f, fs = 200.0, 40000.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = simulate(model, {"pz": sine(10.0, f)}, 3.0, fs, hold="quadratic")
    j = model.outputs.index("disp")
    n = int(round(20 * fs / f))
    t, y = r.timepts[-n:], r.y[-n:, j]
    amp = math.hypot(2 * np.mean(y * np.cos(2 * np.pi * f * t)),
                     2 * np.mean(y * np.sin(2 * np.pi * f * t)))
    h = model.dof_response(2 * np.pi * f, force=0.0, controls={"pz": 10.0})[0]
    assert amp == pytest.approx(abs(h), rel=1e-7)


def test_voltage_limit_clips_the_nlms_command(model):
    """An NLMS run against a force the stack needs more than its voltage limit for: the
    command never beyond 150 V, saturated a reported fraction of the time."""
    s = RunSettings("disp", "pz", duration=1.0, fs=8000.0, window=(0.8, 1.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = run_adaptive(model, sine(2000.0, 60.0), FxLMS(step_size=0.02), s)
    assert np.all(np.abs(r.forces) <= 150.0) and np.abs(r.forces).max() == 150.0
    sat = r.to_dict()["saturation"]["actuators"]["pz"]
    assert sat["unit"] == "V" and 0 < sat["saturated_fraction"] <= 1


def test_runup_at_the_voltage_limit(model):
    """Narrowband order FxLMS on a run-up with the command limited to 5 V (the order force
    needs more): the command never beyond 5 V, the saturated fraction reported, attenuation
    lost against the unlimited run."""
    exc = OrderExcitation(RpmProfile.parse("1200:3000", 2.0), (2.0,), (100.0,))
    s = RunSettings("disp", "pz", fs=8000.0, actuator_limits=["pz=5 V"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = run_runup(model, exc, OrderFxLMS(step_size=0.01), s)
    assert np.all(np.abs(r.forces) <= 5.0) and np.abs(r.forces).max() == 5.0
    sat = r.to_dict()["saturation"]
    assert sat["actuators"]["pz"]["unit"] == "V"
    assert 0 < sat["actuators"]["pz"]["saturated_fraction"] <= 1
    assert sat["attenuation_lost_db"] > 0


def _edited(tmp_path, old, new):
    assert TEXT.count(old) == 1, old
    path = tmp_path / "p.toml"
    path.write_text(TEXT.replace(old, new), encoding="utf-8")
    return path


@pytest.mark.parametrize("old,new,needle", [
    ('capacitance = "C_p"\n', "", "actuators.pz: a piezo actuator needs capacitance"),
    ('bandwidth = "f_a"', 'bandwidth = "k_m"', "actuators.pz.bandwidth: parameter 'k_m' is of "
                                               "kind 'stiffness'"),
    ('stiffness = "k_p"', 'stiffness = "k_q"', "actuators.pz.stiffness: 'k_q' is not a "
                                               "parameter"),
    ('voltage_limit = "150 V"', 'voltage_limit = "0 V"', "actuators.pz.voltage_limit: must be "
                                                         "finite and > 0 V"),
    ('voltage_limit = "150 V"', 'force_limit = 10', "actuators.pz.force_limit: a piezo"),
    ('model = "piezo"', 'model = "electromagnetic"', "actuators.pz.model: electromagnetic"),
    ('model = "piezo"', 'model = "magic"', "actuators.pz.model: 'magic' is not one of"),
    ('model = "piezo"\n', "", "actuators.pz.stiffness: only a piezo actuator takes it"),
    ('default = "1 uF"', 'default = "-1 uF"', "C_p"),
])
def test_bad_piezo_input(tmp_path, old, new, needle):
    with pytest.raises(TopologyError, match=needle) as exc:
        load_topology(_edited(tmp_path, old, new))
    assert "\n" not in str(exc.value)
