"""activemount.studies.hong2024.cases: the paper's Cases 1-4 (Section 3.1), each zeroing its
target, declared by the paper's topology files, their JSON (`cases`')."""

import pytest
from conftest import as_json, cli_json

import activemount as am
from activemount.control.zeroing import declared_cases
from activemount.studies.hong2024.cases import CASE_LABELS, CASES, run_cases
from activemount.topologies import DEFAULT_TOPOLOGY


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


@pytest.mark.parametrize("argv, call", [
    ((), {}),
    (("-t", "both-active", "--actuator", "f_ac2", "--freq", "250"),
     {"topology": "both-active", "actuator": "f_ac2", "freq": 250.0}),
])
def test_case_results_to_dict_is_cases_json(capsys, argv, call):
    model = am.Model(call.get("topology", DEFAULT_TOPOLOGY))
    res = run_cases(model, call.get("freq", 400.0), 10.0, call.get("actuator"))
    assert as_json(res.to_dict()) == cli_json(capsys, "cases", *argv)
    assert as_json(res[0].to_dict()) == cli_json(capsys, "cases", *argv)["cases"][0]
    assert len(res) == 4 and [r.case for r in res] == [1, 2, 3, 4]


def test_the_paper_topologies_declare_the_study_cases():
    for topology in ("paper", "paper-5dof", "both-active"):
        cases = declared_cases(am.Model(topology))
        assert {n: c.target for n, c in cases.items()} == CASES
        assert {n: c.label for n, c in cases.items()} == CASE_LABELS
    assert declared_cases(am.Model("powertrain-3d")) == {}
