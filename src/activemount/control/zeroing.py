"""Quantified secondary-path input (Eq. 24-32): the actuator force that zeroes one position."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .. import validation
from ..errors import ActivemountError
from ..model.loads import Loads, resolve_loads
from ..model.outputs import rate_part
from ..plotting.sweep import control_force_sweep_plot, controlled_response_sweep_plot
from ..topologies import output_labels
from ..views import phase_deg, strings, units_attr, xarray

#: |H_target,actuator| below this fraction of the actuator's largest response over the named
#: positions and mount coordinates is "not controllable" (the force would be round-off noise).
CONTROLLABILITY_RTOL = 1e-8


@dataclass
class ControlForce:
    """Complex actuator force zeroing one position at one frequency.

    The force is ``Re(force * e^{i omega t})`` for the excitation ``W cos(omega t)`` (for
    several driven excitations, each ``Re(u_i e^{i omega t})``).

    Attributes
    ----------
    actuator : str
        The actuator driven.
    target : str
        The (linear) position zeroed.
    freq_hz : float
        Excitation frequency [Hz].
    force : complex
        Complex amplitude [N] (Eq. 32 evaluated with complex H).
    gain_excitation, gain_actuator : complex
        Fundamental response of ``target`` per unit excitation (one driven excitation; with
        several, the response to all of them [m]) and per unit force of ``actuator`` [m/N]
        (the paper's H'_j1 + H'_j4 d and H'_j3).
    amplitude_n, phase_deg : float
        ``|force|`` [N] and ``angle(force)`` [deg] (our convention, amplitude >= 0).
    signed_amplitude_n, paper_phase_deg : float
        The paper's convention (Eq. 29-32): amplitude ``-|force|`` with phase
        ``beta_mj - beta_mj.ac1`` (Eq. 30); the same force, since -|f| e^{i phi} = f.
    """

    actuator: str
    target: str
    freq_hz: float
    force: complex
    gain_excitation: complex = field(repr=False)
    gain_actuator: complex = field(repr=False)

    @property
    def amplitude_n(self) -> float:
        """``|force|`` [N]."""
        return abs(self.force)

    @property
    def phase_deg(self) -> float:
        """``angle(force)`` [deg]."""
        return phase_deg(self.force)

    @property
    def signed_amplitude_n(self) -> float:
        """The paper's amplitude ``-|force|`` [N]."""
        return -abs(self.force)

    @property
    def paper_phase_deg(self) -> float:
        """The paper's phase ``beta_mj - beta_mj.ac1`` [deg] (Eq. 30), wrapped to +-180 deg."""
        b = np.angle(self.gain_excitation) - np.angle(self.gain_actuator)
        return math.degrees(math.remainder(b, 2 * math.pi))

    def to_dict(self) -> dict:
        """Actuator, target, frequency [Hz], amplitude [N] and phase [deg] in both conventions
        (the ``control_force`` entries of ``activemount cases`` / ``simulate``)."""
        return {"actuator": self.actuator, "target": self.target, "freq_hz": self.freq_hz,
                "amplitude_n": self.amplitude_n, "phase_deg": self.phase_deg,
                "signed_amplitude_n": self.signed_amplitude_n,
                "paper_phase_deg": self.paper_phase_deg}


#: the amplitude/phase keys of :meth:`ControlForce.to_dict`, in JSON order
FORCE_KEYS = ("amplitude_n", "phase_deg", "signed_amplitude_n", "paper_phase_deg")


def _linear_index(model, target: str) -> int:
    return validation.position(model, target, "target", linear=True)


def position_gains(model, freq_hz: float, actuator: str) -> tuple[np.ndarray, np.ndarray]:
    """Fundamental response of every position per unit of the first excitation and per unit
    actuator force.

    Parameters
    ----------
    model : Model
    freq_hz : float
        Frequency [Hz], finite and > 0.
    actuator : str
        An actuator of ``model``.

    Returns
    -------
    g_exc, g_act : ndarray (NOUT,) complex
        [m/N]: the paper's H'_j1 + H'_j4 d and H'_j3 for every named position j.

    Raises
    ------
    ActivemountError
        An unknown actuator or a frequency that is not finite and > 0.
    """
    _, g_exc = excitation_gains(model, freq_hz, force=1.0)
    return g_exc, actuator_gains(model, freq_hz, actuator)


