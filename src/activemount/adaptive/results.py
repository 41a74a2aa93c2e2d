"""The result of an adaptive run: :class:`AdaptiveResult` (RMS, band RMS, convergence, the
diagnosis, JSON, xarray, plots) and :func:`write_timeseries`; :func:`adaptive_result` builds
one from the runs of a kernel."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import validation
from ..atomic import atomic_path, write_columns
from ..errors import ActivemountError
from ..plotting.time import error_convergence_plot, spectra_plot
from ..timedomain.simulate import hold_note
from ..topologies import output_labels
from ..units import change_db, change_pct, format_change
from ..views import json_float, strings, xarray
from .base import AdaptiveAlgorithm
from .diagnosis import ClosedLoop, Diagnosis, Diagnostics, diagnose, diagnostic_fields

#: a run is worse when the error sensor's RMS rose by more than this [dB]
WORSE_TOL_DB = 0.1


@dataclass
class AdaptiveResult:
    """Closed-loop run against the same excitation without control.

    Attributes
    ----------
    topology : str
    signal : str
        The excitation's name (a file's path).
    algorithm : AdaptiveAlgorithm
        The algorithm run, with its reference components resolved.
    sensors, actuators : tuple of str
        Error sensors and driven actuators.
    fs : float
        Sampling (control) frequency [Hz].
    timepts : ndarray (NT,) [s]
    outputs : tuple of str
        Every named position.
    y_before, y_after : ndarray (NT, NOUT) [m]
        Positions without control and with the controller switched on at ``switch_on``.
    error : ndarray (NT,) [m]
        Measured error signal (sensor + noise) of the controlled run; with several sensors,
        their RMS across sensors, sqrt(mean_s e_s^2) (``errors`` holds each).
    error_before : ndarray (NT,) [m]
        The same without control.
    force : ndarray (NT,) [N]
        Force of the first actuator (``forces`` holds each, (NT, NA)).
    weights : ndarray (NA, NCOMP, LENGTH)
        Final filter weights.
    switch_on : float
        Controller start [s].
    window : (float, float)
        The RMS window [s].
    n_done : int
        Steps completed (NT unless the divergence guard stopped the run).
    snr_db : float or None
        The measurement noise's SNR [dB].
    secondary_path_estimate : ndarray (NE, NA, NC) complex
        The S^ the update used (-1 where the path is ignored; online: the identified FIR's
        response).
    errors, forces : ndarray (NT, NE), (NT, NA)
        The measured error of each sensor [m] and the force of each actuator [N].
    quadratic : tuple of bool or None
        Whether each output is quadratic in the DOFs (no band RMS: its power is at 0 and 2f).
    diagnostics : Diagnostics or None
        What :meth:`diagnosis` measures with, computed on first use (see
        :attr:`secondary_path`, :attr:`sensor_components`).
    noise_rms : ndarray or None
        The measurement noise RMS per sensor [m] (None without noise).
    excitation_force : ndarray (NT,) or None
        The excitation W(t) [N].
    excitation : str
        Its formula.
    phase : {"sine", "cosine"} or None
        Its carrier's phase name.
    hold : str
        The input hold of the closed loop (``zoh``: a controller drives a DAC).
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
    quadratic: tuple | None = field(default=None, repr=False)
    diagnostics: Diagnostics | None = field(default=None, repr=False, compare=False)
    noise_rms: np.ndarray | None = field(default=None, repr=False)
    excitation_force: np.ndarray | None = field(default=None, repr=False)
    excitation: str = ""
    phase: str | None = None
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
        """RMS [m] of every position before and after control over [t0, t1).

        Parameters
        ----------
        t0, t1 : float or None
            The interval [s] (default: the RMS window).

        Returns
        -------
        (ndarray (NOUT,), ndarray (NOUT,))
        """
        t0, t1 = (self.window if t0 is None else (t0, t1))
        if self.diverged_at is not None:
            raise ActivemountError(f"the controller diverged at {self.diverged_at:.4g} s; "
                                   f"lower the step size")
        sl = self._slice(t0, t1)
        return (np.sqrt(np.mean(self.y_before[sl] ** 2, axis=0)),
                np.sqrt(np.mean(self.y_after[sl] ** 2, axis=0)))

    def band_rms(self, band=(350.0, 450.0), seconds: float = 1.0):
        """FFT-based RMS [m] in a band of the last seconds before the window end, before and
        after control (Hann window, Parseval-scaled; cf. Table 7).

        Parameters
        ----------
        band : (float, float)
            The band [Hz].
        seconds : float
            How long before the window's end [s].

        Returns
        -------
        (ndarray (NOUT,), ndarray (NOUT,))
        """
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
        """Moving RMS of the error signal.

        Parameters
        ----------
        period : float
            Its window [s] (default 50 ms, one AM/FM modulation period).

        Returns
        -------
        (times [s], before [m], after [m])
        """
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
        (:func:`~activemount.adaptive.diagnosis.diagnose`; ``cause`` None otherwise)."""
        return diagnose(self)

    def divergence_message(self) -> str:
        """The one-line error of a run the divergence guard stopped, naming its cause."""
        d = self.diagnosis()
        return (f"{d.argument}: the {self.algorithm.name} controller diverged at "
                f"{self.diverged_at:.4g} s (|force| > {self.algorithm.max_force:g} N): "
                f"{d.explanation}")

    def worse_message(self) -> str:
        """The warning of a run that left the error sensor worse, naming its cause."""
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
        after [µm] with % changes, and the convergence of the error sensor;
        ``settings.secondary_path`` names a measured or online secondary path (the FxLMS
        ``secondary_path``'s label).

        Parameters
        ----------
        band : (float, float)
            The band of the band RMS [Hz].

        Returns
        -------
        dict
        """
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
        path = extra.get("secondary_path")
        doc = {"topology": self.topology, "signal": self.signal, "algorithm": s.name,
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
        if path is not None and path.label:  # a measured or online path: what it was
            doc["settings"]["secondary_path"] = path.label
        return doc

    @property
    def hold_note(self) -> str:
        """What the controller's input hold does to the first reference component."""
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
        (:func:`activemount.plotting.time.spectra_plot`).

        Parameters
        ----------
        ax : Axes or array of Axes, optional
            Where to draw (default: a new figure).
        kind : {"convergence", "spectra"}
        **kw
            Options of the plot function.

        Returns
        -------
        PlotResult
        """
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

    Parameters
    ----------
    result : AdaptiveResult
    out : str or Path
        ``.nc``, ``.csv`` or ``.npz``.

    Returns
    -------
    Path
    """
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


@dataclass(frozen=True)
class LoopRun:
    """What one pass of a closed-loop kernel returns.

    Attributes
    ----------
    y : ndarray (NT, NOUT)
        Every position [m] (NaN after ``done``).
    forces : ndarray (NT, NA)
        Actuator forces [N].
    errors : ndarray (NT, NE)
        Measured error signals (sensor + noise) [m].
    weights : ndarray (NA, NCOMP, LENGTH)
        Final filter weights.
    done : int
        Steps completed (NT unless the divergence guard stopped the run).
    """

    y: np.ndarray
    forces: np.ndarray
    errors: np.ndarray
    weights: np.ndarray
    done: int


def adaptive_result(loop: ClosedLoop, before: LoopRun, after: LoopRun, error_before,
                    secondary_path_estimate, noise_rms=None) -> AdaptiveResult:
    """The :class:`AdaptiveResult` of a run without (``before``) and with control
    (``after``).

    Parameters
    ----------
    loop : ClosedLoop
    before, after : LoopRun
    error_before : ndarray (NT, NE)
        The measured error without control (with the noise).
    secondary_path_estimate : ndarray (NE, NA, NC) complex
        The S^ the update used.
    noise_rms : ndarray or None
        The measurement noise RMS per sensor [m].

    Returns
    -------
    AdaptiveResult
    """
    k = loop.model.kernels
    s = loop.settings
    errs = [k.OUTPUT_NAMES.index(x) for x in loop.sensors]
    combined = (lambda x: x[:, 0]) if len(loop.sensors) == 1 else (  # noqa: E731
        lambda x: np.sqrt(np.mean(x**2, axis=1)))
    return AdaptiveResult(
        topology=loop.model.topology, signal=getattr(loop.signal, "name", ""),
        algorithm=loop.algorithm, sensors=loop.sensors, actuators=loop.actuators, fs=s.fs,
        timepts=loop.timepts, outputs=k.OUTPUT_NAMES, y_before=before.y, y_after=after.y,
        error=combined(after.errors), error_before=combined(error_before),
        force=after.forces[:, 0], weights=after.weights, switch_on=float(s.switch_on),
        window=s.window, n_done=int(after.done), snr_db=s.snr_db,
        secondary_path_estimate=secondary_path_estimate, errors=after.errors,
        forces=after.forces, quadratic=k.OUTPUT_IS_QUADRATIC,
        **diagnostic_fields(loop, before.y[:, errs], noise_rms))
