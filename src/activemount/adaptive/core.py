"""Adaptive control (Section 3.2): LMS, NLMS, multi-NLMS and FxLMS fused with the plant.

Each algorithm is a small class (:class:`LMS`, :class:`NLMS`, :class:`MultiNLMS`,
:class:`FxLMS`, :class:`MultiFxLMS`; :data:`ALGORITHMS` maps the names of
``activemount nlms --algorithm`` to them) that knows and validates its parameters and
produces the algorithm-dependent arguments of the generated fused kernel
``adaptive_blocks_zoh`` (:meth:`AdaptiveAlgorithm.kernel_arguments`);
:func:`run_adaptive` runs one closed-loop with the plant.  Parameter names follow MATLAB's
dsp.LMSFilter / dsp.FilteredXLMSFilter: ``step_size`` (mu), ``leakage`` (LeakageFactor,
1 = no leakage), ``length`` (taps per reference component), ``offset`` (the regularisation
delta of Eq. 39), the secondary-path estimate.

The control loop, per sample k at ``fs`` (zero-order hold: the controller drives a DAC):
the error sensor (a named position, default the topology's first linear one — in the
paper's topologies the source next to the vertical mount) is measured with optional noise;
one adaptive FIR per reference component (sin 2 pi f_c t, Eq. 42-44) is updated; their
outputs are summed into the actuator force.

- :class:`NLMS` / :class:`MultiNLMS` — Eq. 39 as printed: ``w += mu e u / (delta + |u|^2)``.
  The update ignores the secondary path (actuator -> error sensor), which is the same as
  assuming that path is a pure sign inversion (S = -1). It converges only where the true
  path's phase is within +-90 deg of 180 deg at the reference frequency, and its speed
  scales with |S| — the cost of ignoring the secondary path.
- :class:`FxLMS` / :class:`MultiFxLMS` — the reference filtered through the estimate S^
  before the update: converges for any path phase (S^ within +-90 deg of S). S^ is the
  model's closed-form compliance (actuator -> error sensor, the paper's H'_j3) with the
  zero-order-hold factor sinc(w T / 2) e^{-i w T / 2}; ``secondary_path_gain`` /
  ``secondary_path_phase_deg`` mistune it.
- :class:`LMS` — Eq. 38, unnormalised (``w += mu e u``).

The normalised step (:func:`normalized_step`, :func:`step_size_for`; ``activemount nlms
--mu-normalized``, in (0, 2) as MATLAB's dsp.LMSFilter) is the loop gain per sample of the
error at the reference frequency, and maps to each algorithm's ``step_size`` as

- FxLMS / multi-FxLMS: ``step_size`` itself (normalised by the filtered-reference power
  already; the loop gain is ``step_size |S| / |S^|``);
- NLMS / multi-NLMS: ``mu_n / |S|`` [N/m], |S| the model's secondary-path magnitude [m/N]
  at the reference frequency (the largest over the components), with the hold's sinc;
- LMS: ``mu_n / (|S| length / 2)``, ``length / 2`` being the mean power of ``length`` taps
  of a unit tone.

The bound 2 holds for a static path (system identification); the plant's dynamics make the
closed loop stable only for much smaller values (about 0.03 with the paper's model at P1 and
400 Hz, 0.008 at P4 with FxLMS, measured), so start near 0.003.

A run that diverges or leaves the error sensor worse has a measured cause
(:meth:`AdaptiveResult.diagnosis`, in that order): the secondary-path phase (plain NLMS
assumes 180 deg and converges only within +-90 deg of it; FxLMS needs its estimate within
+-90 deg), the force that cancelling needs against the divergence guard, measurement noise
(the controlled residual below the noise), else the step size.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from pathlib import Path
from typing import ClassVar

import numpy as np

from .. import validation
from ..errors import ActivemountError
from ..model.statespace import state_space
from ..plotting.time import error_convergence_plot, spectra_plot
from ..timedomain import signals as sg
from ..timedomain.simulate import discretize
from ..topologies import output_labels
from ..units import change_db, change_pct
from ..validation import check_steps
from ..views import json_float, strings, xarray

#: Divergence guard of every algorithm [N]: the run stops when an actuator force exceeds it.
MAX_FORCE_N = 1e4
#: sensor-noise SNR range [dB]: below, noise buries the signal; above, it is below round-off
MIN_SNR_DB, MAX_SNR_DB = -100.0, 3000.0
#: most taps per reference component (the weights and the per-step work grow with it)
MAX_LENGTH = 4096
#: The range of a normalised step size (MATLAB dsp.LMSFilter's for the normalised LMS).
NORMALIZED_STEP_RANGE = (0.0, 2.0)


@dataclass(frozen=True)
class KernelArguments:
    """The algorithm-dependent arguments of the fused kernel ``adaptive_blocks_zoh``.

    Attributes
    ----------
    refs : ndarray (NT, NC)
        Reference components sin(2 pi f_c t) (Eq. 42-44).
    xf : ndarray (NT, NE, NA, NC)
        The references as the update sees them: filtered through the secondary-path
        estimate from each actuator to each sensor (FxLMS), or minus the references (the
        path ignored: LMS, NLMS).
    length, step_size, offset, leakage, normalized, max_force
        ``length``, ``mu``, ``delta``, ``leak``, ``normalized`` and ``f_max`` of the kernel.
    secondary_path_estimate : ndarray (NE, NA, NC) complex
        S^ per sensor, actuator and component [m/N] (-1 where the path is ignored).
    """

    refs: np.ndarray
    xf: np.ndarray
    length: int
    step_size: float
    offset: float
    leakage: float
    normalized: bool
    max_force: float
    secondary_path_estimate: np.ndarray


@dataclass(frozen=True)
class AdaptiveAlgorithm:
    """An adaptive FIR per reference component whose outputs sum into each actuator force.

    Subclasses (:class:`LMS`, :class:`NLMS`, :class:`MultiNLMS`, :class:`FxLMS`,
    :class:`MultiFxLMS`) differ in the class attributes below and their default step size;
    :func:`run_adaptive` runs any of them closed-loop with the plant.  Parameters are
    validated on construction; errors name the parameter.

    Parameters
    ----------
    step_size : float
        mu, > 0 (NLMS/LMS in N/m per unit reference power, FxLMS dimensionless).
    length : int
        FIR taps per reference component, >= 1 (2 suffice for a tone: amplitude and phase).
    leakage : float
        LeakageFactor in (0, 1]; 1 = no leakage.
    offset : float
        delta of Eq. 39, >= 0, added to the (filtered-)reference power in its units (1 for
        NLMS, (m/N)^2 for FxLMS); default 0 — a tone reference over >= 2 taps never has zero
        power.
    frequencies_hz : sequence of float or None
        Reference components [Hz], > 0; None: the excitation's carrier (multi-component
        algorithms need them given).
    max_force : float
        Divergence guard [N], > 0: the run stops when an actuator force exceeds it.
    """

    #: name in :data:`ALGORITHMS` (and ``activemount nlms --algorithm``)
    name: ClassVar[str] = ""
    #: step normalised by the (filtered-)reference power (Eq. 39) rather than fixed (Eq. 38)
    normalized: ClassVar[bool] = True
    #: the reference is filtered through a secondary-path estimate (FxLMS); such algorithms
    #: also drive several actuators from several sensors
    filtered_x: ClassVar[bool] = False
    #: the reference components must be given (a multi-component controller)
    needs_frequencies: ClassVar[bool] = False

    step_size: float = 2e4
    length: int = 2
    leakage: float = 1.0
    offset: float = 0.0
    frequencies_hz: tuple | None = None
    max_force: float = MAX_FORCE_N

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "step_size", validation.positive(self.step_size, "step_size"))
        set_(self, "length", validation.integer(self.length, "length", minimum=1,
                                                maximum=MAX_LENGTH, strict=True))
        set_(self, "leakage", validation.interval(self.leakage, "leakage", 0.0, 1.0, "(]"))
        set_(self, "offset", validation.nonnegative(self.offset, "offset"))
        set_(self, "max_force", validation.positive(self.max_force, "max_force", "N"))
        if self.frequencies_hz is None:
            if self.needs_frequencies:
                raise ActivemountError(f"frequencies_hz: {self.name} needs its reference "
                                       f"components [Hz]; give `frequencies_hz`, e.g. the "
                                       f"carrier and its sidebands")
            return
        raw = ((self.frequencies_hz,) if isinstance(self.frequencies_hz, numbers.Real)
               else tuple(self.frequencies_hz))
        if not raw:
            raise ActivemountError("frequencies_hz: give at least one reference frequency [Hz]")
        set_(self, "frequencies_hz",
             tuple(validation.positive(f, "frequencies_hz", "Hz") for f in raw))

    @classmethod
    def parameter_names(cls) -> tuple:
        """Names of the parameters this algorithm takes."""
        return tuple(f.name for f in fields(cls))

    def parameters(self) -> dict:
        """Parameter name -> value."""
        return {n: getattr(self, n) for n in self.parameter_names()}

    def reference_frequencies(self, carrier_hz: float) -> tuple:
        """The reference components [Hz]: ``frequencies_hz``, else the carrier alone."""
        return self.frequencies_hz if self.frequencies_hz is not None else (float(carrier_hz),)

    def check_channels(self, sensors: tuple, actuators: tuple) -> None:
        """One sensor and one actuator unless the algorithm knows the secondary paths."""
        if (len(sensors) > 1 or len(actuators) > 1) and not self.filtered_x:
            able = [n for n, c in ALGORITHMS.items() if c.filtered_x]
            raise ActivemountError(f"algorithm: several sensors or actuators need the "
                                   f"secondary paths: use {' or '.join(able)}, not {self.name}")

    def secondary_path_estimate(self, model, sensors: tuple, actuators: tuple, freqs: tuple,
                                fs: float) -> np.ndarray:
        """S^ (NE, NA, NC) [m/N] the update assumes: -1 (the path is ignored, Eq. 38/39)."""
        return -np.ones((len(sensors), len(actuators), len(freqs)), complex)

    def filtered_reference(self, refs: np.ndarray, S_hat: np.ndarray, t: np.ndarray,
                           freqs: tuple) -> np.ndarray:
        """The references as the update sees them, (NT, NE, NA, NC): minus the references."""
        return np.broadcast_to(-refs[:, None, None, :], (t.size, *S_hat.shape))

    def kernel_arguments(self, model, sensors: tuple, actuators: tuple, freqs: tuple,
                         t: np.ndarray, fs: float) -> KernelArguments:
        """Everything of the fused kernel's call that depends on the algorithm."""
        refs = reference_signals(freqs, t)
        S_hat = self.secondary_path_estimate(model, sensors, actuators, freqs, fs)
        xf = self.filtered_reference(refs, S_hat, t, freqs)
        return KernelArguments(refs, np.ascontiguousarray(xf), self.length, self.step_size,
                               self.offset, self.leakage, self.normalized, self.max_force,
                               S_hat)


