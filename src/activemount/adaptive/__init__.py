"""Adaptive control (Section 3.2): LMS, NLMS, multi-NLMS and FxLMS fused with the plant.

Modules: :mod:`.base` (:class:`AdaptiveAlgorithm`, :class:`KernelArguments`, the registry
:data:`ALGORITHMS`, :func:`build_algorithm`), one per algorithm family (:mod:`.lms`,
:mod:`.nlms`, :mod:`.fxlms`), :mod:`.secondary` (the secondary-path strategies of FxLMS:
model, measured, online), :mod:`.run` (:func:`run_adaptive`), :mod:`.results`
(:class:`AdaptiveResult`), :mod:`.diagnosis` (checks and the measured cause of a failed run),
:mod:`.online` (online secondary-path identification).
"""

# the families register in ALGORITHMS in import order (lms, nlms, multi-nlms, fxlms,
# multi-fxlms: the order of ``activemount nlms --algorithm``)
# isort: off
from .lms import LMS
from .nlms import NLMS, MultiNLMS, nlms_identify
from .fxlms import FxLMS, MultiFxLMS
# isort: on
from .base import (
    ALGORITHMS,
    AdaptiveAlgorithm,
    KernelArguments,
    algorithm_class,
    build_algorithm,
    step_size_for,
)
from .diagnosis import Diagnosis
from .results import AdaptiveResult, write_timeseries
from .run import run_adaptive
from .secondary import MeasuredPath, ModelPath, OnlinePath, SecondaryPath, secondary_path

__all__ = ["ALGORITHMS", "LMS", "NLMS", "AdaptiveAlgorithm", "AdaptiveResult", "Diagnosis",
           "FxLMS", "KernelArguments", "MeasuredPath", "ModelPath", "MultiFxLMS", "MultiNLMS",
           "OnlinePath", "SecondaryPath", "algorithm_class", "build_algorithm", "nlms_identify",
           "run_adaptive", "secondary_path", "step_size_for", "write_timeseries"]
