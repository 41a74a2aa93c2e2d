"""How fast and how far an adaptive run can go: the conditioning of the secondary paths, the
modes of the averaged weight update, and the least-squares optimum at the error sensors.

- **Conditioning** (:func:`path_conditioning`): the condition number of the secondary-path
  matrix S(f) (NE sensors x NA actuators) at each reference frequency, with every column
  scaled to unit norm, ``kappa = sigma_max / sigma_min`` over its min(NE, NA) singular
  values.  The scaling is what the per-actuator normalised update sees (it divides each
  actuator's step by that actuator's filtered-reference power), and it makes kappa
  independent of units.  The normalised update's error modes have the rates
  ``(mu / 2) lambda_i`` with ``lambda_i`` the squared singular values (they sum to NA):
  two channels at kappa = 2 have ``lambda = 1.6 / 0.4``, the slow mode 2.5 times slower than
  one channel.  Above :data:`CONDITION_LIMIT` the default update (``auto``,
  :func:`choose_update`) is the preconditioned one, whose modes all have the rate mu / 2.
- **Modes of the averaged update** (:func:`weight_modes`): for a small step the weights
  follow ``w_{k+1} = w_k - mu <G_k X_k^T Y_k> w_k + ...`` (first-order averaging), with
  ``X_k`` the filtered references the update uses, ``Y_k`` the true response of the error
  sensors to each weight (the model's secondary path at each reference frequency, the
  plant's dynamics otherwise neglected) and ``G_k`` the normalisation.  The eigenvalues of
  that matrix give the decay rate of every mode the error sees, including the slow mode a
  tapped delay line has at a low frequency per sample (two taps of a 100 Hz tone at 15 kHz
  are nearly the same number): the time constant ``1 / (fs Re rate)`` of the slowest mode is
  what a run must outlast to converge.
- **Least-squares optimum** (:func:`optimum_attenuation`): the uncontrolled tones at the
  reference frequencies minus their part that the actuators can reach (``S S^+ D``); what
  no force at those frequencies cancels (directions out of the actuators' range, the
  excitation's tones the controller has no reference for, measurement noise) stays.  A run
  whose final attenuation is far below it has not converged, however flat its error
  envelope looks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..views import json_float

#: Above this condition number of the secondary-path matrix (columns normalised) at any
#: reference frequency, ``update="auto"`` is ``preconditioned``: with the normalised update
#: two channels' modes are then more than kappa^2 = 4 apart (the slow one 2.5 times slower
#: than a single channel's, and slower still as kappa grows: 1 / kappa^2 for large kappa).
CONDITION_LIMIT = 2.0
#: Weight updates of a filtered-x algorithm; ``auto`` chooses by :data:`CONDITION_LIMIT`.
UPDATES = ("auto", "normalized", "preconditioned")
#: Attenuations are capped here [dB] (a perfect cancellation is round-off).
MAX_ATTENUATION_DB = 300.0
#: At most this many weights (actuators x components x taps) for :func:`weight_modes`.
MAX_MODE_WEIGHTS = 64
#: :func:`weight_modes` averages over at most this long a stretch of the run [s].
MODE_AVERAGE_S = 2.0


@dataclass(frozen=True)
class Conditioning:
    """The condition number of the secondary-path matrix at each frequency.

    Attributes
    ----------
    freqs_hz : tuple of float
        Frequencies [Hz] (the reference components, or the order-frequency grid of a
        run-up).
    condition_number : tuple of float
        kappa per frequency (columns normalised; inf where an actuator reaches no sensor).
    lambdas : tuple of tuple of float
        The squared singular values of the column-normalised matrix per frequency (the
        normalised update's relative mode rates; they sum to NA), largest first.
    limit : float
        :data:`CONDITION_LIMIT`.
    """

    freqs_hz: tuple
    condition_number: tuple
    lambdas: tuple
    limit: float = CONDITION_LIMIT

    @property
    def worst(self) -> float:
        """The largest condition number."""
        return float(max(self.condition_number))

    @property
    def worst_freq_hz(self) -> float:
        """The frequency [Hz] of the largest condition number."""
        return float(self.freqs_hz[int(np.argmax(self.condition_number))])

    @property
    def ill(self) -> bool:
        """Whether the largest condition number exceeds :attr:`limit`."""
        return self.worst > self.limit

    @property
    def slow_lambda(self) -> float:
        """The smallest relative mode rate over the frequencies (0: a direction no actuator
        reaches)."""
        return float(min(min(x) for x in self.lambdas))

    def describe(self) -> str:
        """``condition number 3.75 at 100 Hz (limit 2)``."""
        k = self.worst
        return (f"condition number {'inf' if math.isinf(k) else f'{k:.3g}'} at "
                f"{self.worst_freq_hz:.4g} Hz (limit {self.limit:g})")

    def to_dict(self, max_points: int = 8) -> dict:
        """As JSON: the largest condition number and its frequency, the limit, and (for at
        most ``max_points`` frequencies) the values per frequency; inf is null.

        Parameters
        ----------
        max_points : int
            Per-frequency values are listed up to this many frequencies.

        Returns
        -------
        dict
        """
        doc = {"condition_number_max": json_float(self.worst),
               "at_freq_hz": self.worst_freq_hz, "limit": self.limit,
               "ill_conditioned": bool(self.ill)}
        if len(self.freqs_hz) <= max_points:
            doc["freq_hz"] = [float(f) for f in self.freqs_hz]
            doc["condition_number"] = [json_float(k) for k in self.condition_number]
        return doc


def path_conditioning(S: np.ndarray, freqs_hz) -> Conditioning:
    """:class:`Conditioning` of secondary paths ``S`` (NF, NE, NA) at ``freqs_hz`` (NF,).

    Parameters
    ----------
    S : ndarray (NF, NE, NA) complex
        The paths (or their estimate) at each frequency [m/N].
    freqs_hz : sequence of float
        The frequencies [Hz].

    Returns
    -------
    Conditioning
    """
    S = np.asarray(S, complex)
    norms = np.linalg.norm(S, axis=-2)  # (NF, NA)
    kappa, lams = [], []
    for Sf, nf in zip(S, norms, strict=True):
        if not np.all(nf > 0):
            kappa.append(math.inf)
            n = min(Sf.shape)
            lams.append(tuple([0.0] * n))
            continue
        sv = np.linalg.svd(Sf / nf, compute_uv=False)[: min(Sf.shape)]
        kappa.append(float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf)
        lams.append(tuple(float(x) for x in sv**2))
    return Conditioning(tuple(float(f) for f in np.atleast_1d(freqs_hz)), tuple(kappa),
                        tuple(lams))


def choose_update(update: str, conditioning: Conditioning | None,
                  can_precondition: bool = True) -> tuple[str, str]:
    """The update a run uses and why.

    ``auto``: ``preconditioned`` where the paths are ill-conditioned
    (:attr:`Conditioning.ill`) and an estimate of them exists before the run
    (``can_precondition``), else ``normalized``; an explicit choice is kept.

    Parameters
    ----------
    update : {"auto", "normalized", "preconditioned"}
    conditioning : Conditioning or None
        None: unknown (kept as ``normalized`` for ``auto``).
    can_precondition : bool
        False for a path identified online (no estimate before the run).

    Returns
    -------
    (str, str)
        The update and a phrase for reports (``auto: condition number 3.75 at 100 Hz
        (limit 2)``; empty for an explicit choice).
    """
    if update != "auto":
        return update, ""
    if conditioning is None:
        return "normalized", "auto"
    if conditioning.ill and can_precondition:
        return "preconditioned", f"auto: {conditioning.describe()}"
    return "normalized", f"auto: {conditioning.describe()}"


@dataclass(frozen=True)
class WeightModes:
    """The decay rates per sample of the modes of the averaged weight update that the error
    sees (:func:`weight_modes`).

    Attributes
    ----------
    rates : ndarray complex
        Per-sample rates (the step size and the leakage included); a mode decays as
        ``(1 - rate)^k``; a real part <= 0 does not decay.
    fs : float
        Sampling frequency [Hz].
    """

    rates: np.ndarray
    fs: float

    @property
    def slow_time_constant_s(self) -> float | None:
        """The slowest mode's time constant [s] (None: a mode that does not decay)."""
        r = float(np.min(self.rates.real))
        return None if r <= 0 else 1.0 / (r * self.fs)

    @property
    def fast_time_constant_s(self) -> float | None:
        """The fastest mode's time constant [s]."""
        r = float(np.max(self.rates.real))
        return None if r <= 0 else 1.0 / (r * self.fs)

    def to_dict(self) -> dict:
        """``slow_mode_time_constant_s``, ``fast_mode_time_constant_s`` (null: does not
        decay) and ``modes`` (how many the error sees)."""
        return {"slow_mode_time_constant_s": self.slow_time_constant_s,
                "fast_mode_time_constant_s": self.fast_time_constant_s,
                "modes": int(self.rates.size)}


def _lagged(x: np.ndarray, k0: int, k1: int, length: int) -> np.ndarray:
    """``x[k - l]`` for k in [k0, k1) and l < length (zero before the start), as
    (k1 - k0, ..., length)."""
    out = np.zeros((k1 - k0, *x.shape[1:], length))
    for lag in range(length):
        lo = max(k0, lag)
        out[lo - k0:, ..., lag] = x[lo - lag:k1 - lag]
    return out


def weight_modes(xf: np.ndarray, responses: np.ndarray, length: int, step_size: float,
                 normalization: tuple, fs: float) -> WeightModes | None:
    """The modes of the averaged weight update of a run (module docstring).

    Parameters
    ----------
    xf : ndarray (NT, NE, NA, NC)
        The filtered references the update uses (the kernel's ``xf``).
    responses : ndarray (NT, NE, NA, NC)
        The true response of each sensor to each reference column driven at each actuator
        [m per unit weight], in steady state.
    length : int
        Taps per component.
    step_size : float
        mu.
    normalization : (bool, float, float)
        ``normalized``, ``offset`` (delta) and ``leakage`` of the kernel.
    fs : float
        Sampling frequency [Hz].

    Returns
    -------
    WeightModes or None
        None when the filter has more than :data:`MAX_MODE_WEIGHTS` weights.
    """
    normalized, offset, leakage = normalization
    nt, ne, na, nc = xf.shape
    nw = na * nc * length
    if nw > MAX_MODE_WEIGHTS or nt <= length:
        return None
    k_end = min(nt, length + int(MODE_AVERAGE_S * fs))
    M = np.zeros((nw, nw))
    chunk = 4096
    for k0 in range(length, k_end, chunk):
        k1 = min(k0 + chunk, k_end)
        X = _lagged(xf, k0, k1, length)  # (K, NE, NA, NC, L)
        if normalized:
            g = 1.0 / (offset + np.einsum("ksacl,ksacl->kac", X, X))
            X = X * g[:, None, :, :, None]
        Y = _lagged(responses, k0, k1, length)
        M += np.einsum("ksw,ksv->wv", X.reshape(k1 - k0, ne, nw), Y.reshape(k1 - k0, ne, nw))
    M /= k_end - length
    lam = np.linalg.eigvals(M)
    seen = np.abs(lam) > 1e-9 * max(float(np.abs(lam).max()), 1e-300)
    rates = (1.0 - leakage) + step_size * lam[seen]
    return WeightModes(np.asarray(rates), float(fs))


def sine_responses(S: np.ndarray, t: np.ndarray, freqs, phasors) -> np.ndarray:
    """Steady-state responses ``Re(S_sa(f_c) R_c e^{i 2 pi f_c t})`` (NT, NE, NA, NC) to
    reference columns ``Re(R_c e^{i 2 pi f_c t})``.

    Parameters
    ----------
    S : ndarray (NE, NA, NC) complex
        The paths at each column's frequency [m/N].
    t : ndarray (NT,)
        Sample times [s].
    freqs : sequence of float
        Each column's frequency [Hz].
    phasors : sequence of complex
        Each column's phasor R_c (``-1j``: sin, ``1``: cos).

    Returns
    -------
    ndarray (NT, NE, NA, NC)
    """
    ph = np.exp(2j * np.pi * np.outer(t, freqs)) * np.asarray(phasors, complex)  # (NT, NC)
    return np.real(S[None] * ph[:, None, None, :])


def _att_db(before: float, after: float) -> float:
    """``10 log10(before / after)`` of powers, capped at :data:`MAX_ATTENUATION_DB`."""
    if before <= 0:
        return 0.0
    return min(MAX_ATTENUATION_DB, 10 * math.log10(before / max(after, 1e-300)))


@dataclass(frozen=True)
class Optimum:
    """What the least-squares optimum at the reference frequencies leaves at the error
    sensors (:func:`optimum_attenuation`).

    Attributes
    ----------
    power_before, power_after : ndarray (NE,)
        Mean-square error per sensor without control and at the optimum [m^2] (with the
        measurement noise, when given).
    """

    power_before: np.ndarray
    power_after: np.ndarray

    @property
    def attenuation_db(self) -> float:
        """The combined attenuation (sum over sensors) [dB], capped at 300."""
        return _att_db(float(self.power_before.sum()), float(self.power_after.sum()))

    @property
    def amplitude_ratio(self) -> float:
        """RMS at the optimum over RMS without control (combined)."""
        b = float(self.power_before.sum())
        return math.sqrt(float(self.power_after.sum()) / b) if b > 0 else 1.0

    def sensor_attenuation_db(self) -> np.ndarray:
        """Attenuation per sensor [dB] (negative: the optimum of the sum makes that sensor
        worse)."""
        return np.array([_att_db(b, a) for b, a in zip(self.power_before, self.power_after,
                                                       strict=True)])


def optimum_attenuation(S: np.ndarray, D: np.ndarray, other_power=None,
                        noise_power=None) -> Optimum:
    """The least-squares optimum in steady state: every tone ``D_c`` at the sensors minus its
    part in the range of ``S_c``; the excitation's other tones (``other_power``: those not
    among the reference components, e.g. the sidebands of an AM excitation a single-carrier
    controller does not see) and the measurement noise stay.

    Per sensor s: ``P_before = sum_c |D_sc|^2 / 2 + P_other + P_noise`` and ``P_after =
    sum_c |r_sc|^2 / 2 + P_other + P_noise`` with ``r_c = D_c - S_c S_c^+ D_c`` (the residual
    of the force ``-S_c^+ D_c``).  Decaying transients and other content are not counted:
    the optimum is the steady state the update converges to.

    Parameters
    ----------
    S : ndarray (NE, NA, NC) complex
        The paths at the reference frequencies [m/N].
    D : ndarray (NE, NC) complex
        The uncontrolled tones at the sensors at the reference frequencies [m].
    other_power : ndarray (NE,) or None
        Power of the excitation's other tones per sensor [m^2].
    noise_power : ndarray (NE,) or None
        Measurement-noise power per sensor [m^2].

    Returns
    -------
    Optimum
    """
    S, D = np.asarray(S, complex), np.asarray(D, complex)
    tonal = np.zeros(D.shape[0])
    resid = np.zeros(D.shape[0])
    for c in range(D.shape[1]):
        Sc, Dc = S[:, :, c], D[:, c]
        r = Dc - Sc @ (np.linalg.pinv(Sc) @ Dc)
        tonal += np.abs(Dc) ** 2 / 2
        resid += np.abs(r) ** 2 / 2
    rest = 0.0 if other_power is None else np.asarray(other_power, float)
    rest = rest + (0.0 if noise_power is None else np.asarray(noise_power, float))
    return Optimum(tonal + rest, resid + rest)


__all__ = ["CONDITION_LIMIT", "UPDATES", "Conditioning", "Optimum", "WeightModes",
           "choose_update", "optimum_attenuation", "path_conditioning", "sine_responses",
           "weight_modes"]
