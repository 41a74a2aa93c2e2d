"""activemount._kernels.frequency: the frequency-domain kernels against plain numpy.

Differential tests (no sympy here): dynamic stiffness, solves, compliance and output maps of
the shipped topologies on seeded random parameters, the batch and sweep kernels (bit for bit
whatever the thread count), the pivoting fall-back, and the same numerics bound to a dense
test topology."""

from __future__ import annotations

import numba
import numpy as np
import pytest
import scipy.linalg as sla
from conftest import P3D, random_input, random_models, rel_err

import activemount
from activemount import Model
from activemount.model.outputs import frequency_part

from .conftest import dense_outputs, dense_system

# --- kernels vs numpy -------------------------------------------------------------------------

def test_dof_response_vs_solve(top):
    rng = np.random.default_rng(101)
    worst = 0.0
    for m in random_models(top, seed=1):
        M, C, K, B = m.M, m.C, m.K, m.B
        for f in rng.uniform(1.0, 3000.0, size=3):
            w = 2 * np.pi * f
            force, controls, u = random_input(m, rng)
            x_ref = np.linalg.solve(K - w**2 * M + 1j * w * C, B @ u)
            x = m.dof_response(w, force, controls)
            err = rel_err(x, x_ref)
            worst = max(worst, err)
            assert err < 1e-9, (top, f, err, dict(m.params))
    assert worst < 1e-9


def test_frequency_response_vs_outputs(top):
    rng = np.random.default_rng(202)
    for m in random_models(top, seed=2):
        M, C, K, B, L, Q = m.M, m.C, m.K, m.B, m.L, m.Q
        freq = np.sort(rng.uniform(1.0, 3000.0, size=4))
        force, controls, u = random_input(m, rng)
        fr = m.frequency_response(freq=freq, force=force, controls=controls)
        assert fr.outputs == m.outputs
        assert fr.y1.shape == (freq.size, len(m.outputs))
        np.testing.assert_allclose(fr.omega, 2 * np.pi * freq, rtol=1e-15)
        for iw, w in enumerate(fr.omega):
            x = np.linalg.solve(K - w**2 * M + 1j * w * C, B @ u)
            y1 = L @ x
            maps = m.rate_maps  # force, velocity, acceleration outputs: their rate part
            if maps.rows:
                y1 = y1 + (1j * w * maps.Lv - w**2 * maps.La) @ x + maps.Du @ u
            y0 = np.array([0.5 * np.real(x.conj() @ Q[o] @ x) for o in range(len(m.outputs))])
            y2 = np.array([0.5 * (x @ Q[o] @ x) for o in range(len(m.outputs))])
            assert rel_err(fr.y1[iw], y1) < 1e-9, (top, w)
            for o, quad in enumerate(fr.quadratic):
                if quad:
                    scale = 0.5 * np.abs(x).max() ** 2 * np.abs(Q[o]).sum()
                    assert abs(fr.y0[iw, o] - y0[o]) < 1e-9 * scale, (top, w, o)
                    assert abs(fr.y2[iw, o] - y2[o]) < 1e-9 * scale, (top, w, o)
                else:
                    assert fr.y0[iw, o] == 0.0 and fr.y2[iw, o] == 0.0
                    assert not Q[o].any()


def test_compliance_vs_inverse(top):
    rng = np.random.default_rng(303)
    for m in random_models(top, seed=3):
        cols = list(m.kernels.FORCE_COLUMNS)
        assert m.force_columns == tuple(m.dofs[i] for i in cols)
        # Every loaded CG equation has a column, and only those.
        assert cols == sorted(set(np.nonzero(m.B)[0]))
        for f in rng.uniform(1.0, 3000.0, size=2):
            w = 2 * np.pi * f
            kappa = -w**2 * m.M + 1j * w * m.C + m.K
            ref = (m.T @ np.linalg.inv(kappa))[:, cols]
            H = m.compliance(w)
            assert H.shape == ref.shape
            assert rel_err(H, ref) < 1e-9, (top, f)


