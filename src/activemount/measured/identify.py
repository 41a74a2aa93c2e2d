"""Single-mount identification from a chirp test, as on the paper's rig (Section 2.2).

A mass m sits on the mount (stiffness k, damping c, Kelvin-Voigt) and a force F drives it;
the record holds F and the mass's displacement (or velocity, or acceleration).  From the H1
receptance H = X/F (Welch averaging, coherence; :func:`activemount.measured.h1_estimate`):

- dynamic stiffness of the mount  k*(omega) = 1/H + m omega^2 = k' + i k'',
  loss factor  eta = k'' / k';
- the direct estimate: weighted least squares of k' = k and k'' = c omega over the band
  where the coherence is high;
- the half-power estimate (needs m > 0: one resonance peak): the half-power points omega_1,
  omega_2 where |H| = |H|max / sqrt 2, then the exact single-DOF relations
  rho = (omega_2^2 - omega_1^2) / (2 (omega_1^2 + omega_2^2)) = zeta sqrt(1 - zeta^2) / (1 - 2 zeta^2),
  omega_n^2 = (omega_1^2 + omega_2^2) / (2 (1 - 2 zeta^2)), k = m omega_n^2, c = 2 zeta m omega_n.
  1/|H|^2 = (k - m omega^2)^2 + (c omega)^2 is a quadratic in omega^2, so the peak and the
  half-power points are located by a least-squares quadratic through the points above
  |H|max / 2 rather than by reading bins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import validation as vd
from ..errors import ActivemountError
from ..plotting.measured import dynamic_stiffness_plot
from ..validation import snippet
from .measurement import band_hz
from .mount_models import compare_models
from .records import FORCE_COLUMN, h1_estimate, read_time_record

RESPONSE_COLUMNS = {"displacement": 0, "velocity": 1, "acceleration": 2}


@dataclass(frozen=True)
class IdentifySettings:
    """How :func:`identify_mount` estimates k and c (checked on construction).

    Attributes
    ----------
    band : tuple of float, optional
        (LO, HI) identification band [Hz] (default: from the first to the last frequency
        whose coherence reaches ``coherence_min``).
    coherence_min : float
        Coherence threshold in [0, 1) of the frequencies used.
    nperseg : int, optional
        Welch segment length of the H1 estimate (:func:`~.records.h1_estimate`).
    """

    band: tuple | None = None
    coherence_min: float = 0.9
    nperseg: int | None = None

    def __post_init__(self):
        cmin = vd.fraction(self.coherence_min, "coherence_min")
        if cmin == 1:
            raise vd.fail("coherence_min", "must be < 1 (a threshold the estimate can reach)")
        object.__setattr__(self, "coherence_min", cmin)
        object.__setattr__(self, "band", None if self.band is None else band_hz(self.band))


@dataclass
class MountIdentification:
    """Dynamic stiffness of one mount and its k, c estimates (SI).

    Attributes
    ----------
    source : str
        The record's file name.
    fs : float
        Its sampling frequency [Hz].
    mass : float
        The moving mass [kg].
    freq_hz, receptance, coherence : ndarray
        H1 estimate X/F [m/N] and its coherence.
    dynamic_stiffness : ndarray complex
        k*(omega) = k' + i k'' [N/m].
    direct : dict
        ``k``, ``c`` from k' and k''/omega over ``band_hz`` (coherence >= the threshold).
    half_power : dict or None
        ``k``, ``c``, ``damping_ratio``, ``natural_frequency_hz``, ``f1_hz``, ``f2_hz``
        (None when m = 0: no resonance).
    band_hz : tuple of float
        The identification band (LO, HI) [Hz].
    models : list of ModelFit
        Kelvin-Voigt, hysteretic and fractional models fitted to k* over the band (weighted
        by the coherence), lowest AIC first (:func:`.mount_models.compare_models`).
    """

    source: str
    fs: float
    mass: float
    freq_hz: np.ndarray
    receptance: np.ndarray = field(repr=False)
    coherence: np.ndarray = field(repr=False)
    direct: dict = field(default_factory=dict)
    half_power: dict | None = None
    band_hz: tuple = ()
    #: every element model fitted to k* over the band (:mod:`.mount_models`), best AIC first
    models: list = field(default_factory=list)

    @property
    def dynamic_stiffness(self) -> np.ndarray:
        """k*(omega) = 1/H + m omega^2 [N/m], complex."""
        return 1.0 / self.receptance + self.mass * (2 * np.pi * self.freq_hz) ** 2

    @property
    def loss_factor(self) -> np.ndarray:
        """eta = k'' / k' at each frequency."""
        ks = self.dynamic_stiffness
        return ks.imag / ks.real

    def to_dict(self) -> dict:
        """The JSON document of ``activemount identify-mount --json``.

        Returns
        -------
        dict
            ``file``, ``fs_hz``, ``mass_kg``, ``band_hz``, ``frequencies`` (in the band),
            ``direct``, ``half_power``, ``loss_factor_mean``, ``coherence_min`` (the
            smallest coherence in the band), ``models`` (each model's parameters, standard
            errors, residual, parameter count and AIC, best first) and ``best_model``.
        """
        sel = self.in_band
        ks = self.dynamic_stiffness[sel]
        return {"file": self.source, "fs_hz": self.fs, "mass_kg": self.mass,
                "band_hz": list(self.band_hz), "frequencies": int(sel.sum()),
                "direct": dict(self.direct), "half_power": self.half_power,
                "loss_factor_mean": float(np.mean(ks.imag / ks.real)),
                "coherence_min": float(self.coherence[sel].min()),
                "models": [m.to_dict() for m in self.models],
                "best_model": self.models[0].model if self.models else None}

    @property
    def in_band(self) -> np.ndarray:
        """Which frequencies lie in :attr:`band_hz` (a boolean mask of :attr:`freq_hz`)."""
        return (self.freq_hz >= self.band_hz[0]) & (self.freq_hz <= self.band_hz[1])

    def plot(self, ax=None, save=None, title: str | None = None):
        """k' and k'' over the band, the loss factor and the coherence.

        Drawn by :func:`activemount.plotting.measured.dynamic_stiffness_plot`.

        Parameters
        ----------
        ax : matplotlib Axes, pair of Axes, or None
            None (a new figure of two rows), a pair, or one Axes (k' and k'' only).
        save : str or Path, optional
            Write the figure (PNG, PDF, SVG).
        title : str, optional

        Returns
        -------
        PlotResult
        """
        return dynamic_stiffness_plot(self, ax, save, title)


