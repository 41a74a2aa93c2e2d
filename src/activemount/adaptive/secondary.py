"""Secondary-path strategies of filtered-x algorithms: the model's, a measured one, online.

The secondary path S (actuator -> error sensor, as a ZOH controller at ``fs`` sees it) is what
FxLMS filters its reference through.  :class:`~activemount.adaptive.fxlms.FxLMS` takes its
estimate S^ from one strategy, its ``secondary_path`` field:

- :class:`ModelPath` (the default): the model's closed-form compliance H'_j3 times the
  zero-order hold's sinc(w T / 2) e^{-i w T / 2} (:func:`secondary_path`);
- :class:`MeasuredPath`: a measured estimate, any callable ``f(sensors, actuators, freq_hz,
  fs) -> (NE, NA, NC)`` such as :class:`activemount.measured.secondary.MeasuredSecondaryPath`;
- :class:`OnlinePath`: no model at all, the path identified while the controller runs, with
  auxiliary noise (Eriksson's method, :mod:`activemount.adaptive.online`).

Also here: :func:`preconditioner`, the multi-channel filter matrix ``Q = S^ (S^^H S^ +
beta I)^-1`` of the preconditioned update (adaptive runs and order control).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import validation
from ..control.zeroing import position_gains
from ..errors import ActivemountError
from ..model.outputs import state_maps


def secondary_path(model, actuator: str, sensor: str, freq_hz, fs: float) -> np.ndarray:
    """Model secondary path actuator -> sensor seen by a ZOH controller at ``fs`` [m/N].

    H'_j3(omega) from the generated kernels (closed form or numeric elimination) times the
    hold's sinc(omega T/2) e^{-i omega T/2}.  A sensor with a feedthrough ``D`` from the
    actuator (a load cell under the active mount: the actuator's own force; an acceleration
    of the body it pushes) reads it from the force held over the step before the sample
    (:func:`activemount.timedomain.simulate.sensor_maps`): that part is ``D e^{-i omega T}``,
    the rest ``(H'_j3 - D)`` has the hold's factor.

    Parameters
    ----------
    model : Model
    actuator, sensor : str
        The actuator and the (linear) position.
    freq_hz : float or sequence of float
        Frequencies [Hz].
    fs : float
        Sampling (control) frequency [Hz].

    Returns
    -------
    ndarray (NF,) complex
    """
    j = model.outputs.index(sensor)
    d = state_maps(model)[3][j, model.inputs.index(actuator)] if model.rate_maps.rows else 0.0
    out = []
    for f in np.atleast_1d(freq_hz):
        _, g_act = position_gains(model, float(f), actuator)
        wt = 2 * np.pi * f / fs
        out.append((g_act[j] - d) * np.sinc(wt / (2 * np.pi)) * np.exp(-0.5j * wt)
                   + d * np.exp(-1j * wt))
    return np.array(out)


def model_paths(model, sensors, actuators, freqs, fs: float) -> np.ndarray:
    """:func:`secondary_path` of every sensor and actuator, (NE, NA, NC) [m/N].

    Parameters
    ----------
    model : Model
    sensors, actuators : sequence of str
    freqs : sequence of float
        Reference components [Hz].
    fs : float
        Sampling frequency [Hz].

    Returns
    -------
    ndarray (NE, NA, NC) complex
    """
    S = np.empty((len(sensors), len(actuators), len(freqs)), complex)
    for i, sen in enumerate(sensors):
        for j, act in enumerate(actuators):
            S[i, j] = secondary_path(model, act, sen, freqs, fs)
    return S


def preconditioner(S_hat: np.ndarray, regularization: float) -> np.ndarray:
    """``Q = S^ (S^^H S^ + beta I)^-1`` over the last two axes (NE, NA).

    Parameters
    ----------
    S_hat : ndarray (..., NE, NA) complex
        Secondary-path estimates.
    regularization : float
        beta relative to the mean eigenvalue: ``beta = regularization x trace(S^^H S^) /
        NA``; 0: the pseudo-inverse ``(S^^+)^H`` (minimum norm where S^ is rank deficient).

    Returns
    -------
    ndarray (..., NE, NA) complex
    """
    S_hat = np.asarray(S_hat, complex)
    SH = np.conj(np.swapaxes(S_hat, -1, -2))  # (..., NA, NE)
    if regularization == 0.0:
        return np.conj(np.swapaxes(np.linalg.pinv(S_hat), -1, -2))
    H = SH @ S_hat
    na = H.shape[-1]
    beta = regularization * np.real(np.trace(H, axis1=-2, axis2=-1)) / na
    P = np.linalg.solve(H + beta[..., None, None] * np.eye(na), SH)  # (..., NA, NE)
    return np.conj(np.swapaxes(P, -1, -2))


class SecondaryPath:
    """Where a filtered-x algorithm takes its secondary-path estimate S^ from."""

    #: ``model``, ``measured`` or ``online``
    kind: ClassVar[str] = ""

    @property
    def label(self) -> str | None:
        """What the run's JSON settings name the estimate by (None: the model's)."""
        return self.kind

    def describe(self) -> str:
        """One phrase on the estimate, for reports."""
        return self.kind

    def estimate(self, model, sensors, actuators, freqs, fs: float) -> np.ndarray:
        """S^ (NE, NA, NC) [m/N] at the reference components ``freqs`` [Hz].

        Parameters
        ----------
        model : Model
        sensors, actuators : tuple of str
        freqs : tuple of float
        fs : float

        Returns
        -------
        ndarray (NE, NA, NC) complex
        """
        raise NotImplementedError


@dataclass(frozen=True)
class ModelPath(SecondaryPath):
    """The model's closed-form secondary paths with the hold (:func:`model_paths`)."""

    kind: ClassVar[str] = "model"

    @property
    def label(self) -> None:
        return None

    def describe(self) -> str:
        return "the model's closed form"

    def estimate(self, model, sensors, actuators, freqs, fs: float) -> np.ndarray:
        return model_paths(model, sensors, actuators, freqs, fs)


