"""Design variables: log space for positive kinds, the unit box, bounds and patterns."""

from __future__ import annotations

import math

import pytest

from activemount.design.variables import design_variables, expand_vary, parameter_vector
from activemount.errors import ActivemountError

from .conftest import central5


def test_log_space_for_positive_kinds_and_linear_for_lengths(block):
    v = design_variables(block.params, ["k_fp", "a_f", "alpha"],
                         {"a_f": (0.2, 0.4), "alpha": (0.1, 1.0)}, 4.0)
    k, a, al = v
    assert k.log and not a.log and not al.log
    assert (k.lo, k.hi) == pytest.approx((block.params["k_fp"] / 4, block.params["k_fp"] * 4))
    # the geometric middle of a log variable, the arithmetic one of a linear one
    assert k.value(0.5) == pytest.approx(math.sqrt(k.lo * k.hi), rel=1e-12)
    assert a.value(0.5) == pytest.approx(0.3, rel=1e-12)
    for var in v:
        for u in (0.0, 0.3, 1.0):
            assert var.coordinate(var.value(u)) == pytest.approx(u, abs=1e-12)
            if 0 < u < 1:
                fd = central5(var.value, u, 1e-3)
                assert var.derivative(u) == pytest.approx(fd, rel=1e-9)


def test_a_zero_lower_bound_of_a_stiffness_is_linear(block):
    (v,) = design_variables(block.params, ["k_x"], {"k_x": (0.0, 2e5)}, 4.0)
    assert not v.log and v.value(0.0) == 0.0


def test_parameter_vector_places_the_varied_values(block):
    v = design_variables(block.params, ["k_fp", "m"], {}, 2.0)
    p = parameter_vector(block.params, v, [0.0, 1.0])
    names = block.params.names
    assert p[names.index("k_fp")] == pytest.approx(block.params["k_fp"] / 2)
    assert p[names.index("m")] == pytest.approx(block.params["m"] * 2)
    assert p[names.index("h")] == block.params["h"]


def test_patterns_expand_in_order_once(powertrain):
    names = expand_vary("k_em1*,k_em1z,c_b?", powertrain.params)
    assert names == ["k_em1x", "k_em1y", "k_em1z", "c_bx", "c_by", "c_bz"]


@pytest.mark.parametrize("vary,bounds,match", [
    ("", {}, "vary: give the parameters"),
    ("k_em9*", {}, "matches no parameter"),
    ("k_em1", {}, r"unknown parameter 'k_em1' \(did you mean"),
    ("k_em1z", {"k_em2z": (1.0, 2.0)}, "not in `vary`"),
    ("k_em1z", {"k_em1z": (2.0, 1.0)}, "need LO < HI"),
    ("k_em1z", {"k_em1z": (-1.0, 1.0)}, "k_em1z"),
    ("x_em1", {}, "a length has no default range"),
])
def test_bad_variables(powertrain, vary, bounds, match):
    with pytest.raises(ActivemountError, match=match):
        design_variables(powertrain.params, expand_vary(vary, powertrain.params), bounds, 4.0)
