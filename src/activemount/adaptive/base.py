"""What every adaptive algorithm is: :class:`AdaptiveAlgorithm`, its kernel arguments, the
registry :data:`ALGORITHMS` and the construction rules.

An algorithm is a frozen dataclass of its parameters (names as MATLAB's dsp.LMSFilter /
dsp.FilteredXLMSFilter: ``step_size`` (mu), ``leakage`` (LeakageFactor, 1 = no leakage),
``length`` (taps per reference component), ``offset`` (the regularisation delta of Eq. 39))
that produces the algorithm-dependent arguments of the generated fused kernel
``adaptive_blocks_zoh`` (:meth:`AdaptiveAlgorithm.kernel_arguments`).  A subclass with a
``name`` registers itself in :data:`ALGORITHMS` (name -> class; the families live in
:mod:`.lms`, :mod:`.nlms`, :mod:`.fxlms`); :func:`algorithm_class` looks one up by name (or
takes the class), :func:`build_algorithm` builds one by the rules of ``activemount nlms``.

The normalised step (:func:`step_size_for`; ``activemount nlms --mu-normalized``, in (0, 2)
as MATLAB's dsp.LMSFilter) is the loop gain per sample of the error at the reference
frequency, and maps to each algorithm's ``step_size`` as (:meth:`AdaptiveAlgorithm.path_gain`)

- FxLMS / multi-FxLMS: ``step_size`` itself (normalised by the filtered-reference power
  already; the loop gain is ``step_size |S| / |S^|``);
- NLMS / multi-NLMS: ``mu_n / |S|`` [N/m], |S| the model's secondary-path magnitude [m/N]
  at the reference frequency (the largest over the components), with the hold's sinc;
- LMS: ``mu_n / (|S| length / 2)``, ``length / 2`` being the mean power of ``length`` taps
  of a unit tone.

The bound 2 holds for a static path (system identification); the plant's dynamics make the
closed loop stable only for much smaller values (about 0.03 with the paper's model at P1 and
400 Hz, 0.008 at P4 with FxLMS, measured), so start near 0.003.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, fields, replace
from typing import ClassVar

import numpy as np

from .. import validation
from ..errors import ActivemountError
from ..timedomain.settings import RunSettings
from ..timedomain.signals import Sine
from .secondary import OnlinePath, model_paths

#: Divergence guard of every algorithm [N]: the run stops when an actuator force exceeds it.
MAX_FORCE_N = 1e4
#: most taps per reference component (the weights and the per-step work grow with it)
MAX_LENGTH = 4096
#: The range of a normalised step size (MATLAB dsp.LMSFilter's for the normalised LMS).
NORMALIZED_STEP_RANGE = (0.0, 2.0)

#: The refusal of a noise excitation (it has no tone to take as the reference).
NOISE_HAS_NO_TONE = ("signal: noise has no tonal reference for the NLMS filters; use sine, "
                     "am, fm or a file (and `frequencies_hz`)")

#: Algorithm name -> class (the choices of ``activemount nlms --algorithm``), in the order
#: the families are defined: lms, nlms, multi-nlms, fxlms, multi-fxlms.
ALGORITHMS: dict[str, type[AdaptiveAlgorithm]] = {}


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


def reference_signals(freqs, t) -> np.ndarray:
    """sin(2 pi f_c t) per component (Eq. 42-44), computed in place in one array (the same
    bits as ``np.sin(2 * np.pi * np.outer(t, freqs))``, 30 % faster).

    Parameters
    ----------
    freqs : sequence of float
        Reference components [Hz].
    t : ndarray (NT,)
        Sample times [s].

    Returns
    -------
    ndarray (NT, NC)
    """
    x = np.outer(t, freqs)
    np.multiply(x, 2 * np.pi, out=x)
    return np.sin(x, out=x)


@dataclass(frozen=True)
class AdaptiveAlgorithm:
    """An adaptive FIR per reference component whose outputs sum into each actuator force.

    Subclasses (:class:`~.lms.LMS`, :class:`~.nlms.NLMS`, :class:`~.nlms.MultiNLMS`,
    :class:`~.fxlms.FxLMS`, :class:`~.fxlms.MultiFxLMS`) differ in the class attributes
    below and their default step size; :func:`activemount.adaptive.run.run_adaptive` runs
    any of them closed-loop with the plant.  Parameters are validated on construction;
    errors name the parameter.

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
        Reference components [Hz], > 0; None: from the excitation
        (:meth:`reference_frequencies`).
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
    #: one FIR per tone of the excitation by default (a multi-component controller), else
    #: one at the carrier
    multi_component: ClassVar[bool] = False

    step_size: float = 2e4
    length: int = 2
    leakage: float = 1.0
    offset: float = 0.0
    frequencies_hz: tuple | None = None
    max_force: float = MAX_FORCE_N

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if "name" in cls.__dict__:
            ALGORITHMS[cls.name] = cls

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "step_size", validation.positive(self.step_size, "step_size"))
        set_(self, "length", validation.integer(self.length, "length", minimum=1,
                                                maximum=MAX_LENGTH, strict=True))
        set_(self, "leakage", validation.interval(self.leakage, "leakage", 0.0, 1.0, "(]"))
        set_(self, "offset", validation.nonnegative(self.offset, "offset"))
        set_(self, "max_force", validation.positive(self.max_force, "max_force", "N"))
        if self.frequencies_hz is None:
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

    def reference_frequencies(self, signal) -> tuple:
        """The reference components [Hz]: ``frequencies_hz``, else from the excitation
        ``signal``: its tones (:attr:`~activemount.timedomain.signals.Signal.tones_hz`: a
        sine's frequency; the carrier and first sidebands fc - fm, fc, fc + fm of AM and FM)
        for a multi-component algorithm, its carrier for the others.

        Parameters
        ----------
        signal : callable
            The excitation W(t).

        Returns
        -------
        tuple of float
        """
        if self.frequencies_hz is not None:
            return self.frequencies_hz
        tones = getattr(signal, "tones_hz", None)
        if not tones:
            raise _no_tone(signal)
        freqs = tones if self.multi_component else (signal.carrier_hz,)
        return tuple(validation.positive(f, "frequencies_hz", "Hz") for f in freqs)

    def check_channels(self, sensors: tuple, actuators: tuple) -> None:
        """One sensor and one actuator unless the algorithm knows the secondary paths.

        Parameters
        ----------
        sensors, actuators : tuple of str
            The run's error sensors and actuators.
        """
        if (len(sensors) > 1 or len(actuators) > 1) and not self.filtered_x:
            able = [n for n, c in ALGORITHMS.items() if c.filtered_x]
            raise ActivemountError(f"algorithm: several sensors or actuators need the "
                                   f"secondary paths: use {' or '.join(able)}, not {self.name}")

    def reference_phasors(self, freqs: tuple) -> tuple[tuple, tuple]:
        """The frequency and phasor R of each reference column ``Re(R e^{i 2 pi f t})``
        (:func:`reference_signals`: sin per component, R = -i).

        Parameters
        ----------
        freqs : tuple of float
            Reference components [Hz].

        Returns
        -------
        (tuple of float, tuple of complex)
        """
        return tuple(freqs), (-1j,) * len(freqs)

    def secondary_path_estimate(self, model, sensors: tuple, actuators: tuple, freqs: tuple,
                                fs: float) -> np.ndarray:
        """S^ (NE, NA, NC) [m/N] the update assumes: -1 (the path is ignored, Eq. 38/39).

        Parameters
        ----------
        model : Model
        sensors, actuators : tuple of str
        freqs : tuple of float
            Reference components [Hz].
        fs : float
            Sampling frequency [Hz].

        Returns
        -------
        ndarray (NE, NA, NC) complex
        """
        return -np.ones((len(sensors), len(actuators), len(freqs)), complex)

    def filtered_reference(self, refs: np.ndarray, S_hat: np.ndarray, t: np.ndarray,
                           freqs: tuple) -> np.ndarray:
        """The references as the update sees them, (NT, NE, NA, NC): minus the references.

        Parameters
        ----------
        refs : ndarray (NT, NC)
            The reference components (:func:`reference_signals`).
        S_hat : ndarray (NE, NA, NC)
            The secondary-path estimate.
        t : ndarray (NT,)
            Sample times [s].
        freqs : tuple of float
            Reference components [Hz].

        Returns
        -------
        ndarray (NT, NE, NA, NC)
        """
        return np.broadcast_to(-refs[:, None, None, :], (t.size, *S_hat.shape))

    def kernel_arguments(self, model, sensors: tuple, actuators: tuple, freqs: tuple,
                         t: np.ndarray, fs: float) -> KernelArguments:
        """Everything of the fused kernel's call that depends on the algorithm.

        Parameters
        ----------
        model : Model
        sensors, actuators : tuple of str
        freqs : tuple of float
            Reference components [Hz].
        t : ndarray (NT,)
            Sample times [s].
        fs : float
            Sampling frequency [Hz].

        Returns
        -------
        KernelArguments
        """
        refs = reference_signals(freqs, t)
        S_hat = self.secondary_path_estimate(model, sensors, actuators, freqs, fs)
        xf = self.filtered_reference(refs, S_hat, t, freqs)
        return KernelArguments(refs, np.ascontiguousarray(xf), self.length, self.step_size,
                               self.offset, self.leakage, self.normalized, self.max_force,
                               S_hat)

    @classmethod
    def path_gain(cls, S: np.ndarray, S_hat: np.ndarray | None, length: int) -> float:
        """Loop gain per unit step size: the largest |S| over sensors, actuators and
        components (the path ignored: NLMS; LMS and FxLMS override it).

        Parameters
        ----------
        S : ndarray (NE, NA, NC)
            The secondary paths [m/N].
        S_hat : ndarray (NE, NA, NC) or None
            The estimate the update uses.
        length : int
            Taps per component.

        Returns
        -------
        float
        """
        return float(np.abs(np.asarray(S)).max())

    def normalized_step(self, S: np.ndarray, S_hat: np.ndarray | None = None) -> float:
        """The loop gain per sample of this step size (the module docstring).

        Parameters
        ----------
        S : ndarray (NE, NA, NC)
            The secondary paths [m/N].
        S_hat : ndarray (NE, NA, NC) or None
            The estimate the update uses.

        Returns
        -------
        float
        """
        return self.step_size * self.path_gain(S, S_hat, self.length)