def test_numeric_elimination_matches_closed_form(top):
    """compliance and dof_response by numeric elimination (what topologies above 8 DOF use)
    against the generated closed forms, on seeded random parameters: 1e-9 of the largest
    entry (both are backward stable; kappa's condition number at these frequencies is far
    below 1e6).  On a topology without closed forms the exported kernels are the numeric
    ones."""
    k = activemount.kernels(top)
    if not k.HAS_CLOSED_FORM:
        assert k.compliance is k.compliance_numeric and k.dof_response is k.dof_response_numeric
        assert not hasattr(k, "compliance_closed_form")
        return
    assert k.compliance is k.compliance_closed_form
    rng = np.random.default_rng(313)
    for m in random_models(top, seed=13, n=6):
        p = m.params.array()
        force, controls, u = random_input(m, rng)
        for f in rng.uniform(1.0, 3000.0, size=3):
            w = 2 * np.pi * f
            H = np.empty((k.NDOF, k.NCOLUMN), complex)
            Hn = np.empty_like(H)
            k.compliance_closed_form(w, p, H)
            k.compliance_numeric(w, p, Hn)
            assert rel_err(Hn, H) < 1e-9, (top, f)
            x = np.empty(k.NDOF, complex)
            xn = np.empty_like(x)
            k.dof_response_closed_form(w, p, u, x)
            k.dof_response_numeric(w, p, u, xn)
            assert rel_err(xn, x) < 1e-9, (top, f)


def test_dynamic_stiffness(top):
    rng = np.random.default_rng(404)
    for m in random_models(top, seed=4, n=5):
        for f in rng.uniform(1.0, 3000.0, size=2):
            w = 2 * np.pi * f
            ref = -w**2 * m.M + 1j * w * m.C + m.K
            assert rel_err(m.dynamic_stiffness(w), ref) < 1e-12


# --- batch kernel -----------------------------------------------------------------------------

def test_frequency_response_batch(top):
    rng = np.random.default_rng(505)
    models = random_models(top, seed=5, n=12)
    k = models[0].kernels
    omega = 2 * np.pi * np.sort(rng.uniform(1.0, 3000.0, size=7))
    _, controls, u = random_input(models[0], rng)
    params = np.ascontiguousarray(np.stack([m.params.array() for m in models]))
    shape = (len(models), omega.size, k.NOUTPUT)
    y1 = np.empty(shape, dtype=np.complex128)
    y0 = np.empty(shape)
    y2 = np.empty(shape, dtype=np.complex128)
    k.frequency_response_batch(omega, params, u, y1, y0, y2)
    for s, m in enumerate(models):
        fr = m.frequency_response(omega=omega, force=u[0].real, controls=controls)
        np.testing.assert_array_equal(fr.inputs[m.inputs[0]], u[0])
        # the sweep kernel gives L x; the rate part of force/velocity outputs is added by
        # Model.frequency_response (model.outputs.frequency_part), so compare the two sums
        assert rel_err(y1[s] + frequency_part(m, omega, u), fr.y1) < 1e-12
        assert np.abs(y0[s] - fr.y0).max() <= 1e-12 * max(np.abs(fr.y0).max(), 1e-300)
        assert rel_err(y2[s], fr.y2) < 1e-12 or np.abs(fr.y2).max() == 0


# --- superposition ----------------------------------------------------------------------------

def test_superposition(top):
    rng = np.random.default_rng(606)
    freq = np.sort(rng.uniform(1.0, 3000.0, size=5))
    for m in [Model(top)] + random_models(top, seed=7, n=3):
        controls = {a: complex(rng.normal(), rng.normal()) * 4.0 for a in m.actuators}
        both = m.frequency_response(freq=freq, force=10.0, controls=controls)
        exc = m.frequency_response(freq=freq, force=10.0)
        ctl = m.frequency_response(freq=freq, force=0.0, controls=controls)
        lin = [i for i, q in enumerate(both.quadratic) if not q]
        scale = np.abs(both.y1).max()
        assert np.abs(both.y1 - exc.y1 - ctl.y1).max() < 1e-12 * scale
        assert np.abs(both.y1[:, lin]).max() > 0
        w = 2 * np.pi * freq[0]
        x = m.dof_response(w, 10.0, controls)
        x_sum = m.dof_response(w, 10.0) + m.dof_response(w, 0.0, controls)
        assert rel_err(x_sum, x) < 1e-12
        # Each actuator alone adds up too.
        parts = sum(m.frequency_response(freq=freq, force=0.0, controls={a: v}).y1
                    for a, v in controls.items())
        assert np.abs(ctl.y1 - parts).max() < 1e-12 * scale


