"""``activemount design``: the JSON document, files, exit codes (0, 2 bad input, 3 warned or
extra missing), one-line errors in flag terms."""

from __future__ import annotations

import builtins
import json
from pathlib import Path

import pytest
from conftest import run

from activemount import Model

BLOCK = str(Path(__file__).resolve().parents[1] / "data" / "design-block.toml")


def test_json_document_and_files(capsys, tmp_path):
    out, png = tmp_path / "d.toml", tmp_path / "d.png"
    code, text, err = run(capsys, "design", "-t", BLOCK, "--vary", "k_rp,k_rq",
                          "--objective", "decoupling:z_b", "--constraint", "band:3:40",
                          "--constraint", "frequency:1>=4", "--starts", "2", "--json",
                          "--out", out, "--plot", png)
    assert code == 0, err
    d = json.loads(text)
    assert {"topology", "parameters", "objectives", "constraints", "modes", "iterations",
            "evaluations"} <= set(d)
    assert set(d["parameters"]["k_rp"]) >= {"value", "initial", "unit"}
    assert d["topology_file"] == str(Path(BLOCK).resolve()) and len(d["topology_sha256"]) == 64
    assert d["constraints"]["satisfied"] is True
    assert d["objectives"]["decoupling:z_b"]["values_after"]["decoupling:z_b"] > 0.999999
    m = Model(BLOCK)
    again = m.params.with_file(out)
    assert again["k_rp"] == d["parameters"]["k_rp"]["value"]
    assert png.stat().st_size > 0


def test_text_report(capsys):
    code, text, _ = run(capsys, "design", "-t", BLOCK, "--vary", "k_rp", "--objective",
                        "decoupling:z_b", "--starts", "1")
    assert code == 0
    assert "objective decoupling:z_b" in text and "modes (natural frequency" in text


def test_unmet_constraint_and_bound_exit_3_with_warnings(capsys):
    code, text, err = run(capsys, "design", "-t", BLOCK, "--vary", "k_fp", "--bounds",
                          "k_fp=200 N/mm:250 N/mm", "--objective", "frequency:z_b",
                          "--constraint", "above:100:z_b", "--starts", "1", "--json")
    assert code == 3
    assert json.loads(text)["constraints"]["satisfied"] is False
    assert "warning: --constraint: above:100:z_b is not met" in err
    assert "warning: --bounds: 'k_fp' ends at its" in err


@pytest.mark.parametrize("argv,match", [
    (["--vary", "k_nope", "--objective", "decoupling:z_b"], "--vary: unknown parameter"),
    (["--vary", "k_fp", "--bounds", "k_fp=3e5:1e5", "--objective", "decoupling:z_b"],
     "--bounds"),
    (["--vary", "k_fp", "--objective", "coupling:z_b"], "--objective: unknown term"),
    (["--vary", "k_fp", "--objective", "decoupling:z_b", "--constraint", "band:9:3"],
     "--constraint:"),
    (["--vary", "a_f", "--objective", "decoupling:z_b"], "--bounds"),
])
def test_bad_input_one_line_exit_2(capsys, argv, match):
    code, text, err = run(capsys, "design", "-t", BLOCK, *argv)
    assert code == 2 and text == ""
    assert err.count("\n") == 1 and match in err and "Traceback" not in err


def test_pareto_without_pymoo_exit_3(capsys, monkeypatch):
    real = builtins.__import__

    def fake(name, *a, **kw):
        if name.startswith("pymoo"):
            raise ImportError(name)
        return real(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", fake)
    code, text, err = run(capsys, "design", "-t", BLOCK, "--vary", "k_rp", "--objective",
                          "decoupling:z_b,frequency:1")
    assert code == 3 and text == ""
    assert err.count("\n") == 1 and "pip install activemount[design]" in err
    assert err.startswith("activemount: error: --objective:")
