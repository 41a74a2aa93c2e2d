"""Secondary-path input (Eq. 24-32): zeroing, conventions, controllability, Cases 1-4."""

import cmath
import json
import math

import numpy as np
import pytest

import activemount as am
from activemount.cli import main
from activemount.control.zeroing import zeroing_force
from activemount.errors import ActivemountError
from activemount.studies.hong2024.cases import CASES, run_cases


@pytest.mark.parametrize("topology", ["paper", "paper-5dof", "both-active"])
@pytest.mark.parametrize("freq", [55.0, 400.0, 1234.5])
def test_each_case_zeroes_its_target(topology, freq):
    model = am.Model(topology)
    before = model.frequency_response(freq=[freq], force=10.0)
    for r in run_cases(model, freq, 10.0):
        j = r.positions.index(CASES[r.case])
        # zero to machine precision: the residual is round-off of the superposition
        assert r.rms_after[j] < 1e-12 * before.rms[0].max()
        assert r.change_pct[j] == pytest.approx(-100.0, abs=1e-9)
        for actuator in model.actuators[1:]:  # other actuators are off in the paper's cases
            assert actuator != r.control.actuator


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


def test_cases_json(capsys):
    assert main(["cases", "--topology", "paper-5dof", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [c["case"] for c in doc["cases"]] == [1, 2, 3, 4]
    assert [c["target"] for c in doc["cases"]] == ["P1", "P4", "P2", "P5_vert"]
    for c in doc["cases"]:
        assert set(c["control_force"]) >= {"amplitude_n", "phase_deg"}
        assert set(c["rms_before_um"]) == set(c["rms_after_um"]) == set(c["change_pct"])
        assert c["rms_after_um"][c["target"]] < 1e-9
    # P3 follows P2 in every case (P3/P2 = l_s3/l_s2 up to the tiny theta/2 term)
    for c in doc["cases"]:
        if c["target"] != "P2":
            ratio = c["rms_after_um"]["P3"] / c["rms_after_um"]["P2"]
            assert ratio == pytest.approx(50.686 / 179.314, rel=1e-4)


def test_failure_cli(capsys):
    assert main(["failure", "-t", "both-active", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    j = doc["objective_m2"]
    # the healthy pair of actuators does better than the horizontal one alone
    assert j["healthy"] < j["damaged"] < j["uncontrolled"]
    assert {r["position"] for r in doc["table"]} >= {"P1", "P2", "P4", "P5_vert"}
    assert main(["failure", "--topology", "paper"]) == 2
    assert "both-active" in capsys.readouterr().err


@pytest.mark.parametrize("argv,flag", [
    (["--authority", "2"], "--authority:"),
    (["--weights=-1,1,1,1"], "--weights:"),
    (["--positions", "P1,P9"], "--positions:"),
])
def test_failure_cli_errors_name_the_flag(capsys, argv, flag):
    assert main(["failure", "-t", "both-active", *argv]) == 2
    err = capsys.readouterr().err
    assert flag in err and err.count("\n") == 1
