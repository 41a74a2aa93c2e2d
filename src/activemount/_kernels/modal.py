"""The evaluation kernel of pole-residue sweeps (:mod:`activemount.sweep.modal`): every
frequency of a parameter set from its poles and residues, parallel over sets.

Plain njit, not a per-topology kernel: the sizes come from the arguments.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

#: frequencies per block of the evaluation kernel (its work arrays stay in the L1 cache)
BLOCK = 128
#: Markov parameters ``[Cq Cv] A^j b`` (j < MOMENTS) taken exactly above the largest pole: there
#: the residues' sum cancels (a displacement rolls off as omega^-2 or faster) and their
#: round-off would dominate, so ``y1 = sum_j m_j (i omega)^-(j+1) + (i omega)^-MOMENTS
#: sum_k R_k lambda_k^MOMENTS / (i omega - lambda_k)`` is used there (an identity)
MOMENTS = 4  # written out in moment_form


@njit(inline="always")
def accumulate(r, rp, hi, er, ei, ar, ai, nb):
    """ar + i ai += (r, or rp where hi) (er + i ei) over the block's nb lanes."""
    rr, ri, pr, pi = r.real, r.imag, rp.real, rp.imag
    for t in range(nb):
        cr = pr if hi[t] else rr
        ci = pi if hi[t] else ri
        ar[t] += cr * er[t] - ci * ei[t]
        ai[t] += cr * ei[t] + ci * er[t]


@njit(inline="always")
def accumulate_pair(r, rp, lam, hi, er, ei, fr, fi, ar, ai, nb):
    """ar + i ai += a pole pair's terms, R / (i w - lam) + conj(R) / (i w - conj(lam)) =
    (a + i b w) / D with a = -2 Re(R conj(lam)), b = 2 Re R (rp for r where hi), from
    (er + i ei) = 1 / D and (fr + i fi) = w / D."""
    a = -2.0 * (r.real * lam.real + r.imag * lam.imag)
    b = 2.0 * r.real
    ap = -2.0 * (rp.real * lam.real + rp.imag * lam.imag)
    bp = 2.0 * rp.real
    for t in range(nb):
        ca = ap if hi[t] else a
        cb = bp if hi[t] else b
        ar[t] += ca * er[t] - cb * fi[t]
        ai[t] += ca * ei[t] + cb * fr[t]


@njit(inline="always")
def moment_form(v, hi, mom, ar, ai, nb):
    """Where hi: the remainder sums (ar, ai) of every row into sum_j mom_j z^(j+1) +
    z^4 (ar + i ai), z = 1 / (i w) = -i v (v = 1 / w; MOMENTS = 4, written out)."""
    for o in range(mom.shape[1]):
        a0, b0 = mom[0, o].real, mom[0, o].imag
        a1, b1 = mom[1, o].real, mom[1, o].imag
        a2, b2 = mom[2, o].real, mom[2, o].imag
        a3, b3 = mom[3, o].real, mom[3, o].imag
        x = ar[o]
        y = ai[o]
        for t in range(nb):
            v1 = v[t]
            v2 = v1 * v1
            v3 = v2 * v1
            v4 = v2 * v2
            pr = b0 * v1 - a1 * v2 - b2 * v3 + a3 * v4 + v4 * x[t]
            pi = -a0 * v1 - b1 * v2 + a2 * v3 + b3 * v4 + v4 * y[t]
            x[t] = pr if hi[t] else x[t]
            y[t] = pi if hi[t] else y[t]


