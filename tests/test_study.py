"""The paper as a study on a general library: defaults, labels, coefficients, general scenarios."""

import math
import types

import numpy as np
import pytest

import activemount as am
from activemount.control.zeroing import case_of_control
from activemount.errors import ActivemountError
from activemount.params import default_parameters, to_si
from activemount.studies import hong2024
from activemount.studies.hong2024.cases import CASES
from activemount.timedomain.scenarios import run_scenario
from activemount.timedomain.settings import RunSettings


def _namespace(model, **extra):
    k = model.kernels
    return types.SimpleNamespace(TOPOLOGY=k.TOPOLOGY, PARAM_NAMES=k.PARAM_NAMES,
                                 PARAM_KINDS=k.PARAM_KINDS, **extra)


def test_study_files_are_package_data():
    raw = hong2024.table1()
    assert raw["k_m1z"] == "5.46 kN/mm" and len(raw) == 32
    tables = hong2024.paper_tables()
    assert tables["positions"] == list(am.Model(hong2024.TIME_DOMAIN_TOPOLOGY).outputs)
    assert [tables[f"case{c}"]["target"] for c in CASES] == list(CASES.values())


def test_the_paper_topologies_default_to_table1():
    """The paper's topology files declare Table 1 as their defaults (the study's table1.toml
    is the transcription they were written from)."""
    raw = hong2024.table1()
    for topology in hong2024.TOPOLOGIES:
        p = am.Model(topology).params
        for name, kind in p.kinds.items():
            if name in raw:
                assert p[name] == to_si(raw[name], kind, name), (topology, name)


def test_generated_defaults_take_precedence():
    m = am.Model("paper-5dof")
    values = 1.5 * m.params.array() + 1e-3  # every value differs from Table 1
    p = default_parameters(_namespace(m, PARAM_DEFAULTS=tuple(values)))
    np.testing.assert_array_equal(p.array(), values)
    gap = tuple(math.nan if n == "k_m2z" else v for n, v in zip(m.params.names, values,
                                                                strict=True))
    with pytest.raises(ActivemountError,
                       match="paper-5dof has no default for 'k_m2z'.*`overrides` k_m2z=VALUE"):
        default_parameters(_namespace(m, PARAM_DEFAULTS=gap))


def test_output_labels(monkeypatch):
    """The labels a topology file declares ([labels]): the paper's positions read as in its
    Figure 9, the same in its three topologies; without a label, the name."""
    for topology in hong2024.TOPOLOGIES:
        m = am.Model(topology)
        assert m.output_labels["P1"] == "P1: source at vertical mount (z)"
        assert all(label.startswith(f"{n}: ") for n, label in m.output_labels.items())
        assert m.output_labels == am.Model("paper-5dof").output_labels
    m = am.Model("both-active")
    labels = tuple(f"position {i}" for i in range(len(m.outputs)))
    monkeypatch.setattr(m.kernels, "OUTPUT_LABELS", labels, raising=False)
    assert list(m.output_labels.values()) == list(labels)
    monkeypatch.setattr(m.kernels, "OUTPUT_LABELS", m.kernels.OUTPUT_NAMES)
    assert m.output_labels == {n: n for n in m.outputs}


def test_linear_outputs_and_coefficients():
    m = am.Model("paper")
    quad = m.kernels.OUTPUT_IS_QUADRATIC
    assert m.linear_outputs == tuple(n for n, q in zip(m.outputs, quad, strict=True) if not q)
    c = m.coefficients
    k = m.kernels
    n = k.NDOF
    np.testing.assert_array_equal(c[k.OFF_K:k.OFF_K + n * n].reshape(n, n), m.K)
    c[:] = np.nan  # a copy: the model is unaffected
    assert np.all(np.isfinite(m.coefficients)) and np.all(np.isfinite(m.M))


def test_declared_cases_name_the_control_targets():
    """``--control caseN`` runs the topology's declared zeroing case N ([[cases]])."""
    m = am.Model()
    assert [case_of_control(m, f"case{c}").target for c in CASES] == list(CASES.values())
    assert case_of_control(m, "none") is None
    with pytest.raises(ActivemountError, match="^control: 'case5' is not one of none, case1"):
        case_of_control(m, "case5")
    with pytest.raises(ActivemountError, match="^control: powertrain-3d declares no zeroing"):
        case_of_control(am.Model("powertrain-3d"), "case1")


def test_scenario_zeroes_any_linear_target_with_any_actuator():
    """The time-domain scenario is general: zero P4 with the vertical actuator of
    both-active (no paper case does), and the label defaults to the target."""
    m = am.Model(hong2024.HEALTHY_TOPOLOGY)
    sc = run_scenario(m, "sine", RunSettings(actuator=hong2024.VERTICAL_ACTUATOR,
                                             duration=1.05, window=(1.0, 1.05)), target="P4")
    j = m.outputs.index("P4")
    assert sc.control_name == "zero P4" and sc.control.actuator == hong2024.VERTICAL_ACTUATOR
    assert sc.rms_after[j] < 1e-6 * sc.rms_before[j]
    none = run_scenario(m, "sine", RunSettings(duration=0.2, window=(0.1, 0.2)))
    assert none.control_name == "none" and none.after is None
