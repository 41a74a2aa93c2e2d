"""The ``model`` of an element's axes in a topology file: hysteretic, fractional and
hydraulic axes read, derived by energy, and every bad input a one-line error (exit 2)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import sympy as sp
from conftest import edit

from derivation.model import derive
from derivation.topology import TopologyError, load_topology

HYST = edit('kz = "k"', 'kz = "k"\nmodel = { z = "hysteretic" }\netaz = "eta"',
            edit('k = { kind = "stiffness", default = "100 N/mm" }',
                 'k = { kind = "stiffness", default = "100 N/mm" }\n'
                 'eta = { kind = "loss_factor", default = 0.2 }\n'
                 'alpha = { kind = "fractional_order", default = 0.5 }\n'
                 'cf = { kind = "fractional_damping", default = 300.0 }\n'
                 'mt = { kind = "mass", default = 0.1 }\n'
                 'Rt = { kind = "damping", default = 20.0 }\n'
                 'Ap = { kind = "area", default = "30 cm**2" }\n'
                 'At = { kind = "area", default = "1 cm**2" }\n'
                 'C1 = { kind = "compliance", default = 3e-11 }\n'
                 'C2 = { kind = "compliance", default = 2e-9 }'))
FRAC = edit('kx = "k"', 'kx = "k"\ncx = "cf"\nalphax = "alpha"',
            edit('model = { z = "hysteretic" }', 'model = { z = "hysteretic", x = "fractional" }',
                 HYST))
HYDRO = edit('model = { z = "hysteretic" }\netaz = "eta"',
             'model = { z = "hydraulic" }\nhydraulic = { mass = "mt", resistance = "Rt", '
             'pumping_area = "Ap", track_area = "At", upper_compliance = "C1", '
             'lower_compliance = "C2" }', HYST)


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "t.toml"
    path.write_text(text)
    return path


def test_hysteretic_axis_keeps_k_and_records_eta(tmp_path):
    model = derive(load_topology(write(tmp_path, HYST)))
    (name, axis, code, k, eta, _), = model.fdep.axes
    assert (name, axis, code) == ("mount", 2, 1) and str(k) == "k" and str(eta) == "eta"
    assert model.K[2, 2] == sp.Symbol("k", real=True)  # k stays in K
    assert not model.closed_form_feasible  # the closed forms are rational in omega


def test_fractional_axis_takes_its_c_out_of_the_damping(tmp_path):
    model = derive(load_topology(write(tmp_path, FRAC)))
    codes = {a[1]: a[2] for a in model.fdep.axes}
    assert codes == {0: 2, 2: 1}
    assert model.C.is_zero_matrix  # cx is the fractional coefficient, not a dashpot


def test_hydraulic_fluid_is_derived_by_energy(tmp_path):
    """K on (ez, track) is the Hessian of V = 1/2 (Ap d - At xt)^2 / C1 + 1/2 (At xt)^2 / C2
    plus the rubber, M and C the track's mass and resistance."""
    model = derive(load_topology(write(tmp_path, HYDRO)))
    names = [str(q) for q in model.q]
    assert names[-1] == "mount_track"
    S = {n: sp.Symbol(n, real=True) for n in ("k", "Ap", "At", "C1", "C2", "mt", "Rt")}
    d, xt = sp.symbols("d xt")
    V = (S["k"] * d**2 / 2 + (S["Ap"] * d - S["At"] * xt) ** 2 / (2 * S["C1"])
         + (S["At"] * xt) ** 2 / (2 * S["C2"]))
    i, t = names.index("ez"), names.index("mount_track")
    for (r, c), (a, b) in {(i, i): (d, d), (i, t): (d, xt), (t, t): (xt, xt)}.items():
        assert sp.simplify(model.K[r, c] - sp.diff(V, a, b)) == 0
    assert model.M[t, t] == S["mt"] and model.C[t, t] == S["Rt"]


@pytest.mark.parametrize(("old", "new", "text", "match"), [
    ('eta = { kind = "loss_factor", default = 0.2 }',
     'eta = { kind = "loss_factor", default = -0.2 }', HYST, "eta.*>= 0"),
    ('alpha = { kind = "fractional_order", default = 0.5 }',
     'alpha = { kind = "fractional_order", default = 1.5 }', FRAC, "alpha.*0, 1"),
    ('alpha = { kind = "fractional_order", default = 0.5 }',
     'alpha = { kind = "fractional_order", default = 0.0 }', FRAC, "alpha.*0, 1"),
    ('C1 = { kind = "compliance", default = 3e-11 }',
     'C1 = { kind = "compliance", default = -3e-11 }', HYDRO, "C1.*> 0"),
    ('C2 = { kind = "compliance", default = 2e-9 }',
     'C2 = { kind = "compliance", default = 0 }', HYDRO, "C2.*> 0"),
    ('etaz = "eta"', 'etaz = "eta"\nalphaz = "alpha"', HYST, "alphaz: only a fractional"),
    ('model = { z = "hysteretic" }', 'model = { z = "viscoelastic" }', HYST,
     "unknown element model"),
    ('etaz = "eta"', '', HYST, "missing etaz"),
    ('upper_compliance = "C1", ', '', HYDRO, "missing upper_compliance"),
    ('upper_compliance = "C1"', 'upper_compliance = "At"', HYDRO, "At is a area"),
    ('model = { z = "hysteretic" }', 'model = "hydraulic"', HYST, "names its axis"),
])
def test_bad_model_input_is_a_one_line_error(tmp_path, old, new, text, match):
    path = write(tmp_path, edit(old, new, text))
    with pytest.raises(TopologyError, match=match) as exc:
        load_topology(path)
    assert "\n" not in str(exc.value)


def test_bad_model_input_exits_2_with_one_line(tmp_path):
    path = write(tmp_path, edit('C1 = { kind = "compliance", default = 3e-11 }',
                                'C1 = { kind = "compliance", default = -1.0 }', HYDRO))
    run = subprocess.run([sys.executable, "-m", "derivation", "render", str(path)],
                         capture_output=True, text=True, check=False)
    assert run.returncode == 2 and run.stdout == ""
    assert len(run.stderr.strip().splitlines()) == 1 and "C1" in run.stderr