@dataclass(frozen=True)
class LMS(AdaptiveAlgorithm):
    """Eq. 38, unnormalised: ``w <- leakage w - mu e u`` (the secondary path ignored)."""

    name: ClassVar[str] = "lms"
    normalized: ClassVar[bool] = False

    step_size: float = 1e4


@dataclass(frozen=True)
class NLMS(AdaptiveAlgorithm):
    """Eq. 39 as printed: ``w <- leakage w - mu e u / (delta + |u|^2)``.

    The update ignores the secondary path (actuator -> error sensor), the same as assuming
    it is a pure sign inversion (S = -1): it converges only where the true path's phase is
    within +-90 deg of 180 deg at the reference frequency, and its speed scales with |S|.
    One reference component by default: the carrier.
    """

    name: ClassVar[str] = "nlms"

    step_size: float = 2e4


@dataclass(frozen=True)
class MultiNLMS(NLMS):
    """NLMS with one FIR per given reference component (the paper's multi-spectral NLMS,
    Eq. 42-44); ``frequencies_hz`` is required."""

    name: ClassVar[str] = "multi-nlms"
    needs_frequencies: ClassVar[bool] = True


@dataclass(frozen=True)
class FxLMS(AdaptiveAlgorithm):
    """Filtered-x NLMS: the reference filtered through the estimate S^ before the update.

    Converges for any path phase (S^ within +-90 deg of S).  S^ is the model's closed-form
    compliance actuator -> sensor (:func:`secondary_path`, the paper's H'_j3 with the
    zero-order-hold factor), mistuned as ``S^ = secondary_path_gain * e^{i phase} * S``, or
    a measured path (``measured_path``) in its place.
    Several sensors and actuators make it multi-channel: every actuator's filters minimise
    the sum of squared errors through the estimated paths to every sensor.

    Parameters
    ----------
    secondary_path_gain : float
        Gain error of S^, > 0 (1 = exact).
    secondary_path_phase_deg : float
        Phase error of S^ [deg] (0 = exact; within +-90 deg still converges).
    measured_path : callable or None
        ``f(sensors, actuators, freq_hz, fs) -> (NE, NA, NC)`` complex S^ [m/N] replacing
        the model's (still times the mistuning), e.g. a
        :class:`activemount.measured.MeasuredSecondaryPath` read from FRF or FIR files.
    update : {"normalized", "preconditioned"}
        ``normalized`` (default): ``length`` taps per component on sin(w t), the step divided
        by the filtered-reference power of each actuator (Eq. 39).  ``preconditioned``: the
        multi-channel remedy (as :mod:`activemount.order_control`): one weight on cos(w t)
        and one on sin(w t) per component (``length`` is not used), the references filtered
        by ``Q = S^ (S^^H S^ + beta I)^-1`` instead of S^ and the step ``mu`` as is, so that
        every mode of the weights converges with the time constant 2 / mu samples however
        the paths of the channels differ in size and direction.
    regularization : float
        beta of ``preconditioned`` relative to the mean eigenvalue of S^^H S^ (>= 0).
    """

    name: ClassVar[str] = "fxlms"
    filtered_x: ClassVar[bool] = True

    step_size: float = 2e-3
    secondary_path_gain: float = 1.0
    secondary_path_phase_deg: float = 0.0
    measured_path: object = None
    update: str = "normalized"
    regularization: float = 1e-2

    def __post_init__(self):
        super().__post_init__()
        validation.choice(self.update, "update", ("normalized", "preconditioned"))
        object.__setattr__(self, "regularization", validation.interval(
            self.regularization, "regularization", 0.0, 1e6, "[]"))
        object.__setattr__(self, "secondary_path_gain",
                           validation.positive(self.secondary_path_gain, "secondary_path_gain"))
        object.__setattr__(self, "secondary_path_phase_deg",
                           validation.finite(self.secondary_path_phase_deg,
                                             "secondary_path_phase_deg", "deg"))
        if self.measured_path is not None and not callable(self.measured_path):
            raise ActivemountError(f"measured_path: must be a callable f(sensors, actuators, "
                                   f"freq_hz, fs) -> S^ (NE, NA, NC) such as "
                                   f"activemount.measured.MeasuredSecondaryPath, got "
                                   f"{type(self.measured_path).__name__}")

    def secondary_path_estimate(self, model, sensors, actuators, freqs, fs) -> np.ndarray:
        """S^ (NE, NA, NC) [m/N]: the model's (or the measured) paths, mistuned by gain and
        phase."""
        shape = (len(sensors), len(actuators), len(freqs))
        if self.measured_path is not None:
            S = np.asarray(self.measured_path(sensors, actuators, freqs, fs), complex)
            if S.shape != shape or not np.all(np.isfinite(S)):
                raise ActivemountError(f"measured_path: returned {S.shape} values (finite: "
                                       f"{bool(np.all(np.isfinite(S)))}); S^ must be finite "
                                       f"of shape (sensors, actuators, components) = {shape}")
        else:
            S = np.empty(shape, complex)
            for i, sen in enumerate(sensors):
                for j, act in enumerate(actuators):
                    S[i, j] = secondary_path(model, act, sen, freqs, fs)
        return S * self.secondary_path_gain * np.exp(1j * math.radians(
            self.secondary_path_phase_deg))

    def filtered_reference(self, refs, S_hat, t, freqs) -> np.ndarray:
        """Each tone sin(w t) through S^: Im(S^ e^{i w t}), (NT, NE, NA, NC)."""
        phasor = np.exp(2j * np.pi * np.outer(t, freqs))  # (NT, NC)
        return np.imag(S_hat[None, :, :, :] * phasor[:, None, None, :])

    def kernel_arguments(self, model, sensors, actuators, freqs, t, fs) -> KernelArguments:
        """As :meth:`AdaptiveAlgorithm.kernel_arguments`; ``preconditioned``: components
        (cos, sin) per tone, one tap each, filtered by Q, the step not normalised."""
        if self.update == "normalized":
            return super().kernel_arguments(model, sensors, actuators, freqs, t, fs)
        from ..orders.control import preconditioner

        S_hat = self.secondary_path_estimate(model, sensors, actuators, freqs, fs)
        Q = preconditioner(np.moveaxis(S_hat, -1, 0), self.regularization)  # (NC, NE, NA)
        phasor = np.exp(2j * np.pi * np.outer(t, freqs))  # (NT, NC)
        xq = Q[None] * phasor[:, :, None, None]  # (NT, NC, NE, NA)
        nt, nc = phasor.shape
        refs = np.empty((nt, 2 * nc))
        refs[:, 0::2], refs[:, 1::2] = phasor.real, phasor.imag
        xf = np.empty((nt, len(sensors), len(actuators), 2 * nc))
        xf[..., 0::2] = np.moveaxis(xq.real, 1, -1)
        xf[..., 1::2] = np.moveaxis(xq.imag, 1, -1)
        return KernelArguments(refs, xf, 1, self.step_size, self.offset, self.leakage, False,
                               self.max_force, S_hat)