def excitation_gains(model, freq_hz: float, loads=None, force=None
                     ) -> tuple[complex, np.ndarray]:
    """``(scale, g)``: the fundamental of every position under the loads is ``scale * g``.

    One driven excitation: ``g`` per unit of it [m/N or m/(N m)], ``scale`` its phasor; several:
    ``scale = 1`` and ``g`` the response to all of them [m] (superposed).

    Parameters
    ----------
    model : Model
    freq_hz : float
        Frequency [Hz], finite and > 0.
    loads : Loads, optional
        The driven excitations (default the first alone, :func:`~activemount.model.loads.
        resolve_loads`).
    force : float or complex, optional
        The default input's amplitude (not with ``loads``).

    Returns
    -------
    scale : complex
    g : ndarray (NOUT,) complex
    """
    omega = 2 * math.pi * validation.positive(freq_hz, "freq_hz", "Hz")
    loads = resolve_loads(model, loads, force)
    if len(loads) == 1:
        d = loads.drives[0]
        unit = Loads((dataclasses.replace(d, amplitude=1.0, phase_deg=0.0),))
        return d.phasor, _outputs_of(model, omega, model.dof_response(omega, loads=unit),
                                     model.input_vector(loads=unit))
    return 1.0 + 0j, _outputs_of(model, omega, model.dof_response(omega, loads=loads),
                                 model.input_vector(loads=loads))


