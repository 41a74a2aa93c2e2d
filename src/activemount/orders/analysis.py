"""Order analysis of engine run-ups: order cuts, Campbell diagrams, force per order.

**Order cuts by a tracked DFT in the crank-angle domain** (not Vold-Kalman).  The complex
amplitude of order ``o`` at sample k is the Hann-weighted DFT along the crank angle

    A_o(k) = (2 / int w) int w(theta - theta_k) y(theta) e^{-i o theta} dtheta,

(``y ~ Re(A_o e^{i o theta})``), ``w`` a Hann window ``Theta`` long: a whole number of crank
revolutions (:func:`default_window_revs`) in which every analysed order completes whole
cycles, so that the other orders fall on the window's spectral nulls at constant speed, and
its sidelobes (falling as 1/order^3) keep the leakage of a strong order into a weak one small
while amplitudes change along a run-up.  The integrals are trapezoids over the samples with
the window ends interpolated in angle, via three cumulative sums per signal (the Hann window
is three complex exponentials): O(N), no tuning parameter beyond the window, and exact use of
the simulated crank angle (no tacho estimation is needed).  Vold-Kalman filtering would
separate *crossing* orders with a chosen bandwidth, but needs a large banded solve per order
and a weighting factor to tune; the orders of one engine never cross, so the tracked DFT is
enough.  Its price: the amplitude is averaged over the window (4 revolutions by default:
0.2 s at 1200 rpm, 40 ms at 6000 rpm), which smooths a sweep through a sharp resonance;
samples whose window does not fit inside the record are left out.

The **Campbell diagram** is an STFT (Hann window, amplitude scaling) in dB re 1 um with the
order lines ``f = o rpm / 60``.  The figures are :mod:`activemount.plotting.orders`'s.
"""

from __future__ import annotations

import math

import numpy as np


def default_window_revs(orders, min_revs: float = 4.0) -> float:
    """Smallest multiple of the common period of ``orders`` (in revolutions) >= ``min_revs``.

    The common period is the smallest R in 1..24 revolutions with o R an integer for every
    order (1 for integer orders, 2 for half orders); orders without one get ``min_revs``.

    Parameters
    ----------
    orders : sequence of float
    min_revs : float
        The shortest window [revolutions].

    Returns
    -------
    float
    """
    base = None
    for r in range(1, 25):
        if all(abs(o * r - round(o * r)) < 1e-9 for o in orders):
            base = r
            break
    if base is None:
        return float(min_revs)
    return float(base * math.ceil(min_revs / base - 1e-12))


def tracked_dft(y, theta, order: float, window_revs: float):
    """Complex amplitude of ``order`` in ``y`` along the crank angle ``theta`` [rad].

    Hann-weighted DFT over ``window_revs`` revolutions centred on each sample (see the
    module docstring), by three cumulative trapezoid sums.

    Parameters
    ----------
    y : ndarray (NT,) or (NT, M)
    theta : ndarray (NT,)
        Strictly increasing crank angle [rad].
    order : float
    window_revs : float
        Window length in revolutions.

    Returns
    -------
    A : ndarray, like ``y``, complex
        ``y ~ Re(A e^{i order theta})``; NaN where the window does not fit in the record.
    """
    y = np.asarray(y, dtype=float)
    theta = np.asarray(theta, dtype=float)
    one = y.ndim == 1
    Y = y[:, None] if one else y
    width = 2 * np.pi * window_revs
    g = Y * np.exp(-1j * order * theta)[:, None]
    lo, hi = theta - width / 2, theta + width / 2
    valid = (lo >= theta[0]) & (hi <= theta[-1])
    A = np.full(g.shape, np.nan + 0j)
    if valid.any():
        th_v, lo_v, hi_v = theta[valid], lo[valid], hi[valid]
        # Hann w = 1/2 + e^{i 2 pi (th - th_k)/width}/4 + e^{-i ...}/4 over [lo, hi]
        acc = 0.5 * _window_integral(g, theta, lo_v, hi_v)
        for sign in (1.0, -1.0):
            rot = np.exp(1j * sign * 2 * np.pi * theta / width)[:, None]
            part = _window_integral(g * rot, theta, lo_v, hi_v)
            acc += 0.25 * np.exp(-1j * sign * 2 * np.pi * th_v / width)[:, None] * part
        A[valid] = acc * (4.0 / width)  # 2 / int(w) with int(w) = width / 2
    return A[:, 0] if one else A


def _window_integral(g, theta, lo, hi):
    """int_lo^hi g dtheta (trapezoid; window ends interpolated in angle), per window."""
    C = np.zeros(g.shape, complex)
    np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(theta)[:, None], axis=0, out=C[1:])
    return _interp_cum(C, theta, hi) - _interp_cum(C, theta, lo)


def _interp_cum(C, theta, x):
    i = np.clip(np.searchsorted(theta, x, side="right") - 1, 0, theta.size - 2)
    a = ((x - theta[i]) / (theta[i + 1] - theta[i]))[:, None]
    return (1 - a) * C[i] + a * C[i + 1]


def campbell(y, fs: float, rpm, nperseg: int | None = None, overlap: float = 0.75) -> dict:
    """STFT of ``y`` in dB re 1 um (amplitude of a tone) with the rpm at each frame.

    Parameters
    ----------
    y : ndarray (NT,)
        The signal [m].
    fs : float
        Its sampling frequency [Hz].
    rpm : ndarray (NT,)
        Engine speed at the samples [rev/min].
    nperseg : int or None
        Segment length [samples] (default: the power of two nearest 0.2 s).
    overlap : float
        Fraction of a segment the next one overlaps.

    Returns
    -------
    dict
        ``t`` (NS,) [s], ``f`` (NF,) [Hz], ``rpm`` (NS,), ``db`` (NF, NS).
    """
    from scipy.signal import stft

    y = np.asarray(y, dtype=float)
    if nperseg is None:
        nperseg = int(2 ** round(math.log2(max(fs * 0.2, 16))))
    nperseg = int(min(nperseg, y.size))
    f, t, Z = stft(y, fs=fs, window="hann", nperseg=nperseg,
                   noverlap=int(overlap * nperseg), boundary=None, padded=False)
    amp = 2 * np.abs(Z)  # a tone of amplitude a gives |Z| = a / 2
    db = 20 * np.log10(np.maximum(amp, 1e-300) / 1e-6)
    r = np.interp(t, np.arange(y.size) / fs, np.asarray(rpm, dtype=float))
    return {"t": t, "f": f, "rpm": r, "db": db}
