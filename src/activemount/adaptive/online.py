"""FxLMS with online secondary-path identification by auxiliary noise (Eriksson's method).

What ``FxLMS(secondary_path=OnlinePath(...))`` runs (:class:`~.secondary.OnlinePath` holds
the settings named below; :func:`activemount.adaptive.run.run_adaptive` dispatches here).

No model of the secondary path is used: white auxiliary noise v is added to the actuator
command, and an FIR S^ (``sp_length`` taps at ``fs``) is identified online from v to the
error sensor while the control filter adapts (Eriksson & Allie 1989; Kuo & Morgan 1996,
Sec. 3.5), the noise band-limited around the reference frequencies.  Per sample k, with
the error e_k measured at the sensor::

    v'_k  = sum_i s_i v_{k-i}                     (the estimated noise response)
    g_k   = e_k - v'_k                            (the error with the noise removed)
    s_i  <- s_i + mu_s g_k v_{k-i} / (delta + |v_taps|^2)          (NLMS identification)
    x'_k,c = sum_i s_i x_{k-i},c                  (reference component c through S^)
    w_c,l <- leak w_c,l - mu g_k x'_{k-l},c / (delta + sum |x'_taps|^2)  (normalised FxLMS)
    f_k   = sum_c,l w_c,l x_{k-l},c + v_k      (actuator command, held over [t_k, t_k+1))

Eriksson's identification error g_k still holds the disturbance left at the sensor, which
is as uncorrelated with v as it is large: unless the noise's response rivals the disturbance
(which then masks the attenuation), the FIR wanders.  As in Zhang, Lan & Ser (2001), a third
adaptive filter h on the references (``disturbance_mu`` > 0, the default) estimates that
tonal residual, d^_k = sum h x, and the identification uses g_k - d^_k (h adapts on the same
error); the control filter still minimises g_k.  ``disturbance_mu = 0`` is the original.
The canceller is a notch at the references as wide as its step, which would hide the path
exactly there; so it first locks on with a large step for 0.1 s before the noise starts,
then follows with a small one (``disturbance_mu``, a notch of a few Hz that the FIR
interpolates across), and the control filter starts after ``sp_warmup`` seconds of
identification.

The plant is the exactly discretised state space of the model (zero-order hold, the dense
Phi and G of :func:`activemount.timedomain.simulate.discretize`); the model only *plays the
rig* — the controller sees nothing but e, the references and its own noise.
"""

from __future__ import annotations

import numpy as np

from .._kernels import stepping
from .._kernels.binding import njit_keyed
from .._kernels.stepping import dense_step
from ..errors import ActivemountError
from ..model.outputs import state_maps
from ..model.statespace import state_space
from ..timedomain.settings import measurement_noise
from ..timedomain.simulate import discretize, rate_outputs
from .base import reference_signals
from .diagnosis import ClosedLoop, check_uncontrolled
from .results import AdaptiveResult, LoopRun, adaptive_result