@dataclass(frozen=True)
class MultiFxLMS(FxLMS):
    """FxLMS with one FIR per given reference component; ``frequencies_hz`` is required."""

    name: ClassVar[str] = "multi-fxlms"
    needs_frequencies: ClassVar[bool] = True


#: Algorithm name -> class (the choices of ``activemount nlms --algorithm``).
ALGORITHMS = {cls.name: cls for cls in (LMS, NLMS, MultiNLMS, FxLMS, MultiFxLMS)}


def algorithm_class(name: str) -> type[AdaptiveAlgorithm]:
    """The class registered as ``name`` in :data:`ALGORITHMS`."""
    try:
        return ALGORITHMS[name]
    except (KeyError, TypeError):
        raise ActivemountError(f"algorithm: {name!r} is not one of {', '.join(ALGORITHMS)}"
                               f"{validation.suggest(str(name), ALGORITHMS)}") from None


def secondary_path(model, actuator: str, sensor: str, freq_hz, fs: float) -> np.ndarray:
    """Model secondary path actuator -> sensor seen by a ZOH controller at ``fs`` [m/N].

    H'_j3(omega) from the generated kernels (closed form or numeric elimination) times the
    hold's sinc(omega T/2) e^{-i omega T/2}.
    """
    from ..control.zeroing import position_gains

    j = model.outputs.index(sensor)
    out = []
    for f in np.atleast_1d(freq_hz):
        _, g_act = position_gains(model, float(f), actuator)
        wt = 2 * np.pi * f / fs
        out.append(g_act[j] * np.sinc(wt / (2 * np.pi)) * np.exp(-0.5j * wt))
    return np.array(out)


def _path_gain(algorithm: type[AdaptiveAlgorithm] | AdaptiveAlgorithm, S: np.ndarray,
               S_hat: np.ndarray | None, length: int) -> float:
    """Loop gain per unit step size: the largest over sensors, actuators, components."""
    S = np.abs(np.asarray(S))
    if algorithm.filtered_x:
        if S_hat is None:
            return 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            return float(np.nanmax(S / np.abs(S_hat)))
    return float(S.max()) * (1.0 if algorithm.normalized else 0.5 * length)


def normalized_step(algorithm: AdaptiveAlgorithm, S: np.ndarray,
                    S_hat: np.ndarray | None = None) -> float:
    """The loop gain per sample of ``algorithm``'s step size on secondary paths ``S``
    (NE, NA, NC) [m/N] with estimate ``S_hat`` (see the module docstring)."""
    return algorithm.step_size * _path_gain(algorithm, S, S_hat, algorithm.length)


