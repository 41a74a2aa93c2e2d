"""activemount.views: the helpers of the result objects' views (JSON floats, xarray, pandas
missing in one line)."""

import math
import sys

import numpy as np
import pytest

import activemount as am
from activemount.adaptive import run_adaptive
from activemount.control.least_squares import least_squares_control
from activemount.control.zeroing import zeroing_sweep
from activemount.errors import ActivemountError
from activemount.studies.hong2024.adaptive import adaptive_algorithm
from activemount.studies.hong2024.cases import run_cases
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings


def test_cases_sweep_ls_adaptive_to_xarray(m5):
    cases = run_cases(m5, 400.0, 10.0)
    ds = cases.to_xarray()
    assert ds["rms_after"].dims == ("case", "output") and ds["case"].values.tolist() == [1, 2,
                                                                                          3, 4]
    assert ds["target"].sel(case=4).item() == "P5_vert"
    assert ds["force"].sel(case=2).item() == cases[1].control.force
    sw = zeroing_sweep(m5, "P1", [300.0, 400.0]).to_xarray()
    assert sw["rms_after"].dims == ("freq_hz", "output") and sw["force"].attrs["units"] == "N"
    ls = least_squares_control(am.Model("both-active"), 400.0, ("P1", "P4")).to_xarray()
    assert ls["force"].dims == ("actuator",) and list(ls["actuator"].values) == ["f_ac1",
                                                                                   "f_ac2"]
    assert ls["weight"].sel(output="P2").item() == 0.0
    r = run_adaptive(m5, signals.sine(10.0, 400.0), adaptive_algorithm("nlms"),
                     RunSettings(duration=0.2, fs=15000.0, window=(0.15, 0.2)))
    ad = r.to_xarray()
    assert ad["y_after"].dims == ("time", "output") and ad["error"].dims == ("time", "sensor")
    assert ad["weights"].dims == ("actuator", "component", "tap")
    assert ad["component"].values.tolist() == [400.0]


def test_to_pandas_without_pandas_is_one_line(m5, monkeypatch):
    fr = m5.frequency_response(freq=[400.0])
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas -> ImportError
    with pytest.raises(ActivemountError, match="to_pandas: needs pandas"):
        fr.to_pandas()


def test_json_float_helper():
    from activemount.views import json_float

    assert json_float(math.inf) is None and json_float(float("nan")) is None
    assert json_float(np.float64(2.5)) == 2.5 and type(json_float(np.float64(2.5))) is float
