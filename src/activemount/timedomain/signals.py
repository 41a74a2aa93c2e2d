"""Excitation signals: sine (Eq. 40), AM (Eq. 41), FM (Eq. 45), seeded noise, sampled files.

The tonal signals carry the phase of their carrier: :func:`sine` is ``a cos(wt + phase)``
(the phasor convention of the frequency-domain results, ``W cos(wt)``; the paper's Eq. 40 is
``phase = -pi/2``, a sine), :func:`am` Eq. 41's ``sin`` carrier and :func:`fm` Eq. 45's
``cos`` carrier, each shifted by ``phase`` [rad].  :data:`PHASES` names the two choices of
``activemount simulate|nlms --phase``; :func:`carrier_phase` gives each signal's offset.
A tonal signal knows its tones (:attr:`Sine.tones_hz`, :attr:`AM.tones_hz`: the carrier and
its first sidebands), which adaptive controllers take as their reference components.
:func:`build_signal` makes the excitation a run names (``sine``, ``am``, ``fm``, ``noise`` or
a file).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import ActivemountError
from ..validation import check_steps, choice, fail, is_number, positive
from .settings import RunSettings

#: Carrier phases by name: sin(wt) or cos(wt).
PHASES = ("sine", "cosine")
#: The named excitations of :func:`build_signal` (else a .csv/.npy file).
SIGNALS = ("sine", "am", "fm", "noise")


def carrier_phase(signal: str, phase: str | None) -> float:
    """The ``phase`` [rad] of :func:`sine`, :func:`am` or :func:`fm` whose carrier is
    ``sin(wt)`` (``phase="sine"``) or ``cos(wt)`` (``"cosine"``); None: the signal's own
    definition (sine: cosine, the phasor convention; am: Eq. 41's sine; fm: Eq. 45's cosine).
    """
    if phase is None:
        return 0.0
    choice(phase, "phase", PHASES)
    own = {"sine": "cosine", "am": "sine", "fm": "cosine"}.get(signal)
    if own is None:
        raise fail("phase", f"applies to sine, am and fm excitations, not {signal!r}")
    if phase == own:
        return 0.0
    return -np.pi / 2 if phase == "sine" else np.pi / 2  # cos(x - pi/2) = sin x, and back


def phase_name(signal) -> str | None:
    """``"sine"`` or ``"cosine"``: the carrier of a sine, AM or FM signal when it is exactly
    one of them (else None, as for noise and files)."""
    base = {Sine: "cosine", AM: "sine", FM: "cosine"}.get(type(signal))
    if base is None:
        return None
    ph = float(signal.phase)
    if ph == 0.0:
        return base
    if abs(ph - (-np.pi / 2 if base == "cosine" else np.pi / 2)) < 1e-12:
        return "sine" if base == "cosine" else "cosine"
    return None


@dataclass(frozen=True)
class Signal:
    """A force signal f(t) [N] that can be evaluated at any time [s].

    Attributes
    ----------
    name : str
        ``sine``, ``am``, ``fm``, ``noise``, or ``file`` (:func:`build_signal`: the file's
        path).
    max_freq_hz : float
        Highest frequency with significant content [Hz] (for the sampling check).
    """

    name: str
    max_freq_hz: float

    def __call__(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def tones_hz(self) -> tuple | None:
        """The frequencies of its tones [Hz] (None: no known tone, as noise and files)."""
        return None


@dataclass(frozen=True)
class Sine(Signal):
    """``amplitude * cos(2 pi freq t + phase)`` — Eq. 40 up to the phase origin.

    ``freq_hz`` has no default: the run names its frequency (:func:`sine`)."""

    amplitude: float = 10.0
    freq_hz: float | None = None
    phase: float = 0.0  # rad

    def __post_init__(self):
        _required(self.freq_hz, "freq_hz")

    def __call__(self, t):
        t = np.asarray(t)
        if t.ndim == 0:
            return self.amplitude * np.cos(2 * np.pi * self.freq_hz * t + self.phase)
        # the same operations in place (one temporary, bit-identical): a 4 s, 15 kHz
        # simulation spends as long sampling its sines as stepping
        x = np.multiply(2 * np.pi * self.freq_hz, t)
        x += self.phase
        np.cos(x, out=x)
        x *= self.amplitude
        return x

    @property
    def formula(self) -> str:
        return f"{self.amplitude:g} {_carrier(self.freq_hz, self.phase, 'cos')} N"

    @property
    def carrier_hz(self) -> float:
        """The tone's frequency [Hz]."""
        return self.freq_hz

    @property
    def tones_hz(self) -> tuple:
        """``(freq_hz,)``."""
        return (self.freq_hz,)