def test_symmetric_solver_falls_back_to_pivoting_at_a_zero_pivot():
    """kappa_00 = K_00 - w^2 M_00 + i w C_00 vanishes when C_00 = 0 and w^2 = K_00 / M_00:
    elimination without pivoting would divide by round-off; the kernel must notice (huge
    multipliers) and re-solve that frequency with partial pivoting."""
    model = Model("paper-5dof").with_params(c_m1z=0.0, c_m2z=0.0)
    k = model.kernels
    w0 = float(np.sqrt(model.K[0, 0] / model.M[0, 0]))
    omega = np.array([0.5 * w0, w0, 1.5 * w0])
    u = model.input_vector(10.0)
    y1 = np.empty((3, k.NOUTPUT), np.complex128)
    y0 = np.empty((3, k.NOUTPUT))
    y2 = np.empty_like(y1)
    n_pivoted = k.frequency_response(omega, model.params.array(), u, y1, y0, y2)
    assert n_pivoted >= 1
    for i, w in enumerate(omega):
        kap = model.K - w**2 * model.M + 1j * w * model.C
        x = np.linalg.solve(kap, model.B @ u)
        assert rel_err(y1[i], model.L @ x) < 1e-9


def test_sweep_lanes_vs_numpy_solve(top):
    """The vectorised sweep (generated straight-line elimination in real arithmetic, WBLOCK
    frequencies per vector block; 2 full blocks and a partial one here, resonances included)
    against numpy.linalg.solve of the assembled K - w^2 M + i w C, on seeded random parameter
    sets, through both batch kernels.  Tolerance 1e-9 of the largest phasor: both solvers are
    backward stable (about 1e-16 relative backward error), kappa's condition number on this
    grid stays below ~1e6, so forward errors are below ~1e-10; 1e-9 leaves a margin without
    hiding a wrong entry (which would be off by O(1))."""
    rng = np.random.default_rng(606)
    models = random_models(top, seed=6, n=6)
    k = models[0].kernels
    nw = 2 * k.WBLOCK + 5
    lam = np.concatenate([np.sqrt(np.abs(sla.eigh(m.K, m.M, eigvals_only=True)))
                          for m in models[:1]])
    omega = np.sort(np.concatenate([2 * np.pi * rng.uniform(1.0, 3000.0, nw - 3),
                                    lam[lam > 1.0][:3]]))[:nw]
    _, _, u = random_input(models[0], rng)
    params = np.ascontiguousarray(np.stack([m.params.array() for m in models]))
    shape = (len(models), omega.size, k.NOUTPUT)
    y1, y0, y2 = np.empty(shape, complex), np.empty(shape), np.empty(shape, complex)
    k.frequency_response_batch(omega, params, u, y1, y0, y2)
    pos = np.array([k.NOUTPUT - 1, 0], np.int64)
    re, im, rms = (np.empty((len(models), omega.size, 2)) for _ in range(3))
    k.response_batch(omega, params, u, pos, re, im, rms)
    for s, m in enumerate(models):
        X = np.linalg.solve(m.K[None] - omega[:, None, None] ** 2 * m.M[None]
                            + 1j * omega[:, None, None] * m.C[None],
                            np.broadcast_to(m.B @ u, (omega.size, k.NDOF))[..., None])[..., 0]
        ref1 = X @ m.L.T
        assert rel_err(y1[s], ref1) < 1e-9, (top, s)
        for o in range(k.NOUTPUT):
            if m.Q[o].any():
                ref0 = 0.5 * np.real(np.einsum("wi,ij,wj->w", X.conj(), m.Q[o], X))
                ref2 = 0.5 * np.einsum("wi,ij,wj->w", X, m.Q[o], X)
                scale = 0.5 * np.abs(X).max() ** 2 * np.abs(m.Q[o]).sum()
                assert np.abs(y0[s, :, o] - ref0).max() < 1e-9 * scale, (top, s, o)
                assert np.abs(y2[s, :, o] - ref2).max() < 1e-9 * scale, (top, s, o)
            else:
                assert not y0[s, :, o].any() and not y2[s, :, o].any()
        np.testing.assert_array_equal(re[s] + 1j * im[s], y1[s][:, pos])
        ref_rms = np.sqrt(y0[s] ** 2 + 0.5 * np.abs(y1[s]) ** 2 + 0.5 * np.abs(y2[s]) ** 2)
        np.testing.assert_allclose(rms[s], ref_rms[:, pos], rtol=1e-14)


