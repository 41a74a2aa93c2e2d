"""Order analysis of engine run-ups: order cuts, Campbell diagrams, force per order.

**Order cuts by a tracked DFT in the crank-angle domain** (not Vold-Kalman).  The complex
amplitude of order ``o`` at sample k is the Hann-weighted DFT along the crank angle

    A_o(k) = (2 / int w) int w(theta - theta_k) y(theta) e^{-i o theta} dtheta,

(``y ~ Re(A_o e^{i o theta})``), ``w`` a Hann window ``Theta`` long: a whole number of crank
revolutions (:func:`default_window_revs`) in which every analysed order completes whole
cycles, so that the other orders fall on the window's spectral nulls at constant speed, and
its sidelobes (falling as 1/order^3) keep the leakage of a strong order into a weak one small
while amplitudes change along a run-up.  The integrals are trapezoids over the samples with
the window ends interpolated in angle, via three cumulative sums per signal (the Hann window
is three complex exponentials): O(N), no tuning parameter beyond the window, and exact use of
the simulated crank angle (no tacho estimation is needed).  Vold-Kalman filtering would
separate *crossing* orders with a chosen bandwidth, but needs a large banded solve per order
and a weighting factor to tune; the orders of one engine never cross, so the tracked DFT is
enough.  Its price: the amplitude is averaged over the window (4 revolutions by default:
0.2 s at 1200 rpm, 40 ms at 6000 rpm), which smooths a sweep through a sharp resonance;
samples whose window does not fit inside the record are left out.

The **Campbell diagram** is an STFT (Hann window, amplitude scaling) in dB re 1 um with the
order lines ``f = o rpm / 60``.  The figures are :mod:`activemount.plotting.orders`'s.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import validation
from ..atomic import atomic_path
from ..errors import ActivemountError
from ..plotting.orders import order_cuts_plot
from .profiles import order_label

#: Order cuts kept in :meth:`RunupResult.to_xarray` (decimated evenly over the valid samples).
MAX_CUT_POINTS = 2000
#: Attenuation is capped here [dB] (perfect cancellation is round-off).
MAX_ATTENUATION_DB = 300.0


def default_window_revs(orders, min_revs: float = 4.0) -> float:
    """Smallest multiple of the common period of ``orders`` (in revolutions) >= ``min_revs``.

    The common period is the smallest R in 1..24 revolutions with o R an integer for every
    order (1 for integer orders, 2 for half orders); orders without one get ``min_revs``.
    """
    base = None
    for r in range(1, 25):
        if all(abs(o * r - round(o * r)) < 1e-9 for o in orders):
            base = r
            break
    if base is None:
        return float(min_revs)
    return float(base * math.ceil(min_revs / base - 1e-12))


def tracked_dft(y, theta, order: float, window_revs: float):
    """Complex amplitude of ``order`` in ``y`` along the crank angle ``theta`` [rad].

    Hann-weighted DFT over ``window_revs`` revolutions centred on each sample (see the
    module docstring), by three cumulative trapezoid sums.

    Parameters
    ----------
    y : ndarray (NT,) or (NT, M)
    theta : ndarray (NT,)
        Strictly increasing crank angle [rad].
    order : float
    window_revs : float
        Window length in revolutions.

    Returns
    -------
    A : ndarray, like ``y``, complex
        ``y ~ Re(A e^{i order theta})``; NaN where the window does not fit in the record.
    """
    y = np.asarray(y, dtype=float)
    theta = np.asarray(theta, dtype=float)
    one = y.ndim == 1
    Y = y[:, None] if one else y
    width = 2 * np.pi * window_revs
    g = Y * np.exp(-1j * order * theta)[:, None]
    lo, hi = theta - width / 2, theta + width / 2
    valid = (lo >= theta[0]) & (hi <= theta[-1])
    A = np.full(g.shape, np.nan + 0j)
    if valid.any():
        th_v, lo_v, hi_v = theta[valid], lo[valid], hi[valid]
        # Hann w = 1/2 + e^{i 2 pi (th - th_k)/width}/4 + e^{-i ...}/4 over [lo, hi]
        acc = 0.5 * _window_integral(g, theta, lo_v, hi_v)
        for sign in (1.0, -1.0):
            rot = np.exp(1j * sign * 2 * np.pi * theta / width)[:, None]
            part = _window_integral(g * rot, theta, lo_v, hi_v)
            acc += 0.25 * np.exp(-1j * sign * 2 * np.pi * th_v / width)[:, None] * part
        A[valid] = acc * (4.0 / width)  # 2 / int(w) with int(w) = width / 2
    return A[:, 0] if one else A


def _window_integral(g, theta, lo, hi):
    """int_lo^hi g dtheta (trapezoid; window ends interpolated in angle), per window."""
    C = np.zeros(g.shape, complex)
    np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(theta)[:, None], axis=0, out=C[1:])
    return _interp_cum(C, theta, hi) - _interp_cum(C, theta, lo)


def _interp_cum(C, theta, x):
    i = np.clip(np.searchsorted(theta, x, side="right") - 1, 0, theta.size - 2)
    a = ((x - theta[i]) / (theta[i + 1] - theta[i]))[:, None]
    return (1 - a) * C[i] + a * C[i + 1]


def campbell(y, fs: float, rpm, nperseg: int | None = None, overlap: float = 0.75) -> dict:
    """STFT of ``y`` in dB re 1 um (amplitude of a tone) with the rpm at each frame.

    Returns a dict of ``t`` (NS,) [s], ``f`` (NF,) [Hz], ``rpm`` (NS,), ``db`` (NF, NS).
    """
    from scipy.signal import stft

    y = np.asarray(y, dtype=float)
    if nperseg is None:
        nperseg = int(2 ** round(math.log2(max(fs * 0.2, 16))))
    nperseg = int(min(nperseg, y.size))
    f, t, Z = stft(y, fs=fs, window="hann", nperseg=nperseg,
                   noverlap=int(overlap * nperseg), boundary=None, padded=False)
    amp = 2 * np.abs(Z)  # a tone of amplitude a gives |Z| = a / 2
    db = 20 * np.log10(np.maximum(amp, 1e-300) / 1e-6)
    r = np.interp(t, np.arange(y.size) / fs, np.asarray(rpm, dtype=float))
    return {"t": t, "f": f, "rpm": r, "db": db}


@dataclass
class RunupResult:
    """An order excitation simulated without and with control (:func:`run_runup`).

    Attributes
    ----------
    topology, algorithm : str
    excitation : OrderExcitation
    settings : OrderControlSettings (validated)
    fs : float [Hz]
    timepts, rpm, theta : ndarray (NT,)
        Sample times [s], engine speed [rev/min], crank angle [rad].
    outputs : tuple of str
        Every named position.
    excitation_force : ndarray (NT,) [N]
    y_before, y_after : ndarray (NT, NOUT) [m]
    forces : ndarray (NT, NA) [N]
        Actuator forces of the controlled run.
    n_done : int
        Steps completed (NT unless the divergence guard stopped the run).
    divergence_cause : str or None
        The measured cause, as a one-line message naming the flag to change.
    skip_s : float
        Start-up excluded from the metrics [s].
    weights : ndarray (NA, NO) complex or None
        Final narrowband weights z = wc - i ws [N] (force phasor of each order).
    weight_history : (times (NH,), ndarray (NH, NA, NO) complex) or None
    """

    topology: str
    algorithm: str
    excitation: object
    settings: object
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
    _cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        if self.window_revs is None:
            self.window_revs = default_window_revs(self.orders)

    # --- basic properties ---------------------------------------------------------------
    @property
    def orders(self) -> tuple:
        return self.excitation.orders

    @property
    def sensors(self) -> tuple:
        return self.settings.sensors

    @property
    def actuators(self) -> tuple:
        return self.settings.actuators

    @property
    def force_limit(self) -> float:
        return self.settings.force_limit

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
        """Tracked-DFT complex amplitude [m] of every position, (NT, NOUT) (NaN where the
        window does not fit), for ``order`` (default the first)."""
        order = self.orders[0] if order is None else float(order)
        key = ("y", which, order)
        if key not in self._cache:
            if which not in ("before", "after"):
                raise ActivemountError(f"which: must be before or after, got {which!r}")
            if which == "after":
                self._check()
            y = self.y_before if which == "before" else self.y_after
            self._cache[key] = tracked_dft(y, self.theta, order, self.window_revs)
        return self._cache[key]

    def force_amplitudes(self, order: float | None = None):
        """Tracked-DFT complex amplitude [N] of each actuator's force, (NT, NA)."""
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
        """RMS [m] of one order over the metric samples, pooled over ``positions`` (default
        the error sensors): sqrt(mean |A|^2 / 2)."""
        cols = [self._position(p) for p in (positions or self.sensors)]
        m = self.metric_mask()
        A = self.order_amplitudes(which, order)[m][:, cols]
        if A.size == 0:
            raise ActivemountError("duration: no order-analysis window fits after the first "
                                   f"{self.skip_s:g} s; make the run longer")
        return float(np.sqrt(np.mean(np.abs(A) ** 2) / 2))

    def attenuation_db(self, order: float, positions=None) -> float:
        """20 log10(order RMS before / after) [dB] at the error sensors (capped at 300)."""
        b = self.order_rms(order, "before", positions)
        a = self.order_rms(order, "after", positions)
        if a == b:
            return 0.0
        return min(MAX_ATTENUATION_DB, 20 * math.log10(b / max(a, 1e-300)))

    def optimum(self, rpm=None):
        """:func:`activemount.order_control.order_optimum` at ``rpm`` (default: the decimated
        order-cut samples) for the error sensors and actuators of this run."""
        from .control import order_optimum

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
    def to_dict(self) -> dict:
        """The JSON of ``activemount runup --json``.

        ``orders[o]``: ``attenuation_db`` (order RMS at the error sensors before over after,
        in dB, after ``skip_s``), ``max_residual_um`` (the largest order amplitude at any error
        sensor after control, after ``skip_s``) and ``rpm_at_max``; ``positions[P]``: the RMS of
        every position over t >= ``skip_s`` before and after; ``actuator_force_max_n``: the
        largest |force| of any actuator over the whole run.
        """
        self._check()
        m = self.metric_mask()
        cols = [self._position(p) for p in self.sensors]
        orders = {}
        for o in self.orders:
            A = np.abs(self.order_amplitudes("after", o)[:, cols])
            A = np.where(m[:, None], A, -np.inf)
            k, _ = np.unravel_index(int(np.argmax(A)), A.shape)
            orders[order_label(o)] = {"attenuation_db": self.attenuation_db(o),
                                      "max_residual_um": float(A.max()) * 1e6,
                                      "rpm_at_max": float(self.rpm[k])}
        sl = self.timepts >= self.skip_s - 1e-12
        rb = np.sqrt(np.mean(self.y_before[sl] ** 2, axis=0))
        ra = np.sqrt(np.mean(self.y_after[sl] ** 2, axis=0))
        positions = {p: {"rms_before_um": float(rb[j]) * 1e6, "rms_after_um": float(ra[j]) * 1e6}
                     for j, p in enumerate(self.outputs)}
        fmax = float(np.abs(self.forces).max()) if self.forces.size else 0.0
        return {"topology": self.topology, "orders": orders, "positions": positions,
                "actuator_force_max_n": fmax}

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
        ds = xr.Dataset(
            {"rpm": (("time",), self.rpm, {"units": "rev/min"}),
             "crank_angle": (("time",), self.theta, {"units": "rad"}),
             "excitation": (("time",), self.excitation_force, {"units": "N"}),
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
                    "sensor": list(self.sensors), "order": ol},
            attrs={"topology": self.topology, "algorithm": self.algorithm, "fs_hz": self.fs,
                   "skip_s": self.skip_s, "window_revs": self.window_revs,
                   "force_limit_n": self.force_limit,
                   "settings": json.dumps(self.settings.to_dict()),
                   "excitation": json.dumps(self.excitation.describe()),
                   "summary": json.dumps(self.to_dict())})
        return ds

    def campbell(self, position: str | None = None, which: str = "before",
                 nperseg: int | None = None) -> dict:
        """:func:`campbell` (STFT in dB re 1 um) of one position of the run.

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
            ``t``, ``f``, ``rpm``, ``db`` as :func:`campbell` returns them.
        """
        j = self._position(position or self.sensors[0])
        if which == "after":
            self._check()
        y = (self.y_before if which == "before" else self.y_after)[:, j]
        return campbell(y, self.fs, self.rpm, nperseg)

    def plot(self, ax=None, position: str | None = None, **kw):
        """Order cuts before/after at ``position`` (default the first error sensor) with the
        per-rpm optimum (:func:`activemount.plotting.orders.order_cuts_plot`)."""
        return order_cuts_plot(self, ax=ax, position=position, **kw)


def write_netcdf(result: RunupResult, path) -> Path:
    """Write :meth:`RunupResult.to_xarray` atomically (:mod:`activemount.atomic`).

    Refuses non-finite data (nothing is written)."""
    ds = result.to_xarray()
    for name, var in ds.variables.items():
        if var.dtype.kind == "f" and not np.all(np.isfinite(var.values)):
            raise ActivemountError(f"result: {name} has non-finite values; nothing written")
    path = Path(path)
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="scipy")
    return path
