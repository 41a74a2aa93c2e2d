"""The static term of a design (activemount.design.static_terms): values against the static
analysis, exact gradients against finite differences, the grammar's errors, and a design
with a static constraint."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_cell_model

from activemount.design import DesignSettings, optimize
from activemount.design.sensitivity import design_point
from activemount.design.terms import parse_goal
from activemount.errors import ActivemountError
from activemount.model.static import StaticLoads, static_analysis

from .conftest import central5, step

NAMES = ["k_f", "k_r", "m_e", "m_s", "a", "b"]
SPEC = "static:d_rear+lc_front+lc_total+e_th:gravity:F_eng=40"


@pytest.mark.parametrize("seed", [2, 3])
def test_static_values_and_gradients(seed):
    """Deflection, load-cell forces and the engine's pitch under gravity (the file's declared
    -z) and a constant force at seeded random parameters: the values are the static
    analysis's (its own solve, round-off, 1e-10), and the gradients in stiffnesses, masses
    and positions (dx/dp = K^-1 (df/dp - dK/dp x), dy/dp through dL/dp) match five-point
    differences to 1e-6 relative (truncation O(h^4), h = 1e-3 of the value or 1e-4 m)."""
    model = load_cell_model(seed)
    k = model.kernels
    idx = [k.PARAM_NAMES.index(n) for n in NAMES]
    g = parse_goal(SPEC, model, "objective")
    p0 = model.params.array()
    vals, jac = g.term.evaluate(design_point(k, p0, idx))
    st = static_analysis(model, StaticLoads(gravity=True, drives={"F_eng": 40.0}))
    ref = [st.outputs["d_rear"][0], st.outputs["lc_front"][0], st.outputs["lc_total"][0],
           st.displacement[k.DOF_NAMES.index("e_th")]]
    np.testing.assert_allclose(vals, ref, rtol=1e-10)
    # the weight goes through the mounts: their total carries the engine's weight + F_eng
    assert st.outputs["lc_total"][0] == pytest.approx(
        -(-model.params["m_e"] * 9.80665 + 40.0), rel=1e-10)
    for j, name in enumerate(NAMES):
        i = idx[j]

        def f(x, i=i):
            p = p0.copy()
            p[i] = x
            return g.term.evaluate(design_point(k, p, idx))[0]

        fd = central5(f, p0[i], step(model, name, p0[i]))
        # a value that does not depend on p (a statically determined force) has derivative
        # 0 and a difference of round-off: the floor is 1e-9 of the value per unit of p
        floor = 1e-9 * np.abs(vals) / abs(p0[i])
        assert np.all(np.abs(jac[:, j] - fd) <= 1e-6 * np.abs(fd) + floor), (name, jac[:, j], fd)


def test_static_objective_is_the_rms_and_errors():
    model = load_cell_model(None)
    g = parse_goal("static:d_rear+sub_z:gravity", model, "objective")
    vals, jac = g.term.evaluate(design_point(model.kernels, model.params.array(), [0]))
    f, df = g.objective(vals, jac)
    assert f == pytest.approx(np.sqrt(np.mean(vals**2)), rel=1e-12)
    assert df == pytest.approx(vals @ jac / (vals.size * f), rel=1e-12)
    for spec, msg in (("static:d_rear", "nothing loads the system"),
                      ("static:eng_az:gravity", "eng_az is a acceleration output"),
                      ("static:lc_rear:f_act=5", "includes the force of a driven input"),
                      ("static:nope:gravity", "unknown output or DOF"),
                      ("static:d_rear:gravity=down", "gravity=down must be one of"),
                      ("static:d_rear:Q=1", "unknown input")):
        with pytest.raises(ActivemountError, match=msg):
            parse_goal(spec, model, "objective")


def test_design_meets_a_static_deflection_limit():
    """Vary the mounts' rates to bring the engine's static sag under gravity within 3 mm
    (from about 6 mm) while keeping the bounce mode high: the constraint is met at the
    returned design, re-checked by the static analysis of the rebuilt model."""
    model = load_cell_model(None)
    st0 = static_analysis(model, StaticLoads(gravity=True))
    sag0 = st0.outputs["eng_front_z"][0]
    assert sag0 < -0.003
    r = optimize(model, DesignSettings(vary=("k_f", "k_r"),
                                       bounds={"k_f": (5e4, 2e6), "k_r": (5e4, 2e6)},
                                       objectives=("min:frequency:1",),
                                       constraints=("static:eng_front_z:gravity>=-0.003",)))
    after = model.with_params(**{n: v["value"] for n, v in r.to_dict()["parameters"].items()})
    sag = static_analysis(after, StaticLoads(gravity=True)).outputs["eng_front_z"][0]
    assert sag >= -0.003 * (1 + 1e-6)
    doc = r.to_dict()["constraints"]
    assert doc["satisfied"] and doc["static:eng_front_z:gravity>=-0.003"]["unit"] == "m"
