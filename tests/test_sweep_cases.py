"""The sweeps' zeroing cases come from the study of the topology, not from the runtime."""

import subprocess
import sys

import numpy as np

import activemount as am
from activemount import studies
from activemount.studies.hong2024.cases import CASE_LABELS, CASES
from activemount.sweep import core as sw


def test_the_runtime_sweep_imports_no_study():
    code = ("import sys, activemount.sweep, activemount.store, activemount.order_sweep; "
            "print(sorted(m for m in sys.modules if m.startswith('activemount.studies')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_zeroing_cases_are_the_studys_own():
    for topology in ("paper", "paper-5dof", "both-active"):
        assert studies.zeroing_cases(topology) == (CASES, CASE_LABELS)
    assert studies.zeroing_cases("powertrain-3d") is None


def test_cases_sweep_uses_the_study_cases_and_labels():
    ds = sw.sweep(am.Model("paper-5dof"), ["k_m2z=1e5:2e6:2"], "400", quantity="cases",
                  progress=False)
    assert list(ds["case"].values) == sorted(CASES)
    assert list(ds["case_target"].values) == [CASES[c] for c in sorted(CASES)]
    assert ds.attrs["case_labels"] == __import__("json").dumps(CASE_LABELS)
    assert np.isfinite(ds["rms_after_m"].values).all()


def test_a_topology_without_cases_is_a_one_line_error(cli):
    code, out, err = cli("sweep", "-t", "powertrain-3d", "--quantity", "cases", "--vary",
                         "k_em1z=1e5:2e6:2", "--freq", "400", "--no-progress")
    assert code == 2 and out == ""
    assert err.strip().count("\n") == 0 and "has none" in err and "Traceback" not in err