def _outputs_of(model, omega: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Every output's phasor from the DOF phasors x and the inputs u: L x, and for force,
    velocity and acceleration outputs (i w Lv - w^2 La) x + Du u."""
    y = model.L @ x
    return y + rate_part(model, omega, x, u) if model.rate_maps.rows else y


def actuator_gains(model, freq_hz: float, actuator: str) -> np.ndarray:
    """Fundamental response of every position per unit force of ``actuator`` [m/N].

    Parameters
    ----------
    model : Model
    freq_hz : float
        Frequency [Hz], finite and > 0.
    actuator : str
        An actuator of ``model``.

    Returns
    -------
    ndarray (NOUT,) complex
    """
    omega = 2 * math.pi * validation.positive(freq_hz, "freq_hz", "Hz")
    return _outputs_of(model, omega, _actuator_dofs(model, freq_hz, actuator),
                       model.input_vector(controls={actuator: 1.0}, loads=Loads()))


def _actuator_dofs(model, freq_hz: float, actuator: str) -> np.ndarray:
    """DOF phasors per unit force of ``actuator`` [m/N]."""
    validation.actuator(model, actuator)
    omega = 2 * math.pi * validation.positive(freq_hz, "freq_hz", "Hz")
    return model.dof_response(omega, controls={actuator: 1.0}, loads=Loads())


def zeroing_force(model, target: str, freq_hz: float, force=None,
                  actuator: str | None = None, *, loads=None) -> ControlForce:
    """Force of ``actuator`` that zeroes ``target`` under the loads at ``freq_hz``.

    Eq. 32 generalised to any loads: f = -H_w / H_a, ``H_w`` the target's response to the
    driven excitations (the paper: W (H'_j1 + H'_j4 d)) and ``H_a`` its response per unit
    actuator force (H'_j3).

    Parameters
    ----------
    model : Model
    target : str
        A linear position of ``model`` (:attr:`Model.linear_outputs`).
    freq_hz : float
        Excitation frequency [Hz], finite and > 0.
    force : float or complex, optional
        Amplitude of the default input (the first excitation) instead of its declared one;
        not with ``loads``.
    actuator : str, optional
        The actuator to drive (default the topology's first).
    loads : Loads, optional
        The driven excitations (default the first alone).

    Returns
    -------
    ControlForce

    Raises
    ------
    ActivemountError
        An unknown or quadratic target, an unknown actuator, a frequency that is not finite
        and > 0, refused loads, or a target that is not controllable from the actuator at
        this frequency: ``|H'_j3| < CONTROLLABILITY_RTOL * max_j |H'_j3|``.
    """
    j = _linear_index(model, target)
    actuator = validation.actuator(model, actuator, default_first=True)
    scale, g_exc = excitation_gains(model, freq_hz, loads, force)
    x_act = _actuator_dofs(model, freq_hz, actuator)
    g_act = actuator_gains(model, freq_hz, actuator)  # rate parts of force targets included
    # what the actuator moves anywhere, in the target's unit per N: the named linear outputs
    # of the target's unit and, for lengths, the mount coordinates (q' = T q)
    units = model.output_units
    lin = [i for i, (q, unit) in enumerate(zip(model.kernels.OUTPUT_IS_QUADRATIC, units,
                                               strict=True)) if not q and unit == units[j]]
    scale_act = max(np.abs(g_act[lin]).max(),
                    np.abs(model.T @ x_act).max() if units[j] == "m" else 0.0)
    if not (scale_act > 0 and abs(g_act[j]) >= CONTROLLABILITY_RTOL * scale_act):
        per = f"{units[j]}/N"
        raise ActivemountError(
            f"target: {target} is not controllable from {actuator} at {freq_hz:g} Hz "
            f"(|H| = {abs(g_act[j]):.3g} {per} < {CONTROLLABILITY_RTOL:g} x {scale_act:.3g} "
            f"{per}); choose another target, actuator or frequency")
    f = -scale * g_exc[j] / g_act[j]
    return ControlForce(actuator, target, float(freq_hz), complex(f), complex(g_exc[j]),
                        complex(g_act[j]))


@dataclass
class ZeroingSweep:
    """Eq. 32 over a frequency grid: the force of one actuator that zeroes one position at
    each frequency, and the steady-state RMS of every position before and after.

    Attributes
    ----------
    topology : str
        Model topology.
    target : str
        The position zeroed.
    actuator : str
        The actuator driven.
    freq_hz : ndarray (NF,)
        Frequencies [Hz].
    excitation_n : float or None
        Amplitude of the default input when it alone is driven (W [N]), else None.
    outputs : tuple of str
        Every named position of the model (the columns of the RMS arrays).
    force : ndarray (NF,) complex
        Control force [N] (``Re(force e^{i omega t})`` for the excitation ``W cos(omega t)``);
        NaN where the target is not controllable from the actuator.
    rms_before, rms_after : ndarray (NF, NOUT)
        RMS [m] without and with the control (``rms_after`` NaN where not controllable).
    derivation_hash : str
        The generated kernels' derivation hash.
    output_units : tuple of str
        SI unit of every output (default all m).
    """

    topology: str
    target: str
    actuator: str
    freq_hz: np.ndarray
    excitation_n: float | None
    outputs: tuple
    force: np.ndarray
    rms_before: np.ndarray
    rms_after: np.ndarray
    derivation_hash: str = field(default="", repr=False)
    output_units: tuple = field(default=(), repr=False)

    @property
    def controllable(self) -> np.ndarray:
        """Whether the target is controllable at each frequency."""
        return ~np.isnan(self.force)

    def to_dict(self) -> dict:
        """Lists over frequency: force amplitude [N] and phase [deg] (None where not
        controllable) and, per position, the RMS before/after [µm] (an output in another
        unit, a force or an acceleration, in that unit, which ``units`` names)."""
        ok = self.controllable

        def col(v, keep=ok):
            return [float(x) if k else None for x, k in zip(v, keep, strict=True)]

        force = [complex(f) for f in self.force]  # as ControlForce.amplitude_n / phase_deg
        scale = [1e6 if u == "m" else 1.0 for u in self._units()]
        return {"topology": self.topology, "target": self.target, "actuator": self.actuator,
                "force_n": self.excitation_n, "derivation_hash": self.derivation_hash,
                "freq_hz": [float(f) for f in self.freq_hz],
                "control_force": {"amplitude_n": col([abs(f) for f in force]),
                                  "phase_deg": col([phase_deg(f) for f in force])},
                "units": {n: u for n, u in zip(self.outputs, self._units(), strict=True)
                          if u != "m"},
                "rms_before_um": {n: [float(v) * s for v in self.rms_before[:, j]]
                                  for j, (n, s) in enumerate(zip(self.outputs, scale,
                                                                 strict=True))},
                "rms_after_um": {n: col(self.rms_after[:, j] * s)
                                 for j, (n, s) in enumerate(zip(self.outputs, scale,
                                                                strict=True))}}

    def _units(self) -> tuple:
        return self.output_units or ("m",) * len(self.outputs)

    def to_xarray(self):
        """An ``xarray.Dataset`` over dims ``freq_hz`` (x ``output``): ``force`` [N] (complex),
        ``rms_before`` and ``rms_after`` [m]."""
        xr = xarray()
        dims = ("freq_hz", "output")
        return xr.Dataset(
            {"force": ("freq_hz", self.force, {"units": "N",
                                               "long_name": f"{self.actuator} zeroing "
                                                            f"{self.target}"}),
             "rms_before": (dims, self.rms_before, units_attr(self._units())),
             "rms_after": (dims, self.rms_after, units_attr(self._units()))},
            coords={"freq_hz": ("freq_hz", self.freq_hz, {"units": "Hz"}),
                    "output": ("output", strings(self.outputs)),
                    "unit": ("output", strings(self._units()))},
            attrs={"topology": self.topology, "target": self.target,
                   "actuator": self.actuator, "derivation_hash": self.derivation_hash,
                   **({} if self.excitation_n is None else {"force_n": self.excitation_n})})

    def plot(self, ax=None, kind: str = "force", **kw):
        """``kind="force"``: amplitude and phase of the force
        (:func:`activemount.plotting.sweep.control_force_sweep_plot`); ``"response"``: RMS
        before/after per position with the topology's labels
        (:func:`activemount.plotting.sweep.controlled_response_sweep_plot`).

        Parameters
        ----------
        ax : Axes or array of Axes, optional
            Where to draw (default: a new figure).
        kind : {"force", "response"}
        **kw
            Options of the plot function.

        Returns
        -------
        PlotResult

        Raises
        ------
        ActivemountError
            An unknown ``kind``.
        """
        if validation.choice(kind, "kind", ("force", "response")) == "force":
            return control_force_sweep_plot(self, ax=ax, **kw)
        kw.setdefault("labels", output_labels(self.topology))
        return controlled_response_sweep_plot(self, ax=ax, **kw)


def zeroing_sweep(model, target: str, freq_hz, force=None,
                  actuator: str | None = None, *, loads=None) -> ZeroingSweep:
    """:func:`zeroing_force` at every frequency of ``freq_hz`` [Hz] and the RMS before/after.

    Frequencies at which the target is not controllable from the actuator (see
    :func:`zeroing_force`) get NaN force and RMS after control.

    Parameters
    ----------
    model : Model
    target : str
        A linear position of ``model``.
    freq_hz : array_like
        Frequencies [Hz], finite and > 0.
    force : float, optional
        Amplitude of the default input (the first excitation); not with ``loads``.
    actuator : str, optional
        The actuator to drive (default the topology's first).
    loads : Loads, optional
        The driven excitations (default the first alone).

    Returns
    -------
    ZeroingSweep

    Raises
    ------
    ActivemountError
        An unknown or quadratic target, an unknown actuator, an empty grid or a frequency
        that is not finite and > 0, a non-finite ``force``, or refused loads.
    """
    _linear_index(model, target)
    actuator = validation.actuator(model, actuator, default_first=True)
    freqs = validation.frequency_grid(freq_hz)
    loads = resolve_loads(model, loads, force)
    before = model.frequency_response(freq=freqs, loads=loads).rms
    F = np.full(freqs.size, np.nan, complex)
    after = np.full(before.shape, np.nan)
    for i, f in enumerate(freqs):
        try:
            F[i] = zeroing_force(model, target, f, actuator=actuator, loads=loads).force
        except ActivemountError:  # not controllable at this frequency (arguments checked)
            continue
        after[i] = model.frequency_response(freq=[f], loads=loads,
                                            controls={actuator: F[i]}).rms[0]
    amp = loads.drives[0].amplitude if loads.default else None
    return ZeroingSweep(model.topology, target, actuator, freqs, amp, model.outputs, F,
                        before, after, model.kernels.DERIVATION_HASH,
                        tuple(model.output_units))


@dataclass(frozen=True)
class ZeroingCase:
    """A zeroing case a topology file declares (``[[cases]]``): the force of ``actuator``
    ('' for the run's actuator) that zeroes ``target``.

    Attributes
    ----------
    number : int
        Case number, 1..N in file order.
    target : str
        The position to zero.
    actuator : str
        The actuator, or ``''`` for the run's actuator.
    label : str
        Display label, e.g. ``"source at the vertical mount"``.
    """

    number: int
    target: str
    actuator: str
    label: str


def declared_cases(model) -> dict[int, ZeroingCase]:
    """The topology's declared zeroing cases, number (1..N, file order) -> :class:`ZeroingCase`
    (empty when it declares none).

    Parameters
    ----------
    model : Model
        Its generated ``CASES`` are read.

    Returns
    -------
    dict of int to ZeroingCase
    """
    return {i: ZeroingCase(i, *c) for i, c in enumerate(model.kernels.CASES, 1)}


def case_of_control(model, control: str) -> ZeroingCase | None:
    """The declared case a control name ``caseN`` names (None for ``none``): a one-line error
    naming ``control`` and the topology's cases otherwise.

    Parameters
    ----------
    model : Model
    control : str
        ``"none"`` or ``"caseN"`` with N a declared case number (:func:`declared_cases`).

    Returns
    -------
    ZeroingCase or None

    Raises
    ------
    ActivemountError
        Any other name, or a ``caseN`` for a topology that declares no cases.
    """
    cases = declared_cases(model)
    if control != "none" and not cases:
        raise validation.fail("control", f"{model.topology} declares no zeroing cases "
                                         f"([[cases]] in its topology file); use none")
    validation.choice(control, "control", ("none", *(f"case{i}" for i in cases)))
    return None if control == "none" else cases[int(control[4:])]
