"""Sampling the inputs of a time simulation in one pass: plant-independent.

:func:`sample_sines` evaluates every sine input (:class:`activemount.signals.Sine`) and the
sample times with the operations :class:`~activemount.signals.Sine` and NumPy perform, in one
pass over the rows and without temporaries (no fastmath: the same roundings, so the same
samples where NumPy's ``cos`` is the C library's).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def sample_sines(rate, amp, omega, phase, cols, u, fs, timepts):
    """``u[i, cols[j]] = amp[j] cos(omega[j] (i / rate) + phase[j])`` for every row i of u
    (rows at ``rate`` [Hz]; omega [rad/s], phase [rad]) and ``timepts[k] = k / fs`` [s]."""
    for i in range(u.shape[0]):
        t = i / rate
        for j in range(cols.shape[0]):
            u[i, cols[j]] = amp[j] * np.cos(omega[j] * t + phase[j])
    for k in range(timepts.shape[0]):
        timepts[k] = k / fs
