"""Generated Numba kernels against plain numpy (differential tests; no sympy here)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

import activemount
from activemount import Model

TOPOLOGIES = activemount.available_topologies()
N_SETS = 20

RANGES = {"mass": (0.05, 5.0), "inertia": (1e-3, 0.1), "stiffness": (1e4, 1e7),
          "damping": (1.0, 500.0), "length": (0.01, 0.3),
          # overwritten below with a signed value bounded by the direct terms
          "coupling_stiffness": (1e4, 1e7), "coupling_damping": (1.0, 500.0)}


def rel_err(got, ref) -> float:
    got, ref = np.asarray(got), np.asarray(ref)
    return float(np.abs(got - ref).max() / max(np.abs(ref).max(), 1e-300))


def random_values(names, kinds, rng) -> dict:
    """Log-uniform values in RANGES; |zx coupling| <= 0.5 sqrt(z x) so K and C stay PSD."""
    kind_of = dict(zip(names, kinds, strict=True))
    vals = {}
    for n in names:
        lo, hi = RANGES[kind_of[n]]
        vals[n] = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    for pre in ("k", "c"):
        for mount in ("m2", "m3"):
            zx = f"{pre}_{mount}zx"
            if zx in vals:
                bound = 0.5 * np.sqrt(vals[f"{pre}_{mount}z"] * vals[f"{pre}_{mount}x"])
                vals[zx] = float(rng.uniform(-1.0, 1.0) * bound)  # either sign
    return vals


def random_models(top: str, seed: int, n: int = N_SETS) -> list[Model]:
    rng = np.random.default_rng(seed)
    base = Model(top)
    k = base.kernels
    out = []
    for _ in range(n):
        vals = random_values(k.PARAM_NAMES, k.PARAM_KINDS, rng)
        if rng.random() < 0.5:
            out.append(base.with_params(**vals))
        else:
            params = activemount.Parameters(k.PARAM_NAMES, k.PARAM_KINDS, vals)
            out.append(Model(top, params))
    return out


def random_input(model: Model, rng) -> tuple[float, dict, np.ndarray]:
    force = float(rng.uniform(1.0, 20.0))
    controls = {a: complex(rng.normal(), rng.normal()) * 5.0 for a in model.actuators}
    return force, controls, model.input_vector(force, controls)


@pytest.fixture(scope="module", params=TOPOLOGIES)
def top(request):
    return request.param


def test_topologies_listed():
    assert {"paper", "paper-5dof", "both-active"} <= set(TOPOLOGIES)


def test_random_parameters_are_physical(top):
    for m in random_models(top, seed=11, n=5):
        assert np.linalg.eigvalsh(m.K).min() > -1e-9 * np.abs(m.K).max()
        assert np.linalg.eigvalsh(m.C).min() > -1e-9 * np.abs(m.C).max()
        assert np.linalg.eigvalsh(m.M).min() > 0


# --- 1. kernels vs numpy -------------------------------------------------------------------------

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


def test_dynamic_stiffness(top):
    rng = np.random.default_rng(404)
    for m in random_models(top, seed=4, n=5):
        for f in rng.uniform(1.0, 3000.0, size=2):
            w = 2 * np.pi * f
            ref = -w**2 * m.M + 1j * w * m.C + m.K
            assert rel_err(m.dynamic_stiffness(w), ref) < 1e-12


# --- 2. batch kernel -----------------------------------------------------------------------------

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
        np.testing.assert_array_equal(fr.inputs["W"], u[0])
        assert rel_err(y1[s], fr.y1) < 1e-12
        assert np.abs(y0[s] - fr.y0).max() <= 1e-12 * max(np.abs(fr.y0).max(), 1e-300)
        assert rel_err(y2[s], fr.y2) < 1e-12 or np.abs(fr.y2).max() == 0


# --- 3. CG route vs mount-coordinate route (Eq. 11) ----------------------------------------------

def test_mount_coordinate_route_5dof():
    m = Model("paper-5dof")
    w = 2 * np.pi * 400.0
    M, C, K, B, T, Pi = m.M, m.C, m.K, m.B, m.T, m.Pi
    np.testing.assert_allclose(Pi @ T, np.eye(m.kernels.NDOF), atol=1e-12)
    np.testing.assert_allclose(T @ Pi, np.eye(m.kernels.NDOF), atol=1e-12)
    kappa = -w**2 * M + 1j * w * C + K
    # M' = M Pi, C' = C Pi, K' = K Pi: the rows stay the CG equations, forces untransformed.
    kappa_p = -w**2 * (M @ Pi) + 1j * w * (C @ Pi) + K @ Pi
    np.testing.assert_allclose(kappa_p, kappa @ Pi, rtol=1e-14, atol=1e-14 * np.abs(kappa).max())
    u = m.input_vector(10.0, {"f_ac1": 3.0 - 2.0j})
    WF = B @ u
    q_mount = np.linalg.solve(kappa_p, WF)
    q_cg = T @ np.linalg.solve(kappa, WF)
    assert rel_err(q_mount, q_cg) < 1e-10
    # ... and the mount coordinates are the named positions P1, P2, eps_ac1z, P4, P5_vert.
    fr = m.frequency_response(omega=[w], force=10.0, controls={"f_ac1": 3.0 - 2.0j})
    for j, name in enumerate(m.mount_coordinates):
        if name in m.outputs:
            assert abs(fr[name][0] - q_mount[j]) < 1e-10 * np.abs(q_mount).max()
        else:
            x = m.dof_response(w, 10.0, {"f_ac1": 3.0 - 2.0j})
            assert abs(x[m.dofs.index(name)] - q_mount[j]) < 1e-10 * np.abs(q_mount).max()
    # The kernel's compliance is the same H' (Eq. 22).
    cols = list(m.kernels.FORCE_COLUMNS)
    H = m.compliance(w)
    assert rel_err(H @ WF[cols], q_mount) < 1e-10


# --- 4. P3 / P2 --------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["paper", "paper-5dof", "both-active"])
def test_p3_over_p2(name):
    m = Model(name)
    ratio = m.params["l_s3"] / m.params["l_s2"]
    assert abs(ratio - 0.2827) < 1e-4  # Tables 2-9
    fr = m.frequency_response(freq=[100.0, 400.0, 1000.0], force=10.0)
    p2, p3 = fr["P2"], fr["P3"]
    np.testing.assert_allclose(p3 / p2, ratio, rtol=1e-12)
    i2, i3 = fr.outputs.index("P2"), fr.outputs.index("P3")
    rms2, rms3 = fr.rms[:, i2], fr.rms[:, i3]
    assert np.all(np.abs(rms3 - ratio * rms2) < 1e-4 * ratio * rms2)
    assert np.all(fr.y0[:, i3] != 0)  # the theta/2 term is there, just tiny


def test_p5_horiz_is_quadratic():
    m = Model("paper-5dof")
    i = m.outputs.index("P5_horiz")
    a = m.frequency_response(freq=[400.0], force=10.0)
    b = m.frequency_response(freq=[400.0], force=20.0)
    assert a.y1[0, i] == 0
    np.testing.assert_allclose(b.rms[0, i], 4 * a.rms[0, i], rtol=1e-12)


# --- 5. modes ------------------------------------------------------------------------------------

def test_modes_paper_zero_stiffness():
    m = Model("paper")
    res = m.modes()
    assert len(res.zero_stiffness) == 1
    assert "k_m3x" in res.remedies
    assert res.zero_stiffness[0].freq_hz < 1e-3
    # Adding k_m3x removes it.
    fixed = m.with_params(k_m3x=float(np.median(m.K.diagonal())))
    assert fixed.modes().zero_stiffness == []


@pytest.mark.parametrize("name", ["paper", "paper-5dof", "both-active"])
def test_modes_frequencies(name):
    m = Model(name)
    res = m.modes()
    lam = sla.eigh(m.K, m.M, eigvals_only=True)
    ref = np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi)
    zero = np.array([mode.zero_stiffness for mode in res.modes])
    np.testing.assert_allclose(res.freq_hz[~zero], ref[~zero], rtol=1e-10)
    # A zero-stiffness mode's frequency is round-off (~1e-6 Hz), not a number to compare.
    assert np.all(res.freq_hz[zero] < 1e-3) and np.all(ref[zero] < 1e-3)
    assert len(res.modes) == len(m.dofs)
    if name != "paper":
        assert res.zero_stiffness == []
        assert res.remedies == []
        assert np.all(res.freq_hz > 1.0)
    for mode in res.modes:
        assert abs(np.abs(mode.shape).max() - 1.0) < 1e-12


def test_modes_random_parameters():
    for m in random_models("paper-5dof", seed=6, n=5):
        lam = sla.eigh(m.K, m.M, eigvals_only=True)
        np.testing.assert_allclose(m.modes().freq_hz, np.sqrt(lam) / (2 * np.pi), rtol=1e-10)


# --- 6. superposition ----------------------------------------------------------------------------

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