def step_size_for(name: str, step_size_normalized: float, model, error_sensor=None,
                  actuator=None, frequencies_hz=(400.0,), fs: float = 15000.0,
                  length: int = 2) -> float:
    """The ``step_size`` of algorithm ``name`` whose loop gain per sample is
    ``step_size_normalized`` in (0, 2) (the mapping of the module docstring: FxLMS as is,
    NLMS over the model's |S| at ``frequencies_hz`` [Hz], LMS over |S| length / 2)."""
    cls = algorithm_class(name)
    mu = validation.interval(step_size_normalized, "step_size_normalized",
                             *NORMALIZED_STEP_RANGE, "()")
    if cls.filtered_x:
        return mu
    sensors = (model.linear_outputs[:1] if error_sensor is None else
               validation.positions(model, error_sensor, "error_sensor", linear=True))
    acts = validation.actuators(model, actuator, "actuator")
    freqs = [validation.positive(f, "frequencies_hz", "Hz") for f in np.atleast_1d(frequencies_hz)]
    S = np.array([[secondary_path(model, a, s, freqs, fs) for a in acts] for s in sensors])
    gain = _path_gain(cls, S, None, validation.integer(length, "length", minimum=1))
    if not gain > 0:
        raise ActivemountError(f"step_size_normalized: the actuator cannot move the error "
                               f"sensor at {', '.join(f'{f:g}' for f in freqs)} Hz (|S| = 0); "
                               f"give `step_size`")
    return mu / gain


@dataclass(frozen=True)
class Diagnosis:
    """Why an adaptive run diverged or left the error sensor worse, measured.

    Attributes
    ----------
    cause : str or None
        ``secondary_path_phase``, ``force_limit``, ``noise``, ``step_size``; None when the run
        converged and the error sensor improved.
    argument : str or None
        The API argument to change (``algorithm``, ``secondary_path_phase_deg``,
        ``error_sensor``, ``snr_db``, ``step_size``).
    explanation : str
        One sentence with the measured numbers (arguments in backticks).
    loop_phase_deg : float
        The largest |phase| of S^^H S over the components [deg] (the update converges only
        below 90 deg); for plain NLMS the path's distance from 180 deg.
    secondary_path : dict
        ``{sensor: {actuator: {"freq_hz", "magnitude_m_per_n", "phase_deg"}}}``, the model's
        paths (with the hold) at the reference components.
    force_needed_n : float
        The largest actuator force [N] that cancels the reference components at the error
        sensor(s) (least squares on the uncontrolled sensor signal).
    normalized_step : float
        The loop gain per sample of the step size (:func:`normalized_step`).
    noise_rms_m : float or None
        The measurement noise RMS [m] (largest over sensors).
    """

    cause: str | None
    argument: str | None
    explanation: str
    loop_phase_deg: float
    secondary_path: dict
    force_needed_n: float
    normalized_step: float
    noise_rms_m: float | None = None

    def to_dict(self) -> dict:
        return {"cause": self.cause, "argument": self.argument,
                "explanation": self.explanation, "loop_phase_deg": self.loop_phase_deg,
                "secondary_path": self.secondary_path,
                "force_needed_n": json_float(self.force_needed_n),
                "normalized_step": self.normalized_step,
                "noise_rms_um": None if self.noise_rms_m is None else self.noise_rms_m * 1e6}


#: a run is worse when the error sensor's RMS rose by more than this [dB]
WORSE_TOL_DB = 0.1


