"""Checks before an adaptive run, and the measured cause when one fails.

:func:`check_run` validates what one closed-loop run combines (model, excitation, algorithm,
:class:`~activemount.timedomain.settings.RunSettings`) into a :class:`ClosedLoop`;
:func:`check_uncontrolled` refuses a run with nothing to control.  A run that diverges or
leaves the error sensor worse has a measured cause (:func:`diagnose`, in that order): the
secondary-path phase (plain NLMS assumes 180 deg and converges only within +-90 deg of it;
FxLMS needs its estimate within +-90 deg), the force that cancelling needs against the
divergence guard, the weights' slowest mode outlasting the run (ill-conditioned secondary
paths under the normalised update, or a tapped delay line at a low frequency per sample:
:mod:`activemount.adaptive.convergence`), measurement noise (the controlled residual below
the noise), else the step size.  What the diagnosis measures with is computed on first use
(:class:`Diagnostics`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from .. import validation
from ..errors import ActivemountError
from ..timedomain import signals as sg
from ..timedomain.settings import RunSettings
from ..views import json_float
from .base import NOISE_HAS_NO_TONE, AdaptiveAlgorithm
from .convergence import Conditioning
from .secondary import model_paths


@dataclass(frozen=True)
class ClosedLoop:
    """The checked inputs of one closed-loop run (:func:`check_run`).

    Attributes
    ----------
    model : Model
    signal : callable
        The excitation W(t) [N].
    algorithm : AdaptiveAlgorithm
        With its reference components resolved (``frequencies_hz``).
    settings : RunSettings
    sensors, actuators : tuple of str
    timepts : ndarray (NT,)
        Sample times [s].
    excitation_force : ndarray (NT,)
        W(t) at the samples [N] (the first driven excitation's).
    excitations : dict
        Input name -> its samples, for every driven excitation (empty: ``excitation_force``
        on the topology's first input).
    conditioning : Conditioning or None
        The secondary-path estimate's conditioning at the reference components (filtered-x
        algorithms with a model or measured path; None otherwise).
    update_reason : str
        Why the filtered-x update is what it is (``auto: condition number ...``; empty for
        an explicit choice or no filtered-x algorithm).
    """

    model: object
    signal: object
    algorithm: AdaptiveAlgorithm
    settings: RunSettings
    sensors: tuple
    actuators: tuple
    timepts: np.ndarray
    excitation_force: np.ndarray
    conditioning: Conditioning | None = None
    update_reason: str = ""
    excitations: dict = field(default_factory=dict)

    def input_matrix(self) -> np.ndarray:
        """The excitation inputs of the run, (NT, NINPUT): every driven excitation's samples
        in its column, the actuators' columns zero."""
        k = self.model.kernels
        u0 = np.zeros((self.steps, k.NINPUT))
        for name, x in (self.excitations or {self.model.inputs[0]:
                                             self.excitation_force}).items():
            u0[:, k.INPUT_NAMES.index(name)] = x
        return u0

    @property
    def freqs(self) -> tuple:
        """The reference components [Hz]."""
        return self.algorithm.frequencies_hz

    @property
    def steps(self) -> int:
        """Samples of the run."""
        return self.timepts.size


def check_run(model, signal, algorithm, settings: RunSettings | None = None) -> ClosedLoop:
    """Validate the inputs of one closed-loop run (see
    :func:`activemount.adaptive.run.run_adaptive`).

    Parameters
    ----------
    model : Model
    signal : callable
        The excitation; noise is refused (no tonal reference).
    algorithm : AdaptiveAlgorithm
    settings : RunSettings or None

    Returns
    -------
    ClosedLoop
    """
    s = settings or RunSettings()
    if not isinstance(algorithm, AdaptiveAlgorithm):
        raise ActivemountError(f"algorithm: expected an adaptive algorithm such as NLMS(), got "
                               f"{algorithm!r}; ALGORITHMS lists them by name")
    if getattr(signal, "name", None) == "noise":
        raise ActivemountError(NOISE_HAS_NO_TONE)
    sensors, acts = s.sensors(model), s.actuators(model)
    algorithm.check_channels(sensors, acts)
    freqs = algorithm.reference_frequencies(signal)
    validation.sampling_rate(s.fs, max(getattr(signal, "max_freq_hz", 0.0), max(freqs)),
                             what="frequency")
    t = np.arange(s.steps()) / s.fs
    alg = replace(algorithm, frequencies_hz=freqs)
    cond, why = None, ""
    if alg.filtered_x:  # ``update`` auto resolved from the estimate's conditioning
        S_hat = (None if alg.identifies_online else
                 alg.secondary_path_estimate(model, sensors, acts, freqs, s.fs))
        alg, cond, why = alg.resolved(S_hat)
    return ClosedLoop(model, signal, alg, s, sensors, acts, t,
                      np.asarray(signal(t), dtype=float), cond, why)


def check_uncontrolled(y_before: np.ndarray, e_before: np.ndarray, sensors) -> None:
    """The uncontrolled run must be finite and move the error sensor(s): else there is
    nothing to control (a zero excitation) or nothing to trust (an overflow).

    Parameters
    ----------
    y_before : ndarray (NT, NOUT)
    e_before : ndarray (NT, ...)
        The error signal(s) without control.
    sensors : sequence of str
    """
    validation.finite_result(y_before, what="the uncontrolled run", fix="use a smaller `force`")
    if not np.any(e_before):
        raise ActivemountError(f"signal: the excitation leaves {', '.join(sensors)} at rest, "
                               f"so there is nothing to control; give a non-zero `force` or "
                               f"signal")


def tones(y: np.ndarray, t: np.ndarray, freqs, t_end: float, seconds: float = 1.0):
    """Complex amplitudes (NE, NC) of the tones ``freqs`` in ``y`` (NT, NE) over the last
    ``seconds`` before ``t_end`` (least squares on cos/sin: y ~ Re(sum_c D_c e^{i w_c t})).

    Parameters
    ----------
    y : ndarray (NT, NE)
    t : ndarray (NT,)
        Sample times [s].
    freqs : sequence of float
        Tone frequencies [Hz].
    t_end : float
        End of the fit [s].
    seconds : float
        Length of the fit [s].

    Returns
    -------
    ndarray (NE, NC) complex
    """
    sel = (t >= t_end - seconds - 1e-12) & (t < t_end)
    ts, ys = t[sel], y[sel]
    w = 2 * np.pi * np.asarray(freqs, float)
    X = np.concatenate([np.cos(np.outer(ts, w)), -np.sin(np.outer(ts, w))], axis=1)
    coef, *_ = np.linalg.lstsq(X, ys, rcond=None)
    nc = w.size
    return (coef[:nc] + 1j * coef[nc:]).T


class Diagnostics:
    """What :func:`diagnose` measures with, each computed on first use (a run that is never
    diagnosed does not pay for them): the model's secondary paths ``secondary_path``
    (NE, NA, NC) [m/N] with the hold at ``fs``, and the tones ``sensor_components`` (NE, NC)
    [m] of the uncontrolled sensor signals ``y_sensors`` (NT, NE) at the reference components
    over the last second before the RMS window's end.

    Parameters
    ----------
    loop : ClosedLoop
    y_sensors : ndarray (NT, NE)
        The uncontrolled sensor signals [m].
    """

    def __init__(self, loop: ClosedLoop, y_sensors: np.ndarray):
        self._loop, self._y = loop, y_sensors

    @cached_property
    def secondary_path(self) -> np.ndarray:
        lp = self._loop
        return model_paths(lp.model, lp.sensors, lp.actuators, lp.freqs, lp.settings.fs)

    @cached_property
    def sensor_components(self) -> np.ndarray:
        lp = self._loop
        return tones(self._y, np.arange(self._y.shape[0]) / lp.settings.fs, lp.freqs,
                     lp.settings.window[1])


def diagnostic_fields(loop: ClosedLoop, y_sensors: np.ndarray, noise_rms) -> dict:
    """What :func:`diagnose` measures with, as keyword arguments of the result: the secondary
    paths and the tones of the uncontrolled sensor signals, both computed when first asked
    (:class:`Diagnostics`), the noise RMS per sensor (None without noise), the excitation
    and its formula and phase, the conditioning of the secondary-path estimate and why the
    update was chosen.

    Parameters
    ----------
    loop : ClosedLoop
    y_sensors : ndarray (NT, NE)
        The uncontrolled sensor signals [m].
    noise_rms : float, ndarray or None
        The measurement noise RMS per sensor [m].

    Returns
    -------
    dict
    """
    signal = loop.signal
    return {"diagnostics": Diagnostics(loop, y_sensors),
            "noise_rms": None if noise_rms is None else np.atleast_1d(noise_rms),
            "excitation_force": np.ascontiguousarray(loop.excitation_force, dtype=float),
            "excitation": getattr(signal, "formula", ""), "phase": sg.phase_name(signal),
            "conditioning": loop.conditioning, "update_reason": loop.update_reason,
            "excitation_tones_hz": tuple(getattr(signal, "tones_hz", None) or ())}


@dataclass(frozen=True)
class Diagnosis:
    """Why an adaptive run diverged or left the error sensor worse, measured.

    Attributes
    ----------
    cause : str or None
        ``secondary_path_phase``, ``force_limit``, ``conditioning`` (the weights' slowest
        mode outlasts the run: ill-conditioned paths with the normalised update, or a slow
        tapped delay line), ``noise``, ``step_size``; None when the run converged and the
        error sensor improved.
    argument : str or None
        The API argument to change (``algorithm``, ``secondary_path_phase_deg``,
        ``error_sensor``, ``update``, ``snr_db``, ``step_size``).
    explanation : str
        One sentence with the measured numbers (arguments in backticks).
    loop_phase_deg : float
        The largest |phase| of S^^H S over the components [deg] (the update converges only
        below 90 deg); for plain NLMS the path's distance from 180 deg.
    secondary_path : dict
        ``{sensor: {actuator: {"freq_hz", "magnitude_m_per_n", "phase_deg"}}}``, the model's
        paths (with the hold) at the reference components.
    force_needed_n : float
        The largest actuator force [N] that cancels the reference components at the error
        sensor(s) (least squares on the uncontrolled sensor signal).
    normalized_step : float
        The loop gain per sample of the step size
        (:meth:`~activemount.adaptive.base.AdaptiveAlgorithm.normalized_step`).
    noise_rms_m : float or None
        The measurement noise RMS [m] (largest over sensors).
    """

    cause: str | None
    argument: str | None
    explanation: str
    loop_phase_deg: float
    secondary_path: dict
    force_needed_n: float
    normalized_step: float
    noise_rms_m: float | None = None

    def to_dict(self) -> dict:
        """The ``diagnosis`` of ``activemount nlms --json``."""
        return {"cause": self.cause, "argument": self.argument,
                "explanation": self.explanation, "loop_phase_deg": self.loop_phase_deg,
                "secondary_path": self.secondary_path,
                "force_needed_n": json_float(self.force_needed_n),
                "normalized_step": self.normalized_step,
                "noise_rms_um": None if self.noise_rms_m is None else self.noise_rms_m * 1e6}


def _loop_phase(S: np.ndarray, S_hat: np.ndarray) -> tuple[float, int]:
    """The largest |phase| of the eigenvalues of S^^H S [deg] and the component it is at
    (the update converges iff Re(eig(S^^H S)) > 0)."""
    worst, at = 0.0, 0
    for c in range(S.shape[2]):
        lam = np.linalg.eigvals(S_hat[:, :, c].conj().T @ S[:, :, c])
        lam = lam[np.abs(lam) > 1e-12 * max(np.abs(lam).max(), 1e-300)]
        ang = float(np.degrees(np.abs(np.angle(lam))).max()) if lam.size else 0.0
        if ang > worst:
            worst, at = ang, c
    return worst, at


def slow_mode_text(result) -> tuple[str, str]:
    """Why a run that ends far from its optimum is slow, when the update explains it: the
    normalised filtered-x update with ill-conditioned secondary paths, or any update whose
    slowest mode outlasts the run after switch-on (a third of the time after switch-on).

    Parameters
    ----------
    result : AdaptiveResult

    Returns
    -------
    (str, str)
        The argument to change (``update``, ``step_size``) and one sentence, arguments in
        backticks; two empty strings when the update does not explain it.
    """
    s, cond, modes = result.algorithm, result.conditioning, result.modes
    tau = None if modes is None else modes.slow_time_constant_s
    left = float(result.timepts[-1]) - result.switch_on
    ill = cond is not None and cond.ill and getattr(s, "update", "") == "normalized"
    if not ill and not (tau is not None and tau > left / 3):
        return "", ""
    fast = None if modes is None else modes.fast_time_constant_s
    taus = ("" if tau is None else
            f"the weights' slowest mode has the time constant {tau:.3g} s"
            + ("" if fast is None else f" (the fastest {fast:.3g} s)")
            + f" against {left:.3g} s of control")
    if ill:
        what = f"the secondary paths' {cond.describe()}"
        return "update", (f"with the normalized update {what} spreads the weights' modes "
                          f"apart" + (f": {taus}" if taus else "")
                          + "; use `update` preconditioned (every mode in about 2 / "
                            "`step_size` samples) or `update` auto")
    if s.filtered_x and getattr(s, "update", "") == "normalized":
        return "update", (f"{taus}, so the run ends before it converges; use `update` "
                          f"preconditioned (cos/sin references, every mode in about 2 / "
                          f"`step_size` samples) or a larger `step_size`")
    return "step_size", (f"{taus}, so the run ends before it converges; use a larger "
                         f"`step_size` or a longer `duration`")


def diagnose(result) -> Diagnosis:
    """The measured cause when an adaptive run diverged or left the error sensor worse
    (``cause`` None otherwise).

    Parameters
    ----------
    result : AdaptiveResult

    Returns
    -------
    Diagnosis
    """
    s = result.algorithm
    freqs = np.asarray(s.frequencies_hz, float)
    S = result.secondary_path
    paths = {sen: {act: {"freq_hz": freqs.tolist(),
                         "magnitude_m_per_n": np.abs(S[i, j]).tolist(),
                         "phase_deg": np.degrees(np.angle(S[i, j])).tolist()}
                   for j, act in enumerate(result.actuators)}
             for i, sen in enumerate(result.sensors)}
    worst, at = _loop_phase(S, result.secondary_path_estimate)
    D = result.sensor_components  # (NE, NC)
    F = np.array([-np.linalg.pinv(S[:, :, c]) @ D[:, c] for c in range(freqs.size)])
    need = float(np.abs(F).sum(axis=0).max()) if F.size else 0.0
    mu_n = s.normalized_step(S, result.secondary_path_estimate)
    noise = None if result.noise_rms is None else float(np.max(result.noise_rms))
    common = dict(loop_phase_deg=worst, secondary_path=paths, force_needed_n=need,
                  normalized_step=mu_n, noise_rms_m=noise)
    if not result.worse:
        return Diagnosis(None, None, "", **common)
    f_at = f"{freqs[at]:g} Hz"
    if worst > 90.0:
        if not s.filtered_x:
            i, j = np.unravel_index(int(np.argmax(np.abs(np.angle(-S[:, :, at])))),
                                    S.shape[:2])
            ph = float(np.degrees(np.angle(S[i, j, at])))
            text = (f"the secondary path {result.actuators[j]} -> {result.sensors[i]} has phase "
                    f"{ph:.1f} deg at {f_at}, {worst:.0f} deg from the 180 deg that "
                    f"{s.name} assumes (it converges only within +-90 deg of 180 deg); "
                    f"use `algorithm` fxlms, which filters the reference through the path")
            return Diagnosis("secondary_path_phase", "algorithm", text, **common)
        text = (f"the secondary-path estimate is {worst:.0f} deg off the model's path at "
                f"{f_at}, beyond +-90 deg; correct it (`secondary_path_phase_deg`, or the "
                f"measured or identified path) to within +-90 deg")
        return Diagnosis("secondary_path_phase", "secondary_path_phase_deg", text, **common)
    if need > s.max_force:
        text = (f"cancelling at {','.join(result.sensors)} needs {need:.4g} N, above the "
                f"divergence guard {s.max_force:g} N; lower the excitation `force` or "
                f"choose another `error_sensor`")
        return Diagnosis("force_limit", "error_sensor", text, **common)
    arg, slow = slow_mode_text(result)
    if slow and result.diverged_at is None:
        return Diagnosis("conditioning", arg, slow, **common)
    if noise is not None:
        below = (result.diverged_at is None and result.sensor_rms()[1] < noise)
        if below or (result.diverged_at is not None and result.snr_db is not None
                     and result.snr_db <= 0):
            text = (f"the measurement noise (SNR {result.snr_db:g} dB, RMS {noise * 1e6:.4g} "
                    f"um) buries the residual: the filter adapts to the noise; raise "
                    f"`snr_db`, lower `step_size` or set `leakage` < 1")
            return Diagnosis("noise", "snr_db", text, **common)
    text = (f"the secondary path is within +-90 deg ({worst:.0f} deg at {f_at}) and "
            f"cancelling needs {need:.4g} N, so the step size {s.step_size:g} (loop gain "
            f"{mu_n:.3g} per sample) is too large for this plant; lower `step_size` (e.g. "
            f"{s.step_size / 10:g})")
    return Diagnosis("step_size", "step_size", text, **common)
