"""The control problem of any topology: actuator forces cancelling targets under the loads.

One target and one actuator (without weights or a force limit): the force that **zeroes**
the target, ``f = -y_w / H_a`` (Eq. 32 generalised to any loads,
:func:`~activemount.control.zeroing.zeroing_force`).  Otherwise the **weighted least
squares** over the targets (:func:`~activemount.control.least_squares.least_squares_control`,
with a force limit when given).  :func:`control` solves it at one frequency
(:class:`ControlResult`) or over a grid (:class:`ControlSweep`); ``activemount control`` and
the paper study's ``cases`` call it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import validation
from ..atomic import atomic_path, write_columns
from ..errors import ActivemountError
from ..model.loads import Loads, resolve_loads
from ..plotting.sweep import control_force_sweep_plot, controlled_response_sweep_plot
from ..plotting.time import rms_bars_plot
from ..units import change_pct
from ..views import json_float, phase_deg, rms_entry, strings, units_attr, xarray
from .least_squares import least_squares_control
from .zeroing import zeroing_force

#: how :func:`control` solves: zeroing (one target, one actuator) or weighted least squares
METHODS = ("zeroing", "least-squares")


@dataclass(frozen=True)
class ControlSettings:
    """What to control and with what.

    Parameters
    ----------
    targets : tuple of str
        Linear positions to cancel (one: zeroing when one actuator acts).
    actuators : tuple of str or None
        Actuators that act (default: the topology's first for one target, every actuator
        for several).
    weights : tuple of float or None
        ``w_j >= 0`` per target (least squares; default all 1).
    force_limit : float or None
        Maximum ``|force|`` of each actuator [N] (least squares).
    loads : Loads or None
        The driven excitations (default the topology's first at its declared amplitude).
    """

    targets: tuple
    actuators: tuple | None = None
    weights: tuple | None = None
    force_limit: float | None = None
    loads: Loads | None = None


def _method(model, s: ControlSettings) -> tuple[str, tuple, tuple]:
    """(method, targets, actuators) after validation."""
    targets = validation.positions(model, s.targets, "targets", linear=True)
    if not targets:
        raise validation.fail("targets", "give at least one position to control")
    if not model.actuators:
        raise validation.fail("actuators", f"{model.topology} has no actuator; add "
                                           f"[[actuators]] to its topology file")
    acts = validation.actuators(model, s.actuators, "actuators",
                                default_all=len(targets) > 1)
    zeroing = len(targets) == 1 and len(acts) == 1 and s.weights is None \
        and s.force_limit is None
    return ("zeroing" if zeroing else "least-squares"), tuple(targets), acts


@dataclass
class ControlResult:
    """The control at one frequency.

    Attributes
    ----------
    topology : str
    freq_hz : float
    method : str
        One of :data:`METHODS`.
    targets, actuators : tuple of str
    loads : Loads
        The driven excitations.
    forces : dict
        Actuator -> complex force amplitude [N] (``Re(F e^{i omega t})``, phase relative to
        ``cos(omega t)``).
    outputs : tuple of str
        Every position of the model.
    amplitude_before, amplitude_after : ndarray (NOUT,)
        ``|y1|`` [m] (NaN for quadratic positions, which have no fundamental).
    rms_before, rms_after : ndarray (NOUT,)
        Steady-state RMS [m].
    residual_before, residual_after : float
        ``sqrt(sum_j w_j |y1_j|^2)`` over the targets [m].
    weights : tuple of float
    detail : object
        The :class:`~activemount.control.zeroing.ControlForce` (zeroing) or
        :class:`~activemount.control.least_squares.LSControlResult`.
    topology_file : dict
        For a topology file, its path and content sha256 (``topology_file``,
        ``topology_sha256``; :attr:`activemount.Model.topology_file`), also in the netCDF
        attributes; else empty.
    output_units : tuple of str
        SI unit of every output (m, N, m/s, m/s^2; default all m): the RMS columns and the
        residual are in them.
    """

    topology: str
    freq_hz: float
    method: str
    targets: tuple
    actuators: tuple
    loads: Loads
    forces: dict
    outputs: tuple
    amplitude_before: np.ndarray = field(repr=False)
    amplitude_after: np.ndarray = field(repr=False)
    rms_before: np.ndarray = field(repr=False)
    rms_after: np.ndarray = field(repr=False)
    residual_before: float = 0.0
    residual_after: float = 0.0
    weights: tuple = ()
    detail: object = field(default=None, repr=False)
    topology_file: dict = field(default_factory=dict, repr=False)
    output_units: tuple = ()

    def __post_init__(self):
        if not self.output_units:  # results made without units: lengths
            self.output_units = ("m",) * len(self.outputs)

    @property
    def change_pct(self) -> np.ndarray:
        """RMS change per position, (after - before) / before x 100 [%]."""
        return change_pct(self.rms_before, self.rms_after)

    @property
    def change_db(self) -> np.ndarray:
        """RMS change per position, 20 log10(after / before) [dB] (-inf for a perfect zero)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return 20 * np.log10(self.rms_after / self.rms_before)

    def to_dict(self) -> dict:
        """JSON: method, loads, forces per actuator (amplitude, phase), residual, every
        position before/after [µm], change [%] and [dB] (None for a perfect zero)."""
        pct, db = self.change_pct, self.change_db
        return {
            "topology": self.topology, "freq_hz": self.freq_hz, "method": self.method,
            "loads": self.loads.to_dict(), "targets": list(self.targets),
            "weights": list(self.weights),
            "actuators": {a: {"amplitude_n": abs(f), "phase_deg": phase_deg(f),
                              "re": f.real, "im": f.imag}
                          for a, f in self.forces.items()},
            "residual_m": {"before": self.residual_before, "after": self.residual_after,
                           "change_db": json_float(_ratio_db(self.residual_before,
                                                             self.residual_after))},
            "residual_unit": self._target_unit(),
            "positions": {n: {**rms_entry(self.output_units[j], self.rms_before[j],
                                          self.rms_after[j]),
                              "change_pct": json_float(pct[j]),
                              "change_db": json_float(db[j])}
                          for j, n in enumerate(self.outputs)}}

    def _target_unit(self) -> str:
        """The targets' unit (the residual's; ``m`` for results without units)."""
        units = dict(zip(self.outputs, self.output_units, strict=True))
        return units.get(self.targets[0], "m") if self.targets else "m"

    def to_xarray(self):
        """An ``xarray.Dataset``: ``force`` (actuator, complex [N]), ``rms_before`` and
        ``rms_after`` (output) [m]."""
        xr = xarray()
        return xr.Dataset(
            {"force": ("actuator", np.array(list(self.forces.values()), complex),
                       {"units": "N", "long_name": "complex actuator force amplitude"}),
             "rms_before": ("output", self.rms_before, units_attr(self.output_units)),
             "rms_after": ("output", self.rms_after, units_attr(self.output_units))},
            coords={"actuator": ("actuator", strings(self.forces)),
                    "output": ("output", strings(self.outputs)),
                    "unit": ("output", strings(self.output_units))},
            attrs={"topology": self.topology, **self.topology_file, "freq_hz": self.freq_hz,
                   "method": self.method,
                   "targets": ", ".join(self.targets), "loads": self.loads.text()})

    def write(self, path):
        """Write the result to ``.csv`` (one row per position: RMS before/after [m], and
        each actuator's force amplitude and phase repeated on every row) or ``.nc``, atomically.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        path = Path(path)
        if path.suffix == ".nc":
            with atomic_path(path) as tmp:
                self.to_xarray().to_netcdf(tmp)
            return path
        if path.suffix != ".csv":
            raise ActivemountError(f"path: {path.name} must end in .csv or .nc")
        head = ["position", "rms_before_m", "rms_after_m"]
        for a in self.forces:
            head += [f"{a}_amplitude_N", f"{a}_phase_deg"]
        force = [f"{v:.10g}" for f in self.forces.values() for v in (abs(f), phase_deg(f))]
        lines = [",".join(head)] + [",".join([n, f"{b:.10g}", f"{a:.10g}", *force])
                                    for n, b, a in zip(self.outputs, self.rms_before,
                                                       self.rms_after, strict=True)]
        with atomic_path(path) as tmp:
            Path(tmp).write_text("\n".join(lines) + "\n")
        return path

    def plot(self, ax=None, **kw):
        """RMS before/after per position (:func:`activemount.plotting.time.rms_bars_plot`)."""
        kw.setdefault("title", f"{self.topology}: {self.method} of {', '.join(self.targets)} "
                               f"with {', '.join(self.actuators)} at {self.freq_hz:g} Hz")
        return rms_bars_plot(self, ax=ax, **kw)


def _phases(z) -> np.ndarray:
    """Phase [deg] of complex values (NaN stays NaN)."""
    return np.degrees(np.angle(np.asarray(z, complex)))


def _ratio_db(before: float, after: float) -> float:
    if before > 0 and after > 0:
        return float(20 * np.log10(after / before))
    return float("nan")


@dataclass
class _Curve:
    """One actuator's force curve, as the sweep plots read it."""

    freq_hz: np.ndarray
    force: np.ndarray
    excitation_n: float | None
    outputs: tuple = ()
    rms_before: np.ndarray | None = None
    rms_after: np.ndarray | None = None


@dataclass
class ControlSweep:
    """The control over a frequency grid (one :class:`ControlResult` per frequency, as
    curves; NaN where the problem has no solution, e.g. a target not controllable).

    Attributes
    ----------
    topology : str
    method : str
    targets, actuators : tuple of str
    loads : Loads
    freq_hz : ndarray (NF,)
    force : ndarray (NF, NA) complex
        Actuator forces [N].
    outputs : tuple of str
    rms_before, rms_after : ndarray (NF, NOUT)
        Steady-state RMS [m].
    residual_before, residual_after : ndarray (NF,)
        Weighted residual over the targets [m].
    topology_file : dict
        For a topology file, its path and content sha256 (``topology_file``,
        ``topology_sha256``; :attr:`activemount.Model.topology_file`), also in the netCDF
        attributes; else empty.
    output_units : tuple of str
        SI unit of every output (m, N, m/s, m/s^2; default all m): the RMS columns and the
        residual are in them.
    """

    topology: str
    method: str
    targets: tuple
    actuators: tuple
    loads: Loads
    freq_hz: np.ndarray
    force: np.ndarray = field(repr=False)
    outputs: tuple = ()
    rms_before: np.ndarray = field(default=None, repr=False)
    rms_after: np.ndarray = field(default=None, repr=False)
    residual_before: np.ndarray = field(default=None, repr=False)
    residual_after: np.ndarray = field(default=None, repr=False)
    topology_file: dict = field(default_factory=dict, repr=False)
    output_units: tuple = ()

    def __post_init__(self):
        if not self.output_units:  # results made without units: lengths
            self.output_units = ("m",) * len(self.outputs)

    def to_dict(self) -> dict:
        """JSON curves: ``freq_hz``, per actuator amplitude and phase, residual and every
        position's RMS before/after [µm] (null where unsolved)."""
        def lst(x, scale=1.0):
            return [json_float(v * scale) for v in np.asarray(x, float)]

        return {"topology": self.topology, "method": self.method,
                "loads": self.loads.to_dict(), "targets": list(self.targets),
                "freq_hz": [float(f) for f in self.freq_hz],
                "actuators": {a: {"amplitude_n": lst(np.abs(self.force[:, i])),
                                  "phase_deg": lst(_phases(self.force[:, i]))}
                              for i, a in enumerate(self.actuators)},
                "residual_m": {"before": lst(self.residual_before),
                               "after": lst(self.residual_after)},
                "residual_unit": ControlResult._target_unit(self),
                "positions": {n: rms_entry(self.output_units[j], self.rms_before[:, j],
                                           self.rms_after[:, j])
                              for j, n in enumerate(self.outputs)}}

    def to_xarray(self):
        """An ``xarray.Dataset`` over ``freq_hz`` x ``actuator`` / ``output``."""
        xr = xarray()
        return xr.Dataset(
            {"force_re": (("freq_hz", "actuator"), self.force.real, {"units": "N"}),
             "force_im": (("freq_hz", "actuator"), self.force.imag, {"units": "N"}),
             "rms_before": (("freq_hz", "output"), self.rms_before,
                            units_attr(self.output_units)),
             "rms_after": (("freq_hz", "output"), self.rms_after, units_attr(self.output_units)),
             "residual_before": ("freq_hz", self.residual_before,
                                 {"units": ControlResult._target_unit(self)}),
             "residual_after": ("freq_hz", self.residual_after,
                                {"units": ControlResult._target_unit(self)})},
            coords={"freq_hz": ("freq_hz", np.asarray(self.freq_hz, float), {"units": "Hz"}),
                    "actuator": ("actuator", strings(self.actuators)),
                    "output": ("output", strings(self.outputs)),
                    "unit": ("output", strings(self.output_units))},
            attrs={"topology": self.topology, **self.topology_file, "method": self.method,
                   "targets": ", ".join(self.targets), "loads": self.loads.text()})

    def write(self, path):
        """Write the curves to ``.csv`` (one row per frequency) or ``.nc``, atomically.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        path = Path(path)
        if path.suffix == ".nc":
            with atomic_path(path) as tmp:
                self.to_xarray().to_netcdf(tmp)
            return path
        if path.suffix != ".csv":
            raise ActivemountError(f"path: {path.name} must end in .csv or .nc")
        cols = {"freq_hz": np.asarray(self.freq_hz, float)}
        for i, a in enumerate(self.actuators):
            cols[f"{a}_amplitude_N"] = np.abs(self.force[:, i])
            cols[f"{a}_phase_deg"] = _phases(self.force[:, i])
        cols["residual_before_m"] = self.residual_before
        cols["residual_after_m"] = self.residual_after
        for j, n in enumerate(self.outputs):
            cols[f"{n}_rms_before_m"] = self.rms_before[:, j]
            cols[f"{n}_rms_after_m"] = self.rms_after[:, j]
        return write_columns(path, cols)

    def plot(self, ax=None, kind: str = "force", **kw):
        """``kind="force"``: amplitude and phase of each actuator's force vs frequency;
        ``"response"``: every position's RMS before/after.

        Parameters
        ----------
        ax : Axes or array of Axes, optional
        kind : {"force", "response"}
        **kw
            Passed to the plot function.

        Returns
        -------
        PlotResult
        """
        validation.choice(kind, "kind", ("force", "response"))
        kw.setdefault("mark_hz", None)
        kw.setdefault("title", f"{self.topology}: {self.method} of {', '.join(self.targets)} "
                               f"under {self.loads.text()}")
        amp = self.loads.drives[0].amplitude if len(self.loads) == 1 else None
        curves = {a: _Curve(self.freq_hz, self.force[:, i], amp, self.outputs,
                            self.rms_before, self.rms_after)
                  for i, a in enumerate(self.actuators)}
        if kind == "force":
            kw.setdefault("excitation", False)
            return control_force_sweep_plot(curves, ax=ax, **kw)
        first = next(iter(curves))
        return controlled_response_sweep_plot({f"{self.method} ({', '.join(self.actuators)})":
                                               curves[first]}, ax=ax, **kw)


def control(model, freq_hz, settings: ControlSettings):
    """Actuator forces that cancel ``settings.targets`` under the loads.

    Zeroing for one target and one actuator (no weights, no force limit), weighted least
    squares otherwise (see the module docstring).

    Parameters
    ----------
    model : Model
    freq_hz : float or array_like
        One frequency [Hz] (a :class:`ControlResult`) or a grid (a :class:`ControlSweep`).
    settings : ControlSettings

    Returns
    -------
    ControlResult or ControlSweep

    Raises
    ------
    ActivemountError
        Unknown or quadratic targets, unknown actuators, frequencies not finite and > 0,
        refused loads, or (one frequency) a target not controllable from the actuator.
    """
    loads = resolve_loads(model, settings.loads)
    method, targets, acts = _method(model, settings)
    if np.ndim(freq_hz) == 0:
        return _solve(model, float(freq_hz), settings, loads, method, targets, acts)
    freqs = validation.frequency_grid(freq_hz)
    nout = len(model.outputs)
    F = np.full((freqs.size, len(acts)), np.nan, complex)
    rb, ra = np.full((freqs.size, nout), np.nan), np.full((freqs.size, nout), np.nan)
    jb, ja = np.full(freqs.size, np.nan), np.full(freqs.size, np.nan)
    for i, f in enumerate(freqs):
        try:
            r = _solve(model, float(f), settings, loads, method, targets, acts)
        except ActivemountError:  # not solvable here (arguments checked above): a gap
            before = model.frequency_response(freq=[f], loads=loads)
            rb[i] = before.rms[0]
            continue
        F[i] = [r.forces[a] for a in acts]
        rb[i], ra[i] = r.rms_before, r.rms_after
        jb[i], ja[i] = r.residual_before, r.residual_after
    return ControlSweep(model.topology, method, targets, acts, loads, freqs, F, model.outputs,
                        rb, ra, jb, ja, topology_file=model.topology_file,
                        output_units=tuple(model.output_units))


def _solve(model, f: float, s: ControlSettings, loads: Loads, method: str, targets: tuple,
           acts: tuple) -> ControlResult:
    f = validation.positive(f, "freq_hz", "Hz")
    if method == "zeroing":
        detail = zeroing_force(model, targets[0], f, actuator=acts[0], loads=loads)
        forces = {acts[0]: complex(detail.force)}
        weights = (1.0,)
    else:
        detail = least_squares_control(model, f, targets, s.weights, force=loads,
                                       actuators=acts, force_limit=s.force_limit)
        forces = {a: complex(detail.forces[a]) for a in acts}
        weights = tuple(float(detail.weights[t]) for t in targets)
    before = model.frequency_response(freq=[f], loads=loads)
    after = model.frequency_response(freq=[f], loads=loads, controls=forces)
    idx = [model.outputs.index(t) for t in targets]
    w = np.array(weights)

    def residual(fr):
        return float(np.sqrt(np.sum(w * np.abs(fr.y1[0, idx]) ** 2)))

    quad = np.array(model.kernels.OUTPUT_IS_QUADRATIC, bool)
    amp_b = np.where(quad, np.nan, np.abs(before.y1[0]))
    amp_a = np.where(quad, np.nan, np.abs(after.y1[0]))
    validation.finite_result(np.array(list(forces.values())), before.rms[0], after.rms[0],
                             what="control")
    return ControlResult(model.topology, f, method, targets, acts, loads, forces,
                         tuple(model.outputs), amp_b, amp_a, before.rms[0], after.rms[0],
                         residual(before), residual(after), weights, detail,
                         topology_file=model.topology_file,
                         output_units=tuple(model.output_units))