def test_sweep_flags_an_exact_zero_pivot():
    """kappa_00 = K_00 - w^2 M_00 + i w C_00 exactly 0.0 (C_00 = 0, w^2 M_00 = K_00 in floating
    point): the lane's reciprocal pivot is inf and its solution nan, which must be flagged
    (growth nan) and re-solved with partial pivoting, not returned as nan."""
    model = Model("paper-5dof").with_params(c_m1z=0.0, c_m2z=0.0, m_1=1.0, k_m1z=3.0e6,
                                            k_m2z=1.0e6)
    k = model.kernels
    w0 = 2000.0
    assert model.M[0, 0] == 1.0 and model.K[0, 0] == w0 * w0 and model.C[0, 0] == 0.0
    assert model.K[0, 0] - w0**2 * model.M[0, 0] == 0.0
    omega = np.array([0.5 * w0, w0, 1.5 * w0])
    u = model.input_vector(10.0)
    y1 = np.empty((3, k.NOUTPUT), np.complex128)
    y0 = np.empty((3, k.NOUTPUT))
    y2 = np.empty_like(y1)
    assert k.frequency_response(omega, model.params.array(), u, y1, y0, y2) == 1
    assert np.isfinite(y1).all()
    for i, w in enumerate(omega):
        x = np.linalg.solve(model.K - w**2 * model.M + 1j * w * model.C, model.B @ u)
        assert rel_err(y1[i], model.L @ x) < 1e-9


def test_dense_frequency_response_vs_solve(dense):
    """frequency_response (symmetric block solver over 150 frequencies: two full blocks of
    WBLOCK and a partial one) against numpy.linalg.solve.  Tolerance 1e-9 of the largest
    phasor: both are backward stable; kappa's condition number near the resonances here is
    below 1e6."""
    k = dense
    rng = np.random.default_rng(71)
    p, s = dense_system(k, rng)
    lam = sla.eigh(s["K"], s["M"], eigvals_only=True)
    omega = np.sort(np.concatenate([rng.uniform(0.2, 3.0, 147) * np.sqrt(lam.max()),
                                    np.sqrt(lam[:3])]))
    u = rng.normal(size=k.NINPUT) + 1j * rng.normal(size=k.NINPUT)
    y1 = np.empty((omega.size, k.NOUTPUT), complex)
    y0 = np.empty((omega.size, k.NOUTPUT))
    y2 = np.empty_like(y1)
    assert omega.size > 2 * k.WBLOCK
    k.frequency_response(omega, p, u, y1, y0, y2)
    for iw, w in enumerate(omega):
        x = np.linalg.solve(s["K"] - w**2 * s["M"] + 1j * w * s["C"], s["B"] @ u)
        r1, r0, r2 = dense_outputs(s, x)
        scale = np.abs(x).max()
        assert np.abs(y1[iw] - r1).max() < 1e-9 * scale * np.abs(s["L"]).sum(1).max(), iw
        qs = scale**2 * np.abs(s["Q"]).sum((1, 2)).max()
        assert np.abs(y0[iw] - r0).max() < 1e-9 * qs and np.abs(y2[iw] - r2).max() < 1e-9 * qs
    # the batch and sweep kernels give the same numbers set by set
    P = np.stack([p, p * rng.uniform(0.9, 1.1, p.size), p])
    shape = (3, omega.size, k.NOUTPUT)
    b1, b0, b2 = np.empty(shape, complex), np.empty(shape), np.empty(shape, complex)
    k.frequency_response_batch(omega, P, u, b1, b0, b2)
    np.testing.assert_array_equal(b1[0], y1)
    np.testing.assert_array_equal(b0[2], y0)
    pos = np.array([3, 0], np.int64)
    re, im, rms = (np.empty((3, omega.size, 2)) for _ in range(3))
    k.response_batch(omega, P, u, pos, re, im, rms)
    np.testing.assert_array_equal(re[1] + 1j * im[1], b1[1][:, pos])
    ref_rms = np.sqrt(b0[1] ** 2 + 0.5 * np.abs(b1[1]) ** 2 + 0.5 * np.abs(b2[1]) ** 2)[:, pos]
    np.testing.assert_allclose(rms[1], ref_rms, rtol=1e-14)


