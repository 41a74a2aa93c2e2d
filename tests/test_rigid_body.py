"""rigid_body: the numpy maths on modes and geometry (energy fractions, damped poles, the
motion of points, the sketch's geometry), checked on small independent cases."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import P3D

import activemount as am
from activemount import Model
from activemount.errors import ActivemountError
from activemount.rigid_body import (
    damped_modes,
    dof_motion,
    element_matrices,
    geometry_arrays,
    is_rotation,
    kinetic_energy_fractions,
    sketch_geometry,
)


def test_energy_fractions_sum_to_one_and_a_decoupled_mode_is_one_dof():
    M = np.diag([2.0, 3.0])
    e = kinetic_energy_fractions(M, np.array([[1.0, 0.0], [1.0, 1.0]]))
    np.testing.assert_allclose(e, [[1.0, 0.0], [0.4, 0.6]])


def test_damped_modes_of_one_oscillator():
    m, c, k = 2.0, 0.4, 800.0
    pole, f_d, zeta = damped_modes(np.array([[m]]), np.array([[c]]), np.array([[k]]),
                                   np.array([[1.0]]))
    wn = np.sqrt(k / m)
    assert zeta[0] == pytest.approx(c / (2 * np.sqrt(k * m)), rel=1e-12)
    assert f_d[0] == pytest.approx(wn * np.sqrt(1 - zeta[0] ** 2) / (2 * np.pi), rel=1e-12)
    assert pole[0].imag > 0


def test_a_rotation_moves_a_point_by_theta_cross_r():
    k = SimpleNamespace(POINT_NAMES=("p",), POINT_BODY=("b",), NDOF=3,
                        DOF_BODY=("b", "b", "b"), DOF_AXIS=("z", "pitch", "yaw"))
    U = dof_motion(SimpleNamespace(kernels=k), {"p": np.array([0.5, 0.2, 0.0])})["p"]
    np.testing.assert_allclose(U[:, 0], [0, 0, 1])
    np.testing.assert_allclose(U[:, 1], np.cross([0, 1, 0], [0.5, 0.2, 0.0]))
    np.testing.assert_allclose(U[:, 2], np.cross([0, 0, 1], [0.5, 0.2, 0.0]))
    assert is_rotation("roll") and not is_rotation("x")


def test_sketch_geometry_of_a_shipped_model_and_of_a_module_without_geometry():
    m = am.Model("paper-5dof")
    offsets, axes, dirs = geometry_arrays(m)
    geo = sketch_geometry(m)
    assert set(geo.points) == set(offsets) and axes.shape == (len(geo.elements), 3, 3)
    assert dirs.shape == (len(geo.loads), 3)
    for p, body in geo.point_body.items():
        np.testing.assert_allclose(geo.points[p] - geo.origin[body], offsets[p])
    bare = SimpleNamespace(kernels=SimpleNamespace(), topology="bare")
    with pytest.raises(ActivemountError, match="^topology bare: its generated module has no "
                                               "geometry"):
        sketch_geometry(bare)


def test_torque_roll_axis_decoupling_and_damped_poles():
    m = Model(P3D)
    engine, sub = m.rigid_bodies()
    assert engine.body == "engine" and engine.torque_source == "T_eng"
    J = m.M[3:6, 3:6]
    tra = np.linalg.solve(J, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(engine.torque_roll_axis, tra / np.linalg.norm(tra), rtol=1e-12)
    # the value the topology file quotes for the Jeong & Singh tensor
    np.testing.assert_allclose(engine.torque_roll_axis, [0.9921, 0.0348, -0.1204], atol=1e-4)
    # no torque input acts on the subframe: no torque roll axis (not the x axis by default)
    assert sub.torque_source is None and sub.torque_axis is None
    assert sub.torque_roll_axis is None and sub.to_dict()["torque_roll_axis"] is None
    modal = m.modal
    ke = np.array([mo.kinetic_energy_fraction for mo in modal.modes])
    np.testing.assert_allclose(ke.sum(axis=1), 1.0, rtol=1e-12)
    # every damped pole belongs to the state matrix's spectrum, one per mode
    n = 12
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(m.M, m.K), -np.linalg.solve(m.M, m.C)]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    got = np.sort([mo.damped_freq_hz for mo in modal.modes])
    np.testing.assert_allclose(got, np.sort(lam.imag / (2 * np.pi)), rtol=1e-9)
    for mo in modal.modes:
        j = np.argmin(np.abs(lam.imag / (2 * np.pi) - mo.damped_freq_hz))
        assert abs(mo.pole_damping_ratio + lam[j].real / abs(lam[j])) < 1e-9


def test_geometry_kernel_agrees_with_the_output_rows(p3d):
    """Independent check of the generated geometry: every ux/uy/uz(point) row of L is the
    point's [I, -skew(r)] row for the offset r the geometry kernel gives."""
    geo = sketch_geometry(p3d)
    k = p3d.kernels
    L = p3d.L
    for j, (name, pts, kind) in enumerate(zip(k.OUTPUT_NAMES, k.OUTPUT_POINTS, k.OUTPUT_KINDS,
                                              strict=True)):
        if kind != "displacement":  # a transmitted force names elements, not points
            continue
        (pt,) = pts
        body = geo.point_body[pt]
        r = geo.points[pt] - geo.origin[body]
        axis = "xyz".index(name[-1])
        skew = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        want = np.concatenate([np.eye(3)[axis], -skew[axis]])
        cols = [i for i, b in enumerate(k.DOF_BODY) if b == body]
        np.testing.assert_allclose(L[j, cols], want, atol=1e-12)


