"""Generated Numba kernels against plain numpy (differential tests; no sympy here)."""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path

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
          "coupling_stiffness": (1e4, 1e7), "coupling_damping": (1.0, 500.0),
          "inertia_product": (1e-3, 0.1)}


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
    # inertia products of either sign below 0.1 of every moment: J stays diagonally dominant
    inertia = [v for n, v in vals.items() if kind_of[n] == "inertia"]
    for n in names:
        if kind_of[n] == "inertia_product":
            vals[n] = float(rng.uniform(-1.0, 1.0) * 0.1 * min(inertia))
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


def test_kernel_sets_are_shared_and_complete(top):
    """activemount.kernels(topology) is Model.kernels: the generated constants and functions
    plus every general kernel the runtime and benchmarks call, built once per process."""
    k = activemount.kernels(top)
    assert k is Model(top).kernels is Model(top).with_params().kernels
    gen = importlib.import_module(f"activemount.generated.{top.replace('-', '_')}")
    assert k.coefficients is gen.coefficients and k.OFF_K == gen.OFF_K
    for name in ("coefficients", "compliance", "dof_response", "dynamic_stiffness",
                 "frequency_response", "frequency_response_batch", "response_batch",
                 "cases_batch", "natural_frequencies_batch", "state_space", "simulate_dense",
                 "simulate_modal", "simulate_blocks_zoh", "simulate_blocks_quadratic",
                 "adaptive_blocks_zoh"):
        assert callable(getattr(k, name)), name
    with pytest.raises(activemount.ActivemountError, match="nope"):
        activemount.kernels("nope")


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
        np.testing.assert_array_equal(fr.inputs[m.inputs[0]], u[0])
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


# --- 7. the general runtime numerics, bound to a dense test topology -----------------------------
# activemount._kernels is written once and compiled per topology.  Here it is bound to a
# synthetic n-DOF topology whose "generated" pieces are plain dense loops (c is the parameter
# vector itself: M, C, K, B, L, Q, T, Pi of a random system), so the solvers, sweeps, modes,
# state space and stepping loops are checked directly against numpy / scipy on sizes no
# shipped topology has.