def half_power(freq_hz, receptance, mass: float) -> dict:
    """Half-power estimate of k and c of a mass-on-mount receptance (see the module).

    Parameters
    ----------
    freq_hz : ndarray (NF,)
        Frequencies [Hz] across one resonance.
    receptance : ndarray (NF,) complex
        X/F [m/N].
    mass : float
        The moving mass [kg], > 0.

    Returns
    -------
    dict
        ``k`` [N/m], ``c`` [N s/m], ``damping_ratio``, ``natural_frequency_hz``,
        ``f1_hz``, ``f2_hz`` (the half-power points).
    """
    f = np.asarray(freq_hz, float)
    a = np.abs(np.asarray(receptance))
    if not mass > 0:
        raise ActivemountError("mass: the half-power method needs the moving mass > 0 kg")
    i = int(np.argmax(a))
    if i == 0 or i == a.size - 1:
        raise ActivemountError(f"no resonance peak inside the band (|H| is largest at "
                               f"{f[i]:g} Hz, its edge); widen `band`")
    lo = i
    while lo > 0 and a[lo - 1] >= 0.5 * a[i]:
        lo -= 1
    hi = i
    while hi < a.size - 1 and a[hi + 1] >= 0.5 * a[i]:
        hi += 1
    if lo == 0 or hi == a.size - 1:
        raise ActivemountError("the resonance peak reaches the band edge before |H| falls to "
                               "half; widen `band`")
    if hi - lo + 1 < 5:
        raise ActivemountError(f"only {hi - lo + 1} frequencies across the resonance; use a "
                               f"longer record or a larger `nperseg`")
    u = (2 * np.pi * f[lo:hi + 1]) ** 2
    y = 1.0 / a[lo:hi + 1] ** 2
    us = u.mean()
    coef = np.polyfit(u / us, y, 2)
    a2, a1, a0 = coef[0] / us**2, coef[1] / us, coef[2]
    if not a2 > 0:
        raise ActivemountError("the peak is not a single-DOF resonance (1/|H|^2 is not convex "
                               "in omega^2); check the record")
    ustar = -a1 / (2 * a2)
    pmin = a0 - a1**2 / (4 * a2)
    if not (ustar > 0 and pmin > 0):
        raise ActivemountError("the resonance is overdamped or the peak is ill-defined")
    half = math.sqrt(pmin / a2)
    u1, u2 = ustar - half, ustar + half
    if not u1 > 0:
        raise ActivemountError("damping too high for the half-power method (the lower "
                               "half-power point does not exist)")
    rho = (u2 - u1) / (2 * (u1 + u2))
    z2 = 0.5 * (1 - 1 / math.sqrt(1 + 4 * rho**2))
    zeta = math.sqrt(z2)
    wn = math.sqrt((u1 + u2) / (2 * (1 - 2 * z2)))
    return {"k": mass * wn**2, "c": 2 * zeta * mass * wn, "damping_ratio": zeta,
            "natural_frequency_hz": wn / (2 * math.pi), "f1_hz": math.sqrt(u1) / (2 * math.pi),
            "f2_hz": math.sqrt(u2) / (2 * math.pi)}