def _online_fxlms(Phi, G, Cy, Q, u, act, err, refs, aux, length, mu, delta, leak,
                  sp_len, sp_mu, sp_mu_ctrl, dist_mu, dist_fast, k_id, k_on, k_ctrl, noise, f_max, y,
                  f_out, e_out, w, s_hat):
    """Closed loop of FxLMS with online secondary-path modelling on x_{k+1} = Phi x_k + G u_k
    (G (1, NSTATE, NINPUT): the zero-order hold's one tap).

    Cy (NOUT, NSTATE) and Q (NOUT, NDOF, NDOF): outputs y = Cy x + q^T Q q; u (NT, NINPUT)
    the excitation (the actuator column ``act`` receives the command); ``err`` the error
    output; refs (NT, NC); aux (NT,) auxiliary noise [N] (zero before the identification
    starts); w (NC, length) and s_hat (sp_len,) are updated in place.  From k_on the
    disturbance canceller adapts (step dist_fast until k_id, then dist_mu), from k_id S^
    (where aux starts), from k_ctrl the control filter.  Returns the number of steps done
    (fewer when |f| > f_max).
    """
    ns = Phi.shape[0]
    ndof = Q.shape[1]
    nout = Cy.shape[0]
    nt = y.shape[0]
    nc = refs.shape[1]
    x = np.zeros(ns)
    xn = np.zeros(ns)
    xf = np.zeros((length, nc))  # filtered-reference history, row 0 = newest
    h = np.zeros((nc, length))  # disturbance canceller on the references
    done = nt
    for k in range(nt):
        for o in range(nout):
            acc = 0.0
            for i in range(ns):
                acc += Cy[o, i] * x[i]
            for i in range(ndof):
                for j in range(ndof):
                    acc += Q[o, i, j] * x[i] * x[j]
            y[k, o] = acc
        e = y[k, err] + noise[k]
        e_out[k] = e
        f = 0.0
        if k >= k_on:
            vhat = 0.0
            pv = delta
            for i in range(sp_len):
                if k - i >= k_on:
                    vhat += s_hat[i] * aux[k - i]
                    pv += aux[k - i] * aux[k - i]
            g = e - vhat
            # the residual correlated with the references (the disturbance still left),
            # removed from the identification error when dist_mu > 0
            dhat = 0.0
            pr = delta
            for cc in range(nc):
                for tap in range(length):
                    if k - tap >= 0:
                        dhat += h[cc, tap] * refs[k - tap, cc]
                        pr += refs[k - tap, cc] * refs[k - tap, cc]
            gd = g - dhat
            mh = dist_fast if k < k_id else dist_mu
            if mh > 0.0:
                gh = mh * gd / pr if pr > 0.0 else 0.0
                for cc in range(nc):
                    for tap in range(length):
                        if k - tap >= 0:
                            h[cc, tap] += gh * refs[k - tap, cc]
            ms = sp_mu if k < k_ctrl else sp_mu_ctrl
            gs = ms * (gd if dist_mu > 0.0 else g) / pv if pv > 0.0 else 0.0
            for i in range(sp_len):
                if k - i >= k_on:
                    s_hat[i] += gs * aux[k - i]
            for tap in range(length - 1, 0, -1):
                for cc in range(nc):
                    xf[tap, cc] = xf[tap - 1, cc]
            for cc in range(nc):
                acc = 0.0
                for i in range(sp_len):
                    if k - i >= 0:
                        acc += s_hat[i] * refs[k - i, cc]
                xf[0, cc] = acc
            pw = delta
            for tap in range(length):
                for cc in range(nc):
                    pw += xf[tap, cc] * xf[tap, cc]
            if k >= k_ctrl:
                gw = mu * g / pw if pw > 0.0 else 0.0
                for cc in range(nc):
                    for tap in range(length):
                        w[cc, tap] = leak * w[cc, tap] - gw * xf[tap, cc]
                for cc in range(nc):
                    for tap in range(length):
                        if k - tap >= 0:
                            f += w[cc, tap] * refs[k - tap, cc]
            if not (abs(f) <= f_max):
                f_out[k] = f
                done = k
                break
            f += aux[k]
        f_out[k] = f
        u[k, act] += f
        if k == nt - 1:
            break
        dense_step(Phi, G, u, k, x, xn, ns, u.shape[1])
    return done


#: compiled keyed on the dense step it inlines (Numba's cache watches only this file)
online_fxlms_kernel = njit_keyed(_online_fxlms, stepping.__file__, error_model="numpy")


#: the disturbance canceller's step while it first locks on (before the noise starts) and
#: how long that lasts [s]
DIST_FAST = 0.05
DIST_WARMUP_S = 0.1


def _default_band(freqs, fs):
    return (0.5 * min(freqs), min(1.5 * max(freqs), 0.45 * fs))


def auxiliary_noise(nt: int, fs: float, rms: float, band_hz, seed: int = 0) -> np.ndarray:
    """Seeded Gaussian noise of RMS ``rms`` band-limited to ``band_hz`` (FFT mask).

    Parameters
    ----------
    nt : int
        Samples.
    fs : float
        Sampling frequency [Hz].
    rms : float
        RMS [N].
    band_hz : (float, float)
        Band [Hz], 0 <= lo < hi <= fs / 2.
    seed : int

    Returns
    -------
    ndarray (nt,)
    """
    lo, hi = float(band_hz[0]), float(band_hz[1])
    if not (0 <= lo < hi <= fs / 2):
        raise ActivemountError(f"aux_band_hz: need 0 <= LO < HI <= fs/2 = {fs / 2:g} Hz, got "
                               f"{lo:g}:{hi:g}")
    rng = np.random.default_rng(seed)
    spec = np.fft.rfft(rng.standard_normal(nt))
    f = np.fft.rfftfreq(nt, 1.0 / fs)
    spec[(f < lo) | (f > hi)] = 0.0
    x = np.fft.irfft(spec, nt)
    return np.ascontiguousarray(x * (rms / np.sqrt(np.mean(x**2))))