DENSE = '''"""Dense test topology (written by tests/test_kernels.py): p is the coefficient vector."""
import numpy as np
from numba import njit
from numba.np.unsafe.ndarray import to_fixed_tuple

from activemount._kernels.frequency import store_phasors_lane

N, NI, NO = {n}, {ni}, {no}
TOPOLOGY = DESCRIPTION = "dense{n}"
DERIVATION_HASH = "0" * 64
NDOF, NINPUT, NOUTPUT, NSTATE, NCOLUMN = N, NI, NO, 2 * N, N
FORCE_COLUMNS = tuple(range(N))
HAS_CLOSED_FORM = True
DOF_BODY = ("b",) * N
DOF_AXIS = ("z",) * N
OFF_M, OFF_C, OFF_K, OFF_B = 0, N * N, 2 * N * N, 3 * N * N
OFF_L = OFF_B + N * NI
OFF_Q = OFF_L + NO * N
OFF_T = OFF_Q + NO * N * N
OFF_PI = OFF_T + N * N
NCOEF = NPARAM = OFF_PI + N * N
PARAM_NAMES = tuple(f"c{{i}}" for i in range(NCOEF))
PARAM_KINDS = ("coefficient",) * NCOEF
PARAM_DEFAULTS = (float("nan"),) * NCOEF
DOF_NAMES = MOUNT_NAMES = tuple(f"q{{i}}" for i in range(N))
INPUT_NAMES = tuple(f"u{{i}}" for i in range(NI))
INPUT_KINDS = ("excitation",) + ("actuator",) * (NI - 1)
OUTPUT_NAMES = tuple(f"y{{i}}" for i in range(NO))
OUTPUT_IS_QUADRATIC = (True,) * NO
WBLOCK = 16
BLOCK_HEAD, BLOCK_STRIDE = 2, 5
NBLOCK = (BLOCK_HEAD + BLOCK_STRIDE * NO) * WBLOCK


@njit(cache=True)
def coefficients(p, c):
    for i in range(NCOEF):
        c[i] = p[i]


@njit(cache=True)
def closed_form_det_adj(omega, c, adj):
    A = np.empty((N, N), dtype=np.complex128)
    for i in range(N):
        for j in range(N):
            A[i, j] = complex(c[OFF_K + i * N + j] - omega * omega * c[OFF_M + i * N + j],
                              omega * c[OFF_C + i * N + j])
    det = np.linalg.det(A)
    inv = np.linalg.inv(A)
    for i in range(N):
        for k in range(N):
            adj[i, k] = det * inv[i, k]
    return det


@njit(cache=True)
def closed_form_solve(omega, c, u, adj, x):
    det = closed_form_det_adj(omega, c, adj)
    for i in range(N):
        acc = 0j
        for k in range(N):
            bk = 0j
            for m in range(NI):
                bk += c[OFF_B + k * NI + m] * u[m]
            acc += adj[i, k] * bk
        x[i] = acc / det


@njit(cache=True)
def output_phasors(c, x, y1, y0, y2):
    for o in range(NO):
        a1 = 0j
        a0 = 0.0
        a2 = 0j
        for i in range(N):
            a1 += c[OFF_L + o * N + i] * x[i]
            for j in range(N):
                q = c[OFF_Q + o * N * N + i * N + j]
                a0 += q * (x[i].conjugate() * x[j]).real
                a2 += q * x[i] * x[j]
        y1[o] = a1
        y0[o] = 0.5 * a0
        y2[o] = 0.5 * a2


@njit(cache=True)
def sweep_constants(c, b0):
    return (c, b0)


@njit(cache=True)
def sweep_solve_lane(k, w):
    """Symmetric elimination without pivoting (upper triangle), as the generated lanes."""
    c, b0 = k
    A = np.empty((N, N), dtype=np.complex128)
    b = b0.copy()
    for i in range(N):
        for j in range(N):
            A[i, j] = complex(c[OFF_K + i * N + j] - w * w * c[OFF_M + i * N + j],
                              w * c[OFF_C + i * N + j])
    g = 0.0
    for kk in range(N):
        d = 1.0 / A[kk, kk]
        A[kk, kk] = d
        for i in range(kk + 1, N):
            lm = A[kk, i] * d
            g = max(g, lm.real * lm.real + lm.imag * lm.imag)
            for j in range(i, N):
                A[i, j] -= lm * A[kk, j]
            b[i] -= lm * b[kk]
    out = np.empty(2 * N + 1)
    for i in range(N - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, N):
            acc -= A[i, j] * complex(out[1 + 2 * j], out[2 + 2 * j])
        x = acc * A[i, i]
        out[1 + 2 * i] = x.real
        out[2 + 2 * i] = x.imag
    fin = out[1:].sum()
    out[0] = g + (fin - fin)
    return to_fixed_tuple(out, {nx})


@njit(cache=True)
def output_phasors_lane(k, x, blk, t):
    c = k[0]
    z = np.empty(N, dtype=np.complex128)
    for i in range(N):
        z[i] = complex(x[1 + 2 * i], x[2 + 2 * i])
    y1 = np.empty(NO, dtype=np.complex128)
    y0 = np.empty(NO)
    y2 = np.empty(NO, dtype=np.complex128)
    output_phasors(c, z, y1, y0, y2)
    store_phasors_lane(y1, y0, y2, blk, t, WBLOCK, BLOCK_HEAD, BLOCK_STRIDE)


@njit(cache=True)
def output_values(c, q, y, k):
    for o in range(NO):
        acc = 0.0
        for i in range(N):
            acc += c[OFF_L + o * N + i] * q[i]
            for j in range(N):
                acc += c[OFF_Q + o * N * N + i * N + j] * q[i] * q[j]
        y[k, o] = acc


@njit(cache=True)
def blocks_modes(Ab):
    return to_fixed_tuple(Ab.ravel(), {na})


@njit(cache=True)
def blocks_shapes(Vb):
    return to_fixed_tuple(Vb.ravel(), {nv})


@njit(cache=True)
def blocks_positions(v, s):
    q = np.empty(N)
    for i in range(N):
        acc = 0.0
        for r in range(NSTATE):
            acc += v[i * NSTATE + r] * s[r]
        q[i] = acc
    return to_fixed_tuple(q, N)


@njit(cache=True)
def _step(a, g, s, u, k, ntap, stride):
    n = np.empty(NSTATE)
    for b in range(N):
        for i in range(2):
            r = 2 * b + i
            acc = a[4 * b + 2 * i] * s[2 * b] + a[4 * b + 2 * i + 1] * s[2 * b + 1]
            for t in range(ntap):
                for m in range(NI):
                    acc += g[(t * NSTATE + r) * NI + m] * u[stride * k + t, m]
            n[r] = acc
    return to_fixed_tuple(n, NSTATE)
{holds}'''

