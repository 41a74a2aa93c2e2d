"""Engine orders: rpm profiles, the crank angle, and the order excitation they drive.

An engine's mount disturbance is a set of *orders*: components at frequencies ``o * rpm / 60``
[Hz] (the 2nd order of an inline four, the 1.5th and 3rd of a six, ...) whose phase follows
the crank angle.  This module describes the engine speed over time (:class:`RpmProfile`: a
linear run-up, a constant speed, or a measured ``time,rpm`` CSV file), the force it puts
on the source (:class:`OrderExcitation`) and both sampled along a run (:class:`OrderTrack`)::

    W(t) = sum_o A_o(rpm(t)) cos(o theta(t)),   theta(t) = 2 pi int_0^t rpm(s) / 60 ds,

with ``A_o`` constant or growing with rpm^2 (inertial forces) from its value at a reference
speed.  ``theta`` is integrated exactly for the piecewise-linear rpm of every profile (a
quadratic per segment), so the phase of every order is exact at any time.

CSV files are untrusted input: they are read as text (nothing in them is executed), bounded in
size and rows, and every value is checked (finite, time strictly increasing from 0, rpm > 0
and below :data:`MAX_RPM`); a bad file is a one-line error naming the row and the fix.
"""

from __future__ import annotations

import cmath
import csv
import io
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import validation
from ..errors import ActivemountError
from ..model.loads import Loads, excitations, resolve_loads, unit_text

#: Largest rpm accepted anywhere (a sanity bound, far above any piston engine).
MAX_RPM = 100_000.0
#: Largest rpm file read [bytes] and rows accepted.
MAX_RPM_FILE_BYTES = 16 * 2**20
MAX_RPM_ROWS = 1_000_000
#: Most orders in one excitation.
MAX_ORDERS = 32
FORCE_LAWS = ("constant", "rpm2")