PLANAR = ("paper-5dof", "paper", "both-active")


def _element_sum(model):
    """sum over elements of G^T k_e G (and c_e) from the sketch's per-element matrices."""
    k = model.kernels
    offsets, axes, _ = geometry_arrays(model)
    motion = dof_motion(model, offsets)
    zero = np.zeros((3, k.NDOF))
    KC = np.zeros((2, k.NDOF, k.NDOF))
    for (a, b), R, m in zip(k.ELEMENT_POINTS, axes, element_matrices(model, offsets, axes),
                            strict=True):
        G = R @ (motion.get(a, zero) - motion.get(b, zero))
        KC += np.einsum("ri,wrs,sj->wij", G, m, G)
    return KC


@pytest.mark.parametrize("name", [*PLANAR, "powertrain-3d"])
def test_element_matrices_rebuild_k_and_c(name):
    """The stiffness and damping the sketch attributes to each element add up to the model's
    K and C (seeded random stiffness and damping values, so no cancellation hides a wrong
    attribution): an independent check of the attribution by sensitivities.  Tolerance 1e-9
    of the largest entry: the least-squares fits are exact up to rounding."""
    base = am.Model(name)
    rng = np.random.default_rng(7)
    kinds = base.params.kinds
    over = {n: base.params[n] * rng.uniform(0.5, 2.0) + (1e3 if "stiff" in kinds[n] else 1.0)
            for n in base.params if "stiffness" in kinds[n] or "damping" in kinds[n]}
    model = base.with_params(**over)
    K, C = _element_sum(model)
    assert np.max(np.abs(K - model.K)) <= 1e-9 * np.max(np.abs(model.K))
    assert np.max(np.abs(C - model.C)) <= 1e-9 * np.max(np.abs(model.C))


def test_torque_roll_axis_only_where_a_torque_input_acts(cli, tr4cyl):
    """tr4cyl: T_roll is a moment about x on the powertrain; the cradle has no torque input,
    so no torque roll axis (not a default (1, 0, 0))."""
    from conftest import TR4CYL

    pt, cradle = tr4cyl.rigid_bodies()
    assert (pt.body, pt.torque_source, cradle.body) == ("powertrain", "T_roll", "cradle")
    J = tr4cyl.M[3:6, 3:6]
    tra = np.linalg.solve(J, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(pt.torque_roll_axis, tra / np.linalg.norm(tra), rtol=1e-12)
    assert cradle.torque_roll_axis is None and cradle.torque_axis is None
    code, out, err = cli("info", "-t", TR4CYL)
    assert code == 0, err
    assert "body cradle: no torque input acts on it (no torque roll axis)" in out
    assert out.count("torque roll axis J⁻¹t") == 1
