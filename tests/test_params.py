"""Parameters: Table 1 in SI, unit strings, validation messages."""

import math
import types

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.params import default_parameters, to_si


def test_table1_in_si():
    p = am.Model("paper").params
    expected = {"m_1": 1.721, "m_ac1": 0.075, "I_1": 33.402e-3, "I_2": 18.070e-3,
                "k_m1z": 5.46e6, "k_m2zx": 0.5e6, "k_b1z": 0.42e6, "c_m3z": 64.0,
                "l_s1": 50.686e-3, "l_s2": 179.314e-3, "l_r4": 0.2, "d": 0.05, "k_m3x": 0.0}
    for name, value in expected.items():
        assert p[name] == pytest.approx(value, rel=1e-12, abs=0.0), name


@pytest.mark.parametrize("text,kind,si", [
    ("5.46 kN/mm", "stiffness", 5.46e6),
    ("33.402 g*m**2", "inertia", 33.402e-3),
    ("22 N*s/m", "damping", 22.0),
    ("50 mm", "length", 0.05),
    ("1500 g", "mass", 1.5),
    ("2.5", "mass", 2.5),
    (3, "length", 3.0),
])
def test_to_si(text, kind, si):
    assert to_si(text, kind, "x") == pytest.approx(si, rel=1e-12)


@pytest.mark.parametrize("text,kind,needle", [
    ("3 parsecs", "mass", "not a mass"),
    ("5 kg", "stiffness", "not a stiffness"),
    ("inf", "length", "not finite"),
    ("12 bogons", "mass", "cannot read"),
    (True, "mass", "expected a number"),
])
def test_to_si_errors_name_the_field(text, kind, needle):
    with pytest.raises(ActivemountError) as exc:
        to_si(text, kind, "--set m_1")
    msg = str(exc.value)
    assert needle in msg and msg.startswith("--set m_1") and "\n" not in msg


def test_replace_validates_and_suggests():
    p = am.Model("paper-5dof").params
    q = p.replace({"k_m1z": "6 kN/mm"}, m_1=2.0)
    assert q["k_m1z"] == pytest.approx(6e6) and q["m_1"] == 2.0 and p["m_1"] == 1.721
    with pytest.raises(ActivemountError, match="did you mean 'l_s2'"):
        p.replace(l_s22=0.1)
    with pytest.raises(ActivemountError, match="must be > 0"):
        p.replace(m_2=0)
    with pytest.raises(ActivemountError, match=">= 0"):
        p.replace(k_b1z=-1.0)


def test_coupling_terms_may_be_negative():
    p = am.Model("paper").params.replace(k_m2zx="-0.2 kN/mm", c_m2zx=-50)
    assert p["k_m2zx"] == pytest.approx(-2e5) and p["c_m2zx"] == -50.0


def test_unit_strings_still_convert(capsys):
    p = am.params.to_si("1.8 g*m**2", "inertia", "I_1")
    assert p == pytest.approx(1.8e-3, rel=1e-15)
    assert am.params.to_si("5 kN/mm", "stiffness", "k") == 5e6
    assert am.params.to_si("2*10**3 N/m", "stiffness", "k") == 2000.0


def _namespace(model, **extra):
    k = model.kernels
    return types.SimpleNamespace(TOPOLOGY=k.TOPOLOGY, PARAM_NAMES=k.PARAM_NAMES,
                                 PARAM_KINDS=k.PARAM_KINDS, **extra)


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
