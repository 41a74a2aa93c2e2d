"""rigid_body: the numpy maths on modes and geometry (energy fractions, damped poles, the
motion of points, the sketch's geometry), checked on small independent cases."""

from types import SimpleNamespace

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.rigid_body import (
    damped_modes,
    dof_motion,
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
