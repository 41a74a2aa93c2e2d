"""The settings every time-domain run shares: channels, timing, measurement noise, seed.

One :class:`RunSettings` serves :func:`activemount.timedomain.scenarios.run_scenario`,
:func:`activemount.adaptive.run.run_adaptive` (with a model, measured or online secondary
path) and :func:`activemount.orders.runup.run_runup`.  The fields are validated
on construction (the error names the field): the RMS window inside the run and holding a
sample, the switch-on before the end.  A run-up takes its duration from its rpm profile
(``duration`` and ``window`` have no role there; its ``switch_on`` is checked against the
profile too).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .. import validation
from .saturation import DEFAULT_LEAK, DEFAULT_STRATEGY, STRATEGIES, limit_items

#: sensor-noise SNR range [dB]: below, noise buries the signal; above, it is below round-off
MIN_SNR_DB, MAX_SNR_DB = -100.0, 3000.0
#: above this SNR [dB] the noise is below float64 resolution of the signal (2^-52: ~313 dB)
NOISELESS_SNR_DB = 320.0


@dataclass(frozen=True)
class RunSettings:
    """Channels, timing, noise and seed of one time-domain run.

    Parameters
    ----------
    error_sensor : str, sequence of str or None
        Named position(s) measured as the error (a comma-separated string may list several);
        default the topology's first linear one.  Adaptive runs and run-ups.
    actuator : str, sequence of str or None
        Actuator(s) driven; default the topology's first.
    duration : float
        Simulated time [s], > 0 (a run-up's is its rpm profile's).
    fs : float
        Sampling (and control) frequency [Hz], > 0.
    window : (float, float)
        Steady-state RMS window [s], 0 <= start < stop <= duration.
    switch_on : float
        Control start [s], in [0, duration) (0: from the first sample, as the paper).
    snr_db : float or None
        Measurement noise on the error sensor(s): white, seeded, with power = (uncontrolled
        sensor power) / 10^(snr/10); None: no noise.  Adaptive runs.
    seed : int
        Seed of every random draw of the run (noise excitation, measurement noise, auxiliary
        noise), >= 0.
    actuator_limits : dict, sequence or str
        Force limits overriding the topology's ``force_limit`` per actuator: name -> value
        (SI or with units), or ``"NAME=VALUE"`` items
        (:func:`~activemount.timedomain.saturation.limit_items`); each > 0.  Adaptive runs
        and run-ups.
    saturation : {"clip", "leak", "rescale"}
        What a saturated sample does to the weights
        (:mod:`~activemount.timedomain.saturation`); default ``rescale``.
    saturation_leak : float
        Weight leakage per saturated sample of ``leak``, in (0, 1).
    """

    error_sensor: str | tuple | None = None
    actuator: str | tuple | None = None
    duration: float = 4.05
    fs: float = 15000.0
    window: tuple = (4.0, 4.05)
    switch_on: float = 0.0
    snr_db: float | None = None
    seed: int = 0
    actuator_limits: tuple = ()
    saturation: str = DEFAULT_STRATEGY
    saturation_leak: float = DEFAULT_LEAK

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "fs", validation.positive(self.fs, "fs", "Hz"))
        set_(self, "duration", validation.positive(self.duration, "duration", "s"))
        try:
            t0, t1 = self.window
        except (TypeError, ValueError):
            raise validation.fail("window", f"expected (start, stop) in s, got "
                                            f"{validation.snippet(self.window)}") from None
        t0, t1 = validation.window(t0, t1, self.duration, tol=0.5 / self.fs, fs=self.fs)
        set_(self, "window", (float(t0), float(t1)))
        set_(self, "switch_on", validation.start_time(self.switch_on, self.duration))
        if self.snr_db is not None:
            set_(self, "snr_db", check_snr(self.snr_db))
        set_(self, "seed", validation.integer(self.seed, "seed", minimum=0))
        set_(self, "actuator_limits", limit_items(self.actuator_limits))
        validation.choice(self.saturation, "saturation", STRATEGIES)
        set_(self, "saturation_leak", validation.interval(self.saturation_leak,
                                                          "saturation_leak", 0.0, 1.0, "()"))

    def switch_on_step(self) -> int:
        """The first sample at or after :attr:`switch_on`."""
        return int(math.ceil(self.switch_on * self.fs - 1e-9))

    def sensors(self, model) -> tuple:
        """The error sensor(s) of ``model``: :attr:`error_sensor` checked (linear, distinct),
        or the topology's first linear position.

        Parameters
        ----------
        model : Model

        Returns
        -------
        tuple of str
        """
        names = model.linear_outputs[:1] if self.error_sensor is None else self.error_sensor
        return validation.positions(model, names, "error_sensor", linear=True)

    def actuators(self, model) -> tuple:
        """The actuator(s) of ``model``: :attr:`actuator` checked, or the topology's first.

        Parameters
        ----------
        model : Model

        Returns
        -------
        tuple of str
        """
        return validation.actuators(model, self.actuator, "actuator")

    def steps(self, duration: float | None = None) -> int:
        """Samples of a run at :attr:`fs`, or a one-line error when they would not fit in
        memory.

        Parameters
        ----------
        duration : float or None
            The run's length [s] (default :attr:`duration`).

        Returns
        -------
        int
        """
        return validation.check_steps(self.duration if duration is None else duration, self.fs)


def check_snr(snr_db) -> float:
    """A measurement-noise SNR [dB]: finite and >= :data:`MIN_SNR_DB`.

    Parameters
    ----------
    snr_db : float
        Signal-to-noise ratio [dB].

    Returns
    -------
    float
    """
    snr_db = validation.finite(snr_db, "snr_db", "dB")
    if snr_db < MIN_SNR_DB:
        raise validation.fail("snr_db", f"must be >= {MIN_SNR_DB:g} dB (noise at most 10^5 "
                                        f"times the signal RMS), got {snr_db:g}")
    if snr_db > NOISELESS_SNR_DB:
        warnings.warn(f"snr_db: {snr_db:g} dB adds no noise a float64 signal can hold (past "
                      f"~{NOISELESS_SNR_DB:g} dB the noise is below its resolution): the run "
                      f"is noise-free; leave `snr_db` out for that", UserWarning, stacklevel=3)
    return snr_db


def noise_rms_at(p_sig, snr_db: float):
    """Noise RMS for signal power ``p_sig`` at ``snr_db``: ``sqrt(p_sig / 10^(snr/10))``.

    Above :data:`MAX_SNR_DB` (3000 dB) the noise is ~1e-150 of the signal, far below float64
    resolution (~320 dB) already: the same result as any higher SNR, and 10^(snr/10) stays
    finite (1e308 dB was an OverflowError).

    Parameters
    ----------
    p_sig : float or ndarray
        Signal power [m^2].
    snr_db : float
        Signal-to-noise ratio [dB].

    Returns
    -------
    float or ndarray
        The noise RMS [m].
    """
    return np.sqrt(p_sig / 10 ** (min(snr_db, MAX_SNR_DB) / 10))


def measurement_noise(settings: RunSettings, p_sig, shape, seed_offset: int = 0):
    """Seeded white measurement noise of ``shape`` (NT, ...) at ``settings.snr_db`` for
    signal power ``p_sig`` per channel: (noise, its RMS per channel), or (zeros, None)
    without noise.

    Parameters
    ----------
    settings : RunSettings
    p_sig : ndarray
        Power of the uncontrolled sensor signal per channel [m^2].
    shape : tuple
        Shape of the noise, the channels last.
    seed_offset : int
        Added to ``settings.seed`` (a run drawing other noise from the seed first).

    Returns
    -------
    (ndarray, ndarray or None)
    """
    if settings.snr_db is None:
        return np.zeros(shape), None
    rng = np.random.default_rng(settings.seed + seed_offset)
    rms = noise_rms_at(p_sig, settings.snr_db)
    return rng.standard_normal(shape) * rms, rms