#: the taps and step of one input hold in DENSE: (name, taps, rows of u a step)
DENSE_HOLD = '''

@njit(cache=True)
def blocks_taps_{name}(Gb):
    return to_fixed_tuple(Gb.ravel(), {ng})


@njit(cache=True)
def blocks_step_{name}(a, g, s, u, k):
    return _step(a, g, s, u, k, {ntap}, {stride})
'''

DENSE_N, DENSE_NI, DENSE_NO = 7, 3, 4


def load_dense(directory, n=DENSE_N, ni=DENSE_NI, no=DENSE_NO):
    """Write and import the dense test topology module (n DOFs, ni inputs, no outputs)."""
    import importlib.util

    path = Path(directory) / f"dense{n}.py"
    holds = "".join(DENSE_HOLD.format(name=name, ng=2 * n * ni * ntap, ntap=ntap, stride=stride)
                    for name, ntap, stride in (("zoh", 1, 1), ("quadratic", 3, 2)))
    path.write_text(DENSE.format(n=n, ni=ni, no=no, na=4 * n, nv=2 * n * n, nx=2 * n + 1,
                                 holds=holds), encoding="utf-8")
    spec = importlib.util.spec_from_file_location(f"dense{n}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # as an import would: Numba's cache names the module
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def dense(tmp_path_factory):
    from activemount._kernels import KernelSet

    return KernelSet(load_dense(tmp_path_factory.mktemp("dense")))


def dense_system(k, rng, quadratic=(True, False, True, False)):
    """Random M (SPD), C, K (PSD + diagonal), B, L, Q (symmetric, some outputs 0), T; as p."""
    n, ni, no = k.NDOF, k.NINPUT, k.NOUTPUT

    def spd(scale, floor):
        R = rng.normal(size=(n, n))
        return scale * (R @ R.T / n + floor * np.eye(n))

    M, C, K = spd(1.0, 0.5), spd(50.0, 0.1), spd(1e6, 0.2)
    B = rng.normal(size=(n, ni))
    L = rng.normal(size=(no, n))
    Q = np.zeros((no, n, n))
    for o in range(no):
        if quadratic[o % len(quadratic)]:
            S = rng.normal(size=(n, n))
            Q[o] = 0.5 * (S + S.T)
    T = np.eye(n) + 0.3 * rng.normal(size=(n, n))
    p = np.concatenate([M.ravel(), C.ravel(), K.ravel(), B.ravel(), L.ravel(), Q.ravel(),
                        T.ravel(), np.linalg.inv(T).ravel()])
    assert p.size == k.NCOEF
    return p, dict(M=M, C=C, K=K, B=B, L=L, Q=Q, T=T)


def dense_outputs(s, x):
    """y1, y0, y2 of the outputs for DOF phasors x (numpy)."""
    y1 = s["L"] @ x
    y0 = 0.5 * np.real(np.einsum("i,oij,j->o", x.conj(), s["Q"], x))
    y2 = 0.5 * np.einsum("i,oij,j->o", x, s["Q"], x)
    return y1, y0, y2


def test_unbound_kernel_refuses_to_run():
    from activemount._kernels import frequency
    from activemount._kernels.interface import UnboundKernelError

    with pytest.raises(UnboundKernelError):
        frequency.dof_response_numeric(1.0, np.zeros(3), np.zeros(1), np.zeros(1))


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


def _dense_disc(k, p, s, fs, hold):
    from activemount.timedomain import simulate as timesim

    n = k.NDOF
    A, B, C = np.empty((2 * n, 2 * n)), np.empty((2 * n, k.NINPUT)), np.empty((k.NOUTPUT, 2 * n))
    k.state_space(p, A, B, C)
    ss = timesim.StateSpace(A, B, C, np.zeros((k.NOUTPUT, k.NINPUT)), s["Q"], k.INPUT_NAMES,
                            k.OUTPUT_NAMES, ())
    return timesim.discretize(ss, fs, hold)


def _reference_stepping(disc, s, u, nt):
    """x_{k+1} = Phi x_k + sum_t G[t] u[stride k + t]; y = L q + q^T Q q (numpy)."""
    n = s["M"].shape[0]
    x = np.zeros(disc.Phi.shape[0])
    y = np.empty((nt, s["L"].shape[0]))
    for step in range(nt):
        q = x[:n]
        y[step] = s["L"] @ q + np.einsum("i,oij,j->o", q, s["Q"], q)
        if step < nt - 1:
            x = disc.Phi @ x + sum(disc.G[t] @ u[disc.stride * step + t]
                                   for t in range(disc.G.shape[0]))
    return y, x


@pytest.mark.parametrize("hold", ["zoh", "quadratic"])
def test_dense_stepping_kernels_vs_numpy_loop(dense, hold):
    """simulate_dense, simulate_modal and the block kernels of both holds against a numpy
    loop over the same discretisation, 400 steps of a random input.  Tolerance 1e-9 of the
    largest output (dense: summation order only; modal and blocks: the eigenvector change
    of basis, cond(W) < 1e8 by construction, costs a few more digits)."""
    k = dense
    rng = np.random.default_rng(76)
    p, s = dense_system(k, rng)
    fs = 20 * np.sqrt(sla.eigh(s["K"], s["M"], eigvals_only=True).max())
    disc = _dense_disc(k, p, s, fs, hold)
    assert disc.blocks is not None and disc.modal is not None
    nt = 400
    u = rng.normal(size=(disc.stride * (nt - 1) + disc.G.shape[0], k.NINPUT))
    y_ref, x_ref = _reference_stepping(disc, s, u, nt)
    scale = np.abs(y_ref).max()
    y = np.empty((nt, k.NOUTPUT))
    x_end = np.empty(k.NSTATE)
    k.simulate_dense(disc.Phi, disc.G, disc.stride, p, u, np.zeros(k.NSTATE), y, x_end)
    assert np.abs(y - y_ref).max() < 1e-9 * scale
    assert rel_err(x_end, x_ref) < 1e-9
    lam, Gm, Vq, _ = disc.modal
    z_end = np.empty(lam.size, complex)
    k.simulate_modal(lam, Gm, Vq, disc.stride, p, u, np.zeros(lam.size, complex), y, z_end)
    assert np.abs(y - y_ref).max() < 1e-9 * scale
    Ab, Gb, Vb, Winv = disc.blocks
    kern = k.simulate_blocks_zoh if hold == "zoh" else k.simulate_blocks_quadratic
    s_end = np.empty(k.NSTATE)
    kern(Ab, Gb, Vb, p, u, np.zeros(k.NSTATE), y, s_end)
    assert np.abs(y - y_ref).max() < 1e-9 * scale
    assert rel_err(np.linalg.solve(Winv, s_end), x_ref) < 1e-8


def _reference_adaptive(disc, s, u, acts, errs, refs, xf, length, mu, delta, leak, normalized,
                        k_on, noise, f_max):
    """The multi-channel (Fx)(N)LMS loop of adaptive_blocks, written plainly in numpy."""
    n = s["M"].shape[0]
    nt, na, nc = u.shape[0], acts.size, refs.shape[1]
    u = u.copy()
    w = np.zeros((na, nc, length))
    y = np.empty((nt, s["L"].shape[0]))
    f_out = np.zeros((nt, na))
    x = np.zeros(disc.Phi.shape[0])
    for step in range(nt):
        q = x[:n]
        y[step] = s["L"] @ q + np.einsum("i,oij,j->o", q, s["Q"], q)
        e = y[step, errs] + noise[step]
        lags = [lag for lag in range(length) if step - lag >= 0]
        for a in range(na):
            if step >= k_on:
                for cc in range(nc):
                    taps = xf[[step - lag for lag in lags], :, a, cc]  # (lags, sensors)
                    gain = mu / (delta + np.sum(taps**2)) if normalized else mu
                    grad = taps @ e
                    w[a, cc] *= leak
                    w[a, cc, :len(lags)] -= gain * grad
                f_out[step, a] = sum(w[a, cc, lag] * refs[step - lag, cc] for cc in range(nc)
                                     for lag in lags)
            u[step, acts[a]] += f_out[step, a]
        if np.any(np.abs(f_out[step]) > f_max):
            return y, f_out, step
        x = disc.Phi @ x + disc.G[0] @ u[step]
    return y, f_out, nt


@pytest.mark.parametrize("normalized", [True, False])
def test_dense_adaptive_loop_vs_numpy(dense, normalized):
    """adaptive_blocks_zoh (2 actuators, 2 error sensors, 2 reference components of 3 taps,
    measurement noise, switch-on at step 50) against the plain numpy loop: 1e-9 of the
    largest output and force; then the force limit stops both at the same step."""
    k = dense
    rng = np.random.default_rng(77)
    p, s = dense_system(k, rng)
    wmax = np.sqrt(sla.eigh(s["K"], s["M"], eigvals_only=True).max())
    fs = 20 * wmax
    disc = _dense_disc(k, p, s, fs, "zoh")
    Ab, Gb, Vb, _ = disc.blocks
    nt = 600
    t = np.arange(nt) / fs
    refs = np.column_stack([np.sin(0.05 * wmax * t), np.cos(0.11 * wmax * t)])
    acts, errs = np.array([1, 2], np.int64), np.array([0, 3], np.int64)
    xf = np.ascontiguousarray(rng.normal(size=(nt, 2, 2, 2)) * 0.1 + refs[:, None, None, :])
    noise = 1e-6 * rng.normal(size=(nt, 2))
    u0 = np.zeros((nt, k.NINPUT))
    u0[:, 0] = np.sin(0.05 * wmax * t)
    mu = 0.05 if normalized else 0.5

    def run(f_max):
        y = np.empty((nt, k.NOUTPUT))
        f, e = np.zeros((nt, 2)), np.zeros((nt, 2))
        w = np.zeros((2, 2, 3))
        done = k.adaptive_blocks_zoh(Ab, Gb, Vb, p, u0.copy(), acts, errs, refs, xf, 3, mu,
                                     1e-9, 0.999, normalized, 50, noise, f_max, y, f, e, w,
                                     np.zeros(k.NSTATE), np.empty(k.NSTATE))
        ref = _reference_adaptive(disc, s, u0, acts, errs, refs, xf, 3, mu, 1e-9, 0.999,
                                  normalized, 50, noise, f_max)
        return (y, f, done), ref

    (y, f, done), (y_ref, f_ref, done_ref) = run(1e30)
    assert done == done_ref == nt
    assert np.abs(f[:, 0]).max() > 0 and np.all(f[:50] == 0)
    assert np.abs(y - y_ref).max() < 1e-9 * np.abs(y_ref).max()
    assert np.abs(f - f_ref).max() < 1e-9 * np.abs(f_ref).max()
    limit = 0.5 * np.abs(f_ref).max()
    (_, _, done), (_, _, done_ref) = run(limit)
    assert 50 <= done == done_ref < nt


def test_nlms_filter_vs_numpy_loop():
    """The plant-independent identification filter (NLMS and LMS, leakage) against numpy;
    1e-12 relative (same operations); a diverging step size stops at the non-finite sample."""
    from activemount._kernels.filters import nlms_filter

    rng = np.random.default_rng(78)
    x = rng.normal(size=500)
    d = np.convolve(x, [0.5, -0.2, 0.1])[:500]
    for normalized, mu in ((True, 0.5), (False, 0.02)):
        w, y, e = np.zeros(4), np.empty(500), np.empty(500)
        assert nlms_filter(x, d, 4, mu, 1e-6, 0.9999, normalized, w, y, e) == 500
        wr, yr = np.zeros(4), np.empty(500)
        for i in range(500):
            taps = np.array([x[i - lag] if i - lag >= 0 else 0.0 for lag in range(4)])
            yr[i] = wr @ taps
            g = mu / (1e-6 + taps @ taps) if normalized else mu
            wr = 0.9999 * wr + g * (d[i] - yr[i]) * taps
        assert rel_err(y, yr) < 1e-12 and rel_err(w, wr) < 1e-12
        np.testing.assert_allclose(e, d - y, rtol=0, atol=1e-15)
    w, y, e = np.zeros(4), np.empty(500), np.empty(500)
    n = nlms_filter(x * 1e3, d, 4, 5.0, 0.0, 1.0, False, w, y, e)
    assert n < 500 and not np.isfinite(e[n])


# --- 8. Numba's cache: loaded across processes, never across topologies --------------------------

CACHE_PROBE = """
import json, sys
import numpy as np
import activemount as am
out = {}
for name in sys.argv[1:]:
    m = am.Model(name)
    k = m.kernels
    u = np.arange(1.0, k.NINPUT + 1) + 0.5j
    b0 = np.full(k.NDOF, np.nan, complex)
    k.force_vector(m._coef, u, b0)
    st = k.force_vector.stats
    out[name] = {"b0": [[z.real, z.imag] for z in b0], "ref": [[z.real, z.imag] for z in m.B @ u],
                 "tag": k.tag, "hits": sum(st.cache_hits.values()),
                 "misses": sum(st.cache_misses.values())}
print(json.dumps(out))
"""

COLLIDE_PROBE = """
import json, sys
import numpy as np
from activemount._kernels import binding, frequency
n, tag = int(sys.argv[1]), sys.argv[2]
fv = binding.bind({"force_vector": frequency.force_vector},
                  {"NDOF": n, "NINPUT": 1, "OFF_B": 0}, tag)["force_vector"]
b0 = np.full(n, np.nan, complex)
fv(np.arange(1.0, n + 1), np.ones(1, complex), b0)
st = fv.stats
print(json.dumps({"b0": [z.real for z in b0], "hits": sum(st.cache_hits.values())}))
"""


def _probe(code, args, cache_dir, cwd):
    import json
    import subprocess

    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    proc = subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.splitlines()[-1])