@dataclass
class AdaptiveResult:
    """Closed-loop run against the same excitation without control.

    Attributes
    ----------
    algorithm : AdaptiveAlgorithm
        The algorithm run, with its reference components resolved.
    sensors, actuators : tuple of str
        Error sensors and driven actuators.
    timepts : ndarray (NT,) [s]
    y_before, y_after : ndarray (NT, NOUT) [m]
        Positions without control and with the controller switched on at ``switch_on``.
    error : ndarray (NT,) [m]
        Measured error signal (sensor + noise) of the controlled run; with several sensors,
        their RMS across sensors, sqrt(mean_s e_s^2) (``errors`` holds each).
    force : ndarray (NT,) [N]
        Force of the first actuator (``forces`` holds each, (NT, NA)).
    weights : ndarray (NA, NCOMP, LENGTH)
        Final filter weights.
    diverged_at : float or None
        Time [s] at which the divergence guard stopped the run (outputs after it are not
        computed and are left out of every metric), else None.
    """

    topology: str
    signal: str
    algorithm: AdaptiveAlgorithm
    sensors: tuple
    actuators: tuple
    fs: float
    timepts: np.ndarray
    outputs: tuple
    y_before: np.ndarray
    y_after: np.ndarray
    error: np.ndarray
    error_before: np.ndarray
    force: np.ndarray
    weights: np.ndarray
    switch_on: float
    window: tuple
    n_done: int
    snr_db: float | None = None
    secondary_path_estimate: np.ndarray = field(default=None, repr=False)
    errors: np.ndarray = field(default=None, repr=False)
    forces: np.ndarray = field(default=None, repr=False)
    #: whether each output is quadratic in the DOFs (no band RMS: its power is at 0 and 2f);
    #: set by :func:`run_adaptive`
    quadratic: tuple | None = field(default=None, repr=False)
    #: what :meth:`diagnosis` measures with, computed on first use (:class:`Diagnostics`;
    #: set by :func:`run_adaptive`): see :attr:`secondary_path`, :attr:`sensor_components`
    diagnostics: Diagnostics | None = field(default=None, repr=False, compare=False)
    #: the measurement noise RMS per sensor [m] (None without noise)
    noise_rms: np.ndarray | None = field(default=None, repr=False)
    #: the excitation W(t) [N], its formula and the carrier phase name
    excitation_force: np.ndarray | None = field(default=None, repr=False)
    excitation: str = ""
    phase: str | None = None
    #: the input hold of the closed loop (a controller drives a DAC)
    hold: str = "zoh"

    @property
    def secondary_path(self) -> np.ndarray | None:
        """The model's secondary paths (NE, NA, NC) [m/N] at the reference components, with
        the hold (None when the run was not made by :func:`run_adaptive`)."""
        return None if self.diagnostics is None else self.diagnostics.secondary_path

    @property
    def sensor_components(self) -> np.ndarray | None:
        """The tonal components (NE, NC) [m] of the uncontrolled sensor signals at the
        reference components, over the last second before the window's end."""
        return None if self.diagnostics is None else self.diagnostics.sensor_components

    @property
    def diverged_at(self) -> float | None:
        return None if self.n_done == self.timepts.size else float(self.timepts[self.n_done])

    def _slice(self, t0, t1):
        i0 = int(math.ceil(t0 * self.fs - 1e-9))
        i1 = int(math.ceil(t1 * self.fs - 1e-9))
        return slice(i0, i1)

    def rms(self, t0=None, t1=None):
        """RMS [m] before and after control over [t0, t1) (default: the window)."""
        t0, t1 = (self.window if t0 is None else (t0, t1))
        if self.diverged_at is not None:
            raise ActivemountError(f"the controller diverged at {self.diverged_at:.4g} s; "
                                   f"lower the step size")
        sl = self._slice(t0, t1)
        return (np.sqrt(np.mean(self.y_before[sl] ** 2, axis=0)),
                np.sqrt(np.mean(self.y_after[sl] ** 2, axis=0)))

    def band_rms(self, band=(350.0, 450.0), seconds: float = 1.0):
        """FFT-based RMS [m] in ``band`` [Hz] of the last ``seconds`` before the window end,
        before and after control (Hann window, Parseval-scaled; cf. Table 7)."""
        t1 = self.window[1]
        sl = self._slice(max(t1 - seconds, 0.0), t1)
        n = sl.stop - sl.start
        win = np.hanning(n)
        scale = 1.0 / np.sqrt(np.mean(win**2))
        freqs = np.fft.rfftfreq(n, 1 / self.fs)
        sel = (freqs >= band[0]) & (freqs <= band[1])

        def one(y):
            spec = np.fft.rfft(y[sl] * win[:, None] * scale, axis=0)
            p = np.abs(spec) ** 2 / n**2
            p[1:] *= 2  # one-sided
            return np.sqrt(p[sel].sum(axis=0))

        return one(self.y_before), one(self.y_after)

    def envelope(self, period: float = 0.05):
        """Moving RMS of the error signal over ``period`` [s] (default 50 ms, one AM/FM
        modulation period): (times [s], before [m], after [m])."""
        n = max(1, int(round(period * self.fs)))
        n_ok = self.n_done

        def mov(x):
            # direct sums: a running cumsum loses the small tail after deep cancellation
            return np.sqrt(np.convolve(x[:n_ok] ** 2, np.ones(n) / n, mode="valid"))

        return self.timepts[n - 1:n_ok], mov(self.error_before), mov(self.error)

    def convergence(self) -> dict:
        """Convergence of the error sensor's moving RMS (see :meth:`envelope`).

        ``final_attenuation_db``: 20 log10(before / after) averaged over the last 50 ms,
        capped at 300 dB (perfect cancellation is round-off); ``time_to_90pct_s``: time
        after switch-on until the moving RMS first falls 90 % of the way (linear amplitude)
        from its uncontrolled to its final value.
        """
        t, b, a = self.envelope()
        if self.diverged_at is not None or t.size == 0:
            return {"final_attenuation_db": None, "time_to_90pct_s": None,
                    "diverged_at_s": self.diverged_at}
        tail = max(1, int(0.05 * self.fs))
        before, final = float(np.mean(b[-tail:])), float(np.mean(a[-tail:]))
        att = min(300.0, 20 * math.log10(max(before, 1e-300) / max(final, 1e-300)))
        t90 = None
        if final < before:
            level = final + 0.1 * (before - final)
            hit = np.nonzero((t >= self.switch_on) & (a <= level))[0]
            t90 = float(t[hit[0]] - self.switch_on) if hit.size else None
        return {"final_attenuation_db": att, "time_to_90pct_s": t90, "diverged_at_s": None}

    # --- diagnosis ------------------------------------------------------------------------
    def sensor_rms(self):
        """RMS [m] of the error sensor(s) (their RMS across sensors) before and after control
        over the window (the true positions, without the measurement noise)."""
        b, a = self.rms()
        idx = [self.outputs.index(s) for s in self.sensors]
        return float(np.sqrt(np.mean(b[idx] ** 2))), float(np.sqrt(np.mean(a[idx] ** 2)))

    @property
    def worse(self) -> bool:
        """Whether control left the error sensor(s) worse than without it (or diverged): by
        more than :data:`WORSE_TOL_DB` (0.1 dB), so an unchanged run is not flagged."""
        if self.diverged_at is not None:
            return True
        b, a = self.sensor_rms()
        return a > b * 10 ** (WORSE_TOL_DB / 20)

    def diagnosis(self) -> Diagnosis:
        """The measured cause when the run diverged or left the error sensor worse
        (:class:`Diagnosis`; ``cause`` None otherwise)."""
        s = self.algorithm
        freqs = np.asarray(s.frequencies_hz, float)
        S = self.secondary_path
        S_hat = self.secondary_path_estimate
        paths = {sen: {act: {"freq_hz": freqs.tolist(),
                             "magnitude_m_per_n": np.abs(S[i, j]).tolist(),
                             "phase_deg": np.degrees(np.angle(S[i, j])).tolist()}
                       for j, act in enumerate(self.actuators)}
                 for i, sen in enumerate(self.sensors)}
        worst, at = 0.0, 0
        for c in range(freqs.size):  # the update converges iff Re(eig(S^^H S)) > 0
            lam = np.linalg.eigvals(S_hat[:, :, c].conj().T @ S[:, :, c])
            lam = lam[np.abs(lam) > 1e-12 * max(np.abs(lam).max(), 1e-300)]
            ang = float(np.degrees(np.abs(np.angle(lam))).max()) if lam.size else 0.0
            if ang > worst:
                worst, at = ang, c
        D = self.sensor_components  # (NE, NC)
        F = np.array([-np.linalg.pinv(S[:, :, c]) @ D[:, c] for c in range(freqs.size)])
        need = float(np.abs(F).sum(axis=0).max()) if F.size else 0.0
        mu_n = normalized_step(s, S, S_hat)
        noise = None if self.noise_rms is None else float(np.max(self.noise_rms))
        common = dict(loop_phase_deg=worst, secondary_path=paths, force_needed_n=need,
                      normalized_step=mu_n, noise_rms_m=noise)
        if not self.worse:
            return Diagnosis(None, None, "", **common)
        f_at = f"{freqs[at]:g} Hz"
        if worst > 90.0:
            if not s.filtered_x:
                i, j = np.unravel_index(int(np.argmax(np.abs(np.angle(-S[:, :, at])))),
                                        S.shape[:2])
                ph = float(np.degrees(np.angle(S[i, j, at])))
                text = (f"the secondary path {self.actuators[j]} -> {self.sensors[i]} has phase "
                        f"{ph:.1f} deg at {f_at}, {worst:.0f} deg from the 180 deg that "
                        f"{s.name} assumes (it converges only within +-90 deg of 180 deg); "
                        f"use `algorithm` fxlms, which filters the reference through the path")
                return Diagnosis("secondary_path_phase", "algorithm", text, **common)
            text = (f"the secondary-path estimate is {worst:.0f} deg off the model's path at "
                    f"{f_at}, beyond +-90 deg; correct it (`secondary_path_phase_deg`, or the "
                    f"measured or identified path) to within +-90 deg")
            return Diagnosis("secondary_path_phase", "secondary_path_phase_deg", text, **common)
        if need > s.max_force:
            text = (f"cancelling at {','.join(self.sensors)} needs {need:.4g} N, above the "
                    f"divergence guard {s.max_force:g} N; lower the excitation `force` or "
                    f"choose another `error_sensor`")
            return Diagnosis("force_limit", "error_sensor", text, **common)
        if noise is not None:
            below = (self.diverged_at is None and self.sensor_rms()[1] < noise)
            if below or (self.diverged_at is not None and self.snr_db is not None
                         and self.snr_db <= 0):
                text = (f"the measurement noise (SNR {self.snr_db:g} dB, RMS {noise * 1e6:.4g} "
                        f"um) buries the residual: the filter adapts to the noise; raise "
                        f"`snr_db`, lower `step_size` or set `leakage` < 1")
                return Diagnosis("noise", "snr_db", text, **common)
        text = (f"the secondary path is within +-90 deg ({worst:.0f} deg at {f_at}) and "
                f"cancelling needs {need:.4g} N, so the step size {s.step_size:g} (loop gain "
                f"{mu_n:.3g} per sample) is too large for this plant; lower `step_size` (e.g. "
                f"{s.step_size / 10:g})")
        return Diagnosis("step_size", "step_size", text, **common)

    def divergence_message(self) -> str:
        """The one-line error of a run the divergence guard stopped, naming its cause."""
        d = self.diagnosis()
        return (f"{d.argument}: the {self.algorithm.name} controller diverged at "
                f"{self.diverged_at:.4g} s (|force| > {self.algorithm.max_force:g} N): "
                f"{d.explanation}")

    def worse_message(self) -> str:
        """The warning of a run that left the error sensor worse, naming its cause."""
        from ..units import format_change

        d = self.diagnosis()
        b, a = self.sensor_rms()
        return (f"{d.argument}: control made the error sensor {','.join(self.sensors)} worse "
                f"({b * 1e6:.4g} -> {a * 1e6:.4g} um, {format_change(b, a, 2)}): "
                f"{d.explanation}")

    # --- views ----------------------------------------------------------------------------
    @property
    def change_pct(self) -> np.ndarray:
        """RMS change per position over the window, (after - before) / before x 100."""
        return change_pct(*self.rms())

    def _quadratic(self) -> tuple:
        """``quadratic``; None (unknown) treats every output as a displacement."""
        return self.quadratic if self.quadratic is not None else (False,) * len(self.outputs)

    def to_dict(self, band=(350.0, 450.0)) -> dict:
        """The JSON document of ``activemount nlms``: settings, per position the RMS over the
        window and the band RMS over ``band`` [Hz] (last 1 s; displacements only) before and
        after [µm] with % changes, and the convergence of the error sensor."""
        b, a = self.rms()
        bb, ba = self.band_rms(band)
        quad = self._quadratic()
        pos = {}
        for j, n in enumerate(self.outputs):
            pos[n] = {"rms_before_um": float(b[j]) * 1e6, "rms_after_um": float(a[j]) * 1e6,
                      "change_pct": json_float(change_pct(b[j], a[j])),
                      "change_db": json_float(change_db(b[j], a[j]))}
            if not quad[j]:
                pos[n].update({"band_rms_before_um": float(bb[j]) * 1e6,
                               "band_rms_after_um": float(ba[j]) * 1e6,
                               "band_change_pct": json_float(change_pct(bb[j], ba[j])),
                               "band_change_db": json_float(change_db(bb[j], ba[j]))})
        s = self.algorithm
        extra = s.parameters()  # the secondary-path estimate's mistuning, for FxLMS
        one = (lambda v: v[0] if len(v) == 1 else list(v))  # noqa: E731
        diag = self.diagnosis() if self.diagnostics is not None else None
        return {"topology": self.topology, "signal": self.signal, "algorithm": s.name,
                "error_sensor": one(self.sensors), "actuator": one(self.actuators),
                "settings": {"step_size": s.step_size, "length": s.length,
                             "leakage": s.leakage, "offset": s.offset,
                             "reference_hz": list(s.frequencies_hz),
                             "secondary_path_gain": extra.get("secondary_path_gain", 1.0),
                             "secondary_path_phase_deg": extra.get("secondary_path_phase_deg",
                                                                   0.0),
                             "snr_db": self.snr_db, "fs_hz": self.fs,
                             "switch_on_s": self.switch_on, "window_s": list(self.window),
                             "band_hz": list(band),
                             "step_size_normalized": None if diag is None else
                             diag.normalized_step,
                             "phase": self.phase, "hold": self.hold},
                "excitation": self.excitation, "hold_note": self.hold_note,
                "positions": pos, "convergence": self.convergence(), "worse": self.worse,
                "diagnosis": None if diag is None else diag.to_dict()}

    @property
    def hold_note(self) -> str:
        """What the controller's input hold does to the first reference component."""
        from ..timedomain.simulate import hold_note

        return hold_note(self.hold, self.algorithm.frequencies_hz[0], self.fs)

    def to_xarray(self):
        """An ``xarray.Dataset`` over dim ``time``: ``y_before``, ``y_after`` [m] (x
        ``output``), the error signal with and without control [m] (x ``sensor``), the
        actuator forces [N] (x ``actuator``) and the final filter ``weights`` (``actuator`` x
        ``component`` x ``tap``)."""
        xr = xarray()
        s = self.algorithm
        t = ("time",)
        errors = self.errors if self.errors is not None else self.error[:, None]
        forces = self.forces if self.forces is not None else self.force[:, None]
        extra = {}
        if self.excitation_force is not None:
            extra["excitation"] = (t, self.excitation_force,
                                   {"units": "N", "long_name": self.excitation or "excitation"})
        return xr.Dataset(
            {"y_before": (t + ("output",), self.y_before, {"units": "m"}),
             "y_after": (t + ("output",), self.y_after, {"units": "m"}),
             "error": (t + ("sensor",), errors, {"units": "m",
                                                 "long_name": "measured error, controlled"}),
             "force": (t + ("actuator",), forces, {"units": "N"}),
             "weights": (("actuator", "component", "tap"), self.weights), **extra},
            coords={"time": ("time", self.timepts, {"units": "s"}),
                    "output": ("output", strings(self.outputs)),
                    "sensor": ("sensor", strings(self.sensors)),
                    "actuator": ("actuator", strings(self.actuators)),
                    "component": ("component", np.asarray(s.frequencies_hz, float),
                                  {"units": "Hz"})},
            attrs={"topology": self.topology, "signal": self.signal,
                   "algorithm": s.name, "step_size": s.step_size, "fs_hz": self.fs,
                   "switch_on_s": self.switch_on, "window_s": list(self.window),
                   "samples_done": self.n_done, "hold": self.hold,
                   "phase": self.phase or "", "excitation": self.excitation})

    def plot(self, ax=None, kind: str = "convergence", **kw):
        """``kind="convergence"``: error signal and its moving RMS
        (:func:`activemount.plotting.time.error_convergence_plot`); ``"spectra"``: amplitude
        spectra per position with the topology's labels
        (:func:`activemount.plotting.time.spectra_plot`)."""
        if validation.choice(kind, "kind", ("convergence", "spectra")) == "convergence":
            return error_convergence_plot(self, ax=ax, **kw)
        kw.setdefault("labels", output_labels(self.topology))
        return spectra_plot(self, ax=ax, **kw)