@dataclass(frozen=True, eq=False)
class RpmProfile:
    """Engine speed, piecewise linear between knots, from t = 0 to ``duration``.

    Attributes
    ----------
    time_s : ndarray (NK,)
        Knot times [s], strictly increasing, ``time_s[0] == 0``.
    rpm : ndarray (NK,)
        Engine speed at the knots [rev/min], finite and > 0.
    source : str
        Human-readable origin (``"run-up 1200:6000 rpm"``, ``"constant 3000 rpm"``, a file).
    """

    time_s: np.ndarray
    rpm: np.ndarray
    source: str = ""

    def __post_init__(self):
        t = np.ascontiguousarray(self.time_s, dtype=float)
        r = np.ascontiguousarray(self.rpm, dtype=float)
        if t.ndim != 1 or t.shape != r.shape or t.size < 2:
            raise ActivemountError("rpm profile: need at least two (time, rpm) knots")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(r))):
            raise ActivemountError("rpm profile: times and rpm must be finite")
        if t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise ActivemountError("rpm profile: times must start at 0 and strictly increase")
        if np.any(r <= 0) or np.any(r > MAX_RPM):
            raise ActivemountError(f"rpm profile: rpm must be in (0, {MAX_RPM:g}]")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "rpm", r)
        # revolutions at the knots: the trapezoid is exact for a linear segment
        rev = np.concatenate([[0.0], np.cumsum(0.5 * (r[1:] + r[:-1]) * np.diff(t) / 60.0)])
        object.__setattr__(self, "_rev_knots", rev)

    # --- constructors -------------------------------------------------------------------
    @classmethod
    def constant(cls, rpm: float, duration: float) -> RpmProfile:
        """A constant speed.

        Parameters
        ----------
        rpm : float
            Engine speed [rev/min].
        duration : float
            Length [s].

        Returns
        -------
        RpmProfile
        """
        rpm = _rpm_value(rpm, "rpm")
        duration = _duration(duration)
        return cls(np.array([0.0, duration]), np.array([rpm, rpm]), f"constant {rpm:g} rpm")

    @classmethod
    def linear(cls, start: float, stop: float, duration: float) -> RpmProfile:
        """A linear run-up (or run-down).

        Parameters
        ----------
        start, stop : float
            Engine speed at the start and the end [rev/min].
        duration : float
            Length [s].

        Returns
        -------
        RpmProfile
        """
        start, stop = _rpm_value(start, "start"), _rpm_value(stop, "stop")
        duration = _duration(duration)
        kind = "run-up" if stop >= start else "run-down"
        return cls(np.array([0.0, duration]), np.array([start, stop]),
                   f"{kind} {start:g}:{stop:g} rpm")

    @classmethod
    def parse(cls, rpm: str, duration: float | None) -> RpmProfile:
        """A profile from text: ``"START:STOP"`` (linear) or ``"RPM"`` (constant).

        Parameters
        ----------
        rpm : str
            ``START:STOP`` or ``RPM`` [rev/min].
        duration : float
            Length [s] (needed).

        Returns
        -------
        RpmProfile
        """
        text = rpm
        if duration is None:
            raise ActivemountError("duration: needed with `rpm`; give the run length in s")
        parts = str(text).split(":")
        if len(parts) > 2 or not all(p.strip() for p in parts):
            raise ActivemountError(f"rpm: expected START:STOP or RPM, got {text!r}")
        vals = []
        for p in parts:
            try:
                vals.append(float(p))
            except ValueError:
                raise ActivemountError(f"rpm: expected START:STOP or RPM in rev/min, got "
                                       f"{text!r}") from None
        if len(vals) == 1:
            return cls.constant(vals[0], duration)
        return cls.linear(vals[0], vals[1], duration)

    @classmethod
    def from_csv(cls, path, duration: float | None = None) -> RpmProfile:
        """Read a ``time,rpm`` CSV file (times [s] from 0, rpm > 0), optionally with a header.

        Every problem is a one-line :class:`ActivemountError` naming the row and the fix.

        Parameters
        ----------
        path : str or Path
            The CSV file.
        duration : float or None
            May shorten the profile, never extend it (default: the file's last time) [s].

        Returns
        -------
        RpmProfile
        """
        p = Path(path)
        name = p.name
        try:
            size = p.stat().st_size
        except OSError as exc:
            raise ActivemountError(f"path: cannot read {str(p)!r} "
                                   f"({exc.strerror or exc})") from None
        if not p.is_file():
            raise ActivemountError(f"path: {str(p)!r} is not a file; give a CSV of time,rpm")
        if size > MAX_RPM_FILE_BYTES:
            raise ActivemountError(f"path: {name} is {size:,} bytes, above the "
                                   f"{MAX_RPM_FILE_BYTES:,}-byte limit; resample it")
        raw = p.read_bytes()
        try:
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise ActivemountError(f"path: {name} is not UTF-8 text; give a CSV of "
                                   f"time,rpm") from None
        t, r = _parse_rpm_rows(text, name)
        prof = _checked_profile(t, r, name)
        if duration is None:
            return prof
        duration = _duration(duration)
        if duration > prof.duration * (1 + 1e-12):
            raise ActivemountError(f"duration: {duration:g} s is longer than {name} "
                                   f"({prof.duration:g} s); shorten `duration` or extend the "
                                   f"file")
        return prof.truncated(duration)

    # --- evaluation ---------------------------------------------------------------------
    @property
    def duration(self) -> float:
        """Last knot time [s]."""
        return float(self.time_s[-1])

    @property
    def min_rpm(self) -> float:
        return float(self.rpm.min())

    @property
    def max_rpm(self) -> float:
        return float(self.rpm.max())

    def truncated(self, duration: float) -> RpmProfile:
        """The profile cut short.

        Parameters
        ----------
        duration : float
            The new length [s] (at most :attr:`duration`).

        Returns
        -------
        RpmProfile
        """
        duration = min(_duration(duration), self.duration)
        keep = self.time_s < duration
        t = np.append(self.time_s[keep], duration)
        return RpmProfile(t, np.append(self.rpm[keep], self.rpm_at(duration)), self.source)

    def rpm_at(self, t) -> np.ndarray:
        """Engine speed [rev/min] (held constant outside the knots).

        Parameters
        ----------
        t : float or ndarray
            Times [s].

        Returns
        -------
        ndarray
        """
        return np.interp(np.asarray(t, dtype=float), self.time_s, self.rpm)

    def revolutions(self, t) -> np.ndarray:
        """Crank revolutions from t = 0: the exact integral of rpm / 60 (linear per segment;
        the speed is held at its end values outside the knots).

        Parameters
        ----------
        t : float or ndarray
            Times [s].

        Returns
        -------
        ndarray
        """
        t = np.asarray(t, dtype=float)
        tk, rk = self.time_s, self.rpm
        i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
        tc = np.clip(t, 0.0, tk[-1])
        tau = tc - tk[i]
        slope = (rk[i + 1] - rk[i]) / (tk[i + 1] - tk[i])
        rev = self._rev_knots[i] + (rk[i] * tau + 0.5 * slope * tau * tau) / 60.0
        return rev + (np.minimum(t, 0.0) * rk[0] + np.maximum(t - tk[-1], 0.0) * rk[-1]) / 60.0

    def crank_angle(self, t) -> np.ndarray:
        """Crank angle theta(t) = 2 pi x revolutions [rad].

        Parameters
        ----------
        t : float or ndarray
            Times [s].

        Returns
        -------
        ndarray
        """
        return 2 * np.pi * self.revolutions(t)

    def describe(self) -> dict:
        """The profile as JSON: source, duration, rpm range, knots."""
        return {"source": self.source, "duration_s": self.duration, "min_rpm": self.min_rpm,
                "max_rpm": self.max_rpm, "knots": int(self.time_s.size)}


