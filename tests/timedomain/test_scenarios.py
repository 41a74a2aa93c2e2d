"""activemount.timedomain.scenarios: an excitation with a force zeroing any linear position, its
JSON (`simulate`'s) and xarray views."""

from pathlib import Path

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


def test_simulate_gives_forces_in_newtons_and_accelerations_in_m_s2(cli):
    """A user file with load cells and an acceleration output: the steady-state RMS of the
    transmitted forces [N] and the acceleration [m/s²] from the time simulation equal the
    phasor RMS |y1|/sqrt 2 (measured <= 2.0e-10 over the last 0.5 s of a 12 s run, 9e-5 after
    4 s: the start-up transient's remainder; 1e-8 allowed), lengths stay in µm, and the
    table has a unit column."""
    path = str(Path(__file__).parents[1] / "data" / "load_cell.toml")
    m = am.Model(path)
    sc = run_scenario(m, signals.sine(25.0, 30.0),
                      RunSettings(duration=12.0, window=(11.5, 12.0)))
    doc = sc.to_dict()
    assert doc["units"] == {"lc_rear": "N", "lc_front": "N", "lc_total": "N",
                            "eng_az": "m/s^2"}
    y1 = m.frequency_response(freq=30.0, force=25.0).y1[0]
    for n in doc["units"]:
        assert doc["rms_before"][n] == pytest.approx(abs(y1[m.outputs.index(n)]) / np.sqrt(2),
                                                     rel=1e-8)
    assert "sub_z" in doc["rms_before_um"] and "lc_rear" not in doc["rms_before_um"]
    code, out, err = cli("simulate", "-t", path, "--freq", "30", "--duration", "1",
                         "--window", "0.8:1")
    assert code == 0, err
    rows = {ln.split()[0]: ln.split()[1] for ln in out.splitlines()[3:] if ln.strip()}
    assert (rows["lc_rear"], rows["eng_az"], rows["sub_z"]) == ("N", "m/s²", "µm")