@dataclass(frozen=True, eq=False)
class MeasuredPath(SecondaryPath):
    """A measured estimate in place of the model's.

    Parameters
    ----------
    source : callable
        ``f(sensors, actuators, freq_hz, fs) -> (NE, NA, NC)`` complex S^ [m/N], e.g. a
        :class:`activemount.measured.secondary.MeasuredSecondaryPath` read from FRF or FIR
        files (its ``spec`` names it in reports).
    """

    kind: ClassVar[str] = "measured"

    source: object = None

    def __post_init__(self):
        if not callable(self.source):
            raise ActivemountError(f"secondary_path: a measured path must be a callable "
                                   f"f(sensors, actuators, freq_hz, fs) -> S^ (NE, NA, NC) "
                                   f"such as activemount.measured.MeasuredSecondaryPath, got "
                                   f"{type(self.source).__name__}")

    @property
    def label(self) -> str:
        return getattr(self.source, "spec", "") or self.kind

    def describe(self) -> str:
        return f"measured ({self.label})"

    def estimate(self, model, sensors, actuators, freqs, fs: float) -> np.ndarray:
        shape = (len(sensors), len(actuators), len(freqs))
        S = np.asarray(self.source(sensors, actuators, freqs, fs), complex)
        if S.shape != shape or not np.all(np.isfinite(S)):
            raise ActivemountError(f"secondary_path: the measured path returned {S.shape} "
                                   f"values (finite: {bool(np.all(np.isfinite(S)))}); S^ "
                                   f"must be finite of shape (sensors, actuators, components) "
                                   f"= {shape}")
        _compare_with_model(S, model_paths(model, sensors, actuators, freqs, fs), sensors,
                            actuators, freqs)
        return S


#: a measured secondary path this far [dB] from the model's is warned about before the run
MEASURED_MISMATCH_DB = 40.0


