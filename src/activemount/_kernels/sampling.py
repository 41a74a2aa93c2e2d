"""Sampling the inputs of a time simulation in one pass: plant-independent.

:func:`sample_sines` evaluates every sine input (:class:`activemount.timedomain.signals.Sine`) and the
sample times in one pass over the rows, with two C-library ``cos``/``sin`` calls per block of
:data:`BLOCK` rows instead of one per sample: row ``b BLOCK + n`` of a sine is the real part of
its anchor phasor ``amp e^{i theta(b BLOCK)}`` times the rotation ``e^{i n omega dt}``
(n < BLOCK) of a table computed once.  Each anchor and each table entry is ``cos``/``sin`` of
an angle reduced to [-pi, pi] in double-double arithmetic (Dekker's exact product, no FMA
needed), so nothing accumulates along the run: a sample is within a few roundings of
``amp cos(omega t + phase)`` with t = i dt exact, whatever the frequency (up to Nyquist) and
time.  (``np.cos(omega * t + phase)`` is less accurate late in a run: rounding its argument,
about ``1e4`` rad at 400 Hz after 4 s, costs up to ~2 ulp of it, ~3e-12.)
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: rows per anchor: two cos/sin calls per anchor, two per table entry; 256 is near the
#: optimum sqrt(rows) of a 4 s, 15 kHz run (121 503 rows) and keeps the table in L1
BLOCK = 256
_SPLIT = 134217729.0  # 2^27 + 1, Veltkamp's splitting constant for doubles
_TWO_PI_HI = 6.283185307179586  # fl(2 pi)
_TWO_PI_LO = 2.4492935982947064e-16  # 2 pi - fl(2 pi)
_INV_TWO_PI = 0.15915494309189535


@njit(cache=True, inline="always")
def _two_prod(a, b):
    """(p, e) with p = fl(a b) and p + e = a b exactly (Dekker; no overflow here)."""
    p = a * b
    t = _SPLIT * a
    ah = t - (t - a)
    al = a - ah
    t = _SPLIT * b
    bh = t - (t - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


@njit(cache=True, inline="always")
def _angle(n, s_hi, s_lo, phase):
    """n (s_hi + s_lo) + phase reduced to about [-pi, pi] + phase, to a few 1e-16 rad:
    n a non-negative integer (exact as a double), s_hi + s_lo a double-double step [rad]."""
    p, e = _two_prod(n, s_hi)
    k = np.floor(p * _INV_TWO_PI + 0.5)
    q, f = _two_prod(k, _TWO_PI_HI)
    # p - q is exact (Sterbenz: q / 2 <= p <= 2 q when k >= 1; p - 0 when k = 0)
    return ((p - q) - f - k * _TWO_PI_LO + e + n * s_lo) + phase


@njit(cache=True, error_model="numpy")
def sample_sines(rate, amp, omega, phase, cols, u, fs, timepts):
    """``u[i, cols[j]] = amp[j] cos(omega[j] (i / rate) + phase[j])`` for every row i of u
    (rows at ``rate`` [Hz]; omega [rad/s], phase [rad]) and ``timepts[k] = k / fs`` [s]."""
    nrow = u.shape[0]
    nb = min(BLOCK, nrow)
    tab_c = np.empty(nb)
    tab_s = np.empty(nb)
    for j in range(cols.shape[0]):
        col = cols[j]
        s_hi = omega[j] / rate
        # s_hi + s_lo = omega / rate to double-double: omega - fl(s_hi rate) is exact
        p, e = _two_prod(s_hi, rate)
        s_lo = ((omega[j] - p) - e) / rate
        for n in range(nb):
            a = _angle(float(n), s_hi, s_lo, 0.0)
            tab_c[n] = np.cos(a)
            tab_s[n] = np.sin(a)
        for i0 in range(0, nrow, nb):
            a = _angle(float(i0), s_hi, s_lo, phase[j])
            zr = amp[j] * np.cos(a)
            zi = amp[j] * np.sin(a)
            for n in range(min(nb, nrow - i0)):
                u[i0 + n, col] = zr * tab_c[n] - zi * tab_s[n]
    for k in range(timepts.shape[0]):
        timepts[k] = k / fs