#: The file types of :func:`write_timeseries` (``activemount nlms --out``).
TIMESERIES_SUFFIXES = (".nc", ".csv", ".npz")


def write_timeseries(result: AdaptiveResult, out) -> Path:
    """Write the time series of an adaptive run atomically (:mod:`activemount.atomic`).

    ``.nc``: :meth:`AdaptiveResult.to_xarray` (netCDF); ``.csv`` / ``.npz``: columns
    ``time_s``, ``W_N`` (the excitation), ``error_<sensor>_m`` (measured, with the noise),
    ``force_<actuator>_N``, ``<position>_before_m`` and ``<position>_after_m``.  A run with
    non-finite values (a diverged one) is refused and nothing is written.
    """
    from ..atomic import atomic_path, write_columns

    path = Path(out)
    if path.suffix.lower() not in TIMESERIES_SUFFIXES:
        raise ActivemountError(f"out: {path.name!r} must end in "
                               f"{' or '.join(TIMESERIES_SUFFIXES)}")
    if result.diverged_at is not None:
        raise ActivemountError(f"out: the run diverged at {result.diverged_at:.4g} s, so its "
                               f"time series is not finite; nothing written")
    errors = result.errors if result.errors is not None else result.error[:, None]
    forces = result.forces if result.forces is not None else result.force[:, None]
    cols = {"time_s": result.timepts}
    if result.excitation_force is not None:
        cols["W_N"] = result.excitation_force
    cols.update({f"error_{s}_m": errors[:, i] for i, s in enumerate(result.sensors)})
    cols.update({f"force_{a}_N": forces[:, i] for i, a in enumerate(result.actuators)})
    for j, n in enumerate(result.outputs):
        cols[f"{n}_before_m"] = result.y_before[:, j]
        cols[f"{n}_after_m"] = result.y_after[:, j]
    for name, v in cols.items():
        if not np.all(np.isfinite(v)):
            raise ActivemountError(f"out: {name} has non-finite values; nothing written")
    if path.suffix.lower() != ".nc":
        return write_columns(path, cols)
    ds = result.to_xarray()
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="scipy")
    return path


