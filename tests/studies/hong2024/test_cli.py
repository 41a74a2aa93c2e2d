"""The study's commands, `activemount cases | failure`: JSON, the controllability error, one-line
errors naming the flag."""

import json

import pytest
from conftest import run

from activemount.cli import main


def test_cases_not_controllable_cli(capsys):
    detach = [f"{k}=0" for k in ("k_m2z", "k_m2x", "k_m2zx", "c_m2z", "c_m2x", "c_m2zx",
                                 "k_m3z", "k_m3x", "k_m3zx", "c_m3z", "c_m3x", "c_m3zx")]
    argv = ["cases", "-t", "paper-5dof"]
    for item in detach:
        argv += ["--set", item]
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == "" and err.count("\n") == 1 and "not controllable" in err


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