def _no_tone(signal) -> ActivemountError:
    """The error of an excitation without known tones (a file: its strongest line as the
    example)."""
    if getattr(signal, "name", None) == "noise":
        return ActivemountError(NOISE_HAS_NO_TONE)
    values = getattr(signal, "values", None)
    if values is None:
        return ActivemountError("frequencies_hz: the excitation has no known tone; give the "
                                "algorithm's `frequencies_hz`")
    spec = np.abs(np.fft.rfft(values - np.mean(values)))
    peak = float(np.fft.rfftfreq(values.size, 1.0 / signal.fs)[int(np.argmax(spec))])
    return ActivemountError(f"frequencies_hz: the file excitation {signal.name!r} has no known "
                            f"tone; give the reference components it contains, e.g. "
                            f"`frequencies_hz` {peak:.4g}")


def algorithm_class(name) -> type[AdaptiveAlgorithm]:
    """The class registered as ``name`` in :data:`ALGORITHMS` (a registered class is returned
    as it is).

    Parameters
    ----------
    name : str or type
        ``lms``, ``nlms``, ``multi-nlms``, ``fxlms``, ``multi-fxlms`` or such a class.

    Returns
    -------
    type
    """
    if isinstance(name, type) and name in ALGORITHMS.values():
        return name
    if isinstance(name, str) and name in ALGORITHMS:
        return ALGORITHMS[name]
    raise ActivemountError(f"algorithm: {validation.snippet(name)} is not one of "
                           f"{', '.join(ALGORITHMS)}{validation.suggest(str(name), ALGORITHMS)}")


