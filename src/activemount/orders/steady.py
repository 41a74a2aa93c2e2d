"""Orders in steady state: the secondary paths at the order frequencies, their interpolated
tables, and the least-squares force of every order at every rpm.

The secondary path S(f) actuator -> sensor seen by a ZOH controller is the topology's
closed-form compliance H' times the hold's ``sinc(f / fs) e^{-i pi f / fs}``
(:func:`secondary_paths`, vectorised over frequency; as
:func:`activemount.adaptive.secondary.secondary_path`).  The order controllers read it
at the instantaneous order frequency from a uniform table refined until linear interpolation
is within :data:`SP_TABLE_RTOL` (:func:`path_tables`).  :func:`order_optimum` is the
steady-state optimum per rpm the adaptive controllers are judged by (the ``optimal``
controller applies it as feedforward; ``sweep --vary rpm`` tabulates it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.outputs import state_maps

#: Relative error (against the largest |S| of the run) of the linearly interpolated
#: secondary-path table, checked at every midpoint; the grid is refined until it holds.
SP_TABLE_RTOL = 1e-4
SP_TABLE_MAX_POINTS = 2**17


def path_gains(model, freqs_hz, sensors, actuators, gains=None):
    """Fundamental response of the sensors per unit excitation and per unit actuator force.

    The excitation is the topology's first input, the one an order run drives without
    ``drives`` (a topology with several excitations: the others at 0), or the driven inputs
    with their complex ``gains``.  Vectorised over frequency (the topology's
    frequency-response kernel).

    Parameters
    ----------
    model : Model
    freqs_hz : array_like
        Frequencies [Hz].
    sensors, actuators : sequence of str
    gains : sequence of (str, complex), optional
        Driven excitation -> gain (``OrderExcitation.input_gains``); default the first
        excitation at 1.

    Returns
    -------
    g_exc : ndarray (NF, NE) complex [m/N]
    g_act : ndarray (NF, NE, NA) complex [m/N]
    """
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    rows = [model.outputs.index(s) for s in sensors]
    k = model.kernels
    gains = dict(gains) if gains is not None else {model.inputs[0]: 1.0}
    others = {n: 0.0 for n, kind in zip(k.INPUT_NAMES, k.INPUT_KINDS, strict=True)
              if kind == "excitation" and n not in gains}
    g_exc = model.frequency_response(freq=f, force=0.0, controls={**gains,
                                                                   **others}).y1[:, rows]
    g_act = np.empty((f.size, len(rows), len(actuators)), complex)
    for a, act in enumerate(actuators):
        g_act[:, :, a] = model.frequency_response(freq=f, force=0.0,
                                                  controls={act: 1.0}).y1[:, rows]
    return g_exc, g_act


def hold_factor(freqs_hz, fs: float) -> np.ndarray:
    """Zero-order hold seen at the samples: sinc(f / fs) e^{-i pi f / fs}."""
    f = np.asarray(freqs_hz, dtype=float)
    return np.sinc(f / fs) * np.exp(-1j * np.pi * f / fs)


def secondary_paths(model, freqs_hz, sensors, actuators, fs: float) -> np.ndarray:
    """S(f) actuator -> sensor seen by a ZOH controller at ``fs``, (NF, NE, NA) [m/N].

    The closed-form H'_j3 times the hold factor, as
    :func:`activemount.adaptive.secondary.secondary_path`; a sensor's feedthrough D from
    the actuator (read from the force held over the step before the sample,
    :class:`activemount.orders.kernel.OrderPlant`) is ``D e^{-i omega T}``, the rest has the
    hold's factor.
    """
    _, g_act = path_gains(model, freqs_hz, sensors, actuators)
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    if not set(model.rate_maps.rows) & {model.outputs.index(s) for s in sensors}:
        return g_act * hold_factor(f, fs)[:, None, None]
    D = state_maps(model)[3][np.ix_([model.outputs.index(s) for s in sensors],
                                    [model.inputs.index(a) for a in actuators])]
    delay = np.exp(-2j * np.pi * f / fs)[:, None, None]
    return (g_act - D) * hold_factor(f, fs)[:, None, None] + D * delay


@dataclass
class PathTable:
    """S on a uniform frequency grid, linearly interpolated (re, im) at any frequency."""

    f0: float
    df: float
    S: np.ndarray  # (NF, NE, NA) complex
    max_interp_error: float  # at the midpoints, relative to max |S|

    def __call__(self, freqs_hz) -> np.ndarray:
        f = np.asarray(freqs_hz, dtype=float)
        x = np.clip((f - self.f0) / self.df, 0.0, self.S.shape[0] - 1.0)
        i = np.minimum(x.astype(np.int64), self.S.shape[0] - 2)
        a = (x - i)[..., None, None]
        return (1 - a) * self.S[i] + a * self.S[i + 1]


def path_table(model, f_lo: float, f_hi: float, sensors, actuators, fs: float,
               rtol: float = SP_TABLE_RTOL) -> PathTable:
    """Tabulate :func:`secondary_paths` over [f_lo, f_hi], refining the uniform grid until the
    linear interpolation error at every midpoint is below ``rtol`` x max |S|."""
    return path_tables(model, f_lo, f_hi, sensors, actuators, fs, rtol)[0]


def path_tables(model, f_lo: float, f_hi: float, sensors, actuators, fs: float,
                rtol: float = SP_TABLE_RTOL, transform=None) -> tuple:
    """:func:`path_table` and, on the same grid, ``transform(S)`` (the update's filter
    matrix, e.g. :meth:`activemount.orders.control.OrderController.estimate`), the grid
    refined until both interpolate within ``rtol`` of their largest magnitude.  Returns
    (S table, transformed table or None)."""
    lo, hi = 0.995 * f_lo, 1.005 * f_hi
    n = 257
    while True:
        f = np.linspace(lo, hi, n)
        mid = 0.5 * (f[1:] + f[:-1])
        both = secondary_paths(model, np.concatenate([f, mid]), sensors, actuators, fs)
        pairs = [(both[:n], both[n:])]
        if transform is not None:
            pairs.append((transform(both[:n]), transform(both[n:])))
        errs = [float(np.abs(0.5 * (T[1:] + T[:-1]) - T_mid).max() / np.abs(T).max())
                for T, T_mid in pairs]
        if max(errs) <= rtol or 2 * n - 1 > SP_TABLE_MAX_POINTS:
            tabs = [PathTable(float(lo), float(f[1] - f[0]), np.ascontiguousarray(T), e)
                    for (T, _), e in zip(pairs, errs, strict=True)]
            return tabs[0], (tabs[1] if transform is not None else None)
        n = 2 * n - 1


@dataclass
class OrderOptimum:
    """Least-squares force of each order at each rpm and the steady-state response.

    Attributes
    ----------
    rpm : ndarray (NR,)
    freqs_hz : ndarray (NR, NO)
    forces : ndarray (NR, NO, NA) complex
        Phasors [N] relative to e^{i o theta}: the force is Re(F e^{i o theta}).
    uncontrolled, residual : ndarray (NR, NO, NE) complex
        Sensor phasors [m] without control and with ``forces``.
    """

    rpm: np.ndarray
    freqs_hz: np.ndarray
    forces: np.ndarray
    uncontrolled: np.ndarray
    residual: np.ndarray


def order_optimum(model, excitation, sensors, actuators, rpm) -> OrderOptimum:
    """The steady-state least-squares force of every order at every rpm, vectorised.

    Minimises ``sum_s |A_o g_exc,s + sum_a g_act,sa F_a|^2`` at ``f_o = o rpm / 60`` (the
    error sensors weighted 1): the complex LS of
    :func:`activemount.control.least_squares.least_squares_control`, solved by a batched
    pseudo-inverse (minimum-norm when the optimum is not unique).  One actuator and one
    sensor: Eq. 32.

    Parameters
    ----------
    model : Model
    excitation : OrderExcitation
    sensors, actuators : sequence of str
    rpm : float or sequence of float
        Engine speeds [rev/min].

    Returns
    -------
    OrderOptimum
    """
    rpm = np.atleast_1d(np.asarray(rpm, dtype=float))
    fo, load = order_loads(excitation, rpm)  # (NR, NO)
    uniq, inv = np.unique(fo.ravel(), return_inverse=True)
    g_exc, g_act = path_gains(model, uniq, sensors, actuators,
                              excitation.input_gains(model))
    shape = fo.shape
    G = g_act[inv].reshape(shape + g_act.shape[1:])  # (NR, NO, NE, NA)
    d = load[..., None] * g_exc[inv].reshape(shape + g_exc.shape[1:])  # (NR, NO, NE)
    F, res = least_squares_forces(d, G)
    return OrderOptimum(rpm, fo, F, d, res)


def order_loads(excitation, rpm) -> tuple[np.ndarray, np.ndarray]:
    """Frequency ``o rpm / 60`` [Hz] and force phasor ``A_o(rpm) e^{i phase}`` [N] of every
    order at every rpm, both (..., NO): the excitation of order ``o`` is
    ``Re(phasor e^{i o theta})``."""
    rpm = np.asarray(rpm, dtype=float)
    return (excitation.order_frequencies(rpm),
            excitation.order_amplitudes(rpm) * np.exp(1j * excitation.phase_rad))


def least_squares_forces(d, G) -> tuple[np.ndarray, np.ndarray]:
    """The complex least-squares forces ``F = -G^+ d`` and the residual ``d + G F``.

    Batched over the leading axes: ``d`` (..., NE) uncontrolled sensor phasors, ``G``
    (..., NE, NA) actuator -> sensor gains; returns F (..., NA) and the residual (..., NE).
    The pseudo-inverse gives the minimum-norm optimum when it is not unique.
    """
    F = -np.einsum("...ae,...e->...a", np.linalg.pinv(G), d)
    return F, d + np.einsum("...ea,...a->...e", G, F)
