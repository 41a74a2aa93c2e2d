"""activemount.studies.hong2024.reproduce, `activemount reproduce`: the Section 3.1 report is
complete, consistent and up to date."""

import json
from pathlib import Path

import numpy as np
import pytest

from activemount.studies.hong2024.reproduce import run

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    doc = run(out, plots=False, echo=lambda *a, **k: None)
    return out, doc


def test_report_checks(fresh):
    out, doc = fresh
    ch = doc["checks"]
    assert ch["max_target_residual_time"] < 1e-6
    assert ch["max_time_vs_phasor_rel"] < 1e-4
    assert ch["max_superposition_rel"] < 1e-10
    assert ch["p3_over_p2"] == pytest.approx(ch["l_s3_over_l_s2"], rel=1e-12)
    assert [c["table"] for c in doc["cases"]] == [2, 3, 4, 5]
    for c in doc["cases"]:
        assert c["control_force"]["signed_amplitude_n"] < 0
    md = (out / "reproduction.md").read_text()
    for k in (2, 3, 4, 5):
        assert f"(Table {k})" in md
    assert "No parameter has been tuned" in md
    for k in (6, 8, 9):
        assert f"### Table {k}:" in md
    assert "Table 7 after (paper)" in md
    sig = {e["signal"]: e for e in doc["nlms"]}
    assert set(sig) == {"sine", "am", "fm"}
    for e in doc["nlms"]:
        assert e["convergence"]["final_attenuation_db"] > 0
    rows = (out / "tables" / "cases.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 * 6


def test_committed_report_is_current(fresh):
    """docs/ holds the output of `make docs`; regenerate it when this fails."""
    _, doc = fresh
    committed = json.loads((ROOT / "docs" / "tables" / "cases.json").read_text())
    assert committed["derivation_hash"] == doc["derivation_hash"], "run `make docs`"
    for a, b in zip(committed["cases"], doc["cases"], strict=True):
        for name, e in b["positions"].items():
            for key in ("rms_before_um", "rms_after_phasor_um", "paper_after_um"):
                ref = a["positions"][name][key]
                assert ref == pytest.approx(e[key], rel=1e-6, abs=1e-9), (name, key,
                                                                          "run `make docs`")
    assert np.isclose(committed["checks"]["p3_over_p2"], doc["checks"]["p3_over_p2"])


def test_reproduce_refuses_drifting_topology(capsys, tmp_path):
    from activemount.cli import main

    assert main(["reproduce", "-t", "paper", "--out", str(tmp_path / "r")]) == 2
    assert "zero-stiffness" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