def test_cache_is_loaded_across_processes_and_never_crosses_topologies(tmp_path):
    """paper-5dof and both-active have the same NDOF but different inputs (NINPUT, OFF_B):
    with one shared NUMBA_CACHE_DIR, the first process compiles each topology's
    ``force_vector``, the second (other order) loads both from the cache, and each still
    computes its own B u.  A control binds the same general kernel to two sizes under one
    tag: then the second process does load the first one's machine code (Numba keys on
    source, qualified name and bytecode, not globals) -- the collision the per-topology tag
    prevents."""
    cache = tmp_path / "numba-cache"
    first = _probe(CACHE_PROBE, ["paper-5dof", "both-active"], cache, tmp_path)
    second = _probe(CACHE_PROBE, ["both-active", "paper-5dof"], cache, tmp_path)
    assert first["paper-5dof"]["tag"] != first["both-active"]["tag"]
    for name in ("paper-5dof", "both-active"):
        a, b = first[name], second[name]
        assert (a["misses"], a["hits"]) == (1, 0), (name, a)  # compiled
        assert (b["misses"], b["hits"]) == (0, 1), (name, b)  # loaded from the cache
        assert a["tag"] == b["tag"]
        np.testing.assert_allclose(a["b0"], a["ref"], rtol=1e-15, atol=0)
        assert b["b0"] == a["b0"]
    assert len(first["both-active"]["b0"]) == len(first["paper-5dof"]["b0"])
    assert first["both-active"]["b0"] != first["paper-5dof"]["b0"]
    # control: one tag for two different topologies -> the second gets the first one's code
    small = _probe(COLLIDE_PROBE, ["2", "same"], cache, tmp_path)
    big = _probe(COLLIDE_PROBE, ["3", "same"], cache, tmp_path)
    assert small["b0"] == [1.0, 2.0] and big["hits"] == 1
    assert np.isnan(big["b0"][2]), ("Numba now keys its cache on globals; the per-topology "
                                    "tag is no longer what keeps entries apart")
    fresh = _probe(COLLIDE_PROBE, ["3", "own"], cache, tmp_path)
    assert fresh["b0"] == [1.0, 2.0, 3.0] and fresh["hits"] == 0