def reference_signals(freqs, t) -> np.ndarray:
    """sin(2 pi f_c t) per component (Eq. 42-44), shape (NT, NCOMP); computed in place in one
    array (the same bits as ``np.sin(2 * np.pi * np.outer(t, freqs))``, 30 % faster)."""
    x = np.outer(t, freqs)
    np.multiply(x, 2 * np.pi, out=x)
    return np.sin(x, out=x)


def run_adaptive(model, signal, algorithm: AdaptiveAlgorithm, *, error_sensor=None,
                 actuator=None, duration: float = 4.05, fs: float = 15000.0,
                 window=(4.0, 4.05), switch_on: float = 0.0, snr_db: float | None = None,
                 seed: int = 0, carrier_hz: float | None = None,
                 signal_name: str = "") -> AdaptiveResult:
    """Simulate the excitation ``signal`` without and with adaptive control.

    Parameters
    ----------
    model : Model
    signal : callable
        Excitation W(t) [N] (see :mod:`activemount.signals`), on the topology's first input.
    algorithm : AdaptiveAlgorithm
        E.g. ``NLMS()``, ``FxLMS(step_size=1e-3)``, ``MultiNLMS(frequencies_hz=(380, 400,
        420))``.
    error_sensor : str, sequence of str or None
        Named position(s) measured as the error; default the topology's first linear one.
        Several sensors and/or actuators need an algorithm with ``filtered_x`` (FxLMS).
    actuator : str, sequence of str or None
        Actuator(s) driven; default the topology's first.
    duration, fs : float
        Simulated time [s] and sampling frequency [Hz].
    window : (float, float)
        Steady-state RMS window [s].
    switch_on : float
        Controller start [s] (0: from the first sample, as the paper).
    snr_db : float or None
        Measurement noise on the error sensor: white, seeded (``seed``), with power =
        (uncontrolled sensor power) / 10^(snr/10).
    carrier_hz : float or None
        Reference frequency of an algorithm without ``frequencies_hz``; default the
        signal's (carrier) frequency.
    signal_name : str
        Label of the excitation in the result.
    """
    sensors, acts, freqs, fs, (t0, t1) = check_run(model, signal, algorithm, error_sensor,
                                                   actuator, duration, fs, window, switch_on,
                                                   carrier_hz)
    duration = float(duration)
    k = model.kernels
    nt = check_steps(duration, fs)
    disc = discretize(state_space(model, "linear"), fs, "zoh")
    if disc.blocks is None:
        raise ActivemountError(f"{model.topology}: the discretised plant is ill-conditioned "
                               f"for modal stepping")
    Ab, Gb, Vb, _ = disc.blocks
    t = np.arange(nt) / fs
    exc = model.inputs[0]
    u0 = np.zeros((nt, k.NINPUT))
    w_exc = np.asarray(signal(t), dtype=float)
    u0[:, k.INPUT_NAMES.index(exc)] = w_exc
    ka = algorithm.kernel_arguments(model, sensors, acts, freqs, t, fs)
    ne, na = len(sensors), len(acts)
    errs = np.array([k.OUTPUT_NAMES.index(x) for x in sensors], dtype=np.int64)
    act_idx = np.array([k.INPUT_NAMES.index(x) for x in acts], dtype=np.int64)
    c = model.coefficients

    def run(k_on, noise):
        y = np.empty((nt, k.NOUTPUT))
        f = np.zeros((nt, na))
        e = np.zeros((nt, ne))
        w = np.zeros((na, ka.refs.shape[1], ka.length))
        st = np.empty(2 * k.NDOF)
        done = k.adaptive_blocks_zoh(Ab, Gb, Vb, c, u0.copy(), act_idx, errs, ka.refs, ka.xf,
                                     ka.length, ka.step_size, ka.offset, ka.leakage,
                                     ka.normalized, k_on, noise, ka.max_force, y, f, e, w,
                                     np.zeros(2 * k.NDOF), st)
        return y, f, e, w, done

    noise = np.zeros((nt, ne))
    y_b, _, e_b, _, _ = run(nt, noise)
    check_uncontrolled(y_b, e_b, sensors)
    noise_rms = None
    if snr_db is not None:
        snr_db = check_snr(snr_db)
        rng = np.random.default_rng(seed)
        p_sig = np.mean(y_b[:, errs] ** 2, axis=0)
        noise_rms = noise_rms_at(p_sig, snr_db)
        noise = rng.standard_normal((nt, ne)) * noise_rms[None, :]
        e_b = y_b[:, errs] + noise
    k_on = int(math.ceil(switch_on * fs - 1e-9))
    y_a, f, e, w, done = run(k_on, noise)
    if done < nt:
        y_a[done:] = np.nan  # never reported: every metric refuses a diverged run
    combined = (lambda x: x[:, 0]) if ne == 1 else (  # noqa: E731
        lambda x: np.sqrt(np.mean(x**2, axis=1)))
    return AdaptiveResult(
        topology=model.topology, signal=signal_name, algorithm=replace(algorithm,
                                                                       frequencies_hz=freqs),
        sensors=sensors, actuators=acts, fs=fs, timepts=t, outputs=k.OUTPUT_NAMES,
        y_before=y_b, y_after=y_a, error=combined(e), error_before=combined(e_b),
        force=f[:, 0], weights=w, switch_on=float(switch_on), window=(float(t0), float(t1)),
        n_done=int(done), snr_db=snr_db, secondary_path_estimate=ka.secondary_path_estimate,
        errors=e, forces=f, quadratic=k.OUTPUT_IS_QUADRATIC,
        **diagnostic_fields(model, signal, sensors, acts, freqs, fs, y_b[:, errs], t1,
                            noise_rms, w_exc))


