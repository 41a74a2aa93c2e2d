"""The dense state step, written once for the kernels that step x = [q, q_dot] with dense
matrices: :func:`.timestep.simulate_dense` and the online-identification FxLMS loop
(:mod:`activemount.adaptive.online`).

A caller compiled with ``cache=True`` inlines it, and Numba's on-disk cache watches only the
caller's own file: a caller outside this package must carry this file's source in its cache
key (:func:`.binding.njit_keyed`); the kernels bound per topology do (their token covers
every ``_kernels/*.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(inline="always")
def dense_step(Phi, G, u, row, x, xn, ns, nin):
    """x <- Phi x + sum_t G[t] u[row + t], in place (``xn`` is scratch of x's size).

    Phi : (ns, ns); G : (NTAP, ns, nin) the hold's input taps; u : (rows, nin) [N].  The
    sizes are arguments so that a caller with compile-time sizes (a kernel bound to a
    topology) gives the loops fixed trip counts.
    """
    for i in range(ns):
        acc = 0.0
        for j in range(ns):
            acc += Phi[i, j] * x[j]
        for t in range(G.shape[0]):
            for m in range(nin):
                acc += G[t, i, m] * u[row + t, m]
        xn[i] = acc
    for i in range(ns):
        x[i] = xn[i]


@njit(cache=True)
def dense_states(Phi, G, stride, u, x0, X):
    """Step x = [q, q_dot] with dense matrices from x0, the state at every step into X.

    Phi : (ns, ns); G : (NTAP, ns, nin); stride : rows of u per step; u : (rows, nin) [N];
    x0 : (ns,); X : (NT, ns), row k the state at step k (before the input of step k acts).
    Plain njit (the sizes come from the arguments): the state trajectory the output maps
    with a velocity or input part read (:func:`activemount.timedomain.simulate.rate_outputs`).
    """
    ns, nin = Phi.shape[0], u.shape[1]
    x = x0.copy()
    xn = np.empty(ns)
    nt = X.shape[0]
    for k in range(nt):
        for i in range(ns):
            X[k, i] = x[i]
        if k == nt - 1:
            break
        dense_step(Phi, G, u, stride * k, x, xn, ns, nin)