def test_online_kernel_cache_is_keyed_on_the_dense_step_it_inlines(tmp_path):
    """Numba's cache watches only a function's own file: the online FxLMS kernel (online.py)
    inlines the dense step of _kernels/stepping.py, so its name carries that file's token,
    and njit_keyed gives a new name, hence a new cache entry, when a keyed file changes."""
    from activemount._kernels import binding, stepping
    from activemount.adaptive import online

    token = binding.source_token(stepping.__file__)[:16]
    assert online.online_fxlms_kernel.py_func.__qualname__ == f"_online_fxlms__{token}"
    src = tmp_path / "helper.py"
    src.write_text("x = 1\n")

    def f(a):
        return a + 1

    first = binding.njit_keyed(f, src)
    src.write_text("x = 2\n")
    second = binding.njit_keyed(f, src)
    assert first.py_func.__qualname__ != second.py_func.__qualname__
    assert first.py_func(1) == second.py_func(1) == 2  # the same code (nothing compiled)


def test_kernel_tag_follows_the_generated_source(tmp_path):
    """A re-derived topology (any change of its generated module's text) gets a new tag, so
    its kernels never load the machine code of the previous derivation."""
    from activemount._kernels import KernelSet

    mod = load_dense(tmp_path)
    tag = KernelSet(mod, cache=False).tag
    assert tag.startswith("dense7_") and KernelSet(mod, cache=False).tag == tag
    path = Path(mod.__file__)
    path.write_text(path.read_text(encoding="utf-8") + "\n# re-derived\n", encoding="utf-8")
    assert KernelSet(mod, cache=False).tag != tag