def test_dense_pivoting_fallback_at_a_zero_pivot(dense):
    """kappa_00 = 0 exactly (C_00 = 0, omega^2 = K_00 / M_00): the symmetric solver must flag
    the frequency and re-solve it with partial pivoting (solve_lu)."""
    k = dense
    rng = np.random.default_rng(72)
    p, s = dense_system(k, rng)
    C = s["C"].copy()
    C[0, :] = C[:, 0] = 0.0
    p[k.OFF_C:k.OFF_C + k.NDOF**2] = C.ravel()
    w0 = np.sqrt(s["K"][0, 0] / s["M"][0, 0])
    omega = np.array([0.7 * w0, w0, 1.3 * w0])
    u = np.ones(k.NINPUT, complex)
    y1 = np.empty((3, k.NOUTPUT), complex)
    y0 = np.empty((3, k.NOUTPUT))
    y2 = np.empty_like(y1)
    assert k.frequency_response(omega, p, u, y1, y0, y2) >= 1
    for iw, w in enumerate(omega):
        x = np.linalg.solve(s["K"] - w**2 * s["M"] + 1j * w * C, s["B"] @ u)
        assert rel_err(y1[iw], s["L"] @ x) < 1e-9


def test_dense_cases_batch_vs_numpy(dense):
    """Zeroing force f = -y1_e[j] / y1_a[j] and the RMS before/after (partial-pivoting LU
    path) against numpy; 1e-9 relative (as above)."""
    k = dense
    rng = np.random.default_rng(73)
    p, s = dense_system(k, rng)
    omega = np.sqrt(sla.eigh(s["K"], s["M"], eigvals_only=True).max()) * np.array([0.3, 1.7])
    ue = np.array([5.0, 0, 0], complex)
    ua = np.array([0, 1.0, 0], complex)
    targets = np.array([0, 2, 3], np.int64)
    f = np.empty((1, 2, 3), complex)
    rb = np.empty((1, 2, k.NOUTPUT))
    ra = np.empty((1, 2, 3, k.NOUTPUT))
    k.cases_batch(omega, p[None], ue, ua, targets, f, rb, ra)

    def rms(x):
        y1, y0, y2 = dense_outputs(s, x)
        return np.sqrt(y0**2 + 0.5 * np.abs(y1) ** 2 + 0.5 * np.abs(y2) ** 2)

    for iw, w in enumerate(omega):
        kap = s["K"] - w**2 * s["M"] + 1j * w * s["C"]
        xe, xa = np.linalg.solve(kap, s["B"] @ ue), np.linalg.solve(kap, s["B"] @ ua)
        assert rel_err(rb[0, iw], rms(xe)) < 1e-9
        for i, j in enumerate(targets):
            fj = -(s["L"] @ xe)[j] / (s["L"] @ xa)[j]
            assert abs(f[0, iw, i] - fj) < 1e-9 * abs(fj)
            assert rel_err(ra[0, iw, i], rms(xe + fj * xa)) < 1e-9
            assert abs((s["L"] @ (xe + fj * xa))[j]) < 1e-9 * np.abs(s["L"] @ xe).max()


def test_dense_point_kernels_vs_numpy(dense):
    """dynamic_stiffness (exact up to one rounding), compliance = T kappa^-1 and dof_response
    through the topology's closed form (1e-9 relative)."""
    k = dense
    rng = np.random.default_rng(74)
    p, s = dense_system(k, rng)
    w = 0.8 * np.sqrt(sla.eigh(s["K"], s["M"], eigvals_only=True)[2])
    kap = s["K"] - w**2 * s["M"] + 1j * w * s["C"]
    out = np.empty((k.NDOF, k.NDOF), complex)
    k.dynamic_stiffness(w, p, out)
    assert rel_err(out, kap) < 1e-15
    H = np.empty((k.NDOF, k.NCOLUMN), complex)
    k.compliance(w, p, H)
    assert rel_err(H, s["T"] @ np.linalg.inv(kap)) < 1e-9
    u = rng.normal(size=k.NINPUT) + 0j
    x = np.empty(k.NDOF, complex)
    k.dof_response(w, p, u, x)
    assert rel_err(x, np.linalg.solve(kap, s["B"] @ u)) < 1e-9


