"""Shared by the tests of activemount._kernels: a dense n-DOF test topology.

activemount._kernels is written once and compiled per topology.  Here it is bound to a
synthetic n-DOF topology whose "generated" pieces are plain dense loops (c is the parameter
vector itself: M, C, K, B, L, Q, T, Pi of a random system), so the solvers, sweeps, modes,
state space and stepping loops are checked directly against numpy / scipy on sizes no
shipped topology has."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

DENSE = '''"""Dense test topology (written by tests/_kernels/conftest.py): p is the coefficient vector."""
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


def _dense_disc(k, p, s, fs, hold):
    from activemount.timedomain import simulate as timesim

    n = k.NDOF
    A, B, C = np.empty((2 * n, 2 * n)), np.empty((2 * n, k.NINPUT)), np.empty((k.NOUTPUT, 2 * n))
    k.state_space(p, A, B, C)
    ss = timesim.StateSpace(A, B, C, np.zeros((k.NOUTPUT, k.NINPUT)), s["Q"], k.INPUT_NAMES,
                            k.OUTPUT_NAMES, ())
    return timesim.discretize(ss, fs, hold)


def same_bits(a, b) -> bool:
    """Equal to the bit, the sign of a zero included (it flips a phase of 180 deg to -180
    deg): same dtype, shape, nan positions and bytes elsewhere (a nan's sign and payload,
    which no output shows, may differ)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    fa, fb = a.view(float) if a.dtype == complex else a, b.view(float) if b.dtype == complex else b
    nan = np.isnan(fa)
    return np.array_equal(nan, np.isnan(fb)) and fa[~nan].tobytes() == fb[~nan].tobytes()