# --- helpers the generated code calls (activemount._kernels.helpers) ----------------------------

def test_pair_helpers_are_complex_arithmetic():
    """cinv and cmul on (re, im) pairs against Python's complex arithmetic at seeded random
    values: relative 4 eps (the same real formulas; CPython's complex division scales)."""
    from activemount._kernels.helpers import cinv, cmul

    rng = np.random.default_rng(5)
    for a, b in rng.standard_normal((50, 2, 2)) * 10.0 ** rng.integers(-3, 4, (50, 2, 1)):
        za, zb = complex(*a), complex(*b)
        for got, want in ((complex(*cinv(*a)), 1 / za), (complex(*cmul(*a, *b)), za * zb)):
            assert abs(got - want) <= 4 * np.finfo(float).eps * abs(want), (a, b)
    assert cmul(1.5, -2.0, 0.25, 4.0) == (1.5 * 0.25 - -2.0 * 4.0, 1.5 * 4.0 + -2.0 * 0.25)
    q = 1.0 / (3.0 * 3.0 + 4.0 * 4.0)
    assert cinv(3.0, 4.0) == (3.0 * q, -4.0 * q)  # exactly the formula lanes.py emitted


def test_outer_helpers_add_to_the_upper_triangle_only():
    """add_square_upper adds w w^T, add_sym_outer_upper u v^T + v u^T, on the given DOFs,
    upper triangle of the block, nothing else (the generated Jacobian mirrors the lower
    triangle itself)."""
    from activemount._kernels.helpers import add_square_upper, add_sym_outer_upper

    n, start, cols = 4, 3, (0, 2, 3)
    w, u = np.array([1.0, -2.0, 0.5]), np.array([0.25, 3.0, -1.5])
    for add, args, full in ((add_square_upper, (tuple(w),), np.outer(w, w)),
                            (add_sym_outer_upper, (tuple(u), tuple(w)),
                             np.outer(u, w) + np.outer(w, u))):
        dc = np.full((2, start + n * n + 2), 7.0)
        add(dc, 1, start, n, cols, *args)
        block = np.full((n, n), 7.0)
        for a, ca in enumerate(cols):
            for b, cb in enumerate(cols):
                if ca <= cb:
                    block[ca, cb] += full[a, b]
        assert np.array_equal(dc[1, start:start + n * n].reshape(n, n), block), add
        assert np.all(dc[0] == 7.0) and np.all(dc[1, :start] == 7.0) and np.all(dc[1, -2:] == 7.0)
