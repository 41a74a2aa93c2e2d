"""LMS (Eq. 38): the unnormalised adaptive FIR, the secondary path ignored."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .base import AdaptiveAlgorithm


@dataclass(frozen=True)
class LMS(AdaptiveAlgorithm):
    """Eq. 38, unnormalised: ``w <- leakage w - mu e u`` (the secondary path ignored).

    Parameters
    ----------
    step_size : float
        mu [N/m per unit reference amplitude squared], > 0 (default 1e4).
    length, leakage, offset, frequencies_hz, max_force
        As :class:`~activemount.adaptive.base.AdaptiveAlgorithm`.
    """

    name: ClassVar[str] = "lms"
    normalized: ClassVar[bool] = False

    step_size: float = 1e4

    @classmethod
    def path_gain(cls, S: np.ndarray, S_hat: np.ndarray | None, length: int) -> float:
        """|S| times ``length / 2``, the mean power of ``length`` taps of a unit tone.

        Parameters
        ----------
        S : ndarray (NE, NA, NC)
            The secondary paths [m/N].
        S_hat : ndarray or None
            Not used (the path is ignored).
        length : int
            Taps per component.

        Returns
        -------
        float
        """
        return float(np.abs(np.asarray(S)).max()) * (0.5 * length)
