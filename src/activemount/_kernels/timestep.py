"""Time-domain numerics: the state space of Eq. 33-36 and the stepping loops.

x = [q, q_dot] (NSTATE = 2 NDOF).  One step: x_{k+1} = Phi x_k + sum_t G[t] u[stride k + t],
where the taps G come from the hold (zero-order: 1 tap at t_k; quadratic: 3 taps at t_k,
t_k + dt/2, t_k + dt).  Outputs are evaluated from q at every t_k.

General code, compiled per topology (:mod:`.binding`).  The register-resident block stepping
uses the topology's unrolled pieces (``blocks_step``, ``blocks_positions`` and the output map
``output_values``: straight-line, generated, inlined); the loops around them, including the
adaptive controller, are here.
"""

from __future__ import annotations

import numpy as np
from numba.np.unsafe.ndarray import to_fixed_tuple

from .binding import FAST, kernel
from .interface import (
    NCOEF,
    NDOF,
    NINPUT,
    NOUTPUT,
    NSTATE,
    OFF_B,
    OFF_C,
    OFF_K,
    OFF_L,
    OFF_M,
    blocks_modes,
    blocks_positions,
    blocks_shapes,
    blocks_step,
    blocks_taps,
    coefficients,
    output_values,
)
from .stepping import dense_step


@kernel()
def state_space(p, A, B, C):
    """Continuous state space of Eq. 33-36 with x = [q, q_dot] (NSTATE = 2 NDOF).

    A = [[0, I], [-M^-1 K, -M^-1 C]] (NSTATE, NSTATE); B = [[0], [M^-1 B_f]] (NSTATE,
    NINPUT), one column per input; C = [L, 0] (NOUTPUT, NSTATE): the linear part of every
    named output (quadratic trends add q^T Q q, see OFF_Q); D = 0.
    """
    c = np.empty(NCOEF)
    coefficients(p, c)
    n = NDOF
    M = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            M[i, j] = c[OFF_M + i * n + j]
    Minv = np.linalg.inv(M)
    A[:, :] = 0.0
    B[:, :] = 0.0
    C[:, :] = 0.0
    for i in range(n):
        A[i, n + i] = 1.0
        for j in range(n):
            acc_k = 0.0
            acc_c = 0.0
            for m in range(n):
                acc_k += Minv[i, m] * c[OFF_K + m * n + j]
                acc_c += Minv[i, m] * c[OFF_C + m * n + j]
            A[n + i, j] = -acc_k
            A[n + i, n + j] = -acc_c
        for k in range(NINPUT):
            acc = 0.0
            for m in range(n):
                acc += Minv[i, m] * c[OFF_B + m * NINPUT + k]
            B[n + i, k] = acc
    for o in range(NOUTPUT):
        for j in range(n):
            C[o, j] = c[OFF_L + o * n + j]


@kernel(fastmath=FAST)
def simulate_dense(Phi, G, stride, c, u, x0, y, x_end):
    """Step the discretised state space with dense matrices.

    Phi : (NSTATE, NSTATE); G : (NTAP, NSTATE, NINPUT); stride : int (rows of u per step);
    c : (NCOEF,) from ``coefficients``; u : (stride * (NT - 1) + NTAP, NINPUT) [N];
    x0 : (NSTATE,); y : (NT, NOUTPUT) [m] filled; x_end : (NSTATE,) state at the last step.
    """
    x = x0.copy()
    xn = np.empty(NSTATE)
    nt = y.shape[0]
    for k in range(nt):
        output_values(c, to_fixed_tuple(x, NDOF), y, k)
        if k == nt - 1:
            break
        dense_step(Phi, G, u, stride * k, x, xn, NSTATE, NINPUT)
    x_end[:] = x


@kernel(fastmath=FAST)
def simulate_modal(lam, Gm, Vq, stride, c, u, z0, y, z_end):
    """Step the discretised state space in modal coordinates z (x = Re(V z) with one mode of
    each complex-conjugate pair, weight 2 folded into Vq).

    lam : (NM,) complex eigenvalues of Phi; Gm : (NTAP, NM, NINPUT) complex modal taps;
    Vq : (NDOF, NM) complex, q = Re(Vq z); z0, z_end : (NM,) complex; other arguments as in
    :func:`simulate_dense`.
    """
    ntap = Gm.shape[0]
    nm = lam.shape[0]
    lr, li = lam.real.copy(), lam.imag.copy()
    gr, gi = Gm.real.copy(), Gm.imag.copy()
    vr, vi = Vq.real.copy(), Vq.imag.copy()
    zr, zi = z0.real.copy(), z0.imag.copy()
    q = np.empty(NDOF)
    nt = y.shape[0]
    for k in range(nt):
        for i in range(NDOF):
            acc = 0.0
            for r in range(nm):
                acc += vr[i, r] * zr[r] - vi[i, r] * zi[r]
            q[i] = acc
        output_values(c, to_fixed_tuple(q, NDOF), y, k)
        if k == nt - 1:
            break
        for r in range(nm):
            ar = lr[r] * zr[r] - li[r] * zi[r]
            ai = lr[r] * zi[r] + li[r] * zr[r]
            for t in range(ntap):
                row = stride * k + t
                for m in range(NINPUT):
                    ar += gr[t, r, m] * u[row, m]
                    ai += gi[t, r, m] * u[row, m]
            zr[r] = ar
            zi[r] = ai
    for r in range(nm):
        z_end[r] = complex(zr[r], zi[r])


