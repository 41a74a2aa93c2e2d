"""The fused order-control kernel, its numpy reference loop, and the plant they step.

:func:`order_fxlms_zoh` steps narrowband FxLMS per engine order (or a feedforward force, or
nothing) with the plant in real modal 2x2 blocks, in one Numba loop;
:func:`order_fxlms_reference` is the same controller as a per-sample numpy loop on the dense
state (an independent path for tests and the benchmark); :class:`OrderPlant` holds the
discretised plant's arrays and turns the block states back into every named position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import ActivemountError
from ..model.outputs import state_maps
from ..timedomain.saturation import SaturationPlan
from ..timedomain.simulate import rate_outputs

#: Cause codes returned by the kernel.
CAUSE_NONE, CAUSE_FORCE, CAUSE_NONFINITE = 0, 1, 2


@njit(cache=True, error_model="numpy")  # no fastmath: it would fold the divergence guard
def order_fxlms_zoh(Ab, g_exc, G_act, Ce, w_exc, theta, rps, orders, S_re, S_im, f0, inv_df,
                    mu, delta, leak, normalized, k_on, f_ff, f_max, f_lim, sat_mode, sat_leak, s,
                    s_out, e_out, f_out, w, w_hist, hist_stride, feed_exc, feed_act):
    """Narrowband FxLMS per engine order stepped with the plant in real modal block form.

    Plant (ZOH, s = W^-1 x): ``s_{k+1} = blockdiag(Ab) s_k + g_exc w_exc[k] + G_act f_k``
    (``g_exc`` (NS, NW), ``w_exc`` (NT, NW): the excitation's signals, e.g. the order
    pattern and its quadrature, and their input directions);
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

    A sensor with a feedthrough (a load cell under an active mount, an acceleration under an
    input) adds ``feed_exc (NE, NW)`` times the excitation signals and ``feed_act (NE, NA)``
    times the forces held over the step before the sample (zeros: displacement sensors).

    Returns ``(done, cause)``: the steps completed (NT unless the guard stopped the run: a
    non-finite force, cause 2, or |f_a| > f_max, cause 1) and the cause (0: none).
    Saturation (:mod:`activemount.timedomain.saturation`): a command |f_a| > f_lim[a] is
    applied (and written to ``f_out``) as +-f_lim[a] exactly; ``sat_mode`` 1 then multiplies
    the actuator's weights by ``1 - sat_leak``, 2 scales them by ``f_lim[a] / |f_a|``, 0
    leaves them (the guard sees the command).
    """
    nt = w_exc.shape[0]
    nw = w_exc.shape[1]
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
            if k > 0:  # the inputs held over [t_k-1, t_k)
                for j in range(nw):
                    acc += feed_exc[q, j] * w_exc[k - 1, j]
                for a in range(na):
                    acc += feed_act[q, a] * f[a]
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
            if abs(f[a]) > f_lim[a]:
                scale = 1.0
                if sat_mode == 1:
                    scale = 1.0 - sat_leak
                elif sat_mode == 2:
                    scale = f_lim[a] / abs(f[a])
                for o in range(no):
                    w[a, o, 0] *= scale
                    w[a, o, 1] *= scale
                f[a] = f_lim[a] if f[a] > 0.0 else -f_lim[a]
                f_out[k, a] = f[a]
        if k == nt - 1:
            break
        for b in range(nb):
            r0 = 2 * b
            r1 = r0 + 1
            s0 = s[r0]
            s1 = s[r1]
            n0 = Ab[b, 0, 0] * s0 + Ab[b, 0, 1] * s1
            n1 = Ab[b, 1, 0] * s0 + Ab[b, 1, 1] * s1
            for j in range(nw):
                n0 += g_exc[r0, j] * w_exc[k, j]
                n1 += g_exc[r1, j] * w_exc[k, j]
            for a in range(na):
                n0 += G_act[r0, a] * f[a]
                n1 += G_act[r1, a] * f[a]
            s[r0] = n0
            s[r1] = n1
            s_out[k + 1, r0] = n0
            s_out[k + 1, r1] = n1
    return nt, CAUSE_NONE


def order_fxlms_reference(Phi, G, C_err, inputs, track, table, controller, f_ff=None):
    """The same narrowband FxLMS as :func:`order_fxlms_zoh` as a numpy per-sample loop.

    An independent path for tests and the benchmark: dense state x = [q, q_dot] stepped by
    ``x <- Phi x + G u`` (not the modal blocks), errors ``C_err x``, complex arithmetic for the
    filtered references, the table bracketed by ``numpy.searchsorted`` on its frequency grid.
    No divergence guard.

    Parameters
    ----------
    Phi, G : ndarray
        The dense ZOH discretisation (NS, NS) and (NS, NINPUT).
    C_err : ndarray (NE, NS)
        The error sensors' rows of C.
    inputs : (Model, sequence of int) or (Model, sequence of int, ndarray)
        The model (the excitation's input columns, ``OrderTrack.input_columns``), the
        actuators' columns and optionally the sensors' feedthrough D_err (NE, NINPUT) from the
        inputs held over the step before each sample.
    track : OrderTrack
        The excitation along the run (:meth:`activemount.orders.profiles.OrderExcitation.track`).
    table : PathTable
        S^ (``update="normalized"``) or the preconditioned Q on a frequency grid.
    controller : OrderController
        Its ``step_size`` (mu), ``offset`` (delta), ``leakage`` and ``update`` (not
        normalized: the step is ``mu``, the table holds Q).
    f_ff : ndarray (NT, NA) or None
        A feedforward force added to the controller's.

    Returns
    -------
    (e (NT, NE), f (NT, NA), w (NA, NO, 2))
    """
    model, act_cols = inputs[:2]
    D_err = inputs[2] if len(inputs) > 2 else np.zeros((C_err.shape[0], G.shape[1]))
    exc_cols, weights, w_sig = track.input_columns(model)
    w_exc = w_sig @ weights.T  # (NT, NIN_D): each driven input's signal
    theta, rps, orders = track.theta, track.rpm / 60, track.orders
    mu, delta, leak = controller.step_size, controller.offset, controller.leakage
    normalized = controller.update == "normalized"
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
        e = C_err @ x + D_err @ u  # u: the inputs held over the step before the sample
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
        u[exc_cols] = w_exc[k]
        u[act_cols] = f
        x = Phi @ x + G @ u
    return e_out, f_out, w


@dataclass(frozen=True)
class KernelRun:
    """One pass of :func:`order_fxlms_zoh`.

    Attributes
    ----------
    y : ndarray (NT, NOUT)
        Every named position [m] (NaN after ``done``).
    done : int
        Steps completed.
    cause : int
        :data:`CAUSE_NONE`, :data:`CAUSE_FORCE` or :data:`CAUSE_NONFINITE`.
    forces : ndarray (NT, NA)
        Actuator forces [N].
    weights : ndarray (NA, NO, 2)
        Final (wc, ws) per actuator and order.
    weight_history : ndarray (NH, NA, NO, 2)
        The weights every :attr:`OrderPlant.hist_stride` steps.
    """

    y: np.ndarray
    done: int
    cause: int
    forces: np.ndarray
    weights: np.ndarray
    weight_history: np.ndarray


class OrderPlant:
    """The discretised plant's arrays for the kernels and the outputs from the states.

    Parameters
    ----------
    model : Model
    disc : Discretization
        ZOH, with real modal blocks.
    sensors, actuators : tuple of str
    saturation : SaturationPlan or None
        The actuators' limits and strategy (:mod:`activemount.timedomain.saturation`); None:
        no limits.
    """

    def __init__(self, model, disc, sensors, actuators, saturation=None):
        k = model.kernels
        Ab, Gb, Vb, _ = disc.blocks
        self.model, self.disc = model, disc
        self.Ab = Ab
        self.Gb0 = Gb[0]
        self.act_cols = [k.INPUT_NAMES.index(a) for a in actuators]
        self.G_act = np.ascontiguousarray(Gb[0][:, self.act_cols])
        self.Vb = Vb
        L = model.L
        rows = [model.outputs.index(x) for x in sensors]
        self.Ce = np.ascontiguousarray(L[rows] @ Vb)
        self.D_err = np.zeros((len(rows), k.NINPUT))
        if set(model.rate_maps.rows) & set(rows):  # force, velocity, acceleration sensors:
            _, Cq, Cv, D = state_maps(model)       # their full state map and feedthrough
            W = np.linalg.inv(disc.blocks[3])
            self.Ce = np.ascontiguousarray(Cq[rows] @ W[:k.NDOF] + Cv[rows] @ W[k.NDOF:])
            self.D_err = D[rows]
        self.feed_act = np.ascontiguousarray(self.D_err[:, self.act_cols])
        self.L, self.Q = L, model.Q
        self.quad = [j for j, q in enumerate(k.OUTPUT_IS_QUADRATIC) if q]
        self.sensors, self.actuators = tuple(sensors), tuple(actuators)
        self.ne, self.na = len(sensors), len(actuators)
        self.hist_stride = 1
        self.saturation = (saturation if saturation is not None
                           else SaturationPlan(np.full(self.na, math.inf)))

    def saturation_args(self) -> tuple:
        """``(f_lim, sat_mode, sat_leak)`` of the kernels."""
        p = self.saturation
        return np.ascontiguousarray(p.limits, dtype=float), p.code, float(p.leak)

    def outputs(self, s_out, u=None) -> np.ndarray:
        """Every named position (NT, NOUT) from the block states: y = L q + q^T Q q, and the
        force, velocity and acceleration outputs from the state and the input rows ``u``
        (NT, NINPUT) (:func:`activemount.timedomain.simulate.rate_outputs`)."""
        q = s_out @ self.Vb.T
        y = q @ self.L.T
        for j in self.quad:
            y[:, j] += np.sum((q @ self.Q[j]) * q, axis=1)
        if u is not None and self.model.rate_maps.rows:
            rate_outputs(self.model, self.disc, u, y)
        return y

    def run(self, track, controller, k_on: int, table=None, f_ff=None) -> KernelRun:
        """Step ``track`` (:class:`~activemount.orders.profiles.OrderTrack`) with the
        narrowband weights adapting from ``k_on`` on ``table`` (the update's filter matrix;
        None: no adaptation) by ``controller``'s step, offset, leakage, update and force
        limit, plus the feedforward force ``f_ff`` (NT, NA)."""
        cols, weights, w_exc = track.input_columns(self.model)
        g_exc = np.ascontiguousarray(self.Gb0[:, cols] @ weights)
        orders = track.orders
        nt = w_exc.shape[0]
        na, no, ne = self.na, orders.size, self.ne
        self.hist_stride = max(1, -(-nt // 20000))
        nh = -(-nt // self.hist_stride)
        mu = controller.step_size
        if table is None:  # no adaptation: a one-point dummy table, k_on past the end
            S = np.zeros((2, ne, na), complex)
            f0, inv_df, k_on, mu = 0.0, 1.0, nt, 0.0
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
        feed_exc = np.ascontiguousarray(self.D_err[:, cols] @ weights)
        done, cause = order_fxlms_zoh(self.Ab, g_exc, self.G_act, self.Ce, w_exc,
                                      track.theta, track.rpm / 60.0, orders,
                                      np.ascontiguousarray(S.real),
                                      np.ascontiguousarray(S.imag), f0, inv_df, mu,
                                      controller.offset, controller.leakage,
                                      controller.update == "normalized", k_on, f_ff,
                                      controller.force_limit, *self.saturation_args(), st,
                                      s_out, e_out, f_out, w, w_hist, self.hist_stride,
                                      feed_exc, self.feed_act)
        d = max(done, 1)
        u = None
        if self.model.rate_maps.rows:  # the input rows the run stepped with
            u = np.zeros((d, self.model.kernels.NINPUT))
            u[:, cols] = w_exc[:d] @ weights.T
            u[:, self.act_cols] = f_out[:d]
        y = self.outputs(s_out[:d], u)
        if done < nt:
            y = np.concatenate([y, np.full((nt - y.shape[0], y.shape[1]), np.nan)])
        return KernelRun(y, int(done), int(cause), f_out, w, w_hist)

    def uncontrolled(self, track, controller) -> np.ndarray:
        """Every named position without control (NT, NOUT) [m]."""
        r = self.run(track, controller, track.force.size)
        if r.done < track.force.size:
            raise ActivemountError("the uncontrolled run did not finish (non-finite "
                                   "response); check the model's modes with "
                                   "`Model.modes()`")
        return r.y
