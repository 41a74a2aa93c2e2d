"""FxLMS and multi-FxLMS: the reference filtered through a secondary-path estimate.

The estimate S^ comes from the algorithm's ``secondary_path`` strategy
(:mod:`activemount.adaptive.secondary`: the model's closed form, a measured path, or online
identification), mistuned as ``S^ = secondary_path_gain e^{i phase} S``.  Several sensors
and actuators make the filter multi-channel: every actuator's filters minimise the sum of
squared errors through the estimated paths to every sensor, with the per-actuator normalised
update (Eq. 39) or the preconditioned one (the multi-channel remedy of
:mod:`activemount.orders.control`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from .. import validation
from ..errors import ActivemountError
from .base import AdaptiveAlgorithm, KernelArguments
from .convergence import UPDATES, Conditioning, choose_update, path_conditioning
from .secondary import ModelPath, OnlinePath, SecondaryPath, preconditioner


@dataclass(frozen=True)
class FxLMS(AdaptiveAlgorithm):
    """Filtered-x NLMS: the reference filtered through the estimate S^ before the update.

    Converges for any path phase (S^ within +-90 deg of S).

    Parameters
    ----------
    step_size : float
        mu, dimensionless, > 0 (default 2e-3): the step is normalised by the
        filtered-reference power.
    length, leakage, offset, frequencies_hz, max_force
        As :class:`~activemount.adaptive.base.AdaptiveAlgorithm`.
    secondary_path_gain : float
        Gain error of S^, > 0 (1 = exact).
    secondary_path_phase_deg : float
        Phase error of S^ [deg] (0 = exact; within +-90 deg still converges).
    secondary_path : SecondaryPath
        Where S^ comes from: :class:`~.secondary.ModelPath` () (default: the model's paths
        with the hold), :class:`~.secondary.MeasuredPath` (a measured estimate, still times
        the mistuning) or :class:`~.secondary.OnlinePath` (identified during the run; the
        mistuning has no role there).
    update : {"auto", "normalized", "preconditioned"}
        ``auto`` (default): ``preconditioned`` when the secondary-path estimate's condition
        number (columns normalised) exceeds
        :data:`~activemount.adaptive.convergence.CONDITION_LIMIT` at a reference frequency
        and the path is a model or measured one, else ``normalized``
        (:meth:`resolved`; one sensor and one actuator: always ``normalized``).
        ``normalized``: ``length`` taps per component on sin(w t), the step divided
        by the filtered-reference power of each actuator (Eq. 39).  ``preconditioned``: the
        multi-channel remedy (as :mod:`activemount.orders.control`): one weight on cos(w t)
        and one on sin(w t) per component (``length`` is not used), the references filtered
        by ``Q = S^ (S^^H S^ + beta I)^-1`` instead of S^ and the step ``mu`` as is, so that
        every mode of the weights converges with the time constant 2 / mu samples however
        the paths of the channels differ in size and direction.  Needs a model or measured
        path.
    regularization : float
        beta of ``preconditioned`` relative to the mean eigenvalue of S^^H S^ (>= 0).
    """

    name: ClassVar[str] = "fxlms"
    filtered_x: ClassVar[bool] = True

    step_size: float = 2e-3
    secondary_path_gain: float = 1.0
    secondary_path_phase_deg: float = 0.0
    secondary_path: SecondaryPath = ModelPath()
    update: str = "auto"
    regularization: float = 1e-2

    def __post_init__(self):
        super().__post_init__()
        validation.choice(self.update, "update", UPDATES)
        object.__setattr__(self, "regularization", validation.interval(
            self.regularization, "regularization", 0.0, 1e6, "[]"))
        object.__setattr__(self, "secondary_path_gain",
                           validation.positive(self.secondary_path_gain, "secondary_path_gain"))
        object.__setattr__(self, "secondary_path_phase_deg",
                           validation.finite(self.secondary_path_phase_deg,
                                             "secondary_path_phase_deg", "deg"))
        if not isinstance(self.secondary_path, SecondaryPath):
            raise ActivemountError(f"secondary_path: must be ModelPath(), MeasuredPath(source) "
                                   f"or OnlinePath(...) of activemount.adaptive.secondary, got "
                                   f"{type(self.secondary_path).__name__}")
        if self.update == "preconditioned" and self.identifies_online:
            raise ActivemountError(f"update: preconditioned needs `algorithm` fxlms or "
                                   f"multi-fxlms with a model or measured `secondary_path`, "
                                   f"not {self.secondary_path.kind}")

    @property
    def identifies_online(self) -> bool:
        """Whether the path is identified during the run (:class:`~.secondary.OnlinePath`)."""
        return isinstance(self.secondary_path, OnlinePath)

    def resolved(self, S_hat: np.ndarray) -> tuple[FxLMS, Conditioning | None, str]:
        """This algorithm with ``update`` ``auto`` resolved from the conditioning of its
        secondary-path estimate (:func:`~activemount.adaptive.convergence.choose_update`).

        Parameters
        ----------
        S_hat : ndarray (NE, NA, NC) complex or None
            The estimate at the reference components ``frequencies_hz`` (None: a path
            identified online, not known before the run).

        Returns
        -------
        (FxLMS, Conditioning or None, str)
            The algorithm with ``normalized`` or ``preconditioned``, the conditioning of
            ``S_hat`` and why the update was chosen (empty for an explicit choice).
        """
        cond = None
        if S_hat is not None:
            cond = path_conditioning(np.moveaxis(S_hat, -1, 0), self.frequencies_hz)
        update, why = choose_update(self.update, cond, not self.identifies_online)
        return replace(self, update=update), cond, why

    def reference_phasors(self, freqs: tuple) -> tuple[tuple, tuple]:
        """The frequency and phasor of each reference column: sin per component
        (``normalized``), or cos and sin per component (``preconditioned``).

        Parameters
        ----------
        freqs : tuple of float
            Reference components [Hz].

        Returns
        -------
        (tuple of float, tuple of complex)
        """
        if self.update != "preconditioned":
            return super().reference_phasors(freqs)
        return (tuple(f for f in freqs for _ in (0, 1)),
                tuple(p for _ in freqs for p in (1.0 + 0j, -1j)))

    def secondary_path_estimate(self, model, sensors, actuators, freqs, fs) -> np.ndarray:
        """S^ (NE, NA, NC) [m/N]: the strategy's paths, mistuned by gain and phase.

        Parameters
        ----------
        model : Model
        sensors, actuators : tuple of str
        freqs : tuple of float
            Reference components [Hz].
        fs : float
            Sampling frequency [Hz].

        Returns
        -------
        ndarray (NE, NA, NC) complex
        """
        S = self.secondary_path.estimate(model, sensors, actuators, freqs, fs)
        return S * self.secondary_path_gain * np.exp(1j * math.radians(
            self.secondary_path_phase_deg))

    def filtered_reference(self, refs, S_hat, t, freqs) -> np.ndarray:
        """Each tone sin(w t) through S^: Im(S^ e^{i w t}), (NT, NE, NA, NC).

        Parameters
        ----------
        refs : ndarray (NT, NC)
            The reference components (not used: the phasors are recomputed).
        S_hat : ndarray (NE, NA, NC)
            The secondary-path estimate.
        t : ndarray (NT,)
            Sample times [s].
        freqs : tuple of float
            Reference components [Hz].

        Returns
        -------
        ndarray (NT, NE, NA, NC)
        """
        phasor = np.exp(2j * np.pi * np.outer(t, freqs))  # (NT, NC)
        return np.imag(S_hat[None, :, :, :] * phasor[:, None, None, :])

    def kernel_arguments(self, model, sensors, actuators, freqs, t, fs) -> KernelArguments:
        """As :meth:`AdaptiveAlgorithm.kernel_arguments`; ``preconditioned``: components
        (cos, sin) per tone, one tap each, filtered by Q, the step not normalised; ``auto``:
        resolved first (:meth:`resolved`).

        Parameters
        ----------
        model : Model
        sensors, actuators : tuple of str
        freqs : tuple of float
            Reference components [Hz].
        t : ndarray (NT,)
            Sample times [s].
        fs : float
            Sampling frequency [Hz].

        Returns
        -------
        KernelArguments
        """
        if self.update == "auto":
            S_hat = (None if self.identifies_online else
                     self.secondary_path_estimate(model, sensors, actuators, freqs, fs))
            alg = replace(self, frequencies_hz=tuple(freqs)).resolved(S_hat)[0]
            return alg.kernel_arguments(model, sensors, actuators, freqs, t, fs)
        if self.update == "normalized":
            return super().kernel_arguments(model, sensors, actuators, freqs, t, fs)
        S_hat = self.secondary_path_estimate(model, sensors, actuators, freqs, fs)
        Q = preconditioner(np.moveaxis(S_hat, -1, 0), self.regularization)  # (NC, NE, NA)
        phasor = np.exp(2j * np.pi * np.outer(t, freqs))  # (NT, NC)
        xq = Q[None] * phasor[:, :, None, None]  # (NT, NC, NE, NA)
        nt, nc = phasor.shape
        refs = np.empty((nt, 2 * nc))
        refs[:, 0::2], refs[:, 1::2] = phasor.real, phasor.imag
        xf = np.empty((nt, len(sensors), len(actuators), 2 * nc))
        xf[..., 0::2] = np.moveaxis(xq.real, 1, -1)
        xf[..., 1::2] = np.moveaxis(xq.imag, 1, -1)
        return KernelArguments(refs, xf, 1, self.step_size, self.offset, self.leakage, False,
                               self.max_force, S_hat)

    @classmethod
    def path_gain(cls, S: np.ndarray, S_hat: np.ndarray | None, length: int) -> float:
        """``|S| / |S^|`` (1 without an estimate): the step is normalised by the
        filtered-reference power already.

        Parameters
        ----------
        S : ndarray (NE, NA, NC)
            The secondary paths [m/N].
        S_hat : ndarray (NE, NA, NC) or None
            The estimate the update uses.
        length : int
            Not used.

        Returns
        -------
        float
        """
        if S_hat is None:
            return 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            return float(np.nanmax(np.abs(np.asarray(S)) / np.abs(S_hat)))


@dataclass(frozen=True)
class MultiFxLMS(FxLMS):
    """FxLMS with one FIR per reference component: ``frequencies_hz``, by default the
    excitation's tones.

    Parameters
    ----------
    step_size, length, leakage, offset, frequencies_hz, max_force
        As :class:`FxLMS`.
    secondary_path_gain, secondary_path_phase_deg, secondary_path, update, regularization
        As :class:`FxLMS`.
    """

    name: ClassVar[str] = "multi-fxlms"
    multi_component: ClassVar[bool] = True
