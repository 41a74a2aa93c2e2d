"""Exact eigenvalue, eigenvector, kinetic-energy and receptance derivatives against finite
differences of independent numpy/scipy solves, on seeded random parameters of powertrain-3d
and of a user topology file with an inclination angle.

Tolerance 1e-6 relative (to the largest derivative of each quantity): the five-point
difference with a 1e-3 relative step has truncation error ~h^4 ~ 1e-12 and round-off
~eps/h ~ 1e-13, so 1e-6 leaves a wide margin for the reference and none for a missing term of
the exact formulas (any is O(1) relative).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from activemount.design.sensitivity import (
    design_point,
    modal_sensitivity,
    receptance_sensitivity,
)
from activemount.rigid_body import kinetic_energy_fractions

from .conftest import central5, randomised, step

TOL = 1e-6
#: c_em1z only in the receptance test: damping leaves the undamped modes alone
POWERTRAIN = ["k_em1z", "k_em2x", "k_em3z", "x_em1", "z_em2", "y_em3", "y_sf",
              "z_b1", "m_e", "J_exx", "J_ezx", "m_s"]
BLOCK = ["k_fp", "k_rq", "k_x", "a_f", "h", "half_w", "alpha", "m", "J_yy"]


def _reference(kernels, p):
    """Frequencies and kinetic-energy fractions by scipy.linalg.eigh on the generated M, K
    (the path of Model.modes), ordered by frequency."""
    n = kernels.NDOF
    c = kernels.coefficient_vector(p)
    M = c[kernels.OFF_M:kernels.OFF_M + n * n].reshape(n, n)
    K = c[kernels.OFF_K:kernels.OFF_K + n * n].reshape(n, n)
    lam, phi = sla.eigh(K, M)
    return np.sqrt(lam) / (2 * np.pi), kinetic_energy_fractions(M, phi.T)


def _numpy_receptance(kernels, p, omega, outputs, j):
    """H = L (K - w^2 M + i w C)^-1 B_j by numpy.linalg.solve."""
    n, nin, no = kernels.NDOF, kernels.NINPUT, kernels.NOUTPUT
    c = kernels.coefficient_vector(p)
    M, C, K = (c[o:o + n * n].reshape(n, n) for o in (kernels.OFF_M, kernels.OFF_C,
                                                        kernels.OFF_K))
    B = c[kernels.OFF_B:kernels.OFF_B + n * nin].reshape(n, nin)
    L = c[kernels.OFF_L:kernels.OFF_L + no * n].reshape(no, n)
    return np.array([L[outputs] @ np.linalg.solve(K - w * w * M + 1j * w * C, B[:, j])
                     for w in omega])


@pytest.mark.parametrize("which,names,seed", [("powertrain", POWERTRAIN, 1),
                                              ("powertrain", POWERTRAIN, 2),
                                              ("block", BLOCK, 3)])
def test_modal_derivatives_match_finite_differences(request, which, names, seed):
    model = request.getfixturevalue(which)
    k = model.kernels
    p0 = randomised(model, np.random.default_rng(seed), names)
    idx = [k.PARAM_NAMES.index(n) for n in names]
    ms = design_point(k, p0, idx).modes
    for a, (name, j) in enumerate(zip(names, idx, strict=True)):
        def f(x, j=j):
            p = p0.copy()
            p[j] = x
            fr, ke = _reference(k, p)
            return np.concatenate([fr, ke.ravel()])

        fd = central5(f, p0[j], step(model, name, p0[j]))
        nm = ms.freq_hz.size
        exact_f, exact_e = ms.dfreq_hz[a], ms.dke[a].ravel()
        assert np.max(np.abs(fd[:nm] - exact_f)) <= TOL * np.max(np.abs(exact_f)), name
        assert np.max(np.abs(fd[nm:] - exact_e)) <= TOL * max(np.max(np.abs(exact_e)),
                                                               1e-300), name


@pytest.mark.parametrize("which,names,outputs,seed", [
    ("powertrain", [*POWERTRAIN, "c_em1z"], ["em1_subframe_z", "b2_subframe_x"], 4),
    ("block", BLOCK, ["fr_z", "top_z"], 5)])
def test_receptance_derivatives_match_finite_differences(request, which, names, outputs, seed):
    model = request.getfixturevalue(which)
    k = model.kernels
    p0 = randomised(model, np.random.default_rng(seed), names)
    idx = [k.PARAM_NAMES.index(n) for n in names]
    out = [k.OUTPUT_NAMES.index(o) for o in outputs]
    omega = 2 * np.pi * np.geomspace(3.0, 80.0, 9)
    H, J = receptance_sensitivity(design_point(k, p0, idx), omega, out, 0)
    np.testing.assert_allclose(H, _numpy_receptance(k, p0, omega, out, 0), rtol=1e-10)
    for a, (name, j) in enumerate(zip(names, idx, strict=True)):
        def f(x, j=j):
            p = p0.copy()
            p[j] = x
            return _numpy_receptance(k, p, omega, out, 0)

        fd = central5(f, p0[j], step(model, name, p0[j]))
        assert np.max(np.abs(fd - J[:, :, a])) <= TOL * np.max(np.abs(J[:, :, a])), name


def test_two_dof_closed_form():
    """K = [[k1 + k2, -k2], [-k2, k2]], M = I: the eigenvalue derivatives in closed form."""
    k1, k2 = 3.0, 2.0
    M = np.eye(2)
    K = np.array([[k1 + k2, -k2], [-k2, k2]])
    dK = np.array([[[1.0, 0.0], [0.0, 0.0]]])  # d/dk1
    ms = modal_sensitivity(M, K, np.zeros((1, 2, 2)), dK)
    tr, det = k1 + 2 * k2, k1 * k2
    disc = np.sqrt(tr**2 - 4 * det)
    lam = np.array([(tr - disc) / 2, (tr + disc) / 2])
    dlam = np.array([(1 - (tr - 2 * k2) / disc) / 2, (1 + (tr - 2 * k2) / disc) / 2])
    np.testing.assert_allclose(ms.lam, lam, rtol=1e-13)
    np.testing.assert_allclose(ms.dlam[0], dlam, rtol=1e-12)
    np.testing.assert_allclose(ms.ke.sum(axis=1), 1.0, rtol=1e-13)
    np.testing.assert_allclose(ms.dke.sum(axis=2), 0.0, atol=1e-13)


def test_zero_stiffness_mode_is_an_error():
    with pytest.raises(Exception, match="zero stiffness"):
        modal_sensitivity(np.eye(2), np.diag([1.0, 0.0]), np.zeros((1, 2, 2)),
                          np.zeros((1, 2, 2)))
