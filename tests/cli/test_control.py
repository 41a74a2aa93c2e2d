"""``activemount control`` on a user topology: JSON, text, files, refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from activemount import Model
from activemount.control.problem import ControlSettings, control
from activemount.model.loads import Loads

V4 = Path(__file__).parents[1] / "data" / "v4_cradle.toml"


def test_control_json_is_the_library_result(cli):
    code, out, err = cli("control", "-t", str(V4), "--targets", "m1_z,m2_z", "--drive",
                         "F_2nd", "--drive", "T_roll=50 N*m@90", "--freq", "100", "--json")
    assert code == 0, err
    doc = json.loads(out)
    r = control(Model(str(V4)), 100.0, ControlSettings(
        ("m1_z", "m2_z"), loads=Loads.parse(["F_2nd", "T_roll=50 N*m@90"])))
    assert doc["method"] == "least-squares"
    for a, f in r.forces.items():
        assert np.isclose(doc["actuators"][a]["amplitude_n"], abs(f), rtol=1e-14)
    assert doc["loads"][1] == {"input": "T_roll", "amplitude": 50.0, "unit": "N*m",
                               "phase_deg": 90.0}
    assert set(doc["positions"]) == set(r.outputs)


def test_control_text_grid_and_files(cli, tmp_path):
    code, out, err = cli("control", "-t", str(V4), "--targets", "m1_z")
    assert code == 0, err
    first = out.splitlines()[0]
    assert first.startswith("topology v4-cradle: zeroing of m1_z with f_m1 at 100 Hz; "
                            "loads F_2nd = 10 N")
    csv = tmp_path / "c.csv"
    code, out, err = cli("control", "-t", str(V4), "--targets", "m1_z,m2_z", "--freq",
                         "20:200:6:log", "--out", str(csv))
    assert code == 0, err
    rows = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert rows.shape[0] == 6 and np.all(np.isfinite(rows))
    code, out, err = cli("control", "-t", str(V4), "--targets", "nowhere")
    assert code == 2 and err.count("\n") == 1 and "--targets" in err
