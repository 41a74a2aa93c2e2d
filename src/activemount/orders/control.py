"""Order-tracking active control of engine orders, fused with the plant in one Numba kernel.

The controllers (:data:`ALGORITHMS`: name -> class; :func:`controller_class` looks one up,
and takes a registered class as it is), each a frozen dataclass of the same parameters
(:class:`OrderController`) whose :meth:`~OrderController.control` runs it:

- ``fxlms`` (:class:`OrderFxLMS`) — narrowband FxLMS per order (the order-tracking
  controller of an engine mount).  For order ``o`` the reference tones are
  ``cos(o theta_k)`` and ``sin(o theta_k)`` from the crank angle ``theta_k``; actuator ``a``
  has one weight pair ``(wc, ws)`` per order, its force
  ``f_a = sum_o wc cos(o theta) + ws sin(o theta) = sum_o Re(z_ao e^{i o theta})`` with the
  complex weight ``z = wc - i ws`` (the force phasor of that order, comparable with Eq. 32).
  The filtered references are ``Re/Im(S^_sa(f_o) e^{i o theta})``, S^ the secondary-path
  estimate (actuator a -> error sensor s) *at the instantaneous order frequency*
  ``f_o = o rpm / 60``, interpolated linearly from a table of the model's closed-form
  H' x the zero-order hold's ``sinc(f / fs) e^{-i pi f / fs}`` (as
  :func:`activemount.adaptive.secondary.secondary_path`), optionally mistuned by a gain and
  phase.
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
- ``update="auto"`` (the default): ``preconditioned`` when the paths' condition number
  (columns normalised, :mod:`activemount.adaptive.convergence`) exceeds its limit (2)
  anywhere in the run's order-frequency range, else ``normalized``
  (:meth:`OrderController.resolved`).
- ``update="preconditioned"`` (the multi-channel remedy, a Newton-like step): the filtered
  references use ``Q = S^ (S^^H S^ + beta I)^-1`` (NE, NA) instead of ``S^ / sum_s |S^|^2``,
  ``beta = regularization x trace(S^^H S^) / NA`` (scale-free), tabulated on the same grid::

      (wc, ws)_ao <- leak (wc, ws)_ao - mu sum_s e_s (Re, Im)(Q_sao e^{i o theta})

  so ``dz = -(mu/2) (S^^H S^ + beta I)^-1 S^^H (d + S z)``: with S^ = S every mode of every
  channel has the time constant ``2 / mu`` samples (beta << the smallest eigenvalue of
  S^^H S), decoupled.  A scalar mistuning S^ = g e^{i phi} S gives the eigenvalues
  ``e^{-i phi} lambda / (g lambda + beta / g)``: converges within +-90 deg as above.
- ``broadband`` (:class:`BroadbandFxLMS`) — classic FxLMS with a tapped-delay-line
  reference (``taps`` taps on the measured engine force W(t), the signal a
  force/acceleration sensor on the engine gives), filtered through the exact discretised
  secondary paths; stepped by the topology's generated ``adaptive_blocks_zoh`` kernel (the
  same as ``activemount nlms``).
- ``optimal`` (:class:`OptimalControl`) — the steady-state optimum per rpm: for every sample
  and order, the complex least-squares force at the instantaneous order frequency
  (:func:`activemount.orders.steady.order_optimum`, the same problem as
  :func:`activemount.control.least_squares.least_squares_control` with the error sensors as
  targets), applied as a feedforward force.  The bound the adaptive controller is judged by.
- ``none`` (:class:`NoControl`) — no control (attenuation 0 dB by construction).

The divergence guard stops a run whose force is not finite or exceeds ``force_limit`` and
:func:`activemount.orders.runup.run_runup` names the measured cause: the secondary-path
estimate's phase error beyond +-90 deg at the order frequency where it stopped, a
least-squares force above the limit, or (otherwise) a step size too large.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import ClassVar

import numpy as np

from .. import validation
from ..adaptive.convergence import UPDATES, Conditioning, choose_update, path_conditioning
from ..adaptive.secondary import preconditioner
from ..timedomain.simulate import no_feedthrough, rate_outputs, sensor_maps, simulate
from .kernel import CAUSE_FORCE, CAUSE_NONE, CAUSE_NONFINITE, OrderPlant
from .profiles import OrderTrack
from .steady import order_optimum, path_tables, secondary_paths

#: Frequencies over the run's order-frequency range at which ``update="auto"`` measures the
#: conditioning of the secondary paths.
CONDITIONING_POINTS = 65
#: Default ``regularization`` of the preconditioned update: beta / (mean eigenvalue of
#: S^^H S^).  Small against the weakest direction of the paths it is meant for (powertrain-3d,
#: 70..200 Hz: lambda_min / lambda_mean = 0.10..0.22 with the subframe-side sensors, 0.05 with
#: the engine-side ones, so the weak mode runs at >= 83 % of the strong one's rate), large
#: enough to bound the force where two paths become collinear (|Q| <= |S|^-1 / (2 sqrt(beta))).
DEFAULT_REGULARIZATION = 1e-2
#: Default divergence guard / actuator force limit [N].
DEFAULT_FORCE_LIMIT = 200.0


@dataclass(frozen=True)
class ControlRun:
    """The controlled pass of a run-up (:meth:`OrderController.control`).

    Attributes
    ----------
    y : ndarray (NT, NOUT)
        Every named position [m] (NaN after ``done``).
    done : int
        Steps completed (NT unless the divergence guard stopped the run).
    cause : int
        The kernel's cause code (``activemount.orders.kernel.CAUSE_*``).
    forces : ndarray (NT, NA)
        Actuator forces [N].
    weights : ndarray (NA, NO) complex or None
        Final narrowband weights z = wc - i ws [N].
    weight_history : ndarray (NH, NA, NO) complex or None
        The weights every ``OrderPlant.hist_stride`` steps.
    path_table : PathTable or None
        The secondary-path table the narrowband update interpolated.
    """

    y: np.ndarray
    done: int
    cause: int
    forces: np.ndarray
    weights: np.ndarray | None = None
    weight_history: np.ndarray | None = None
    path_table: object = None


@dataclass(frozen=True)
class OrderController:
    """An order controller and its settings (every controller takes the same parameters;
    those it has no use for are validated and kept, as the JSON of the run lists them).

    Parameters
    ----------
    step_size : float or None
        mu (None: the controller's :attr:`default_step`).
    leakage : float
        Weight leakage factor in (0, 1], 1 = none.
    offset : float
        delta added to the normalising power [(m/N)^2 narrowband, m^2 broadband], >= 0.
    taps : int
        Broadband FIR length, in [1, 4096].
    secondary_path_gain, secondary_path_phase_deg : float
        Mistuning: S^ = gain e^{i phase} S_model (broadband: the filtered reference rotated by
        the phase through its Hilbert transform).
    force_limit : float
        |force| of any actuator above which the run stops [N].
    update : {"auto", "normalized", "preconditioned"}
        Narrowband (``fxlms``) weight update: per-actuator normalised by the filtered-
        reference power, or preconditioned by ``(S^^H S^ + beta I)^-1``; ``auto`` (default)
        chooses by the paths' conditioning over the run (module docstring).
    regularization : float
        beta of the preconditioned update relative to the mean eigenvalue of S^^H S^, >= 0.
    """

    #: name in :data:`ALGORITHMS` (and ``activemount runup --algorithm``)
    name: ClassVar[str] = ""
    #: the step size when ``step_size`` is None
    default_step: ClassVar[float] = 0.0
    #: whether the controller adapts through a secondary-path estimate (its phase error can
    #: make it diverge)
    adaptive: ClassVar[bool] = False

    step_size: float | None = None
    leakage: float = 1.0
    offset: float = 0.0
    taps: int = 32
    secondary_path_gain: float = 1.0
    secondary_path_phase_deg: float = 0.0
    force_limit: float = DEFAULT_FORCE_LIMIT
    update: str = "auto"
    regularization: float = DEFAULT_REGULARIZATION

    def __post_init__(self):
        v, set_ = validation, object.__setattr__
        set_(self, "step_size", float(self.default_step) if self.step_size is None
             else v.positive(self.step_size, "step_size"))
        set_(self, "leakage", v.interval(self.leakage, "leakage", 0.0, 1.0, "(]"))
        set_(self, "offset", v.nonnegative(self.offset, "offset"))
        set_(self, "taps", v.integer(self.taps, "taps", minimum=1, maximum=4096, strict=True))
        set_(self, "secondary_path_gain",
             v.positive(self.secondary_path_gain, "secondary_path_gain"))
        set_(self, "secondary_path_phase_deg",
             v.finite(self.secondary_path_phase_deg, "secondary_path_phase_deg", "deg"))
        set_(self, "force_limit", v.positive(self.force_limit, "force_limit", "N"))
        v.choice(self.update, "update", UPDATES)
        set_(self, "regularization",
             v.interval(self.regularization, "regularization", 0.0, 1e6, "[]"))

    def parameters(self) -> dict:
        """Parameter name -> value."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def rotation(self) -> complex:
        """The mistuning factor ``gain e^{i phase}`` of the estimate."""
        return self.secondary_path_gain * np.exp(1j * math.radians(
            self.secondary_path_phase_deg))

    def estimate(self, S: np.ndarray) -> np.ndarray:
        """The filter matrix of the narrowband update: the mistuned estimate S^
        (``normalized``; the kernel divides by its power) or ``Q = S^ (S^^H S^ + beta I)^-1``
        (``preconditioned``, used as is).

        Parameters
        ----------
        S : ndarray (..., NE, NA) complex
            The model's secondary paths [m/N].

        Returns
        -------
        ndarray (..., NE, NA) complex
        """
        S_hat = S * self.rotation
        if self.update == "normalized":
            return S_hat
        return preconditioner(S_hat, self.regularization)

    def details(self) -> list:
        """What a report says of the controller's settings (e.g. ``["mu 0.001"]``)."""
        return []

    def resolved(self, model, excitation, sensors, actuators,
                 fs: float) -> tuple[OrderController, Conditioning | None, str]:
        """This controller with ``update`` ``auto`` resolved from the conditioning of the
        secondary paths over the run's order frequencies (narrowband adaptive controllers;
        the others are returned as they are, with no conditioning).

        Parameters
        ----------
        model : Model
        excitation : OrderExcitation
        sensors, actuators : sequence of str
        fs : float
            The control rate [Hz].

        Returns
        -------
        (OrderController, Conditioning or None, str)
            The controller, the conditioning on :data:`CONDITIONING_POINTS` frequencies from
            the lowest to the highest order frequency, and why the update was chosen.
        """
        return self, None, ""

    def slow_time_constant_s(self, model, excitation, sensors, actuators,
                             fs: float) -> float | None:
        """The slowest mode's time constant [s] of the narrowband update over the run's order
        frequencies (None for other controllers): ``2 / (mu lambda_min fs)`` normalised
        (lambda the squared singular values of S with unit columns), ``2 (1 + beta /
        sigma_min^2) / (mu fs)`` preconditioned.

        Parameters
        ----------
        model : Model
        excitation : OrderExcitation
        sensors, actuators : sequence of str
        fs : float
            The control rate [Hz].

        Returns
        -------
        float or None
        """
        return None

    def control(self, plant: OrderPlant, track: OrderTrack, k_on: int,
                before: np.ndarray) -> ControlRun:
        """The controlled pass of a run-up.

        Parameters
        ----------
        plant : OrderPlant
        track : OrderTrack
        k_on : int
            The first sample with control.
        before : ndarray (NT, NOUT)
            The uncontrolled positions [m].

        Returns
        -------
        ControlRun
        """
        raise NotImplementedError


@dataclass(frozen=True)
class NoControl(OrderController):
    """No control: the attenuation is 0 dB by construction.

    Parameters
    ----------
    step_size, leakage, offset, taps, secondary_path_gain, secondary_path_phase_deg
        As :class:`OrderController` (no role here).
    force_limit, update, regularization
        As :class:`OrderController` (no role here).
    """

    name: ClassVar[str] = "none"

    def control(self, plant, track, k_on, before) -> ControlRun:
        return ControlRun(before, track.force.size, CAUSE_NONE,
                          np.zeros((track.force.size, plant.na)))


@dataclass(frozen=True)
class OrderFxLMS(OrderController):
    """Narrowband FxLMS per order, the reference tones from the crank angle (module
    docstring).

    Parameters
    ----------
    step_size : float or None
        mu, dimensionless (None: 0.001; time constant 2/mu samples).
    leakage, offset, secondary_path_gain, secondary_path_phase_deg, force_limit
        As :class:`OrderController`.
    update, regularization
        As :class:`OrderController`.
    taps
        As :class:`OrderController` (no role here).
    """

    name: ClassVar[str] = "fxlms"
    adaptive: ClassVar[bool] = True
    #: time constant 2/mu samples: 0.13 s at 15 kHz.  The limit is set by the plant, not by
    #: 2/mu: the loop must be slower than the lightly damped modes (paper-5dof's 54 Hz mode
    #: has a group delay of ~700 samples).  Measured on paper-5dof at constant speed,
    #: 1200-6000 rpm in 150 rpm steps: with mu = 0.001 a +-60 deg mistuned estimate converges
    #: everywhere; with 0.002 it does not between 1500 and 1950 rpm (order 2 near the 54 Hz
    #: mode).
    default_step: ClassVar[float] = 0.001

    def details(self) -> list:
        return [f"mu {self.step_size:g}", f"{self.update} update"]

    def _grid_paths(self, model, excitation, sensors, actuators, fs):
        f = np.linspace(excitation.min_freq_hz, excitation.max_freq_hz, CONDITIONING_POINTS)
        return f, secondary_paths(model, f, sensors, actuators, fs) * self.rotation

    def resolved(self, model, excitation, sensors, actuators, fs):
        f, S = self._grid_paths(model, excitation, sensors, actuators, fs)
        cond = path_conditioning(S, f)
        update, why = choose_update(self.update, cond)
        return replace(self, update=update), cond, why

    def slow_time_constant_s(self, model, excitation, sensors, actuators, fs):
        f, S = self._grid_paths(model, excitation, sensors, actuators, fs)
        if self.update == "normalized":
            lam = path_conditioning(S, f).slow_lambda
            return None if lam <= 0 else 2.0 / (self.step_size * lam * fs)
        sv2 = np.linalg.svd(S, compute_uv=False) ** 2  # (NF, min(NE, NA))
        na = S.shape[-1]
        beta = self.regularization * np.sum(np.abs(S) ** 2, axis=(-2, -1)) / na
        with np.errstate(divide="ignore"):
            worst = float(np.max(1.0 + beta / sv2[:, -1]))
        return 2.0 * worst / (self.step_size * fs) if math.isfinite(worst) else None

    def control(self, plant, track, k_on, before) -> ControlRun:
        if self.update == "auto":
            c = self.resolved(plant.model, track.excitation, plant.sensors, plant.actuators,
                              plant.disc.fs)[0]
            return c.control(plant, track, k_on, before)
        exc = track.excitation
        table, est = path_tables(plant.model, exc.min_freq_hz, exc.max_freq_hz, plant.sensors,
                                 plant.actuators, plant.disc.fs, transform=self.estimate)
        r = plant.run(track, self, k_on, table=est)
        hist = r.weight_history
        return ControlRun(r.y, r.done, r.cause, r.forces, r.weights[..., 0] - 1j * r.weights[
            ..., 1], hist[..., 0] - 1j * hist[..., 1], table)


@dataclass(frozen=True)
class BroadbandFxLMS(OrderController):
    """Broadband FxLMS with a tapped-delay-line reference (``taps`` taps on the measured
    engine force W(t)), filtered through the exact discretised secondary paths, stepped by
    the topology's generated ``adaptive_blocks_zoh`` kernel.

    Parameters
    ----------
    step_size : float or None
        mu, dimensionless, normalised by the tapped-delay-line energy of the filtered
        reference (None: 0.002).
    leakage, offset, taps, secondary_path_gain, secondary_path_phase_deg, force_limit
        As :class:`OrderController`.
    update, regularization
        As :class:`OrderController` (no role here).
    """

    name: ClassVar[str] = "broadband"
    adaptive: ClassVar[bool] = True
    default_step: ClassVar[float] = 0.002

    def details(self) -> list:
        return [f"mu {self.step_size:g}"]

    def control(self, plant, track, k_on, before) -> ControlRun:
        from scipy.signal import hilbert

        model, disc = plant.model, plant.disc
        k = model.kernels
        w_exc = track.force
        nt = w_exc.size
        ne, na = plant.ne, plant.na
        # filtered reference: the reference through the exact discretised secondary paths
        xf = np.empty((nt, ne, na, 1))
        rows = [model.outputs.index(x) for x in plant.sensors]
        duration = (nt - 1) / disc.fs
        for a, act in enumerate(plant.actuators):
            r = simulate(model, {act: w_exc}, duration, disc.fs, hold="zoh", method="blocks",
                         disc=disc)
            y = r.y[:, rows]
            if self.secondary_path_phase_deg != 0.0:
                ph = math.radians(self.secondary_path_phase_deg)
                y = np.cos(ph) * y - np.sin(ph) * np.imag(hilbert(y, axis=0))
            xf[:, :, a, 0] = self.secondary_path_gain * y
        u = np.zeros((nt, k.NINPUT))
        cols, weights, w_sig = track.input_columns(model)
        u[:, cols] = w_sig @ weights.T
        y = np.empty((nt, k.NOUTPUT))
        f = np.zeros((nt, na))
        e = np.zeros((nt, ne))
        w = np.zeros((na, 1, self.taps))
        Ab, Gb, Vb, _ = disc.blocks
        errs = np.array(rows, dtype=np.int64)
        acts = np.array(plant.act_cols, dtype=np.int64)
        refs = np.ascontiguousarray(w_exc[:, None])
        sensed = sensor_maps(model, disc, errs)  # force sensors: exact errors in the kernel
        c_run, Vb_run, feed = (model._coef, Vb, no_feedthrough(model, ne)) if sensed is None \
            else sensed
        done = k.adaptive_blocks_zoh(Ab, Gb, Vb_run, c_run, u, acts, errs, refs,
                                     np.ascontiguousarray(xf), self.taps, self.step_size,
                                     self.offset, self.leakage, True, k_on, np.zeros((nt, ne)),
                                     self.force_limit, *plant.saturation_args(), y, f, e, w,
                                     np.zeros(2 * k.NDOF), np.empty(2 * k.NDOF), feed)
        if model.rate_maps.rows:  # force, velocity, acceleration outputs from the state
            d = max(int(done), 1)
            rate_outputs(model, disc, u[:d], y[:d], every=sensed is not None)
        cause = CAUSE_NONE
        if done < nt:
            cause = CAUSE_FORCE if np.all(np.isfinite(f[done])) else CAUSE_NONFINITE
            y[done:] = np.nan
        return ControlRun(y, int(done), cause, f)


@dataclass(frozen=True)
class OptimalControl(OrderController):
    """The steady-state least-squares force per rpm and order applied as feedforward (the
    bound the adaptive controllers are judged by).

    Parameters
    ----------
    force_limit : float
        As :class:`OrderController`: the feedforward force stops the run above it.
    step_size, leakage, offset, taps, secondary_path_gain, secondary_path_phase_deg
        As :class:`OrderController` (no role here).
    update, regularization
        As :class:`OrderController` (no role here).
    """

    name: ClassVar[str] = "optimal"

    def control(self, plant, track, k_on, before) -> ControlRun:
        opt = order_optimum(plant.model, track.excitation, plant.sensors, plant.actuators,
                            track.rpm)
        ph = np.exp(1j * track.theta[:, None] * track.orders)  # (NT, NO)
        ff = np.einsum("toa,to->ta", opt.forces, ph).real
        ff[:k_on] = 0.0
        r = plant.run(track, self, track.force.size, f_ff=np.ascontiguousarray(ff))
        return ControlRun(r.y, r.done, r.cause, r.forces)


#: Controller name -> class (the choices of ``activemount runup --algorithm``).
ALGORITHMS = {cls.name: cls for cls in (OrderFxLMS, BroadbandFxLMS, NoControl, OptimalControl)}


def controller_class(name) -> type[OrderController]:
    """The class registered as ``name`` in :data:`ALGORITHMS` (a registered class is returned
    as it is).

    Parameters
    ----------
    name : str or type
        ``fxlms``, ``broadband``, ``none``, ``optimal`` or such a class.

    Returns
    -------
    type
    """
    if isinstance(name, type) and name in ALGORITHMS.values():
        return name
    return ALGORITHMS[validation.choice(name, "algorithm", tuple(ALGORITHMS))]