#: the causes a physically impossible estimate names
NEGATIVE_K = ("k = {k:.6g} N/m is not positive: no mount has a negative stiffness; the moving "
              "mass's inertia (m omega^2 = {inertia:.3g} N/m at {f:.4g} Hz with `mass` "
              "{m:g} kg) dominates 1/H: give the mass that moves with the response sensor")
NEGATIVE_ETA = ("the loss factor is negative (mean {eta:.3g}, c = {c:.6g} N s/m): the response "
                "leads the force, which no passive mount does; check the sign of the force or "
                "of the response channel, and `mass`")


def identify_mount(path, mass: float | None = None, fs: float | None = None,
                   settings: IdentifySettings | None = None) -> MountIdentification:
    """Identify one mount from a chirp record (CSV or NPY with ``time_s`` or ``fs``).

    The record has a ``force`` column [N] and one response column named ``displacement``
    [m], ``velocity`` [m/s] or ``acceleration`` [m/s^2] of the mass (for .npy, columns
    ``force,displacement`` in that order).

    Parameters
    ----------
    path : str or Path
    mass : float
        The moving mass on the mount [kg], required: k* = 1/H + m omega^2 (0 only when the
        response sensor sits on a massless fixture; > 0 for the half-power estimate).
    fs : float, optional
        Sampling frequency [Hz] of a record without ``time_s``.
    settings : IdentifySettings, optional
        Band, coherence threshold and Welch segment length.

    Returns
    -------
    MountIdentification

    Raises
    ------
    ActivemountError
        Bad input, or an estimate no mount can have (a stiffness <= 0, a negative loss
        factor), naming the cause.
    """
    if mass is None:
        raise vd.fail("mass", "required: the moving mass on the mount [kg] (k* = 1/H + m "
                              "omega^2); 0 only for a massless fixture at the response sensor")
    mass = vd.nonnegative(mass, "mass", "kg")
    s = IdentifySettings() if settings is None else settings
    if not isinstance(s, IdentifySettings):
        raise vd.fail("settings", f"must be an IdentifySettings, got {type(s).__name__}")
    coherence_min, band = s.coherence_min, s.band
    p = Path(path)
    channels = None
    if p.suffix.lower() == ".npy":
        channels = f"{FORCE_COLUMN},displacement"
    cols, names, fs = read_time_record(p, fs, channels)
    if FORCE_COLUMN not in cols:
        raise ActivemountError(f"{p.name}: no {FORCE_COLUMN!r} column; columns: "
                               f"{snippet(','.join(names), 60)}")
    resp = [n for n in names if n in RESPONSE_COLUMNS]
    if len(resp) != 1:
        raise ActivemountError(f"{p.name}: needs exactly one response column named "
                               f"displacement, velocity or acceleration, found "
                               f"{snippet(','.join(resp) or 'none', 40)}")
    f, H, coh = h1_estimate(cols[FORCE_COLUMN], cols[resp[0]], fs, s.nperseg)
    H, coh = H[:, 0], coh[:, 0]
    order = RESPONSE_COLUMNS[resp[0]]
    H = H / (1j * 2 * np.pi * f) ** order
    if band is None:
        good = coh >= coherence_min
        if not good.any():
            raise ActivemountError(f"{p.name}: coherence never reaches {coherence_min:g}; "
                                   f"check the channels or lower `coherence_min`")
        band = band_hz((float(f[good][0]), float(f[good][-1])))
    lo, hi = band
    sel = (f >= lo) & (f <= hi)
    use = sel & (coh >= coherence_min)
    if use.sum() < 3:
        raise ActivemountError(f"{p.name}: fewer than 3 frequencies in {lo:g}-{hi:g} Hz with "
                               f"coherence >= {coherence_min:g}; widen `band`")
    w = 2 * np.pi * f[use]
    ks = 1.0 / H[use] + mass * w**2
    # a relative error e of H gives |k*| e |1/(H k*)| in k*: weight by |H k*|^2 (where the
    # mass term does not cancel 1/H), times the coherence
    wt = np.abs(H[use] * ks) ** 2 * coh[use]
    k = float(np.sum(wt * ks.real) / np.sum(wt))
    c = float(np.sum(wt * w * ks.imag) / np.sum(wt * w * w))
    if not k > 0:
        fk = float(np.median(f[use]))
        raise ActivemountError(NEGATIVE_K.format(k=k, inertia=mass * (2 * np.pi * fk) ** 2,
                                                 f=fk, m=mass))
    eta = float(np.mean(ks.imag / ks.real))
    if c < 0 or eta < 0:
        raise ActivemountError(NEGATIVE_ETA.format(eta=eta, c=c))
    direct = {"k": k, "c": c}
    hp = None
    if mass > 0:
        hp = half_power(f[sel], H[sel], mass)
    models = compare_models(f[use], ks, coh[use])
    return MountIdentification(p.name, fs, float(mass), f, H, coh, direct, hp, (lo, hi),
                               models)
