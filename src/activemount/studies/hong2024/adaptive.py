"""The paper's adaptive runs (Section 3.2): its algorithms by name.

The reference components come from the excitation (the library's
:meth:`~activemount.adaptive.base.AdaptiveAlgorithm.reference_frequencies`): the paper's
AM and FM signals at 400 Hz have the tones 380, 400 and 420 Hz
(:data:`~activemount.studies.hong2024.REFERENCE_COMPONENTS_HZ`) that Eq. 42-44 use.
"""

from __future__ import annotations

from ...adaptive.base import AdaptiveAlgorithm, algorithm_class


def adaptive_algorithm(name: str, **params) -> AdaptiveAlgorithm:
    """An adaptive algorithm by name (``activemount.adaptive.ALGORITHMS``) with ``params``.

    Parameters
    ----------
    name : str
        ``lms``, ``nlms``, ``multi-nlms``, ``fxlms`` or ``multi-fxlms``.
    **params
        Its parameters.

    Returns
    -------
    AdaptiveAlgorithm
    """
    return algorithm_class(name)(**params)
