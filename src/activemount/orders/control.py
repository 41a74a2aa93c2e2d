"""Order-tracking active control of engine orders, fused with the plant in one Numba kernel.

Algorithms (``OrderControlSettings.algorithm``):

- ``fxlms`` — narrowband FxLMS per order (the order-tracking controller of an engine mount).
  For order ``o`` the reference tones are ``cos(o theta_k)`` and ``sin(o theta_k)`` from the
  crank angle ``theta_k``; actuator ``a`` has one weight pair ``(wc, ws)`` per order, its force
  ``f_a = sum_o wc cos(o theta) + ws sin(o theta) = sum_o Re(z_ao e^{i o theta})`` with the
  complex weight ``z = wc - i ws`` (the force phasor of that order, comparable with Eq. 32).
  The filtered references are ``Re/Im(S^_sa(f_o) e^{i o theta})``, S^ the secondary-path
  estimate (actuator a -> error sensor s) *at the instantaneous order frequency*
  ``f_o = o rpm / 60``, interpolated linearly from a table of the model's closed-form
  H' x the zero-order hold's ``sinc(f / fs) e^{-i pi f / fs}`` (as
  :func:`activemount.adaptive.secondary_path`), optionally mistuned by a gain and phase.
  Update, normalised by the filtered-reference power of each actuator and order::

      (wc, ws)_ao <- leak (wc, ws)_ao - mu / (delta + sum_s |S^_sa|^2) sum_s e_s (xc, xs)_sao

  With S^ = S the complex weight follows ``dz = -(mu/2) S^H (d + S z) / |S|^2`` per sample:
  time constant ``2 / mu`` samples for one channel, independent of units.  It converges
  while every eigenvalue of ``S^^H S`` has a positive real part (one channel: the estimate's
  phase error within +-90 deg) and ``mu`` is small against the plant's dynamics.
  Several channels (``update="normalized"``): the modes of the weights are the eigenvectors
  of ``D S^^H S`` (D the per-actuator normalisation); their rates ``(mu/2) lambda`` sum to
  ``mu NA / 2``, so a poorly conditioned S spreads them apart (powertrain-3d's two active
  mounts, 70..200 Hz: lambda = 1.90 / 0.10 .. 1.78 / 0.22 with the subframe-side sensors,
  1.95 / 0.05 with the engine-side ones: one mode 8..40x slower than the other).  The fast
  mode sets the stable step, the slow one the convergence time.
- ``update="preconditioned"`` (the multi-channel remedy, a Newton-like step): the filtered
  references use ``Q = S^ (S^^H S^ + beta I)^-1`` (NE, NA) instead of ``S^ / sum_s |S^|^2``,
  ``beta = regularization x trace(S^^H S^) / NA`` (scale-free), tabulated on the same grid::

      (wc, ws)_ao <- leak (wc, ws)_ao - mu sum_s e_s (Re, Im)(Q_sao e^{i o theta})

  so ``dz = -(mu/2) (S^^H S^ + beta I)^-1 S^^H (d + S z)``: with S^ = S every mode of every
  channel has the time constant ``2 / mu`` samples (beta << the smallest eigenvalue of
  S^^H S), decoupled.  A scalar mistuning S^ = g e^{i phi} S gives the eigenvalues
  ``e^{-i phi} lambda / (g lambda + beta / g)``: converges within +-90 deg as above.
- ``broadband`` — classic FxLMS with a tapped-delay-line reference (``taps`` taps on the
  measured engine force W(t), the signal a force/acceleration sensor on the engine gives),
  filtered through the exact discretised secondary paths; stepped by the topology's
  generated ``adaptive_blocks_zoh`` kernel (the same as ``activemount nlms``).
- ``optimal`` — the steady-state optimum per rpm: for every sample and order, the complex
  least-squares force at the instantaneous order frequency (:func:`order_optimum`, the same
  problem as :func:`activemount.optimize.least_squares_control` with the error sensors as
  targets), applied as a feedforward force.  The bound the adaptive controller is judged by.
- ``none`` — no control (attenuation 0 dB by construction).

The divergence guard stops a run whose force is not finite or exceeds ``force_limit`` and
:func:`run_runup` names the measured cause: the secondary-path estimate's phase error beyond
+-90 deg at the order frequency where it stopped, a least-squares force above the limit, or
(otherwise) a step size too large.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass

import numpy as np
from numba import njit

from .. import validation
from ..errors import ActivemountError
from ..model.statespace import state_space
from ..timedomain.simulate import discretize
from ..validation import check_steps

ALGORITHMS = ("fxlms", "broadband", "none", "optimal")
#: Narrowband weight updates: per-actuator normalised FxLMS, or preconditioned (Newton-like).
UPDATES = ("normalized", "preconditioned")
#: Default ``regularization`` of the preconditioned update: beta / (mean eigenvalue of
#: S^^H S^).  Small against the weakest direction of the paths it is meant for (powertrain-3d,
#: 70..200 Hz: lambda_min / lambda_mean = 0.10..0.22 with the subframe-side sensors, 0.05 with
#: the engine-side ones, so the weak mode runs at >= 83 % of the strong one's rate), large
#: enough to bound the force where two paths become collinear (|Q| <= |S|^-1 / (2 sqrt(beta))).
DEFAULT_REGULARIZATION = 1e-2
#: Default step sizes: narrowband (dimensionless, time constant 2/mu samples: 0.13 s at
#: 15 kHz) and broadband (dimensionless, normalised by the tapped-delay-line energy of the
#: filtered reference).  The narrowband limit is set by the plant, not by 2/mu: the loop must
#: be slower than the lightly damped modes (paper-5dof's 54 Hz mode has a group delay of
#: ~700 samples).  Measured on paper-5dof at constant speed, 1200-6000 rpm in 150 rpm steps:
#: with mu = 0.001 a +-60 deg mistuned estimate converges everywhere; with 0.002 it does not
#: between 1500 and 1950 rpm (order 2 near the 54 Hz mode).
DEFAULT_STEP = {"fxlms": 0.001, "broadband": 0.002}
#: Default divergence guard / actuator force limit [N].
DEFAULT_FORCE_LIMIT = 200.0
#: Relative error (against the largest |S| of the run) of the linearly interpolated
#: secondary-path table, checked at every midpoint; the grid is refined until it holds.
SP_TABLE_RTOL = 1e-4
SP_TABLE_MAX_POINTS = 2**17
#: Cause codes returned by the kernel.
CAUSE_NONE, CAUSE_FORCE, CAUSE_NONFINITE = 0, 1, 2


@dataclass
class OrderControlSettings:
    """Controller settings.

    Attributes
    ----------
    algorithm : {"fxlms", "broadband", "none", "optimal"}
    error_sensor : str or tuple of str
        Linear position(s) measured as the error (default the topology's first linear output,
        ``model.linear_outputs[0]``; a string may list several, comma-separated).
    actuator : str, tuple of str or None
        Actuator(s) driven (default the topology's first; comma-separated as ``error_sensor``).
    step_size : float or None
        mu (None: :data:`DEFAULT_STEP`).
    leakage : float
        Weight leakage factor in (0, 1], 1 = none.
    offset : float
        delta added to the normalising power [(m/N)^2 narrowband, m^2 broadband], >= 0.
    taps : int
        Broadband FIR length.
    secondary_path_gain, secondary_path_phase_deg : float
        Mistuning: S^ = gain e^{i phase} S_model (broadband: the filtered reference rotated by
        the phase through its Hilbert transform).
    force_limit : float
        |force| of any actuator above which the run stops [N].
    update : {"normalized", "preconditioned"}
        Narrowband (``fxlms``) weight update: per-actuator normalised by the filtered-
        reference power, or preconditioned by ``(S^^H S^ + beta I)^-1`` (module docstring).
    regularization : float
        beta of the preconditioned update relative to the mean eigenvalue of S^^H S^, >= 0.
    """

    algorithm: str = "fxlms"
    error_sensor: str | tuple | None = None
    actuator: str | tuple | None = None
    step_size: float | None = None
    leakage: float = 1.0
    offset: float = 0.0
    taps: int = 32
    secondary_path_gain: float = 1.0
    secondary_path_phase_deg: float = 0.0
    force_limit: float = DEFAULT_FORCE_LIMIT
    update: str = "normalized"
    regularization: float = DEFAULT_REGULARIZATION

    @property
    def sensors(self) -> tuple:
        return (self.error_sensor,) if isinstance(self.error_sensor, str) \
            else tuple(self.error_sensor)

    @property
    def actuators(self) -> tuple:
        return (self.actuator,) if isinstance(self.actuator, str) else tuple(self.actuator)

    def validated(self, model) -> OrderControlSettings:
        """A copy with defaults filled in; a one-line error naming the attribute otherwise."""
        v = validation
        v.choice(self.algorithm, "algorithm", ALGORITHMS)
        mu = (DEFAULT_STEP.get(self.algorithm, 0.0) if self.step_size is None
              else v.positive(self.step_size, "step_size"))
        leakage = v.interval(self.leakage, "leakage", 0.0, 1.0, "(]")
        offset = v.nonnegative(self.offset, "offset")
        taps = v.integer(self.taps, "taps", minimum=1, maximum=4096, strict=True)
        gain = v.positive(self.secondary_path_gain, "secondary_path_gain")
        phase = v.finite(self.secondary_path_phase_deg, "secondary_path_phase_deg", "deg")
        limit = v.positive(self.force_limit, "force_limit", "N")
        v.choice(self.update, "update", UPDATES)
        reg = v.interval(self.regularization, "regularization", 0.0, 1e6, "[]")
        sensors = v.positions(model, model.linear_outputs[:1] if self.error_sensor is None
                              else self.error_sensor, "error_sensor", linear=True)
        acts = v.actuators(model, self.actuator, "actuator")
        return OrderControlSettings(self.algorithm, sensors, acts, float(mu), leakage, offset,
                                    taps, gain, phase, limit, self.update, reg)

    def estimate(self, S: np.ndarray) -> np.ndarray:
        """The filter matrix of the narrowband update from model paths ``S`` (..., NE, NA):
        the mistuned estimate S^ (``normalized``; the kernel divides by its power) or
        ``Q = S^ (S^^H S^ + beta I)^-1`` (``preconditioned``, used as is)."""
        rot = self.secondary_path_gain * np.exp(1j * math.radians(self.secondary_path_phase_deg))
        S_hat = S * rot
        if self.update == "normalized":
            return S_hat
        return preconditioner(S_hat, self.regularization)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["error_sensor"], d["actuator"] = list(self.sensors), list(self.actuators)
        return d


# --- secondary paths ------------------------------------------------------------------------
def path_gains(model, freqs_hz, sensors, actuators):
    """Fundamental response of the sensors per unit excitation and per unit actuator force.

    Vectorised over frequency (the topology's frequency-response kernel).

    Returns
    -------
    g_exc : ndarray (NF, NE) complex [m/N]
    g_act : ndarray (NF, NE, NA) complex [m/N]
    """
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    rows = [model.outputs.index(s) for s in sensors]
    g_exc = model.frequency_response(freq=f, force=1.0).y1[:, rows]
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

    The closed-form H'_j3 times the hold factor, as :func:`activemount.adaptive.secondary_path`.
    """
    _, g_act = path_gains(model, freqs_hz, sensors, actuators)
    return g_act * hold_factor(freqs_hz, fs)[:, None, None]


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
    matrix, e.g. :meth:`OrderControlSettings.estimate`), the grid refined until both
    interpolate within ``rtol`` of their largest magnitude.  Returns (S table, transformed
    table or None)."""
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


def preconditioner(S_hat: np.ndarray, regularization: float) -> np.ndarray:
    """``Q = S^ (S^^H S^ + beta I)^-1`` over the last two axes (NE, NA), ``beta`` =
    ``regularization`` x trace(S^^H S^) / NA; ``regularization = 0``: the pseudo-inverse
    ``(S^^+)^H`` (minimum norm where S^ is rank deficient)."""
    S_hat = np.asarray(S_hat, complex)
    SH = np.conj(np.swapaxes(S_hat, -1, -2))  # (..., NA, NE)
    if regularization == 0.0:
        return np.conj(np.swapaxes(np.linalg.pinv(S_hat), -1, -2))
    H = SH @ S_hat
    na = H.shape[-1]
    beta = regularization * np.real(np.trace(H, axis1=-2, axis2=-1)) / na
    P = np.linalg.solve(H + beta[..., None, None] * np.eye(na), SH)  # (..., NA, NE)
    return np.conj(np.swapaxes(P, -1, -2))


# --- the steady-state optimum per rpm -------------------------------------------------------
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
    :func:`activemount.optimize.least_squares_control`, solved by a batched pseudo-inverse
    (minimum-norm when the optimum is not unique).  One actuator and one sensor: Eq. 32.
    """
    rpm = np.atleast_1d(np.asarray(rpm, dtype=float))
    fo, load = order_loads(excitation, rpm)  # (NR, NO)
    uniq, inv = np.unique(fo.ravel(), return_inverse=True)
    g_exc, g_act = path_gains(model, uniq, sensors, actuators)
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


# --- the fused kernel -----------------------------------------------------------------------
@njit(cache=True, error_model="numpy")  # no fastmath: it would fold the divergence guard
def order_fxlms_zoh(Ab, g_exc, G_act, Ce, w_exc, theta, rps, orders, S_re, S_im, f0, inv_df,
                    mu, delta, leak, normalized, k_on, f_ff, f_max, s, s_out, e_out, f_out, w,
                    w_hist, hist_stride):
    """Narrowband FxLMS per engine order stepped with the plant in real modal block form.

    Plant (ZOH, s = W^-1 x): ``s_{k+1} = blockdiag(Ab) s_k + g_exc w_exc[k] + G_act f_k``;
    errors ``e_k = Ce s_k`` (NE linear sensors).  Orders ``orders`` (NO,), crank angle
    ``theta`` (NT,) [rad], speed ``rps`` (NT,) [rev/s]; the secondary-path table
    ``S_re + i S_im`` (NF, NE, NA) on f0 + j / inv_df [Hz], interpolated linearly at
    ``orders[o] rps[k]``.  From k >= k_on the weights ``w`` (NA, NO, 2) = (wc, ws) adapt
    (see the module docstring), the step ``mu / (delta + sum_s |S_sa|^2)`` (``normalized``) or
    ``mu`` (the table holds the preconditioned filter matrix Q); the force
    ``f_a = sum_o wc cos + ws sin + f_ff[k, a]`` is held over [t_k, t_k+1).  ``s`` (NS,) is
    the initial state, left at the final one;
    ``s_out`` (NT, NS), ``e_out`` (NT, NE), ``f_out`` (NT, NA) are filled and
    ``w_hist[k // hist_stride]`` (NH, NA, NO, 2) keeps the weights every ``hist_stride`` steps.

    Returns ``(done, cause)``: the steps completed (NT unless the guard stopped the run: a
    non-finite force, cause 2, or |f_a| > f_max, cause 1) and the cause (0: none).
    """
    nt = w_exc.shape[0]
    ns = s.shape[0]
    nb = Ab.shape[0]
    na = G_act.shape[1]
    ne = Ce.shape[0]
    no = orders.shape[0]
    nf = S_re.shape[0]
    e = np.zeros(ne)
    f = np.zeros(na)
    h = 0
    for r in range(ns):
        s_out[0, r] = s[r]
    for k in range(nt):
        for q in range(ne):
            acc = 0.0
            for r in range(ns):
                acc += Ce[q, r] * s[r]
            e[q] = acc
            e_out[k, q] = acc
        for a in range(na):
            f[a] = f_ff[k, a]
        adapt = k >= k_on
        for o in range(no):
            ph = orders[o] * theta[k]
            c = math.cos(ph)
            sn = math.sin(ph)
            if adapt:
                x = (orders[o] * rps[k] - f0) * inv_df
                x = min(max(x, 0.0), nf - 1.0)
                i = min(int(x), nf - 2)
                t = x - i
                u0 = 1.0 - t
                for a in range(na):
                    pw = delta
                    gc = 0.0
                    gs = 0.0
                    for q in range(ne):
                        sr = u0 * S_re[i, q, a] + t * S_re[i + 1, q, a]
                        si = u0 * S_im[i, q, a] + t * S_im[i + 1, q, a]
                        pw += sr * sr + si * si
                        gc += e[q] * (sr * c - si * sn)
                        gs += e[q] * (sr * sn + si * c)
                    g = mu
                    if normalized:
                        g = mu / pw if pw > 0.0 else 0.0
                    w[a, o, 0] = leak * w[a, o, 0] - g * gc
                    w[a, o, 1] = leak * w[a, o, 1] - g * gs
            for a in range(na):
                f[a] += w[a, o, 0] * c + w[a, o, 1] * sn
        if h * hist_stride == k:
            for a in range(na):
                for o in range(no):
                    w_hist[h, a, o, 0] = w[a, o, 0]
                    w_hist[h, a, o, 1] = w[a, o, 1]
            h += 1
        for a in range(na):
            f_out[k, a] = f[a]
            if not (abs(f[a]) <= f_max):
                return k, (CAUSE_FORCE if math.isfinite(f[a]) else CAUSE_NONFINITE)
        if k == nt - 1:
            break
        u = w_exc[k]
        for b in range(nb):
            r0 = 2 * b
            r1 = r0 + 1
            s0 = s[r0]
            s1 = s[r1]
            n0 = Ab[b, 0, 0] * s0 + Ab[b, 0, 1] * s1 + g_exc[r0] * u
            n1 = Ab[b, 1, 0] * s0 + Ab[b, 1, 1] * s1 + g_exc[r1] * u
            for a in range(na):
                n0 += G_act[r0, a] * f[a]
                n1 += G_act[r1, a] * f[a]
            s[r0] = n0
            s[r1] = n1
            s_out[k + 1, r0] = n0
            s_out[k + 1, r1] = n1
    return nt, CAUSE_NONE


def order_fxlms_reference(Phi, G, C_err, exc_col, act_cols, w_exc, theta, rps, orders, table,
                          mu, delta=0.0, leak=1.0, f_ff=None, normalized=True):
    """The same narrowband FxLMS as :func:`order_fxlms_zoh` as a numpy per-sample loop.

    An independent path for tests and the benchmark: dense state x = [q, q_dot] stepped by
    ``x <- Phi x + G u`` (not the modal blocks), errors ``C_err x``, complex arithmetic for the
    filtered references, the table bracketed by ``numpy.searchsorted`` on its frequency grid.
    ``normalized=False``: the step is ``mu`` (``table`` holds the preconditioned Q).
    No divergence guard.  Returns (e (NT, NE), f (NT, NA), w (NA, NO, 2)).
    """
    nt = w_exc.shape[0]
    ne, na = C_err.shape[0], len(act_cols)
    no = len(orders)
    grid = table.f0 + table.df * np.arange(table.S.shape[0])
    x = np.zeros(Phi.shape[0])
    w = np.zeros((na, no, 2))
    e_out = np.empty((nt, ne))
    f_out = np.empty((nt, na))
    u = np.zeros(G.shape[1])
    for k in range(nt):
        e = C_err @ x
        e_out[k] = e
        f = np.zeros(na) if f_ff is None else f_ff[k].copy()
        for o in range(no):
            ref = np.exp(1j * orders[o] * theta[k])
            fo = min(max(orders[o] * rps[k], grid[0]), grid[-1])
            i = min(max(int(np.searchsorted(grid, fo, side="right")) - 1, 0), grid.size - 2)
            a = (fo - grid[i]) / (grid[i + 1] - grid[i])
            S = table.S[i] + a * (table.S[i + 1] - table.S[i])  # (NE, NA)
            xf = S * ref  # xc + i xs
            g = (mu / (delta + np.sum(np.abs(S) ** 2, axis=0)) if normalized
                 else np.full(na, mu))  # (NA,)
            w[:, o, 0] = leak * w[:, o, 0] - g * (e @ xf.real)
            w[:, o, 1] = leak * w[:, o, 1] - g * (e @ xf.imag)
            f += w[:, o, 0] * ref.real + w[:, o, 1] * ref.imag
        f_out[k] = f
        u[:] = 0.0
        u[exc_col] = w_exc[k]
        u[act_cols] = f
        x = Phi @ x + G @ u
    return e_out, f_out, w


# --- the run --------------------------------------------------------------------------------
def run_runup(model, excitation, settings: OrderControlSettings | None = None,
              fs: float = 15000.0, skip_s: float = 1.0, switch_on: float = 0.0):
    """Simulate an order excitation without and with control.

    Parameters
    ----------
    model : Model
    excitation : OrderExcitation
        Its rpm profile sets the duration.
    settings : OrderControlSettings
    fs : float
        Sampling (and control) rate [Hz].
    skip_s : float
        Start-up excluded from every metric [s] (default: the first second).
    switch_on : float
        Controller start [s].

    Returns
    -------
    RunupResult
        Its ``diverged_at`` / ``divergence_cause`` say whether (and why) the guard stopped the
        controlled run; every metric refuses a diverged run.
    """
    from .analysis import RunupResult

    s = (settings or OrderControlSettings()).validated(model)
    fs = validation.sampling_rate(fs, excitation.max_freq_hz, what="order frequency")
    duration = excitation.duration
    if not (math.isfinite(skip_s) and 0 <= skip_s < duration):
        raise ActivemountError(f"duration: {duration:g} s leaves nothing after the first "
                               f"{skip_s:g} s excluded from the metrics; make it longer")
    validation.start_time(switch_on, duration)
    nt = check_steps(duration, fs)
    if model.modal.zero_stiffness:
        warnings.warn(f"{model.topology}: zero-stiffness mode; the time response drifts "
                      f"(give every body a stiffness path, or choose a topology without one)",
                      RuntimeWarning, stacklevel=2)
    disc = discretize(state_space(model, "linear"), fs, "zoh")
    if disc.blocks is None:
        raise ActivemountError(f"{model.topology}: the discretised plant is ill-conditioned "
                               f"for modal stepping")
    t = np.arange(nt) / fs
    rpm = excitation.profile.rpm_at(t)
    theta = excitation.profile.crank_angle(t)
    w_exc = excitation(t)
    plant = _Plant(model, disc, s.sensors, s.actuators)
    k_on = int(math.ceil(switch_on * fs - 1e-9))
    orders = np.asarray(excitation.orders, dtype=float)
    na = len(s.actuators)

    before = plant.run(w_exc, theta, rpm, orders, None, 0.0, s, nt)  # control off
    weights = hist = table = None
    if s.algorithm == "none":
        after, done, cause = before, nt, CAUSE_NONE
        forces = np.zeros((nt, na))
    elif s.algorithm == "fxlms":
        table, est = path_tables(model, excitation.min_freq_hz, excitation.max_freq_hz,
                                 s.sensors, s.actuators, fs, transform=s.estimate)
        after, done, cause, forces, w, hist = plant.run(w_exc, theta, rpm, orders, est,
                                                        s.step_size, s, k_on, full=True)
        weights = w[..., 0] - 1j * w[..., 1]
    elif s.algorithm == "optimal":
        opt = order_optimum(model, excitation, s.sensors, s.actuators, rpm)
        ph = np.exp(1j * theta[:, None] * orders)  # (NT, NO)
        ff = np.einsum("toa,to->ta", opt.forces, ph).real
        ff[:k_on] = 0.0
        after, done, cause, forces, _, _ = plant.run(w_exc, theta, rpm, orders, None, 0.0, s,
                                                     nt, f_ff=np.ascontiguousarray(ff),
                                                     full=True)
    else:
        after, done, cause, forces = _run_broadband(model, disc, plant, w_exc, s, k_on, nt)
    why = None
    if done < nt:
        why = _diagnose(model, excitation, s, fs, rpm[done], t[done], forces[done], cause)
        after = after.copy()
        after[done:] = np.nan  # never reported: every metric refuses a diverged run
    w_hist = None
    if hist is not None:
        w_hist = (t[::plant.hist_stride][:hist.shape[0]], hist[..., 0] - 1j * hist[..., 1])
    return RunupResult(model.topology, s.algorithm, excitation, s, fs, t, rpm, theta,
                       model.outputs, w_exc, before, after, forces, int(done), why,
                       float(skip_s), weights=weights, weight_history=w_hist, model=model,
                       path_table=table, switch_on=float(switch_on))


class _Plant:
    """The discretised plant's arrays for the kernels and the outputs from the states."""

    def __init__(self, model, disc, sensors, actuators):
        k = model.kernels
        Ab, Gb, Vb, _ = disc.blocks
        self.model, self.disc = model, disc
        self.Ab = Ab
        self.g_exc = np.ascontiguousarray(Gb[0][:, k.INPUT_NAMES.index(model.inputs[0])])
        self.act_cols = [k.INPUT_NAMES.index(a) for a in actuators]
        self.G_act = np.ascontiguousarray(Gb[0][:, self.act_cols])
        self.Vb = Vb
        L = model.L
        self.Ce = np.ascontiguousarray(L[[model.outputs.index(x) for x in sensors]] @ Vb)
        self.L, self.Q = L, model.Q
        self.quad = [j for j, q in enumerate(k.OUTPUT_IS_QUADRATIC) if q]
        self.ne, self.na = len(sensors), len(actuators)
        self.hist_stride = 1

    def outputs(self, s_out) -> np.ndarray:
        """Every named position (NT, NOUT) from the block states: y = L q + q^T Q q."""
        q = s_out @ self.Vb.T
        y = q @ self.L.T
        for j in self.quad:
            y[:, j] += np.sum((q @ self.Q[j]) * q, axis=1)
        return y

    def run(self, w_exc, theta, rpm, orders, table, mu, s, k_on, f_ff=None, full=False):
        nt = w_exc.size
        na, no, ne = self.na, orders.size, self.ne
        self.hist_stride = max(1, -(-nt // 20000))
        nh = -(-nt // self.hist_stride)
        if table is None:  # no adaptation: a one-point dummy table, k_on past the end
            S = np.zeros((2, ne, na), complex)
            f0, inv_df, k_on = 0.0, 1.0, nt
        else:
            S, f0, inv_df = table.S, table.f0, 1.0 / table.df
        if f_ff is None:
            f_ff = np.zeros((nt, na))
        ns = self.Ab.shape[0] * 2
        st = np.zeros(ns)
        s_out = np.empty((nt, ns))
        e_out = np.empty((nt, ne))
        f_out = np.zeros((nt, na))
        w = np.zeros((na, no, 2))
        w_hist = np.zeros((nh, na, no, 2))
        done, cause = order_fxlms_zoh(self.Ab, self.g_exc, self.G_act, self.Ce, w_exc, theta,
                                      rpm / 60.0, orders, np.ascontiguousarray(S.real),
                                      np.ascontiguousarray(S.imag), f0, inv_df, mu, s.offset,
                                      s.leakage, s.update == "normalized", k_on, f_ff,
                                      s.force_limit, st, s_out, e_out, f_out, w, w_hist,
                                      self.hist_stride)
        y = self.outputs(s_out[:max(done, 1)])
        if done < nt:
            y = np.concatenate([y, np.full((nt - y.shape[0], y.shape[1]), np.nan)])
        if not full:
            if done < nt:
                raise ActivemountError("the uncontrolled run did not finish (non-finite "
                                       "response); check the model's modes with "
                                       "`Model.modes()`")
            return y
        return y, done, cause, f_out, w, w_hist


def _run_broadband(model, disc, plant, w_exc, s, k_on, nt):
    """Broadband FxLMS with a tapped-delay-line reference (the measured engine force) in the
    topology's generated fused kernel."""
    from scipy.signal import hilbert

    from ..timedomain.simulate import simulate

    k = model.kernels
    ne, na = plant.ne, plant.na
    # filtered reference: the reference through the exact discretised secondary paths
    xf = np.empty((nt, ne, na, 1))
    rows = [model.outputs.index(x) for x in s.sensors]
    duration = (nt - 1) / disc.fs
    for a, act in enumerate(s.actuators):
        r = simulate(model, {act: w_exc}, duration, disc.fs, hold="zoh", method="blocks",
                     disc=disc)
        y = r.y[:, rows]
        if s.secondary_path_phase_deg != 0.0:
            ph = math.radians(s.secondary_path_phase_deg)
            y = np.cos(ph) * y - np.sin(ph) * np.imag(hilbert(y, axis=0))
        xf[:, :, a, 0] = s.secondary_path_gain * y
    u = np.zeros((nt, k.NINPUT))
    u[:, k.INPUT_NAMES.index(model.inputs[0])] = w_exc
    y = np.empty((nt, k.NOUTPUT))
    f = np.zeros((nt, na))
    e = np.zeros((nt, ne))
    w = np.zeros((na, 1, s.taps))
    Ab, Gb, Vb, _ = disc.blocks
    errs = np.array(rows, dtype=np.int64)
    acts = np.array(plant.act_cols, dtype=np.int64)
    refs = np.ascontiguousarray(w_exc[:, None])
    done = k.adaptive_blocks_zoh(Ab, Gb, Vb, model._coef, u, acts, errs, refs,
                                 np.ascontiguousarray(xf), s.taps, s.step_size, s.offset,
                                 s.leakage, True, k_on, np.zeros((nt, ne)), s.force_limit, y, f,
                                 e, w, np.zeros(2 * k.NDOF), np.empty(2 * k.NDOF))
    cause = CAUSE_NONE
    if done < nt:
        cause = CAUSE_FORCE if np.all(np.isfinite(f[done])) else CAUSE_NONFINITE
        y[done:] = np.nan
    return y, int(done), cause, f


def _diagnose(model, excitation, s, fs, rpm, t, force, cause) -> str:
    """Name the measured cause of a stopped run (a one-line message naming the setting)."""
    from .profiles import order_label

    fo = np.asarray(excitation.orders) * rpm / 60.0
    S = secondary_paths(model, fo, s.sensors, s.actuators, fs)  # (NO, NE, NA)
    rot = s.secondary_path_gain * np.exp(1j * math.radians(s.secondary_path_phase_deg))
    where = f"at {t:.3g} s ({rpm:,.0f} rpm)"
    if s.algorithm in ("fxlms", "broadband"):
        worst, at = 0.0, 0
        for o in range(fo.size):
            # S^^H S (Q^H S preconditioned): converges iff Re(eig) > 0
            M = ((S[o] * rot) if s.update == "normalized" else s.estimate(S[o])).conj().T @ S[o]
            lam = np.linalg.eigvals(M)
            lam = lam[np.abs(lam) > 1e-9 * np.abs(lam).max()]
            ang = np.degrees(np.abs(np.angle(lam))).max() if lam.size else 0.0
            if ang > worst:
                worst, at = ang, o
        if worst > 90.0:
            return (f"secondary_path_phase_deg: the secondary-path estimate's phase error is "
                    f"{worst:.0f} deg at the order-{order_label(excitation.orders[at])} "
                    f"frequency {fo[at]:.1f} Hz {where}, beyond +-90 deg, so the adaptive "
                    f"loop diverges; correct the estimate to within +-90 deg")
    opt = order_optimum(model, excitation, s.sensors, s.actuators, [rpm])
    need = np.abs(opt.forces[0]).sum(axis=0).max()  # worst actuator, orders in phase
    big = float(np.abs(force).max()) if np.all(np.isfinite(force)) else float("inf")
    what = ("a non-finite force" if cause == CAUSE_NONFINITE else
            f"|force| {big:.4g} N > `force_limit` {s.force_limit:g} N")
    if need > s.force_limit:
        return (f"force_limit: the controller stopped {where} with {what}: the least-squares "
                f"force there needs up to {need:.4g} N, above the limit; raise "
                f"`force_limit` or lower `amplitudes`")
    if s.algorithm == "optimal":
        return f"force_limit: the feedforward force stopped {where} with {what}"
    return (f"step_size: the {s.algorithm} controller diverged {where} with {what} (the "
            f"least-squares force there is {need:.4g} N and the estimate's phase error "
            f"within +-90 deg), so the step size {s.step_size:g} is too large; lower "
            f"`step_size`")
