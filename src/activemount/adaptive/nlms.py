"""NLMS (Eq. 39) and multi-NLMS (Eq. 42-44): the normalised update, the path ignored; and
:func:`nlms_identify`, an FIR identified from input and output with (N)LMS."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import validation
from .._kernels.filters import nlms_filter
from ..errors import ActivemountError
from .base import MAX_LENGTH, AdaptiveAlgorithm


@dataclass(frozen=True)
class NLMS(AdaptiveAlgorithm):
    """Eq. 39 as printed: ``w <- leakage w - mu e u / (delta + |u|^2)``.

    The update ignores the secondary path (actuator -> error sensor), the same as assuming
    it is a pure sign inversion (S = -1): it converges only where the true path's phase is
    within +-90 deg of 180 deg at the reference frequency, and its speed scales with |S|.
    One reference component by default: the carrier.

    Parameters
    ----------
    step_size : float
        mu [N/m], > 0 (default 2e4).
    length, leakage, offset, frequencies_hz, max_force
        As :class:`~activemount.adaptive.base.AdaptiveAlgorithm`.
    """

    name: ClassVar[str] = "nlms"

    step_size: float = 2e4


@dataclass(frozen=True)
class MultiNLMS(NLMS):
    """NLMS with one FIR per reference component (the paper's multi-spectral NLMS, Eq.
    42-44): ``frequencies_hz``, by default the excitation's tones (an AM or FM signal's
    carrier and first sidebands).

    Parameters
    ----------
    step_size, length, leakage, offset, frequencies_hz, max_force
        As :class:`NLMS`.
    """

    name: ClassVar[str] = "multi-nlms"
    multi_component: ClassVar[bool] = True


def nlms_identify(x, d, length: int, step_size: float = 0.5, offset: float = 1e-8,
                  leakage: float = 1.0, normalized: bool = True):
    """Identify an FIR from input x and desired d with (N)LMS (Eq. 38/39).

    Parameters
    ----------
    x, d : ndarray (N,)
        Input and desired output.
    length : int
        FIR taps.
    step_size, offset, leakage : float
        mu, delta and the leakage factor.
    normalized : bool
        NLMS (Eq. 39) or LMS (Eq. 38).

    Returns
    -------
    (weights, y, e)
        Raises ActivemountError when the filter diverges.
    """
    x = np.ascontiguousarray(x, dtype=float)
    d = np.ascontiguousarray(d, dtype=float)
    if x.shape != d.shape or x.ndim != 1:
        raise ActivemountError("x: `x` and `d` must be 1-D arrays of the same length")
    step_size = validation.positive(step_size, "step_size")
    w = np.zeros(validation.integer(length, "length", minimum=1, maximum=MAX_LENGTH))
    y = np.empty_like(x)
    e = np.empty_like(x)
    n = nlms_filter(x, d, int(length), float(step_size), float(offset), float(leakage),
                    bool(normalized), w, y, e)
    if n < x.size:
        raise ActivemountError(f"the adaptive filter diverged at sample {n}; lower the step "
                               f"size (NLMS is stable for 0 < mu < 2)")
    return w, y, e