@dataclass(frozen=True, eq=False)
class OrderExcitation:
    """The excitation force W(t) = sum_o A_o(rpm) cos(o theta(t)) [N] (``phase="sine"``:
    sin(o theta(t)), the other start at theta = 0).

    Attributes
    ----------
    profile : RpmProfile
    orders : tuple of float
        Engine orders (> 0, distinct), e.g. (2.0, 4.0).
    amplitudes : tuple of float
        Amplitude of each order [N] (> 0): constant, or at ``ref_rpm`` for ``rpm2``.
    force_law : {"constant", "rpm2"}
        ``rpm2``: A_o(rpm) = amplitude (rpm / ref_rpm)^2 (inertial forces).
    ref_rpm : float or None
        Reference speed of the ``rpm2`` law [rev/min].
    name : str
        A label of the excitation.
    phase : {"cosine", "sine"}
        Each order as cos(o theta) (default) or sin(o theta).
    drives : tuple of Drive or str
        The excitations the orders drive, ``NAME[=AMPLITUDE][@PHASE_DEG]``
        (:meth:`activemount.model.loads.Drive.parse`): input ``i`` gets
        ``Re(a_i e^{i phi_i} sum_o A_o e^{i (o theta + phase)})`` with ``a_i`` in the input's
        unit (N or N m; default 1) and the ``amplitudes`` as relative weights of the orders.
        Empty (default): the topology's first excitation with ``a = 1``, so ``amplitudes``
        are in its unit.
    """

    profile: RpmProfile
    orders: tuple
    amplitudes: tuple
    force_law: str = "constant"
    ref_rpm: float | None = None
    name: str = "orders"
    phase: str = "cosine"
    drives: tuple = ()

    def __post_init__(self):
        orders = tuple(float(o) for o in self.orders)
        if not orders or len(orders) > MAX_ORDERS:
            raise ActivemountError(f"orders: give 1 to {MAX_ORDERS} engine orders, e.g. 2,4")
        if any(not (math.isfinite(o) and 0 < o <= 1000) for o in orders):
            raise ActivemountError(f"orders: every order must be in (0, 1000], got "
                                   f"{','.join(f'{o:g}' for o in orders)}")
        if len(set(orders)) != len(orders):
            raise ActivemountError("orders: orders must be distinct")
        amps = tuple(float(a) for a in self.amplitudes)
        if len(amps) == 1 and len(orders) > 1:
            amps = amps * len(orders)
        if len(amps) != len(orders):
            raise ActivemountError(f"amplitudes: give one amplitude per order "
                                   f"({len(orders)}), got {len(amps)}")
        if any(not (math.isfinite(a) and a > 0) for a in amps):
            raise ActivemountError("amplitudes: every amplitude must be finite and > 0 N")
        validation.choice(self.force_law, "force_law", FORCE_LAWS)
        validation.choice(self.phase, "phase", ("cosine", "sine"))
        ref = self.ref_rpm
        if self.force_law == "rpm2":
            if ref is None:
                raise ActivemountError("ref_rpm: needed with `force_law` rpm2 (the speed at "
                                       "which `amplitudes` apply)")
            ref = _rpm_value(ref, "ref_rpm")
        elif ref is not None:
            raise ActivemountError("ref_rpm: applies only with `force_law` rpm2")
        object.__setattr__(self, "orders", orders)
        object.__setattr__(self, "amplitudes", amps)
        object.__setattr__(self, "ref_rpm", ref)
        object.__setattr__(self, "drives", Loads(tuple(self.drives)).drives)

    def input_gains(self, model) -> tuple:
        """The driven excitations and their complex gains ``a_i e^{i phi_i}``, checked
        against ``model`` (names, units; see ``drives``).

        Parameters
        ----------
        model : Model

        Returns
        -------
        tuple of (str, complex)

        Raises
        ------
        ActivemountError
            A drive that names no excitation of the model, or an amplitude not of the
            input's quantity.
        """
        if not self.drives:
            return ((excitations(model)[0], 1.0 + 0.0j),)
        ds = tuple(replace(d, amplitude=1.0) if d.amplitude is None else d for d in self.drives)
        return tuple((d.input, d.phasor) for d in resolve_loads(model, Loads(ds)).drives)

    def loads_dict(self, model) -> list:
        """The driven excitations as JSON: ``{"input", "amplitude", "unit", "phase_deg"}``
        each, the amplitude multiplying every order's ``amplitudes`` entry.

        Parameters
        ----------
        model : Model

        Returns
        -------
        list of dict
        """
        units = model.input_units
        return [{"input": n, "amplitude": abs(g), "unit": units[n],
                 "phase_deg": math.degrees(cmath.phase(g)) if g else 0.0}
                for n, g in self.input_gains(model)]

    def loads_text(self, model) -> str:
        """``"driving F_2nd"`` (one input at 1) or ``"driving F_2nd x 1 N, T_roll x 50 N·m at
        90°"``: what the orders excite, for the first line of a report.

        Parameters
        ----------
        model : Model

        Returns
        -------
        str
        """
        doc = self.loads_dict(model)
        if len(doc) == 1 and doc[0]["amplitude"] == 1.0 and not doc[0]["phase_deg"]:
            return f"driving {doc[0]['input']} [{unit_text(doc[0]['unit'])}]"
        parts = [f"{d['input']} x {d['amplitude']:g} {unit_text(d['unit'])}"
                 + (f" at {d['phase_deg']:g}°" if d["phase_deg"] else "") for d in doc]
        return "driving " + ", ".join(parts)

    def input_signals(self, model, t) -> dict:
        """Input name -> its signal (NT,) along ``t`` [N or N m] (``input_gains``).

        Parameters
        ----------
        model : Model
        t : ndarray (NT,)
            Times [s].

        Returns
        -------
        dict
        """
        z = np.sum(self.phasors(t), axis=1)
        return {n: np.real(g * z) for n, g in self.input_gains(model)}

    @property
    def max_freq_hz(self) -> float:
        """Highest order frequency of the run [Hz] (for the sampling check)."""
        return max(self.orders) * self.profile.max_rpm / 60.0

    @property
    def min_freq_hz(self) -> float:
        return min(self.orders) * self.profile.min_rpm / 60.0

    @property
    def duration(self) -> float:
        return self.profile.duration

    def order_amplitudes(self, rpm) -> np.ndarray:
        """The amplitude of every order, A_o(rpm) [N].

        Parameters
        ----------
        rpm : float or ndarray
            Engine speed [rev/min].

        Returns
        -------
        ndarray (..., NORDER)
        """
        a = np.asarray(self.amplitudes)
        rpm = np.asarray(rpm, dtype=float)[..., None]
        if self.force_law == "rpm2":
            return a * (rpm / self.ref_rpm) ** 2
        return np.broadcast_to(a, rpm.shape[:-1] + a.shape).copy()

    def order_frequencies(self, rpm) -> np.ndarray:
        """The frequency of every order, o rpm / 60 [Hz].

        Parameters
        ----------
        rpm : float or ndarray
            Engine speed [rev/min].

        Returns
        -------
        ndarray (..., NORDER)
        """
        return np.asarray(rpm, dtype=float)[..., None] * np.asarray(self.orders) / 60.0

    @property
    def phase_rad(self) -> float:
        """The offset of every order's cosine: 0, or -pi/2 for ``phase="sine"``."""
        return -0.5 * math.pi if self.phase == "sine" else 0.0

    def phasors(self, t) -> np.ndarray:
        """A_o(rpm(t)) e^{i (o theta(t) + phase)}: W(t) is the real part's sum.

        Parameters
        ----------
        t : ndarray (NT,)
            Times [s].

        Returns
        -------
        ndarray (NT, NORDER) complex
        """
        t = np.asarray(t, dtype=float)
        theta = self.profile.crank_angle(t)
        return self.order_amplitudes(self.profile.rpm_at(t)) * np.exp(
            1j * (theta[:, None] * np.asarray(self.orders) + self.phase_rad))

    def __call__(self, t) -> np.ndarray:
        """W(t) [N]."""
        t = np.asarray(t, dtype=float)
        theta = self.profile.crank_angle(t)
        amp = self.order_amplitudes(self.profile.rpm_at(t))
        return np.sum(amp * np.cos(theta[:, None] * np.asarray(self.orders) + self.phase_rad),
                      axis=1)

    def describe(self) -> dict:
        """The excitation as JSON: orders, amplitudes, law, phase, the rpm profile and the
        driven inputs (``drives``: as given; empty: the first excitation)."""
        return {"orders": list(self.orders), "amplitudes_n": list(self.amplitudes),
                "force_law": self.force_law, "ref_rpm": self.ref_rpm, "phase": self.phase,
                "rpm": self.profile.describe(),
                "drives": [{"input": d.input, "amplitude": d.amplitude,
                            "phase_deg": d.phase_deg} for d in self.drives]}

    def track(self, t) -> OrderTrack:
        """The excitation along a run.

        Parameters
        ----------
        t : ndarray (NT,)
            Sample times [s].

        Returns
        -------
        OrderTrack
        """
        t = np.asarray(t, dtype=float)
        z = np.sum(self.phasors(t), axis=1)
        return OrderTrack(self, t, self.profile.rpm_at(t), self.profile.crank_angle(t),
                          np.ascontiguousarray(z.real), np.asarray(self.orders, dtype=float),
                          np.ascontiguousarray(z.imag))