def _compare_with_model(S_hat, S, sensors, actuators, freqs) -> None:
    """Warn when a measured estimate's magnitude is more than :data:`MEASURED_MISMATCH_DB`
    from the model's at some component: wrong units, wrong channel, a broken file."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        db = 20 * np.log10(np.abs(S_hat) / np.abs(S))
    bad = ~np.isfinite(db) | (np.abs(db) > MEASURED_MISMATCH_DB)
    if not bad.any():
        return
    i, j, c = np.unravel_index(int(np.argmax(np.where(np.isfinite(db), np.abs(db), np.inf))),
                               db.shape)
    d = db[i, j, c]
    how = f"{d:+.0f} dB" if np.isfinite(d) else "infinitely"
    warnings.warn(f"secondary_path: the measured path {actuators[j]} -> {sensors[i]} differs "
                  f"from the model's by {how} at {freqs[c]:g} Hz (|S^| {abs(S_hat[i, j, c]):.3g}"
                  f", the model's {abs(S[i, j, c]):.3g} m/N; more than "
                  f"{MEASURED_MISMATCH_DB:g} dB): check its units (m/N), its channel and its "
                  f"file", RuntimeWarning, stacklevel=4)


@dataclass(frozen=True)
class OnlinePath(SecondaryPath):
    """The path identified online with auxiliary noise, no model (Eriksson's method; see
    :mod:`activemount.adaptive.online`).  One error sensor and one actuator.

    Parameters
    ----------
    aux_noise : float
        RMS of the auxiliary noise added to the actuator [N], > 0.
    sp_length : int
        Taps of the identified FIR at ``fs``, in [1, 4096].
    sp_mu : float
        Its normalised step size, in (0, 2).
    aux_band_hz : (float, float) or None
        Band of the noise [Hz] (default half the lowest to 1.5 times the highest reference
        frequency, at most 0.45 fs).
    disturbance_mu : float
        Step of the disturbance canceller in [0, 2) (0: Eriksson's original method).
    sp_warmup : float
        Identification time after switch-on before the control filter starts [s], >= 0.
    sp_track : float
        Scales the identification step once the control runs, in [0, 1] (0: frozen).
    """

    kind: ClassVar[str] = "online"

    aux_noise: float = 0.5
    sp_length: int = 256
    sp_mu: float = 0.01
    aux_band_hz: tuple | None = None
    disturbance_mu: float = 1e-3
    sp_warmup: float = 1.0
    sp_track: float = 0.0

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "aux_noise", validation.positive(self.aux_noise, "aux_noise", "N"))
        set_(self, "sp_length", validation.integer(self.sp_length, "sp_length", 1, 4096))
        dmu = validation.finite(self.disturbance_mu, "disturbance_mu")
        if not 0 <= dmu < 2:
            raise validation.fail("disturbance_mu", f"must be in [0, 2), got {dmu:g}")
        set_(self, "disturbance_mu", dmu)
        warmup = validation.finite(self.sp_warmup, "sp_warmup", "s")
        if warmup < 0:
            raise validation.fail("sp_warmup", f"must be >= 0 s, got {warmup:g}")
        set_(self, "sp_warmup", warmup)
        set_(self, "sp_track", validation.fraction(self.sp_track, "sp_track"))
        mu = validation.finite(self.sp_mu, "sp_mu")
        if not 0 < mu < 2:
            raise validation.fail("sp_mu", f"the normalised step size must be in (0, 2), got "
                                           f"{mu:g}")
        set_(self, "sp_mu", mu)

    def describe(self) -> str:
        return (f"identified online ({self.aux_noise:g} N auxiliary noise, {self.sp_length} "
                f"taps, {self.sp_warmup:g} s before the control)")

    def estimate(self, model, sensors, actuators, freqs, fs: float) -> np.ndarray:
        raise ActivemountError("secondary_path: an online path is identified during the run "
                               "(activemount.adaptive.run.run_adaptive), not estimated before")

    def check_run(self, duration: float, switch_on: float) -> None:
        """The warm-up must end before the run does.

        Parameters
        ----------
        duration : float
            The run's length [s].
        switch_on : float
            The control's start [s].
        """
        if not self.sp_warmup < duration - switch_on:
            raise validation.fail("sp_warmup", f"must be in [0, duration - switch_on) = [0, "
                                               f"{duration - switch_on:g}) s, got "
                                               f"{self.sp_warmup:g}")
