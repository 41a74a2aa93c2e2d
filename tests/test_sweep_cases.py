"""The sweeps' zeroing cases are the topology's declared ``[[cases]]``, not the study's code."""

import json
import subprocess
import sys

import numpy as np

import activemount as am
from activemount.control.zeroing import declared_cases
from activemount.studies.hong2024.cases import CASE_LABELS, CASES
from activemount.sweep import ComputeOptions, SweepSpec, sweep


def test_the_runtime_sweep_imports_no_study():
    code = ("import importlib, pkgutil, sys, activemount.sweep as s; "
            "[importlib.import_module(m.name) for m in pkgutil.iter_modules(s.__path__, "
            "'activemount.sweep.')]; "
            "print(sorted(m for m in sys.modules if m.startswith('activemount.studies')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_the_paper_topologies_declare_the_study_cases():
    for topology in ("paper", "paper-5dof", "both-active"):
        cases = declared_cases(am.Model(topology))
        assert {n: c.target for n, c in cases.items()} == CASES
        assert {n: c.label for n, c in cases.items()} == CASE_LABELS
    assert declared_cases(am.Model("powertrain-3d")) == {}


def test_cases_sweep_uses_the_declared_cases_and_labels():
    ds = sweep(am.Model("paper-5dof"), SweepSpec(["k_m2z=1e5:2e6:2"], "400", quantity="cases"),
               compute=ComputeOptions(progress=False))
    assert list(ds["case"].values) == sorted(CASES)
    assert list(ds["case_target"].values) == [CASES[c] for c in sorted(CASES)]
    assert ds.attrs["case_labels"] == json.dumps(CASE_LABELS)
    assert np.isfinite(ds["rms_after_m"].values).all()


def test_a_topology_without_cases_is_a_one_line_error(cli):
    code, out, err = cli("sweep", "-t", "powertrain-3d", "--quantity", "cases", "--vary",
                         "k_em1z=1e5:2e6:2", "--freq", "400", "--no-progress")
    assert code == 2 and out == ""
    assert err.strip().count("\n") == 0 and "has none" in err and "Traceback" not in err