class Diagnostics:
    """What :meth:`AdaptiveResult.diagnosis` measures with, each computed on first use (a
    run that is never diagnosed does not pay for them): the model's secondary paths
    ``secondary_path`` (NE, NA, NC) [m/N] with the hold at ``fs``, and the tones
    ``sensor_components`` (NE, NC) [m] of the uncontrolled sensor signals ``y_sensors``
    (NT, NE) at the reference components ``freqs`` over the last second before ``t_end``."""

    def __init__(self, model, sensors, acts, freqs, fs, y_sensors, t_end):
        self._args = (model, tuple(sensors), tuple(acts), tuple(freqs), float(fs))
        self._y, self._t_end = y_sensors, float(t_end)

    @cached_property
    def secondary_path(self) -> np.ndarray:
        model, sensors, acts, freqs, fs = self._args
        return np.array([[secondary_path(model, a, s, freqs, fs) for a in acts]
                         for s in sensors])

    @cached_property
    def sensor_components(self) -> np.ndarray:
        freqs, fs = self._args[3], self._args[4]
        return _tones(self._y, np.arange(self._y.shape[0]) / fs, freqs, self._t_end)


def diagnostic_fields(model, signal, sensors, acts, freqs, fs, y_sensors, t_end, noise_rms,
                      excitation_force) -> dict:
    """What :meth:`AdaptiveResult.diagnosis` measures with, as keyword arguments of
    :class:`AdaptiveResult`: the secondary paths and the tones of the uncontrolled sensor
    signals ``y_sensors`` (NT, NE), both computed when first asked (:class:`Diagnostics`),
    the noise RMS per sensor (None without noise), the excitation and its formula and
    phase."""
    return {"diagnostics": Diagnostics(model, sensors, acts, freqs, fs, y_sensors, t_end),
            "noise_rms": None if noise_rms is None else np.atleast_1d(noise_rms),
            "excitation_force": np.ascontiguousarray(excitation_force, dtype=float),
            "excitation": getattr(signal, "formula", ""), "phase": sg.phase_name(signal)}


def _tones(y: np.ndarray, t: np.ndarray, freqs, t_end: float, seconds: float = 1.0):
    """Complex amplitudes (NE, NC) of the tones ``freqs`` in ``y`` (NT, NE) over the last
    ``seconds`` before ``t_end`` (least squares on cos/sin: y ~ Re(sum_c D_c e^{i w_c t}))."""
    sel = (t >= t_end - seconds - 1e-12) & (t < t_end)
    ts, ys = t[sel], y[sel]
    w = 2 * np.pi * np.asarray(freqs, float)
    X = np.concatenate([np.cos(np.outer(ts, w)), -np.sin(np.outer(ts, w))], axis=1)
    coef, *_ = np.linalg.lstsq(X, ys, rcond=None)
    nc = w.size
    return (coef[:nc] + 1j * coef[nc:]).T


def check_run(model, signal, algorithm, error_sensor, actuator, duration, fs, window,
              switch_on, carrier_hz) -> tuple:
    """Validate the arguments of one closed-loop run (see :func:`run_adaptive`).

    Returns ``(sensors, actuators, reference frequencies, fs, (t0, t1))``.
    """
    if not isinstance(algorithm, AdaptiveAlgorithm):
        raise ActivemountError(f"algorithm: expected an adaptive algorithm such as NLMS(), got "
                               f"{algorithm!r}; ALGORITHMS lists them by name")
    sensors = (model.linear_outputs[:1] if error_sensor is None else
               validation.positions(model, error_sensor, "error_sensor", linear=True))
    acts = validation.actuators(model, actuator, "actuator")
    algorithm.check_channels(sensors, acts)
    if algorithm.frequencies_hz is None:
        carrier_hz = validation.positive(_carrier_hz(signal) if carrier_hz is None
                                         else carrier_hz, "carrier_hz", "Hz")
    freqs = algorithm.reference_frequencies(carrier_hz)
    fs = validation.sampling_rate(fs, max(getattr(signal, "max_freq_hz", 0.0), max(freqs)),
                                  what="frequency")
    duration = validation.positive(duration, "duration", "s")
    t0, t1 = validation.window(*window, duration, tol=0.5 / fs, fs=fs)
    validation.start_time(switch_on, duration)
    return sensors, acts, freqs, fs, (float(t0), float(t1))


def check_uncontrolled(y_before: np.ndarray, e_before: np.ndarray, sensors) -> None:
    """The uncontrolled run must be finite and move the error sensor(s): else there is
    nothing to control (a zero excitation) or nothing to trust (an overflow)."""
    validation.finite_result(y_before, what="the uncontrolled run", fix="use a smaller `force`")
    if not np.any(e_before):
        raise ActivemountError(f"signal: the excitation leaves {', '.join(sensors)} at rest, "
                               f"so there is nothing to control; give a non-zero `force` or "
                               f"signal")


def check_snr(snr_db) -> float:
    """A measurement-noise SNR [dB]: finite and >= :data:`MIN_SNR_DB`."""
    snr_db = validation.finite(snr_db, "snr_db", "dB")
    if snr_db < MIN_SNR_DB:
        raise validation.fail("snr_db", f"must be >= {MIN_SNR_DB:g} dB (noise at most 10^5 "
                                        f"times the signal RMS), got {snr_db:g}")
    return snr_db


def noise_rms_at(p_sig, snr_db: float):
    """Noise RMS for signal power ``p_sig`` at ``snr_db``: ``sqrt(p_sig / 10^(snr/10))``.

    Above :data:`MAX_SNR_DB` (3000 dB) the noise is ~1e-150 of the signal, far below float64
    resolution (~320 dB) already: the same result as any higher SNR, and 10^(snr/10) stays
    finite (1e308 dB was an OverflowError).
    """
    return np.sqrt(p_sig / 10 ** (min(snr_db, MAX_SNR_DB) / 10))


def _carrier_hz(signal) -> float:
    """The tonal frequency of a sine, AM or FM excitation [Hz]."""
    if isinstance(signal, sg.Sine):
        return signal.freq_hz
    if isinstance(signal, sg.AM | sg.FM):
        return signal.carrier_hz
    raise ActivemountError("carrier_hz: the excitation has no carrier frequency; give "
                           "`carrier_hz` or the algorithm's `frequencies_hz`")


def nlms_identify(x, d, length: int, step_size: float = 0.5, offset: float = 1e-8,
                  leakage: float = 1.0, normalized: bool = True):
    """Identify an FIR from input x and desired d with (N)LMS (Eq. 38/39).

    Returns (weights, y, e); raises ActivemountError when the filter diverges.
    """
    from .._kernels.filters import nlms_filter

    x = np.ascontiguousarray(x, dtype=float)
    d = np.ascontiguousarray(d, dtype=float)
    if x.shape != d.shape or x.ndim != 1:
        raise ActivemountError("x: `x` and `d` must be 1-D arrays of the same length")
    step_size = validation.positive(step_size, "step_size")
    w = np.zeros(validation.integer(length, "length", minimum=1, maximum=MAX_LENGTH))
    y = np.empty_like(x)
    e = np.empty_like(x)
    n = nlms_filter(x, d, int(length), float(step_size), float(offset), float(leakage),
                    bool(normalized), w, y, e)
    if n < x.size:
        raise ActivemountError(f"the adaptive filter diverged at sample {n}; lower the step "
                               f"size (NLMS is stable for 0 < mu < 2)")
    return w, y, e