@dataclass(frozen=True)
class _Modulated(Signal):
    """A carrier at ``carrier_hz`` modulated at ``mod_hz`` (AM and FM)."""

    amplitude: float = 1.0
    carrier_hz: float | None = None
    mod_hz: float = 20.0

    def __post_init__(self):
        _required(self.carrier_hz, "carrier_hz")

    def _angles(self, t):
        """``2 pi fc t`` and ``2 pi fm t`` at the times ``t``."""
        t = np.asarray(t)
        return 2 * np.pi * self.carrier_hz * t, 2 * np.pi * self.mod_hz * t

    @property
    def tones_hz(self) -> tuple:
        """The carrier and its first sidebands, ``(fc - fm, fc, fc + fm)`` [Hz] (those > 0):
        all of Eq. 41's AM, the strongest lines of Eq. 45's FM."""
        fc, fm = self.carrier_hz, self.mod_hz
        return tuple(f for f in (fc - fm, fc, fc + fm) if f > 0)


@dataclass(frozen=True)
class AM(_Modulated):
    """Eq. 41: ``a sin(2 pi fc t + phase) (1 + cos(2 pi fm t))``, components fc and fc +- fm."""

    amplitude: float = 5.0
    phase: float = 0.0  # rad

    def __call__(self, t):
        carrier, mod = self._angles(t)
        return self.amplitude * np.sin(carrier + self.phase) * (1 + np.cos(mod))

    @property
    def formula(self) -> str:
        return (f"{self.amplitude:g} {_carrier(self.carrier_hz, self.phase, 'sin')} "
                f"(1 + cos(2 pi {self.mod_hz:g} t)) N")


@dataclass(frozen=True)
class FM(_Modulated):
    """Eq. 45: ``a cos(2 pi fc t + beta sin(2 pi fm t) + phase)``."""

    amplitude: float = 10.0
    index: float = 1.0
    phase: float = 0.0  # rad

    def __call__(self, t):
        carrier, mod = self._angles(t)
        return self.amplitude * np.cos(carrier + self.phase + self.index * np.sin(mod))

    @property
    def formula(self) -> str:
        inner = _carrier(self.carrier_hz, self.phase, "cos")
        return (f"{self.amplitude:g} {inner[:-1]} + {self.index:g} sin(2 pi {self.mod_hz:g} "
                f"t)) N")


def _carrier(freq_hz: float, phase: float, base: str) -> str:
    """``sin(2 pi 400 t)``, ``cos(2 pi 400 t)`` or ``cos(2 pi 400 t + 0.5 rad)``."""
    shift = {("cos", -np.pi / 2): "sin", ("sin", np.pi / 2): "cos"}
    for (b, ph), name in shift.items():
        if base == b and abs(phase - ph) < 1e-12:
            return f"{name}(2 pi {freq_hz:g} t)"
    extra = f" {'+' if phase > 0 else '-'} {abs(phase):.4g} rad" if phase else ""
    return f"{base}(2 pi {freq_hz:g} t{extra})"


@dataclass(frozen=True)
class Sampled(Signal):
    """A sampled signal, linearly interpolated between samples, zero outside them."""

    values: np.ndarray = None
    fs: float = 15000.0

    def __call__(self, t):
        tt = np.arange(self.values.size) / self.fs
        return np.interp(np.asarray(t), tt, self.values, left=0.0, right=0.0)

    @property
    def formula(self) -> str:
        return f"of {self.values.size} samples at {self.fs:g} Hz"


def _required(freq_hz, name: str) -> float:
    """A signal's frequency [Hz]: given (no default frequency: it is the run's), > 0."""
    if freq_hz is None:
        raise fail(name, "give the frequency [Hz]; a signal has no default frequency")
    return positive(freq_hz, name, "Hz")


def sine(amplitude=10.0, freq_hz=None, phase=0.0) -> Sine:
    """``amplitude cos(2 pi freq_hz t + phase)`` [N].

    Parameters
    ----------
    amplitude : float
        [N].
    freq_hz : float
        The frequency [Hz], > 0; required (no default frequency).
    phase : float
        [rad] (``-pi/2``: a sine, the paper's Eq. 40).

    Returns
    -------
    Sine
    """
    freq_hz = _required(freq_hz, "freq_hz")
    return Sine("sine", float(freq_hz), float(amplitude), float(freq_hz), float(phase))


