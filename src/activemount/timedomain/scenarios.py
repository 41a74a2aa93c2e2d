"""Time-domain scenarios: an excitation, optionally a force zeroing one position, RMS, settling."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import validation
from ..atomic import write_columns
from ..control.zeroing import FORCE_KEYS, ControlForce, zeroing_force
from ..errors import ActivemountError
from ..model.loads import Drive, Loads
from ..model.statespace import state_space
from ..plotting.time import time_plot
from ..topologies import output_labels
from ..units import change_pct
from ..views import per_position_db, per_position_pct, per_position_um, xarray
from . import signals as sg
from .settings import RunSettings
from .simulate import SimulationResult, discretize, hold_note, simulate

SETTLE_TOL = 0.02


def _carrier(signal) -> tuple[float, complex] | None:
    """(frequency [Hz], complex amplitude [N]) of the carrier component a zeroing control
    cancels, in the phasor convention W(t) = Re(W e^{i omega t}).

    Sine: amplitude e^{i phase}; AM (Eq. 41, a sin(wt + phase)(1 + cos(wm t))): the carrier
    line a sin(wt + phase) = Re(-i a e^{i phase} e^{iwt}); FM (Eq. 45): the carrier line
    a J0(beta) cos(wt + phase).
    """
    if isinstance(signal, sg.Sine):
        return signal.freq_hz, signal.amplitude * complex(np.exp(1j * signal.phase))
    if isinstance(signal, sg.AM):
        return signal.carrier_hz, -1j * signal.amplitude * complex(np.exp(1j * signal.phase))
    if isinstance(signal, sg.FM):
        from scipy.special import j0

        return signal.carrier_hz, complex(signal.amplitude * j0(signal.index)
                                          * np.exp(1j * signal.phase))
    return None


@dataclass
class ScenarioResult:
    """Before/after time simulations of one scenario.

    Attributes
    ----------
    topology : str
    signal : str
        The excitation's name (a file's path).
    control_name : str
        The label of the control (``none``, ``case1``, ``zero P1``, ...).
    control : ControlForce or None
        The zeroing force (Eq. 32), None without control.
    window : (float, float)
        The RMS window [s].
    before, after : SimulationResult
        The runs without and with control (``after`` None without control).
    rms_before, rms_after : ndarray (NOUT,)
        Steady-state RMS [m] over ``window``.
    switch_on : float
        The control's start [s].
    settling_time : dict or None
        Position -> time [s] after control switch-on until the response stays within
        2 % (of the larger of the before/after steady-state amplitude) of its controlled
        steady state; sine excitation with a switch-on time only.
    excitation : str
        The excitation as a formula (e.g. "10 cos(2 pi 400 t) N").
    phase : {"sine", "cosine"} or None
        The carrier's phase name.
    carrier_hz : float or None
        The (carrier) frequency [Hz] the hold note speaks of (None for noise and files).
    output_units : tuple of str
        The SI unit of every output (``Model.output_units``; empty: every output a length).
    """

    topology: str
    signal: str
    control_name: str
    control: ControlForce | None
    window: tuple
    before: SimulationResult
    after: SimulationResult | None
    rms_before: np.ndarray
    rms_after: np.ndarray | None
    switch_on: float = 0.0
    settling_time: dict | None = None
    excitation: str = ""
    phase: str | None = None
    carrier_hz: float | None = None
    output_units: tuple = ()

    @property
    def outputs(self) -> tuple:
        return self.before.outputs

    @property
    def change_pct(self) -> np.ndarray | None:
        """RMS change per position [%] (:func:`activemount.units.change_pct`), or None
        without control."""
        if self.rms_after is None:
            return None
        return change_pct(self.rms_before, self.rms_after)

    def to_dict(self) -> dict:
        """The JSON document of ``activemount simulate``: run settings, RMS per position [µm]
        before (and after) control (``rms_before_um``; outputs that are not lengths in
        ``rms_before``/``rms_after`` in their SI unit, given in ``units``), the control force,
        the change in % and dB (``change_db``, 20 log10(after / before)) and settling times
        [s]."""
        names, b = self.outputs, self.before
        out = {"topology": self.topology, "signal": self.signal, "control": self.control_name,
               "fs_hz": b.fs, "duration_s": float(b.timepts[-1]), "hold": b.hold,
               "method": b.method, "window_s": list(self.window),
               "excitation": self.excitation, "phase": self.phase,
               "hold_note": self.hold_note}
        units = self.output_units or ("m",) * len(names)
        lengths = [n for n, u in zip(names, units, strict=True) if u == "m"]
        others = {n: u for n, u in zip(names, units, strict=True) if u != "m"}

        def rms(values, key):  # lengths in µm (``key_um``), other kinds in their SI unit
            v = dict(zip(names, values, strict=True))
            out[f"{key}_um"] = per_position_um(lengths, [v[n] for n in lengths])
            if others:
                out[key] = {n: float(v[n]) for n in others}

        rms(self.rms_before, "rms_before")
        if others:
            out["units"] = others
        if self.control is not None:
            cf = self.control.to_dict()
            out["control_force"] = {k: cf[k] for k in ("actuator", "freq_hz", *FORCE_KEYS)}
            rms(self.rms_after, "rms_after")
            out["change_pct"] = per_position_pct(names, self.change_pct)
            out["change_db"] = per_position_db(names, self.rms_before, self.rms_after)
            out["switch_on_s"] = self.switch_on
            out["settling_time_s"] = self.settling_time
        return out

    @property
    def hold_note(self) -> str | None:
        """What the input hold does to the carrier (:func:`activemount.timedomain.simulate.hold_note`)."""
        if self.carrier_hz is None:
            return None
        return hold_note(self.before.hold, self.carrier_hz, self.before.fs)

    def to_xarray(self):
        """An ``xarray.Dataset`` over dims ``time`` x ``output``: ``y_before`` and ``y_after``
        [m], the inputs ``u`` [N] (``time`` x ``input``, of the controlled run when there is
        one) and the RMS over the window per output."""
        xr = xarray()
        b, a = self.before, self.after
        ds = b.to_xarray().rename({"y": "y_before"})
        ds["y_before"].attrs["long_name"] = "without control"
        ds["rms_before"] = ("output", self.rms_before, {"units": "m",
                                                        "long_name": "RMS over window_s"})
        if a is not None:
            ds["y_after"] = (("time", "output"), a.y, {"units": "m",
                                                        "long_name": "with control"})
            ds["u"] = xr.DataArray(a.u, dims=("time", "input"), attrs={"units": "N"})
            ds["rms_after"] = ("output", self.rms_after, {"units": "m",
                                                          "long_name": "RMS over window_s"})
        ds.attrs.update({"signal": self.signal, "control": self.control_name,
                         "window_s": list(self.window), "switch_on_s": self.switch_on})
        if self.control is not None:
            ds.attrs["control_actuator"] = self.control.actuator
        return ds

    def plot(self, ax=None, **kw):
        """Steady-state traces before/after control over the RMS window
        with the topology's labels (:func:`activemount.plotting.time.time_plot`).

        Parameters
        ----------
        ax : Axes or array of Axes, optional
            Where to draw (default: a new figure).
        **kw
            Options of :func:`~activemount.plotting.time.time_plot`.

        Returns
        -------
        PlotResult
        """
        kw.setdefault("labels", output_labels(self.topology))
        return time_plot(self, ax=ax, **kw)


def run_scenario(model, signal: sg.Signal | str, settings: RunSettings | None = None,
                 *, target: str | None = None, control_name: str | None = None,
                 hold: str = "quadratic") -> ScenarioResult:
    """Simulate the excitation alone and, with a ``target``, with the force that zeroes it.

    The force is Eq. 32 (:func:`activemount.control.zeroing.zeroing_force`) evaluated at the
    excitation's (carrier) frequency and amplitude, applied as a sine from
    ``settings.switch_on`` [s] (0: from the start, as the paper) by ``settings.actuator``
    (default the topology's first).

    Parameters
    ----------
    model : Model
    signal : Signal, dict or str
        The excitation W(t) [N] on the topology's first input; or input name -> Signal for
        several driven excitations (:func:`activemount.timedomain.signals.drive_signals`;
        a zeroing control then cancels their superposed carriers); or the name
        :func:`activemount.timedomain.signals.build_signal` builds it from (its default
        force; a named tonal signal has no default frequency, so only ``noise`` or a file's
        path: build a sine with ``signals.sine(amplitude, freq_hz)``).
    settings : RunSettings or None
        Duration, fs, RMS window, switch-on, seed (a noise excitation's) and the control's
        actuator; default :class:`RunSettings` ().
    target : str or None
        The position the control zeroes; None: no control.
    control_name : str or None
        Labels the control in the result (default ``"none"`` without a target, else
        ``"zero <target>"``).
    hold : {"quadratic", "zoh"}
        Input hold of the exact discretisation.

    Returns
    -------
    ScenarioResult
    """
    s = settings or RunSettings()
    control = control_name or ("none" if target is None else f"zero {target}")
    if s.switch_on > 0 and target is None:
        raise validation.fail("switch_on", "switches on the control, so it needs `target`")
    if isinstance(signal, str):
        signal = sg.build_signal(signal, s)
    drives = dict(signal) if isinstance(signal, dict) else {model.inputs[0]: signal}
    if not drives:
        raise validation.fail("signal", "drives no excitation; give at least one")
    signal = next(iter(drives.values()))  # the first drive names the run and its carrier
    validation.sampling_rate(s.fs, max((getattr(g, "max_freq_hz", None) or 0.0)
                                       for g in drives.values()) or None)
    carrier = _carrier(signal)
    meta = {"excitation": sg.drives_formula(drives, model.input_units),
            "output_units": tuple(model.output_units), "phase": sg.phase_name(signal),
            "carrier_hz": None if carrier is None else carrier[0]}
    t0, t1 = s.window
    disc = discretize(state_space(model, "linear"), s.fs, hold)
    before = simulate(model, drives, s.duration, s.fs, hold, disc=disc)
    rms_b = before.rms(t0, t1)
    if target is None:
        return ScenarioResult(model.topology, signal.name, control, None, (t0, t1), before,
                              None, rms_b, None, **meta)
    if carrier is None:
        raise ActivemountError(f"target: {control} needs a harmonic excitation (sine, am, "
                               f"fm) to compute Eq. 32; got {signal.name}")
    f_c, amp = carrier
    if list(drives) == [model.inputs[0]]:
        ctl = zeroing_force(model, target, f_c, amp, s.actuator)  # Eq. 32 with complex W
    else:  # several drives (or another excitation): their carriers superposed
        ctl = zeroing_force(model, target, f_c, actuator=s.actuator,
                            loads=_carrier_loads(drives, f_c))
    csig = sg.sine(abs(ctl.force), f_c, float(np.angle(ctl.force)))
    switch_on = s.switch_on
    if switch_on > 0:
        base = csig

        def csig(t, base=base, t_on=switch_on):
            t = np.asarray(t)
            return np.where(t >= t_on, base(t), 0.0)

        csig.max_freq_hz = base.max_freq_hz
    after = simulate(model, {**drives, ctl.actuator: csig}, s.duration, s.fs, hold,
                     disc=disc)
    rms_a = after.rms(t0, t1)
    settle = None
    if switch_on > 0 and list(drives) == [model.inputs[0]] and isinstance(signal, sg.Sine):
        settle = settling_times(model, after, signal, ctl, switch_on)
    return ScenarioResult(model.topology, signal.name, control, ctl, (t0, t1), before, after,
                          rms_b, rms_a, switch_on, settle, **meta)


def _carrier_loads(drives: dict, freq_hz: float) -> Loads:
    """The carrier phasors of the drives as :class:`Loads` (each drive's line at
    ``freq_hz``), for the zeroing force of several excitations."""
    out = []
    for name, g in drives.items():
        c = _carrier(g)
        if c is None or abs(c[0] - freq_hz) > 1e-9 * freq_hz:
            raise ActivemountError(f"target: zeroing needs every drive on one carrier at "
                                   f"{freq_hz:g} Hz; {name} has none")
        z = complex(c[1])
        out.append(Drive(name, abs(z), float(np.degrees(np.angle(z)))))
    return Loads(tuple(out))


def settling_times(model, result, signal, ctl: ControlForce, t_on: float,
                   tol: float = SETTLE_TOL) -> dict:
    """Per position: time after ``t_on`` [s] until |y - y_ss| stays below tol x reference.

    y_ss is the controlled steady state from the phasors; the reference is the larger of the
    uncontrolled and controlled steady-state peak of that position.  ``None`` when the
    response has not settled by the end of the simulation.
    """
    w = 2 * np.pi * signal.freq_hz
    ph = np.exp(1j * signal.phase)
    fb = model.frequency_response(freq=[signal.freq_hz], force=signal.amplitude * ph)
    fa = model.frequency_response(freq=[signal.freq_hz], force=signal.amplitude * ph,
                                  controls={ctl.actuator: ctl.force})
    t = result.timepts
    e1, e2 = np.exp(1j * w * t), np.exp(2j * w * t)
    peaks = [np.abs(f.y0[0]) + np.abs(f.y1[0]) + np.abs(f.y2[0]) for f in (fb, fa)]
    out = {}
    for j, name in enumerate(result.outputs):
        y_ss = fa.y0[0, j] + (fa.y1[0, j] * e1).real + (fa.y2[0, j] * e2).real
        ref = max(peaks[0][j], peaks[1][j])
        err = np.abs(result.y[:, j] - y_ss)
        bad = np.nonzero((err > tol * ref) & (t >= t_on))[0]
        if bad.size == 0:
            out[name] = 0.0
        elif bad[-1] >= t.size - max(2, int(0.05 * result.fs / signal.freq_hz)):
            out[name] = None
        else:
            out[name] = float(t[bad[-1] + 1] - t_on)
    return out


def write_timeseries(scenario: ScenarioResult, path) -> Path:
    """Write the before/after traces to .csv or .npz atomically (:mod:`activemount.atomic`)."""
    path = Path(path)
    if path.suffix not in (".csv", ".npz"):
        raise ActivemountError(f"path: {path.name} must end in .csv or .npz")
    b, a = scenario.before, scenario.after
    cols = {"time_s": b.timepts}
    for i, name in enumerate(b.inputs):
        cols[f"{name}_N"] = (a.u if a is not None else b.u)[:, i]
    for j, name in enumerate(b.outputs):
        cols[f"{name}_before_m"] = b.y[:, j]
        if a is not None:
            cols[f"{name}_after_m"] = a.y[:, j]
    return write_columns(path, cols)
