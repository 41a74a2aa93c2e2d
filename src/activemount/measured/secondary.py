"""Measured secondary paths: FIR files, FRF files, and the FxLMS estimate S^ from them.

A rig measures the path from an actuator command to an error sensor either as an FRF (any
file :func:`~.frf.load_measurement` reads, with ``input`` the actuator; interpolated in
log-magnitude and unwrapped phase at the reference frequencies, the zero-order hold applied)
or as FIR taps at the controller's sampling rate (``*.fir.csv``, ``*.npy``; they include the
hold).  A :class:`MeasuredSecondaryPath` is the source of FxLMS's measured strategy:
``FxLMS(secondary_path=MeasuredPath(path))`` (:class:`activemount.adaptive.secondary.MeasuredPath`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import validation as vd
from ..errors import ActivemountError
from ..validation import snippet
from .files import CELL, check_file, check_finite, fail, read_csv_columns
from .frf import load_measurement
from .measurement import Measurement


@dataclass
class FIR:
    """A measured secondary path as FIR taps at the controller's sampling rate.

    Attributes
    ----------
    taps : ndarray (NTAP, NSENSOR)
        Impulse response from the actuator command (held by the DAC) to each sensor sample,
        ``h[0]`` the direct term.
    sensors : tuple of str
        The error sensor of each column.
    source : str
        File name (for messages).
    """

    taps: np.ndarray
    sensors: tuple
    source: str = ""

    def response(self, freq_hz, fs: float) -> np.ndarray:
        """The frequency response sum_n h[n] e^{-i w n / fs}.

        Parameters
        ----------
        freq_hz : float or sequence of float
            Frequencies [Hz].
        fs : float
            The sampling rate of the taps [Hz].

        Returns
        -------
        ndarray (NF, NSENSOR) complex
        """
        n = np.arange(self.taps.shape[0])
        w = 2 * np.pi * np.atleast_1d(np.asarray(freq_hz, float)) / fs
        return np.exp(-1j * np.outer(w, n)) @ self.taps


def read_fir(path, sensors: tuple = ()) -> FIR:
    """FIR taps from a file.

    A CSV has one column per sensor (header = position names; a ``tap`` index column is
    ignored); a 1-D/2-D ``.npy`` has one column per entry of ``sensors``.

    Parameters
    ----------
    path : str or Path
    sensors : tuple of str
        The error sensors (the columns of a ``.npy``).

    Returns
    -------
    FIR
    """
    path = check_file(path)
    if path.suffix.lower() == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            fail(path, f"not a numeric .npy array ({snippet(str(exc), 60)})")
        if arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.dtype.kind not in "fiu" or arr.shape[0] > 1_000_000:
            fail(path, f"expected FIR taps (NTAP,) or (NTAP, NSENSOR), got shape {arr.shape}")
        if len(sensors) != arr.shape[1]:
            fail(path, f"{arr.shape[1]} FIR column(s) for {len(sensors)} error sensor(s); "
                       f"give one column per sensor")
        names = tuple(sensors)
        taps = np.asarray(arr, float)
    else:
        header, cols = read_csv_columns(path)
        names = tuple(h for h in header if h != "tap")
        if not names:
            fail(path, f"no FIR column; name one column per error sensor"
                       f"{' (' + ', '.join(sensors) + ')' if sensors else ''}")
        taps = np.column_stack([cols[n] for n in names])
    for j, n in enumerate(names):
        check_finite(path, n, taps[:, j])
    if not np.any(taps):
        fail(path, "all FIR taps are zero")
    return FIR(taps, names, path.name)


def _interp_frf(m: Measurement, output: str, input: str, freq_hz) -> np.ndarray:
    """Receptance of one channel at ``freq_hz``: log-magnitude and unwrapped phase linear in f."""
    h = m.channel(output, input)
    f = np.atleast_1d(np.asarray(freq_hz, float))
    lo, hi = m.freq_hz[0], m.freq_hz[-1]
    out_of = f[(f < lo * (1 - 1e-12)) | (f > hi * (1 + 1e-12))]
    if out_of.size:
        fail(m.source, f"reference {out_of[0]:g} Hz is outside the measured {lo:g}-{hi:g} Hz; "
                       f"measure the secondary path over the reference frequencies")
    if np.any(h == 0):
        fail(m.source, f"{output}: a zero FRF value cannot be interpolated in magnitude/phase")
    if m.freq_hz.size == 1:
        return np.full(f.size, h[0])
    mag = np.interp(f, m.freq_hz, np.log(np.abs(h)))
    ph = np.interp(f, m.freq_hz, np.unwrap(np.angle(h)))
    return np.exp(mag + 1j * ph)


def secondary_path_estimate(sources: dict, sensors, actuators, freq_hz, fs: float) -> np.ndarray:
    """The FxLMS secondary-path estimate S^ from measurements, (NE, NA, NC) complex [m/N].

    Parameters
    ----------
    sources : dict
        Actuator name -> :class:`Measurement` (a continuous-time FRF from the actuator force,
        interpolated over frequency; the zero-order hold's sinc(w T/2) e^{-i w T/2} is applied,
        as for the model-based estimate) or :class:`FIR` (taps at ``fs``, which already
        include the hold).
    sensors, actuators : sequence of str
    freq_hz : sequence of float
        Reference components [Hz].
    fs : float
        Controller sampling frequency [Hz].

    Returns
    -------
    ndarray (NE, NA, NC) complex
    """
    f = np.asarray(freq_hz, float)
    S = np.empty((len(sensors), len(actuators), f.size), complex)
    wt = 2 * np.pi * f / fs
    hold = np.sinc(wt / (2 * np.pi)) * np.exp(-0.5j * wt)
    for a, act in enumerate(actuators):
        if act not in sources:
            raise ActivemountError(f"sources: no measured path for actuator {act}; "
                                   f"give {act}=FILE")
        src = sources[act]
        for s, sen in enumerate(sensors):
            if isinstance(src, FIR):
                if sen not in src.sensors:
                    fail(src.source, f"no FIR column for error sensor {sen}; columns: "
                                     f"{', '.join(src.sensors)}")
                S[s, a] = src.response(f, fs)[:, src.sensors.index(sen)]
            else:
                S[s, a] = _interp_frf(src, sen, act, f) * hold
    return S


def load_secondary_paths(secondary_path: str, model, actuators, sensors, **read_opts) -> dict:
    """Read the measured path of each driven actuator.

    Parameters
    ----------
    secondary_path : str
        ``FILE`` (the single actuator) or ``A=FILE[,B=FILE]``.
    model : Model
    actuators, sensors : sequence of str
        The driven actuators and the error sensors of the run.
    **read_opts
        Options of :func:`~.frf.load_measurement` for FRF files.

    Returns
    -------
    dict
        Actuator -> :class:`Measurement` (FRF files, read with ``input`` = the actuator) or
        :class:`FIR` (``*.fir.csv``, ``*.npy``).
    """
    items = [x.strip() for x in str(secondary_path).split(",") if x.strip()]
    if not items:
        raise ActivemountError("secondary_path: give FILE or ACTUATOR=FILE[,...]")
    pairs = {}
    for it in items:
        name, sep, file = it.partition("=")
        if sep and name in model.inputs:
            pairs[name] = file
        elif len(items) == 1 and len(actuators) == 1:
            pairs[actuators[0]] = it
        else:
            raise ActivemountError(f"secondary_path: {snippet(it, CELL)}: with several actuators "
                                   f"write ACTUATOR=FILE for each, e.g. {actuators[0]}=s1.csv")
    out = {}
    for act, file in pairs.items():
        if act not in actuators:
            raise ActivemountError(f"secondary_path: {act} is not a driven actuator "
                                   f"({', '.join(actuators)})")
        p = check_file(file, "secondary_path")
        if p.suffix.lower() == ".npy" or p.name.lower().endswith(".fir.csv"):
            out[act] = read_fir(p, tuple(sensors))
        else:
            out[act] = load_measurement(p, model, input=act, **read_opts)
    return out


@dataclass(frozen=True, eq=False)
class MeasuredSecondaryPath:
    """A measured FxLMS secondary-path estimate: ``FxLMS(secondary_path=MeasuredPath(path))``.

    Called as ``(sensors, actuators, freq_hz, fs) -> S^ (NE, NA, NC)``
    (:func:`secondary_path_estimate` of ``sources``).

    Attributes
    ----------
    sources : dict
        Actuator -> :class:`Measurement` or :class:`FIR`.
    spec : str
        What was read (``FILE`` or ``A=FILE,...``), for reports.
    """

    sources: dict
    spec: str = ""

    @classmethod
    def load(cls, secondary_path: str, model, error_sensor=None, actuator=None,
             **read_opts) -> MeasuredSecondaryPath:
        """Read the measured paths of a run's error sensor(s) and actuator(s).

        Parameters
        ----------
        secondary_path : str
            ``FILE`` or ``A=FILE[,B=FILE]`` (:func:`load_secondary_paths`).
        model : Model
        error_sensor, actuator : str or sequence of str, optional
            Default: those of :func:`activemount.adaptive.run_adaptive`.
        **read_opts
            Options of :func:`~.frf.load_measurement` for FRF files.

        Returns
        -------
        MeasuredSecondaryPath
        """
        sensors = (model.linear_outputs[:1] if error_sensor is None else
                   vd.positions(model, error_sensor, "error_sensor", linear=True))
        acts = vd.actuators(model, actuator, "actuator")
        return cls(load_secondary_paths(secondary_path, model, acts, sensors, **read_opts),
                   str(secondary_path))

    def __call__(self, sensors, actuators, freq_hz, fs) -> np.ndarray:
        return secondary_path_estimate(self.sources, sensors, actuators, freq_hz, fs)