def auto_algorithm(signal) -> str:
    """The algorithm ``auto`` stands for: ``nlms`` for a sine, ``multi-nlms`` otherwise (one
    filter per tone of an AM or FM excitation, or per given reference component)."""
    return "nlms" if isinstance(signal, Sine) else "multi-nlms"


def build_algorithm(name, signal=None, *, model=None, settings: RunSettings | None = None,
                    step_size_normalized: float | None = None,
                    **params) -> AdaptiveAlgorithm:
    """An algorithm by name with the options of a run, by the rules of ``activemount nlms``.

    ``name`` ``auto`` (:func:`auto_algorithm`) picks by the excitation.  ``params`` are
    parameters of any algorithm: None means the default, and those of other algorithms are
    left out (a filtered-x option on plain NLMS) except where they would change the run:
    ``update`` preconditioned and a ``secondary_path`` need a filtered-x algorithm
    (``update`` preconditioned also needs a model or measured path).

    Parameters
    ----------
    name : str or type
        A name of :data:`ALGORITHMS`, a registered class, or ``auto``.
    signal : callable or None
        The excitation (``auto``; the reference components of ``step_size_normalized``).
    model : Model or None
        Needed with ``step_size_normalized``.
    settings : RunSettings or None
        The run's sensors, actuators and fs (``step_size_normalized``).
    step_size_normalized : float or None
        The loop gain per sample in (0, 2) instead of ``step_size`` (:func:`step_size_for`).
    **params
        Parameters of the algorithm (``step_size``, ``length``, ``secondary_path``, ...).

    Returns
    -------
    AdaptiveAlgorithm
    """
    if name == "auto":
        name = auto_algorithm(signal)
    cls = algorithm_class(name)
    taken = cls.parameter_names()
    known = {n for c in ALGORITHMS.values() for n in c.parameter_names()}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ActivemountError(f"{unknown[0]}: not a parameter of any adaptive algorithm; "
                               f"they take {', '.join(sorted(known))}")
    update, path = params.get("update"), params.get("secondary_path")
    if update == "preconditioned" and (not cls.filtered_x or isinstance(path, OnlinePath)):
        not_ = path.kind if isinstance(path, OnlinePath) else cls.name
        raise ActivemountError(f"update: {update} needs `algorithm` fxlms or multi-fxlms "
                               f"with a model or measured `secondary_path`, not {not_}")
    if path is not None and not cls.filtered_x:
        raise ActivemountError(f"secondary_path: needs `algorithm` fxlms or multi-fxlms, not "
                               f"{cls.name}")
    alg = cls(**{k: v for k, v in params.items() if k in taken and v is not None})
    if step_size_normalized is None:
        return alg
    if params.get("step_size") is not None:
        raise ActivemountError("step_size_normalized: give it or `step_size`, not both")
    if model is None:
        raise ActivemountError("step_size_normalized: needs the `model` its |S| is taken from")
    step = step_size_for(cls, step_size_normalized, model, settings,
                         alg.reference_frequencies(signal), alg.length)
    return replace(alg, step_size=step)


