"""derivation.topology.actuators: an actuator's ``force_limit`` read in its input's unit,
recorded as ``INPUT_LIMITS``; a limit <= 0, not finite or of the wrong dimension is a
one-line error naming the field."""

from __future__ import annotations

import pytest
from conftest import BASE, edit

from derivation.model import derive
from derivation.topology import TopologyError, load_topology

ACTUATED = BASE + """
[[actuators]]
name = "f_a"
element = "mount"
direction = "z"
LIMIT
[[actuators]]
name = "m_a"
body = "body"
direction = "y"
MOMENT
"""


def _file(tmp_path, limit="", moment=""):
    path = tmp_path / "t.toml"
    path.write_text(ACTUATED.replace("LIMIT", limit).replace("MOMENT", moment),
                    encoding="utf-8")
    return path


def test_limits_in_si(tmp_path):
    topo = load_topology(_file(tmp_path, 'force_limit = "0.2 kN"', 'force_limit = 15'))
    limits = {ld.name: ld.force_limit for ld in topo.actuators}
    assert limits == {"f_a": pytest.approx(200.0, rel=1e-15), "m_a": 15.0}
    assert topo.excitations[0].force_limit is None
    m = derive(topo)
    assert m.topology.actuators[1].quantity == "moment"


def test_no_limit_is_none(tmp_path):
    topo = load_topology(_file(tmp_path))
    assert [ld.force_limit for ld in topo.actuators] == [None, None]


@pytest.mark.parametrize("limit,needle", [
    ("force_limit = 0", "actuators.f_a.force_limit: must be finite and > 0 N"),
    ("force_limit = -5", "actuators.f_a.force_limit: must be finite and > 0 N"),
    ('force_limit = "3 m"', "actuators.f_a.force_limit"),
    ("force_limit = true", "actuators.f_a.force_limit: expected a number in N"),
    ('force_limit = "lots"', "actuators.f_a.force_limit"),
    ("force_limit = nan", "actuators.f_a.force_limit"),
])
def test_bad_limits(tmp_path, limit, needle):
    with pytest.raises(TopologyError, match=needle) as exc:
        load_topology(_file(tmp_path, limit))
    assert "\n" not in str(exc.value)


def test_an_excitation_takes_no_limit(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(edit('direction = "z"\n[outputs]', 'direction = "z"\nforce_limit = 3\n'
                         '[outputs]'), encoding="utf-8")
    with pytest.raises(TopologyError, match="force_limit"):
        load_topology(path)
