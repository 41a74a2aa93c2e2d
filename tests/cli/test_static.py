"""The ``static`` command (activemount.cli.static)."""

from __future__ import annotations

import json

import pytest
from conftest import LOAD_CELL

from activemount import Model
from activemount.model.static import STANDARD_GRAVITY


def test_static_json(cli):
    code, out, err = cli("static", "-t", "powertrain-3d", "--gravity", "--drive",
                         "T_eng=150 N*m", "--json")
    assert code == 0, err
    doc = json.loads(out)
    m = Model("powertrain-3d")
    w = (m.params["m_e"] + m.params["m_s"]) * STANDARD_GRAVITY
    assert doc["gravity"]["direction"] == "-z" and doc["drives"] == {"T_eng": 150.0}
    assert doc["outputs"]["body_force_z"]["unit"] == "N"
    assert doc["outputs"]["body_force_z"]["value"] == pytest.approx(-w, rel=1e-10)
    assert set(doc["elements"]) == set(m.kernels.ELEMENT_NAMES)
    assert doc["dofs"]["e_roll"]["deg"] > 0


def test_static_table(cli):
    code, out, _ = cli("static", "-t", "powertrain-3d", "--gravity")
    assert code == 0 and "gravity: 9.80665 m/s^2 along -z" in out and "em1" in out


@pytest.mark.parametrize("argv,msg", [
    (("--drive", "Q=3"), "--drive: unknown input 'Q'"),
    (("--drive", "W"), "--drive: expected NAME=VALUE"),
    (("--gravity",), "--topology: the stiffness matrix is singular"),
])
def test_static_errors(cli, argv, msg):
    code, out, err = cli("static", "-t", "paper", *argv)
    assert code == 2 and out == ""
    assert msg in err and len(err.strip().splitlines()) == 1


def test_static_uses_the_declared_gravity(cli):
    """A topology file's ``gravity`` key is --gravity's direction, said in the output;
    --gravity-direction overrides it."""
    code, out, _ = cli("static", "-t", LOAD_CELL, "--gravity")
    assert code == 0 and "along -z (topology axes; declared by the topology file)" in out
    code, out, _ = cli("static", "-t", LOAD_CELL, "--gravity", "--gravity-direction", "+z",
                       "--json")
    assert code == 0
    assert json.loads(out)["gravity"] | {"vector": None} == {
        "direction": "+z", "vector": None, "g_m_s2": STANDARD_GRAVITY, "source": "given"}
