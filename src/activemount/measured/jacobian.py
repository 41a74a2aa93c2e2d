"""Model receptances on a measurement's channels and their exact parameter derivatives.

The model's receptance of channel (output o, input m) at omega is
``H = L_o x``, ``x = Z^-1 B_m`` with the dynamic stiffness ``Z = K - omega^2 M + i omega C``.
Its derivative with respect to a parameter p is exact::

    dx/dp = Z^-1 (dB_m/dp - dZ/dp x),    dH/dp = dL_o/dp x + L_o dx/dp,
    dZ/dp = dK/dp - omega^2 dM/dp + i omega dC/dp,

(plus, for hysteretic and fractional axes, delta_a(omega) g_a g_a^T in Z and its derivative),

where dM/dp, dC/dp, dK/dp, dB/dp, dL/dp are the symbolically derived sensitivities of the
generated ``coefficient_jacobian`` kernel (derivation/sensitivity.py): one LU factorisation
of Z per frequency serves H and every parameter's derivative (:func:`frf_jacobian`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model.outputs import rate_part_jacobian, rate_rows
from .measurement import Measurement


@njit(cache=True, error_model="numpy")
def _lu_factor(A, piv):
    """In-place LU with partial pivoting of the complex (n, n) A; piv (n,) int64."""
    n = A.shape[0]
    for k in range(n):
        p = k
        best = abs(A[k, k])
        for i in range(k + 1, n):
            v = abs(A[i, k])
            if v > best:
                best = v
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                t = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = t
        inv = 1.0 / A[k, k]
        for i in range(k + 1, n):
            A[i, k] *= inv
            f = A[i, k]
            for j in range(k + 1, n):
                A[i, j] -= f * A[k, j]


@njit(cache=True, error_model="numpy")
def _lu_solve(A, piv, X):
    """Solve in place for the columns of X (n, m) with the factors of :func:`_lu_factor`."""
    n = A.shape[0]
    m = X.shape[1]
    for k in range(n):
        p = piv[k]
        if p != k:
            for c in range(m):
                t = X[k, c]
                X[k, c] = X[p, c]
                X[p, c] = t
    for c in range(m):
        for i in range(1, n):
            acc = X[i, c]
            for j in range(i):
                acc -= A[i, j] * X[j, c]
            X[i, c] = acc
        for i in range(n - 1, -1, -1):
            acc = X[i, c]
            for j in range(i + 1, n):
                acc -= A[i, j] * X[j, c]
            X[i, c] = acc / A[i, i]


@njit(cache=True, error_model="numpy")
def _axis_delta(wv, code, k, s, t, dk, ds, dt):
    """k*(w) - k of a frequency-dependent axis (code 1 hysteretic i s k, 2 fractional
    s (i w)^t) and its derivative from the derivatives dk, ds, dt of its parameters."""
    if code == 1.0:
        return complex(0.0, s * k), complex(0.0, ds * k + s * dk)
    w = abs(wv)
    if w == 0.0:
        return 0j, 0j
    base = w**t * complex(np.cos(0.5 * np.pi * t), np.sin(0.5 * np.pi * t))
    return s * base, ds * base + s * base * complex(np.log(w), 0.5 * np.pi) * dt


@njit(cache=True, error_model="numpy")
def _add_fdep(wv, c, dc, q, n, of, nf, Z):
    """Z += sum_a delta_a g_a g_a^T (q < 0), or its derivative with respect to parameter row
    q of dc (q >= 0): the frequency-dependent axes (F block at ``of``, ``nf`` rows)."""
    for a in range(nf):
        r = of + a * (4 + n)
        if q < 0:
            d, _ = _axis_delta(wv, c[r], c[r + 1], c[r + 2], c[r + 3], 0.0, 0.0, 0.0)
            for i in range(n):
                for j in range(n):
                    Z[i, j] += d * c[r + 4 + i] * c[r + 4 + j]
            continue
        d, dd = _axis_delta(wv, c[r], c[r + 1], c[r + 2], c[r + 3], dc[q, r + 1],
                            dc[q, r + 2], dc[q, r + 3])
        for i in range(n):
            gi, dgi = c[r + 4 + i], dc[q, r + 4 + i]
            for j in range(n):
                gj, dgj = c[r + 4 + j], dc[q, r + 4 + j]
                Z[i, j] += dd * gi * gj + d * (dgi * gj + gi * dgj)


@njit(cache=True, error_model="numpy")
def frf_jacobian(omega, c, dc, n, nin, offs, in_idx, ch_out, ch_in, prm, H, J):
    """Receptances H (NW, NCH) and their derivatives J (NW, NCH, NP) for channels
    (output ``ch_out[j]``, input ``in_idx[ch_in[j]]``) over ``omega`` [rad/s].

    c (NCOEF,) from ``coefficients``; dc (NPARAM, NCOEF) from ``coefficient_jacobian``;
    offs = [OFF_M, OFF_C, OFF_K, OFF_B, OFF_L, OFF_F, NFDEP]; prm (NP,) the parameter rows of
    dc.  Frequency-dependent axes (NFDEP > 0) add delta_a(w) g_a g_a^T to Z and its exact
    derivative to dZ/dp.
    """
    om, oc, ok, ob, ol = offs[0], offs[1], offs[2], offs[3], offs[4]
    of, nf = offs[5], offs[6]
    DZ = np.empty((n, n), np.complex128)
    nu = in_idx.shape[0]
    npar = prm.shape[0]
    nch = ch_out.shape[0]
    Z = np.empty((n, n), np.complex128)
    piv = np.empty(n, np.int64)
    X = np.empty((n, nu), np.complex128)
    R = np.empty((n, nu * npar), np.complex128)
    for w in range(omega.shape[0]):
        wv = omega[w]
        w2 = wv * wv
        for i in range(n):
            for j in range(n):
                Z[i, j] = complex(c[ok + i * n + j] - w2 * c[om + i * n + j],
                                  wv * c[oc + i * n + j])
            for m in range(nu):
                X[i, m] = c[ob + i * nin + in_idx[m]]
        _add_fdep(wv, c, dc, -1, n, of, nf, Z)
        _lu_factor(Z, piv)
        _lu_solve(Z, piv, X)
        for a in range(npar):
            q = prm[a]
            for i in range(n):
                for j in range(n):
                    DZ[i, j] = complex(dc[q, ok + i * n + j] - w2 * dc[q, om + i * n + j],
                                       wv * dc[q, oc + i * n + j])
            _add_fdep(wv, c, dc, q, n, of, nf, DZ)
            for i in range(n):
                for m in range(nu):
                    acc = complex(dc[q, ob + i * nin + in_idx[m]], 0.0)
                    for j in range(n):
                        acc -= DZ[i, j] * X[j, m]
                    R[i, m + nu * a] = acc
        _lu_solve(Z, piv, R)
        for ch in range(nch):
            o = ch_out[ch]
            m = ch_in[ch]
            acc = 0j
            for i in range(n):
                acc += c[ol + o * n + i] * X[i, m]
            H[w, ch] = acc
            for a in range(npar):
                q = prm[a]
                acc = 0j
                for i in range(n):
                    acc += dc[q, ol + o * n + i] * X[i, m] + c[ol + o * n + i] * R[i, m + nu * a]
                J[w, ch, a] = acc


def jacobian_offsets(kernels) -> np.ndarray:
    """The ``offs`` of :func:`frf_jacobian` for a topology's kernels.

    Parameters
    ----------
    kernels : KernelSet
        A topology's kernels.

    Returns
    -------
    ndarray (7,) int64
        OFF_M, OFF_C, OFF_K, OFF_B, OFF_L, OFF_F, NFDEP.
    """
    k = kernels
    return np.array([k.OFF_M, k.OFF_C, k.OFF_K, k.OFF_B, k.OFF_L, getattr(k, "OFF_F", 0),
                     getattr(k, "NFDEP", 0)], np.int64)


def model_frf(model, measurement: Measurement, vary=(), params=None):
    """Model receptances on a measurement's channels and their derivatives.

    Parameters
    ----------
    model : Model
    measurement : Measurement
        Validated against ``model`` (channels and frequencies).
    vary : sequence of str
        Parameters to differentiate with respect to.
    params : ndarray (NPARAM,), optional
        SI parameter vector (default ``model.params``).

    Returns
    -------
    H : ndarray (NW, NCH) complex [m/N]
        (a force, velocity or acceleration output: in its unit per input unit, with its
        rate part ``(i w Lv - w^2 La) x + Du e``, :func:`activemount.model.outputs.
        rate_part_jacobian`)
    J : ndarray (NW, NCH, len(vary)) complex [m/N per SI unit]: dH/dp
    """
    k = model.kernels
    p = model.params.array() if params is None else np.ascontiguousarray(params, float)
    c = np.empty(k.NCOEF)
    k.coefficients(p, c)
    dc = np.empty((k.NPARAM, k.NCOEF))
    k.coefficient_jacobian(p, dc)
    ins = sorted(set(measurement.inputs), key=measurement.inputs.index)
    in_idx = np.array([k.INPUT_NAMES.index(i) for i in ins], np.int64)
    ch_out = np.array([k.OUTPUT_NAMES.index(o) for o in measurement.outputs], np.int64)
    ch_in = np.array([ins.index(i) for i in measurement.inputs], np.int64)
    prm = np.array([k.PARAM_NAMES.index(v) for v in vary], np.int64)
    offs = jacobian_offsets(k)
    nw, nch = measurement.freq_hz.size, ch_out.size
    H = np.empty((nw, nch), np.complex128)
    J = np.empty((nw, nch, prm.size), np.complex128)
    frf_jacobian(np.ascontiguousarray(measurement.omega), c, dc, k.NDOF, k.NINPUT, offs,
                 in_idx, ch_out, ch_in, prm, H, J)
    if set(ch_out.tolist()) & set(rate_rows(k)):  # a force, velocity, acceleration
        R, dR = rate_part_jacobian(k, p, prm, measurement.omega, (ch_out, in_idx[ch_in]))
        H, J = H + R, J + dR
    return H, J