def step_size_for(name, step_size_normalized: float, model,
                  settings: RunSettings | None = None, frequencies_hz=None,
                  length: int = 2) -> float:
    """The ``step_size`` of an algorithm whose loop gain per sample is
    ``step_size_normalized`` (the mapping of the module docstring: FxLMS as is, NLMS over the
    model's |S| at ``frequencies_hz``, LMS over |S| length / 2).

    Parameters
    ----------
    name : str or type
        The algorithm (:func:`algorithm_class`).
    step_size_normalized : float
        In (0, 2).
    model : Model
    settings : RunSettings or None
        Error sensor(s), actuator(s) and fs of the run.
    frequencies_hz : sequence of float
        Reference components [Hz]; required for NLMS and LMS (their |S| is taken there).
    length : int
        Taps per component (LMS).

    Returns
    -------
    float
    """
    cls = algorithm_class(name)
    mu = validation.interval(step_size_normalized, "step_size_normalized",
                             *NORMALIZED_STEP_RANGE, "()")
    if cls.filtered_x:
        return mu
    s = settings or RunSettings()
    if frequencies_hz is None:
        raise ActivemountError("frequencies_hz: give the reference components [Hz] the "
                               "normalised step is taken at")
    freqs = [validation.positive(f, "frequencies_hz", "Hz") for f in np.atleast_1d(frequencies_hz)]
    S = model_paths(model, s.sensors(model), s.actuators(model), freqs, s.fs)
    gain = cls.path_gain(S, None, validation.integer(length, "length", minimum=1))
    if not gain > 0:
        raise ActivemountError(f"step_size_normalized: the actuator cannot move the error "
                               f"sensor at {', '.join(f'{f:g}' for f in freqs)} Hz (|S| = 0); "
                               f"give `step_size`")
    return mu / gain
