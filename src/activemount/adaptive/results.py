"""The result of an adaptive run: :class:`AdaptiveResult` (RMS, band RMS, convergence, the
diagnosis, JSON, xarray, plots) and :func:`write_timeseries`; :func:`adaptive_result` builds
one from the runs of a kernel.

Every default comes from the run: the band of the band RMS is each reference component
+- :data:`BAND_FRACTION` (12.5 %) of its frequency, the union of those intervals when there
are several (:func:`default_bands`; overlapping intervals merged, so a spectral line counts
once), and the spectra's range the band widened by half its width on each side and always
holding the reference lines (:func:`spectra_range`).  A band RMS before control below
:data:`BAND_FLOOR` (1e-6, -120 dB) of the same position's RMS over the same second is
numerical noise, not a signal: its change is not reported (``band_at_noise_floor``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import validation
from ..atomic import atomic_path, write_columns
from ..errors import ActivemountError
from ..plotting.time import error_convergence_plot, spectra_plot
from ..timedomain.saturation import SaturationReport
from ..timedomain.simulate import hold_note
from ..topologies import output_labels
from ..units import change_db, change_pct, format_change
from ..views import json_float, strings, xarray
from .base import AdaptiveAlgorithm
from .convergence import Conditioning, Optimum, WeightModes, optimum_attenuation
from .diagnosis import (
    ClosedLoop,
    Diagnosis,
    Diagnostics,
    diagnose,
    diagnostic_fields,
    slow_mode_text,
    tones,
)

#: a run is worse when the error sensor's RMS rose by more than this [dB]
WORSE_TOL_DB = 0.1
#: The default band of the band RMS: each reference frequency +- this fraction of it.
BAND_FRACTION = 0.125
#: A band RMS before control below this fraction of the position's RMS over the same
#: second is at the noise floor (round-off, leakage of a tone far outside the band): its
#: change is not reported.  1e-6 is -120 dB, above float64 round-off of a simulation
#: (~1e-12 of the signal) and below any line a user would control.
BAND_FLOOR = 1e-6
#: The tail of the run over which the final attenuation is measured [s].
TAIL_S = 0.05


def default_bands(freqs_hz, fraction: float = BAND_FRACTION) -> tuple:
    """The union of ``[f (1 - fraction), f (1 + fraction)]`` over the reference
    frequencies, overlapping intervals merged, lowest first.

    Parameters
    ----------
    freqs_hz : sequence of float
        Reference components [Hz].
    fraction : float
        Half-width relative to each frequency.

    Returns
    -------
    tuple of (float, float)
    """
    ivs = sorted((f * (1 - fraction), f * (1 + fraction)) for f in freqs_hz)
    out: list[list[float]] = []
    for lo, hi in ivs:
        if out and lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return tuple((float(lo), float(hi)) for lo, hi in out)


def bands_of(band, freqs_hz) -> tuple:
    """``band`` as a tuple of (lo, hi) intervals [Hz]: None gives :func:`default_bands` of
    ``freqs_hz``; one (lo, hi) pair or a sequence of them, each 0 <= lo < hi.

    Parameters
    ----------
    band : None, (float, float) or sequence of (float, float)
    freqs_hz : sequence of float
        Reference components [Hz] (the default).

    Returns
    -------
    tuple of (float, float)
    """
    if band is None:
        return default_bands(freqs_hz)
    arr = np.asarray(band, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise ActivemountError(f"band: expected (lo, hi) in Hz or a list of them, got "
                               f"{validation.snippet(band)}")
    for lo, hi in arr:
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
            raise ActivemountError(f"band: need 0 <= lo < hi [Hz], got ({lo:g}, {hi:g})")
    return tuple((float(lo), float(hi)) for lo, hi in arr)


def spectra_range(bands, freqs_hz) -> tuple:
    """The frequency range [Hz] of the spectra: the bands' hull widened by half its width on
    each side (300-500 Hz around a 350-450 Hz band), and at least each reference frequency
    +- 25 %, so every reference line lies inside.

    Parameters
    ----------
    bands : sequence of (float, float)
        The band RMS intervals [Hz].
    freqs_hz : sequence of float
        Reference components [Hz].

    Returns
    -------
    (float, float)
    """
    lo = min(b[0] for b in bands)
    hi = max(b[1] for b in bands)
    half = (hi - lo) / 2
    lo, hi = lo - half, hi + half
    if len(freqs_hz):
        lo = min(lo, 0.75 * min(freqs_hz))
        hi = max(hi, 1.25 * max(freqs_hz))
    return max(lo, 0.0), hi


def describe_bands(bands) -> str:
    """``350-450 Hz`` or ``87.5-112.5 + 262.5-337.5 Hz``."""
    return " + ".join(f"{lo:g}-{hi:g}" for lo, hi in bands) + " Hz"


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
    conditioning : Conditioning or None
        The secondary-path estimate's conditioning at the reference components (filtered-x
        with a model or measured path).
    update_reason : str
        Why the filtered-x update is what it is (``auto: ...``; empty for an explicit one).
    modes : WeightModes or None
        The modes of the averaged weight update (None: online identification, or more
        weights than :func:`~activemount.adaptive.convergence.weight_modes` takes).
    excitation_tones_hz : tuple of float
        The excitation's known tones [Hz] (a sine's frequency, AM/FM's carrier and first
        sidebands; empty for a file).
    topology_file : dict
        For a topology file, its path and content sha256 (``topology_file``,
        ``topology_sha256``; :attr:`activemount.Model.topology_file`), also in the netCDF
        attributes; else empty.
    output_units : tuple of str
        SI unit of every output (empty: all m); ``to_dict`` gives a length in µm
        (``*_um`` keys), another unit as it is with ``unit``.
    diverged_at : float or None
        Time [s] at which the divergence guard stopped the run (outputs after it are not
        computed and are left out of every metric), else None.
    saturation : SaturationReport or None
        Actuator limits, the fraction of the run at them and the attenuation lost
        (:mod:`activemount.timedomain.saturation`); None without limits.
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
    conditioning: Conditioning | None = field(default=None, repr=False)
    update_reason: str = ""
    modes: WeightModes | None = field(default=None, repr=False)
    excitation_tones_hz: tuple = ()
    topology_file: dict = field(default_factory=dict, repr=False)
    saturation: SaturationReport | None = field(default=None, repr=False)
    output_units: tuple = field(default=(), repr=False)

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

    @property
    def bands(self) -> tuple:
        """The default band of the band RMS: :func:`default_bands` of the reference
        components [Hz]."""
        return default_bands(self.algorithm.frequencies_hz)

    def band_rms(self, band=None, seconds: float = 1.0):
        """FFT-based RMS [m] in a band of the last seconds before the window end, before and
        after control (Hann window, Parseval-scaled; cf. Table 7).

        Parameters
        ----------
        band : None, (float, float) or sequence of (float, float)
            The band [Hz], or several intervals (a bin inside any of them counts once);
            default :attr:`bands` (each reference component +- 12.5 %).
        seconds : float
            How long before the window's end [s].

        Returns
        -------
        (ndarray (NOUT,), ndarray (NOUT,))
        """
        bands = bands_of(band, self.algorithm.frequencies_hz)
        t1 = self.window[1]
        sl = self._slice(max(t1 - seconds, 0.0), t1)
        n = sl.stop - sl.start
        win = np.hanning(n)
        scale = 1.0 / np.sqrt(np.mean(win**2))
        freqs = np.fft.rfftfreq(n, 1 / self.fs)
        sel = np.zeros(freqs.size, bool)
        for lo, hi in bands:
            sel |= (freqs >= lo) & (freqs <= hi)

        def one(y):
            spec = np.fft.rfft(y[sl] * win[:, None] * scale, axis=0)
            p = np.abs(spec) ** 2 / n**2
            p[1:] *= 2  # one-sided
            return np.sqrt(p[sel].sum(axis=0))

        return one(self.y_before), one(self.y_after)

    def band_floor(self, seconds: float = 1.0) -> np.ndarray:
        """The noise floor of the band RMS [m] per position: :data:`BAND_FLOOR` times the
        position's RMS before control over the same last seconds before the window end.

        Parameters
        ----------
        seconds : float
            How long before the window's end [s].

        Returns
        -------
        ndarray (NOUT,)
        """
        t1 = self.window[1]
        sl = self._slice(max(t1 - seconds, 0.0), t1)
        return BAND_FLOOR * np.sqrt(np.mean(self.y_before[sl] ** 2, axis=0))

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

    def optimum(self) -> Optimum | None:
        """What the least-squares optimum at the reference components leaves at the error
        sensors in steady state
        (:func:`~activemount.adaptive.convergence.optimum_attenuation`): the model's paths
        with the hold against the uncontrolled tones at the reference components, the
        excitation's other tones (:attr:`excitation_tones_hz` not among them) kept, all
        fitted over the last second before the window's end, the measurement noise on both
        sides (None: a run not made by :func:`~activemount.adaptive.run.run_adaptive`, or a
        diverged one)."""
        if self.diagnostics is None or self.diverged_at is not None:
            return None
        refs = list(self.algorithm.frequencies_hz)
        other = [f for f in self.excitation_tones_hz
                 if all(abs(f - r) > 1e-9 * max(f, r) for r in refs)]
        D = self.sensor_components
        P_other = None
        if other:
            idx = [self.outputs.index(x) for x in self.sensors]
            X = tones(self.y_before[:, idx], self.timepts, refs + other, self.window[1])
            D, P_other = X[:, :len(refs)], np.sum(np.abs(X[:, len(refs):]) ** 2, axis=1) / 2
        noise = None if self.noise_rms is None else np.broadcast_to(
            np.asarray(self.noise_rms, float) ** 2, (len(self.sensors),))
        return optimum_attenuation(self.secondary_path, D, P_other, noise)

    def sensor_attenuation_db(self) -> np.ndarray:
        """Final attenuation per error sensor [dB]: 20 log10 of the RMS without over with
        control over the last 50 ms of the run (the true positions), capped at 300."""
        tail = max(1, int(TAIL_S * self.fs))
        sl = slice(max(self.n_done - tail, 0), self.n_done)
        idx = [self.outputs.index(x) for x in self.sensors]
        b = np.sqrt(np.mean(self.y_before[sl][:, idx] ** 2, axis=0))
        a = np.sqrt(np.mean(self.y_after[sl][:, idx] ** 2, axis=0))
        return np.array([min(300.0, 20 * math.log10(max(x, 1e-300) / max(y, 1e-300)))
                         for x, y in zip(b, a, strict=True)])

    def convergence(self) -> dict:
        """Convergence of the error sensor's moving RMS (see :meth:`envelope`), against the
        least-squares optimum (:meth:`optimum`).

        ``final_attenuation_db``: 20 log10(before / after) averaged over the last 50 ms,
        capped at 300 dB (perfect cancellation is round-off); ``time_to_90pct_s``: time
        after switch-on until the moving RMS first falls 90 % of the way (linear amplitude)
        from its uncontrolled to its final value — 90 % of whatever the run reached, good
        or poor.  Hence ``optimum_attenuation_db``: what the least-squares forces at the
        reference components reach at the error sensors; ``time_to_90pct_of_optimum_s``:
        from when on the moving RMS stays 90 % of the way from its uncontrolled value to the
        optimum's (None: never); ``converged``: whether it does by the end (None without an
        optimum); ``sensors``: per error sensor the final and the optimum's attenuation
        [dB] (negative: worse); the slowest and fastest modes' time constants of the
        averaged update (:mod:`~activemount.adaptive.convergence`).
        """
        t, b, a = self.envelope()
        modes = {"slow_mode_time_constant_s": None, "fast_mode_time_constant_s": None}
        if self.modes is not None:
            m = self.modes.to_dict()
            modes = {k: m[k] for k in modes}
        empty = {"optimum_attenuation_db": None, "time_to_90pct_of_optimum_s": None,
                 "converged": None, "sensors": None, **modes}
        if self.diverged_at is not None or t.size == 0:
            return {"final_attenuation_db": None, "time_to_90pct_s": None,
                    "diverged_at_s": self.diverged_at, **empty}
        tail = max(1, int(TAIL_S * self.fs))
        before, final = float(np.mean(b[-tail:])), float(np.mean(a[-tail:]))
        att = min(300.0, 20 * math.log10(max(before, 1e-300) / max(final, 1e-300)))
        t90 = None
        if final < before:
            level = final + 0.1 * (before - final)
            hit = np.nonzero((t >= self.switch_on) & (a <= level))[0]
            t90 = float(t[hit[0]] - self.switch_on) if hit.size else None
        doc = {"final_attenuation_db": att, "time_to_90pct_s": t90, "diverged_at_s": None,
               **empty}
        opt = self.optimum()
        if opt is None:
            return doc
        target = before * opt.amplitude_ratio
        target += 0.1 * (before - target)
        on = t >= self.switch_on
        bad = np.nonzero(on & (a > target))[0]
        t90_opt = None
        if final <= target and np.any(on):
            first = int(np.argmax(on)) if bad.size == 0 else int(bad[-1]) + 1
            t90_opt = float(t[first] - self.switch_on) if first < t.size else None
        per = self.sensor_attenuation_db()
        per_opt = opt.sensor_attenuation_db()
        doc.update({"optimum_attenuation_db": opt.attenuation_db,
                    "time_to_90pct_of_optimum_s": t90_opt, "converged": t90_opt is not None,
                    "sensors": {x: {"final_attenuation_db": float(per[i]),
                                    "optimum_attenuation_db": float(per_opt[i])}
                                for i, x in enumerate(self.sensors)}})
        return doc

    def not_converged_message(self) -> str | None:
        """The warning of a run that ends far from the least-squares optimum (``converged``
        False) without being worse (:meth:`worse_message` covers that), naming the slow mode
        when the update explains it; None otherwise."""
        cv = self.convergence()
        if cv["converged"] is not False or self.worse:
            return None
        per = ", ".join(f"{x} {e['final_attenuation_db']:+.1f} of "
                        f"{e['optimum_attenuation_db']:.1f} dB"
                        for x, e in cv["sensors"].items()) if len(self.sensors) > 1 else ""
        arg, why = slow_mode_text(self)
        sat = self.saturation
        if sat is not None and max(sat.saturated_fraction) > 0:  # the limits bound it
            arg, why = "actuator_limits", (f"the actuators sat at their limits "
                                           f"{100 * max(sat.saturated_fraction):.0f} % of the "
                                           f"time; raise `actuator_limits` for more")
        elif not why:
            arg, why = "step_size", ("raise `step_size` within its stable range, or give a "
                                     "longer `duration`")
        return (f"{arg}: the {self.algorithm.name} run reached {cv['final_attenuation_db']:.1f} "
                f"dB at {','.join(self.sensors)}" + (f" ({per})" if per else "")
                + f" where the least-squares optimum at the reference components reaches "
                f"{cv['optimum_attenuation_db']:.1f} dB: not converged (90 % of the way to "
                f"the optimum not reached by the end); {why}")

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

    def to_dict(self, band=None) -> dict:
        """The JSON document of ``activemount nlms``: settings, per position the RMS over the
        window and the band RMS over ``band`` [Hz] (last 1 s; displacements only) before and
        after [µm] with % changes (None, and ``band_at_noise_floor`` true, where the band
        RMS before is below :meth:`band_floor`), the convergence of the error sensor against
        the least-squares optimum; ``settings.update`` the filtered-x update the run used
        (``update_reason`` why), ``conditioning`` the secondary-path estimate's (null
        without one); ``settings.secondary_path`` names a measured or online secondary path
        (the FxLMS ``secondary_path``'s label); ``saturation`` the actuator limits' report
        (null without limits).

        Parameters
        ----------
        band : None, (float, float) or sequence of (float, float)
            The band of the band RMS [Hz] (default: each reference component +- 12.5 %,
            :func:`default_bands`); ``settings.band_hz`` is the hull of its intervals,
            ``settings.bands_hz`` the intervals.

        Returns
        -------
        dict
        """
        bands = bands_of(band, self.algorithm.frequencies_hz)
        b, a = self.rms()
        bb, ba = self.band_rms(bands)
        floor = self.band_floor()
        quad = self._quadratic()
        pos = {}
        units = self.output_units or ("m",) * len(self.outputs)
        for j, n in enumerate(self.outputs):
            sc, um = (1e6, "_um") if units[j] == "m" else (1.0, "")  # a force: N, "unit"
            pos[n] = {f"rms_before{um}": float(b[j]) * sc, f"rms_after{um}": float(a[j]) * sc,
                      "change_pct": json_float(change_pct(b[j], a[j])),
                      "change_db": json_float(change_db(b[j], a[j])),
                      **({} if um else {"unit": units[j]})}
            if not quad[j]:
                low = bool(bb[j] < floor[j] or bb[j] == 0)
                pos[n].update({f"band_rms_before{um}": float(bb[j]) * sc,
                               f"band_rms_after{um}": float(ba[j]) * sc,
                               "band_change_pct": None if low else
                               json_float(change_pct(bb[j], ba[j])),
                               "band_change_db": None if low else
                               json_float(change_db(bb[j], ba[j])),
                               "band_at_noise_floor": low})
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
                             "band_hz": [min(x[0] for x in bands), max(x[1] for x in bands)],
                             "step_size_normalized": None if diag is None else
                             diag.normalized_step,
                             "phase": self.phase, "hold": self.hold,
                             "bands_hz": [list(x) for x in bands],
                             "band_floor_ratio": BAND_FLOOR,
                             "update": extra.get("update"),
                             "update_reason": self.update_reason},
                "excitation": self.excitation, "hold_note": self.hold_note,
                "positions": pos, "convergence": self.convergence(), "worse": self.worse,
                "diagnosis": None if diag is None else diag.to_dict(),
                "conditioning": None if self.conditioning is None else
                self.conditioning.to_dict(),
                "saturation": None if self.saturation is None else self.saturation.to_dict()}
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
                   "phase": self.phase or "", "excitation": self.excitation,
                   **self.topology_file})

    def plot(self, ax=None, kind: str = "convergence", **kw):
        """``kind="convergence"``: error signal and its moving RMS
        (:func:`activemount.plotting.time.error_convergence_plot`); ``"spectra"``: amplitude
        spectra per position with the topology's labels, by default over
        :func:`spectra_range` of the default band (:func:`activemount.plotting.time.spectra_plot`).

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
        kw.setdefault("band", spectra_range(self.bands, self.algorithm.frequencies_hz))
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
                    secondary_path_estimate, noise_rms=None,
                    modes: WeightModes | None = None) -> AdaptiveResult:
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
    modes : WeightModes or None
        The modes of the averaged weight update
        (:func:`~activemount.adaptive.convergence.weight_modes`).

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
        forces=after.forces, quadratic=k.OUTPUT_IS_QUADRATIC, modes=modes,
        topology_file=loop.model.topology_file, output_units=tuple(loop.model.output_units),
        **diagnostic_fields(loop, before.y[:, errs], noise_rms))