def test_dense_natural_frequencies_and_state_space(dense):
    """natural_frequencies_batch against scipy.linalg.eigh(K, M) (1e-10 relative: Cholesky
    congruence, M well conditioned here); state_space against numpy.linalg.solve (1e-12)."""
    k = dense
    rng = np.random.default_rng(75)
    sets = [dense_system(k, rng) for _ in range(3)]
    out = np.empty((3, k.NDOF))
    k.natural_frequencies_batch(np.stack([p for p, _ in sets]), out)
    for i, (_, s) in enumerate(sets):
        ref = np.sqrt(sla.eigh(s["K"], s["M"], eigvals_only=True)) / (2 * np.pi)
        np.testing.assert_allclose(out[i], ref, rtol=1e-10)
    p, s = sets[0]
    n = k.NDOF
    A, B, C = np.empty((2 * n, 2 * n)), np.empty((2 * n, k.NINPUT)), np.empty((k.NOUTPUT, 2 * n))
    k.state_space(p, A, B, C)
    ref_A = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-np.linalg.solve(s["M"], s["K"]), -np.linalg.solve(s["M"], s["C"])]])
    assert rel_err(A, ref_A) < 1e-12
    assert rel_err(B, np.vstack([np.zeros((n, k.NINPUT)), np.linalg.solve(s["M"], s["B"])])) < 1e-12
    np.testing.assert_array_equal(C, np.hstack([s["L"], np.zeros((k.NOUTPUT, n))]))


def _sequential(k, omega, params, u):
    """frequency_response set by set (one call over the whole grid each): the reference."""
    ns, nw, no = params.shape[0], omega.size, k.NOUTPUT
    y1, y2 = np.empty((ns, nw, no), complex), np.empty((ns, nw, no), complex)
    y0 = np.empty((ns, nw, no))
    for s in range(ns):
        k.frequency_response(omega, params[s], u, y1[s], y0[s], y2[s])
    return y1, y0, y2


def _bits(a):
    return np.ascontiguousarray(a).view(np.uint8)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("shape", [(3, 16 * 40 + 5), (1, 16 * 70 + 9), (37, 21)])
def test_batch_sweeps_bit_identical_to_set_by_set(threads, shape):
    """frequency_response_batch and response_batch cut the (set, block) pairs into work items
    (a set split over items, an item spanning sets, a partial last block; with 2 threads a
    1-set grid of 71 blocks is 9 items of 8 blocks): every value
    bit-identical (bytes, sign of zero and nan payloads included) to frequency_response over
    each set's whole grid, with 1 thread and with 2."""
    ns, nw = shape
    model = Model("paper")
    k = model.kernels
    rng = np.random.default_rng(1212)
    params = model.params.array() * rng.uniform(0.8, 1.2, size=(ns, k.NPARAM))
    omega = 2 * np.pi * np.sort(rng.uniform(5.0, 2500.0, nw))
    u = model.input_vector(force=10.0)
    ref1, ref0, ref2 = _sequential(k, omega, params, u)
    saved = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        y1, y0, y2 = np.empty_like(ref1), np.empty_like(ref0), np.empty_like(ref2)
        k.frequency_response_batch(omega, params, u, y1, y0, y2)
        pos = np.array([3, 0, 5], np.int64)
        re, im, rms = (np.empty((ns, nw, pos.size)) for _ in range(3))
        k.response_batch(omega, params, u, pos, re, im, rms)
    finally:
        numba.set_num_threads(saved)
    for got, ref in ((y1, ref1), (y0, ref0), (y2, ref2), (re, ref1.real[..., pos]),
                     (im, ref1.imag[..., pos])):
        assert np.array_equal(_bits(got), _bits(ref))
    ref_rms = np.sqrt(ref0[..., pos] * ref0[..., pos]
                      + 0.5 * (ref1.real[..., pos] ** 2 + ref1.imag[..., pos] ** 2)
                      + 0.5 * (ref2.real[..., pos] ** 2 + ref2.imag[..., pos] ** 2))
    assert np.array_equal(_bits(rms), _bits(ref_rms))


def test_powertrain_has_no_closed_form_and_numeric_solves_agree():
    m = Model(P3D)
    k = m.kernels
    assert k.NDOF == 12 and not k.HAS_CLOSED_FORM and not hasattr(k, "closed_form_solve")
    rng = np.random.default_rng(7)
    for f in (3.0, 9.4, 60.0, 400.0):
        w = 2 * np.pi * f
        kappa = -w**2 * m.M + 1j * w * m.C + m.K
        u = m.input_vector(10.0, {"f_em1": complex(*rng.normal(size=2))})
        ref = np.linalg.solve(kappa, m.B @ u)
        x = m.dof_response(w, 10.0, {"f_em1": u[2]})
        assert np.abs(x - ref).max() < 1e-10 * np.abs(ref).max()
        H = m.compliance(w)
        ref_H = (m.T @ np.linalg.inv(kappa))[:, list(k.FORCE_COLUMNS)]
        assert np.abs(H - ref_H).max() < 1e-10 * np.abs(ref_H).max()