@dataclass(frozen=True, eq=False)
class OrderTrack:
    """An order excitation along a run: what the order controllers step with.

    Attributes
    ----------
    excitation : OrderExcitation
    timepts : ndarray (NT,)
        Sample times [s].
    rpm : ndarray (NT,)
        Engine speed [rev/min].
    theta : ndarray (NT,)
        Crank angle [rad].
    force : ndarray (NT,)
        The order pattern W(t) = Re sum_o A_o e^{i (o theta + phase)} (the first
        excitation's force [N] without ``drives``).
    orders : ndarray (NO,)
        The engine orders.
    quadrature : ndarray (NT,) or None
        Its quadrature Im sum_o A_o e^{i (o theta + phase)}: input ``i`` is
        ``Re(g_i) force - Im(g_i) quadrature`` (``OrderExcitation.input_gains``); None:
        computed from the excitation when asked.
    """

    excitation: OrderExcitation
    timepts: np.ndarray
    rpm: np.ndarray
    theta: np.ndarray
    force: np.ndarray
    orders: np.ndarray
    quadrature: np.ndarray | None = None

    def input_columns(self, model) -> tuple:
        """The input columns and the (NT, 2) signals ``[force, quadrature]`` with the (NIN_D,
        2) real weights that make each driven input's signal: ``u_i = W @ c_i``.

        Parameters
        ----------
        model : Model

        Returns
        -------
        cols : list of int
            Columns (``INPUT_NAMES``) of the driven excitations.
        weights : ndarray (NIN_D, 2)
            ``(Re g_i, -Im g_i)``.
        signals : ndarray (NT, 2)
            ``[force, quadrature]``.
        """
        q = self.quadrature
        if q is None:
            q = np.imag(np.sum(self.excitation.phasors(self.timepts), axis=1))
        names = model.kernels.INPUT_NAMES
        gains = self.excitation.input_gains(model)
        cols = [names.index(n) for n, _ in gains]
        weights = np.array([[g.real, -g.imag] for _, g in gains], dtype=float)
        return cols, weights, np.ascontiguousarray(np.stack([self.force, q], axis=1))


