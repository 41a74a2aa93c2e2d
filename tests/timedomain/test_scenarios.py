"""activemount.timedomain.scenarios: an excitation with a force zeroing any linear position, its
JSON (`simulate`'s) and xarray views."""

import numpy as np
import pytest
from conftest import as_json, cli_json

import activemount as am
from activemount.control.zeroing import case_of_control
from activemount.studies import hong2024
from activemount.timedomain import signals
from activemount.timedomain.scenarios import run_scenario
from activemount.timedomain.settings import RunSettings

#: A run names its frequency (a signal has no default one): the paper's 10 N at 400 Hz.
SINE = signals.sine(10.0, 400.0)


def test_scenario_zeroes_any_linear_target_with_any_actuator():
    """The time-domain scenario is general: zero P4 with the vertical actuator of
    both-active (no paper case does), and the label defaults to the target."""
    m = am.Model(hong2024.HEALTHY_TOPOLOGY)
    sc = run_scenario(m, SINE, RunSettings(actuator=hong2024.VERTICAL_ACTUATOR,
                                             duration=1.05, window=(1.0, 1.05)), target="P4")
    j = m.outputs.index("P4")
    assert sc.control_name == "zero P4" and sc.control.actuator == hong2024.VERTICAL_ACTUATOR
    assert sc.rms_after[j] < 1e-6 * sc.rms_before[j]
    none = run_scenario(m, SINE, RunSettings(duration=0.2, window=(0.1, 0.2)))
    assert none.control_name == "none" and none.after is None


@pytest.mark.parametrize("control, switch_on", [("none", 0.0), ("case2", 0.5)])
def test_scenario_to_dict_is_simulate_json(capsys, m5, control, switch_on):
    case = case_of_control(m5, control)
    sc = run_scenario(m5, SINE, RunSettings(duration=1.05, fs=15000.0, window=(1.0, 1.05),
                                              switch_on=switch_on),
                      target=case and case.target, control_name=control)
    doc = cli_json(capsys, "simulate", "--control", control, "--duration", "1.05",
                   "--window", "1.0:1.05", "--switch-on", str(switch_on))
    assert as_json(sc.to_dict()) == doc
    assert ("settling_time_s" in doc) == (control != "none")


def test_simulation_and_scenario_to_xarray(m5):
    sc = run_scenario(m5, SINE, RunSettings(duration=0.06, fs=15000.0, window=(0.05, 0.06)),
                      target="P1", control_name="case1")
    ds = sc.before.to_xarray()
    assert ds["y"].dims == ("time", "output") and ds["u"].dims == ("time", "input")
    assert ds["time"].attrs["units"] == "s" and ds["y"].attrs["units"] == "m"
    assert np.array_equal(ds["y"].sel(output="P4").values, sc.before["P4"])
    df = sc.before.to_pandas()
    assert df.index.name == "time_s" and list(df.columns) == list(sc.outputs)
    assert np.array_equal(df["P1"].values, sc.before["P1"])
    ds = sc.to_xarray()
    assert ds["y_after"].dims == ("time", "output")
    assert np.array_equal(ds["rms_after"].values, sc.rms_after)
    assert ds["u"].sel(input="f_ac1").values.any()  # the controlled run's inputs
    assert ds.attrs["control_actuator"] == "f_ac1"
