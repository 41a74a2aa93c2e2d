"""The paper's adaptive runs (Section 3.2): its algorithms with its reference components."""

from __future__ import annotations

from ...adaptive.core import algorithm_class
from . import REFERENCE_COMPONENTS_HZ


def adaptive_algorithm(name: str, **params):
    """An adaptive algorithm by name (``activemount.adaptive.ALGORITHMS``) with the paper's
    reference components (:data:`REFERENCE_COMPONENTS_HZ`) for a multi-component one unless
    ``frequencies_hz`` is given."""
    cls = algorithm_class(name)
    if cls.needs_frequencies and params.get("frequencies_hz") is None:
        params["frequencies_hz"] = REFERENCE_COMPONENTS_HZ
    return cls(**params)
