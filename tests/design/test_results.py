"""DesignResult: the JSON document, the --params file it writes (read back), the plot."""

from __future__ import annotations

import json

import numpy as np
import pytest

from activemount import Model
from activemount.design import DesignSettings, optimize


@pytest.fixture(scope="module")
def result(block):
    return optimize(block, DesignSettings(vary="k_rp,k_rq", objectives="decoupling:z_b",
                                          constraints=("band:3:40", "frequency:1>=4"),
                                          starts=2))


def test_document(result, block):
    d = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert d["topology"] == "design-block"
    assert d["topology_file"] == block.topology_file["topology_file"]
    assert set(d["parameters"]) == {"k_rp", "k_rq"}
    for name, e in d["parameters"].items():
        assert e["initial"] == block.params[name] and e["unit"] == "N/m"
        assert e["lower"] <= e["value"] <= e["upper"]
    obj = d["objectives"]["decoupling:z_b"]
    assert obj["after"] <= obj["before"]
    assert d["constraints"]["satisfied"] is True
    assert d["constraints"]["band:3:40"]["satisfied"] is True
    assert len(d["modes"]) == 6
    for m in d["modes"]:
        assert sum(m["kinetic_energy"].values()) == pytest.approx(1.0, abs=1e-12)
    assert d["iterations"] > 0 and d["evaluations"] >= d["iterations"]


def test_write_params_round_trip(result, block, tmp_path):
    path = result.write_params(tmp_path / "design.toml")
    again = Model(block.source, block.params.with_file(path))
    for n, v in result.values.items():
        assert again.params[n] == v
    np.testing.assert_allclose([m.freq_hz for m in again.modal.modes],
                               result.modes_after[0], rtol=1e-12)


def test_plot(result, tmp_path):
    pr = result.plot(save=tmp_path / "d.png")
    assert (tmp_path / "d.png").stat().st_size > 0
    assert pr.axes.size == 3 and len(pr.info["images"]) == 2