@kernel(fastmath=FAST)
def simulate_blocks(Ab, Gb, Vb, c, u, state0, y, state_end):
    """Step in real modal block form, the state held in registers (a tuple of scalars).

    s = W^-1 x with Phi = W blockdiag(Ab) W^-1; Ab : (NDOF, 2, 2) blocks (a complex pair or
    two real eigenvalues); Gb : (NTAP, NSTATE, NINPUT) = W^-1 G; Vb : (NDOF, NSTATE) =
    W[:NDOF]; u : (stride (NT - 1) + NTAP, NINPUT) [N] (stride 1, NTAP 1 for the zero-order
    hold; 2 and 3 for the quadratic hold: the ``blocks_step`` variant); y : (NT, NOUTPUT).
    """
    a = blocks_modes(Ab)
    g = blocks_taps(Gb)
    v = blocks_shapes(Vb)
    s = to_fixed_tuple(state0, NSTATE)
    nt = y.shape[0]
    for k in range(nt):
        output_values(c, blocks_positions(v, s), y, k)
        if k == nt - 1:
            break
        s = blocks_step(a, g, s, u, k)
    for r in range(NSTATE):
        state_end[r] = s[r]


@kernel()  # no fastmath: it would fold the divergence guard
def adaptive_blocks(Ab, Gb, Vb, c, u, acts, errs, refs, xf, length, mu, delta, leak,
                    normalized, k_on, noise, f_max, f_lim, sat_mode, sat_leak, y, f_out, e_out,
                    w, state0, state_end, feed):
    """Closed-loop multi-channel (Fx)(N)LMS stepped with the plant in real modal block form.

    NA actuators (input columns ``acts``), NE error sensors (output indices ``errs``), NC
    reference components ``refs`` (NT, NC) with ``length`` taps each.  At step k the errors
    e_k[s] = y[k, errs[s]] + sum_i feed[s, i] u[k - 1, i] + noise[k, s] are measured (``feed``
    (NE, NINPUT): a sensor's feedthrough from the inputs, read at t_k- where the input held
    over [t_k-1, t_k) still acts, before the controller computes f_k; zeros for sensors
    without one); from k >= k_on every weight vector
    (actuator a, component cc) is updated,
    ``w[a, cc] <- leak w[a, cc] - mu_k sum_s e_k[s] xf_taps[s, a, cc]`` with
    ``mu_k = mu / (delta + sum_s |xf_taps[s, a, cc]|^2)`` (NLMS) or ``mu`` (LMS), where
    xf[k, s, a, cc] is the reference cc filtered by the secondary-path estimate from actuator
    a to sensor s (for plain NLMS, minus the reference: the path is ignored); then
    ``f_a = sum w[a, cc, l] refs[k - l, cc]`` is added to input ``acts[a]`` and held over
    [t_k, t_k+1).  A non-finite force or |f_a| > f_max stops the run.  The plant arguments
    are those of :func:`simulate_blocks` (zero-order hold: the controller drives a DAC).
    Saturation (:mod:`activemount.timedomain.saturation`): a command |f_a| > f_lim[a] is
    applied (and written to ``f_out``) as +-f_lim[a] exactly; ``sat_mode`` 1 then multiplies
    the actuator's weights by ``1 - sat_leak``, 2 scales them by ``f_lim[a] / |f_a|``, 0
    leaves them (the divergence guard sees the command).

    Returns the number of steps completed (``y.shape[0]`` unless the guard stopped it).
    """
    a = blocks_modes(Ab)
    g = blocks_taps(Gb)
    v = blocks_shapes(Vb)
    s = to_fixed_tuple(state0, NSTATE)
    nt = y.shape[0]
    ncomp = refs.shape[1]
    na = acts.shape[0]
    ne = errs.shape[0]
    ek = np.zeros(ne)
    done = nt
    for k in range(nt):
        output_values(c, blocks_positions(v, s), y, k)
        for se in range(ne):
            ek[se] = y[k, errs[se]] + noise[k, se]
            if k > 0:
                for i in range(feed.shape[1]):
                    ek[se] += feed[se, i] * u[k - 1, i]
            e_out[k, se] = ek[se]
        stop = False
        for act in range(na):
            f = 0.0
            if k >= k_on:
                for cc in range(ncomp):
                    gain = mu
                    if normalized:
                        pw = delta
                        for se in range(ne):
                            for lag in range(length):
                                if k - lag >= 0:
                                    pw += xf[k - lag, se, act, cc] * xf[k - lag, se, act, cc]
                        gain = mu / pw if pw > 0.0 else 0.0
                    for lag in range(length):
                        grad = 0.0
                        if k - lag >= 0:
                            for se in range(ne):
                                grad += ek[se] * xf[k - lag, se, act, cc]
                        w[act, cc, lag] = leak * w[act, cc, lag] - gain * grad
                for cc in range(ncomp):
                    for lag in range(length):
                        if k - lag >= 0:
                            f += w[act, cc, lag] * refs[k - lag, cc]
                if not (abs(f) <= f_max):
                    stop = True
                elif abs(f) > f_lim[act]:
                    scale = 1.0
                    if sat_mode == 1:
                        scale = 1.0 - sat_leak
                    elif sat_mode == 2:
                        scale = f_lim[act] / abs(f)
                    if scale != 1.0:
                        for cc in range(ncomp):
                            for lag in range(length):
                                w[act, cc, lag] *= scale
                    f = f_lim[act] if f > 0.0 else -f_lim[act]
            f_out[k, act] = f
            u[k, acts[act]] += f
        if stop:
            done = k
            break
        if k == nt - 1:
            break
        s = blocks_step(a, g, s, u, k)
    for r in range(NSTATE):
        state_end[r] = s[r]
    return done