@njit(parallel=True, cache=True, error_model="numpy")
def modal_eval(omega, lam, R, RP, d, Rx, RxP, Q, quad, top, mom, momx, kind, phase, re, im,
               rms):
    """Re, Im and RMS (NS, NW, NP) of the positions from the poles ``lam`` (NS, M), the
    residues ``R`` (NS, NP, M) and ``RP = R lam^MOMENTS`` (used from the set's ``top`` =
    max |lam| on, with the Markov parameters ``mom`` (NS, MOMENTS, NP)), the direct part
    ``d`` (NS, NP), and for the quadratic positions (``quad`` >= 0: their index into ``Q``
    (NS, NQ, NDOF, NDOF)) the DOF phasors from ``Rx``, ``RxP``, ``momx`` likewise.  A pole
    with ``kind`` 1 is summed with its conjugate partner (``kind`` 2, skipped): residues of a
    real input, the fundamental then multiplied by ``phase`` (NS,).
    """
    ns, nw, npos = re.shape
    m = lam.shape[1]
    nx = Rx.shape[1]
    nd = Q.shape[2]
    for s in prange(ns):
        er = np.empty(BLOCK)
        ei = np.empty(BLOCK)
        hi = np.empty(BLOCK, np.bool_)
        v = np.empty(BLOCK)
        fr = np.empty(BLOCK)
        fi = np.empty(BLOCK)
        ar = np.empty((npos, BLOCK))
        ai = np.empty((npos, BLOCK))
        xr = np.empty((nx, BLOCK))
        xi = np.empty((nx, BLOCK))
        for w0 in range(0, nw, BLOCK):
            nb = min(BLOCK, nw - w0)
            for t in range(nb):
                hi[t] = omega[w0 + t] >= top[s]
                v[t] = 1.0 / omega[w0 + t]
            ar[:, :] = 0.0
            ai[:, :] = 0.0
            xr[:, :] = 0.0
            xi[:, :] = 0.0
            for j in range(m):
                kd = kind[s, j]
                if kd == 2:
                    continue
                lr = lam[s, j].real
                li = lam[s, j].imag
                if kd == 0:
                    for t in range(nb):  # 1 / (i omega - lambda)
                        a = -lr
                        b = omega[w0 + t] - li
                        inv = 1.0 / (a * a + b * b)
                        er[t] = a * inv
                        ei[t] = -b * inv
                    for o in range(npos):
                        accumulate(R[s, o, j], RP[s, o, j], hi, er, ei, ar[o], ai[o], nb)
                    for q in range(nx):
                        accumulate(Rx[s, q, j], RxP[s, q, j], hi, er, ei, xr[q], xi[q], nb)
                    continue
                m2 = lr * lr + li * li
                for t in range(nb):  # 1 / D, D = (i w - lambda)(i w - conj(lambda))
                    w = omega[w0 + t]
                    dr = m2 - w * w
                    di = -2.0 * w * lr
                    inv = 1.0 / (dr * dr + di * di)
                    er[t] = dr * inv
                    ei[t] = -di * inv
                    fr[t] = w * er[t]
                    fi[t] = w * ei[t]
                for o in range(npos):
                    accumulate_pair(R[s, o, j], RP[s, o, j], lam[s, j], hi, er, ei, fr, fi,
                                    ar[o], ai[o], nb)
                for q in range(nx):
                    accumulate_pair(Rx[s, q, j], RxP[s, q, j], lam[s, j], hi, er, ei, fr, fi,
                                    xr[q], xi[q], nb)
            moment_form(v, hi, mom[s], ar, ai, nb)
            moment_form(v, hi, momx[s], xr, xi, nb)
            for t in range(nb):
                pr = phase[s].real
                pi = phase[s].imag
                for o in range(npos):  # the phase of the inputs; the DOF phasors x keep
                    # theirs (y0 and |y2| do not change with it)
                    yr = pr * ar[o, t] - pi * ai[o, t] + d[s, o].real
                    yi = pr * ai[o, t] + pi * ar[o, t] + d[s, o].imag
                    re[s, w0 + t, o] = yr
                    im[s, w0 + t, o] = yi
                    y0 = 0.0
                    y2r = 0.0
                    y2i = 0.0
                    iq = quad[o]
                    if iq >= 0:
                        for i in range(nd):
                            for jj in range(nd):
                                qv = Q[s, iq, i, jj]
                                if qv != 0.0:
                                    y0 += qv * (xr[i, t] * xr[jj, t] + xi[i, t] * xi[jj, t])
                                    y2r += qv * (xr[i, t] * xr[jj, t] - xi[i, t] * xi[jj, t])
                                    y2i += qv * (xr[i, t] * xi[jj, t] + xi[i, t] * xr[jj, t])
                        y0 *= 0.5
                        y2r *= 0.5
                        y2i *= 0.5
                    rms[s, w0 + t, o] = np.sqrt(y0 * y0 + 0.5 * (yr * yr + yi * yi)
                                                + 0.5 * (y2r * y2r + y2i * y2i))