def am(amplitude=5.0, carrier_hz=None, mod_hz=20.0, phase=0.0) -> AM:
    """Eq. 41's AM, ``amplitude sin(2 pi fc t + phase) (1 + cos(2 pi fm t))`` [N].

    Parameters
    ----------
    amplitude : float
        Carrier amplitude [N] (the peak is twice it).
    carrier_hz : float
        fc [Hz], > 0; required (no default frequency).
    mod_hz : float
        fm [Hz], > 0.
    phase : float
        Carrier phase [rad].

    Returns
    -------
    AM
    """
    carrier_hz = _required(carrier_hz, "carrier_hz")
    positive(mod_hz, "mod_hz", "Hz")
    return AM("am", carrier_hz + mod_hz, float(amplitude), float(carrier_hz), float(mod_hz),
              float(phase))


def fm(amplitude=10.0, carrier_hz=None, mod_hz=20.0, index=1.0, phase=0.0) -> FM:
    """Eq. 45's FM, ``amplitude cos(2 pi fc t + index sin(2 pi fm t) + phase)`` [N].

    Parameters
    ----------
    amplitude : float
        [N].
    carrier_hz : float
        fc [Hz], > 0; required (no default frequency).
    mod_hz : float
        fm [Hz], > 0.
    index : float
        Modulation index beta.
    phase : float
        Carrier phase [rad].

    Returns
    -------
    FM
    """
    carrier_hz = _required(carrier_hz, "carrier_hz")
    positive(mod_hz, "mod_hz", "Hz")
    # Carson's rule: 98 % of the power lies within fc +- (index + 1) fm
    return FM("fm", carrier_hz + (index + 1) * mod_hz, float(amplitude), float(carrier_hz),
              float(mod_hz), float(index), float(phase))


def noise(rms=10.0, duration=4.05, fs=15000.0, seed=0, band_hz=None) -> Sampled:
    """Gaussian noise of the given RMS [N], seeded; optionally low-passed below ``band_hz``."""
    positive(fs, "fs", "Hz")
    positive(duration, "duration", "s")
    check_steps(duration, fs)  # the run's own size limit, before anything is drawn
    rng = np.random.default_rng(seed)
    n = int(np.ceil(duration * fs)) + 2
    x = rng.standard_normal(n)
    top = fs / 2
    if band_hz is not None:
        positive(band_hz, "band_hz", "Hz")
        spec = np.fft.rfft(x)
        spec[np.fft.rfftfreq(n, 1 / fs) > band_hz] = 0
        x = np.fft.irfft(spec, n)
        top = min(band_hz, top)
    x *= rms / np.sqrt(np.mean(x**2))
    return Sampled("noise", float(top), np.ascontiguousarray(x), float(fs))


def build_signal(signal_spec: str, settings: RunSettings | None = None, *,
                 force: float = 10.0, freq_hz: float | None = None,
                 phase: str | None = None) -> Signal:
    """The excitation W(t) [N] named by ``signal_spec``: sine, am, fm, noise, or a .csv/.npy
    file (its :attr:`Signal.name` is then the path).

    Parameters
    ----------
    signal_spec : str
        ``sine`` (Eq. 40), ``am`` (Eq. 41), ``fm`` (Eq. 45), ``noise`` or a file path.
    settings : RunSettings or None
        The run's duration (a file must cover it; the noise's length), fs and seed (the
        noise's).
    force : float
        The sine and FM amplitude, the AM carrier amplitude (Eq. 41 has 5 N with the
        1 + cos envelope, peak 10 N) and the noise RMS [N].
    freq_hz : float or None
        The (carrier) frequency [Hz]; required by sine, am and fm (no default frequency).
    phase : {"sine", "cosine"} or None
        The carrier sin(wt) or cos(wt); None keeps each signal's definition (sine: cos(wt),
        the phasor convention of ``response`` and ``cases``; am: Eq. 41's sin; fm: Eq. 45's
        cos) -- see :func:`carrier_phase`.

    Returns
    -------
    Signal
    """
    s = settings or RunSettings()
    spec = signal_spec
    if phase is not None and spec not in ("sine", "am", "fm"):
        carrier_phase(spec, phase)  # validates the name, refuses noise and files
    if spec == "sine":
        return sine(force, freq_hz, carrier_phase(spec, phase))
    if spec == "am":
        return am(force / 2, freq_hz, phase=carrier_phase(spec, phase))
    if spec == "fm":
        return fm(force, freq_hz, phase=carrier_phase(spec, phase))
    if spec == "noise":
        return noise(force, s.duration, s.fs, s.seed)
    if Path(spec).suffix in (".csv", ".npy", ".txt") or Path(spec).exists():
        sig = from_file(spec, s.fs, arg="signal_spec")
        covered = (sig.values.size - 1) / sig.fs
        if covered + 0.5 / s.fs < s.duration:
            raise ActivemountError(f"signal_spec: {Path(spec).name} covers {covered:g} s, "
                                   f"shorter than `duration` {s.duration:g} s; give a longer "
                                   f"signal or a shorter `duration`")
        return replace(sig, name=str(spec))
    raise ActivemountError(f"signal_spec: {spec!r} is not one of {', '.join(SIGNALS)} nor a "
                           f".csv/.npy file")


