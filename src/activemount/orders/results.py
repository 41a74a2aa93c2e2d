"""The result of a run-up: :class:`RunupResult` (order cuts, attenuation per order, the
per-rpm optimum, JSON, xarray) and :func:`write_netcdf`."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import validation
from ..adaptive.convergence import Conditioning
from ..atomic import atomic_path
from ..errors import ActivemountError
from ..plotting.orders import order_cuts_plot
from ..timedomain.saturation import SaturationReport
from ..views import json_float, rms_entry
from .analysis import campbell, default_window_revs, tracked_dft
from .control import OrderController
from .profiles import OrderTrack, order_label
from .steady import order_optimum

#: Order cuts kept in :meth:`RunupResult.to_xarray` (decimated evenly over the valid samples).
MAX_CUT_POINTS = 2000
#: Attenuation is capped here [dB] (perfect cancellation is round-off).
MAX_ATTENUATION_DB = 300.0


@dataclass
class RunupResult:
    """An order excitation simulated without and with control
    (:func:`activemount.orders.runup.run_runup`).

    Attributes
    ----------
    topology : str
    controller : OrderController
        The controller run (its ``name`` is :attr:`algorithm`).
    excitation : OrderExcitation
    sensors, actuators : tuple of str
        Error sensors and driven actuators.
    fs : float [Hz]
    timepts, rpm, theta : ndarray (NT,)
        Sample times [s], engine speed [rev/min], crank angle [rad].
    outputs : tuple of str
        Every named position.
    excitation_force : ndarray (NT,)
        The order pattern W(t) (the first excitation's force [N] without ``drives``;
        :meth:`input_signals` gives each driven input's signal).
    y_before, y_after : ndarray (NT, NOUT) [m]
    forces : ndarray (NT, NA) [N]
        Actuator forces of the controlled run.
    n_done : int
        Steps completed (NT unless the divergence guard stopped the run).
    divergence_cause : str or None
        The measured cause, as a one-line message naming the argument to change.
    skip_s : float
        Start-up excluded from the metrics [s].
    weights : ndarray (NA, NO) complex or None
        Final narrowband weights z = wc - i ws [N] (force phasor of each order).
    weight_history : (times (NH,), ndarray (NH, NA, NO) complex) or None
    model : Model
        The model run (for the per-rpm optimum).
    path_table : PathTable or None
        The secondary-path table of the narrowband update.
    switch_on : float
        Controller start [s].
    window_revs : float or None
        Window of the tracked DFT [revolutions] (default :func:`default_window_revs`).
    conditioning : Conditioning or None
        The secondary paths' conditioning over the order frequencies (narrowband adaptive
        controllers).
    update_reason : str
        Why the narrowband update is what it is (``auto: ...``; empty for an explicit one).
    slow_time_constant_s : float or None
        The narrowband update's slowest mode [s]
        (:meth:`~activemount.orders.control.OrderController.slow_time_constant_s`).
    saturation : SaturationReport or None
        The actuators' limits, the fraction of the run at them and the attenuation lost
        (:mod:`activemount.timedomain.saturation`); None without limits.
    """

    topology: str
    controller: OrderController
    excitation: object
    sensors: tuple
    actuators: tuple
    fs: float
    timepts: np.ndarray
    rpm: np.ndarray
    theta: np.ndarray
    outputs: tuple
    excitation_force: np.ndarray
    y_before: np.ndarray
    y_after: np.ndarray
    forces: np.ndarray
    n_done: int
    divergence_cause: str | None
    skip_s: float = 1.0
    weights: np.ndarray | None = None
    weight_history: tuple | None = None
    model: object = field(default=None, repr=False)
    path_table: object = field(default=None, repr=False)
    switch_on: float = 0.0
    window_revs: float | None = None
    conditioning: Conditioning | None = field(default=None, repr=False)
    update_reason: str = ""
    slow_time_constant_s: float | None = None
    saturation: SaturationReport | None = None
    _cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        if self.window_revs is None:
            self.window_revs = default_window_revs(self.orders)

    # --- basic properties ---------------------------------------------------------------
    @property
    def orders(self) -> tuple:
        return self.excitation.orders

    @property
    def algorithm(self) -> str:
        """The controller's name (``fxlms``, ``broadband``, ``none``, ``optimal``)."""
        return self.controller.name

    @property
    def force_limit(self) -> float:
        """The divergence guard [N]."""
        return self.controller.force_limit

    @property
    def track(self) -> OrderTrack:
        """The excitation along the run (what the controllers stepped with)."""
        return OrderTrack(self.excitation, self.timepts, self.rpm, self.theta,
                          self.excitation_force, np.asarray(self.orders, dtype=float))

    def input_signals(self) -> dict:
        """Driven excitation -> its signal along the run (NT,) [N or N m].

        Returns
        -------
        dict
        """
        return self.excitation.input_signals(self.model, self.timepts)

    def settings_dict(self) -> dict:
        """The controller's settings with the error sensors and actuators (JSON)."""
        return {"algorithm": self.algorithm, "error_sensor": list(self.sensors),
                "actuator": list(self.actuators), "loads": self.excitation.loads_dict(self.model),
                **self.controller.parameters()}

    @property
    def diverged_at(self) -> float | None:
        """Time [s] at which the guard stopped the controlled run, else None."""
        return None if self.n_done == self.timepts.size else float(self.timepts[self.n_done])

    def _check(self):
        if self.divergence_cause is not None:
            raise ActivemountError(self.divergence_cause)

    def _position(self, name) -> int:
        return validation.position(self.model, name)

    # --- order analysis -----------------------------------------------------------------
    def order_amplitudes(self, which: str = "after", order: float | None = None):
        """Tracked-DFT complex amplitude [m] of every position (NaN where the window does not
        fit).

        Parameters
        ----------
        which : {"before", "after"}
            The run without or with control.
        order : float or None
            The order (default the first).

        Returns
        -------
        ndarray (NT, NOUT) complex
        """
        order = self.orders[0] if order is None else float(order)
        key = ("y", which, order)
        if key not in self._cache:
            validation.choice(which, "which", ("before", "after"))
            if which == "after":
                self._check()
            y = self.y_before if which == "before" else self.y_after
            self._cache[key] = tracked_dft(y, self.theta, order, self.window_revs)
        return self._cache[key]

    def force_amplitudes(self, order: float | None = None):
        """Tracked-DFT complex amplitude [N] of each actuator's force.

        Parameters
        ----------
        order : float or None
            The order (default the first).

        Returns
        -------
        ndarray (NT, NA) complex
        """
        order = self.orders[0] if order is None else float(order)
        key = ("f", order)
        if key not in self._cache:
            self._check()
            self._cache[key] = tracked_dft(self.forces, self.theta, order, self.window_revs)
        return self._cache[key]

    def metric_mask(self) -> np.ndarray:
        """Samples of the order metrics: after ``skip_s`` and with the whole window inside."""
        A = self.order_amplitudes("before")
        return (self.timepts >= self.skip_s - 1e-12) & np.isfinite(A[:, 0])

    def order_rms(self, order: float, which: str = "after", positions=None) -> float:
        """RMS [m] of one order over the metric samples, pooled over positions:
        sqrt(mean |A|^2 / 2).

        Parameters
        ----------
        order : float
        which : {"before", "after"}
            The run without or with control.
        positions : sequence of str or None
            Default the error sensors.

        Returns
        -------
        float
        """
        cols = [self._position(p) for p in (positions or self.sensors)]
        m = self.metric_mask()
        A = self.order_amplitudes(which, order)[m][:, cols]
        if A.size == 0:
            raise ActivemountError("duration: no order-analysis window fits after the first "
                                   f"{self.skip_s:g} s; make the run longer")
        return float(np.sqrt(np.mean(np.abs(A) ** 2) / 2))

    def attenuation_db(self, order: float, positions=None) -> float:
        """20 log10(order RMS before / after) [dB] (capped at 300).

        Parameters
        ----------
        order : float
        positions : sequence of str or None
            Default the error sensors.

        Returns
        -------
        float
        """
        b = self.order_rms(order, "before", positions)
        a = self.order_rms(order, "after", positions)
        if a == b:
            return 0.0
        return min(MAX_ATTENUATION_DB, 20 * math.log10(b / max(a, 1e-300)))

    def optimum(self, rpm=None):
        """:func:`activemount.orders.steady.order_optimum` for the error sensors and
        actuators of this run.

        Parameters
        ----------
        rpm : sequence of float or None
            Engine speeds [rev/min] (default: the decimated order-cut samples, cached).

        Returns
        -------
        OrderOptimum
        """
        if rpm is None:
            key = ("opt",)
            if key not in self._cache:
                self._cache[key] = order_optimum(self.model, self.excitation, self.sensors,
                                                 self.actuators, self.rpm[self.cut_index()])
            return self._cache[key]
        return order_optimum(self.model, self.excitation, self.sensors, self.actuators, rpm)

    def cut_index(self) -> np.ndarray:
        """Sample indices of the order cuts kept for plots and :meth:`to_xarray`: every valid
        sample (window inside the record) from t = 0, decimated to <= MAX_CUT_POINTS."""
        valid = np.nonzero(np.isfinite(self.order_amplitudes("before")[:, 0]))[0]
        if valid.size > MAX_CUT_POINTS:
            valid = valid[np.linspace(0, valid.size - 1, MAX_CUT_POINTS).round().astype(int)]
        return valid

    # --- summaries ----------------------------------------------------------------------
    def optimum_attenuation_db(self, order: float) -> float:
        """What the per-rpm least-squares optimum reaches on one order at the error sensors
        [dB]: 10 log10 of the uncontrolled over the optimum's residual power over the order
        cuts after ``skip_s`` (:meth:`optimum`), capped at 300.

        Parameters
        ----------
        order : float

        Returns
        -------
        float
        """
        idx = self.cut_index()
        late = self.timepts[idx] >= self.skip_s - 1e-12
        opt = self.optimum()
        k = self.orders.index(float(order))
        b = float(np.sum(np.abs(opt.uncontrolled[late, k]) ** 2))
        a = float(np.sum(np.abs(opt.residual[late, k]) ** 2))
        if b == 0.0:
            return 0.0
        return min(MAX_ATTENUATION_DB, 10 * math.log10(b / max(a, 1e-300)))

    def largest_residual(self, order: float, after_startup: bool = False) -> dict:
        """The largest order amplitude at any error sensor after control, over every sample
        whose tracked-DFT window fits (what :func:`order_cuts_plot` draws), or only after
        ``skip_s`` (``after_startup``).

        Parameters
        ----------
        order : float
        after_startup : bool
            Only the samples after the first ``skip_s`` (the metrics' stretch).

        Returns
        -------
        dict
            ``residual_um``, ``rpm``, ``time_s``, ``sensor``, and ``in_startup`` (the sample
            lies in the first ``skip_s``, the start-up the attenuation leaves out).
        """
        self._check()
        cols = [self._position(p) for p in self.sensors]
        A = np.abs(self.order_amplitudes("after", order)[:, cols])
        ok = np.isfinite(A[:, 0])
        if after_startup:
            ok &= self.timepts >= self.skip_s - 1e-12
        A = np.where(ok[:, None], A, -np.inf)
        k, s = np.unravel_index(int(np.argmax(A)), A.shape)
        return {"residual_um": float(A[k, s]) * 1e6, "rpm": float(self.rpm[k]),
                "time_s": float(self.timepts[k]), "sensor": self.sensors[s],
                "in_startup": bool(self.timepts[k] < self.skip_s - 1e-12)}

    def to_dict(self) -> dict:
        """The JSON of ``activemount runup --json``.

        ``orders[o]``: ``attenuation_db`` (order RMS at the error sensors before over after,
        in dB, after ``skip_s``), ``optimum_attenuation_db`` (what the per-rpm least-squares
        force reaches there), ``max_residual_um`` (the largest order amplitude at any error
        sensor after control over every rpm the order cuts cover, the start-up included),
        ``rpm_at_max``, ``time_at_max_s``, ``sensor_at_max``, ``max_in_startup`` (it lies in
        the first ``skip_s``, the start-up the attenuation leaves out) and
        ``max_residual_after_startup_um`` with ``rpm_at_max_after_startup`` (the largest
        after ``skip_s``; a sensor that is not a length: ``max_residual`` and
        ``max_residual_after_startup`` with ``max_residual_unit`` and
        ``max_residual_after_startup_unit``, e.g. N for a load cell);
        ``positions[P]``: the RMS of every position over t >= ``skip_s`` before and after
        (``*_um`` for a length, else ``rms_before``, ``rms_after`` and ``unit``);
        ``actuator_force_max_n``: the largest |force| of any actuator over the whole run;
        ``settings``: the controller's (``update`` resolved, ``update_reason`` why);
        ``conditioning``: the secondary paths' over the order frequencies (null for a
        controller without a narrowband update); ``slow_mode_time_constant_s``;
        ``saturation``: the actuators' limits, the fraction of the controlled run at them and
        the attenuation lost against the same run without them
        (:meth:`~activemount.timedomain.saturation.SaturationReport.to_dict`; null without
        limits).
        """
        self._check()
        units = dict(zip(self.outputs, getattr(self.model, "output_units", None)
                         or ("m",) * len(self.outputs), strict=True))

        def value(x_um, sensor, key):  # a length in µm (``key_um``), another kind as it is
            if units[sensor] == "m":
                return {f"{key}_um": x_um}
            return {key: x_um * 1e-6, f"{key}_unit": units[sensor]}

        orders = {}
        for o in self.orders:
            top = self.largest_residual(o)
            late = self.largest_residual(o, after_startup=True)
            orders[order_label(o)] = {"attenuation_db": self.attenuation_db(o),
                                      **value(top["residual_um"], top["sensor"], "max_residual"),
                                      "rpm_at_max": top["rpm"],
                                      "optimum_attenuation_db": self.optimum_attenuation_db(o),
                                      "time_at_max_s": top["time_s"],
                                      "sensor_at_max": top["sensor"],
                                      "max_in_startup": top["in_startup"],
                                      **value(late["residual_um"], late["sensor"],
                                              "max_residual_after_startup"),
                                      "rpm_at_max_after_startup": late["rpm"]}
        sl = self.timepts >= self.skip_s - 1e-12
        rb = np.sqrt(np.mean(self.y_before[sl] ** 2, axis=0))
        ra = np.sqrt(np.mean(self.y_after[sl] ** 2, axis=0))
        positions = {p: rms_entry(units[p], rb[j], ra[j]) for j, p in enumerate(self.outputs)}
        fmax = float(np.abs(self.forces).max()) if self.forces.size else 0.0
        return {"topology": self.topology, "orders": orders, "positions": positions,
                "actuator_force_max_n": fmax,
                "settings": {**self.settings_dict(), "update_reason": self.update_reason},
                "conditioning": None if self.conditioning is None else
                self.conditioning.to_dict(),
                "slow_mode_time_constant_s": None if self.slow_time_constant_s is None else
                json_float(self.slow_time_constant_s),
                "saturation": None if self.saturation is None else self.saturation.to_dict()}

    def to_xarray(self):
        """Time series, order cuts and the per-rpm optimum as an :class:`xarray.Dataset`."""
        import xarray as xr

        self._check()
        idx = self.cut_index()
        opt = self.optimum()
        ol = [order_label(o) for o in self.orders]
        cut_b = np.stack([np.abs(self.order_amplitudes("before", o)[idx]) for o in self.orders])
        cut_a = np.stack([np.abs(self.order_amplitudes("after", o)[idx]) for o in self.orders])
        cut_f = np.stack([np.abs(self.force_amplitudes(o)[idx]) for o in self.orders])
        signals = self.input_signals()
        units = self.model.input_units
        ds = xr.Dataset(
            {"rpm": (("time",), self.rpm, {"units": "rev/min"}),
             "crank_angle": (("time",), self.theta, {"units": "rad"}),
             "excitation": (("time", "input"), np.stack(list(signals.values()), axis=1),
                            {"units": ", ".join(units[n] for n in signals),
                             "long_name": "driven excitations (units per input, in order)"}),
             "y_before": (("time", "position"), self.y_before, {"units": "m"}),
             "y_after": (("time", "position"), self.y_after, {"units": "m"}),
             "force": (("time", "actuator"), self.forces, {"units": "N"}),
             "cut_time": (("cut",), self.timepts[idx], {"units": "s"}),
             "cut_rpm": (("cut",), self.rpm[idx], {"units": "rev/min"}),
             "order_amplitude_before": (("order", "cut", "position"), cut_b,
                                        {"units": "m", "method": "tracked DFT"}),
             "order_amplitude_after": (("order", "cut", "position"), cut_a,
                                       {"units": "m", "method": "tracked DFT"}),
             "order_force": (("order", "cut", "actuator"), cut_f, {"units": "N"}),
             "optimal_force": (("order", "cut", "actuator"),
                               np.abs(opt.forces).transpose(1, 0, 2), {"units": "N"}),
             "optimal_residual": (("order", "cut", "sensor"),
                                  np.abs(opt.residual).transpose(1, 0, 2), {"units": "m"}),
             "uncontrolled_steady": (("order", "cut", "sensor"),
                                     np.abs(opt.uncontrolled).transpose(1, 0, 2),
                                     {"units": "m"})},
            coords={"time": ("time", self.timepts, {"units": "s"}),
                    "position": list(self.outputs), "actuator": list(self.actuators),
                    "sensor": list(self.sensors), "order": ol, "input": list(signals)},
            attrs={"topology": self.topology, **getattr(self.model, "topology_file", {}),
                   "algorithm": self.algorithm, "fs_hz": self.fs,
                   "skip_s": self.skip_s, "window_revs": self.window_revs,
                   "force_limit_n": self.force_limit,
                   "settings": json.dumps(self.settings_dict()),
                   "excitation": json.dumps(self.excitation.describe()),
                   "summary": json.dumps(self.to_dict())})
        return ds

    def campbell(self, position: str | None = None, which: str = "before",
                 nperseg: int | None = None) -> dict:
        """:func:`~activemount.orders.analysis.campbell` (STFT in dB re 1 um) of one position
        of the run.

        Parameters
        ----------
        position : str, optional
            Default: the first error sensor.
        which : {"before", "after"}
            The run without or with control.
        nperseg : int, optional
            STFT segment length [samples].

        Returns
        -------
        dict
            ``t``, ``f``, ``rpm``, ``db`` as :func:`~activemount.orders.analysis.campbell`
            returns them.
        """
        j = self._position(position or self.sensors[0])
        if which == "after":
            self._check()
        y = (self.y_before if which == "before" else self.y_after)[:, j]
        return campbell(y, self.fs, self.rpm, nperseg)

    def plot(self, ax=None, position=None, **kw):
        """Order cuts before/after at ``position`` (default every error sensor, one panel
        each) with the per-rpm optimum (:func:`activemount.plotting.orders.order_cuts_plot`).

        Parameters
        ----------
        ax : Axes or array of Axes, optional
            Where to draw (default: a new figure), one per position.
        position : str, sequence of str or None
            The position(s) (default every error sensor).
        **kw
            Options of :func:`~activemount.plotting.orders.order_cuts_plot`.

        Returns
        -------
        PlotResult
        """
        return order_cuts_plot(self, ax=ax, position=position, **kw)


def write_netcdf(result: RunupResult, path) -> Path:
    """Write :meth:`RunupResult.to_xarray` atomically (:mod:`activemount.atomic`).

    Refuses non-finite data (nothing is written).

    Parameters
    ----------
    result : RunupResult
    path : str or Path
        The netCDF file.

    Returns
    -------
    Path
    """
    ds = result.to_xarray()
    for name, var in ds.variables.items():
        if var.dtype.kind == "f" and not np.all(np.isfinite(var.values)):
            raise ActivemountError(f"result: {name} has non-finite values; nothing written")
    path = Path(path)
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="scipy")
    return path
