"""LMS (Eq. 38): the unnormalised adaptive FIR, the secondary path ignored."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .base import AdaptiveAlgorithm


@dataclass(frozen=True)
class LMS(AdaptiveAlgorithm):
    """Eq. 38, unnormalised: ``w <- leakage w - mu e u`` (the secondary path ignored).

    Parameters as :class:`~activemount.adaptive.base.AdaptiveAlgorithm`; ``step_size`` in
    N/m per unit reference amplitude squared (default 1e4).
    """

    name: ClassVar[str] = "lms"
    normalized: ClassVar[bool] = False

    step_size: float = 1e4

    @classmethod
    def path_gain(cls, S: np.ndarray, S_hat: np.ndarray | None, length: int) -> float:
        """|S| times ``length / 2``, the mean power of ``length`` taps of a unit tone."""
        return float(np.abs(np.asarray(S)).max()) * (0.5 * length)
