"""Objective and constraint terms: the registry, the grammar, values against the model's own
modes and responses, margins."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_cell_model

from activemount.design.sensitivity import design_point
from activemount.design.terms import TERMS, Term, parse_goal
from activemount.errors import ActivemountError

from .conftest import central5, step


def _point(model, names=("k_em1z",)):
    k = model.kernels
    return design_point(k, model.params.array(), [k.PARAM_NAMES.index(n) for n in names])


def test_registry_maps_names_to_classes():
    assert set(TERMS) >= {"decoupling", "frequency", "band", "separation", "below", "above",
                          "rms", "order", "tra"}
    assert all(issubclass(c, Term) and c.name == n for n, c in TERMS.items())


def test_decoupling_and_frequency_are_the_info_table(powertrain):
    pt = _point(powertrain)
    modes = powertrain.modal.modes
    ke = np.array([m.kinetic_energy_fraction for m in modes])
    roll, z = powertrain.dofs.index("e_roll"), powertrain.dofs.index("e_z")
    g = parse_goal("decoupling:e_roll+e_z", powertrain, "objective")
    vals, jac = g.term.evaluate(pt)
    np.testing.assert_allclose(vals, [ke[:, roll].max(), ke[:, z].max()], atol=1e-12)
    assert jac.shape == (2, 1)
    assert g.value(vals, jac) == pytest.approx(np.mean(np.abs(1 - vals)))
    f = parse_goal("frequency:3", powertrain, "objective")
    assert f.term.evaluate(pt)[0][0] == pytest.approx(modes[2].freq_hz, rel=1e-12)
    fd = parse_goal("frequency:e_roll", powertrain, "objective")
    assert fd.term.evaluate(pt)[0][0] == pytest.approx(
        modes[int(np.argmax(ke[:, roll]))].freq_hz, rel=1e-12)


def test_placement_margins(powertrain):
    pt = _point(powertrain)
    freq = np.array([m.freq_hz for m in powertrain.modal.modes])
    band = parse_goal("band:6:18:1-6", powertrain, "constraint")
    g, dg = band.margins(*band.term.evaluate(pt))
    np.testing.assert_allclose(g, np.concatenate([freq[:6] - 6, 18 - freq[:6]]), rtol=1e-12)
    sep = parse_goal("separation:1.5:1+2+3", powertrain, "constraint")
    g, _ = sep.margins(*sep.term.evaluate(pt))
    np.testing.assert_allclose(g, np.diff(freq[:3]) - 1.5, rtol=1e-10)
    below = parse_goal("below:25:all", powertrain, "objective")
    v = np.minimum(25 - freq, 0)
    assert below.value(*below.term.evaluate(pt)) == pytest.approx(np.sum(v**2), rel=1e-12)
    above = parse_goal("above:1", powertrain, "constraint")
    assert np.all(above.margins(*above.term.evaluate(pt))[0] > 0)


def test_rms_is_the_frequency_response_of_the_input(powertrain):
    pt = _point(powertrain)
    g = parse_goal("rms:em1_subframe_z+b1_subframe_z:5:50:7@T_eng", powertrain, "objective")
    vals, _ = g.term.evaluate(pt)
    fr = powertrain.frequency_response(freq=np.linspace(5, 50, 7), force=0.0,
                                       controls={"T_eng": 1.0})
    cols = [powertrain.outputs.index(o) for o in ("em1_subframe_z", "b1_subframe_z")]
    assert vals[0] == pytest.approx(np.sqrt(np.mean(np.abs(fr.y1[:, cols]) ** 2)), rel=1e-10)


def test_order_is_the_rms_at_order_frequencies(powertrain):
    pt = _point(powertrain)
    order = parse_goal("order:b1_subframe_z:2:1000:6000:11@F_unb", powertrain, "objective")
    rms = parse_goal("rms:b1_subframe_z:33.3333333333333333:200:11@F_unb", powertrain,
                     "objective")
    np.testing.assert_allclose(order.term.omega, 2 * np.pi * 2 * np.linspace(1000, 6000, 11)
                               / 60, rtol=1e-15)
    (a, ja), (b, jb) = order.term.evaluate(pt), rms.term.evaluate(pt)
    np.testing.assert_allclose(a, b, rtol=1e-12)
    np.testing.assert_allclose(ja, jb, rtol=1e-10)


def test_torque_roll_axis_alignment(powertrain):
    """|cos| between the roll mode's rotation and J^-1 t / |J^-1 t| (rigid_bodies), and its
    derivative (inertias and a position) against five-point differences to 1e-6."""
    names = ["J_exx", "J_ezx", "k_em1z", "x_em1"]
    k = powertrain.kernels
    idx = [k.PARAM_NAMES.index(n) for n in names]
    g = parse_goal("tra:e_roll", powertrain, "objective")
    p0 = powertrain.params.array()
    vals, jac = g.term.evaluate(design_point(k, p0, idx))
    rb = powertrain.rigid_bodies()[0]
    ke = np.array([m.kinetic_energy_fraction for m in powertrain.modal.modes])
    mode = powertrain.modal.modes[int(np.argmax(ke[:, powertrain.dofs.index("e_roll")]))]
    th = mode.shape[[powertrain.dofs.index(d) for d in rb.dofs[3:]]]
    assert vals[0] == pytest.approx(abs(th @ rb.torque_roll_axis) / np.linalg.norm(th),
                                    rel=1e-12)
    for a, j in enumerate(idx):
        def f(x, j=j):
            p = p0.copy()
            p[j] = x
            return g.term.evaluate(design_point(k, p, idx))[0][0]

        fd = central5(f, p0[j], 1e-4 * abs(p0[j]))
        assert abs(fd - jac[0, a]) <= 1e-6 * np.abs(jac).max(), names[a]
    with pytest.raises(ActivemountError, match="not the roll DOF"):
        parse_goal("tra:e_pitch", powertrain, "objective")


def test_constraint_comparisons(powertrain):
    pt = _point(powertrain)
    ge = parse_goal("decoupling:e_roll>=0.9", powertrain, "constraint")
    le = parse_goal("frequency:1<=7.5", powertrain, "constraint")
    (v1, j1), (v2, j2) = ge.term.evaluate(pt), le.term.evaluate(pt)
    assert ge.margins(v1, j1)[0][0] == pytest.approx(v1[0] - 0.9)
    assert le.margins(v2, j2)[0][0] == pytest.approx(7.5 - v2[0])
    assert ge.spec == "decoupling:e_roll>=0.9"


@pytest.mark.parametrize("spec,role,match", [
    ("nope:1", "objective", "unknown term 'nope'"),
    ("decoupling", "objective", "expected decoupling:DOF"),
    ("band:18:6", "constraint", "need 0 <= LO < HI"),
    ("band:6:18>=1", "constraint", "a constraint by itself"),
    ("band:x:18", "constraint", "must be a number"),
    ("frequency:1+2", "objective", "takes one mode"),
    ("frequency:99", "objective", "outside 1..12"),
    ("rms:em1_subframe_z:5:50:7@nope", "objective", "unknown input"),
    ("decoupling:e_roll>=x", "constraint", "must be a number"),
    ("order:b1_subframe_z:2:1000:6000", "objective", "expected order:"),
    ("order:b1_subframe_z:-2:1000:6000:5", "objective", "ORDER must be > 0"),
])
def test_bad_specs(powertrain, spec, role, match):
    with pytest.raises(ActivemountError, match=match) as exc:
        parse_goal(spec, powertrain, role)
    assert str(exc.value).startswith(f"{role}:")


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("outputs", ["lc_rear+lc_total", "eng_az"])
def test_rms_of_forces_and_accelerations_includes_the_rate_parts(outputs, seed):
    """The rms term on load cells (stiffness, damping and the actuator-free rate parts) and an
    acceleration of the load-cell file at seeded random parameters: its value is the model's
    frequency response (which adds (i w Lv - w^2 La) x + Du u; round-off, 1e-10), and its
    gradient in a stiffness, two dampings, a mass and a position matches five-point
    differences to 1e-6 relative (truncation O(h^4) with h = 1e-3 of the value, 1e-4 m)."""
    model = load_cell_model(seed)
    names = ["k_r", "c_r", "c_f", "m_e", "a"]
    k = model.kernels
    idx = [k.PARAM_NAMES.index(n) for n in names]
    g = parse_goal(f"rms:{outputs}:5:90:9", model, "objective")
    assert g.term.rated
    p0 = model.params.array()
    vals, jac = g.term.evaluate(design_point(k, p0, idx))
    fr = model.frequency_response(freq=np.linspace(5, 90, 9), force=0.0,
                                  controls={"F_eng": 1.0})
    cols = [model.outputs.index(o) for o in outputs.split("+")]
    assert vals[0] == pytest.approx(np.sqrt(np.mean(np.abs(fr.y1[:, cols]) ** 2)), rel=1e-10)
    for j, name in enumerate(names):
        i = idx[j]

        def f(x, i=i):
            p = p0.copy()
            p[i] = x
            return g.term.evaluate(design_point(k, p, idx))[0][0]

        fd = central5(f, p0[i], step(model, name, p0[i]))
        assert jac[0, j] == pytest.approx(fd, rel=1e-6)
    with pytest.raises(ActivemountError, match="have different units"):
        parse_goal("rms:lc_rear+sub_z:5:90:9", model, "objective")