def run_online(loop: ClosedLoop) -> AdaptiveResult:
    """The run of ``loop`` (an FxLMS with an :class:`~.secondary.OnlinePath`) without any
    model of the secondary path, the path identified online (the module docstring).

    The algorithm's step size, length, leakage, offset, reference components and force guard
    drive the control filter (its secondary-path mistuning has no role: the path is
    identified).  One error sensor and one actuator.  The noise is band-limited because the
    identified FIR is the least-squares fit of the path weighted by the noise spectrum: white
    noise would spend the taps on the whole band (and a lightly damped path's long ringing
    would bias a short FIR at the references), where FxLMS needs the path only at the
    reference frequencies.  ``secondary_path_estimate`` of the result is the identified FIR's
    response at the reference frequencies, (1, 1, NC).

    Parameters
    ----------
    loop : ClosedLoop

    Returns
    -------
    AdaptiveResult
    """
    model, s, a_ = loop.model, loop.settings, loop.algorithm
    sp = a_.secondary_path
    if len(loop.sensors) != 1 or len(loop.actuators) != 1:
        raise ActivemountError("error_sensor: online secondary-path identification takes one "
                               "error sensor and one actuator")
    sp.check_run(s.duration, s.switch_on)
    k = model.kernels
    nt, fs, freqs = loop.steps, s.fs, loop.freqs
    ss = state_space(model, "linear")  # Q is added by the kernel
    disc = discretize(ss, fs, "zoh")
    Phi, G = np.ascontiguousarray(disc.Phi), np.ascontiguousarray(disc.G)
    Q = np.ascontiguousarray(ss.Q)
    Cy = np.ascontiguousarray(ss.C)
    u0 = loop.input_matrix()
    refs = reference_signals(freqs, loop.timepts)
    err = k.OUTPUT_NAMES.index(loop.sensors[0])
    if np.any(state_maps(model)[3][err] != 0):
        raise ActivemountError(f"error_sensor: {loop.sensors[0]} includes the force of an input "
                               f"declared on its element (a feedthrough), which the adaptive "
                               f"loop cannot measure before it acts; use the force of a "
                               f"passive element or a displacement")
    act = k.INPUT_NAMES.index(loop.actuators[0])
    aux = auxiliary_noise(nt, fs, sp.aux_noise, sp.aux_band_hz or _default_band(freqs, fs),
                          s.seed)
    nc = len(freqs)
    k_on = s.switch_on_step()
    phases = {"k_id": 0, "k_ctrl": 0, "dist_fast": 0.0}

    def run(k_on, noise) -> tuple[LoopRun, np.ndarray]:
        y = np.empty((nt, k.NOUTPUT))
        f = np.zeros(nt)
        e = np.zeros(nt)
        w = np.zeros((nc, a_.length))
        sh = np.zeros(sp.sp_length)
        a = aux.copy()
        a[:min(phases["k_id"], nt)] = 0.0
        u = u0.copy()
        done = online_fxlms_kernel(Phi, G, Cy, Q, u, act, err, refs, a, a_.length,
                                   a_.step_size, a_.offset, a_.leakage, sp.sp_length,
                                   sp.sp_mu, sp.sp_track * sp.sp_mu, sp.disturbance_mu,
                                   phases["dist_fast"], phases["k_id"], k_on,
                                   phases["k_ctrl"], noise, a_.max_force, y, f, e, w, sh)
        if model.rate_maps.rows:  # the feedthrough D u of force outputs, from the state
            rate_outputs(model, disc, u[:max(int(done), 1)], y[:max(int(done), 1)])
        return LoopRun(y, f[:, None], e[:, None], w[None], int(done)), sh

    before, _ = run(nt, np.zeros(nt))
    check_uncontrolled(before.y, before.errors, loop.sensors)
    noise, noise_rms = measurement_noise(s, np.mean(before.y[:, err] ** 2), (nt,),
                                         seed_offset=1)
    e_b = before.errors if noise_rms is None else (before.y[:, err] + noise)[:, None]
    if sp.disturbance_mu > 0:
        phases.update(dist_fast=DIST_FAST, k_id=k_on + int(round(DIST_WARMUP_S * fs)))
    else:
        phases["k_id"] = k_on
    phases["k_ctrl"] = k_on + int(round(sp.sp_warmup * fs))
    after, sh = run(k_on, noise)
    if after.done < nt:
        after.y[after.done:] = np.nan
    S_fir = np.exp(-2j * np.pi * np.outer(freqs, np.arange(sp.sp_length)) / fs) @ sh
    return adaptive_result(loop, before, after, e_b, S_fir[None, None, :],
                           None if noise_rms is None else float(noise_rms))