def drive_signals(signal_spec: str, loads, settings: RunSettings | None = None, *,
                  freq_hz: float, phase: str | None = None) -> dict:
    """The excitation signal of every driven input: ``signal_spec`` built at each drive's
    amplitude (:func:`build_signal`, ``force``), its carrier shifted by the drive's phase.

    Parameters
    ----------
    signal_spec : str
        As :func:`build_signal`.
    loads : Loads
        Resolved loads (:func:`activemount.model.loads.resolve_loads`): input, amplitude
        (its SI unit) and phase [deg] of each driven excitation.
    settings : RunSettings or None
        As :func:`build_signal`.
    freq_hz : float
        The (carrier) frequency [Hz].
    phase : {"sine", "cosine"} or None
        The carrier, as :func:`build_signal`.

    Returns
    -------
    dict
        Input name -> :class:`Signal`, in the order of ``loads``.

    Raises
    ------
    ActivemountError
        A phase on a signal without a carrier (noise, a file), or a file driving more than
        one excitation (its values are one force history).
    """
    out = {}
    drives = tuple(loads)
    for d in drives:
        sig = build_signal(signal_spec, settings, force=float(d.amplitude), freq_hz=freq_hz,
                           phase=phase)
        if isinstance(sig, Sampled) and sig.name != "noise" and len(drives) > 1:
            raise fail("loads", f"the file {sig.name} is one force history; drive one "
                                f"excitation with it, or use a tonal signal for several")
        if d.phase_deg:
            if not isinstance(sig, Sine | AM | FM):
                raise fail("loads", f"{d.input}: a phase needs a carrier (sine, am or fm), "
                                    f"not {sig.name}; drop @{d.phase_deg:g}")
            sig = replace(sig, phase=sig.phase + float(np.radians(d.phase_deg)))
        out[d.input] = sig
    return out


def from_file(path, fs=15000.0, *, arg: str = "path") -> Sampled:
    """Load a force signal [N]: ``.npy`` (1-D) or ``.csv`` (one column, or time,value).

    Errors name ``arg``, the caller's argument holding the path.
    """
    path = Path(path)
    if path.is_dir():
        raise fail(arg, f"{str(path)!r} is a folder; give a .csv or .npy file")
    if not path.is_file():
        raise fail(arg, f"file {str(path)!r} does not exist; give a .csv or .npy file or one "
                        f"of sine, am, fm, noise")
    data = _read_npy(path, arg) if path.suffix == ".npy" else _read_csv(path, arg)
    if data.ndim == 2 and data.shape[1] == 2:
        t, v = data[:, 0], data[:, 1]
        dt = np.diff(t)
        if t.size < 2 or np.any(dt <= 0) or not np.allclose(dt, dt[0], rtol=1e-6):
            raise fail(arg, f"{path.name}: the time column must be uniformly increasing")
        fs = 1.0 / dt[0]
        if abs(t[0]) > 1e-12:
            raise fail(arg, f"{path.name}: the time column must start at 0")
    elif data.ndim == 2 and data.shape[1] == 1 or data.ndim == 1:
        v = data.reshape(-1)
    else:
        raise fail(arg, f"{path.name}: expected one column (force) or two (time, force), got "
                        f"shape {data.shape}")
    if v.size < 2:
        raise fail(arg, f"{path.name}: needs at least 2 samples")
    if not np.all(np.isfinite(v)):
        bad = int(np.nonzero(~np.isfinite(v))[0][0])
        raise fail(arg, f"{path.name}: sample {bad} is not finite; give finite forces in N")
    return Sampled("file", float(fs) / 2, np.ascontiguousarray(v), float(fs))


