"""activemount.measured.jacobian: model receptances and their parameter derivatives against
numpy solves and central differences, and the generated dc/dp they are built on."""

from pathlib import Path

import numpy as np
import pytest

import activemount as am
from activemount.measured import Measurement, model_frf

from .conftest import numpy_frf, random_params

TOPOLOGIES = ("paper", "paper-5dof", "both-active")


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_coefficient_jacobian_matches_finite_differences(topology):
    """dc/dp of the generated kernel against central differences of ``coefficients``.

    h = 1e-6 |p_i|: truncation O(h^2) ~ 1e-12 relative, round-off ~ eps |c| / h ~ 1e-10 of
    the largest coefficient the parameter touches; tolerance 1e-6 of that scale."""
    m = am.Model(topology)
    k = m.kernels
    rng = np.random.default_rng(7)
    for _ in range(3):
        p = random_params(m, rng)
        dc = np.empty((k.NPARAM, k.NCOEF))
        k.coefficient_jacobian(p, dc)
        c0 = np.empty(k.NCOEF)
        k.coefficients(p, c0)
        for i in range(k.NPARAM):
            h = 1e-6 * abs(p[i])
            cp, cm = np.empty(k.NCOEF), np.empty(k.NCOEF)
            pp, pm = p.copy(), p.copy()
            pp[i] += h
            pm[i] -= h
            k.coefficients(pp, cp)
            k.coefficients(pm, cm)
            fd = (cp - cm) / (2 * h)
            touched = (dc[i] != 0) | (fd != 0)
            if not touched.any():
                continue
            scale = max(np.abs(dc[i]).max(), np.abs(c0[touched]).max() / abs(p[i]))
            assert np.max(np.abs(fd - dc[i])) <= 1e-6 * scale, k.PARAM_NAMES[i]


@pytest.mark.parametrize("topology", ("paper-5dof", "both-active"))
def test_frf_and_jacobian_match_numpy_and_finite_differences(topology):
    """H equals the numpy solve to 1e-12; dH/dp = -Z^-1 dZ/dp Z^-1 B u (+ dB, dL terms)
    equals central differences of H to 1e-5 of each parameter's largest |dH/dp| (h = 1e-6
    |p|: truncation ~1e-12 times the curvature, which near a lightly damped resonance
    reaches ~1e-7; measured worst 1e-6)."""
    m = am.Model(topology)
    rng = np.random.default_rng(3)
    p = random_params(m, rng)
    m = m.with_params(m.params.replace(dict(zip(m.params.names, p, strict=True))))
    chans = (("P1", "W"), ("P4", m.actuators[0]), ("P5_vert", "W"))
    freq = np.geomspace(5.0, 1500.0, 60)
    meas = Measurement(freq, np.ones((freq.size, 3), complex), *zip(*chans, strict=True))
    names = m.params.names
    H, J = model_frf(m, meas, names)
    ref = numpy_frf(m, freq, chans)
    assert np.max(np.abs(H - ref)) <= 1e-12 * np.max(np.abs(ref))
    for i, n in enumerate(names):
        h = 1e-6 * abs(p[i])
        pp, pm = p.copy(), p.copy()
        pp[i] += h
        pm[i] -= h
        fd = (model_frf(m, meas, (), pp)[0] - model_frf(m, meas, (), pm)[0]) / (2 * h)
        scale = np.abs(J[..., i]).max()
        if scale == 0:
            assert np.abs(fd).max() <= 1e-12 * np.abs(ref).max() / abs(p[i]), n
            continue
        assert np.max(np.abs(fd - J[..., i])) <= 1e-5 * scale, n


def test_frequency_dependent_axes_in_the_frf_and_its_jacobian():
    """A topology with hysteretic and fractional axes (and a hydraulic one): H equals the
    model's own frequency response (the compiled kernels' add_fdep) to 1e-10, and dH/dp for
    the loss factor, fractional order and coefficient, and the stiffnesses they multiply,
    equals central differences to 1e-5 (as above)."""
    m = am.Model(str(Path(__file__).parent.parent / "data" / "cab_mount_models.toml"))
    chans = (("front_z", "F_front"), ("front_z", "f_act"), ("d_mf_z", "M_frame"))
    freq = np.geomspace(2.0, 300.0, 40)
    meas = Measurement(freq, np.ones((freq.size, 3), complex), *zip(*chans, strict=True))
    names = ("eta_mz", "alpha_mx", "cf_mx", "k_mz", "k_mx", "C_1")
    H, J = model_frf(m, meas, names)
    for j, (o, i) in enumerate(chans):
        u = m.input_vector(controls=None, loads=None) * 0
        u[list(m.inputs).index(i)] = 1.0
        y = np.empty((freq.size, m.kernels.NOUTPUT), complex)
        m.kernels.frequency_response(2 * np.pi * freq, m.params.array(), u, y,
                                     np.empty((freq.size, m.kernels.NOUTPUT)), y.copy())
        ref = y[:, list(m.outputs).index(o)]
        assert np.max(np.abs(H[:, j] - ref)) <= 1e-10 * np.abs(ref).max()
    p = m.params.array()
    for a, n in enumerate(names):
        i = list(m.params.names).index(n)
        h = 1e-6 * abs(p[i])
        pp, pm = p.copy(), p.copy()
        pp[i] += h
        pm[i] -= h
        fd = (model_frf(m, meas, (), pp)[0] - model_frf(m, meas, (), pm)[0]) / (2 * h)
        assert np.max(np.abs(fd - J[..., a])) <= 1e-5 * np.abs(J[..., a]).max(), n