def order_label(order: float) -> str:
    """JSON key of an order: ``2.0 -> "2"``, ``1.5 -> "1.5"``.

    Parameters
    ----------
    order : float

    Returns
    -------
    str
    """
    return f"{order:g}"


# --- file parsing ---------------------------------------------------------------------------
def _parse_rpm_rows(text: str, name: str) -> tuple[np.ndarray, np.ndarray]:
    reader = csv.reader(io.StringIO(text))

    def rows():
        while True:
            try:
                row = next(reader)
            except StopIteration:
                return
            except csv.Error as exc:  # e.g. a field longer than csv's limit, a NUL byte
                raise ActivemountError(f"path: {name} row {reader.line_num}: not a CSV "
                                       f"row of time,rpm ({exc})") from None
            yield reader.line_num, row

    times, rpms = [], []
    header_seen = False
    for lineno, row in rows():
        cells = [c.strip() for c in row]
        if not cells or all(not c for c in cells) or cells[0].startswith("#"):
            continue
        if len(cells) != 2:
            raise ActivemountError(f"path: {name} row {lineno}: expected 2 columns "
                                   f"(time,rpm), got {len(cells)}")
        try:
            t, r = float(cells[0]), float(cells[1])
        except ValueError:
            if not times and not header_seen:  # one header line (e.g. "time_s,rpm")
                header_seen = True
                continue
            col = 1 if not validation.is_number(cells[0]) else 2  # the file is never quoted
            raise ActivemountError(f"path: {name} row {lineno}: column {col} is not a number; "
                                   f"expected two numbers (time [s], rpm)") from None
        if not (math.isfinite(t) and math.isfinite(r)):
            raise ActivemountError(f"path: {name} row {lineno}: time and rpm must be "
                                   f"finite")
        if r <= 0 or r > MAX_RPM:
            raise ActivemountError(f"path: {name} row {lineno}: rpm {r:g} must be in "
                                   f"(0, {MAX_RPM:g}]")
        if times and t <= times[-1]:
            raise ActivemountError(f"path: {name} row {lineno}: time {t:g} s is not "
                                   f"after the previous row ({times[-1]:g} s); times must "
                                   f"strictly increase")
        if not times and t != 0.0:
            raise ActivemountError(f"path: {name} row {lineno}: the first time must be "
                                   f"0 s, got {t:g}; shift the times to start at 0")
        times.append(t)
        rpms.append(r)
        if len(times) > MAX_RPM_ROWS:
            raise ActivemountError(f"path: {name} has more than {MAX_RPM_ROWS:,} rows; "
                                   f"resample it")
    if len(times) < 2:
        raise ActivemountError(f"path: {name} needs at least two rows of time,rpm, got "
                               f"{len(times)}")
    return np.array(times), np.array(rpms)


def _checked_profile(t, r, name) -> RpmProfile:
    try:
        return RpmProfile(t, r, f"file {name}")
    except ActivemountError as exc:  # already checked row by row; keep the file in front
        raise ActivemountError(f"path: {name}: {exc}") from None


def _rpm_value(value, arg: str) -> float:
    v = validation.number(value, arg)
    if not (math.isfinite(v) and 0 < v <= MAX_RPM):
        raise validation.fail(arg, f"rpm must be finite and in (0, {MAX_RPM:g}], got {value!r}")
    return v


def _duration(value) -> float:
    return validation.positive(value, "duration", "s")