def _read_npy(path: Path, arg: str) -> np.ndarray:
    """A numeric array from a ``.npy`` file (no pickles; mapped, so a header claiming more
    data than the file holds is an error, not an allocation)."""
    try:
        data = np.load(path, allow_pickle=False, mmap_mode="r")
    except (ValueError, OSError, EOFError):
        raise fail(arg, f"cannot read {path.name} as a .npy array of numbers (not a NumPy "
                        f"file, damaged, or holding Python objects); save it with "
                        f"numpy.save(name, forces)") from None
    if not isinstance(data, np.ndarray):  # a zip (.npz) renamed .npy
        data.close()
        raise fail(arg, f"{path.name}: not a single .npy array; save one array with "
                        f"numpy.save(name, forces)")
    if data.dtype.names is not None or data.dtype.kind not in "iuf":
        what = "a structured array" if data.dtype.names is not None else \
            f"{_DTYPE_KINDS.get(data.dtype.kind, 'non-numeric')} values"
        raise fail(arg, f"{path.name} holds {what}; give real numbers (forces in N), e.g. "
                        f"numpy.save(name, forces.astype(float))")
    return np.array(data, dtype=float)


_DTYPE_KINDS = {"U": "text", "S": "byte-string", "b": "boolean", "c": "complex",
                "M": "date-time", "m": "time-delta", "O": "Python object", "V": "raw"}


def _read_csv(path: Path, arg: str) -> np.ndarray:
    """One or two comma-separated numeric columns, ``#`` comments, an optional header line.

    An error names the line and column at fault and never quotes the file (it may be any
    file a user points at by mistake, e.g. one holding secrets).
    """
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            first = fh.readline(1 << 16)
    except OSError as exc:
        raise fail(arg, f"cannot read {path.name} ({exc.strerror or type(exc).__name__})") \
            from None
    has_header = not all(is_number(x) for x in first.split(",") if x.strip())
    try:
        return np.loadtxt(path, delimiter=",", ndmin=2, comments="#",
                          skiprows=1 if has_header else 0)
    except (ValueError, OSError):
        where = _first_bad_cell(path, has_header)
        raise fail(arg, f"cannot read {path.name} ({where}); give numbers, one per line or "
                        f"time,value per line") from None


def _first_bad_cell(path: Path, has_header: bool) -> str:
    """Where a CSV of numbers first goes wrong (``line 3, column 2 is not a number``)."""
    width = None
    try:
        with open(path, encoding="utf-8", errors="strict") as fh:
            for lineno, line in enumerate(fh, 1):
                if lineno == 1 and has_header:
                    continue
                cells = [c.strip() for c in line.split("#", 1)[0].split(",")]
                if cells == [""]:
                    continue
                for col, cell in enumerate(cells, 1):
                    if not is_number(cell):
                        return f"line {lineno}, column {col} is not a number"
                if width is not None and len(cells) != width:
                    return f"line {lineno} has {len(cells)} columns, the lines before {width}"
                width = len(cells)
    except UnicodeDecodeError:
        return "not UTF-8 text"
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    return "not a table of numbers"


def drives_formula(drives: dict, input_units: dict) -> str:
    """The driven inputs as formulas, each named and in its own unit:
    ``"W: 10 cos(2 pi 400 t) N"``, ``"F_2nd: 5 cos(...) N; T_roll: 2 cos(...) N·m"``.

    Parameters
    ----------
    drives : dict
        Input name -> signal (anything with a ``formula`` in N; a signal without one is
        named by its ``name``).
    input_units : dict
        Input name -> SI unit (``"N"`` or ``"N*m"``), as ``Model.input_units``.

    Returns
    -------
    str
    """
    parts = []
    for name, g in drives.items():
        f = getattr(g, "formula", None) or getattr(g, "name", "signal")
        if input_units.get(name, "N") != "N" and f.endswith(" N"):
            f = f[:-2] + " N·m"
        parts.append(f"{name}: {f}")
    return "; ".join(parts)
